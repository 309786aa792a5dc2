"""The time split of one step: the step loop's compiled passes called one by one on the live
state with the loop's own arguments (``_pass_args``, the one place to keep in step with
``stepper.build_stepper``), between a snapshot and a restore of the state (``_time_passes``); the
Python-to-Numba dispatch cost of one call; and the cost of writing output (``measure_output``)."""
from __future__ import annotations

import os
import tempfile
import time

import numpy as np

from .states import _set_threads


def _pass_args(sim):
    """Arguments of the compiled passes exactly as ``stepper.build_stepper``'s loop passes them
    on a step between two steps of a call (not a sample or record step): (contact pass, the
    chunk reduction, the fused kick)."""
    P, C, WP, W, K = sim.P, sim.C, sim.WP, sim.W, sim.K
    contact = (P, C, WP, W, K, sim.table, sim.dt, False, False)
    reduction = (K.acc_force, K.acc_torque, K.acc_roll, sim.spec.rolling, K.chunk_lo, K.chunk_hi,
                 K.span_hi)
    fused = (P, K, sim.gravity, sim.dt, sim.spec.rolling)
    return contact, reduction, fused


PASSES = ("contact_pass", "reduce_chunks", "fused_kick")
# the passes of every step of an ``advance`` call but its last (a sample step, which closes on
# its own): the contact pass; "reduce_chunks", the partial reduction the parallel fused kick
# reads (``chunks.reduce_overlaps``; more than one chunk only); "fused_kick", the closing half
# kick of the step and the opening half kick and drift of the next (``integrate.fused_kick``)


def _snapshot(sim) -> list:
    """Copies of every array of the simulation's state (restored in place by ``_restore``)."""
    return [(a, a.copy()) for tup in (sim.P, sim.C, sim.WP, sim.W, sim.K) for a in tup
            if isinstance(a, np.ndarray)]


def _restore(snap) -> None:
    for a, saved in snap:
        a[...] = saved


def _time_passes(sim, n_reps: int) -> dict:
    """Time the step loop's compiled passes one by one on the live state [s per call].

    ``n_reps`` times: the contact pass, the partial chunk reduction (more than one chunk) and
    the fused kick (closing half kick, opening half kick and drift), each called with the step
    loop's own arguments and timed alone. The state
    is snapshotted first and restored afterwards, so the simulation continues exactly where it
    was (the repetitions are not physical steps: no Verlet test, no wall loads).
    """
    from dem_core.chunks import reduce_overlaps
    from dem_core.integrate import fused_kick

    fused = fused_kick(sim.spec.parallel)
    K = sim.K
    clock = time.perf_counter
    times = {p: [] for p in PASSES}
    contact, reduction, kick = _pass_args(sim)
    # the step loop reduces partially only for the parallel kick (``stepper``)
    multi = K.chunk_lo.shape[0] > 1 and sim.spec.parallel
    snap = _snapshot(sim)
    try:
        for _ in range(n_reps):
            t0 = clock()
            sim._contact_pass(*contact)
            t1 = clock()
            if multi:
                reduce_overlaps(*reduction)
            t2 = clock()
            fused(*kick)
            t3 = clock()
            times["contact_pass"].append(t1 - t0)
            times["reduce_chunks"].append(t2 - t1 if multi else 0.0)
            times["fused_kick"].append(t3 - t2)
    finally:
        _restore(snap)
    sim._record_valid = False
    return times


def _dispatch_overhead(reps: int = 2000) -> float:
    """Python-to-Numba call cost of a pass with no work (an empty chunk list) [s]."""
    from dem_core.integrate import opening_kick_drift

    z3 = np.zeros((1, 3))
    z1 = np.zeros(1)
    e = np.zeros(0, np.int64)
    args = (z3, z3, z3, z3, z3, z3, z3, z3, z1, z1, np.zeros(3), 1e-7, z3, e, e, np.zeros(0))
    opening_kick_drift(*args)
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        opening_kick_drift(*args)
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


def measure_output(sim, sample_repeats: int = 64) -> dict:
    """Time ``RunWriter``: creation, sample() (amortised with its flush) and frame() [s]."""
    from dem_core.output import RunWriter

    _set_threads(sim)
    with tempfile.TemporaryDirectory(prefix="grainlab-bench-") as d:
        path = os.path.join(d, "bench.nc")
        t0 = time.perf_counter()
        w = RunWriter(path, sim, buffer=sample_repeats)
        t_create = time.perf_counter() - t0
        sim.advance(1)
        ts = time.perf_counter()
        for _ in range(sample_repeats):
            w.sample("run")
        w.flush()
        t_sample = (time.perf_counter() - ts) / sample_repeats
        t0 = time.perf_counter()
        sim.advance(1, record=True)
        t_record_step = time.perf_counter() - t0
        frames = []
        for _ in range(3):
            t0 = time.perf_counter()
            w.frame("run")
            frames.append(time.perf_counter() - t0)
        w.close()
        size = os.path.getsize(path)
    return {"create_seconds": t_create, "sample_seconds": t_sample,
            "frame_seconds": float(np.median(frames)), "record_step_seconds": t_record_step,
            "file_bytes": size, "samples_written": sample_repeats, "frames_written": 3}
