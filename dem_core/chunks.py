"""The per-thread chunk accumulators of the contact pass and their reduction.

The contact pass splits the particles into chunks of consecutive (spatially ordered) particles,
one per thread; each chunk sums its pairs' forces, torques and rolling strengths into its own
arrays (``state.Work.acc_force``, ``acc_torque``, ``acc_roll``), for its particles and for the
partners j > i of its pairs, which reach a little past its end (``span_hi``). Chunk 0's arrays
are the particles' own (``state.Particles.force``, ``torque``, ``roll_strength``).

Two reductions: ``reduce_chunks`` sums every chunk into chunk 0 (a step whose state is handed
back or sampled, and the initial forces); ``reduce_overlaps`` completes each chunk's arrays for
its own particles only, for the fused kick, which reads them there (the other steps of a call),
and ``gather_owned`` turns that into the first form when a call stops after such a step.
"""
from __future__ import annotations

from numba import njit, prange

from ._config import LEAF

_PAR = dict(LEAF, parallel=True)


@njit(**_PAR)
def reduce_chunks(acc_force, acc_torque, acc_roll, rolling, chunk_lo, span_hi):
    """Sum the per-chunk private accumulators into chunk 0, in chunk order (deterministic).

    Chunk c wrote (and zeroed) only the particles [chunk_lo[c], span_hi[c]); entries outside
    that span are stale and are skipped. Particles below chunk_lo[1] belong to chunk 0 alone.
    """
    n_chunks = acc_force.shape[0]
    n = acc_force.shape[1]
    if n_chunks < 2:
        return
    span0 = span_hi[0]
    for i in prange(chunk_lo[1], n):
        if i >= span0:
            for k in range(3):
                acc_force[0, i, k] = 0.0
                acc_torque[0, i, k] = 0.0
            if rolling:
                acc_roll[0, i] = 0.0
        for c in range(1, n_chunks):
            if i >= chunk_lo[c] and i < span_hi[c]:
                for k in range(3):
                    acc_force[0, i, k] += acc_force[c, i, k]
                    acc_torque[0, i, k] += acc_torque[c, i, k]
                if rolling:
                    acc_roll[0, i] += acc_roll[c, i]


@njit(**LEAF)
def reduce_overlaps(acc_force, acc_torque, acc_roll, rolling, chunk_lo, chunk_hi, span_hi):
    """The chunk reduction of a step that the fused kick closes: each chunk's accumulators are
    completed for its own particles, in place, and only where an earlier chunk's pairs wrote
    too (their partners j > i reach a little past the chunk's start: a few hundred particles
    against the n (1 - 1/chunks) that ``reduce_chunks`` sums into chunk 0). The sums are those of
    ``reduce_chunks``, in the same order, so the two are the same bit for bit; serial, since
    the work is too small for a parallel region. ``gather_owned`` then makes the particles'
    arrays (chunk 0's) whole again when a call hands its state back after a fused kick."""
    n_chunks = acc_force.shape[0]
    reach = span_hi[0]
    for c in range(1, n_chunks):
        top = reach if reach < chunk_hi[c] else chunk_hi[c]
        for i in range(chunk_lo[c], top):
            for k in range(3):
                f = acc_force[0, i, k] if i < span_hi[0] else 0.0
                q = acc_torque[0, i, k] if i < span_hi[0] else 0.0
                for b in range(1, c + 1):
                    if i < span_hi[b]:
                        f += acc_force[b, i, k]
                        q += acc_torque[b, i, k]
                acc_force[c, i, k] = f
                acc_torque[c, i, k] = q
            if rolling:
                s = acc_roll[0, i] if i < span_hi[0] else 0.0
                for b in range(1, c + 1):
                    if i < span_hi[b]:
                        s += acc_roll[b, i]
                acc_roll[c, i] = s
        if span_hi[c] > reach:
            reach = span_hi[c]


@njit(**LEAF)
def gather_owned(acc_force, acc_torque, acc_roll, rolling, chunk_lo, chunk_hi):
    """Copy each chunk's completed accumulators of its own particles (``reduce_overlaps``) into
    chunk 0's, which are the particles' force, torque and rolling-strength arrays."""
    for c in range(1, acc_force.shape[0]):
        for i in range(chunk_lo[c], chunk_hi[c]):
            for k in range(3):
                acc_force[0, i, k] = acc_force[c, i, k]
                acc_torque[0, i, k] = acc_torque[c, i, k]
            if rolling:
                acc_roll[0, i] = acc_roll[c, i]
