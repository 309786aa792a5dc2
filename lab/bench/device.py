"""``grainlab bench --device cuda``: the benchmark's scene on a CUDA device beside the CPU path
of the same commit, in one run.

States: dense_11700 (or ``--state``) and mirror-tiled copies of it at about 10^5 and 10^6
spheres (``--tiled N`` adds more, e.g. 10^7 where the GPU's memory allows). For each state and
ledger mode: the device's particle-steps per second (median of the timed runs, each one
``advance`` of ``steps`` steps, so the upload and download of one sample interval are
included) and the device memory the run holds; the CPU path on one thread and on every core
this process may use, for the states up to ``cpu_max`` spheres. Written to
reports/bench/cuda.md and cuda.json with the device named.
"""
from __future__ import annotations

import json
import os
import statistics
import time

from .machine import git_state, machine_info
from .states import build_simulation, load_state, reference_dir, tile_state, tiles_for


def _time(sim, warmup, steps, repeats) -> dict:
    sim.advance(warmup)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        sim.advance(steps)
        times.append(time.perf_counter() - t0)
    n = sim.P.position.shape[0]
    return {"seconds": times, "particle_steps_per_s": n * steps / statistics.median(times),
            "contacts_end": int(sim.energies()["contacts"])}


def _device_memory():
    from numba import cuda

    try:
        free, total = cuda.current_context().get_memory_info()
        return int(free), int(total)
    except Exception:  # noqa: BLE001 - the simulator has no memory figures
        return None, None


def run(states=(), tiled=(100_000, 1_000_000), ledgers=("on", "off"), warmup=50, steps=200,
        repeats=5, cpu_max=150_000, out_dir="reports/bench", log=print) -> dict:
    from dem_core.cuda import device_name, require_cuda
    from dem_core.threads import available_cores

    require_cuda()
    base = list(states) or [os.path.join(reference_dir() or ".", "dense_11700.csv")]
    todo = [load_state(p) for p in base]
    for target in tiled:
        nx, ny = tiles_for(target, todo[0]["position"].shape[0])
        todo.append(tile_state(todo[0], nx, ny))
    cores = available_cores()
    out = {"device": device_name(), "machine": machine_info(), "git": git_state(), "rows": [],
           "protocol": {"warmup": warmup, "steps": steps, "repeats": repeats}}
    for state in todo:
        n = state["position"].shape[0]
        for ledger in ledgers:
            free0, total = _device_memory()
            sim = build_simulation(state, threads=1, ledger=ledger, device="cuda")
            free1, _ = _device_memory()
            row = {"state": state["name"], "particles": n, "ledger": ledger, "engine": "cuda",
                   "rebuild_capacity": sim._cuda.cap, **_time(sim, warmup, steps, repeats)}
            if free0 is not None:
                row["device_bytes"] = free0 - free1
                row["device_bytes_per_sphere"] = (free0 - free1) / n
                row["device_total_bytes"] = total
            out["rows"].append(row)
            log(f"  cuda  {state['name']:28s} ledger {ledger:3s} {row['particle_steps_per_s'] / 1e6:9.2f} M particle-steps/s")
            del sim
            if n <= cpu_max:
                for threads in sorted({1, cores}):
                    sim = build_simulation(state, threads=threads, ledger=ledger, device="cpu")
                    row = {"state": state["name"], "particles": n, "ledger": ledger,
                           "engine": f"cpu, {sim.threads} thread(s)", **_time(sim, warmup, steps, repeats)}
                    out["rows"].append(row)
                    log(f"  cpu{sim.threads:<3d}{state['name']:28s} ledger {ledger:3s} "
                        f"{row['particle_steps_per_s'] / 1e6:9.2f} M particle-steps/s")
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "cuda.json"), "w") as fh:
        json.dump(out, fh, indent=1, default=str)
    with open(os.path.join(out_dir, "cuda.md"), "w") as fh:
        fh.write(render(out))
    return out


def render(out) -> str:
    lines = [f"# grainlab on a CUDA device: {out['device']}", "",
             f"`grainlab bench --device cuda`, git {out['git'].get('revision', '?')}; CPU: "
             f"{out['machine'].get('cpu_model', '?')}, {out['machine'].get('usable_cpus', '?')} usable cores. Median of {out['protocol']['repeats']} runs of "
             f"{out['protocol']['steps']} steps after {out['protocol']['warmup']} warm-up steps; a "
             "run is one `advance` (its upload and download included).", "",
             "| state | spheres | ledger | engine | M particle-steps/s | device MB/sphere |",
             "|---|---|---|---|---|---|"]
    for r in out["rows"]:
        mem = r.get("device_bytes_per_sphere")
        lines.append(f"| {r['state']} | {r['particles']} | {r['ledger']} | {r['engine']} | "
                     f"{r['particle_steps_per_s'] / 1e6:.2f} | {'' if mem is None else f'{mem / 1e6:.4f}'} |")
    return "\n".join(lines) + "\n"
