"""The gather kernel of the CUDA step: one thread per particle sums the pair results of its
reverse slots and its own row, evaluates its wall contacts (adding their loads to its thread
block's row of wall loads), and applies the closing kick (``step_kernels``).
"""
from __future__ import annotations

import math
from functools import lru_cache

from numba import cuda

from ..contact.columns import (L_FRICTION, L_NORMAL_DAMPING, L_SEPARATION, L_TANGENTIAL_DAMPING,
                               N_WALLACC, P_DN, P_DT, P_E, P_G, P_MU, P_MUR, R_OVERLAP,
                               S_ELASTIC_NORMAL, S_ELASTIC_TANGENTIAL, S_MAX_OVERLAP, S_SLIDING,
                               S_WALL_CONTACTS, W_DISS, W_FEL, W_FN, W_FT, W_K, W_NC)
from ..contact.geometry import wall_overlap
from ..contact.normal import hertz_energy, hertz_tangent_stiffness
from ..contact.pair import _add_share, _make_pair, _record
from ..contact.spec import ContactSpec
from ..integrate import K_ROLL, K_VMAX2, _close_chunk
from .row_ops import add_ledger
from .columns import (F_OVERLAP, F_VMAX2, G_APP, G_J, G_OV, PR_F, PR_FR, PR_ND, PR_Q, PR_S,
                      PR_SEP, PR_TD)


@lru_cache(maxsize=None)
def build_gather_kernel(spec: ContactSpec, n_walls: int):
    """``k_gather`` for ``spec`` and a scene of ``n_walls`` walls (memoised per process)."""
    pw_touching, pw_ended, pw_energy = _make_pair(spec, spec.wall_tangential)
    PP_TANG = spec.tangential != "none"
    PW_TANG = spec.wall_tangential != "none"
    ROLLING = spec.rolling
    LEDGER = spec.ledger
    PER_PARTICLE = spec.particle_energy
    NW = n_walls

    @cuda.jit(device=True)
    def _wall_add(acc, w, d_nd, d_td, d_fr, released):
        """A wall contact's ledger increments into the block's row of wall loads (wall w)."""
        r = cuda.blockIdx.x
        b = w * N_WALLACC + W_DISS
        cuda.atomic.add(acc, (r, b + L_NORMAL_DAMPING), d_nd)
        cuda.atomic.add(acc, (r, b + L_TANGENTIAL_DAMPING), d_td)
        cuda.atomic.add(acc, (r, b + L_FRICTION), d_fr)
        cuda.atomic.add(acc, (r, b + L_SEPARATION), released)


    @cuda.jit
    def k_gather(fstat, position, velocity, velocity_pred, spin, spin_pred, force, torque, roll_torque, roll_strength, radius,
                 mass, inv_mass, inertia, inv_inertia, material, gravity, table, rev, rcount, pres,
                 pflag, own, wlist, wcount, whist, wtouch, wrec, wall_center, wall_axis1,
                 wall_axis2, wall_normal, wall_half, wall_velocity, wall_material, wblock, pled,
                 pshare, pshare3, psamp, pdiag, pkin, proll, ident_lo, ident_hi, dt, sample, record):
        """Particle i's forces (its reverse slots, its own row, its walls, in the CPU's order),
        the block's wall loads, and the closing kick (``integrate._close_chunk``)."""
        acc = wblock
        r = cuda.blockIdx.x
        i = cuda.grid(1)
        if i < position.shape[0]:
            ri = radius[i]
            mi = material[i]
            fx = fy = fz = 0.0
            tx = ty = tz = 0.0
            rl = 0.0
            e_nd = e_td = e_fr = e_sep = 0.0
            for m in range(rcount[i]):
                p = rev[i, m]
                if pflag[p]:
                    fx -= pres[p, PR_F]
                    fy -= pres[p, PR_F + 1]
                    fz -= pres[p, PR_F + 2]
                    if PP_TANG:
                        tx -= ri * pres[p, PR_Q]
                        ty -= ri * pres[p, PR_Q + 1]
                        tz -= ri * pres[p, PR_Q + 2]
                    if ROLLING:
                        rl += pres[p, PR_S]
                    if PER_PARTICLE:
                        e_nd += pres[p, PR_ND]
                        e_td += pres[p, PR_TD]
                        e_fr += pres[p, PR_FR]
                        e_sep += pres[p, PR_SEP]
            fx += own[i, 0]
            fy += own[i, 1]
            fz += own[i, 2]
            if PP_TANG:
                tx -= ri * own[i, 3]
                ty -= ri * own[i, 4]
                tz -= ri * own[i, 5]
            if ROLLING:
                rl += own[i, 6]
            l_nd = l_td = l_fr = l_sep = 0.0
            s_en = s_et = 0.0
            n_wc = n_slide = 0
            max_ov = pdiag[i, G_OV]
            max_app = 0.0
            for m in range(wcount[i]):
                w = wlist[i, m]
                q = i * NW + w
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
                            _wall_add(acc, w, d_nd, d_td, d_fr, released)
                            if PER_PARTICLE:
                                e_nd += d_nd
                                e_td += d_td
                                e_fr += d_fr
                                e_sep += released
                        wtouch[q] = 0
                    if record:
                        wrec[q, R_OVERLAP] = -1.0
                    continue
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
                    _wall_add(acc, w, d_nd, d_td, d_fr, 0.0)
                    if PER_PARTICLE:
                        e_nd += d_nd
                        e_td += d_td
                        e_fr += d_fr
                wtouch[q] = 1
                fx += fn * nx + ftx
                fy += fn * ny + fty
                fz += fn * nz + ftz
                b = w * N_WALLACC
                cuda.atomic.add(acc, (r, b + W_FN), fn * nx)
                cuda.atomic.add(acc, (r, b + W_FN + 1), fn * ny)
                cuda.atomic.add(acc, (r, b + W_FN + 2), fn * nz)
                cuda.atomic.add(acc, (r, b + W_FT), ftx)
                cuda.atomic.add(acc, (r, b + W_FT + 1), fty)
                cuda.atomic.add(acc, (r, b + W_FT + 2), ftz)
                cuda.atomic.add(acc, (r, b + W_K),
                                hertz_tangent_stiffness(math.sqrt(ri * overlap), table[mi, mw, P_E]))
                cuda.atomic.add(acc, (r, b + W_NC), 1.0)
                cuda.atomic.add(acc, (r, b + W_FEL), fn_el * (nx * wall_normal[w, 0] + ny * wall_normal[w, 1]
                                                         + nz * wall_normal[w, 2]))
                if PW_TANG:
                    tx -= ri * (ny * ftz - nz * fty)
                    ty -= ri * (nz * ftx - nx * ftz)
                    tz -= ri * (nx * fty - ny * ftx)
                if ROLLING:
                    rl += table[mi, mw, P_MUR] * fn_el
                if approach > max_app:
                    max_app = approach
                ratio = overlap / ri
                if not (ratio <= max_ov):
                    max_ov = ratio
                    pdiag[i, G_J] = -1 - w
                if sample:
                    n_wc += 1
                    if sliding:
                        n_slide += 1
                    s_en += hertz_energy(overlap, math.sqrt(ri * overlap), table[mi, mw, P_E])
                    s_et += pw_energy(whist, q)
                if record:
                    _record(wrec, q, fn, ftx, fty, ftz, overlap, sliding)
            force[i, 0] = fx
            force[i, 1] = fy
            force[i, 2] = fz
            torque[i, 0] = tx
            torque[i, 1] = ty
            torque[i, 2] = tz
            if ROLLING:
                roll_strength[i] = rl
            if LEDGER:
                add_ledger(pled, i, l_nd, l_td, l_fr, l_sep)
                if PER_PARTICLE:
                    _add_share(pshare, i, e_nd, e_td, e_fr, e_sep)
            pdiag[i, G_OV] = max_ov
            if max_app > pdiag[i, G_APP]:
                pdiag[i, G_APP] = max_app
            if sample:
                psamp[i, S_ELASTIC_NORMAL] += s_en
                psamp[i, S_ELASTIC_TANGENTIAL] += s_et
                psamp[i, S_WALL_CONTACTS] = n_wc
                psamp[i, S_SLIDING] += n_slide
                psamp[i, S_MAX_OVERLAP] = max_ov
            ov = max_ov if max_ov == max_ov else math.inf
            cuda.atomic.max(fstat, F_OVERLAP, ov)
            _close_chunk(i, position, velocity, spin, force, torque, roll_torque, roll_strength,
                         mass, inv_mass, inertia, inv_inertia, gravity, dt, ROLLING, False, sample,
                         ident_lo, ident_hi, pkin, pshare3)
            if ROLLING:
                proll[i] += pkin[i, K_ROLL]
            v2 = pkin[i, K_VMAX2]
            cuda.atomic.max(fstat, F_VMAX2, v2 if v2 == v2 else math.inf)


    return k_gather
