"""The benchmark's worker processes: the compile probe (time to the first step in a fresh
process, started as ``python -c _PROBE_SNIPPET``), the state worker (``python -m lab.bench
worker JOB.json OUT.json``: ``_worker_main``, ``_main``), the state a job measures
(``_job_state``) and the launcher of both (``_run_worker``)."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

from .config import Config, Protocol
from .machine import solver_fingerprint
from .measure import measure_state
from .passes import _dispatch_overhead
from .quiet import _machine_busy
from .states import build_simulation, load_state, repo_root, settle_state, tile_state


# the probe process starts with this snippet, so the import of dem_core (and numba) is timed
_PROBE_SNIPPET = ("import sys, time; t0 = time.perf_counter(); import dem_core.solver; "
                  "t = time.perf_counter() - t0; from lab.bench.workers import _probe_main; "
                  "sys.exit(_probe_main(sys.argv[1], sys.argv[2], t))")


def _probe_main(job_path: str, out_path: str, t_import: float) -> int:
    with open(job_path) as fh:
        job = json.load(fh)
    res = compile_probe(job["state"], job["threads"], job.get("ledger", "on"), t_import)
    with open(out_path, "w") as fh:
        json.dump(res, fh)
    return 0


def compile_probe(state_path: str, threads: int, ledger: str = "on", t_import: float = 0.0) -> dict:
    """Time to the first step in this (fresh) process: import, construction, first advance."""
    state = load_state(state_path)
    t1 = time.perf_counter()
    sim = build_simulation(state, threads, ledger)
    t_construct = time.perf_counter() - t1
    t2 = time.perf_counter()
    sim.advance(1)
    t_first = time.perf_counter() - t2
    t3 = time.perf_counter()
    sim.advance(1)
    t_second = time.perf_counter() - t3
    return {"threads": sim.threads, "ledger": ledger, "import_seconds": t_import,
            "construct_seconds": t_construct, "compile_seconds": sim.compile_seconds,
            "first_advance_seconds": t_first, "second_advance_seconds": t_second,
            "time_to_first_step": t_import + t_construct + t_first,
            "particles": int(state["position"].shape[0])}


def _job_state(job: dict) -> dict:
    """The state a job measures: the file, settled if asked, then tiled if asked."""
    st = load_state(job["state"])
    if job.get("settle"):
        st = settle_state(st, job["settle"])
    if job.get("tiles"):
        nx, ny = job["tiles"]
        st = tile_state(st, nx, ny, job.get("tiling", "mirror"))
    return st


def _worker_main(job_path: str, out_path: str) -> int:
    with open(job_path) as fh:
        job = json.load(fh)
    st = _job_state(job)
    configs = [Config(**c) for c in job["configs"]]
    proto = Protocol(**job["protocol"])
    fingerprint = solver_fingerprint()
    res = measure_state(st, configs, proto)
    res["solver_fingerprint"] = fingerprint
    res["dispatch_overhead_seconds"] = _dispatch_overhead()
    import numba

    res["threading_layer"] = numba.threading_layer() if any(c.threads > 1 for c in configs) else None
    try:
        import resource

        res["peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    except ImportError:
        res["peak_rss_mib"] = None
    with open(out_path, "w") as fh:
        json.dump(res, fh)
    return 0


def _run_worker(job: dict, env_extra: dict, log) -> tuple:
    with tempfile.TemporaryDirectory(prefix="grainlab-bench-job-") as d:
        jp, op = os.path.join(d, "job.json"), os.path.join(d, "out.json")
        with open(jp, "w") as fh:
            json.dump(job, fh)
        env = dict(os.environ)
        env.update(env_extra)
        import resource

        b0 = _machine_busy()
        ru0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        cmd = ([sys.executable, "-c", _PROBE_SNIPPET, jp, op] if job["kind"] == "probe"
               else [sys.executable, "-m", "lab.bench", "worker", jp, op])
        proc = subprocess.run(cmd, env=env,
                              cwd=repo_root(), stdout=sys.stderr, stderr=sys.stderr)
        wall = time.perf_counter() - t0
        ru1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        b1 = _machine_busy()
        if proc.returncode != 0:
            raise RuntimeError(f"benchmark worker failed (exit {proc.returncode}) on job {job}")
        with open(op) as fh:
            res = json.load(fh)
        if b0 and b1:
            child = (ru1.ru_utime + ru1.ru_stime) - (ru0.ru_utime + ru0.ru_stime)
            res["other_load_cpus_whole_process"] = max(0.0, (b1[0] - b0[0] - child) / wall)
        return res, wall


def _main(argv=None) -> int:
    """``python -m lab.bench worker JOB.json OUT.json`` (see ``__main__``)."""
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) == 3 and argv[0] == "worker":
        return _worker_main(argv[1], argv[2])
    print("usage: python -m lab.bench worker JOB.json OUT.json (use `grainlab bench`)",
          file=sys.stderr)
    return 2
