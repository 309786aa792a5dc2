"""Second-order explicit time integration and the time step.

Velocity Verlet in kick-drift-kick form (Swope et al. 1982):

    v(n+1/2) = v(n) + dt/2 a(n);  x(n+1) = x(n) + dt v(n+1/2);  forces at x(n+1);
    v(n+1)   = v(n+1/2) + dt/2 a(n+1)

Velocity-dependent forces at t(n+1) need v(n+1), which the scheme knows only after the forces.
They use the predictor v_pred = v(n+1/2) + dt/2 a(n) = v(n+1) + O(dt^2), which keeps the scheme
second order with damping (a lagged v(n+1/2) would make it first order). The relative
displacement of a contact over a step is exactly v(n+1/2) dt, so the tangential springs are
incremented with v(n+1/2).

Time step, two rules (``simulation.time_step_rule``), each with its own Courant number C:

- ``"rayleigh"`` (the default): dt = C * min_i T_R,i with the Rayleigh time
  T_R = pi R sqrt(rho/G)/(0.1631 nu + 0.8766) (``materials.rayleigh_time``). The usual
  dimensionally sound choice for Hertz contacts (Thornton; Li, Xu & Thornton 2005; EDEM and PFC
  use it): it depends on the material and size only and bounds the period of the stiffest
  contact mode in dense packings at moderate loads. C = 1 is the accepted upper limit of
  stability; grainlab refuses a time step above one Rayleigh time.
- ``"paper"``: the paper's Formula 4 as written, dt = C * min_i sqrt(m_i / Kn_i), with m_i the
  mass of particle i and Kn_i = 4/3 E* sqrt(R*) of Formula 1 for a contact of i with a particle
  like itself (E* of its material with itself, R* = R_i / 2). Kn has units N/m^1.5, so the
  square root is not a time; it is evaluated literally, the SI number of Kn taken as if it were
  N/m. For chrome-steel spheres of R = 0.992 mm it is 9.9e-8 s = 0.093 T_R: the paper's C = 1.0
  is a Rayleigh C of 0.093 and its C = 0.1 one of 0.0093.

Every Courant number a scene gives (``simulation.courant``, ``simulation.max_courant``, the
shear box's ``protocol.preparation_courant``) is read in the scene's rule; the solver keeps the
Rayleigh C internally and every dataset and report states C in both definitions.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from . import ledger as _ledger
from ._config import LEAF
from .contact.rolling import rolling_projection

# the closing kick's per-chunk sums (state.Work.kin): the kinetic and potential terms where the
# term table keeps them, then the step's rolling-friction dissipation, the largest v^2 and its
# particle; the per-particle rolling column of the energy maps
K_EKT, K_EKR, K_EPOT = (_ledger.BY_NAME[t].source[1] for t in (_ledger.E_KT, _ledger.E_KR, _ledger.E_P))
K_ROLL, K_VMAX2, K_IMAX = 3, 4, 5
N_KIN = 6
PP_ROLL = _ledger.PARTICLE_DISSIPATION.index(_ledger.D_R)

COURANT_LIMIT = 1.0
# the Courant number of a scene that gives none (simulation.courant), in the scene's rule
DEFAULT_COURANT = 0.2
_PAR = dict(LEAF, parallel=True)


@njit(**LEAF)
def _open_chunk(lo, hi, position, velocity, velocity_pred, spin, spin_pred, force, torque,
                roll_torque, inv_mass, inv_inertia, gravity, dt, ref_position):
    """The opening half kick and drift of particles [lo, hi); their largest squared
    displacement since the last neighbour build."""
    half = 0.5 * dt
    worst = 0.0
    for i in range(lo, hi):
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
    for i in range(chunk_lo[c], chunk_hi[c]):
        im = inv_mass[i]
        ii = inv_inertia[i]
        if rolling:
            wtx = spin[i, 0] + dt * torque[i, 0] * ii
            wty = spin[i, 1] + dt * torque[i, 1] * ii
            wtz = spin[i, 2] + dt * torque[i, 2] * ii
            _, _, _, mx, my, mz = rolling_projection(wtx, wty, wtz, roll_strength[i],
                                                     inertia[i], dt)
            if not initial:
                d = -0.5 * ((roll_torque[i, 0] + mx) * spin[i, 0]
                            + (roll_torque[i, 1] + my) * spin[i, 1]
                            + (roll_torque[i, 2] + mz) * spin[i, 2]) * dt
                d_roll += d
                dissipation[0, i, PP_ROLL] += d
            roll_torque[i, 0] = mx
            roll_torque[i, 1] = my
            roll_torque[i, 2] = mz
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


TIME_STEP_RULES = ("rayleigh", "paper")


def check_time_step_rule(rule) -> str:
    """The name of a time-step rule (``TIME_STEP_RULES``)."""
    from .errors import SceneError

    if rule not in TIME_STEP_RULES:
        raise SceneError(f"simulation.time_step_rule = {rule!r}: expected one of {TIME_STEP_RULES} "
                         "(rayleigh: dt = C min T_R; paper: the paper's Formula 4, dt = C min sqrt(m/Kn))")
    return rule


def check_courant(courant, scale=1.0, rule="rayleigh", key="simulation.courant") -> None:
    """A positive Courant number whose time step is at most one Rayleigh time, or "auto" (the
    time-step rule of ``dem_core.watchdog``).

    ``scale`` is the rule's reference time in Rayleigh times (1 for the Rayleigh rule, about
    0.093 for the paper's Formula 4 on steel spheres), so the limit is ``courant * scale <= 1``;
    ``scale=None`` checks the sign only (the rule's time is not known yet).
    """
    from .errors import SceneError

    if courant == "auto":
        return
    if not (isinstance(courant, (int, float)) and not isinstance(courant, bool)
            and math.isfinite(courant) and courant > 0):
        raise SceneError(f"{key} = {courant!r}: must be a positive number")
    if scale is not None and courant * scale > COURANT_LIMIT * (1.0 + 1e-12):
        if rule == "rayleigh":
            raise SceneError(
                f"{key} = {courant!r} exceeds the stability limit {COURANT_LIMIT}: "
                "the time step may not exceed the Rayleigh time of the smallest particle")
        raise SceneError(
            f"{key} = {courant!r} (time_step_rule = {rule!r}) exceeds the stability limit: its "
            f"time step is {courant * scale:.3g} Rayleigh times of the smallest particle (at most "
            f"{COURANT_LIMIT:g}, i.e. C <= {COURANT_LIMIT / scale:.3g} in this rule)")


def paper_times(radius: np.ndarray, density: np.ndarray, e_self: np.ndarray) -> np.ndarray:
    """sqrt(m_i / Kn_i) of the paper's Formula 4, evaluated literally in SI [s as if N/m].

    m_i = 4/3 pi R_i^3 rho_i; Kn_i = 4/3 E*_ii sqrt(R_i / 2), the Formula-1 coefficient of a
    contact of particle i with a particle like itself (``e_self``: E* of its material with
    itself [Pa]).
    """
    mass = density * 4.0 / 3.0 * math.pi * radius ** 3
    kn = 4.0 / 3.0 * e_self * np.sqrt(0.5 * radius)
    return np.sqrt(mass / kn)


def reference_times(radius, materials) -> tuple:
    """(min Rayleigh time, min sqrt(m/Kn) of Formula 4) [s] of spheres of ``radius`` made of
    ``materials`` (one ``Material`` per sphere, or one for all): the reference times of the two
    time-step rules, shared by the solver and the scene checks that run before it is built."""
    from .materials import effective_modulus

    radius = np.asarray(radius, dtype=np.float64)
    mats = list(materials) if isinstance(materials, (list, tuple)) else [materials] * radius.size
    density = np.array([m.density for m in mats])
    shear = np.array([m.shear_modulus for m in mats])
    nu = np.array([m.poisson_ratio for m in mats])
    e_self = np.array([effective_modulus(m, m) for m in mats])
    return (float(np.min(rayleigh_times(radius, density, shear, nu))),
            float(np.min(paper_times(radius, density, e_self))))


def rayleigh_times(radius: np.ndarray, density: np.ndarray, shear_modulus: np.ndarray,
                   poisson: np.ndarray) -> np.ndarray:
    return math.pi * radius * np.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)
