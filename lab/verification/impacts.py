"""The impact benchmarks of Chung & Ooi (2011): Tests 1-2 (Hertz: two spheres, a sphere on a
wall), Test 3 (the coefficient of restitution at several speeds) and Test 4 (the oblique impact,
against an independent integration of its contact law and against rigid-body sliding)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dem_core.materials import HertzImpact, effective_modulus, hertz_impact, sphere_mass
from dem_core.scenes import impacts as scenes
from lab.impact_reference import oblique_reference

from .common import (T1_RADIUS, T1_SPEED, T2_RADIUS, T2_SPEED, T3_RADIUS, T3_SPEED, T4_FRICTION, T4_RADIUS,
                     T4_RESTITUTION, T4_RIGID_MIN_ANGLE, T4_SPEED, TOL_HERTZ, TOL_OBLIQUE, TOL_RESTITUTION,
                     Check, _courant)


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
