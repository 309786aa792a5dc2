"""Second-order explicit time integration and the time step.

Velocity Verlet in kick-drift-kick form (Swope et al. 1982):

    v(n+1/2) = v(n) + dt/2 a(n);  x(n+1) = x(n) + dt v(n+1/2);  forces at x(n+1);
    v(n+1)   = v(n+1/2) + dt/2 a(n+1)

Velocity-dependent forces at t(n+1) need v(n+1), which the scheme knows only after the forces.
They use the predictor v_pred = v(n+1/2) + dt/2 a(n) = v(n+1) + O(dt^2), which keeps the scheme
second order with damping (a lagged v(n+1/2) would make it first order). The relative
displacement of a contact over a step is exactly v(n+1/2) dt, so the tangential springs are
incremented with v(n+1/2).

The time step and its two rules are in ``time_step``.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import ledger as _ledger
from ._config import KERNEL, LEAF
from .contact.rolling import rolling_projection

# the closing kick's per-chunk sums (state.Work.kin): the kinetic and potential terms where the
# term table keeps them, then the step's rolling-friction dissipation, the largest v^2 and its
# particle; the per-particle rolling column of the energy maps
K_EKT, K_EKR, K_EPOT = (_ledger.BY_NAME[t].source[1] for t in (_ledger.E_KT, _ledger.E_KR, _ledger.E_P))
K_ROLL, K_VMAX2, K_IMAX = 3, 4, 5
N_KIN = 6
PP_ROLL = _ledger.PARTICLE_DISSIPATION.index(_ledger.D_R)

_PAR = dict(LEAF, parallel=True)


@njit(**LEAF)
def _open_chunk(lo, hi, position, velocity, velocity_pred, spin, spin_pred, force, torque,
                roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position):
    """The opening half kick and drift of particles [lo, hi); their largest squared
    displacement since the last neighbour build."""
    half = 0.5 * dt
    worst = 0.0
    # uint32 particle indices, as in the contact pass (no negative-index wraparound per access)
    for i_s in range(lo, hi):
        i = np.uint32(i_s)
        im = inv_mass[i]
        ii = inv_inertia[i]
        d2 = 0.0
        for k in range(3):
            a = force[i, k] * im + gravity[k]
            v = velocity[i, k] + half * a
            velocity[i, k] = v
            x = position[i, k] + dt * v
            position[i, k] = x
            velocity_pred[i, k] = v + half * a
            alpha = (torque[i, k] + roll_torque[i, k]) * ii
            w = spin[i, k] + half * alpha
            spin[i, k] = w
            spin_pred[i, k] = w + half * alpha
            d = x - ref_position[i, k]
            d2 += d * d
        if not (d2 <= worst):
            worst = d2
    return worst


@njit(**_PAR)
def opening_kick_drift(position, velocity, velocity_pred, spin, spin_pred, force, torque,
                       roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position,
                       chunk_lo, chunk_hi, partial):
    """v += dt/2 a; x += dt v; v_pred = v + dt/2 a (and the same for spins), one chunk per thread.

    ``partial[c]`` receives the largest squared displacement since the last neighbour build in
    chunk c (the Verlet-list validity test).
    """
    for c in prange(chunk_lo.shape[0]):
        partial[c] = _open_chunk(chunk_lo[c], chunk_hi[c], position, velocity, velocity_pred, spin,
                                 spin_pred, force, torque, roll_torque, inv_mass, inv_inertia,
                                 gravity, dt, ref_position)


@njit(**LEAF)
def opening_kick_drift_serial(position, velocity, velocity_pred, spin, spin_pred, force, torque,
                              roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position,
                              chunk_lo, chunk_hi, partial):
    """``opening_kick_drift`` without a parallel region (one-thread step loops)."""
    for c in range(chunk_lo.shape[0]):
        partial[c] = _open_chunk(chunk_lo[c], chunk_hi[c], position, velocity, velocity_pred, spin,
                                 spin_pred, force, torque, roll_torque, inv_mass, inv_inertia,
                                 gravity, dt, ref_position)


@njit(**LEAF)
def _rolling_step(i, spin, torque, roll_torque, roll_strength, inertia, ii, dt, initial,
                  dissipation):
    """Particle i's rolling-friction torque at the step's end (the projection of its full-step
    spin, ``contact.rolling``), stored in ``roll_torque``; returns the work of the rolling
    torques over the step (zero on the ``initial`` call), booked into i's share too [J]."""
    wtx = spin[i, 0] + dt * torque[i, 0] * ii
    wty = spin[i, 1] + dt * torque[i, 1] * ii
    wtz = spin[i, 2] + dt * torque[i, 2] * ii
    _, _, _, mx, my, mz = rolling_projection(wtx, wty, wtz, roll_strength[i], inertia[i], dt)
    d = 0.0
    if not initial:
        d = -0.5 * ((roll_torque[i, 0] + mx) * spin[i, 0]
                    + (roll_torque[i, 1] + my) * spin[i, 1]
                    + (roll_torque[i, 2] + mz) * spin[i, 2]) * dt
        dissipation[0, i, PP_ROLL] += d
    roll_torque[i, 0] = mx
    roll_torque[i, 1] = my
    roll_torque[i, 2] = mz
    return d


@njit(**LEAF)
def _close_chunk(c, position, velocity, spin, force, torque, roll_torque, roll_strength, mass,
                 inv_mass, inertia, inv_inertia, gravity, dt, rolling, initial, sample,
                 chunk_lo, chunk_hi, partial, dissipation):
    """The closing half kick of chunk c's particles (see ``closing_kick``)."""
    half = 0.5 * dt
    ekt = 0.0
    ekr = 0.0
    epot = 0.0
    d_roll = 0.0
    vmax2 = 0.0
    imax = -1
    for i_s in range(chunk_lo[c], chunk_hi[c]):
        i = np.uint32(i_s)
        im = inv_mass[i]
        ii = inv_inertia[i]
        if rolling:
            d_roll += _rolling_step(i, spin, torque, roll_torque, roll_strength, inertia, ii, dt,
                                    initial, dissipation)
        if not initial:
            for k in range(3):
                velocity[i, k] += half * (force[i, k] * im + gravity[k])
                spin[i, k] += half * (torque[i, k] + roll_torque[i, k]) * ii
        v2 = velocity[i, 0] ** 2 + velocity[i, 1] ** 2 + velocity[i, 2] ** 2
        if not (v2 <= vmax2):
            vmax2 = v2
            imax = i
        if sample:
            ekt += 0.5 * mass[i] * v2
            ekr += 0.5 * inertia[i] * (spin[i, 0] ** 2 + spin[i, 1] ** 2 + spin[i, 2] ** 2)
            epot -= mass[i] * (gravity[0] * position[i, 0] + gravity[1] * position[i, 1]
                               + gravity[2] * position[i, 2])
    partial[c, K_EKT] = ekt
    partial[c, K_EKR] = ekr
    partial[c, K_EPOT] = epot
    partial[c, K_ROLL] = d_roll
    partial[c, K_VMAX2] = vmax2
    partial[c, K_IMAX] = imax


@njit(**_PAR)
def closing_kick(position, velocity, spin, force, torque, roll_torque, roll_strength, mass,
                 inv_mass, inertia, inv_inertia, gravity, dt, rolling, initial, sample,
                 chunk_lo, chunk_hi, partial, dissipation):
    """v(n+1) = v(n+1/2) + dt/2 a(n+1); rolling friction; sums for the ledger.

    Rolling friction acts as a projection of the full-step spin omega(n+1/2) + dt T/I (see
    ``contact.rolling``); the torque that projection implies is ``roll_torque``, used in both
    half kicks around t(n+1). Its work over [t(n), t(n+1)] is the trapezoid
    -1/2 (M(n) + M(n+1)) . omega(n+1/2) dt, consistent with the kinetic energy at whole steps.

    ``partial[c]`` receives [E_kt, E_kr, -sum m g.x, rolling dissipation, max speed^2, argmax].
    On the ``initial`` call (t = 0, no step taken yet) velocities are left as they are.
    """
    for c in prange(chunk_lo.shape[0]):
        _close_chunk(c, position, velocity, spin, force, torque, roll_torque, roll_strength, mass,
                     inv_mass, inertia, inv_inertia, gravity, dt, rolling, initial, sample,
                     chunk_lo, chunk_hi, partial, dissipation)


@njit(**LEAF)
def closing_kick_serial(position, velocity, spin, force, torque, roll_torque, roll_strength, mass,
                        inv_mass, inertia, inv_inertia, gravity, dt, rolling, initial, sample,
                        chunk_lo, chunk_hi, partial, dissipation):
    """``closing_kick`` without a parallel region (one-thread step loops)."""
    for c in range(chunk_lo.shape[0]):
        _close_chunk(c, position, velocity, spin, force, torque, roll_torque, roll_strength, mass,
                     inv_mass, inertia, inv_inertia, gravity, dt, rolling, initial, sample,
                     chunk_lo, chunk_hi, partial, dissipation)


@njit(**LEAF)
def _close_open_chunk(c, position, velocity, velocity_pred, spin, spin_pred, force, torque,
                      roll_torque, roll_strength, inv_mass, inertia, inv_inertia, gravity, dt,
                      rolling, ref_position, chunk_lo, chunk_hi, partial, disp, dissipation):
    """The closing half kick of a step and the opening half kick and drift of the next, in one
    sweep over chunk c's particles (the same arithmetic as ``_close_chunk`` then
    ``_open_chunk``; no sample sums: a sample step closes on its own)."""
    half = 0.5 * dt
    d_roll = 0.0
    vmax2 = 0.0
    imax = -1
    worst = 0.0
    # flat views, index 3 i + k (no row stride kept per array; spin and the rolling torque keep
    # their (n, 3) form for the rolling step)
    x_f, v_f, vp_f = position.reshape(-1), velocity.reshape(-1), velocity_pred.reshape(-1)
    w_f, wp_f, rt_f = spin.reshape(-1), spin_pred.reshape(-1), roll_torque.reshape(-1)
    f_f, t_f, ref_f = force.reshape(-1), torque.reshape(-1), ref_position.reshape(-1)
    for i_s in range(chunk_lo[c], chunk_hi[c]):
        i = np.uint32(i_s)
        i3 = 3 * i
        im = inv_mass[i]
        ii = inv_inertia[i]
        if rolling:
            d_roll += _rolling_step(i, spin, torque, roll_torque, roll_strength, inertia, ii, dt,
                                    False, dissipation)
        v2 = 0.0
        d2 = 0.0
        for k in range(3):
            a = f_f[i3 + k] * im + gravity[k]
            # (0.5 a) dt is half * a bit for bit, but a distinct expression: LLVM then fuses
            # this product into the addition as it does in ``_close_chunk`` (a shared product
            # would be rounded first)
            v_full = v_f[i3 + k] + (0.5 * a) * dt
            v2 += v_full * v_full
            v = v_full + half * a
            v_f[i3 + k] = v
            x = x_f[i3 + k] + dt * v
            x_f[i3 + k] = x
            vp_f[i3 + k] = v + half * a
            w_full = w_f[i3 + k] + half * (t_f[i3 + k] + rt_f[i3 + k]) * ii
            alpha = (t_f[i3 + k] + rt_f[i3 + k]) * ii
            w = w_full + half * alpha
            w_f[i3 + k] = w
            wp_f[i3 + k] = w + half * alpha
            dd = x - ref_f[i3 + k]
            d2 += dd * dd
        if not (v2 <= vmax2):
            vmax2 = v2
            imax = i
        if not (d2 <= worst):
            worst = d2
    partial[c, K_ROLL] = d_roll
    partial[c, K_VMAX2] = vmax2
    partial[c, K_IMAX] = imax
    disp[c] = worst


@njit(**_PAR)
def closing_opening_kick(position, velocity, velocity_pred, spin, spin_pred, acc_force,
                         acc_torque, roll_torque, acc_roll, inv_mass, inertia, inv_inertia,
                         gravity, dt, rolling, ref_position, chunk_lo, chunk_hi, partial, disp,
                         dissipation):
    """``closing_kick`` of step n (no sample) fused with ``opening_kick_drift`` of step n + 1:
    one parallel region and one pass over the particle arrays instead of two. Takes the
    per-chunk accumulators (``state.Work``), not the particles' force arrays: each chunk reads
    its own, so the step needs only ``reduce_overlaps``, not the full ``reduce_chunks``."""
    for c in prange(chunk_lo.shape[0]):
        _close_open_chunk(c, position, velocity, velocity_pred, spin, spin_pred, acc_force[c],
                          acc_torque[c], roll_torque, acc_roll[c], inv_mass, inertia,
                          inv_inertia, gravity, dt, rolling, ref_position, chunk_lo, chunk_hi,
                          partial, disp, dissipation)


@njit(**LEAF)
def closing_opening_kick_serial(position, velocity, velocity_pred, spin, spin_pred, force, torque,
                                roll_torque, roll_strength, inv_mass, inertia, inv_inertia,
                                gravity, dt, rolling, ref_position, chunk_lo, chunk_hi, partial,
                                disp, dissipation):
    """``closing_opening_kick`` without a parallel region, for one chunk: it takes the
    particles' force arrays (chunk 0's accumulators) themselves."""
    for c in range(chunk_lo.shape[0]):
        _close_open_chunk(c, position, velocity, velocity_pred, spin, spin_pred, force, torque,
                          roll_torque, roll_strength, inv_mass, inertia, inv_inertia, gravity,
                          dt, rolling, ref_position, chunk_lo, chunk_hi, partial, disp,
                          dissipation)


SERVO_INTEGRAL_STEPS = 2000.0


def integrators(parallel: bool):
    """(opening_kick_drift, closing_kick) for a step loop on several threads, or on one.

    The parallel kernels loop over the chunks with ``prange``, so every call opens a parallel
    region, even with one chunk: 1-2 us with OpenMP but 30-130 us with the workqueue or TBB
    (``grainlab bench --threading``), which is most of a step of a small scene. One-thread
    loops use the ``_serial`` twins, which share the per-chunk body (the same arithmetic, bit
    for bit) and open no region."""
    if parallel:
        return opening_kick_drift, closing_kick
    return opening_kick_drift_serial, closing_kick_serial


def fused_kick(parallel: bool):
    """The fused kick of a step loop as ``fused(P, K, gravity, dt, rolling)`` (inlined):
    ``closing_opening_kick`` on the chunks' own accumulators for several threads, its serial
    twin on the particles' force arrays for one."""
    if parallel:
        @njit(inline="always", **KERNEL)
        def fused(P, K, gravity, dt, rolling):
            closing_opening_kick(P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred,
                                 K.acc_force, K.acc_torque, P.roll_torque, K.acc_roll,
                                 P.inv_mass, P.inertia, P.inv_inertia, gravity, dt, rolling,
                                 P.ref_position, K.chunk_lo, K.chunk_hi, K.kin, K.disp,
                                 K.dissipation)
    else:
        @njit(inline="always", **KERNEL)
        def fused(P, K, gravity, dt, rolling):
            closing_opening_kick_serial(P.position, P.velocity, P.velocity_pred, P.spin,
                                        P.spin_pred, P.force, P.torque, P.roll_torque,
                                        P.roll_strength, P.inv_mass, P.inertia, P.inv_inertia,
                                        gravity, dt, rolling, P.ref_position, K.chunk_lo,
                                        K.chunk_hi, K.kin, K.disp, K.dissipation)
    return fused


@njit(**LEAF)
def servo_velocities(wall_mode, wall_normal, wall_velocity, wall_base_velocity, wall_force,
                     wall_elastic_load, wall_bias, wall_stiffness, wall_target, wall_relax,
                     wall_max_speed, dt):
    """Velocity of each servo wall for the next drift, from the loads at the current step.

    Proportional-integral control. The wall moves along its normal n (into the sample) by
    v = alpha (F_target + b - F_el) / (k dt), where F_el is the elastic compressive load of its
    contacts, k their summed normal stiffness (PFC's servo with an adaptive gain) and alpha the
    relaxation per step. The dashpot part of the load is kept out of this fast loop on purpose:
    it responds to the wall's own velocity within the same step, and feeding it back makes the
    servo chatter. The slow integral term b (time constant ``SERVO_INTEGRAL_STEPS`` steps)
    brings the mean *total* load F_(wall->particles) . n, dashpots included, onto the target.
    The speed is capped at ``wall_max_speed``; a prescribed in-plane velocity
    (``wall_base_velocity``, e.g. a cap travelling with the upper half of a shear box) is added.
    """
    for w in range(wall_mode.shape[0]):
        if wall_mode[w] != 2:
            continue
        target = wall_target[w]
        total = (wall_force[w, 0] * wall_normal[w, 0] + wall_force[w, 1] * wall_normal[w, 1]
                 + wall_force[w, 2] * wall_normal[w, 2])
        if wall_stiffness[w] > 0.0:
            b = wall_bias[w] + (target - total) / SERVO_INTEGRAL_STEPS
            lim = 0.25 * target
            if b > lim:
                b = lim
            elif b < -lim:
                b = -lim
            wall_bias[w] = b
        err = target + wall_bias[w] - wall_elastic_load[w]
        vmax = wall_max_speed[w]
        if wall_stiffness[w] > 0.0:
            speed = wall_relax[w] * err / (wall_stiffness[w] * dt)
        else:
            speed = vmax if err > 0.0 else -vmax
        if speed > vmax:
            speed = vmax
        elif speed < -vmax:
            speed = -vmax
        for k in range(3):
            wall_velocity[w, k] = wall_base_velocity[w, k] + speed * wall_normal[w, k]
