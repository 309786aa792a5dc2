"""The whole benchmark (``run_benchmark`` with its ``BenchOptions``): the jobs (the reference
packings, their tiled and settled copies), one worker per state and thread count with the
1-thread workers first, the merge of their results, the compile probes, and ``bench.json`` and
``README.md`` written to the output folder."""
from __future__ import annotations

import datetime as _dt
import json
import os
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field

from .config import (ACCEPTANCE, ACCEPTANCE_STATE, DENSITY, DT, FRICTION, GRAVITY, LIGGGHTS,
                     OUTPUT_CADENCE, POISSON, RADIUS, REFERENCE_FILES, RESTITUTION, SETTLE_STEPS,
                     SHEAR_MODULUS, TILE_SOURCE, Config, Protocol)
from .machine import git_state, machine_info
from .measure import measure_state
from .passes import _dispatch_overhead
from .quiet import _cpus, wait_quiet
from .report import render_markdown
from .states import _data_rows, reference_dir, repo_root, tiles_for
from .summary import summarize
from .workers import _job_state, _run_worker


@dataclass
class BenchOptions:
    states: list = field(default_factory=list)        # state files; empty: the reference files
    tiled: list = field(default_factory=lambda: [100000])   # target particle counts by tiling
    settle: int = SETTLE_STEPS            # settled copies of the reference packings (0: none), 1 thread
    tiling: str = "mirror"                # "mirror" | "shift" (see tile_state)
    threads: list = field(default_factory=lambda: [1, 2])
    ledger: list = field(default_factory=lambda: ["on", "off"])
    particle_energy_split: bool = True    # an extra 1-thread "on-nopp" config on dense_11700
    compile_probe: bool = True
    protocol: Protocol = field(default_factory=Protocol)
    large_protocol: Protocol | None = None   # protocol for states above 500,000 particles
    large_ledger: list | None = None         # ledger modes for those states (default: ledger)
    out_dir: str | None = None
    in_process: bool = False              # run states in this process (tests)
    patience: float = 0.0                 # seconds the whole run may spend waiting for quiet windows
    threading_layer: str | None = None    # NUMBA_THREADING_LAYER of the workers (None: Numba's choice)
    skip_when_busy: bool = False          # leave out workers the machine cannot host once patience is spent
    command: str = "grainlab bench"


# keys of a worker's result that describe the state (the rest describes the worker's run)
_STATE_KEYS = ("name", "source", "particles", "box", "tiles", "seam_contacts", "tiling",
               "settled", "split_error", "output", "configs")


def run_benchmark(opts: BenchOptions, log=None) -> dict:
    """Run everything, write ``bench.json`` and ``README.md`` into ``opts.out_dir``; returns the result."""
    log = log or (lambda msg: print(msg, file=sys.stderr, flush=True))
    t_start = time.perf_counter()
    states = list(opts.states)
    ref = reference_dir()
    if not states:
        if ref is None:
            raise FileNotFoundError("no reference packings found: set GRAINLAB_BENCH_DATA to the folder "
                                    f"holding {REFERENCE_FILES} or pass --state FILE")
        states = [os.path.join(ref, f) for f in REFERENCE_FILES]
    states = [os.path.abspath(s) for s in states]
    tile_src = None
    if opts.tiled:
        cand = [s for s in states if os.path.basename(s) == TILE_SOURCE]
        tile_src = cand[0] if cand else (os.path.join(ref, TILE_SOURCE) if ref else states[-1])
    max_threads = max(opts.threads)
    env = {"NUMBA_NUM_THREADS": str(max(max_threads, int(os.environ.get("NUMBA_NUM_THREADS", "0") or 0)))}
    if opts.threading_layer:
        env["NUMBA_THREADING_LAYER"] = opts.threading_layer
    jobs = []
    for s in states:
        jobs.append({"state": s, "tiles": None})
    for target in opts.tiled:
        n_src = sum(1 for _ in _data_rows(tile_src))
        jobs.append({"state": tile_src, "tiles": list(tiles_for(int(target), n_src)), "target": int(target)})
    if opts.settle and 1 not in opts.threads:
        log(f"grainlab bench: --settle {opts.settle} ignored: the settled copies are timed with "
            "1 thread, and --threads has no 1")
    if opts.settle and 1 in opts.threads:
        # the same sizes at (nearly) the same contact density: see settle_state
        for s in states:
            if os.path.basename(s) in REFERENCE_FILES:
                jobs.append({"state": s, "tiles": None, "settle": int(opts.settle)})
        for target in opts.tiled:
            # only the reference tile source, and not the million-particle state
            if int(target) > 500000 or os.path.basename(tile_src) != TILE_SOURCE:
                continue
            n_src = sum(1 for _ in _data_rows(tile_src))
            jobs.append({"state": tile_src, "tiles": list(tiles_for(int(target), n_src)),
                         "target": int(target), "settle": int(opts.settle)})
    # plan: per state, one worker per thread count (the ledger modes of one thread count are
    # interleaved in lockstep; a 1-thread run never shares its process with a thread pool).
    # All 1-thread workers run first: a busy machine can spare one core more often than two.
    plans = []
    for job in jobs:
        name = os.path.splitext(os.path.basename(job["state"]))[0]
        n_est = (sum(1 for _ in _data_rows(job["state"])) * (job["tiles"][0] * job["tiles"][1] if job["tiles"] else 1))
        large = n_est > 500000
        proto = opts.large_protocol if (large and opts.large_protocol is not None) else opts.protocol
        modes = opts.large_ledger if (large and opts.large_ledger) else opts.ledger
        label = name + (f"_settled{job['settle']}" if job.get("settle") else "")
        if job["tiles"]:
            label += f"_{opts.tiling}{job['tiles'][0]}x{job['tiles'][1]}"
        groups = []
        for t in ([1] if job.get("settle") else opts.threads):
            configs = [Config(t, led) for led in modes]
            if (t == 1 and opts.particle_energy_split and name == ACCEPTANCE_STATE
                    and not job["tiles"] and not job.get("settle") and "on" in modes):
                configs.append(Config(1, "on-nopp"))
            groups.append((t, configs))
        plans.append({"job": job, "name": name, "label": label, "n_est": n_est, "proto": proto,
                      "groups": groups, "merged": None, "not_measured": []})
    waited_total = 0.0
    tasks = sorted(((t, k) for k, pl in enumerate(plans) for t, _c in pl["groups"]), key=lambda x: x[0])
    for t, k in tasks:
        pl = plans[k]
        job, proto = pl["job"], pl["proto"]
        configs = dict(pl["groups"])[t]
        log(f"grainlab bench: {pl['label']} (~{pl['n_est']} particles), {t} thread(s): "
            f"{[c.key for c in configs]}")
        left = max(0.0, opts.patience - waited_total)
        allowed = max(proto.max_other_load, _cpus() - t + 0.1)
        quiet = wait_quiet(min(60.0, left), log, allowed) if (left > 0 or opts.skip_when_busy) else None
        waited_total += quiet["waited_seconds"] if quiet else 0.0
        left = max(0.0, opts.patience - waited_total)
        busy_now = quiet.get("other_load_cpus") if quiet else None
        if opts.skip_when_busy and left <= 0 and busy_now is not None and busy_now > allowed:
            reason = (f"other processes used {busy_now:.2f} CPUs (more than the {allowed:.2f} that "
                      f"{t} thread{'s' if t > 1 else ''} leave free) and the patience is spent")
            log(f"  not measured: {reason}")
            pl["not_measured"].append({"threads": t, "configs": [c.key for c in configs], "reason": reason})
            continue
        proto_w = Protocol(**dict(asdict(proto), max_wait_total=left, abort_when_busy=opts.skip_when_busy))
        if opts.in_process:
            st = _job_state(dict(job, tiling=opts.tiling))
            t0 = time.perf_counter()
            res = measure_state(st, configs, proto_w, log)
            res["dispatch_overhead_seconds"] = _dispatch_overhead()
            res["threading_layer"] = None
            res["peak_rss_mib"] = None
            wall = time.perf_counter() - t0
        else:
            job_full = {"kind": "state", "state": job["state"], "tiles": job["tiles"], "tiling": opts.tiling,
                        "settle": job.get("settle"), "configs": [asdict(c) for c in configs],
                        "protocol": asdict(proto_w)}
            res, wall = _run_worker(job_full, dict(env, NUMBA_NUM_THREADS=str(t)), log)
        res["worker_seconds"] = wall
        res["wait_quiet"] = quiet
        waited_total += res.get("quiet_wait_seconds", 0.0)
        res["threads"] = t
        if res.get("not_measured"):
            pl["not_measured"].append(dict(res.pop("not_measured"), threads=t))
        worker = {key: res.pop(key) for key in list(res) if key not in _STATE_KEYS}
        merged = pl["merged"]
        if merged is None:
            merged = pl["merged"] = dict(res, configs={}, workers=[])
        merged["configs"].update(res["configs"])
        if merged.get("output") is None:
            merged["output"] = res.get("output")
        if res.get("split_error") and not merged.get("split_error"):
            merged["split_error"] = res["split_error"]
        merged["workers"].append(worker)
    results = []
    for pl in plans:
        job, merged = pl["job"], pl["merged"]
        if merged is None:                       # nothing measured for this state
            merged = {"name": pl["label"], "source": job["state"], "particles": pl["n_est"], "box": None,
                      "tiles": job["tiles"] or [1, 1], "seam_contacts": None,
                      "tiling": opts.tiling if job["tiles"] else None,
                      "settled": job.get("settle"), "split_error": None,
                      "output": None, "configs": {}, "workers": []}
        # configurations in a fixed order (threads, then ledger mode as requested)
        order = [c.key for _t, cs in pl["groups"] for c in cs]
        merged["configs"] = {key: merged["configs"][key] for key in order if key in merged["configs"]}
        merged["not_measured"] = pl["not_measured"]
        merged["protocol"] = asdict(pl["proto"])
        merged["worker_seconds"] = sum(w["worker_seconds"] for w in merged["workers"])
        merged["dispatch_overhead_seconds"] = (merged["workers"][0].get("dispatch_overhead_seconds")
                                               if merged["workers"] else None)
        merged["threading_layer"] = next((w["threading_layer"] for w in merged["workers"]
                                          if w.get("threading_layer")), None)
        if job.get("target"):
            merged["target_particles"] = job["target"]
        results.append(merged)
    probes = []
    if opts.compile_probe and not opts.in_process:
        probe_state = next((s for s in states if os.path.basename(s) == REFERENCE_FILES[0]), states[0])
        left = max(0.0, opts.patience - waited_total)
        if left > 0:
            waited_total += wait_quiet(min(60.0, left), log)["waited_seconds"]
        for t in opts.threads:
            with tempfile.TemporaryDirectory(prefix="grainlab-bench-cache-") as cache:
                for label in ("cold", "warm"):
                    job = {"kind": "probe", "state": probe_state, "threads": t, "ledger": "on"}
                    res, wall = _run_worker(job, dict(env, NUMBA_CACHE_DIR=cache), log)
                    res["cache"] = label
                    res["process_seconds"] = wall
                    probes.append(res)
                    log(f"  compile probe threads={t} {label} cache: first step after "
                        f"{res['time_to_first_step']:.1f} s (process {wall:.1f} s)")
    out = {"schema": "grainlab-bench/1", "command": opts.command,
           "generated": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
           "git": git_state(), "machine": machine_info(),
           "scene": {"radius": RADIUS, "density": DENSITY, "shear_modulus": SHEAR_MODULUS,
                     "poisson_ratio": POISSON, "friction": FRICTION, "restitution": RESTITUTION,
                     "tangential": "mindlin", "dt": DT, "gravity": list(GRAVITY),
                     "walls": "6 walls of the box, steel with the spheres' elastic constants"},
           "acceptance": {"targets": ACCEPTANCE, "liggghts_3_8": LIGGGHTS, "state": ACCEPTANCE_STATE},
           "output_cadence": OUTPUT_CADENCE, "states": results, "compile_probes": probes}
    prints = sorted({w.get("solver_fingerprint") for st in results for w in st.get("workers", [])
                     if w.get("solver_fingerprint")})
    out["solver_fingerprints"] = prints
    out["quiet_wait_seconds"] = waited_total
    out["patience_seconds"] = opts.patience
    out["summary"] = summarize(out)
    out["total_seconds"] = time.perf_counter() - t_start
    md = render_markdown(out)
    out_dir = opts.out_dir or os.path.join(repo_root(), "reports", "bench")
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "bench.json"), "w") as fh:
        json.dump(out, fh, indent=1)
        fh.write("\n")
    with open(os.path.join(out_dir, "README.md"), "w") as fh:
        fh.write(md)
    out["markdown"] = md
    return out
