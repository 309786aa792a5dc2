"""Interruption trials: send SIGINT, SIGTERM or SIGKILL to a running ``grainlab run`` at a
random instant, then read what it left with xarray and netCDF4.

``python tests/interrupt_trials.py --trials 20`` runs 20 trials per signal and prints the
counts (``test_interruptions.py`` runs a few of them in ``make test``). A trial passes when the
dataset opens with both readers, its ``run_status`` names what happened, and every sample and
frame it holds is identical to the same sample or frame of an uninterrupted run of the same
scene, with no frame missing up to its last sample.
"""
from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np

SCENE = """
[scene]
title = "interruption trial: 400 spheres in a box, frames every 1 % of the run"
[simulation]
duration = 0.05
courant = 0.15
[output]
samples = 400
frames = 100
[model]
tangential = "none"
[[materials]]
name = "glass"
density = 2500.0
young_modulus = 5.0e7
poisson_ratio = 0.25
[[materials]]
name = "rigid"
rigid = true
[particles]
material = "glass"
generate = { kind = "lattice", count = 400, radius = 0.001, lower = [0.0, 0.0, 0.0], upper = [0.02, 0.02, 0.02], seed = 3 }
[box]
lower = [0.0, 0.0, 0.0]
upper = [0.02, 0.02, 0.02]
material = "rigid"
"""

EXPECT = {signal.SIGINT: (130, "interrupted at step"), signal.SIGTERM: (143, "terminated (SIGTERM) at step"),
          signal.SIGKILL: (-signal.SIGKILL, "killed at step")}
COMPARED = ("time", "step", "energy_kinetic_translational", "energy_elastic_normal", "wall_work")
FRAME_VARS = ("frame_time", "position", "velocity", "contact_count")


def _default_signals():
    # a child inherits ignored signals (a background job ignores SIGINT): start it as a user's
    # shell would, with SIGINT and SIGTERM at their defaults
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def grainlab(args, **kw):
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    return subprocess.Popen([sys.executable, "-m", "grainlab", *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=_default_signals, **kw)


def reference(folder, in_process=False) -> str:
    """The uninterrupted run of the scene, ``grainlab run`` in a process of its own, or with
    ``in_process`` in this one (the same command through ``grainlab.cli.main``: the test suite's
    way, which shares this process's compiled kernels instead of compiling them once more; the
    400 spheres run on one thread either way, so the trials compare bit for bit)."""
    scene = os.path.join(folder, "trial.toml")
    with open(scene, "w") as fh:
        fh.write(SCENE)
    ref = os.path.join(folder, "reference.nc")
    if in_process:
        from grainlab.cli import main

        if main(["run", scene, "-o", ref, "-q"]) != 0:
            raise RuntimeError("reference run failed")
        return scene
    p = grainlab(["run", scene, "-o", ref, "-q"])
    out, err = p.communicate(timeout=600)
    if p.returncode != 0:
        raise RuntimeError(f"reference run failed: {err}")
    return scene


def trial(folder, scene, sig, rng, k) -> tuple:
    """One interruption; returns (passed, message)."""
    import netCDF4

    from dem_core.output import open_run

    out = os.path.join(folder, f"trial-{sig.name}-{k}.nc")
    p = grainlab(["run", scene, "-o", out, "-q"])
    log = out + ".parts/time.bin"
    layout = out + ".parts/time.json"
    # the signal goes at a random sample of the 400, so that it always lands mid-run
    target = rng.randint(3, 380)
    t0 = time.time()
    size = None
    while True:
        if size is None and os.path.exists(layout):
            from dem_core.parts import read_time_log

            size = read_time_log(out + ".parts").dtype.itemsize
        if size and os.path.exists(log) and os.path.getsize(log) >= target * size:
            break
        if p.poll() is not None or time.time() - t0 > 300:
            return False, f"the run ended before sample {target} ({p.poll()})"
        time.sleep(0.005)
    time.sleep(rng.uniform(0.0, 0.01))
    p.send_signal(sig)
    try:
        _, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        return False, "hang after the signal"
    code, status = EXPECT[sig]
    try:
        ds = open_run(out)
        with netCDF4.Dataset(out) as nc:
            for name, v in nc.variables.items():
                v[...]                                   # every variable reads
    except Exception as exc:  # noqa: BLE001 - a trial reports, it does not raise
        return False, f"unreadable (exit status {p.returncode}): {type(exc).__name__}: {exc}"
    ref = open_run(os.path.join(folder, "reference.nc"))
    n, m = ds.sizes["time"], ds.sizes["frame"]
    finished = ds.attrs["run_status"] == "complete"
    if finished:
        # the signal came after the dataset was closed (the process was exiting): it must be whole
        if (n, m) != (ref.sizes["time"], ref.sizes["frame"]):
            return False, f"'complete' with {n} samples and {m} frames, the run has {ref.sizes['time']} and {ref.sizes['frame']}"
    elif p.returncode != code:
        return False, f"exit status {p.returncode}, expected {code}: {err[-300:]}"
    elif not str(ds.attrs["run_status"]).startswith(status):
        return False, f"run_status {ds.attrs['run_status']!r}"
    for name in COMPARED:
        if not np.array_equal(ds[name].values, ref[name].values[:n]):
            return False, f"sample values of {name} differ from the uninterrupted run"
    for name in FRAME_VARS:
        if not np.array_equal(ds[name].values, ref[name].values[:m]):
            return False, f"frame values of {name} differ from the uninterrupted run"
    last = int(ds["step"].values[-1]) if n else -1
    due = int(np.count_nonzero(ref["frame_step"].values < last))
    if m < due:
        return False, f"{due - m} frame(s) before the last sample (step {last}) are missing"
    if finished:
        return True, (f"finished before the signal (not counted as an interruption; sent at sample {target}, "
                      f"exit status {p.returncode})")
    return True, f"{n} samples, {m} frames, status {ds.attrs['run_status'][:40]}"


def run_trials(folder, trials, signals=(signal.SIGINT, signal.SIGTERM, signal.SIGKILL), seed=0, log=print,
               reference_in_process=False):
    rng = random.Random(seed)
    scene = reference(folder, in_process=reference_in_process)
    counts = {}
    for sig in signals:
        ok = fin = 0
        for k in range(trials):
            passed, msg = trial(folder, scene, sig, rng, k)
            fin += msg.startswith("finished")
            ok += passed
            log(f"{sig.name} {k}: {'pass' if passed else 'FAIL'}: {msg}")
        counts[sig.name] = {"trials": trials, "passed": ok, "finished_first": fin}
    return counts


if __name__ == "__main__":
    import tempfile

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="grainlab-interrupt-") as d:
        counts = run_trials(d, a.trials, seed=a.seed)
    for name, c in counts.items():
        print(f"{name}: {c['passed']} of {c['trials']} passed ({c['finished_first']} finished before the signal)")
    sys.exit(0 if all(c["passed"] == c["trials"] for c in counts.values()) else 1)
