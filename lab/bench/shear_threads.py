"""Thread scaling on a real shear state: ``grainlab bench --shear DATASET``.

The throughput benchmark times the reference packings, which hold about 2.3 contacts per
sphere; a consolidated shear-box sample under its normal stress holds about twice as many, with
servo and moving walls. This benchmark re-runs the start of the shear phase of a complete
shear-box run from its consolidated sample (the dataset's ``checkpoint`` group, as ``grainlab
run --from`` does) with the run's own scene (its ``scene_toml``, overrides included), once per
thread count and round, alternately in fresh processes so that every count sees the same machine
load, and reports the solver's steps per second (compile excluded), their medians, the speed-up
over the first thread count and the shear phase's wall time projected from them.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile

#: shear steps per timed run (about 2 % of the paper-size shear)
STEPS = 25000


def dataset_facts(dataset) -> dict:
    """What the benchmark needs from a complete shear-box run: its scene, the shear phase's dt,
    speed and length in steps, its sample count and size."""
    import netCDF4

    with netCDF4.Dataset(dataset) as d:
        attrs = {a: d.getncattr(a) for a in d.ncattrs()}
        if attrs.get("scene_kind") != "shear_box" or "checkpoint" not in d.groups:
            raise ValueError(f"{dataset}: not a shear-box run with a consolidated sample "
                             "(no 'checkpoint' group); run the scene first")
    summary = json.loads(attrs.get("summary", "{}"))
    dt, speed, target = float(attrs["shear_dt"]), float(attrs["shear_speed"]), float(attrs["target_displacement"])
    shear_steps = int(round(target / (speed * dt)))
    from dem_core.scene_schema import tomllib
    from dem_core.scenes.shear_box import PROTOCOL_DEFAULTS

    try:
        scene = tomllib.loads(str(attrs["scene_toml"]))
    except (KeyError, tomllib.TOMLDecodeError) as exc:
        raise ValueError(f"{dataset}: its scene (attribute scene_toml) cannot be read: {exc}") from exc
    samples = int(scene.get("protocol", {}).get("shear_samples", PROTOCOL_DEFAULTS["shear_samples"]))
    return {"scene_toml": str(attrs["scene_toml"]), "title": str(attrs.get("title", "")),
            "particles": int(attrs["n_particle"]), "dt": dt, "shear_speed": speed,
            "target_displacement": target, "shear_steps": shear_steps,
            "shear_samples": samples,
            "coordination_number": _number(summary.get("coordination_number", attrs.get("coordination_number"))),
            "porosity": _number(summary.get("porosity", attrs.get("porosity"))),
            "recorded_threads": _number(attrs.get("threads")),
            "recorded_shear_seconds": _number(summary.get("shear_seconds"))}


def _number(value):
    """A dataset attribute (a NumPy scalar) as a plain number for JSON; None stays None."""
    return None if value is None else value.item() if hasattr(value, "item") else value


def run_arguments(scene_file, dataset, out, threads, facts, steps) -> list:
    """The ``grainlab run`` arguments of one timed process: the first ``steps`` shear steps at
    the full run's sample interval, no frames, no progress bar."""
    displacement = steps * facts["shear_speed"] * facts["dt"]
    samples = max(2, round(facts["shear_samples"] * steps / max(facts["shear_steps"], 1)))
    return ["run", scene_file, "--from", os.path.abspath(dataset), "-o", out, "--threads", str(threads),
            "--set", f"protocol.target_displacement={displacement!r}",
            "--set", f"protocol.shear_samples={samples}", "--set", "protocol.frames=0",
            "--set", "output.frames=0", "-q"]


def time_shear(scene_file, dataset, threads, facts, steps=STEPS, work=None) -> dict:
    """One fresh process: {threads, steps, solver_seconds, steps_per_s, threading_layer}."""
    import netCDF4

    work = work or tempfile.mkdtemp(prefix="grainlab-shear-bench-")
    out = os.path.join(work, f"shear_{threads}.nc")
    for leftover in (out, out + ".parts"):           # the previous round's run of this count
        if os.path.isdir(leftover):
            shutil.rmtree(leftover)
        elif os.path.exists(leftover):
            os.remove(leftover)
    env = dict(os.environ, NUMBA_NUM_THREADS=str(max(threads, 1)))
    proc = subprocess.run([sys.executable, "-m", "grainlab", *run_arguments(scene_file, dataset, out, threads,
                                                                          facts, steps)],
                          env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"the shear process on {threads} thread(s) failed:\n{proc.stderr[-2000:]}")
    with netCDF4.Dataset(out) as d:
        summary = json.loads(d.getncattr("summary"))
        layer = str(d.getncattr("threading_layer"))
        ran = int(d.getncattr("threads"))
    done, seconds = int(summary["steps"]), float(summary["solver_seconds"])
    return {"threads": ran, "steps": done, "solver_seconds": seconds, "steps_per_s": done / seconds,
            "threading_layer": layer}


def run(dataset, threads=(1, 2), rounds=3, steps=STEPS, log=print, timer=time_shear) -> dict:
    """Every thread count once per round, the order reversed every other round; medians, the
    speed-up over the first count and the projected shear-phase wall time of each."""
    facts = dataset_facts(dataset)
    work = tempfile.mkdtemp(prefix="grainlab-shear-bench-")
    scene_file = os.path.join(work, "scene.toml")
    with open(scene_file, "w") as fh:
        fh.write(facts["scene_toml"])
    counts = list(threads)
    res = {str(t): {"rates": []} for t in counts}
    try:
        for r in range(rounds):
            for t in (counts if r % 2 == 0 else counts[::-1]):
                got = timer(scene_file, dataset, t, facts, steps=steps, work=work)
                res[str(t)]["rates"].append(got["steps_per_s"])
                res[str(t)]["threads_ran"] = got["threads"]
                res[str(t)]["threading_layer"] = got["threading_layer"]
                log(f"round {r + 1}/{rounds}: {t} thread(s) {got['steps_per_s']:8.1f} steps/s "
                    f"({got['steps']} steps in {got['solver_seconds']:.1f} s)")
    finally:
        shutil.rmtree(work, ignore_errors=True)     # the scene and the timed runs' datasets
    first = None
    for t in counts:
        entry = res[str(t)]
        entry["median"] = statistics.median(entry["rates"])
        entry["particle_steps_per_s"] = entry["median"] * facts["particles"]
        entry["projected_shear_minutes"] = facts["shear_steps"] / entry["median"] / 60.0
        first = entry["median"] if first is None else first
        entry["speedup"] = entry["median"] / first
    facts.pop("scene_toml")
    from .machine import git_state, machine_info

    info = machine_info()
    return {"dataset": os.path.basename(os.fspath(dataset)), "facts": facts, "threads": counts,
            "rounds": rounds, "steps": steps, "results": res, "git": git_state(),
            "machine": {k: info.get(k) for k in ("cpu_model", "usable_cpus", "numba")}}


def render(out, command) -> str:
    """The result as markdown."""
    f = out["facts"]
    lines = [f"# Thread scaling on a shear state: {out['dataset']}", "",
             f"`{command}`" + (f"; grainlab git {out['git']['revision']}" if out.get("git") else "")
             + (f"; {out['machine']['cpu_model']}, {out['machine']['usable_cpus']} usable cores"
                if out.get("machine") else ""), "",
             f"{f['title']}: {f['particles']} spheres, coordination number {f['coordination_number']:.2f}, "
             f"porosity {f['porosity']:.3f}; the first {out['steps']} of the shear phase's {f['shear_steps']} "
             f"steps (dt = {f['dt']:.4g} s, {f['shear_speed'] * 1e3:.2f} mm/s), from the run's consolidated "
             f"sample, each thread count in a fresh process, {out['rounds']} alternating rounds; "
             "solver time only (compile excluded).", "",
             "| threads | steps/s (median) | M particle-steps/s | speed-up | projected shear phase [min] | rounds [steps/s] |",
             "|---|---|---|---|---|---|"]
    for t in out["threads"]:
        e = out["results"][str(t)]
        rates = ", ".join(f"{r:.1f}" for r in e["rates"])
        ran = e.get("threads_ran", t)
        label = f"{t} ({e.get('threading_layer', '?')}" + (f", ran {ran}" if ran != t else "") + ")"
        lines.append(f"| {label} | {e['median']:.1f} | "
                     f"{e['particle_steps_per_s'] / 1e6:.2f} | {e['speedup']:.2f} | "
                     f"{e['projected_shear_minutes']:.1f} | {rates} |")
    if f.get("recorded_shear_seconds"):
        lines += ["", f"The run itself: {f['recorded_threads']} thread(s), shear phase "
                      f"{f['recorded_shear_seconds'] / 60:.1f} min of wall time (sampling and frames included)."]
    return "\n".join(lines) + "\n"
