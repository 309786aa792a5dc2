"""Viscous damping of the paper and the exact restitution curve e(Dn) (docs/model.md section 3).

F_dn = -Cn v_n, Cn = Dn sqrt(6 m* E* sqrt(R* delta)); F_dt = -Ct v_t, Ct = Dt sqrt(6 m* E* sqrt(R* delta)).

With this delta^(1/4) dashpot the impact is self-similar: in units delta0 = (m* v^2 / Kn)^(2/5)
and t0 = delta0 / v it reads

    xi'' + a xi^(1/4) xi' + xi^(3/2) = 0,   xi(0) = 0, xi'(0) = 1,   a = sqrt(4.5) Dn,

(Cn = Dn sqrt(4.5 m* Kn) delta^(1/4) because E* sqrt(R*) = 3/4 Kn), so the restitution
coefficient depends on Dn alone. grainlab clamps the total normal force at zero (no pull at
separation): the contact ends when xi^(3/2) + a xi^(1/4) xi' reaches 0, and the sphere leaves
with the speed it has then. ``restitution_from_damping`` integrates that equation once
(DOP853, rtol 1e-12); ``damping_from_restitution`` inverts it with Brent's method.
"""
import math
from functools import lru_cache

from numba import njit
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from .._config import LEAF

_SQRT_4_5 = math.sqrt(4.5)


@njit(**LEAF)
def viscous_coefficient(damping_factor, m_eff, e_eff, sqrt_r_overlap):
    """C [N s/m] = D sqrt(6 m* E* sqrt(R* delta))."""
    return damping_factor * math.sqrt(6.0 * m_eff * e_eff * sqrt_r_overlap)


# Taylor coefficients of the interval mean of (1 + u)^(1/4) over u in [-r, r]:
# 1 + p(p-1)/6 r^2 + p(p-1)(p-2)(p-3)/120 r^4 + O(r^6) with p = 1/4
_MEAN_C2 = 0.25 * (0.25 - 1.0) / 6.0
_MEAN_C4 = 0.25 * (0.25 - 1.0) * (0.25 - 2.0) * (0.25 - 3.0) / 120.0
_MEAN_TAYLOR_MAX = 0.25     # below this r the truncation error is < 1e-6 of the coefficient


@njit(**LEAF)
def dashpot_interval_factor(overlap, half_travel, first, inv_overlap):
    """<delta^(1/4)> / delta^(1/4) over the interval a velocity-Verlet force acts for [1].

    The kicks apply the force of step n for dt/2 on either side of t(n), i.e. over
    [t(n) - dt/2, t(n) + dt/2], during which the overlap moves by about +/- ``half_travel``
    [m] (half the overlap change of one step). The viscous coefficient grows as delta^(1/4)
    from zero at first touch: sampling it at t(n) makes the impulse of a contact's first steps
    wrong by O(dt^(5/4)), which caps the whole impact (restitution, rebound spin, the
    damping work) at order 5/4 in dt. The mean of delta^(1/4) over the interval, with delta
    linear in t and zero outside the contact, restores order 2:

        mean = (hi^(5/4) - lo^(5/4)) / (5/4 (2 half_travel)),  hi, lo = delta +/- half_travel,

    where on the contact's first step (``first``: it did not touch at the previous step) the
    interval starts at the touch, lo = 0 (the impulse since first contact). Away from the
    touch (half_travel < delta / 4) the even Taylor series of the same mean is used (exact to
    1e-6 of the coefficient, and free of the cancellation in hi^(5/4) - lo^(5/4)); a contact
    at rest gets 1. ``inv_overlap`` is 1 / delta, which the contact pass has at hand (the
    series then needs no division of its own).
    """
    if not half_travel > 0.0:
        return 1.0
    if first or half_travel >= _MEAN_TAYLOR_MAX * overlap:
        hi = overlap + half_travel
        lo = 0.0 if first else max(overlap - half_travel, 0.0)
        mean = (hi * math.sqrt(math.sqrt(hi)) - lo * math.sqrt(math.sqrt(lo))) / (2.5 * half_travel)
        return mean / math.sqrt(math.sqrt(overlap))
    r = half_travel * inv_overlap
    r2 = r * r
    return 1.0 + r2 * (_MEAN_C2 + _MEAN_C4 * r2)


def _impact_rhs(_t, y, a):
    xi, v = y
    xi_pos = xi if xi > 0.0 else 0.0
    return [v, -(xi_pos ** 1.5) - a * (xi_pos ** 0.25) * v]


@lru_cache(maxsize=4096)
def restitution_from_damping(damping_factor: float, clamp: bool = True) -> float:
    """Normal restitution coefficient e [1] of the damped Hertz impact for Dn >= 0."""
    if damping_factor < 0 or not math.isfinite(damping_factor):
        raise ValueError(f"normal damping factor Dn = {damping_factor!r} must be finite and >= 0")
    if damping_factor == 0.0:
        return 1.0
    a = _SQRT_4_5 * damping_factor

    def separated(_t, y, a):
        return y[0]

    separated.terminal = True
    separated.direction = -1

    def force_zero(_t, y, a):
        xi = max(y[0], 0.0)
        return xi ** 1.5 + a * xi ** 0.25 * y[1]

    force_zero.terminal = True
    force_zero.direction = -1
    events = [separated, force_zero] if clamp else [separated]
    # start just inside the contact: xi = eps, xi' = 1 (the force is ~0 there)
    eps = 1e-12
    sol = solve_ivp(_impact_rhs, (0.0, 50.0), [eps, 1.0], args=(a,), method="DOP853",
                    rtol=1e-12, atol=1e-15, events=events, max_step=0.01)
    hits = [ev for ev in sol.y_events if len(ev)]
    if not hits:
        raise RuntimeError(f"restitution integration for Dn={damping_factor} did not end")
    # the first terminal event that fired
    t_end = min(t[0] for t in sol.t_events if len(t))
    for t_ev, y_ev in zip(sol.t_events, sol.y_events):
        if len(t_ev) and t_ev[0] == t_end:
            return float(max(0.0, -y_ev[0][1]))
    raise RuntimeError("unreachable")


@lru_cache(maxsize=1024)
def damping_from_restitution(restitution: float, clamp: bool = True) -> float:
    """Dn [1] such that the damped Hertz impact rebounds with restitution e in (0, 1]."""
    if not (0.0 < restitution <= 1.0):
        raise ValueError(f"restitution = {restitution!r} must lie in (0, 1]")
    if restitution == 1.0:
        return 0.0
    lo, hi = 0.0, 1.0
    while restitution_from_damping(hi, clamp) > restitution:
        hi *= 2.0
        if hi > 1e6:
            raise ValueError(f"restitution = {restitution!r} is too small to reach")
    return brentq(lambda d: restitution_from_damping(d, clamp) - restitution, lo, hi,
                  xtol=1e-14, rtol=1e-13, maxiter=200)
