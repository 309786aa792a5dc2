"""The compiled step loop: one kick-drift-kick step after another until a Verlet list expires
or the watchdog fires (see ``solver`` for the data flow of a step), and the wall loads' sum
with the boundary work by the trapezoid rule.

``build_stepper(spec)`` composes the contact pass of a ``ContactSpec`` with the generic passes,
once per process and spec.
"""
from __future__ import annotations

import math
from functools import lru_cache

from numba import njit

from ._config import KERNEL, LEAF
from .contact.columns import D_I, D_J, D_MAX_OVERLAP, W_DISS, W_FEL, W_FN, W_FT, W_K, W_NC
from .contact.model import build_contact_pass
from .contact.spec import ContactSpec
from .chunks import gather_owned, reduce_chunks, reduce_overlaps
from .integrate import K_IMAX, K_ROLL, K_VMAX2, fused_kick, integrators, servo_velocities

STATUS_OK, STATUS_REBUILD, STATUS_OVERLAP, STATUS_SPEED = 0, 1, 2, 3


@lru_cache(maxsize=None)
def build_stepper(spec: ContactSpec):
    """The compiled step loop for ``spec`` (memoised per process)."""
    contact_pass = build_contact_pass(spec)
    opening_kick_drift, closing_kick = integrators(spec.parallel)
    fused = fused_kick(spec.parallel)
    ROLLING = spec.rolling
    PARALLEL = spec.parallel

    @njit(**KERNEL)
    def advance(n_steps, resume, sample_last, record_last, dt, gravity, skin, limits, table,
                P, C, WP, W, K):
        """Run up to n_steps steps. Returns (status, steps completed).

        STATUS_REBUILD: the Verlet list expired after the drift of step ``steps``; the caller
        rebuilds and calls again with ``resume=True`` to finish that step.
        STATUS_OVERLAP / STATUS_SPEED: the watchdog fired; ``K.out`` holds [status, step,
        particle i, partner j (-1-w for wall w), value].
        """
        n_chunks = K.chunk_lo.shape[0]
        # the closing kick of step s and the opening kick of step s + 1 run as one pass
        # (``fused``) except on the call's last step, whose state is handed back closed
        opened = resume
        for s in range(n_steps):
            if not opened:
                servo_velocities(W.mode, W.normal, W.velocity, W.base_velocity, W.force,
                                 W.elastic_load, W.servo_bias, W.stiffness, W.target, W.relax,
                                 W.max_speed, dt)
                opening_kick_drift(P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred,
                                   P.force, P.torque, P.roll_torque, P.inv_mass, P.inv_inertia,
                                   gravity, dt, P.ref_position, K.chunk_lo, K.chunk_hi, K.disp)
                if _move_walls_expired(K.disp, W, dt, skin):
                    K.out[1] = s
                    return STATUS_REBUILD, s
            opened = False
            sample = sample_last and s == n_steps - 1
            record = record_last and s == n_steps - 1
            contact_pass(P, C, WP, W, K, table, dt, sample, record)
            _wall_loads(W, K.acc_wall, dt)
            worst_ov = 0.0
            wi = -1
            wj = -1
            for c in range(n_chunks):
                if not (K.diag[c, D_MAX_OVERLAP] <= worst_ov):
                    worst_ov = K.diag[c, D_MAX_OVERLAP]
                    wi = int(K.diag[c, D_I])
                    wj = int(K.diag[c, D_J])
            fuse = s < n_steps - 1 and worst_ov <= limits[0]
            if fuse:
                # the parallel fused kick reads each chunk's own accumulators: only the
                # particles that two chunks wrote to are summed (``chunks``); the serial one
                # reads the particles' arrays (one chunk, whatever the caller built)
                if n_chunks > 1:
                    if PARALLEL:
                        reduce_overlaps(K.acc_force, K.acc_torque, K.acc_roll, ROLLING,
                                        K.chunk_lo, K.chunk_hi, K.span_hi)
                    else:
                        reduce_chunks(K.acc_force, K.acc_torque, K.acc_roll, ROLLING, K.chunk_lo,
                                      K.span_hi)
                fused(P, K, gravity, dt, ROLLING)
            else:
                if n_chunks > 1:
                    reduce_chunks(K.acc_force, K.acc_torque, K.acc_roll, ROLLING, K.chunk_lo,
                                  K.span_hi)
                closing_kick(P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
                             P.roll_strength, P.mass, P.inv_mass, P.inertia, P.inv_inertia,
                             gravity, dt, ROLLING, False, sample, K.chunk_lo, K.chunk_hi, K.kin,
                             K.dissipation)
            vmax2 = 0.0
            imax = -1
            for c in range(n_chunks):
                if ROLLING:
                    K.glob[0] += K.kin[c, K_ROLL]
                if not (K.kin[c, K_VMAX2] <= vmax2):
                    vmax2 = K.kin[c, K_VMAX2]
                    imax = int(K.kin[c, K_IMAX])
            if not (worst_ov <= limits[0]):
                K.out[0] = STATUS_OVERLAP
                K.out[1] = s
                K.out[2] = wi
                K.out[3] = wj
                K.out[4] = worst_ov
                return STATUS_OVERLAP, s + 1
            if not (vmax2 <= limits[1] * limits[1]):
                if fuse:
                    # hand back the state of this step: undo the next step's opening half
                    if n_chunks > 1 and PARALLEL:
                        gather_owned(K.acc_force, K.acc_torque, K.acc_roll, ROLLING, K.chunk_lo,
                                     K.chunk_hi)
                    _unopen(P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
                            P.inv_mass, P.inv_inertia, gravity, dt)
                K.out[0] = STATUS_SPEED
                K.out[1] = s
                K.out[2] = imax
                K.out[3] = -1
                K.out[4] = math.sqrt(vmax2) if vmax2 == vmax2 else vmax2
                return STATUS_SPEED, s + 1
            if fuse:
                # the opening half of step s + 1 is done: the servo, the walls' drift and the
                # Verlet list's test that belong to it
                servo_velocities(W.mode, W.normal, W.velocity, W.base_velocity, W.force,
                                 W.elastic_load, W.servo_bias, W.stiffness, W.target, W.relax,
                                 W.max_speed, dt)
                if _move_walls_expired(K.disp, W, dt, skin):
                    if n_chunks > 1 and PARALLEL:
                        gather_owned(K.acc_force, K.acc_torque, K.acc_roll, ROLLING, K.chunk_lo,
                                     K.chunk_hi)
                    K.out[1] = s + 1
                    return STATUS_REBUILD, s + 1
                opened = True
        return STATUS_OK, n_steps

    return advance


@njit(**LEAF)
def _move_walls_expired(disp, W, dt, skin):
    """Drift the moving walls by a step; whether the Verlet lists expired (a sphere moved half
    the skin since the last build, or a sphere and a wall together the whole skin)."""
    worst = 0.0
    for c in range(disp.shape[0]):
        d = disp[c]
        if not (d <= worst):
            worst = d
    worst = math.sqrt(worst)
    wall_worst = 0.0
    for w in range(W.center.shape[0]):
        if W.mode[w] != 0:
            d2 = 0.0
            for k in range(3):
                W.center[w, k] += dt * W.velocity[w, k]
                d = W.center[w, k] - W.ref_center[w, k]
                d2 += d * d
            if d2 > wall_worst:
                wall_worst = d2
    wall_worst = math.sqrt(wall_worst)
    return not (2.0 * worst <= skin and worst + wall_worst <= skin)


@njit(**LEAF)
def _unopen(position, velocity, spin, force, torque, roll_torque, inv_mass, inv_inertia, gravity,
            dt):
    """Undo an opening half kick and drift (x -= dt v; v -= dt/2 a; the same for spins), to
    within a rounding: the state a watchdog stop hands back after a fused kick."""
    half = 0.5 * dt
    for i in range(position.shape[0]):
        for k in range(3):
            position[i, k] -= dt * velocity[i, k]
            velocity[i, k] -= half * (force[i, k] * inv_mass[i] + gravity[k])
            spin[i, k] -= half * (torque[i, k] + roll_torque[i, k]) * inv_inertia[i]


@njit(**KERNEL)
def _wall_loads(W, acc_wall, dt):
    """Sum the chunks' wall loads; boundary work and impulse of [n, n+1] (``wall_loads``)."""
    wall_loads(acc_wall, dt, W.velocity, W.force, W.force_normal, W.force_tangential, W.stiffness,
               W.contacts, W.elastic_load, W.work, W.impulse, W.dissipation)


@njit(**LEAF)
def wall_loads(acc_wall, dt, velocity, force, force_normal, force_tangential, stiffness, contacts,
               elastic_load, work_done, impulse, dissipation):
    """Sum the chunks' wall loads; boundary work and impulse of [n, n+1] by the trapezoid rule.

    The velocity-Verlet kicks change the particles' momentum by exactly the trapezoid of the
    forces, so the summed wall impulses equal the change of total momentum (minus gravity) to
    round-off. One definition for both backends: the CUDA step calls it on one device thread.
    """
    n_chunks = acc_wall.shape[0]
    for w in range(force.shape[0]):
        k_sum = 0.0
        n_c = 0.0
        for k in range(3):
            fn = 0.0
            ft = 0.0
            for c in range(n_chunks):
                fn += acc_wall[c, w, W_FN + k]
                ft += acc_wall[c, w, W_FT + k]
            force_normal[w, k] = fn
            force_tangential[w, k] = ft
        f_el = 0.0
        for c in range(n_chunks):
            k_sum += acc_wall[c, w, W_K]
            n_c += acc_wall[c, w, W_NC]
            f_el += acc_wall[c, w, W_FEL]
        stiffness[w] = k_sum
        contacts[w] = n_c
        elastic_load[w] = f_el
        work = 0.0
        for k in range(3):
            f_new = force_normal[w, k] + force_tangential[w, k]
            work += 0.5 * (force[w, k] + f_new) * velocity[w, k] * dt
            impulse[w, k] += 0.5 * (force[w, k] + f_new) * dt
            force[w, k] = f_new
        work_done[w] += work
        for k in range(dissipation.shape[1]):
            d = 0.0
            for c in range(n_chunks):
                d += acc_wall[c, w, W_DISS + k]
            dissipation[w, k] += d
