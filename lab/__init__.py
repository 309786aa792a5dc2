"""grainlab's laboratory wing: the tools that run the solver rather than make it.

- ``bench``, ``bench_threads``: the throughput benchmark (``grainlab bench``) and the thread study
- ``sweep``: parameter studies on Dask (``grainlab sweep``), with the paper's study presets
- ``speed_error``: the speed-against-error study (``grainlab bench --speed-vs-error``)
- ``verification``, ``impact_reference``: the checks with known answers (``grainlab verify``)
  and the independent integration of an oblique impact they compare with
- ``peer_liggghts``: the same scene run by LIGGGHTS, when it is installed

``dem_core`` (the solver and its scenes) imports nothing from here.
"""
