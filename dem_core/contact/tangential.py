"""Tangential contact force: two models (docs/model.md section 4).

``mindlin``: Mindlin-Deresiewicz incremental spring with per-contact history,
dF_ct = -Kt du_t with Kt = 8 G* sqrt(R* delta) (Mindlin & Deresiewicz 1953; the no-slip
stiffness used by Di Renzo & Di Maio 2004 and LIGGGHTS), capped by Coulomb |F_ct| <= mu |F_cn|.
A tangential dashpot, when a scene has one, acts inside the cap (``cap_total_force``) unless the
scene asks for the paper's form, where it is added outside the cap.

``coulomb``: history-free Coulomb force regularised by the tangential dashpot,
F_ct = -min(mu |F_cn|, Ct |v_t|) v_t / |v_t|; below the cap it is a viscous law, and the work it
does there is booked as tangential damping (sub-cap friction), not as sliding friction.
``coulomb_paper``: the paper's Coulomb-only model as written ("only the maximum force obtained
by Coulomb's law", no history): F_ct = -mu |F_cn| v_t / |v_t| for v_t != 0 and 0 at v_t = 0. It
has no sticking state: a contact that should stick sees v_t reverse from step to step and the
force flip with it (chatter), so its results depend on the time step (the paper's finding);
every step of it is sliding and its work is friction.
"""
import math
from typing import NamedTuple

from numba import njit

from .._config import LEAF


@njit(**LEAF)
def mindlin_stiffness(sqrt_r_overlap, g_eff):
    """Kt [N/m] = 8 G* sqrt(R* delta)."""
    return 8.0 * g_eff * sqrt_r_overlap


# Taylor coefficients of the mean of sqrt(1 + u) over u in [-r, r] (p = 1/2):
# 1 + p(p-1)/6 r^2 + p(p-1)(p-2)(p-3)/120 r^4 + O(r^6)
_SQRT_C2 = 0.5 * (0.5 - 1.0) / 6.0
_SQRT_C4 = 0.5 * (0.5 - 1.0) * (0.5 - 2.0) * (0.5 - 3.0) / 120.0
_SQRT_TAYLOR_MAX = 0.25     # truncation error below 2e-6 of the stiffness


@njit(**LEAF)
def mean_sqrt_r_overlap(r_eff, overlap_start, overlap_end):
    """Mean of sqrt(R* max(delta, 0)) [m] over a step in which delta goes linearly from
    ``overlap_start`` to ``overlap_end``.

    The Mindlin increment of a step is dF = -int Kt v_t dt = -8 G* v_t dt <sqrt(R* delta)>.
    The stiffness grows as sqrt(delta) from zero at first touch, so its value at the mid-step
    overlap makes the spring's first steps wrong by O(dt^(3/2)); the error then stays in the
    spring for the life of the contact and caps the rebound and the slip work at order 3/2. The
    mean over the step, exact for a linear delta and zero before touch (the step on which the
    contact began loads the spring only from the touch on), keeps the spring second order:

        <sqrt delta> = 2/3 (hi^(3/2) - lo^(3/2)) / (hi - lo)

    and, away from the touch (half-width below a quarter of the mid-step overlap), its even
    Taylor series about the midpoint (free of the cancellation of that difference).
    """
    a = overlap_start
    b = overlap_end
    mid = 0.5 * (a + b)
    half = 0.5 * abs(b - a)
    if a > 0.0 and b > 0.0 and half < _SQRT_TAYLOR_MAX * mid:
        r = half / mid
        r2 = r * r
        return math.sqrt(r_eff * mid) * (1.0 + r2 * (_SQRT_C2 + _SQRT_C4 * r2))
    pa = a if a > 0.0 else 0.0
    pb = b if b > 0.0 else 0.0
    if b == a:
        return math.sqrt(r_eff * pa)
    return (2.0 / 3.0) * (math.sqrt(r_eff * pb) * pb - math.sqrt(r_eff * pa) * pa) / (b - a)


# the series of g(v) = int_0^1 sqrt(1 + v t) dt to v^4 (coefficients C(1/2, k) / (k + 1)):
# below this |v| its first dropped term, 7/1536 v^5, is under 5e-18 of g
_STEP_SERIES_MAX = 1e-3
_G1 = 1.0 / 4.0
_G2 = -1.0 / 24.0
_G3 = 1.0 / 64.0
_G4 = -1.0 / 128.0


@njit(**LEAF)
def mean_sqrt_r_overlap_step(sqrt_r_overlap, inv_overlap, r_eff, overlap_start, overlap_end):
    """``mean_sqrt_r_overlap(r_eff, overlap_start, overlap_end)`` for a contact whose
    sqrt(R* delta) and 1 / delta at the end of the step are already known.

    The mean is sqrt(R* delta_end) g(v) with v = (delta_start - delta_end) / delta_end and
    g(v) = int_0^1 sqrt(1 + v t) dt. While the overlap changes by less than 1e-3 of itself in
    a step (enduring, slowly loaded contacts; the steps of an impact mostly do not) g is its
    series to v^4, exact to rounding, and the stiffness needs no square root or division of its
    own once the step's overlap and its reciprocal are known. Larger changes take
    ``mean_sqrt_r_overlap``.
    """
    v = (overlap_start - overlap_end) * inv_overlap
    if abs(v) < _STEP_SERIES_MAX:
        return sqrt_r_overlap * (1.0 + v * (_G1 + v * (_G2 + v * (_G3 + v * _G4))))
    return mean_sqrt_r_overlap(r_eff, overlap_start, overlap_end)


@njit(**LEAF)
def mindlin_update(fx, fy, fz, kt, dux, duy, duz, cap):
    """Increment a tangential spring force by a tangential displacement and apply Coulomb.

    fx, fy, fz : spring force at the start of the step, already in the current tangent plane [N]
    kt : tangential stiffness [N/m]; du : relative tangential displacement of i w.r.t. j [m]
    cap : Coulomb limit mu |F_cn| at the end of the step [N]

    Returns the new spring force (3 floats), the slip work of the step [J] and whether it slid.
    The slip is the part of the displacement the spring did not take up,
    s = (|F_trial| - cap) / kt, and its work is booked at the step-averaged limit,
    1/2 (|F_start| + cap) s (the trapezoid rule, like every other work term: in gross sliding
    |F_start| is the previous step's limit, so the slip work and the spring's stored work are
    both second order in dt; the end-of-step limit alone, cap s as in YADE's
    ``Law2_ScGeom_FrictPhys_CundallStrack``, is first order). It is >= 0.
    """
    tx = fx - kt * dux
    ty = fy - kt * duy
    tz = fz - kt * duz
    mag2 = tx * tx + ty * ty + tz * tz
    # squares first, with a margin far above rounding, so that a sticking contact needs no
    # square root; the test inside decides as |F_trial| > cap, exactly
    if mag2 > cap * cap * 0.9999999:
        mag = math.sqrt(mag2)
        if mag > cap:
            scale = cap / mag
            slip_work = 0.0
            if kt > 0.0:
                start = math.sqrt(fx * fx + fy * fy + fz * fz)
                slip_work = 0.5 * (start + cap) * (mag - cap) / kt
            return tx * scale, ty * scale, tz * scale, slip_work, True
    return tx, ty, tz, 0.0, False


@njit(**LEAF)
def cap_total_force(sx, sy, sz, dx, dy, dz, cap):
    """The tangential dashpot inside the Coulomb limit: |F_spring + F_dashpot| <= cap.

    s : spring force, already within the cap [N]; d : the viscous force -Ct v_t [N].
    Returns the dashpot force actually applied (3 floats) [N] and whether it was limited: when
    |s + d| > cap the total is scaled radially back onto the cap, and the dashpot supplies
    what the spring leaves. The applied part still opposes the sliding velocity
    ((F - s) . d >= 0 for |s| <= cap < |s + d|), so its work is a dissipation.
    """
    tx = sx + dx
    ty = sy + dy
    tz = sz + dz
    m2 = tx * tx + ty * ty + tz * tz
    if m2 > cap * cap:
        scale = cap / math.sqrt(m2)
        return tx * scale - sx, ty * scale - sy, tz * scale - sz, True
    return dx, dy, dz, False


@njit(**LEAF)
def coulomb_force(vtx, vty, vtz, ct, cap):
    """History-free regularised Coulomb force [N] opposing the tangential velocity.

    Returns the force (3 floats) and whether the Coulomb limit is active (sliding).
    """
    speed = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
    if speed == 0.0:
        return 0.0, 0.0, 0.0, False
    viscous = ct * speed
    sliding = viscous > cap
    mag = cap if sliding else viscous
    scale = -mag / speed
    return vtx * scale, vty * scale, vtz * scale, sliding


@njit(**LEAF)
def coulomb_kinetic_force(vtx, vty, vtz, cap):
    """The paper's Coulomb-only force [N]: the full limit ``cap`` opposing the tangential
    velocity, zero when it vanishes. Returns the force (3 floats) and whether it acts (sliding).
    """
    speed = math.sqrt(vtx * vtx + vty * vty + vtz * vtz)
    if speed == 0.0:
        return 0.0, 0.0, 0.0, False
    scale = -cap / speed
    return vtx * scale, vty * scale, vtz * scale, True


class TangentialLaw(NamedTuple):
    """One row of the tangential-law registry (``TANGENTIAL_LAWS``).

    name : the value of ``model.tangential`` (and of ``ContactSpec.tangential``)
    stiffness : for a spring law, the kernel (mean sqrt(R* delta) over the step [m], G* [Pa])
        -> Kt [N/m] of an incremental spring kept in the contact history, rotated with the
        contact and capped by Coulomb (``mindlin_update``); None for a law without a spring
    viscous : the law's force is the tangential dashpot capped by Coulomb (``coulomb_force``):
        it needs a damping factor Dt > 0, and its work is friction while the cap holds it and
        tangential damping below the cap
    summary : one line for listings and error messages
    kinetic : the law's force is the full Coulomb limit opposing the tangential velocity
        (``coulomb_kinetic_force``, the paper's Coulomb-only model): no history, no dashpot needed;
        its work is friction (a tangential dashpot outside the cap, the paper's form, adds its
        own share, booked as tangential damping)

    ``contact.model`` composes a row into the contact pass: a spring law gets the history
    slots of its spring (force and, with the ledger, stored energy) and the spring's slip and
    stored work in the ledger; every law with friction gets the dashpot of its pair (Dt), inside
    or outside the Coulomb cap as the scene asks. A new law is a stiffness kernel (or a new
    force family in ``model._make_interaction``) and one row here.
    """

    name: str
    stiffness: object
    viscous: bool
    summary: str
    kinetic: bool = False


TANGENTIAL_LAWS = {
    "none": TangentialLaw("none", None, False, "no tangential force"),
    "coulomb": TangentialLaw(
        "coulomb", None, True,
        "history-free Coulomb force regularised by the tangential dashpot, -min(mu Fn, Ct |vt|) t"),
    "coulomb_paper": TangentialLaw(
        "coulomb_paper", None, False,
        "the paper's Coulomb-only law: the full Coulomb force mu Fn opposing v_t, no history "
        "(it chatters where a contact should stick, so it depends on dt)", kinetic=True),
    "mindlin": TangentialLaw(
        "mindlin", mindlin_stiffness, False,
        "Mindlin-Deresiewicz incremental spring, Kt = 8 G* sqrt(R* delta), capped by Coulomb"),
}


def tangential_law(name: str) -> TangentialLaw:
    """The registry row of ``name``; a ValueError lists the known laws."""
    try:
        return TANGENTIAL_LAWS[name]
    except (KeyError, TypeError):
        raise ValueError(f"tangential law {name!r}: expected one of {sorted(TANGENTIAL_LAWS)}") from None


def history_free(name: str) -> bool:
    """Whether the law is a history-free Coulomb law (regularised or the paper's)."""
    law = tangential_law(name)
    return law.viscous or law.kinetic


def has_spring(name: str) -> bool:
    """Whether the law keeps a tangential spring in the contact history."""
    return tangential_law(name).stiffness is not None
