"""One sphere-sphere or sphere-wall contact evaluated from the state: relative motion,
history read and write, the interaction law, the ledger and per-particle shares, the record
(``_make_pair``, a memoised closure factory, and its inlined helpers).
"""
from __future__ import annotations

from functools import lru_cache

import numpy as np
from numba import njit

from .._config import KERNEL
from .._math import cross3
from .columns import (L_FRICTION, L_NORMAL_DAMPING, L_SEPARATION, L_TANGENTIAL_DAMPING,
                      PP_FRICTION, PP_NORMAL_DAMPING, PP_SEPARATION, PP_TANGENTIAL_DAMPING, R_FN,
                      R_FT, R_OVERLAP, R_SLIDING, W_DISS)
from .interaction import _make_interaction, increment_terms
from .spec import ContactSpec
from .tangential import (has_spring)


@njit(inline="always", **KERNEL)
def _displacement(dvx, dvy, dvz, wx, wy, wz, nx, ny, nz, dt):
    """(dv - arm x n) dt: the displacement of i's contact point relative to j over a step, with
    the arms along the unit normal n [m]."""
    ax, ay, az = cross3(wx, wy, wz, nx, ny, nz)
    return (dvx - ax) * dt, (dvy - ay) * dt, (dvz - az) * dt


@njit(inline="always", **KERNEL)
def _relative_motion(velocity, spin, i3, j3, ri, rj):
    """A pair's relative velocity at the centres v_i - v_j [m/s] and its arm spin
    R_i w_i + R_j w_j [m/s] (``_make_pair``), from flat (n, 3) views indexed 3 i + k."""
    return (velocity[i3] - velocity[j3], velocity[i3 + 1] - velocity[j3 + 1],
            velocity[i3 + 2] - velocity[j3 + 2], ri * spin[i3] + rj * spin[j3],
            ri * spin[i3 + 1] + rj * spin[j3 + 1], ri * spin[i3 + 2] + rj * spin[j3 + 2])


@lru_cache(maxsize=None)
def _make_pair(spec: ContactSpec, tangential: str, flat: bool = False):
    """One contact slot, the same for sphere-sphere and sphere-wall contacts.

    A slot is one row of a pair table: its history row ``h[p]`` and the kinematics of its two
    bodies, given as the relative velocity at the centres ``dv`` = v_i - v_j (the wall's velocity
    for j), the arm spin ``arm`` = R_i w_i + R_j w_j (R_i w_i against a wall, which does not
    turn) and the same two at the predicted velocities. The contact point of i then moves
    relative to j by (dv - arm x n) dt over the step, with n the unit normal from j to i.
    ``touching`` applies the law ``tangential`` (with the spec's damping and ledger) to a slot
    in contact; ``ended`` books the last half step of a contact that has just separated and
    clears its row. ``flat``: the history comes as a flat view of the (slots, width) table
    (slot p's column k at p * width + k; the CPU pass, 1.5 % faster), not as the table itself
    (the CUDA kernels). Returns (touching, ended, stored_energy).
    """
    law, law_increments = _make_interaction(tangential, spec.damping, spec.tangential_damping,
                                            spec.dashpot_in_cap)
    lay = spec.layout()
    HIST = has_spring(tangential)
    LEDGER = spec.ledger
    H_FT = lay.get("tangential_spring_force", (0, 0))[0]
    H_ET = lay.get("tangential_spring_energy", (0, 0))[0]
    H_N = lay.get("previous_normal", (0, 0))[0]
    H_FDN = lay.get("previous_normal_damping", (0, 0))[0]
    H_FD = lay.get("previous_tangential", (0, 0))[0]
    H_SL = lay.get("previous_sliding", (0, 0))[0]
    HAS_N = "previous_normal" in lay
    HAS_FDN = "previous_normal_damping" in lay
    HAS_FD = "previous_tangential" in lay
    HAS_SL = "previous_sliding" in lay
    WIDTH = spec.history_width

    if flat:
        @njit(inline="always", **KERNEL)
        def at(p, col):
            return p * WIDTH + col
    else:
        @njit(inline="always", **KERNEL)
        def at(p, col):
            return (p, col)

    @njit(inline="always", **KERNEL)
    def spring(h, p):
        """The slot's tangential spring force of the previous step [N] (zero without history)."""
        if HIST:
            return h[at(p, H_FT)], h[at(p, H_FT + 1)], h[at(p, H_FT + 2)]
        return 0.0, 0.0, 0.0

    @njit(inline="always", **KERNEL)
    def previous(h, p):
        """The previous step's normal and applied forces of a slot (zero for absent slots)."""
        pnx = pny = pnz = pfdn = pfdx = pfdy = pfdz = psl = 0.0
        if HAS_N:
            pnx = h[at(p, H_N)]
            pny = h[at(p, H_N + 1)]
            pnz = h[at(p, H_N + 2)]
        if HAS_FDN:
            pfdn = h[at(p, H_FDN)]
        if HAS_FD:
            pfdx = h[at(p, H_FD)]
            pfdy = h[at(p, H_FD + 1)]
            pfdz = h[at(p, H_FD + 2)]
        if HAS_SL:
            psl = h[at(p, H_SL)]
        return pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl

    @njit(inline="always", **KERNEL)
    def store(h, p, nx, ny, nz, fdn, fdx, fdy, fdz, share):
        if HAS_N:
            h[at(p, H_N)] = nx
            h[at(p, H_N + 1)] = ny
            h[at(p, H_N + 2)] = nz
        if HAS_FDN:
            h[at(p, H_FDN)] = fdn
        if HAS_FD:
            h[at(p, H_FD)] = fdx
            h[at(p, H_FD + 1)] = fdy
            h[at(p, H_FD + 2)] = fdz
        if HAS_SL:
            h[at(p, H_SL)] = share

    @njit(inline="always", **KERNEL)
    def touching(h, p, nx, ny, nz, overlap, r_eff, m_eff, e_eff, g_eff, mu, dn, dtf,
                 dvx, dvy, dvz, wx, wy, wz, pvx, pvy, pvz, pwx, pwy, pwz, dt):
        """Forces of a slot in contact and its work over the step; updates its history row.

        Returns (fn, ft (3), fn_elastic, sliding, approach, normal damping, tangential damping,
        friction) with fn the normal force on i along n, ft the tangential force on i [N],
        approach = -v_n [m/s] and the three dissipation increments of the step [J] (zero with
        the ledger off).
        """
        dsx, dsy, dsz = _displacement(dvx, dvy, dvz, wx, wy, wz, nx, ny, nz, dt)
        ax, ay, az = cross3(pwx, pwy, pwz, nx, ny, nz)
        vpx = pvx - ax
        vpy = pvy - ay
        vpz = pvz - az
        psx, psy, psz = spring(h, p)
        (fn, fdn, ftx, fty, ftz, fdx, fdy, fdz, nsx, nsy, nsz, fn_el, slip_work, sliding, share,
         approach) = law(nx, ny, nz, overlap, r_eff, m_eff, e_eff, g_eff, mu, dn, dtf,
                         dsx, dsy, dsz, vpx, vpy, vpz, psx, psy, psz)
        d_nd = d_td = d_fr = 0.0
        if LEDGER:
            pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl = previous(h, p)
            dox, doy, doz = _displacement(dvx, dvy, dvz, wx, wy, wz, pnx, pny, pnz, dt)
            d_nd, d_td, d_fr, d_se = law_increments(
                pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl, psx, psy, psz, dox, doy, doz,
                nx, ny, nz, fdn, fdx, fdy, fdz, share, nsx, nsy, nsz, dsx, dsy, dsz, slip_work)
            store(h, p, nx, ny, nz, fdn, fdx, fdy, fdz, share)
            if HIST:
                h[at(p, H_ET)] += d_se
        if HIST:
            h[at(p, H_FT)] = nsx
            h[at(p, H_FT + 1)] = nsy
            h[at(p, H_FT + 2)] = nsz
        return fn, ftx, fty, ftz, fn_el, sliding, approach, d_nd, d_td, d_fr

    @njit(inline="always", **KERNEL)
    def ended(h, p, dvx, dvy, dvz, wx, wy, wz, dt):
        """A slot whose contact ended during this step: the second half of the trapezoid of its
        last forces, and the spring energy it releases; clears the row.
        Returns (normal damping, tangential damping, friction, released) [J]."""
        d_nd = d_td = d_fr = released = 0.0
        if LEDGER:
            pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl = previous(h, p)
            dox, doy, doz = _displacement(dvx, dvy, dvz, wx, wy, wz, pnx, pny, pnz, dt)
            psx, psy, psz = spring(h, p)
            e_old = h[at(p, H_ET)] if HIST else 0.0
            d_nd, d_td, d_fr, d_se = law_increments(
                pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl, psx, psy, psz, dox, doy, doz,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            released = e_old + d_se
        for k in range(WIDTH):
            h[at(p, k)] = 0.0
        return d_nd, d_td, d_fr, released

    @njit(inline="always", **KERNEL)
    def stored_energy(h, p):
        """The slot's tangential spring energy [J] (zero without history or ledger)."""
        if HIST and LEDGER:
            return h[at(p, H_ET)]
        return 0.0

    return touching, ended, stored_energy


@njit(inline="always", **KERNEL)
def _record(rec, p, fn, ftx, fty, ftz, overlap, sliding):
    """A slot's row of the contact record (frames)."""
    rec[p, R_FN] = fn
    rec[p, R_FT] = ftx
    rec[p, R_FT + 1] = fty
    rec[p, R_FT + 2] = ftz
    rec[p, R_OVERLAP] = overlap
    rec[p, R_SLIDING] = 1.0 if sliding else 0.0


@lru_cache(maxsize=None)
def share_adders(normal_damping=True, tangential_damping=True, friction=True, separation=True):
    """(particle share, wall share): book a contact's ledger increments into particle k's
    dissipation share (the energy maps) and into wall w's split of the ledger, each term only
    where the contact law can make it non-zero (``interaction.increment_terms``; the
    separation term only for a contact that ended). A term left out is exactly 0.0 on every
    step, and adding 0.0 to a share leaves it as it was, so the shares are the same bit for bit
    either way; the adds it saves are read-modify-writes to a partner's row."""
    ND, TD, FR, SEP = normal_damping, tangential_damping, friction, separation

    @njit(inline="always", **KERNEL)
    def add_share(share, k, d_nd, d_td, d_fr, released):
        if ND:
            share[k, PP_NORMAL_DAMPING] += d_nd
        if TD:
            share[k, PP_TANGENTIAL_DAMPING] += d_td
        if FR:
            share[k, PP_FRICTION] += d_fr
        if SEP:
            share[k, PP_SEPARATION] += released

    @njit(inline="always", **KERNEL)
    def add_wall_share(wacc, w, d_nd, d_td, d_fr, released):
        if ND:
            wacc[w, W_DISS + L_NORMAL_DAMPING] += d_nd
        if TD:
            wacc[w, W_DISS + L_TANGENTIAL_DAMPING] += d_td
        if FR:
            wacc[w, W_DISS + L_FRICTION] += d_fr
        if SEP:
            wacc[w, W_DISS + L_SEPARATION] += released

    return add_share, add_wall_share


def contact_share_adders(spec: ContactSpec):
    """The share adders of the contact pass for ``spec``: (sphere-sphere particle share, the
    same for an ended contact, (particle, wall) shares of a sphere-wall contact, the same for an
    ended one)."""
    pp = increment_terms(spec.tangential, spec.damping, spec.tangential_damping, spec.dashpot_in_cap)
    pw = increment_terms(spec.wall_tangential, spec.damping, spec.tangential_damping,
                         spec.dashpot_in_cap)
    return (share_adders(*pp, False)[0], share_adders(*pp, True)[0], share_adders(*pw, False),
            share_adders(*pw, True))


#: every term (the CUDA kernels)
_add_share, _add_wall_share = share_adders()


@njit(inline="always", **KERNEL)
def _row_scratch(row_start, lo, hi):
    """Scratch for the two sweeps of a row of particles [lo, hi): slot indices (uint32), centre
    distances and their reciprocals, as long as the longest row. Allocated per chunk and step
    on purpose (three small allocations against a step of a millisecond or more): rows of a scratch preallocated
    with the Verlet list ran at 0.92 and 0.93 x this in two lockstep runs
    (reports/bench/notes.md)."""
    longest = 0
    for i in range(lo, hi):
        if row_start[i + 1] - row_start[i] > longest:
            longest = row_start[i + 1] - row_start[i]
    return np.empty(longest, np.uint32), np.empty(longest, np.float64), np.empty(longest, np.float64)
