"""``grainlab bench --threading``: does a second thread pay, under each threading layer?

Numba runs parallel regions on one of three threading layers (OpenMP, its own workqueue, or
TBB), chosen once per process. Each step of grainlab's loop opens four regions, so a layer's
fixed cost per region decides how large a scene must be before two threads beat one. This
benchmark measures it, for every layer that loads on this machine, in one run:

* the cost of one empty parallel region with 2 threads [us] (median of batches);
* the throughput [particle-steps/s] at 1 and at 2 threads (timed alternately in the same
  process, median of ``repeats``) on subsets of the dense_11700 reference packing (a square
  column ``0 < x, y < a`` of it, closed by its own walls) from 100 spheres to all 11,700, under
  the reference benchmark's law, ledger on;
* the crossover: the smallest size from which 2 threads are at least as fast as 1 at every
  larger size measured;
* what ``simulation.threads = "auto"`` (``dem_core.threads``) picks at each size and layer, and
  its throughput against the better of 1 and 2 threads: the acceptance is that ``auto`` is never
  more than 10 % slower than 1 thread, on any layer, at any size.

Each layer runs in its own process (``NUMBA_THREADING_LAYER=<layer>``), which writes its
figures to a file before it exits (TBB can spin at shutdown: the process is then killed after
its figures are in).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np

LAYERS = ("omp", "workqueue", "tbb")
SIZES = (100, 200, 400, 800, 1500, 3000, 6000, 11700)
TOLERANCE = 0.10      # auto may be this much slower than 1 thread before the verdict fails


def subset_state(state: dict, n: int) -> dict:
    """The spheres of ``state`` inside the square column ``0 < x, y < a`` (whole spheres only),
    ``a`` chosen so that about ``n`` spheres remain; the column gets its own box walls."""
    pos, rad = state["position"], state["radius"]
    lx, ly, lz = state["box"]
    if n >= pos.shape[0]:
        return dict(state, name=f"{state['name']}")
    lo, hi = 0.0, 1.0
    for _ in range(60):                      # bisect the column's side fraction
        f = 0.5 * (lo + hi)
        keep = (pos[:, 0] + rad <= f * lx) & (pos[:, 1] + rad <= f * ly)
        if keep.sum() < n:
            lo = f
        else:
            hi = f
    keep = (pos[:, 0] + rad <= hi * lx) & (pos[:, 1] + rad <= hi * ly)
    return dict(state, name=f"{state['name']}_column{int(keep.sum())}", position=pos[keep],
                radius=rad[keep], velocity=state["velocity"][keep], spin=state["spin"][keep],
                box=(hi * lx, hi * ly, lz))


def region_cost(threads: int = 2, batches: int = 15, per_batch: int = 400) -> float:
    """Median cost of one (nearly) empty ``prange`` region on ``threads`` threads [us]."""
    import numba
    from numba import njit, prange

    @njit(parallel=True)
    def touch(a):
        for c in prange(a.shape[0]):
            a[c] += 1.0

    numba.set_num_threads(threads)
    a = np.zeros(threads)
    touch(a)
    times = []
    for _ in range(batches):
        t0 = time.perf_counter()
        for _ in range(per_batch):
            touch(a)
        times.append((time.perf_counter() - t0) / per_batch)
    return float(np.median(times) * 1e6)


def _time_steps(sim, steps: int) -> float:
    import numba

    numba.set_num_threads(sim.threads)
    t0 = time.perf_counter()
    sim.advance(steps)
    return time.perf_counter() - t0


def layer_worker(layer: str, state_path: str, sizes, repeats: int, seconds: float) -> dict:
    """Run in a process whose ``NUMBA_THREADING_LAYER`` is ``layer``: the figures of one layer."""
    import numba

    from lab import bench
    from dem_core._config import threading_layer
    from dem_core.threads import choose_threads

    full = bench.load_state(state_path)
    region = region_cost(2)
    got = threading_layer()
    rows = []
    for n in sizes:
        st = subset_state(full, n)
        n_real = int(st["position"].shape[0])
        sims = {t: bench.build_simulation(st, threads=t, ledger="on") for t in (1, 2)}
        rate = {}
        for t, sim in sims.items():            # warm-up and a first rate estimate
            steps = 20
            dt_ = _time_steps(sim, steps)
            while dt_ < 0.05 and steps < 10 ** 6:
                steps *= 4
                dt_ = _time_steps(sim, steps)
            rate[t] = steps / dt_
        samples = {1: [], 2: []}
        for r in range(repeats):
            for t in ((1, 2) if r % 2 == 0 else (2, 1)):
                steps = max(10, int(seconds * rate[t]))
                samples[t].append(steps * n_real / _time_steps(sims[t], steps))
        mps = {t: float(np.median(v)) for t, v in samples.items()}
        auto = choose_threads("auto", n_real).threads
        rows.append({"n": n_real, "mps_1": mps[1], "mps_2": mps[2], "speedup_2": mps[2] / mps[1],
                     "auto_threads": auto, "steps_per_timing": {str(t): max(10, int(seconds * rate[t]))
                                                                for t in (1, 2)}})
    return {"layer": got, "requested_layer": layer, "region_us_2threads": region,
            "numba_num_threads": numba.config.NUMBA_NUM_THREADS, "rows": rows}


def crossover(rows) -> int | None:
    """The smallest size from which 2 threads are at least as fast as 1 at every larger size
    (None when 2 threads never pay up to the largest size measured)."""
    best = None
    for row in sorted(rows, key=lambda r: -r["n"]):
        if row["speedup_2"] >= 1.0:
            best = row["n"]
        else:
            break
    return best


def _verdicts(res: dict) -> None:
    for row in res["rows"]:
        auto_mps = row["mps_2"] if row["auto_threads"] >= 2 else row["mps_1"]
        row["auto_vs_1"] = auto_mps / row["mps_1"]
        row["auto_vs_best"] = auto_mps / max(row["mps_1"], row["mps_2"])
        row["ok"] = row["auto_vs_1"] >= 1.0 - TOLERANCE
    res["crossover"] = crossover(res["rows"])
    res["ok"] = all(r["ok"] for r in res["rows"])


def run_threading_bench(state_path: str, sizes=SIZES, repeats: int = 5, seconds: float = 0.3,
                        layers=LAYERS, log=print, timeout: float = 900.0) -> dict:
    """Every layer in its own process, one after the other; figures and verdicts."""
    import platform
    import tempfile

    from lab.bench import git_state, machine_info
    from dem_core.threads import MIN_PARTICLES_PER_THREAD, available_cores

    out = {"kind": "grainlab threading benchmark", "state": os.path.basename(state_path),
           "sizes": list(sizes), "repeats": repeats, "seconds_per_timing": seconds,
           "machine": machine_info(), "git": git_state(), "python": platform.python_version(),
           "available_cores": available_cores(), "auto_rule": dict(MIN_PARTICLES_PER_THREAD),
           "tolerance": TOLERANCE, "layers": []}
    for layer in layers:
        with tempfile.TemporaryDirectory(prefix="grainlab-threads-") as tmp:
            result = os.path.join(tmp, "layer.json")
            job = json.dumps({"layer": layer, "state": os.path.abspath(state_path), "sizes": list(sizes),
                              "repeats": repeats, "seconds": seconds, "out": result})
            env = dict(os.environ, NUMBA_THREADING_LAYER=layer, NUMBA_NUM_THREADS="2")
            env.pop("NUMBA_THREADING_LAYER_PRIORITY", None)
            log(f"threading layer {layer}: {len(sizes)} sizes x 1 and 2 threads x {repeats} repeats ...")
            t0 = time.perf_counter()
            proc = subprocess.Popen([sys.executable, "-m", "lab.bench_threads", job], env=env,
                                    stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
            res = None
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if os.path.exists(result):
                    time.sleep(0.5)
                    break
                if proc.poll() is not None:
                    break
                time.sleep(0.5)
            hung = False
            if os.path.exists(result):
                with open(result) as fh:
                    res = json.load(fh)
                try:
                    proc.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    hung = True
                    proc.kill()
                    proc.wait()
            else:
                proc.kill()
                proc.wait()
            err = proc.stderr.read() if proc.stderr else ""
            if res is None:
                last = [ln for ln in err.strip().splitlines() if ln.strip()][-1:] or ["no output"]
                out["layers"].append({"layer": layer, "loaded": False, "reason": last[0]})
                log(f"  {layer}: not measured ({last[0]})")
                continue
            res["loaded"] = res["layer"] == layer
            res["hung_at_exit"] = hung
            res["wall_seconds"] = time.perf_counter() - t0
            _verdicts(res)
            out["layers"].append(res)
            log(f"  {layer}: region {res['region_us_2threads']:.1f} us, 2 threads pay from "
                f"{res['crossover'] or 'never'} spheres" + (" (hung at exit, killed)" if hung else ""))
    out["ok"] = all(layer.get("ok", True) for layer in out["layers"] if layer.get("loaded"))
    return out


def render_markdown(out: dict, command: str) -> str:
    lines = ["# Threading layers: when does a second thread pay?", "",
             f"`{command}` on {out['machine'].get('cpu_model', 'this machine')} "
             f"({out['available_cores']} cores available), state {out['state']} (square columns of it, "
             f"ledger on), {out['repeats']} alternating repeats of about {out['seconds_per_timing']} s each; "
             f"git {out['git'].get('revision', '?')}.", "",
             "Throughput in million particle-steps per second; *auto* is what "
             "`simulation.threads = \"auto\"` picks (rule: one thread per "
             + ", ".join(f"{v} spheres on {k}" for k, v in out["auto_rule"].items())
             + f"); the verdict fails where *auto* is more than {out['tolerance']:.0%} slower than 1 thread.", ""]
    lines += ["| layer | one empty region, 2 threads [us] | 2 threads pay from [spheres] | verdict |",
              "|---|---|---|---|"]
    for layer in out["layers"]:
        if not layer.get("loaded"):
            lines.append(f"| {layer['layer']} | not loaded: {layer.get('reason', '')} | | |")
            continue
        lines.append(f"| {layer['layer']} | {layer['region_us_2threads']:.1f} | "
                     f"{layer['crossover'] if layer['crossover'] else 'never (up to ' + str(max(r['n'] for r in layer['rows'])) + ')'}"
                     f" | {'pass' if layer['ok'] else 'FAIL'}"
                     + (" (hung at exit)" if layer.get("hung_at_exit") else "") + " |")
    for layer in out["layers"]:
        if not layer.get("loaded"):
            continue
        lines += ["", f"## {layer['layer']}", "",
                  "| spheres | 1 thread [M/s] | 2 threads [M/s] | 2 / 1 | auto picks | auto / 1 thread | auto / best |",
                  "|---|---|---|---|---|---|---|"]
        for r in layer["rows"]:
            lines.append(f"| {r['n']} | {r['mps_1'] / 1e6:.2f} | {r['mps_2'] / 1e6:.2f} | {r['speedup_2']:.2f} | "
                         f"{r['auto_threads']} | {r['auto_vs_1']:.2f} | {r['auto_vs_best']:.2f} |")
    lines += ["", f"Overall verdict: {'pass' if out['ok'] else 'FAIL'}.", ""]
    return "\n".join(lines)


def _main(argv) -> int:
    job = json.loads(argv[0])
    res = layer_worker(job["layer"], job["state"], job["sizes"], job["repeats"], job["seconds"])
    tmp = job["out"] + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(res, fh)
    os.replace(tmp, job["out"])
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)          # skip interpreter shutdown (TBB may spin in it); the figures are written


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
