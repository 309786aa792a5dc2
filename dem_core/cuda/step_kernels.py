"""The CUDA kernels of one step, composed per ``ContactSpec`` like the CPU pass (``contact.model``).

One thread per particle. The sphere-sphere list is the CPU's half list (partners j > i, rows
sorted by j), kept in fixed-capacity rows ``nbr[i, k]`` with the history of slot
``i * cap + k``; each pair is evaluated once, by the thread of its lower index i, which writes
the pair's force, torque arm term, rolling strength and j's half of the dissipation into the
slot's row of ``pres``. A second kernel gathers, for each particle, its reverse slots (the
pairs where it is j, sorted by i), its own row's sums and its wall contacts, in the order in
which the one-thread CPU pass adds them, then applies the closing kick. Forces are therefore
summed without atomics and in a fixed order. Wall loads are summed with atomics into one row
per thread block (their order within a block is not fixed), then over the blocks in a fixed
order, in two passes. No kernel has a barrier (``syncthreads``).

The physics is not written here: every kernel calls the CPU path's leaf functions
(``contact.pair._make_pair`` for the laws and the ledger increments, ``contact.geometry``,
``contact.normal``, ``integrate._open_chunk`` / ``_close_chunk``, ``integrate.servo_velocities``,
``stepper.wall_loads``), which Numba compiles for the device when a CUDA kernel calls them.
"""
from __future__ import annotations

import math
from functools import lru_cache

from numba import cuda

from ..contact.columns import N_WALLACC
from ..contact.spec import ContactSpec
from ..integrate import _open_chunk, servo_velocities
from ..stepper import wall_loads

from .columns import (BLOCK, F_DISP2, F_OVERFLOW, F_OVERLAP, F_STOP, F_VMAX2, F_WALL2,  # noqa: F401
                      G_APP, G_I, G_J, G_OV, N_FSTAT, N_PDIAG, N_PRES, SIMULATOR_BLOCK, SUM_ROWS)




@lru_cache(maxsize=None)
def build_step_kernels(spec: ContactSpec, n_walls: int):
    """The step's kernels for ``spec`` and a scene of ``n_walls`` walls (the size of the
    per-block wall accumulator); memoised per process."""
    from .gather_kernel import build_gather_kernel
    from .pair_kernel import build_pair_kernel

    NACC = max(1, n_walls * N_WALLACC)

    @cuda.jit
    def k_pre(limits, fstat, dt, mode, normal, velocity, base_velocity, force, elastic_load,
              bias, stiffness, target, relax, max_speed, center, ref_center):
        """The step's opening on one thread: the watchdog's verdict on the previous step (which
        stops everything after it), the servo walls' velocities, the walls' drift and their
        largest displacement since the build."""
        if cuda.grid(1) != 0:
            return
        if not (fstat[F_OVERLAP] <= limits[0]):
            fstat[F_STOP] = 1.0
            return
        if not (fstat[F_VMAX2] <= limits[1] * limits[1]):
            fstat[F_STOP] = 2.0
            return
        fstat[F_DISP2] = 0.0
        fstat[F_VMAX2] = 0.0
        fstat[F_OVERLAP] = 0.0
        servo_velocities(mode, normal, velocity, base_velocity, force, elastic_load, bias,
                         stiffness, target, relax, max_speed, dt)
        worst = 0.0
        for w in range(mode.shape[0]):
            if mode[w] != 0:
                d2 = 0.0
                for k in range(3):
                    center[w, k] += dt * velocity[w, k]
                    d = center[w, k] - ref_center[w, k]
                    d2 += d * d
                if d2 > worst:
                    worst = d2
        fstat[F_WALL2] = worst

    @cuda.jit
    def k_open(fstat, wblock, position, velocity, velocity_pred, spin, spin_pred, force, torque,
               roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position):
        """The opening half kick and drift of one particle (``integrate._open_chunk``); the
        block's row of wall loads cleared for the gather."""
        for c in range(cuda.threadIdx.x, NACC, cuda.blockDim.x):
            wblock[cuda.blockIdx.x, c] = 0.0
        i = cuda.grid(1)
        if i >= position.shape[0] or fstat[F_STOP] != 0.0:
            return
        d2 = _open_chunk(i, i + 1, position, velocity, velocity_pred, spin, spin_pred, force,
                         torque, roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position)
        if not (d2 <= 1e300):
            d2 = math.inf
        cuda.atomic.max(fstat, F_DISP2, d2)

    @cuda.jit
    def k_sum_rows(src, dst, rows):
        """dst[c, col] = the sum of src's rows [c rows, (c + 1) rows) in column col, in order:
        one thread per (c, col), no atomics (the wall loads' sum over blocks, in two passes)."""
        k = cuda.grid(1)
        ncol = src.shape[1]
        c = k // ncol
        col = k % ncol
        if c >= dst.shape[0]:
            return
        s = 0.0
        for row in range(c * rows, min((c + 1) * rows, src.shape[0])):
            s += src[row, col]
        dst[c, col] = s

    @cuda.jit
    def k_wall_loads(acc_wall, dt, velocity, force, force_normal, force_tangential, stiffness,
                     contacts, elastic_load, work, impulse, dissipation):
        """The walls' loads, boundary work and impulse on one thread (``stepper.wall_loads``)."""
        if cuda.grid(1) == 0:
            wall_loads(acc_wall, dt, velocity, force, force_normal, force_tangential, stiffness,
                       contacts, elastic_load, work, impulse, dissipation)

    return {"pre": k_pre, "open": k_open, "pairs": build_pair_kernel(spec), "gather": build_gather_kernel(spec, n_walls),
            "sum_rows": k_sum_rows, "wall_loads": k_wall_loads}

