"""The Dask tasks of a sweep, as they run on a worker: ``run_case`` (one case, which never
raises: its result says how it ended) and ``warm_up`` (compile a case's kernels while the
preparing cases run), and the event by which a worker tells the client a case started."""
from __future__ import annotations

import os
import time as _time
import traceback

from .manifest import _clean

EVENT_TOPIC = "grainlab-sweep"


def _announce(kind: str, spec: dict, **more):
    """Tell the client (through a Dask event) that a case started on this worker."""
    try:
        from distributed import get_worker

        w = get_worker()
        w.log_event(spec.get("topic", EVENT_TOPIC), {"event": kind, "name": spec["name"], "worker": w.address,
                                                     "time": _time.time(), **more})
    except Exception:  # noqa: BLE001 - not on a worker (a plain call): nothing to tell
        pass


def _worker_address():
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:  # noqa: BLE001 - not on a worker
        return None


def run_case(spec: dict) -> dict:
    """Run one case (a Dask task); never raises for a failing run: the result says how it ended.
    A case whose dataset holds a shear checkpoint of the same scene resumes from it.

    ``spec``: ``name``, ``scene`` (file), ``overrides``, ``output`` (absolute path),
    ``from_checkpoint`` (a dataset or None), ``threads``, ``log`` (a log file or None), ``resume``
    (default True: a dataset holding a shear checkpoint of the case's scene is carried on).
    """
    threads = int(spec.get("threads", 1))
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    started = _time.time()
    t0 = _time.perf_counter()
    _announce("start", spec)
    host = f"{os.uname().nodename}:{os.getpid()}"
    fh = open(spec["log"], "w") if spec.get("log") else None
    marks = {}

    def log(*args):
        text = " ".join(str(a) for a in args)
        now = _time.perf_counter() - t0
        if text.startswith("shearing at") and "shear" not in marks:
            marks["shear"] = now        # the shear phase starts (see ShearTest.shear)
        if fh is not None:
            print(f"[{now:9.1f} s] {text}", file=fh, flush=True)

    result = {"name": spec["name"], "started": started, "process": host, "worker": _worker_address()}
    try:
        from dem_core.scene import Scene
        from dem_core.protocols.shear_resume import can_resume
        from dem_core.protocols.shear_run import run_shear_test

        log(f"case {spec['name']}: {spec['scene']} --set {' '.join(spec['overrides'])}"
            + (f" --from {spec['from_checkpoint']}" if spec.get("from_checkpoint") else ""))
        scene = Scene.from_toml(spec["scene"], overrides=spec["overrides"])
        # a case interrupted while shearing carries on from its shear checkpoint (one written
        # for other settings is run again from the beginning)
        summary = run_shear_test(scene, spec["output"], progress=False, threads=threads, log=log,
                                 from_checkpoint=spec.get("from_checkpoint"),
                                 resume=spec.get("resume", True) and can_resume(scene, spec["output"]))
        result.update(status="complete", error=None, summary=_clean(summary))
    except Exception as exc:  # noqa: BLE001 - contained: the sweep records it and goes on
        tb = traceback.format_exc()
        log(tb)
        result.update(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=tb)
    finally:
        if fh is not None:
            fh.close()
    result["finished"] = _time.time()
    result["wall_seconds"] = _time.perf_counter() - t0
    if "shear" in marks and result.get("status") == "complete":
        result["shear_seconds"] = result["wall_seconds"] - marks["shear"]
    return result


def warm_up(spec: dict) -> dict:
    """Compile a case's kernels in this worker process, without running it (a Dask task).

    Submitted to every worker while the preparing cases run, so that the workers waiting for
    a checkpoint compile their (per-process, memoised) Numba kernels meanwhile instead of on the
    critical path: it builds the case's ``ShearTest`` and takes a few steps with the preparation
    model and with the shear model. Never raises; returns {ok, seconds, error}.
    """
    threads = int(spec.get("threads", 1))
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    t0 = _time.perf_counter()
    try:
        from dem_core.scene import Scene
        from dem_core.protocols.shear_test import ShearTest

        scene = Scene.from_toml(spec["scene"], overrides=spec["overrides"])
        test = ShearTest.from_scene(scene, threads=threads, log=lambda *a: None)
        for model in dict.fromkeys([test.box.prep_tangential, test.box.shear_tangential]):
            test.switch_model(model)
            test.sim.advance(2, record=True)
            test.sim.energies()
        return {"ok": True, "seconds": _time.perf_counter() - t0, "error": None}
    except Exception as exc:  # noqa: BLE001 - a failed warm-up costs nothing but its time
        return {"ok": False, "seconds": _time.perf_counter() - t0, "error": f"{type(exc).__name__}: {exc}"}
