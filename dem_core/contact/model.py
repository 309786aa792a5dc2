"""Compose the contact laws a scene needs into one specialised contact pass.

``ContactSpec`` is the build key; ``build_contact_pass(spec)`` is a memoised closure factory
(the pytreegrav pattern): model choices are Python constants captured by the nested kernels, so
Numba removes every branch of a law the scene does not use (no per-contact switch on a model
id, no history work without history, no ledger arithmetic with the ledger off). These
closures are not cached on disk (see ``_config``); the leaf laws they call are.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit, prange

from .. import ledger as _ledger
from .._config import KERNEL
from .._math import cross3, rotate_rescale_tangent
from .damping import dashpot_interval_factor, viscous_coefficient
from .geometry import wall_overlap
from .normal import hertz_energy, hertz_force, hertz_tangent_stiffness
from .tangential import (TANGENTIAL_LAWS, cap_total_force, coulomb_force, coulomb_kinetic_force,
                         has_spring, history_free, mean_sqrt_r_overlap, mindlin_update,
                         tangential_law)

#: the tangential laws a scene may name (``tangential.TANGENTIAL_LAWS``, one row each)
TANGENTIAL_MODELS = tuple(TANGENTIAL_LAWS)

# columns of the pair-parameter table table[m_a, m_b, :]
P_E, P_G, P_MU, P_MUR, P_DN, P_DT = range(6)
N_PARAM = 6

# per-contact history: named slots, laid out by ContactSpec.layout() (never raw offsets)
#   tangential_spring_force (3)  Mindlin spring, force on i            [N]    swap -1
#   tangential_spring_energy (1) stored spring work of the contact      [J]    swap +1
#   previous_normal (3)          unit normal of the previous step       [1]    swap -1
#   previous_normal_damping (1)  applied normal dashpot force (along n) [N]    swap +1
#   previous_tangential (3)      applied tangential dashpot / Coulomb   [N]    swap -1
#   previous_sliding (1)         friction share of the applied history-free force at the
#                                previous step (1 sliding / 0 below the cap; the paper's law with
#                                a dashpot outside the cap: the cap's share)  [1]    swap +1
HISTORY_SLOTS = {
    "tangential_spring_force": (3, -1.0), "tangential_spring_energy": (1, 1.0),
    "previous_normal": (3, -1.0), "previous_normal_damping": (1, 1.0),
    "previous_tangential": (3, -1.0), "previous_sliding": (1, 1.0),
}

# per-chunk cumulative ledger columns (contact-level dissipation)
# (derived from the term table: the column of each contact term in ledger.CONTACT_LEDGER)
L_NORMAL_DAMPING, L_TANGENTIAL_DAMPING, L_FRICTION, L_SEPARATION = (
    _ledger.column(t) for t in (_ledger.D_N, _ledger.D_T, _ledger.D_F, _ledger.X_T))
N_LEDGER = len(_ledger.CONTACT_LEDGER)
# per-chunk state columns (written on sample steps)
# (the elastic terms where the term table keeps them, then the contact counts and largest overlap)
S_ELASTIC_NORMAL, S_ELASTIC_TANGENTIAL = (_ledger.BY_NAME[t].source[1] for t in (_ledger.E_N, _ledger.E_T))
S_CONTACTS, S_WALL_CONTACTS, S_SLIDING, S_MAX_OVERLAP = 2, 3, 4, 5
N_STATE = 6
# per-chunk diagnostics: max overlap ratio and the pair that has it (each step), and the
# largest approach speed of any contact since the caller last reset it (a running maximum)
D_MAX_OVERLAP, D_I, D_J, D_APPROACH = range(4)
N_DIAG = 4
# per-wall accumulator columns: normal force (3), tangential force (3), stiffness, contacts,
# elastic load along the wall normal (the servo's control variable), and the step's ledger
# increments of the wall's contacts in the order of WALL_DISSIPATION (ledger.py): normal
# damping, tangential damping, sliding friction, spring work released at separation
W_FN, W_FT, W_K, W_NC, W_FEL, W_DISS = 0, 3, 6, 7, 8, 9
N_WALL_DISS = len(_ledger.WALL_DISSIPATION)
N_WALLACC = W_DISS + N_WALL_DISS
# per-particle dissipation shares (energy maps)
PP_NORMAL_DAMPING, PP_TANGENTIAL_DAMPING, PP_FRICTION, PP_ROLLING, PP_SEPARATION = (
    _ledger.PARTICLE_DISSIPATION.index(t) for t in (_ledger.D_N, _ledger.D_T, _ledger.D_F, _ledger.D_R,
                                                    _ledger.X_T))
N_PP = len(_ledger.PARTICLE_DISSIPATION)
# per-contact record columns (frames)
R_FN, R_FT, R_OVERLAP, R_SLIDING = 0, 1, 4, 5
N_REC = 6


@dataclass(frozen=True)
class ContactSpec:
    """What the contact pass computes; hashable, the key of the kernel cache.

    tangential : law between spheres, a key of ``tangential.TANGENTIAL_LAWS`` ("none" |
        "coulomb" | "mindlin")
    wall_tangential : model between spheres and walls ("none" when no wall has friction)
    damping : any viscous damping (normal or tangential) in the scene
    tangential_damping : any pair with friction has a tangential dashpot (Dt > 0)
    dashpot_in_cap : the Coulomb limit bounds spring + dashpot (|F_ct + F_dt| <= mu F_cn, the
        default); False is the paper's form, the dashpot added outside the capped spring
    rolling : rolling friction present
    ledger : accumulate the per-step work increments
    particle_energy : accumulate per-particle dissipation shares (spatial energy maps)
    parallel : compile the chunk loop with ``prange``
    """

    tangential: str = "mindlin"
    wall_tangential: str = "mindlin"
    damping: bool = True
    tangential_damping: bool = True
    dashpot_in_cap: bool = True
    rolling: bool = False
    ledger: bool = True
    particle_energy: bool = True
    parallel: bool = False

    def __post_init__(self):
        for field, value in (("tangential", self.tangential), ("wall_tangential", self.wall_tangential)):
            if value not in TANGENTIAL_LAWS:
                raise ValueError(f"ContactSpec.{field} = {value!r}: expected one of {tuple(TANGENTIAL_LAWS)}")
        if self.particle_energy and not self.ledger:
            raise ValueError("ContactSpec.particle_energy needs ledger=True")

    @property
    def spring(self) -> bool:
        """Some contact keeps a tangential spring in its history (a spring law)."""
        return has_spring(self.tangential) or has_spring(self.wall_tangential)

    @property
    def viscous(self) -> bool:
        """Some contact's tangential force is the capped dashpot (a viscous law)."""
        return tangential_law(self.tangential).viscous or tangential_law(self.wall_tangential).viscous

    @property
    def history_free(self) -> bool:
        """Some contact's tangential force is a history-free Coulomb law (regularised or the
        paper's)."""
        return history_free(self.tangential) or history_free(self.wall_tangential)

    def layout(self) -> dict:
        """History slots this spec needs: name -> (first column, size)."""
        names = []
        if self.spring:
            names.append("tangential_spring_force")
            if self.ledger:
                names.append("tangential_spring_energy")
        coulomb = self.history_free
        tangential = self.tangential != "none" or self.wall_tangential != "none"
        if self.ledger and (self.damping or tangential):
            names.append("previous_normal")
        if self.ledger and self.damping:
            names.append("previous_normal_damping")
        if self.ledger and (coulomb or (self.spring and self.damping and self.tangential_damping)):
            names.append("previous_tangential")
        if self.ledger and coulomb:
            names.append("previous_sliding")
        out, col = {}, 0
        for name in names:
            size = HISTORY_SLOTS[name][0]
            out[name] = (col, size)
            col += size
        return out

    @property
    def history_width(self) -> int:
        return sum(size for _c, size in self.layout().values())

    @property
    def history_swap_sign(self) -> np.ndarray:
        signs = []
        for name, (_c, size) in self.layout().items():
            signs += [HISTORY_SLOTS[name][1]] * size
        return np.array(signs, dtype=np.float64)

    def canonical(self) -> str:
        parts = ["normal=hertz",
                 f"damping={'viscous' if self.damping else 'none'}"
                 + ("" if self.tangential_damping or not self.damping else "(normal only)")
                 + ("" if self.dashpot_in_cap or not self.tangential_damping else "(outside the cap)"),
                 f"tangential={self.tangential}",
                 f"wall_tangential={self.wall_tangential}",
                 f"rolling={'constant_torque' if self.rolling else 'none'}",
                 f"ledger={'on' if self.ledger else 'off'}",
                 f"particle_energy={'on' if self.particle_energy else 'off'}"]
        return " ".join(parts)


@njit(**KERNEL)
def _no_stiffness(_sqrt_r_overlap, _g_eff):
    """Placeholder stiffness of the laws without a spring (never called)."""
    return 0.0


@lru_cache(maxsize=None)
def _make_interaction(tangential: str, damping: bool, tangential_damping: bool = True,
                      dashpot_in_cap: bool = True):
    """One contact's force law and its work increments, specialised on its model choices.

    ``tangential`` names a row of ``tangential.TANGENTIAL_LAWS``: a spring law (its stiffness
    kernel), a viscous law (the capped dashpot) or none.
    """
    law = tangential_law(tangential)
    MINDLIN = law.stiffness is not None      # a spring law (Mindlin-Deresiewicz is one)
    COULOMB = law.viscous                    # the capped dashpot (the regularised Coulomb law)
    KINETIC = law.kinetic                    # the full Coulomb limit (the paper's Coulomb law)
    FREE = COULOMB or KINETIC                # history-free: the force's work split by a share
    stiffness = law.stiffness if MINDLIN else _no_stiffness
    DAMPING = damping
    IN_CAP = dashpot_in_cap
    # the regularised Coulomb force needs its dashpot (the solver makes Dt > 0 for it); the
    # paper's law already applies the whole limit, so a dashpot inside the cap adds exactly
    # nothing to it and only the paper's form (outside the cap) adds one
    TDAMP = damping and (tangential_damping or COULOMB) and not (KINETIC and IN_CAP)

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
            g_mean = dashpot_interval_factor(overlap, 0.5 * abs(ds_n), overlap_prev < 0.0)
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
                    stiffness(mean_sqrt_r_overlap(r_eff, overlap_prev, overlap), g_eff),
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


@njit(inline="always", **KERNEL)
def _displacement(dvx, dvy, dvz, wx, wy, wz, nx, ny, nz, dt):
    """(dv - arm x n) dt: the displacement of i's contact point relative to j over a step, with
    the arms along the unit normal n [m]."""
    ax, ay, az = cross3(wx, wy, wz, nx, ny, nz)
    return (dvx - ax) * dt, (dvy - ay) * dt, (dvz - az) * dt


@lru_cache(maxsize=None)
def _make_pair(spec: ContactSpec, tangential: str):
    """One contact slot, the same for sphere-sphere and sphere-wall contacts.

    A slot is one row of a pair table: its history row ``h[p]`` and the kinematics of its two
    bodies, given as the relative velocity at the centres ``dv`` = v_i - v_j (the wall's velocity
    for j), the arm spin ``arm`` = R_i w_i + R_j w_j (R_i w_i against a wall, which does not
    turn) and the same two at the predicted velocities. The contact point of i then moves
    relative to j by (dv - arm x n) dt over the step, with n the unit normal from j to i.
    ``touching`` applies the law ``tangential`` (with the spec's damping and ledger) to a slot
    in contact; ``ended`` books the last half step of a contact that has just separated and
    clears its row. Returns (touching, ended).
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

    @njit(inline="always", **KERNEL)
    def spring(h, p):
        """The slot's tangential spring force of the previous step [N] (zero without history)."""
        if HIST:
            return h[p, H_FT], h[p, H_FT + 1], h[p, H_FT + 2]
        return 0.0, 0.0, 0.0

    @njit(inline="always", **KERNEL)
    def previous(h, p):
        """The previous step's normal and applied forces of a slot (zero for absent slots)."""
        pnx = pny = pnz = pfdn = pfdx = pfdy = pfdz = psl = 0.0
        if HAS_N:
            pnx = h[p, H_N]
            pny = h[p, H_N + 1]
            pnz = h[p, H_N + 2]
        if HAS_FDN:
            pfdn = h[p, H_FDN]
        if HAS_FD:
            pfdx = h[p, H_FD]
            pfdy = h[p, H_FD + 1]
            pfdz = h[p, H_FD + 2]
        if HAS_SL:
            psl = h[p, H_SL]
        return pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl

    @njit(inline="always", **KERNEL)
    def store(h, p, nx, ny, nz, fdn, fdx, fdy, fdz, share):
        if HAS_N:
            h[p, H_N] = nx
            h[p, H_N + 1] = ny
            h[p, H_N + 2] = nz
        if HAS_FDN:
            h[p, H_FDN] = fdn
        if HAS_FD:
            h[p, H_FD] = fdx
            h[p, H_FD + 1] = fdy
            h[p, H_FD + 2] = fdz
        if HAS_SL:
            h[p, H_SL] = share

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
                h[p, H_ET] += d_se
        if HIST:
            h[p, H_FT] = nsx
            h[p, H_FT + 1] = nsy
            h[p, H_FT + 2] = nsz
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
            e_old = h[p, H_ET] if HIST else 0.0
            d_nd, d_td, d_fr, d_se = law_increments(
                pnx, pny, pnz, pfdn, pfdx, pfdy, pfdz, psl, psx, psy, psz, dox, doy, doz,
                0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            released = e_old + d_se
        for k in range(WIDTH):
            h[p, k] = 0.0
        return d_nd, d_td, d_fr, released

    @njit(inline="always", **KERNEL)
    def stored_energy(h, p):
        """The slot's tangential spring energy [J] (zero without history or ledger)."""
        if HIST and LEDGER:
            return h[p, H_ET]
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


@njit(inline="always", **KERNEL)
def _add_share(share, k, d_nd, d_td, d_fr, released):
    """Book dissipation into particle k's share (energy maps)."""
    share[k, PP_NORMAL_DAMPING] += d_nd
    share[k, PP_TANGENTIAL_DAMPING] += d_td
    share[k, PP_FRICTION] += d_fr
    share[k, PP_SEPARATION] += released


@njit(inline="always", **KERNEL)
def _add_wall_share(wacc, w, d_nd, d_td, d_fr, released):
    """Book a sphere-wall contact's ledger increments to wall w (the split of the ledger
    between sphere-sphere and sphere-wall contacts)."""
    wacc[w, W_DISS + L_NORMAL_DAMPING] += d_nd
    wacc[w, W_DISS + L_TANGENTIAL_DAMPING] += d_td
    wacc[w, W_DISS + L_FRICTION] += d_fr
    wacc[w, W_DISS + L_SEPARATION] += released


@lru_cache(maxsize=None)
def build_contact_pass(spec: ContactSpec):
    """The contact pass for ``spec``: forces, torques, wall loads and ledger increments.

    ``contact_pass(P, C, WP, W, K, table, dt, sample, record)`` takes the solver's named
    structures (``solver.Particles``, ``Pairs``, ``WallPairs``, ``WallState``, ``Work``). Two
    loops walk the slots of the two pair tables, sphere-sphere (the half Verlet list) and
    sphere-wall; each finds its slot's geometry and kinematics and hands them to the same pair
    function (``_make_pair``), then applies the forces to its bodies.

    Work is split into chunks of consecutive particles (``chunk_lo``/``chunk_hi``), each
    accumulating into its own force arrays, so the pass runs in parallel without races and a
    run is bitwise reproducible for a given number of chunks.
    """
    pp_touching, pp_ended, pp_energy = _make_pair(spec, spec.tangential)
    pw_touching, pw_ended, pw_energy = _make_pair(spec, spec.wall_tangential)
    PP_TANG = spec.tangential != "none"
    PW_TANG = spec.wall_tangential != "none"
    ROLLING = spec.rolling
    LEDGER = spec.ledger
    PER_PARTICLE = spec.particle_energy
    TRACK = LEDGER or spec.spring           # contacts keep a touch flag and a history row

    @njit(parallel=spec.parallel, **KERNEL)
    def contact_pass(P, C, WP, W, K, table, dt, sample, record):
        position = P.position
        velocity = P.velocity
        velocity_pred = P.velocity_pred
        spin = P.spin
        spin_pred = P.spin_pred
        radius = P.radius
        mass = P.mass
        material = P.material
        row_start = C.row_start
        pair_j = C.pair_j
        hist = C.hist
        touch = C.touch
        rec = C.rec
        wpair_i = WP.wpair_i
        wpair_w = WP.wpair_w
        whist = WP.hist
        wtouch = WP.touch
        wrec = WP.rec
        wall_center = W.center
        wall_axis1 = W.axis1
        wall_axis2 = W.axis2
        wall_normal = W.normal
        wall_half = W.half
        wall_velocity = W.velocity
        wall_material = W.material
        # plain local arrays inside the parallel loop: a parfor does not write reliably through
        # the fields of a tuple (the two-thread pass lost its sample counts that way)
        chunk_lo = K.chunk_lo
        chunk_hi = K.chunk_hi
        wchunk_lo = K.wchunk_lo
        wchunk_hi = K.wchunk_hi
        span_hi = K.span_hi
        acc_force = K.acc_force
        acc_torque = K.acc_torque
        acc_roll = K.acc_roll
        acc_wall = K.acc_wall
        dissipation = K.dissipation
        ledger = K.ledger
        state = K.state
        diag = K.diag
        n_chunks = chunk_lo.shape[0]
        n_wall = wall_center.shape[0]
        for c in prange(n_chunks):
            force = acc_force[c]
            torque = acc_torque[c]
            roll = acc_roll[c]
            wacc = acc_wall[c]
            share = dissipation[c]
            # a chunk writes only to its own particles and to the partners j > i of its pairs,
            # all in [chunk_lo, span_hi) (particles are in spatial order); the rest of its
            # private arrays is never read (see integrate.reduce_chunks)
            for i in range(chunk_lo[c], span_hi[c]):
                for k in range(3):
                    force[i, k] = 0.0
                    torque[i, k] = 0.0
                if ROLLING:
                    roll[i] = 0.0
            for w in range(n_wall):
                for k in range(wacc.shape[1]):
                    wacc[w, k] = 0.0
            l_nd = 0.0
            l_td = 0.0
            l_fr = 0.0
            l_sep = 0.0
            s_en = 0.0
            s_et = 0.0
            n_cont = 0
            n_wcont = 0
            n_slide = 0
            max_ov = 0.0
            max_i = -1
            max_j = -1
            max_app = 0.0
            # ---------------------------------------------------------- sphere-sphere
            for i in range(chunk_lo[c], chunk_hi[c]):
                xi = position[i, 0]
                yi = position[i, 1]
                zi = position[i, 2]
                ri = radius[i]
                mi = material[i]
                # i's sums over its row, kept in registers and added once at the row's end
                fix = 0.0
                fiy = 0.0
                fiz = 0.0
                qix = 0.0
                qiy = 0.0
                qiz = 0.0
                rolli = 0.0
                e_nd = 0.0
                e_td = 0.0
                e_fr = 0.0
                e_sep = 0.0
                for p in range(row_start[i], row_start[i + 1]):
                    j = pair_j[p]
                    dx = xi - position[j, 0]
                    dy = yi - position[j, 1]
                    dz = zi - position[j, 2]
                    rj = radius[j]
                    sum_r = ri + rj
                    dist2 = dx * dx + dy * dy + dz * dz
                    if dist2 >= sum_r * sum_r:
                        if TRACK:
                            if touch[p]:
                                if LEDGER:
                                    d_nd, d_td, d_fr, released = pp_ended(
                                        hist, p,
                                        velocity[i, 0] - velocity[j, 0],
                                        velocity[i, 1] - velocity[j, 1],
                                        velocity[i, 2] - velocity[j, 2],
                                        ri * spin[i, 0] + rj * spin[j, 0],
                                        ri * spin[i, 1] + rj * spin[j, 1],
                                        ri * spin[i, 2] + rj * spin[j, 2], dt)
                                    l_nd += d_nd
                                    l_td += d_td
                                    l_fr += d_fr
                                    l_sep += released
                                    if PER_PARTICLE:
                                        e_nd += 0.5 * d_nd
                                        e_td += 0.5 * d_td
                                        e_fr += 0.5 * d_fr
                                        e_sep += 0.5 * released
                                        _add_share(share, j, 0.5 * d_nd, 0.5 * d_td, 0.5 * d_fr,
                                                   0.5 * released)
                                else:
                                    pp_ended(hist, p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt)
                                touch[p] = 0
                        if record:
                            rec[p, R_OVERLAP] = -1.0
                        continue
                    dist = math.sqrt(dist2)
                    inv = 1.0 / dist
                    nx = dx * inv
                    ny = dy * inv
                    nz = dz * inv
                    overlap = sum_r - dist
                    mj = material[j]
                    r_eff = ri * rj / sum_r
                    (fn, ftx, fty, ftz, fn_el, sliding, approach, d_nd, d_td, d_fr) = pp_touching(
                        hist, p, nx, ny, nz, overlap, r_eff, mass[i] * mass[j] / (mass[i] + mass[j]),
                        table[mi, mj, P_E], table[mi, mj, P_G], table[mi, mj, P_MU],
                        table[mi, mj, P_DN], table[mi, mj, P_DT],
                        velocity[i, 0] - velocity[j, 0], velocity[i, 1] - velocity[j, 1],
                        velocity[i, 2] - velocity[j, 2],
                        ri * spin[i, 0] + rj * spin[j, 0], ri * spin[i, 1] + rj * spin[j, 1],
                        ri * spin[i, 2] + rj * spin[j, 2],
                        velocity_pred[i, 0] - velocity_pred[j, 0],
                        velocity_pred[i, 1] - velocity_pred[j, 1],
                        velocity_pred[i, 2] - velocity_pred[j, 2],
                        ri * spin_pred[i, 0] + rj * spin_pred[j, 0],
                        ri * spin_pred[i, 1] + rj * spin_pred[j, 1],
                        ri * spin_pred[i, 2] + rj * spin_pred[j, 2], dt)
                    if LEDGER:
                        l_nd += d_nd
                        l_td += d_td
                        l_fr += d_fr
                        if PER_PARTICLE:
                            e_nd += 0.5 * d_nd
                            e_td += 0.5 * d_td
                            e_fr += 0.5 * d_fr
                            _add_share(share, j, 0.5 * d_nd, 0.5 * d_td, 0.5 * d_fr, 0.0)
                    if TRACK:
                        touch[p] = 1
                    fx = fn * nx + ftx
                    fy = fn * ny + fty
                    fz = fn * nz + ftz
                    fix += fx
                    fiy += fy
                    fiz += fz
                    force[j, 0] -= fx
                    force[j, 1] -= fy
                    force[j, 2] -= fz
                    if PP_TANG:
                        # torque on i: (-R_i n) x F_t; on j: (+R_j n) x (-F_t)
                        qx, qy, qz = cross3(nx, ny, nz, ftx, fty, ftz)
                        qix += qx
                        qiy += qy
                        qiz += qz
                        torque[j, 0] -= rj * qx
                        torque[j, 1] -= rj * qy
                        torque[j, 2] -= rj * qz
                    if ROLLING:
                        s = table[mi, mj, P_MUR] * fn_el
                        rolli += s
                        roll[j] += s
                    if approach > max_app:
                        max_app = approach
                    # the overlap ratio's division only for a candidate maximum
                    # (a margin far above rounding, so the maximum found is the same)
                    r_min = ri if ri < rj else rj
                    if not (overlap < max_ov * r_min * 0.9999999):
                        ratio = overlap / r_min
                        if not (ratio <= max_ov):
                            max_ov = ratio
                            max_i = i
                            max_j = j
                    if sample:
                        n_cont += 1
                        if sliding:
                            n_slide += 1
                        s_en += hertz_energy(overlap, math.sqrt(r_eff * overlap), table[mi, mj, P_E])
                        s_et += pp_energy(hist, p)
                    if record:
                        _record(rec, p, fn, ftx, fty, ftz, overlap, sliding)
                force[i, 0] += fix
                force[i, 1] += fiy
                force[i, 2] += fiz
                if PP_TANG:
                    torque[i, 0] -= ri * qix
                    torque[i, 1] -= ri * qiy
                    torque[i, 2] -= ri * qiz
                if ROLLING:
                    roll[i] += rolli
                if PER_PARTICLE:
                    _add_share(share, i, e_nd, e_td, e_fr, e_sep)
            # ---------------------------------------------------------- sphere-wall
            for q in range(wchunk_lo[c], wchunk_hi[c]):
                i = wpair_i[q]
                w = wpair_w[q]
                ri = radius[i]
                # the face (signed distance) or the nearest rim point; a contact starts only in
                # front of the plane, and one that is driven across it goes on (its overlap past
                # the radius then stops the run): walls are one-sided, and never let a sphere
                # through unseen
                overlap, nx, ny, nz, h = wall_overlap(
                    position[i, 0], position[i, 1], position[i, 2], wall_center[w], wall_axis1[w],
                    wall_axis2[w], wall_normal[w], wall_half[w, 0], wall_half[w, 1], ri)
                if not (overlap > 0.0 and (h > 0.0 or wtouch[q])):
                    if wtouch[q]:
                        d_nd, d_td, d_fr, released = pw_ended(
                            whist, q, velocity[i, 0] - wall_velocity[w, 0],
                            velocity[i, 1] - wall_velocity[w, 1],
                            velocity[i, 2] - wall_velocity[w, 2],
                            ri * spin[i, 0], ri * spin[i, 1], ri * spin[i, 2], dt)
                        if LEDGER:
                            l_nd += d_nd
                            l_td += d_td
                            l_fr += d_fr
                            l_sep += released
                            _add_wall_share(wacc, w, d_nd, d_td, d_fr, released)
                            if PER_PARTICLE:
                                _add_share(share, i, d_nd, d_td, d_fr, released)
                        wtouch[q] = 0
                    if record:
                        wrec[q, R_OVERLAP] = -1.0
                    continue
                mi = material[i]
                mw = wall_material[w]
                (fn, ftx, fty, ftz, fn_el, sliding, approach, d_nd, d_td, d_fr) = pw_touching(
                    whist, q, nx, ny, nz, overlap, ri, mass[i],
                    table[mi, mw, P_E], table[mi, mw, P_G], table[mi, mw, P_MU],
                    table[mi, mw, P_DN], table[mi, mw, P_DT],
                    velocity[i, 0] - wall_velocity[w, 0], velocity[i, 1] - wall_velocity[w, 1],
                    velocity[i, 2] - wall_velocity[w, 2],
                    ri * spin[i, 0], ri * spin[i, 1], ri * spin[i, 2],
                    velocity_pred[i, 0] - wall_velocity[w, 0],
                    velocity_pred[i, 1] - wall_velocity[w, 1],
                    velocity_pred[i, 2] - wall_velocity[w, 2],
                    ri * spin_pred[i, 0], ri * spin_pred[i, 1], ri * spin_pred[i, 2], dt)
                if LEDGER:
                    l_nd += d_nd
                    l_td += d_td
                    l_fr += d_fr
                    _add_wall_share(wacc, w, d_nd, d_td, d_fr, 0.0)
                    if PER_PARTICLE:
                        _add_share(share, i, d_nd, d_td, d_fr, 0.0)
                wtouch[q] = 1
                fx = fn * nx + ftx
                fy = fn * ny + fty
                fz = fn * nz + ftz
                force[i, 0] += fx
                force[i, 1] += fy
                force[i, 2] += fz
                wacc[w, W_FN] += fn * nx
                wacc[w, W_FN + 1] += fn * ny
                wacc[w, W_FN + 2] += fn * nz
                wacc[w, W_FT] += ftx
                wacc[w, W_FT + 1] += fty
                wacc[w, W_FT + 2] += ftz
                wacc[w, W_K] += hertz_tangent_stiffness(math.sqrt(ri * overlap), table[mi, mw, P_E])
                wacc[w, W_NC] += 1.0
                wacc[w, W_FEL] += fn_el * (nx * wall_normal[w, 0] + ny * wall_normal[w, 1]
                                           + nz * wall_normal[w, 2])
                if PW_TANG:
                    qx, qy, qz = cross3(nx, ny, nz, ftx, fty, ftz)
                    torque[i, 0] -= ri * qx
                    torque[i, 1] -= ri * qy
                    torque[i, 2] -= ri * qz
                if ROLLING:
                    roll[i] += table[mi, mw, P_MUR] * fn_el
                if approach > max_app:
                    max_app = approach
                ratio = overlap / ri
                if not (ratio <= max_ov):
                    max_ov = ratio
                    max_i = i
                    max_j = -1 - w
                if sample:
                    n_wcont += 1
                    if sliding:
                        n_slide += 1
                    s_en += hertz_energy(overlap, math.sqrt(ri * overlap), table[mi, mw, P_E])
                    s_et += pw_energy(whist, q)
                if record:
                    _record(wrec, q, fn, ftx, fty, ftz, overlap, sliding)
            if LEDGER:
                ledger[c, L_NORMAL_DAMPING] += l_nd
                ledger[c, L_TANGENTIAL_DAMPING] += l_td
                ledger[c, L_FRICTION] += l_fr
                ledger[c, L_SEPARATION] += l_sep
            if sample:
                state[c, S_ELASTIC_NORMAL] = s_en
                state[c, S_ELASTIC_TANGENTIAL] = s_et
                state[c, S_CONTACTS] = n_cont
                state[c, S_WALL_CONTACTS] = n_wcont
                state[c, S_SLIDING] = n_slide
                state[c, S_MAX_OVERLAP] = max_ov
            diag[c, D_MAX_OVERLAP] = max_ov
            diag[c, D_I] = max_i
            diag[c, D_J] = max_j
            if max_app > diag[c, D_APPROACH]:
                diag[c, D_APPROACH] = max_app

    return contact_pass
