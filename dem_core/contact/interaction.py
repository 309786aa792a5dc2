"""One contact's force law and its work increments, composed from the leaf laws and
specialised on the model choices (``_make_interaction``, a memoised closure factory).
"""
from __future__ import annotations

import math
from functools import lru_cache

from numba import njit

from .._config import KERNEL
from .._math import rotate_rescale_tangent
from .damping import dashpot_interval_factor, viscous_coefficient
from .normal import hertz_force
from .tangential import (cap_total_force, coulomb_force, coulomb_kinetic_force,
                         mean_sqrt_r_overlap_step, mindlin_update,
                         tangential_law)


@njit(**KERNEL)
def _no_stiffness(_sqrt_r_overlap, _g_eff):
    """Placeholder stiffness of the laws without a spring (never called)."""
    return 0.0


def _law_flags(tangential: str, damping: bool, tangential_damping: bool, dashpot_in_cap: bool):
    """The compile-time choices of one contact law: (spring, viscous, kinetic, tangential
    dashpot), see ``_make_interaction``."""
    law = tangential_law(tangential)
    spring = law.stiffness is not None
    # the regularised Coulomb force needs its dashpot (the solver makes Dt > 0 for it); the
    # paper's law already applies the whole limit, so a dashpot inside the cap adds exactly
    # nothing to it and only the paper's form (outside the cap) adds one
    tdamp = damping and (tangential_damping or law.viscous) and not (law.kinetic and dashpot_in_cap)
    return spring, law.viscous, law.kinetic, tdamp


def increment_terms(tangential: str, damping: bool, tangential_damping: bool = True,
                    dashpot_in_cap: bool = True):
    """Which of a law's work increments can be non-zero: (normal damping, tangential damping,
    friction). The others are exactly 0.0 on every step, so the contact pass does not add them
    to the per-particle and per-wall shares (0.0 + x is not folded away without fast-math)."""
    spring, viscous, kinetic, tdamp = _law_flags(tangential, damping, tangential_damping, dashpot_in_cap)
    free = viscous or kinetic
    return damping, (tdamp and spring) or free, spring or free


@lru_cache(maxsize=None)
def _make_interaction(tangential: str, damping: bool, tangential_damping: bool = True,
                      dashpot_in_cap: bool = True):
    """One contact's force law and its work increments, specialised on its model choices.

    ``tangential`` names a row of ``tangential.TANGENTIAL_LAWS``: a spring law (its stiffness
    kernel), a viscous law (the capped dashpot) or none.
    """
    law = tangential_law(tangential)
    # a spring law (Mindlin-Deresiewicz is one); the capped dashpot (the regularised Coulomb
    # law); the full Coulomb limit (the paper's Coulomb law); the tangential dashpot
    MINDLIN, COULOMB, KINETIC, TDAMP = _law_flags(tangential, damping, tangential_damping,
                                                  dashpot_in_cap)
    FREE = COULOMB or KINETIC                # history-free: the force's work split by a share
    stiffness = law.stiffness if MINDLIN else _no_stiffness
    DAMPING = damping
    IN_CAP = dashpot_in_cap

    @njit(inline="always", **KERNEL)
    def interact(nx, ny, nz, overlap, r_eff, m_eff, e_eff, g_eff, mu, dn, dtf,
                 dsx, dsy, dsz, vpx, vpy, vpz, sx, sy, sz):
        """Forces of one contact at the current step.

        n : unit normal from j to i; overlap [m]; ds : relative displacement of the contact
        point of i w.r.t. j over the last step, arms along the current n [m]; vp : predicted
        relative velocity at the contact [m/s] (drives the dashpots); s : spring force of the
        previous step (Mindlin history) [N].
        Returns (fn, fdn, ft (3), fd (3), new spring (3), fn_elastic, slip_work, sliding, share,
        approach): fn the total normal force on i along n (clamped >= 0), fdn = fn - fn_elastic
        its dashpot part, ft the total tangential force on i, fd its non-spring part (the
        tangential dashpot, or the whole history-free Coulomb force), share the part of fd
        that is sliding friction (history-free laws: 1 or 0 for the regularised law, the
        cap's share of cap + dashpot for the paper's), approach = -v_n [m/s].
        """
        sqrt_ro = math.sqrt(r_eff * overlap)
        # 1 / delta, for the series of the dashpot's and the spring's step means
        inv_overlap = 1.0 / overlap
        fn_el = hertz_force(overlap, sqrt_ro, e_eff)
        vn_p = vpx * nx + vpy * ny + vpz * nz
        # overlap at the previous step, from this step's relative displacement: negative on
        # the step where the contact began
        ds_n = dsx * nx + dsy * ny + dsz * nz
        overlap_prev = overlap + ds_n
        fn = fn_el
        g_mean = 1.0
        if DAMPING:
            # the dashpots' delta^(1/4) averaged over the interval the kicks apply them for
            g_mean = dashpot_interval_factor(overlap, 0.5 * abs(ds_n), overlap_prev < 0.0,
                                             inv_overlap)
            fn = fn_el - g_mean * viscous_coefficient(dn, m_eff, e_eff, sqrt_ro) * vn_p
            if fn < 0.0:
                fn = 0.0
        fdn = fn - fn_el
        ftx = 0.0
        fty = 0.0
        ftz = 0.0
        fdx = 0.0
        fdy = 0.0
        fdz = 0.0
        nsx = 0.0
        nsy = 0.0
        nsz = 0.0
        slip_work = 0.0
        sliding = False
        share = 0.0
        if MINDLIN or FREE:
            vtpx = vpx - vn_p * nx
            vtpy = vpy - vn_p * ny
            vtpz = vpz - vn_p * nz
            ct = 0.0
            if TDAMP:
                ct = g_mean * viscous_coefficient(dtf, m_eff, e_eff, sqrt_ro)
            cap = mu * fn_el
            if MINDLIN:
                ox, oy, oz = rotate_rescale_tangent(sx, sy, sz, nx, ny, nz)
                # dF = -int Kt v_t dt over the step: v_t(n+1/2) dt is the displacement of the
                # step, and Kt is the step's mean stiffness (zero before first touch, so the
                # step on which the contact began loads the spring only from the touch on)
                nsx, nsy, nsz, slip_work, sliding = mindlin_update(
                    ox, oy, oz,
                    stiffness(mean_sqrt_r_overlap_step(sqrt_ro, inv_overlap, r_eff, overlap_prev,
                                                       overlap), g_eff),
                    dsx - ds_n * nx, dsy - ds_n * ny, dsz - ds_n * nz, cap)
                if TDAMP:
                    fdx = -ct * vtpx
                    fdy = -ct * vtpy
                    fdz = -ct * vtpz
                    if IN_CAP:
                        fdx, fdy, fdz, limited = cap_total_force(nsx, nsy, nsz, fdx, fdy, fdz, cap)
                        sliding = sliding or limited
                ftx = nsx + fdx
                fty = nsy + fdy
                ftz = nsz + fdz
            elif COULOMB:
                fdx, fdy, fdz, sliding = coulomb_force(vtpx, vtpy, vtpz, ct, cap)
                share = 1.0 if sliding else 0.0
                ftx = fdx
                fty = fdy
                ftz = fdz
            else:
                fdx, fdy, fdz, sliding = coulomb_kinetic_force(vtpx, vtpy, vtpz, cap)
                share = 1.0 if sliding else 0.0
                if TDAMP and sliding:
                    # the paper's form: a dashpot outside the cap, parallel to the Coulomb force
                    viscous = ct * math.sqrt(vtpx * vtpx + vtpy * vtpy + vtpz * vtpz)
                    if cap + viscous > 0.0:
                        share = cap / (cap + viscous)
                    fdx -= ct * vtpx
                    fdy -= ct * vtpy
                    fdz -= ct * vtpz
                ftx = fdx
                fty = fdy
                ftz = fdz
        return (fn, fdn, ftx, fty, ftz, fdx, fdy, fdz, nsx, nsy, nsz, fn_el, slip_work, sliding,
                share, -vn_p)

    @njit(inline="always", **KERNEL)
    def increments(pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl, psx, psy, psz,
                   dox, doy, doz, nx, ny, nz, fdn, fdx, fdy, fdz, share, nsx, nsy, nsz,
                   dsx, dsy, dsz, slip_work):
        """Work of the step [n, n+1] by the trapezoid rule over the forces actually applied.

        A force F applied at step k moved its particles through the displacement of the step
        with the arms of step k, so the work done on the contact is
        -1/2 (F(n) . ds_old + F(n+1) . ds_new), with ds_old the displacement computed with the
        previous normal. This is exactly the work the velocity-Verlet kicks put into kinetic
        energy, so the closure residual keeps only the integration error of the elastic state
        function and of the kinetic energy. Previous values are zero on a contact's first step;
        the new ones are zero on the step after it ends.
        Returns (normal damping, tangential damping, friction, spring-energy change) [J].
        """
        # (terms whose forces the law never has are skipped: 0 * x is not folded away)
        d_nd = 0.0
        if DAMPING:
            d_nd = -0.5 * (pfdn * (pnx * dox + pny * doy + pnz * doz)
                           + fdn * (nx * dsx + ny * dsy + nz * dsz))
        old_t = 0.0
        new_t = 0.0
        if TDAMP or FREE:
            old_t = -0.5 * (pfdx * dox + pfdy * doy + pfdz * doz)
            new_t = -0.5 * (fdx * dsx + fdy * dsy + fdz * dsz)
        d_td = 0.0
        d_fr = 0.0
        d_se = 0.0
        if COULOMB:
            if psl > 0.0:
                d_fr += old_t
            else:
                d_td += old_t
            if share > 0.0:
                d_fr += new_t
            else:
                d_td += new_t
        elif KINETIC:
            # the work of the cap's share is sliding friction, the rest the dashpot's (both
            # forces lie along the same tangential velocity, so the split is exact)
            d_fr = psl * old_t + share * new_t
            d_td = (1.0 - psl) * old_t + (1.0 - share) * new_t
        else:
            d_td = old_t + new_t
        if MINDLIN:
            spring_work = -0.5 * ((psx * dox + psy * doy + psz * doz)
                                  + (nsx * dsx + nsy * dsy + nsz * dsz))
            d_fr += slip_work
            d_se = spring_work - slip_work
        return d_nd, d_td, d_fr, d_se

    return interact, increments
