"""Property-based tests of the leaf contact laws (hypothesis): invariants that must hold for
every input, not only for the hand-picked cases of test_kernels.py."""
import math
import os

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dem_core._math import rotate_rescale_tangent
from dem_core.contact.normal import hertz_energy, hertz_force
from dem_core.contact.rolling import rolling_projection
from dem_core.contact.damping import dashpot_interval_factor
from dem_core.contact.tangential import (cap_total_force, coulomb_force, mean_sqrt_r_overlap,
                                        mean_sqrt_r_overlap_step, mindlin_update)
from tolerances import (ANTIPARALLEL, DASHPOT_MEAN, DROPPED_SPRING, FEW_ULP, FLOOR, MINDLIN_MEAN, QUADRATURE, ROUND_OFF,
                        SLIP_WORK)

# derandomize: `make test` draws the same examples every run (a failure is reproducible, never
# a flake); GRAINLAB_HYPOTHESIS_EXAMPLES=5000 explores further
PROFILE = settings(max_examples=int(os.environ.get("GRAINLAB_HYPOTHESIS_EXAMPLES", "300")),
                   deadline=None, derandomize=os.environ.get("GRAINLAB_HYPOTHESIS_EXAMPLES") is None)


def magnitudes(lo, hi, signed=True):
    """0 or a float of magnitude in [lo, hi]: the physical range of a contact quantity (values
    near 1e-300 would only test the underflow of the test's own norms)."""
    mag = st.floats(lo, hi, allow_nan=False, allow_infinity=False)
    values = st.one_of(mag, mag.map(lambda x: -x)) if signed else mag
    return st.one_of(st.just(0.0), values)


component = magnitudes(1e-12, 1e3)
vector = st.tuples(component, component, component)
small = magnitudes(1e-15, 1e-4)
displacement = st.tuples(small, small, small)
positive = st.floats(1e-6, 1e9, allow_nan=False, allow_infinity=False)
cap_value = magnitudes(1e-9, 1e3, signed=False)


def norm(v):
    return math.sqrt(sum(c * c for c in v))


@PROFILE
@given(spring=vector, kt=positive, du=displacement, cap=cap_value)
def test_mindlin_spring_obeys_coulomb_and_books_nonnegative_slip(spring, kt, du, cap):
    fx, fy, fz, slip, sliding = mindlin_update(*spring, kt, *du, cap)
    trial = [spring[k] - kt * du[k] for k in range(3)]
    new = (fx, fy, fz)
    # the kernel may fuse the multiply-add (one rounding): compare at the scale of its terms
    scale = ROUND_OFF * (norm(spring) + kt * norm(du))
    assert slip >= 0.0
    if sliding:
        # scaled back along the trial force onto the Coulomb circle; the slip work is the
        # step-averaged force (the spring at the start and the limit at the end) times the slip
        # displacement (|trial| - cap) / kt
        assert norm(trial) >= cap - scale
        assert math.isclose(norm(new), cap, rel_tol=ROUND_OFF, abs_tol=FLOOR)
        mean_force = 0.5 * (norm(spring) + cap)
        assert math.isclose(slip, mean_force * (norm(trial) - cap) / kt, rel_tol=SLIP_WORK,
                            abs_tol=mean_force * scale / kt + FLOOR)
        if cap > 0:
            assert np.dot(new, trial) >= 0.0
    else:
        assert np.allclose(new, trial, rtol=0.0, atol=scale + FLOOR) and slip == 0.0
        assert norm(new) <= cap * (1 + ROUND_OFF)


@PROFILE
@given(v=vector, ct=magnitudes(1e-9, 1e6, signed=False), cap=cap_value)
def test_coulomb_force_opposes_slip_and_never_exceeds_either_limit(v, ct, cap):
    fx, fy, fz, sliding = coulomb_force(*v, ct, cap)
    f = (fx, fy, fz)
    assert np.dot(f, v) <= 0.0                       # it dissipates, never drives
    assert norm(f) <= cap * (1 + ROUND_OFF) + FLOOR
    assert norm(f) <= ct * norm(v) * (1 + ROUND_OFF) + FLOOR
    if norm(f) > 0:
        # antiparallel to v
        cosine = np.dot(f, v) / (norm(f) * norm(v))
        assert cosine < -1 + ANTIPARALLEL


@PROFILE
@given(f=vector, n0=vector, turn=st.tuples(*[st.floats(-0.5, 0.5)] * 3))
def test_rotated_spring_lies_in_the_new_tangent_plane_with_its_length(f, n0, turn):
    # a stored spring lies in the old tangent plane (normal n0); the normal then turns by up to
    # ~0.9 rad (a step turns it by far less)
    if norm(n0) < 1e-3:
        return
    n0 = np.array(n0) / norm(n0)
    raw = norm(f)
    f = np.array(f) - np.dot(f, n0) * n0
    if np.linalg.norm(f) <= 1e-6 * raw:
        return                       # f was along n0: what is left is round-off, not a spring
    n = n0 + np.array(turn)
    n /= np.linalg.norm(n)
    g = rotate_rescale_tangent(*f, *n)
    size = np.linalg.norm(f)
    if g == (0.0, 0.0, 0.0):
        # dropped only when the spring is zero or (numerically) along the new normal
        assert size == 0.0 or np.linalg.norm(np.cross(f, n)) <= DROPPED_SPRING * size
        return
    assert abs(np.dot(g, n)) <= ROUND_OFF * size
    assert math.isclose(np.linalg.norm(g), size, rel_tol=ROUND_OFF)
    # a spring already in the plane keeps its direction
    h = rotate_rescale_tangent(*g, *n)
    assert np.allclose(h, g, rtol=ROUND_OFF, atol=ROUND_OFF * size)


@PROFILE
@given(w=vector, strength=st.floats(0.0, 1e-2, allow_nan=False),
       inertia=st.floats(1e-12, 1e-6), dt=st.floats(1e-9, 1e-5))
def test_rolling_friction_slows_the_spin_without_reversing_it(w, strength, inertia, dt):
    nwx, nwy, nwz, mx, my, mz = rolling_projection(*w, strength, inertia, dt)
    nw = (nwx, nwy, nwz)
    assert norm(nw) <= norm(w) * (1 + FEW_ULP)
    assert np.dot(nw, w) >= 0.0                      # same direction or stopped
    assert np.dot((mx, my, mz), w) <= 0.0            # the torque dissipates
    # the torque never exceeds the strength S (|M| = I |dw| / dt <= S), up to the rounding of
    # the spin difference it is computed from (a few ulp of |w|, times I / dt)
    rounding = 4 * np.finfo(float).eps * norm(w) * inertia / dt
    assert norm((mx, my, mz)) <= strength * (1 + ROUND_OFF) + rounding


@PROFILE
@given(overlap=st.floats(1e-12, 1e-4), r_eff=st.floats(1e-5, 1e-2), e_eff=positive)
def test_hertz_energy_is_two_fifths_force_times_overlap(overlap, r_eff, e_eff):
    # E = 8/15 E* sqrt(R) d^(5/2) and F = 4/3 E* sqrt(R) d^(3/2): E = 2/5 F d for every contact
    s = math.sqrt(r_eff * overlap)
    force = hertz_force(overlap, s, e_eff)
    assert force > 0.0
    assert math.isclose(hertz_energy(overlap, s, e_eff), 0.4 * force * overlap, rel_tol=ROUND_OFF)


def _mean_power(lo, hi, p):
    """Independent quadrature: the mean of max(x, 0)^p over x linear from lo to hi."""
    from scipy.integrate import quad

    if hi == lo:
        return max(lo, 0.0) ** p
    a, b = min(lo, hi), max(lo, hi)
    if b <= 0.0:
        return 0.0
    if a > 0.0:
        # x = a + (b - a) u: the mean over u in [0, 1], well conditioned however short the step
        val, _ = quad(lambda u: (a + (b - a) * u) ** p, 0.0, 1.0, epsabs=0.0, epsrel=QUADRATURE)
        return val
    # from the touch x = 0: substitute x = b u^2 (the root singularity becomes smooth)
    val, _ = quad(lambda u: (b * u * u) ** p * 2.0 * b * u, 0.0, 1.0, epsabs=0.0, epsrel=QUADRATURE,
                  limit=200)
    return val / (b - a)


@PROFILE
@given(overlap=st.floats(1e-9, 1e-3), ratio=st.floats(0.0, 3.0), first=st.booleans())
def test_dashpot_interval_factor_is_the_mean_over_the_kick_interval(overlap, ratio, first):
    # delta^(1/4) averaged over [delta - s, delta + s] (from the touch on the first step,
    # zero where the contact is open), relative to its value at the step
    half = ratio * overlap
    if first and half < 0.5 * overlap:
        half = 0.5 * overlap + half   # a first step: the previous step was open, so s > delta / 2
    got = dashpot_interval_factor(overlap, half, first, 1.0 / overlap)
    hi = overlap + half
    if half == 0.0:
        expected = 1.0
    elif first or overlap - half <= 0.0:
        # open until delta = 0: the integral over the touching part, over the whole interval
        expected = _mean_power(0.0, hi, 0.25) * hi / (2 * half) / overlap ** 0.25
    else:
        expected = _mean_power(overlap - half, hi, 0.25) / overlap ** 0.25
    assert math.isclose(got, expected, rel_tol=DASHPOT_MEAN)


@PROFILE
@given(start=st.floats(-1e-4, 1e-4), end=st.floats(1e-12, 1e-4), r_eff=st.floats(1e-5, 1e-2))
def test_mindlin_stiffness_is_the_mean_over_the_step(start, end, r_eff):
    got = mean_sqrt_r_overlap(r_eff, start, end)
    expected = math.sqrt(r_eff) * _mean_power(start, end, 0.5)
    assert math.isclose(got, expected, rel_tol=MINDLIN_MEAN, abs_tol=FLOOR)


@PROFILE
@given(spring=vector, dashpot=vector, cap=cap_value)
def test_dashpot_inside_the_cap_never_exceeds_coulomb_and_dissipates(spring, dashpot, cap):
    s = np.array(spring)
    if norm(s) > cap:                      # the spring is always within the cap when this runs
        s = s * (cap / norm(s))
    dx, dy, dz, limited = cap_total_force(*s, *dashpot, cap)
    applied = np.array((dx, dy, dz))
    total = s + applied
    assert norm(total) <= cap * (1 + ROUND_OFF) + FLOOR
    # what the dashpot applies works against the sliding velocity (v_t is along -dashpot)
    assert np.dot(applied, dashpot) >= -ROUND_OFF * norm(dashpot) * (norm(s) + norm(dashpot))
    if not limited:
        assert tuple(applied) == tuple(dashpot)


@PROFILE
@given(f=st.tuples(magnitudes(1e-9, 1e3), magnitudes(1e-9, 1e3), magnitudes(1e-9, 1e3)),
       n0=st.tuples(st.floats(-1.0, 1.0), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
       turn=st.floats(0.0, 2e-2))
def test_rotation_series_is_the_direct_quotient_to_rounding(f, n0, turn):
    # the spring in the old tangent plane, the normal turned by an angle of about `turn`
    # (below 1e-2 the series of the rescale factor is taken, above it the direct quotient)
    n0 = np.array(n0)
    if np.linalg.norm(n0) < 0.1:
        return
    n0 /= np.linalg.norm(n0)
    raw = norm(f)
    f = np.array(f) - np.dot(f, n0) * n0
    size = np.linalg.norm(f)
    if size <= 1e-6 * raw:
        return                       # f was along n0: what is left is round-off, not a spring
    n = n0 + turn * f / size
    n /= np.linalg.norm(n)
    got = np.array(rotate_rescale_tangent(*f, *n))
    p = f - np.dot(f, n) * n
    direct = p * math.sqrt(np.dot(f, f) / np.dot(p, p))
    assert np.allclose(got, direct, rtol=FEW_ULP, atol=FEW_ULP * size)


@PROFILE
@given(end=st.floats(1e-12, 1e-4), change=st.floats(-2e-3, 2e-3), r_eff=st.floats(1e-5, 1e-2))
def test_step_mean_from_the_end_overlap_is_the_mean_over_the_step(end, change, r_eff):
    # the contact pass's form of the spring's step mean (series in the overlap's relative
    # change while it is below 1e-3, the general mean beyond) against the general mean
    start = end * (1.0 + change)
    got = mean_sqrt_r_overlap_step(math.sqrt(r_eff * end), 1.0 / end, r_eff, start, end)
    assert math.isclose(got, mean_sqrt_r_overlap(r_eff, start, end), rel_tol=FEW_ULP)
