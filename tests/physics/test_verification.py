"""Particle-level verification (Chung & Ooi 2011, Tests 1-4) and conservation/ledger checks.

Every case runs through ``lab.verification`` (the same functions ``grainlab verify``
prints), at the suite's Courant number. Compiled contact models used here (one compilation
each per process): undamped frictionless (Tests 1-2, e = 1, energy gas); damped with Mindlin
wall friction (Tests 3-4, sliding); Mindlin between particles with damping and rolling
friction (momentum, rolling friction).
"""
import io
import math
from functools import lru_cache

import pytest

import tolerances as tol
from lab import verification as V
from dem_core.materials import effective_modulus, hertz_impact, sphere_mass
from dem_core.scenes import impacts


@lru_cache(maxsize=None)
def oblique(angle, courant=None):
    return V.oblique_impact(angle, courant)


def rel(a, b):
    return abs(a - b) / abs(b)


# --------------------------------------------------------------------------- T1 / T2
@pytest.mark.parametrize("case, material", [("T1", "glass"), ("T1", "limestone"), ("T2", "al_alloy")])
def test_closed_form_reproduces_published_values(case, material):
    """The expected values are Chung & Ooi's (to the digits they print)."""
    mat = impacts.material(material)
    if case == "T1":
        m = sphere_mass(V.T1_RADIUS, mat.density)
        h = hertz_impact(0.5 * m, 0.5 * V.T1_RADIUS, effective_modulus(mat, mat), 2 * V.T1_SPEED)
    else:
        m = sphere_mass(V.T2_RADIUS, mat.density)
        h = hertz_impact(m, V.T2_RADIUS, effective_modulus(mat, impacts.RIGID_WALL), V.T2_SPEED)
    d, f, t = V.PUBLISHED[(case, material)]
    assert rel(h.max_overlap, d) < tol.PUBLISHED
    assert rel(h.max_force, f) < tol.PUBLISHED
    assert rel(h.contact_time, t) < tol.PUBLISHED


@pytest.mark.parametrize("material", ["glass", "limestone"])
def test_T1_two_sphere_hertz_impact(material):
    r = V.hertz_two_spheres(material)
    assert r.steps_in_contact > 30   # the impact is resolved
    assert rel(r.max_overlap, r.expected.max_overlap) < tol.HERTZ
    assert rel(r.max_force, r.expected.max_force) < tol.HERTZ
    assert rel(r.contact_time, r.expected.contact_time) < tol.HERTZ


@pytest.mark.parametrize("material", ["al_alloy", "mg_alloy"])
def test_T2_sphere_wall_hertz_impact(material):
    r = V.hertz_sphere_wall(material)
    assert rel(r.max_overlap, r.expected.max_overlap) < tol.HERTZ
    assert rel(r.max_force, r.expected.max_force) < tol.HERTZ
    assert rel(r.contact_time, r.expected.contact_time) < tol.HERTZ


def test_contact_duration_is_interpolated_not_quantised():
    """At a coarse step (C = 0.1, ~30 steps in contact) a step-counted duration would be off by
    up to 1/30; the interpolated one stays within the Hertz tolerance."""
    r = V.hertz_two_spheres("glass", courant=0.1)
    assert r.dt / r.expected.contact_time > 0.02
    assert rel(r.contact_time, r.expected.contact_time) < tol.HERTZ


# --------------------------------------------------------------------------- T3
@pytest.mark.parametrize("factor", V.T3_SPEED_FACTORS, ids=["3.9", "39", "0.39"])
@pytest.mark.parametrize("e", V.T3_RESTITUTIONS)
@pytest.mark.parametrize("material", ["al_oxide", "cast_iron"])
def test_T3_restitution_independent_of_speed(material, e, factor):
    r = V.restitution(material, e, V.T3_SPEED * factor)
    assert rel(r.measured, e) < tol.RESTITUTION


# --------------------------------------------------------------------------- T4
def test_oblique_oracle_limits():
    """The oracle on its own: normal restitution, frictionless limit, rigid-body limit, and
    insensitivity to its integration tolerance."""
    o = V.oblique_oracle(45.0)
    assert abs(o["normal_restitution"] - V.T4_RESTITUTION) < tol.ORACLE
    free = V.oblique_oracle(45.0, mu=0.0)
    assert abs(free["tangential_restitution"] - 1.0) < tol.ORACLE and abs(free["spin"]) < tol.ORACLE
    loose = V.oblique_oracle(45.0, rtol=1e-9)
    assert rel(loose["tangential_restitution"], o["tangential_restitution"]) < tol.ORACLE
    assert rel(loose["spin"], o["spin"]) < tol.ORACLE
    # at 5 degrees the contact starts sticking, at 10 it starts slipping and sticks later
    assert not V.oblique_oracle(5.0)["slipping_at_touch"]
    o10 = V.oblique_oracle(10.0)
    assert o10["slipping_at_touch"] and any(n == "sticks" for n, _ in o10["switches"])
    # well above gross sliding: within 1e-4 of the rigid-body result (the cap acts on the
    # elastic force, the impulse on the total, which differ by the small e = 0.98 dashpot)
    rb = V.rigid_body_sliding(60.0)
    o60 = V.oblique_oracle(60.0)
    assert rel(o60["tangential_restitution"], rb["tangential_restitution"]) < tol.ORACLE_RIGID
    assert rel(o60["spin"], rb["spin"]) < tol.ORACLE_RIGID


@pytest.mark.parametrize("angle", V.T4_ANGLES)
def test_T4_oblique_impact_matches_oracle(angle):
    r = oblique(angle)
    assert rel(r.tangential_restitution, r.oracle["tangential_restitution"]) < tol.OBLIQUE
    assert rel(r.spin, r.oracle["spin"]) < tol.OBLIQUE
    assert rel(r.normal_restitution, V.T4_RESTITUTION) < tol.RESTITUTION


@pytest.mark.parametrize("angle", [a for a in V.T4_ANGLES if a >= V.T4_RIGID_MIN_ANGLE])
def test_T4_oblique_impact_matches_rigid_body_sliding(angle):
    assert math.tan(math.radians(angle)) >= 3.5 * V.T4_FRICTION * (1 + V.T4_RESTITUTION)
    r = oblique(angle)
    assert rel(r.tangential_restitution, r.rigid["tangential_restitution"]) < tol.OBLIQUE
    assert rel(r.spin, r.rigid["spin"]) < tol.OBLIQUE


# --------------------------------------------------------------------------- conservation
def test_momentum_conserved_to_round_off():
    r = V.momentum_conservation()
    assert r.max_contacts >= 10
    assert r.relative_change <= tol.ROUND_OFF


def test_energy_conserved_undamped_frictionless_gas():
    r = V.energy_conservation(steps=20_000)
    assert r.particles >= 200
    for drift in r.drift_per_1e5:
        assert drift < tol.ENERGY_DRIFT
    assert r.error_rms[1] < r.error_rms[0]
    assert abs(r.order - 2.0) <= tol.ENERGY_ORDER, f"order {r.order:.2f}"


# --------------------------------------------------------------------------- ledger
def test_sliding_friction_ledger_equals_mu_fn_slip():
    r = V.sliding_friction()
    assert r.slip_distance > 0
    # the sphere stays at its static overlap, so F_n = m g throughout
    assert r.max_normal_speed < tol.STATIC_NORMAL_SPEED * V.SLIDE_SPEED
    assert rel(r.booked, r.expected) < tol.SLIDING_LEDGER
    assert rel(r.booked, r.rigid_body) < tol.SLIDING_LEDGER


def test_rolling_friction_stop_time():
    r = V.rolling_friction()
    assert rel(r.stop_time, r.expected_stop_time) < tol.ROLLING_STOP
    assert rel(r.dissipated, r.initial_energy) < tol.ROLLING_STOP


# --------------------------------------------------------------------------- the suite
def test_suite_tolerances_are_the_test_tolerances():
    assert V.TOL_HERTZ == tol.HERTZ and V.TOL_RESTITUTION == tol.RESTITUTION
    assert V.TOL_OBLIQUE == tol.OBLIQUE and V.TOL_ROUND_OFF == tol.ROUND_OFF
    assert V.TOL_SLIDING == tol.SLIDING_LEDGER and V.TOL_ROLLING == tol.ROLLING_STOP
    assert V.TOL_ENERGY_DRIFT == tol.ENERGY_DRIFT and V.TOL_ENERGY_ORDER == tol.ENERGY_ORDER


def test_check_rows():
    assert V.Check("c", "q", 2.0, 2.009, 5e-3).passed
    assert not V.Check("c", "q", 2.0, 2.011, 5e-3).passed
    assert V.Check("c", "q", 0.0, 1e-13, 1e-12, mode="abs").passed
    assert not V.Check("c", "q", 0.0, float("nan"), 1e-12, mode="abs").passed


def test_run_verification_quick_prints_table_and_passes():
    out = io.StringIO()
    assert V.run_verification(quick=True, out=out)
    text = out.getvalue()
    assert f"C = {V.DEFAULT_COURANT:g}" in text
    for col in ("case", "quantity", "expected", "measured", "rel. error", "tolerance", "result"):
        assert col in text
    assert "FAIL" not in text
    for case in ("T1 glass", "T2 mg_alloy", "T3 cast_iron", "T4 85 deg", "momentum", "energy",
                 "sliding", "rolling"):
        assert case in text


def test_run_verification_reports_failure():
    """At a coarse step the sticking oblique impact is out of tolerance: the suite says so."""
    out = io.StringIO()
    checks = V.oblique_impact(5.0, courant=0.3).checks
    assert not all(c.passed for c in checks)
    V.print_table(checks, out)
    assert "FAIL" in out.getvalue()


def test_run_verification_returns_false_on_a_failing_row(monkeypatch):
    """One failing row makes the suite fail (cases replaced by stubs: this tests the driver)."""
    class Stub:
        checks = [V.Check("stub", "q", 1.0, 1.0, 0.0), V.Check("stub", "q", 1.0, 2.0, 0.1)]
        error_rms = (2.0, 1.0)
        courants = (0.2, 0.1)
        steps = (1, 2)

    for name in ("hertz_two_spheres", "hertz_sphere_wall", "restitution", "oblique_impact",
                 "momentum_conservation", "energy_conservation", "sliding_friction",
                 "rolling_friction"):
        monkeypatch.setattr(V, name, lambda *a, **k: Stub())
    # a ledger term converging at first order fails its order row
    row = {"case": "stub", "quantity": "q", "errors": [2.0, 1.0], "phase_errors": [[2.0], [1.0]],
           "courants": (0.2, 0.1), "steps_in_contact": (10.0, 20.0), "order": 1.0}
    monkeypatch.setattr(V, "ledger_convergence", lambda *a, **k: [row])
    out = io.StringIO()
    assert not V.run_verification(quick=True, out=out)
    assert "FAIL" in out.getvalue() and "verification FAILED" in out.getvalue()
