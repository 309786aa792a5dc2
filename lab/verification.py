"""Particle-level verification suite: ``grainlab verify``.

Benchmarks of Chung & Ooi (2011), "Benchmark tests for verifying discrete element modelling
codes at particle impact level", Granular Matter 13, 643-656 (Tests 1-4), and conservation and
ledger checks. Every case is a function returning a structured result (a dataclass with the
measured and expected numbers and a list of ``Check`` rows); ``run_verification`` runs them all
and prints one table.

Conventions (SI units, float64):

* Time step dt = C * T_R with T_R the Rayleigh time of the sphere (``dem_core.integrate``).
  The suite runs at ``DEFAULT_COURANT`` unless told otherwise. The choice is set by the
  tightest case: the oblique impact at 5 degrees (Test 4), where the contact sticks first, so
  the rebound spin integrates the Mindlin spring (second order in dt, see
  ``impact_reference.convergence``); at C = 0.05 (88 steps per contact) it is within 0.12 %
  of the oracle. The Hertz quantities of Tests 1-2 are within 0.02 % at C = 0.05.
* Measurements are taken from the solver's own state: positions and velocities
  (``Simulation.state_by_id``), contact forces (``Simulation.contacts``) and the ledger
  (``Simulation.energies``), one step at a time where a time history is needed.
* Tolerances are those of the test suite (``tests/tolerances.py`` holds the same numbers):
  0.5 % for Hertz quantities, 1 % for restitution and the rolling-friction stop time, 2 % for
  the oblique impacts, 1e-3 for the sliding-friction ledger.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from dem_core.contact.params import Interaction
from dem_core.ledger import D_F, D_R, E_KR, E_KT, E_N, E_P
from lab.impact_reference import convergence as ledger_convergence
from lab.impact_reference import ORDER_MIN, oblique_reference, print_convergence
from dem_core.watchdog import MIN_STEPS_PER_CONTACT
from dem_core.materials import (HertzImpact, Material, effective_modulus, effective_shear_modulus,
                        hertz_impact, sphere_mass)
from dem_core.scenes import impacts as scenes

DEFAULT_COURANT = 0.05
ENERGY_COURANTS = (0.2, 0.1)     # the energy case measures the integrator at production steps

# tolerances (mirrored in tests/tolerances.py)
TOL_HERTZ = 5e-3
TOL_RESTITUTION = 1e-2
TOL_OBLIQUE = 2e-2
TOL_ROUND_OFF = 1e-12
TOL_SLIDING = 1e-3
TOL_ROLLING = 1e-2
TOL_ENERGY_DRIFT = 1e-2          # relative energy change per 1e5 steps
TOL_ENERGY_ORDER = 0.5           # |p - 2| for the order of the energy error in dt

# Chung & Ooi (2011) set-ups
T1_RADIUS, T1_SPEED = 0.010, 10.0          # each sphere at +/- 10 m/s
T2_RADIUS, T2_SPEED = 0.10, 0.2
T3_RADIUS, T3_SPEED = 0.0025, 3.9
T3_RESTITUTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
T3_SPEED_FACTORS = (1.0, 10.0, 0.1)
T4_RADIUS, T4_SPEED, T4_FRICTION, T4_RESTITUTION = 0.0025, 3.9, 0.092, 0.98
T4_ANGLES = tuple(range(5, 90, 5))
T4_QUICK_ANGLES = (5, 20, 40, 60, 85)
T4_RIGID_MIN_ANGLE = 40.0   # gross sliding from tan(theta) >= 3.5 mu (1 + e), theta >= 32.5 deg

# the published numbers of Chung & Ooi for Tests 1-2 (delta_max [m], F_max [N], t_c [s])
PUBLISHED = {
    ("T1", "glass"): (274.1e-6, 10.70e3, 40.34e-6),
    ("T1", "limestone"): (368.3e-6, 7.11e3, 54.20e-6),
    ("T2", "al_alloy"): (49.7e-6, 11.37e3, 731.6e-6),
}


# --------------------------------------------------------------------------- rows of the table
@dataclass
class Check:
    """One row of the verification table.

    ``mode`` "rel": error = |measured - expected| / |expected|; "abs": error =
    |measured - expected| (for quantities that are themselves relative, or orders); "min":
    error = max(0, expected - measured) (a lower bound, e.g. an order of convergence).
    The row passes when error <= tolerance. ``steps`` is the number of time steps the case's
    contact lasted (or, for many-contact cases, the fewest any impact had; nan: not an impact).
    """

    case: str
    quantity: str
    expected: float
    measured: float
    tolerance: float
    mode: str = "rel"
    unit: str = ""
    steps: float = math.nan

    @property
    def error(self) -> float:
        if self.mode == "min":
            return max(0.0, self.expected - self.measured) if np.isfinite(self.measured) else math.inf
        d = abs(self.measured - self.expected)
        if self.mode == "rel":
            return d / abs(self.expected) if self.expected != 0 else math.inf
        return d

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


def _courant(courant):
    return DEFAULT_COURANT if courant is None else float(courant)


# --------------------------------------------------------------------------- T1 / T2: Hertz
@dataclass
class HertzResult:
    case: str
    material: str
    courant: float
    dt: float
    expected: HertzImpact
    max_overlap: float
    max_force: float
    contact_time: float
    steps_in_contact: int
    checks: list = field(default_factory=list)


def _trace_impact(sim, overlap_of, max_steps=200000):
    """Step one at a time through one impact: times, overlaps (from positions), normal forces."""
    t = [0.0]
    d = [overlap_of(sim)]
    f = [0.0]
    touched = False
    for _ in range(max_steps):
        sim.advance(1, record=True)
        ov = overlap_of(sim)
        c = sim.contacts()
        fn = float(np.linalg.norm(c["force_normal"], axis=1).max()) if c["i"].size else 0.0
        t.append(sim.time)
        d.append(ov)
        f.append(fn)
        if ov > 0.0:
            touched = True
        elif touched:
            break
    else:
        raise RuntimeError("the impact did not end")
    return np.array(t), np.array(d), np.array(f)


def _contact_interval(t, d):
    """First and last times of overlap, interpolated linearly between the bracketing steps."""
    inside = np.flatnonzero(d > 0.0)
    a, b = int(inside[0]), int(inside[-1])
    if a == 0 or b == len(d) - 1:
        raise RuntimeError("the contact must start and end between samples")
    t_on = t[a - 1] + (t[a] - t[a - 1]) * (-d[a - 1]) / (d[a] - d[a - 1])
    t_off = t[b] + (t[b + 1] - t[b]) * d[b] / (d[b] - d[b + 1])
    return t_on, t_off, b - a + 1


def _hertz_result(case, mat, expected, sim, overlap_of, courant):
    t, d, f = _trace_impact(sim, overlap_of)
    t_on, t_off, n_in = _contact_interval(t, d)
    res = HertzResult(case, mat.name, courant, sim.dt, expected, float(d.max()), float(f.max()),
                      t_off - t_on, n_in)
    label = f"{case} {mat.name}"
    res.checks = [
        Check(label, "max overlap [m]", expected.max_overlap, res.max_overlap, TOL_HERTZ, steps=n_in),
        Check(label, "max normal force [N]", expected.max_force, res.max_force, TOL_HERTZ, steps=n_in),
        Check(label, "contact duration [s]", expected.contact_time, res.contact_time, TOL_HERTZ, steps=n_in),
    ]
    return res


def hertz_two_spheres(material="glass", courant=None) -> HertzResult:
    """Test 1: two identical spheres R = 10 mm at +/- 10 m/s, undamped, frictionless.

    Expected: the closed-form Hertz impact at relative speed 20 m/s with m* = m/2, R* = R/2
    (``materials.hertz_impact``). Measured: the largest overlap and normal force over the
    steps, and the contact duration between the linearly interpolated first and last times
    of overlap (the overlap is computed from the positions, so it is known before and after).
    """
    C = _courant(courant)
    mat = scenes.material(material)
    m = sphere_mass(T1_RADIUS, mat.density)
    expected = hertz_impact(0.5 * m, 0.5 * T1_RADIUS, effective_modulus(mat, mat), 2.0 * T1_SPEED)
    sim = scenes.two_sphere_impact(mat, T1_RADIUS, T1_SPEED, courant=C)

    def overlap(s):
        x = s.state_by_id()["position"]
        return 2.0 * T1_RADIUS - float(np.linalg.norm(x[0] - x[1]))

    return _hertz_result("T1", mat, expected, sim, overlap, C)


def hertz_sphere_wall(material="al_alloy", courant=None) -> HertzResult:
    """Test 2: a sphere R = 0.1 m on a rigid wall at 0.2 m/s, undamped, frictionless.

    Expected: the closed form with m* = m, R* = R and E* = E/(1 - nu^2) (the wall is rigid).
    """
    C = _courant(courant)
    mat = scenes.material(material)
    m = sphere_mass(T2_RADIUS, mat.density)
    expected = hertz_impact(m, T2_RADIUS, effective_modulus(mat, scenes.RIGID_WALL), T2_SPEED)
    sim = scenes.sphere_wall_impact(mat, T2_RADIUS, T2_SPEED, courant=C)

    def overlap(s):
        return T2_RADIUS - float(s.state_by_id()["position"][0, 2])

    return _hertz_result("T2", mat, expected, sim, overlap, C)


# --------------------------------------------------------------------------- T3: restitution
@dataclass
class RestitutionResult:
    material: str
    target: float
    speed: float
    courant: float
    measured: float
    checks: list = field(default_factory=list)


def _run_until_separated(sim, chunk=20, max_steps=10_000_000):
    """Advance until the sphere has left the wall: no wall contact and moving away (+z).
    Returns the steps per contact of the impact (its Hertz duration at the measured approach
    speed over dt)."""
    fewest = math.inf
    while sim.step < max_steps:
        sim.advance(chunk)
        fewest = min(fewest, sim.steps_per_contact)
        if sim.energies()["wall_contacts"] == 0 and sim.state_by_id()["velocity"][0, 2] > 0.0:
            return fewest
    raise RuntimeError("the sphere did not rebound")


def restitution(material="al_oxide", target=0.6, speed=T3_SPEED, courant=None,
                friction=None) -> RestitutionResult:
    """Test 3: normal impact (R = 2.5 mm) on a rigid wall with Interaction(restitution=e).

    Measured: e = v_z' / v_z of the centre after separation (no gravity, so the rebound
    velocity is constant once the contact has ended).

    ``friction`` (default: Test 4's mu = 0.092 for e < 1, none for e = 1) is inert in a normal
    impact: the sphere has no tangential velocity and no spin, so v_t = 0 exactly and the
    Mindlin spring stays at zero. It is there so that the damped cases share the compiled
    contact model of Test 4 (and e = 1, which has no dashpot, that of Tests 1-2): one kernel
    compilation fewer per process.
    """
    C = _courant(courant)
    mat = scenes.material(material)
    mu = (T4_FRICTION if target < 1.0 else 0.0) if friction is None else float(friction)
    it = scenes.wall_interaction(mat, restitution=target, friction=mu,
                                 tangential_damping=0.0 if mu > 0 else None)
    sim = scenes.sphere_wall_impact(mat, T3_RADIUS, speed, courant=C, interactions=[it],
                                    tangential="mindlin")
    steps = _run_until_separated(sim)
    v = sim.state_by_id()["velocity"][0]
    if v[0] != 0.0 or v[1] != 0.0:
        raise RuntimeError(f"normal impact acquired a tangential velocity {v[:2]}")
    e = float(v[2]) / speed
    res = RestitutionResult(mat.name, target, speed, C, e)
    res.checks = [Check(f"T3 {mat.name} v={speed:g} m/s", f"restitution (e={target:g})", target, e,
                        TOL_RESTITUTION, steps=steps)]
    return res


# --------------------------------------------------------------------------- T4: oblique impact
@dataclass
class ObliqueResult:
    """Oblique impact at angle ``angle`` (degrees from the wall normal).

    tangential_restitution e_t = v_x' / v_x: the tangential velocity of the sphere's CENTRE
    after the impact over that before (the incident spin is zero), as in Chung & Ooi Test 4 and
    in the rigid-body sliding result e_t = 1 - mu (1 + e) cot(theta).
    spin = R omega_y': the rebound angular velocity about the axis normal to the plane of
    incidence times the radius [m/s]; positive is the rolling sense of the tangential motion
    (+x travel, +y spin: the friction force at the contact spins the sphere forward). Rigid-body
    sliding gives R omega' = 2.5 mu (1 + e) V_n.
    """

    angle: float
    courant: float
    tangential_restitution: float
    spin: float
    normal_restitution: float
    oracle: dict
    rigid: dict
    checks: list = field(default_factory=list)


def rigid_body_sliding(angle, speed=T4_SPEED, mu=T4_FRICTION, e=T4_RESTITUTION) -> dict:
    """Rigid-body impact with gross sliding throughout (Coulomb impulse mu (1 + e) m V_n)."""
    th = math.radians(angle)
    vn = speed * math.cos(th)
    return {"tangential_restitution": 1.0 - mu * (1.0 + e) / math.tan(th),
            "spin": 2.5 * mu * (1.0 + e) * vn}


def oblique_oracle(angle, material="al_oxide", radius=T4_RADIUS, speed=T4_SPEED,
                   mu=T4_FRICTION, e=T4_RESTITUTION, rtol=1e-11) -> dict:
    """Independent high-accuracy integration of Test 4's contact law (Hertz with the paper's
    damping, incremental Mindlin spring capped by Coulomb on the elastic normal force, no
    tangential damping): ``impact_reference.oblique_reference``, ledger terms included."""
    return oblique_reference(angle, material=material, radius=radius, speed=speed, mu=mu, e=e, rtol=rtol)


def oblique_impact(angle, courant=None) -> ObliqueResult:
    """Test 4: Al-oxide sphere (R = 2.5 mm) on a rigid wall at 3.9 m/s, ``angle`` from the normal.

    mu = 0.092, e = 0.98 (normal dashpot), no tangential damping, Mindlin tangential model, no
    gravity, no rolling friction. Compared with ``oblique_oracle`` at every angle and with
    rigid-body sliding from ``T4_RIGID_MIN_ANGLE`` on.
    """
    C = _courant(courant)
    mat = scenes.AL_OXIDE
    it = scenes.wall_interaction(mat, friction=T4_FRICTION, restitution=T4_RESTITUTION,
                                 tangential_damping=0.0)
    sim = scenes.sphere_wall_impact(mat, T4_RADIUS, T4_SPEED, angle_deg=angle, courant=C,
                                    interactions=[it], tangential="mindlin")
    steps = _run_until_separated(sim)
    s = sim.state_by_id()
    th = math.radians(angle)
    et = float(s["velocity"][0, 0]) / (T4_SPEED * math.sin(th))
    spin = T4_RADIUS * float(s["spin"][0, 1])
    en = float(s["velocity"][0, 2]) / (T4_SPEED * math.cos(th))
    oracle = oblique_oracle(angle)
    rigid = rigid_body_sliding(angle)
    res = ObliqueResult(float(angle), C, et, spin, en, oracle, rigid)
    label = f"T4 {angle:g} deg"
    res.checks = [
        Check(label, "e_t vs oracle", oracle["tangential_restitution"], et, TOL_OBLIQUE, steps=steps),
        Check(label, "R w' [m/s] vs oracle", oracle["spin"], spin, TOL_OBLIQUE, steps=steps),
    ]
    if angle >= T4_RIGID_MIN_ANGLE:
        res.checks += [
            Check(label, "e_t vs rigid sliding", rigid["tangential_restitution"], et, TOL_OBLIQUE, steps=steps),
            Check(label, "R w' [m/s] vs rigid sliding", rigid["spin"], spin, TOL_OBLIQUE, steps=steps),
        ]
    return res


# --------------------------------------------------------------------------- conservation
@dataclass
class MomentumResult:
    steps: int
    max_contacts: int
    momentum_change: np.ndarray
    scale: float
    relative_change: float
    checks: list = field(default_factory=list)


MOMENTUM_COURANT = 0.2   # round-off does not depend on dt: a production step, many collisions
MOMENTUM_MATERIAL = Material("soft_glass", 2500.0, 5.0e7, 0.25)


def momentum_conservation(courant=None, n=125, steps=4000, seed=5) -> MomentumResult:
    """Many spheres, no walls, no gravity, with friction (Mindlin), damping and rolling friction.

    Every contact applies equal and opposite forces, so sum m v is conserved up to round-off;
    measured: |delta (sum m v)| / sum m |v| (the scale of the momentum that is cancelled).
    """
    from dem_core.scenes.generate import lattice_pack
    from dem_core.solver import Simulation

    C = MOMENTUM_COURANT if courant is None else float(courant)
    rng = np.random.default_rng(seed)
    pos, r = lattice_pack(n, rng.uniform(0.9e-3, 1.1e-3, n), [0, 0, 0], [0.012, 0.012, 0.012],
                          seed=seed, gap=0.02)
    # converging on the centre (0.25 m/s at 6 mm) plus a random part: every sphere collides
    v = -40.0 * (pos - pos.mean(axis=0)) + rng.normal(0.0, 0.2, (n, 3))
    w = rng.normal(0.0, 200.0, (n, 3))
    sim = Simulation(position=pos, radius=r, particle_material=MOMENTUM_MATERIAL.name,
                     materials=[MOMENTUM_MATERIAL],
                     interactions=[Interaction(friction=0.4, restitution=0.7, rolling_friction=2e-5)],
                     velocity=v, spin=w, gravity=(0, 0, 0), courant=C, tangential="mindlin")
    mass = sim.state_by_id()["mass"]
    p0 = (mass[:, None] * sim.state_by_id()["velocity"]).sum(axis=0)
    scale = float((mass[:, None] * np.abs(v)).sum())
    seen = 0
    fewest = math.inf
    for _ in range(40):
        sim.advance(steps // 40)
        seen = max(seen, sim.energies()["contacts"])
        fewest = min(fewest, sim.steps_per_contact)
    p1 = (mass[:, None] * sim.state_by_id()["velocity"]).sum(axis=0)
    dp = p1 - p0
    rel = float(np.linalg.norm(dp)) / scale
    res = MomentumResult(sim.step, seen, dp, scale, rel)
    res.checks = [Check("momentum", "|dP| / sum m|v| (no walls)", 0.0, rel, TOL_ROUND_OFF, mode="abs",
                        steps=fewest)]
    return res


@dataclass
class EnergyResult:
    courants: tuple
    steps: tuple
    drift_per_1e5: tuple
    error_rms: tuple
    order: float
    particles: int
    checks: list = field(default_factory=list)


ENERGY_MATERIAL = Material("soft_glass", 2500.0, 5.0e7, 0.25)


def _energy_gas(courant, n, seed, speed=0.5, box=0.016):
    from dem_core.scenes.generate import lattice_pack
    from dem_core.solver import Simulation
    from dem_core.walls import box_walls

    rng = np.random.default_rng(seed)
    pos, r = lattice_pack(n, rng.uniform(1.0e-3, 1.2e-3, n), [0, 0, 0], [box, box, box], seed=seed)
    v = rng.normal(0.0, speed, (n, 3))
    return Simulation(position=pos, radius=r, particle_material=ENERGY_MATERIAL.name,
                      materials=[ENERGY_MATERIAL, scenes.RIGID_WALL],
                      walls=box_walls([0, 0, 0], [box, box, box], scenes.RIGID_WALL.name),
                      velocity=v, courant=courant, gravity=(0, 0, 0), tangential="none")


def _total_energy(e):
    return (e[E_KT] + e[E_KR] + e[E_N]
            + e[E_P])


def energy_conservation(courants=ENERGY_COURANTS, steps=100_000, n=216, seed=1,
                        samples=400) -> EnergyResult:
    """An undamped frictionless gas of ``n`` spheres in a closed rigid box, no gravity.

    The run at the first Courant number takes ``steps`` steps; the run at the second one covers
    the same simulated time. Reported:

    * drift per 1e5 steps: |E(t) - E(0)| / E(0) after the first ``steps`` steps of each run,
      scaled by 1e5 / steps (linear scaling; for the random walk that collisions produce this
      over-estimates the drift of a longer run),
    * the order p of the energy error in dt, from the RMS of the energy increments between the
      ``samples`` equally spaced samples, sqrt(sum dE_k^2) / E(0), over the same simulated
      time: each collision leaves an error of random sign, so the end value alone is a single
      random-walk draw; the sum of squares averages over every collision.
    """
    drifts, rms, nsteps, fewest = [], [], [], []
    c0 = courants[0]
    duration = None
    for C in courants:
        sim = _energy_gas(C, n, seed)
        if duration is None:
            duration = steps * sim.dt
        total = int(round(duration / sim.dt))
        per = max(total // samples, 1)
        e0 = _total_energy(sim.initial)
        values = [e0]
        drift = None
        low = math.inf
        while sim.step < total:
            sim.advance(min(per, total - sim.step))
            values.append(_total_energy(sim.energies()))
            low = min(low, sim.steps_per_contact)
            if drift is None and sim.step >= steps:
                drift = abs(values[-1] / e0 - 1.0) * 1e5 / sim.step
        values = np.array(values) / e0
        drifts.append(drift)
        rms.append(float(np.sqrt(np.sum(np.diff(values) ** 2))))
        nsteps.append(total)
        fewest.append(low)
    order = math.log(rms[0] / rms[1]) / math.log(courants[0] / courants[1])
    res = EnergyResult(tuple(courants), tuple(nsteps), tuple(drifts), tuple(rms), order, n)
    res.checks = [Check("energy", f"|dE|/E per 1e5 steps, C={C:g}", 0.0, d, TOL_ENERGY_DRIFT,
                        mode="abs", steps=f) for C, d, f in zip(courants, drifts, fewest)]
    res.checks.append(Check("energy", f"order of energy error in dt (C={c0:g}/{courants[1]:g})",
                            2.0, order, TOL_ENERGY_ORDER, mode="abs", steps=min(fewest)))
    return res


# --------------------------------------------------------------------------- ledger: friction
SLIDE_MATERIAL = "glass"
SLIDE_RADIUS, SLIDE_SPEED, SLIDE_FRICTION = 0.010, 0.2, 0.3
ROLL_RADIUS, ROLL_SPIN, ROLL_FRICTION = 0.010, 1.0, 1.0e-3


@dataclass
class SlidingResult:
    courant: float
    duration: float
    normal_force: float
    slip_distance: float
    max_normal_speed: float
    booked: float
    expected: float
    rigid_body: float
    checks: list = field(default_factory=list)


def sliding_friction(courant=None, fine_steps=200, coarse=1000) -> SlidingResult:
    """A sphere sliding on a rough wall: the ledger's friction term against mu F_n x slip.

    Set-up: glass sphere R = 10 mm resting on the rigid plane at its static Hertz overlap
    (gravity on, so F_n = m g from t = 0 and the normal motion stays at rest), initial velocity
    V0 = 0.2 m/s along x, no spin, mu = 0.3, Mindlin spring, no tangential damping. The
    friction force -mu m g slows the centre and, through its torque, spins the sphere up, so
    the contact point slips at v_x - R omega_y < v_x (sliding without rolling is impossible).
    The run stops at 0.8 of the rigid-body sliding time V0/(3.5 mu g), so the contact slips
    throughout (after the spring's elastic load-up in the first steps) and never sticks.

    Independent slip distance from the trajectory: s = [x(T) - x(0)] - R int_0^T omega_y dt -
    |F_t(T)| / Kt, i.e. the contact point's displacement minus the spring's elastic
    displacement at the end (Kt = 8 G* sqrt(R delta)). The spin integral is the trapezoid rule
    over samples taken every step during the load-up and every ``coarse`` steps after: while
    sliding the torque is constant and omega is linear in t, so the trapezoid is exact there.
    Then mu F_n s with F_n = m g must equal dissipated_sliding_friction: the ledger books the
    Coulomb work |F_t| |du_slip| per step, and F_t = mu F_n while sliding. Also compared: the
    rigid-body value mu m g (V0 T - 1.75 mu g T^2).
    """
    C = _courant(courant)
    mat = scenes.material(SLIDE_MATERIAL)
    g = 9.81
    it = scenes.wall_interaction(mat, friction=SLIDE_FRICTION, restitution=T4_RESTITUTION,
                                 tangential_damping=0.0)
    sim = scenes.sphere_on_wall(mat, SLIDE_RADIUS, velocity=(SLIDE_SPEED, 0.0, 0.0), courant=C,
                                interactions=[it], tangential="mindlin", g=g)
    m = sphere_mass(SLIDE_RADIUS, mat.density)
    t_slide = SLIDE_SPEED / (3.5 * SLIDE_FRICTION * g)
    total = int(0.8 * t_slide / sim.dt)
    s = sim.state_by_id()
    x0 = float(s["position"][0, 0])
    times, spins = [0.0], [float(s["spin"][0, 1])]
    vz_max = 0.0
    while sim.step < total:
        n = 1 if sim.step < fine_steps else min(coarse, total - sim.step)
        sim.advance(n, record=(sim.step + n >= total))
        st = sim.state_by_id()
        times.append(sim.time)
        spins.append(float(st["spin"][0, 1]))
        vz_max = max(vz_max, abs(float(st["velocity"][0, 2])))
    s = sim.state_by_id()
    c = sim.contacts()
    overlap = float(c["overlap"][0])
    kt = 8.0 * effective_shear_modulus(mat, scenes.RIGID_WALL) * math.sqrt(SLIDE_RADIUS * overlap)
    u_el = float(np.linalg.norm(c["force_tangential"][0])) / kt
    spins = np.array(spins)
    phi = float(np.sum(0.5 * (spins[1:] + spins[:-1]) * np.diff(times)))
    slip = float(s["position"][0, 0]) - x0 - SLIDE_RADIUS * phi - u_el
    fn = m * g
    booked = sim.energies()[D_F]
    expected = SLIDE_FRICTION * fn * slip
    T = sim.time
    rigid = SLIDE_FRICTION * fn * (SLIDE_SPEED * T - 1.75 * SLIDE_FRICTION * g * T * T)
    res = SlidingResult(C, T, fn, slip, vz_max, booked, expected, rigid)
    res.checks = [
        Check("sliding", "D_friction [J] vs mu F_n slip (trajectory)", expected, booked, TOL_SLIDING),
        Check("sliding", "D_friction [J] vs rigid-body mu m g s(T)", rigid, booked, TOL_SLIDING),
    ]
    return res


@dataclass
class RollingResult:
    courant: float
    stop_time: float
    expected_stop_time: float
    dissipated: float
    initial_energy: float
    checks: list = field(default_factory=list)


def rolling_friction(courant=None, chunk=100) -> RollingResult:
    """A sphere resting on a wall, spinning about the vertical, stopped by rolling friction.

    Glass sphere R = 10 mm at its static overlap (gravity on), omega0 = 1 rad/s about +z,
    mu_r = 1 mm. Spinning about the contact normal moves the contact point by nothing, so no
    tangential force acts; only the rolling torque mu_r F_n = mu_r m g, which stops the sphere
    at t = I omega0 / (mu_r m g). Measured: omega_z(t) sampled every ``chunk`` steps (it
    decays linearly); the stop time is the zero of the line through the last two samples with
    omega > 0. Also compared: the rolling dissipation booked by the ledger against 1/2 I omega0^2.

    The interactions give the particle pair friction and damping (there is a single sphere, so
    they act on nothing) to share the compiled contact model with ``momentum_conservation``.
    """
    C = _courant(courant)
    mat = scenes.material(SLIDE_MATERIAL)
    g = 9.81
    its = [Interaction(friction=0.4, restitution=0.7, rolling_friction=ROLL_FRICTION),
           scenes.wall_interaction(mat, friction=0.0, restitution=0.7, rolling_friction=ROLL_FRICTION)]
    sim = scenes.sphere_on_wall(mat, ROLL_RADIUS, spin=(0.0, 0.0, ROLL_SPIN), courant=C,
                                interactions=its, tangential="mindlin", g=g)
    m = sphere_mass(ROLL_RADIUS, mat.density)
    inertia = 0.4 * m * ROLL_RADIUS ** 2
    expected = inertia * ROLL_SPIN / (ROLL_FRICTION * m * g)
    t, w = [0.0], [ROLL_SPIN]
    # stopped: the projection leaves the spin at zero or, depending on the rounding of the
    # host's fused multiply-adds, at a denormal-sized remainder (3e-151 rad/s seen)
    stopped = 1e-12 * ROLL_SPIN
    while w[-1] > stopped:
        sim.advance(chunk)
        t.append(sim.time)
        w.append(float(sim.state_by_id()["spin"][0, 2]))
        if sim.time > 10.0 * expected:
            raise RuntimeError("rolling friction did not stop the sphere")
    (t1, w1), (t2, w2) = (t[-3], w[-3]), (t[-2], w[-2])
    stop = t2 + w2 * (t2 - t1) / (w1 - w2)
    e = sim.energies()
    res = RollingResult(C, stop, expected, e[D_R], 0.5 * inertia * ROLL_SPIN ** 2)
    res.checks = [
        Check("rolling", "stop time [s] vs I w0/(mu_r m g)", expected, stop, TOL_ROLLING),
        Check("rolling", "D_rolling [J] vs 1/2 I w0^2", res.initial_energy, res.dissipated, TOL_ROLLING),
    ]
    return res


# --------------------------------------------------------------------------- the suite
def _fmt(x):
    if isinstance(x, float) and (math.isinf(x) or math.isnan(x)):
        return str(x)
    return f"{x:.6g}"


def print_table(checks, out=sys.stdout, header=""):
    cols = ("case", "quantity", "expected", "measured", "rel. error", "tolerance", "steps/contact", "result")
    rows = []
    for c in checks:
        err = _fmt(c.error) + {"abs": " (abs)", "min": " (below)"}.get(c.mode, "")
        steps = f"{c.steps:.0f}" if np.isfinite(c.steps) else "-"
        rows.append((c.case, c.quantity, _fmt(c.expected), _fmt(c.measured), err,
                     _fmt(c.tolerance), steps, "pass" if c.passed else "FAIL"))
    widths = [max(len(cols[k]), *(len(r[k]) for r in rows)) if rows else len(cols[k]) for k in range(len(cols))]
    line = "  ".join(f"{{:<{w}}}" for w in widths)
    if header:
        print(header, file=out)
    print(line.format(*cols), file=out)
    print("  ".join("-" * w for w in widths), file=out)
    for r in rows:
        print(line.format(*r), file=out)


def run_verification(courant=None, quick=False, out=sys.stdout) -> bool:
    """Run every case, print one table, return True only if every row passes.

    ``courant``: the Courant number of the impact, sliding and rolling cases (default
    ``DEFAULT_COURANT``); the energy case runs at ``ENERGY_COURANTS`` by default, or at
    (courant, courant / 2) when one is given. ``quick``: Test 3 at 3.9 m/s only, Test 4 at
    five angles, and a shorter energy run (2e4 steps).
    """
    import warnings

    from dem_core.errors import GrainlabWarning

    with warnings.catch_warnings():
        # the cases run at chosen steps per contact on purpose; the table says how many
        warnings.simplefilter("ignore", GrainlabWarning)
        return _run_verification(courant, quick, out)


def _run_verification(courant, quick, out) -> bool:
    C = _courant(courant)
    energy_c = ENERGY_COURANTS if courant is None else (C, 0.5 * C)
    t0 = time.perf_counter()
    print("grainlab verify: particle-level benchmarks (Chung & Ooi 2011, Granular Matter 13, "
          "Tests 1-4) and conservation checks", file=out)
    print(f"Courant number C = {C:g} (dt = C x Rayleigh time) for T1-T4, sliding, "
          f"rolling; momentum at C = {MOMENTUM_COURANT:g}; energy at C = {energy_c[0]:g} and {energy_c[1]:g}" + ("  [quick]" if quick else ""),
          file=out)
    checks = []
    for mat in ("glass", "limestone"):
        checks += hertz_two_spheres(mat, C).checks
    for mat in ("al_alloy", "mg_alloy"):
        checks += hertz_sphere_wall(mat, C).checks
    factors = (1.0,) if quick else T3_SPEED_FACTORS
    for mat in ("al_oxide", "cast_iron"):
        for f in factors:
            for e in T3_RESTITUTIONS:
                checks += restitution(mat, e, T3_SPEED * f, C).checks
    for angle in (T4_QUICK_ANGLES if quick else T4_ANGLES):
        checks += oblique_impact(angle, C).checks
    checks += momentum_conservation().checks
    er = energy_conservation(energy_c, steps=20_000 if quick else 100_000)
    checks += er.checks
    checks += sliding_friction(C).checks
    checks += rolling_friction(C).checks
    conv = ledger_convergence(phases=LEDGER_QUICK_PHASES if quick else LEDGER_PHASES)
    checks += order_checks(conv)
    print_table(checks, out)
    print("steps/contact: time steps within the contact of the case, or, for the many-sphere cases, "
          "the fewest any impact had (the shortest Hertz contact at the fastest approach); the "
          f"production minimum is {MIN_STEPS_PER_CONTACT:g}, the conservation cases run coarser on "
          "purpose", file=out)
    n_fail = sum(not c.passed for c in checks)
    print(f"\n{len(checks) - n_fail}/{len(checks)} checks passed in {time.perf_counter() - t0:.1f} s"
          f"; energy error RMS {er.error_rms[0]:.3g} (C={er.courants[0]:g}) and "
          f"{er.error_rms[1]:.3g} (C={er.courants[1]:g}) over {er.steps[0]} / {er.steps[1]} steps",
          file=out)
    print("\nconvergence of the rebound and of every ledger term of oblique impacts against an "
          "independent integration (impact_reference; Al-oxide R = 2.5 mm at 3.9 m/s, e = 0.5; RMS "
          f"error over {len(conv[0]['phase_errors'][0])} touch phases; rebound: relative, ledger: over "
          "the impact energy):", file=out)
    print_convergence(conv, out)
    if n_fail:
        print(f"verification FAILED: {n_fail} check(s) out of tolerance", file=out)
    return n_fail == 0


# --------------------------------------------------------------------------- ledger orders
LEDGER_PHASES = tuple(0.05 + 0.1 * k for k in range(10))
LEDGER_QUICK_PHASES = (0.1, 0.3, 0.5, 0.7, 0.9)


def order_checks(rows) -> list:
    """One check per (case, quantity) of ``impact_reference.convergence``: order >= 1.9."""
    out = []
    for r in rows:
        if not np.isfinite(r["order"]):
            continue
        steps = min(r["steps_in_contact"])
        out.append(Check(f"order {r['case']}", f"{r['quantity']} (C {r['courants'][0]:g}..{r['courants'][-1]:g})",
                         ORDER_MIN, r["order"], 0.0, mode="min", steps=steps))
    return out


# --------------------------------------------------------------------------- closure order
def closure_convergence(scene="pour", courants=(0.1, 0.05, 0.025), overrides=(), out=None):
    """The energy-closure residual of a multi-particle scene at several Courant numbers.

    Runs the scene (a preset name or a TOML path; by default ``pour``: 1,200 spheres poured
    into a box with damping, Mindlin friction, wall friction and rolling friction, then
    settled) to its duration at each C and reports |R| / D at the end (D the cumulative
    dissipation of the run), the largest |R| at any time over D, and the observed order
    log(R1/R2)/log(C1/C2). (The ratio |R(t)| / D(t) itself is meaningless at the first impacts,
    where D(t) is a millionth of its final value.) Returns a list of row dicts.
    """
    import os

    from dem_core.scene import Scene

    from dem_core.errors import UsageError

    if any(o.split("=", 1)[0].strip() == "simulation.courant" for o in overrides):
        raise UsageError("--set simulation.courant: the closure study sets the Courant number itself "
                         f"({', '.join(f'{c:g}' for c in courants)})")
    from dem_core.scenes import scene_path

    path = scene_path(scene)
    rows = []
    for C in courants:
        sc = Scene.from_toml(path, overrides=list(overrides) + [f"simulation.courant={C}"])
        sim = sc.build(threads=1)
        steps = int(round(sc.duration() / sim.dt))
        n_chunks = 50
        worst = 0.0
        t0 = time.perf_counter()
        for k in range(n_chunks):
            sim.advance(steps // n_chunks + (1 if k < steps % n_chunks else 0))
            e = sim.energies()
            residual, _ = sim.closure(e)
            worst = max(worst, abs(residual))
        diss = sum(e[t] - sim.initial[t] for t in e if t.startswith("dissipated"))
        if not diss > 0:
            raise UsageError(f"--closure {scene}: the scene dissipates no energy, so its closure residual "
                             "has no measure here; use a scene with damping or friction")
        rows.append({"courant": C, "dt": sim.dt, "steps": sim.step, "residual": residual,
                     "dissipation": diss, "residual_over_dissipation": abs(residual) / diss,
                     "max_residual_over_dissipation": worst / diss, "seconds": time.perf_counter() - t0})
    for a, b in zip(rows[:-1], rows[1:]):
        ok = a["residual"] != 0 and b["residual"] != 0
        b["order"] = (math.log(abs(a["residual"]) / abs(b["residual"])) / math.log(a["courant"] / b["courant"])
                      if ok else math.nan)
    if out is not None:
        print(f"closure residual of scene '{scene}' against the Courant number (R = W_b - dE - D - X at "
              "the end of the run; D = cumulative dissipation)", file=out)
        print(f"{'C':>6} {'dt [s]':>11} {'steps':>8} {'R [J]':>11} {'D [J]':>11} {'|R|/D':>9} "
              f"{'max_t|R|/D':>10} {'order':>6} {'wall [s]':>8}", file=out)
        for r in rows:
            order = f"{r['order']:.2f}" if "order" in r else "-"
            print(f"{r['courant']:>6g} {r['dt']:>11.4e} {r['steps']:>8d} {r['residual']:>11.3e} "
                  f"{r['dissipation']:>11.4e} {r['residual_over_dissipation']:>9.2e} "
                  f"{r['max_residual_over_dissipation']:>10.2e} {order:>6} {r['seconds']:>8.1f}", file=out)
    return rows
