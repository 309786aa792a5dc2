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
    on a non-sample, non-record step: (contact pass, opening kick-drift, closing kick)."""
    P, C, WP, W, K = sim.P, sim.C, sim.WP, sim.W, sim.K
    contact = (P, C, WP, W, K, sim.table, sim.dt, False, False)
    opening = (P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred, P.force, P.torque,
               P.roll_torque, P.inv_mass, P.inv_inertia, sim.gravity, sim.dt, P.ref_position,
               K.chunk_lo, K.chunk_hi, K.disp)
    closing = (P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
               P.roll_strength, P.mass, P.inv_mass, P.inertia, P.inv_inertia, sim.gravity,
               sim.dt, sim.spec.rolling, False, False, K.chunk_lo, K.chunk_hi, K.kin,
               K.dissipation)
    return contact, opening, closing


PASSES = ("opening_kick_drift", "contact_pass", "reduce_chunks", "closing_kick")
# ("reduce_chunks" times the reduction of a step that a fused kick closes, every step of a
# call but its last: ``chunks.reduce_overlaps``, the partial reduction the fused kick reads)


def _snapshot(sim) -> list:
    """Copies of every array of the simulation's state (restored in place by ``_restore``)."""
    return [(a, a.copy()) for tup in (sim.P, sim.C, sim.WP, sim.W, sim.K) for a in tup
            if isinstance(a, np.ndarray)]


def _restore(snap) -> None:
    for a, saved in snap:
        a[...] = saved


def _time_passes(sim, n_reps: int) -> dict:
    """Time the step loop's compiled passes one by one on the live state [s per call].

    ``n_reps`` times: opening kick-drift, contact pass, chunk reduction (more than one chunk),
    closing kick, each called with the step loop's own arguments and timed alone. The state
    is snapshotted first and restored afterwards, so the simulation continues exactly where it
    was (the repetitions are not physical steps: no Verlet test, no wall loads).
    """
    from dem_core.chunks import reduce_overlaps
    from dem_core.integrate import integrators

    opening_kick_drift, closing_kick = integrators(sim.spec.parallel)

    K = sim.K
    clock = time.perf_counter
    times = {p: [] for p in PASSES}
    contact, opening, closing = _pass_args(sim)
    multi = K.chunk_lo.shape[0] > 1
    rolling = sim.spec.rolling
    snap = _snapshot(sim)
    try:
        for _ in range(n_reps):
            t0 = clock()
            opening_kick_drift(*opening)
            t1 = clock()
            sim._contact_pass(*contact)
            t2 = clock()
            if multi:
                reduce_overlaps(K.acc_force, K.acc_torque, K.acc_roll, rolling, K.chunk_lo,
                                K.chunk_hi, K.span_hi)
            t3 = clock()
            closing_kick(*closing)
            t4 = clock()
            times["opening_kick_drift"].append(t1 - t0)
            times["contact_pass"].append(t2 - t1)
            times["reduce_chunks"].append(t3 - t2 if multi else 0.0)
            times["closing_kick"].append(t4 - t3)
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
