"""Leaf kernels against independent formulas."""
import math

import numpy as np
import pytest

from dem_core._math import rotate_rescale_tangent
from dem_core.contact.damping import damping_from_restitution, restitution_from_damping
from dem_core.contact.normal import hertz_energy, hertz_force, hertz_tangent_stiffness
from dem_core.contact.rolling import rolling_projection
from dem_core.contact.tangential import coulomb_force, mindlin_update
from dem_core.materials import Material, effective_modulus, effective_shear_modulus, hertz_impact
from tolerances import FINITE_DIFFERENCE, INVERSE, PUBLISHED, ROUND_OFF


def test_hertz_force_is_minus_gradient_of_energy():
    e_eff, r_eff = 5e10, 5e-4
    for overlap in (1e-7, 1e-6, 1e-5):
        h = overlap * 1e-6
        e = lambda d: hertz_energy(d, math.sqrt(r_eff * d), e_eff)
        numeric = (e(overlap + h) - e(overlap - h)) / (2 * h)
        assert hertz_force(overlap, math.sqrt(r_eff * overlap), e_eff) == pytest.approx(numeric, rel=FINITE_DIFFERENCE)
        f = lambda d: hertz_force(d, math.sqrt(r_eff * d), e_eff)
        stiff = (f(overlap + h) - f(overlap - h)) / (2 * h)
        assert hertz_tangent_stiffness(math.sqrt(r_eff * overlap), e_eff) == pytest.approx(stiff, rel=FINITE_DIFFERENCE)


def test_effective_properties_like_and_rigid():
    steel = Material.from_shear_modulus("steel", 7800, 79e9, 0.28)
    e = steel.young_modulus
    assert effective_modulus(steel, steel) == pytest.approx(e / (2 * (1 - 0.28 ** 2)))
    rigid = Material("wall", rigid=True)
    assert effective_modulus(steel, rigid) == pytest.approx(e / (1 - 0.28 ** 2))
    g = steel.shear_modulus
    # docs/model.md: for like materials 8 G* equals the paper's 2 (G/(2-nu) + G/(2-nu))
    assert 8 * effective_shear_modulus(steel, steel) == pytest.approx(4 * g / (2 - 0.28))


def test_hertz_impact_matches_chung_ooi_table():
    # Chung & Ooi (2011) Test 1, glass: 274.1 um, 10.70 kN, 40.34 us
    glass = Material("glass", 2800, 48e9, 0.20)
    m = 2800 * 4 / 3 * math.pi * 0.01 ** 3
    h = hertz_impact(m / 2, 0.005, effective_modulus(glass, glass), 20.0)
    assert h.max_overlap == pytest.approx(274.1e-6, rel=PUBLISHED)
    assert h.max_force == pytest.approx(10.70e3, rel=PUBLISHED)
    assert h.contact_time == pytest.approx(40.34e-6, rel=PUBLISHED)


def test_restitution_curve_is_monotone_and_invertible():
    prev = 1.0
    for dn in (0.01, 0.05, 0.2, 0.5, 1.0):
        e = restitution_from_damping(dn)
        assert 0 < e < prev
        prev = e
        assert damping_from_restitution(e) == pytest.approx(dn, rel=INVERSE)
    assert restitution_from_damping(0.0) == 1.0
    assert damping_from_restitution(1.0) == 0.0
    with pytest.raises(ValueError):
        damping_from_restitution(0.0)


def test_mindlin_update_caps_and_reports_slip_work():
    kt, cap = 1e5, 1.0
    # stick: a small displacement loads the spring linearly
    fx, fy, fz, slip, sliding = mindlin_update(0.0, 0.0, 0.0, kt, 1e-6, 0.0, 0.0, cap)
    assert (fx, slip, sliding) == (pytest.approx(-0.1), 0.0, False)
    # slide from rest: the trial force 3 N is scaled back to 1 N; slip displacement 2e-5 m,
    # booked at the mean of the start (0 N) and end (1 N) forces
    fx, fy, fz, slip, sliding = mindlin_update(0.0, 0.0, 0.0, kt, 3e-5, 0.0, 0.0, cap)
    assert sliding and fx == pytest.approx(-1.0) and slip == pytest.approx(0.5 * cap * 2e-5)
    # gross sliding on a falling limit: 0.8 N at the start, 0.6 N at the end; slip
    # (0.8 + 1e5 * 3e-5 - 0.6) / 1e5 = 3.2e-5 m at the mean force 0.7 N
    fx, fy, fz, slip, sliding = mindlin_update(-0.8, 0.0, 0.0, kt, 3e-5, 0.0, 0.0, 0.6)
    assert sliding and fx == pytest.approx(-0.6) and slip == pytest.approx(0.7 * 3.2e-5)


def test_coulomb_force_regularised():
    fx, fy, fz, sliding = coulomb_force(1.0, 0.0, 0.0, 0.5, 2.0)
    assert (fx, sliding) == (pytest.approx(-0.5), False)
    fx, fy, fz, sliding = coulomb_force(0.0, 10.0, 0.0, 0.5, 2.0)
    assert (fy, sliding) == (pytest.approx(-2.0), True)
    assert coulomb_force(0.0, 0.0, 0.0, 0.5, 2.0)[:3] == (0.0, 0.0, 0.0)


def test_rotate_rescale_keeps_magnitude_in_new_plane():
    rng = np.random.default_rng(0)
    for _ in range(20):
        f = rng.normal(size=3)
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        g = np.array(rotate_rescale_tangent(*f, *n))
        assert abs(g @ n) < ROUND_OFF
        assert np.linalg.norm(g) == pytest.approx(np.linalg.norm(f))


def test_rolling_projection_never_reverses_spin():
    w, m = np.array([3.0, -1.0, 2.0]), None
    inertia, dt = 1e-6, 1e-3
    nw = np.array(rolling_projection(*w, 1e-3, inertia, dt)[:3])     # small torque: slows
    assert np.dot(nw, w) > 0 and np.linalg.norm(nw) < np.linalg.norm(w)
    assert np.allclose(np.cross(nw, w), 0, atol=ROUND_OFF)
    nw = np.array(rolling_projection(*w, 1.0, inertia, dt)[:3])      # large torque: stops
    assert np.all(nw == 0.0)


def test_index_range_guard_refuses_what_32_bit_indices_cannot_address():
    # the kernels index particles as int32 and list slots as uint32: a scene beyond that is
    # refused by name, never wrapped around
    from dem_core.errors import SceneError
    from dem_core.neighbors import MAX_PARTICLES, MAX_SLOTS, _check_index_range

    _check_index_range(MAX_PARTICLES, MAX_SLOTS)
    with pytest.raises(SceneError, match="pairs in a Verlet list"):
        _check_index_range(1000, MAX_SLOTS + 1)
    with pytest.raises(SceneError, match="2,147,483,648 particles: the kernels index at most"):
        _check_index_range(MAX_PARTICLES + 1, 10)
