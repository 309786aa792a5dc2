"""Parameter studies on Dask: many shear-box runs from one scene, one NetCDF file per case.

A sweep varies scene settings (the ``--set`` keys of ``Scene.from_toml``) over a product of
values, or over a zip of equally long value lists, and runs each case as one Dask task on a
``dask.distributed`` cluster: a ``LocalCluster`` of worker *processes* sized to the machine
(one case per worker at a time, ``threads_per_case`` Numba threads each), or an existing
cluster named by its scheduler address.

One prepared sample seeds many shear runs
    Cases are grouped by ``preparation_key(scene)`` (the hash of every setting that shapes the
    consolidated sample). The first case of each group runs fully (placement, deposition,
    consolidation, shearing) and its dataset keeps the checkpoint; when it has finished, the
    other cases of the group are submitted with ``from_checkpoint`` = that dataset and only
    shear. A friction sweep with ``sample.preparation_friction`` set therefore prepares its
    sample once. ``force_prepare=True`` gives every case its own preparation. (The dependent
    cases wait for the whole first case, shearing included: HDF5 does not let a file being
    written be read by another process, and the first case's file is the one that holds the
    checkpoint.)

The manifest ``DIR/sweep.json``
    Written atomically by the client after every change: the scene, the varied keys and their
    values, and per case its name, values, overrides, output file, preparation key, role
    (prepares or seeded from which case), status (``pending``, ``running``, ``complete``,
    ``failed``), error message and traceback, wall time, worker and the run's summary.

Failure is contained, a rerun resumes
    A case that raises is recorded with its message; the others go on. The cases of a group
    whose first case failed are marked failed with that reason (they need its checkpoint).
    Running the same sweep again skips every case whose file is complete (dataset attribute
    ``run_status == "complete"``) *and* was written for the same scene settings (the scene
    stored in the file equals the case's scene), and redoes the rest, a case stopped while it
    sheared carrying on from its last shear frame (``dem_core.protocols.shear_resume``);
    ``force=True`` redoes everything from the beginning.

File names are derived from the varied values only (``friction-0.1``, ``tangential-coulomb__
courant-1.0``): stable across reruns, independent of the order of the cases, and restricted
to ``[A-Za-z0-9._+-]``.

Dask is an optional dependency (``pip install grainlab[dask]``): it is imported only when a
sweep runs. Nothing here plots; ``postprocess.sweep_report`` reads a sweep folder.

The modules: ``presets`` (the paper's two studies), ``plan`` (parsing ``--vary``, case names,
preparation groups, the ``Plan``), ``manifest`` (``sweep.json`` and the status of a case's
dataset), ``worker`` (the Dask tasks ``run_case`` and ``warm_up``) and ``execute`` (the
cluster, the progress line, the submission loop). ``run_sweep`` is here, and every name of
the modules is importable from ``lab.sweep``.
"""
from __future__ import annotations

import os
import sys
import time as _time

# every name of the modules, importable from lab.sweep (run_sweep below uses some of them)
from .execute import _execute, _fmt_seconds, _Progress, default_workers, local_cluster  # noqa: F401
from .manifest import (FORMAT, MANIFEST, SUMMARY_KEYS, _clean, _iso, _Manifest, _stored_scene,  # noqa: F401
                       _summary_of, _write_json, dataset_status, is_sweep_dir, read_manifest)
from .plan import (Case, Plan, _safe, _text, case_name, dimension_names, parse_value, parse_vary,  # noqa: F401
                   plan_sweep, split_values, tomllib_loads)
from .presets import PRESETS, preset  # noqa: F401
from .worker import EVENT_TOPIC, _announce, _worker_address, run_case, warm_up  # noqa: F401


def run_sweep(plan: Plan, outdir, *, client=None, scheduler=None, workers=None, threads_per_case=1,
              force=False, runner=None, progress=True, out=None, interval=10.0,
              command=None, warm_up=True) -> dict:
    """Run (or resume) the sweep ``plan`` into the folder ``outdir``; returns the manifest.

    Parameters
    ----------
    client : a ``distributed.Client`` to use (kept open)
    scheduler : address of an existing scheduler (``tcp://127.0.0.1:8786``); else a
        ``LocalCluster`` of ``workers`` processes (default ``default_workers``) is started
        and closed at the end
    threads_per_case : Numba threads of each case
    force : redo every case, complete or not
    runner : the task function (default ``run_case``); a test hook (it must accept and return
        what ``run_case`` does and be importable or picklable on the workers)
    progress : print a status line to ``out`` (default stderr) when a case starts or ends and
        every ``interval`` s
    warm_up : while the preparing cases run, let every worker compile the kernels of the cases
        that wait for them (``warm_up``)
    """
    from distributed import Client, wait

    outdir = os.path.abspath(os.fspath(outdir))
    os.makedirs(outdir, exist_ok=True)
    runner = runner or run_case
    out = out if out is not None else sys.stderr
    t_start = _time.time()
    meta = {"command": command, "threads_per_case": int(threads_per_case), "started": _iso(t_start),
            "scheduler": scheduler or ("client" if client is not None else "LocalCluster")}
    man = _Manifest(plan, outdir, meta)
    todo = []
    for c in plan.cases:
        path = os.path.join(outdir, c.output)
        if c.error:
            man.update(c.name, status="failed", error=c.error, finished=_iso(_time.time()))
            continue
        if not force:
            ok, _why = dataset_status(path, c.scene_data)
            if ok:
                prev = man.old.get(c.name, {})
                summ = _clean(_summary_of(path))
                man.update(c.name, status="complete", reused=True, error=None,
                           wall_seconds=prev.get("wall_seconds") or summ.get("wall_seconds"),
                           shear_seconds=prev.get("shear_seconds"),
                           started=prev.get("started"), finished=prev.get("finished"),
                           worker=prev.get("worker"), process=prev.get("process"),
                           summary=prev.get("summary") or summ)
                continue
        todo.append(c)
    man.write()
    if not todo:
        if progress:
            print(f"sweep: nothing to do, all {len(plan.cases)} case(s) are complete or invalid "
                  f"({outdir}/{MANIFEST})", file=out, flush=True)
        man.data["finished"] = _iso(_time.time())
        man.write()
        return man.data

    own_cluster = own_client = None
    if client is None:
        if scheduler:
            own_client = client = Client(scheduler, timeout="30s")
        else:
            n = workers or default_workers(threads_per_case, len(todo))
            own_cluster = local_cluster(n, threads_per_case)
            own_client = client = Client(own_cluster)
    try:
        slots = sum(client.nthreads().values()) or 1
        man.data["workers"] = slots
        if progress:
            print(f"sweep: {len(todo)} case(s) to run of {len(plan.cases)} on {slots} worker slot(s) "
                  f"({client.scheduler.address}); manifest {man.path}", file=out, flush=True)
        _execute(plan, outdir, client, todo, man, runner, int(threads_per_case),
                 _Progress(man, slots, out, interval, progress), wait, warm_up_workers=warm_up, resume=not force)
    finally:
        man.data["finished"] = _iso(_time.time())
        man.data["wall_seconds"] = _time.time() - t_start
        for c in man.data["cases"]:
            if c["status"] in ("pending", "running"):
                c.update(status="failed", error=c["error"] or "the sweep stopped before this case finished")
        man.write()
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    if progress:
        n = man.counts()
        print(f"sweep: finished in {_fmt_seconds(man.data['wall_seconds'])}: {n['complete']} complete, "
              f"{n['failed']} failed", file=out, flush=True)
        for c in man.data["cases"]:
            if c["status"] == "failed":
                print(f"  failed: {c['name']}: {c['error']}", file=out, flush=True)
    return man.data


__all__ = ["PRESETS", "preset", "plan_sweep", "run_sweep", "run_case", "Plan", "Case", "read_manifest",
           "is_sweep_dir", "dataset_status", "case_name", "dimension_names", "parse_vary", "split_values",
           "default_workers", "local_cluster", "warm_up", "MANIFEST"]
