"""The pair kernel of the CUDA step: one thread per particle i walks its row of the half list
(partners j > i), applies the contact law to each slot and writes the slot's result row (the
force on i, n x F_t, the rolling strength, j's half of the dissipation) for the gather, and
i's own sums, ledger, sample terms and diagnostics (``step_kernels``).
"""
from __future__ import annotations

import math
from functools import lru_cache

from numba import cuda

from ..contact.columns import (P_DN, P_DT, P_E, P_G, P_MU, P_MUR, R_OVERLAP, S_CONTACTS,
                               S_ELASTIC_NORMAL, S_ELASTIC_TANGENTIAL, S_SLIDING)
from ..contact.normal import hertz_energy
from ..contact.pair import _add_share, _make_pair, _record
from ..contact.spec import ContactSpec
from .row_ops import add_ledger
from .columns import G_APP, G_I, G_J, G_OV, PR_F, PR_FR, PR_ND, PR_Q, PR_S, PR_SEP, PR_TD


@lru_cache(maxsize=None)
def build_pair_kernel(spec: ContactSpec):
    """``k_pairs`` for ``spec`` (memoised per process)."""
    pp_touching, pp_ended, pp_energy = _make_pair(spec, spec.tangential)
    PP_TANG = spec.tangential != "none"
    ROLLING = spec.rolling
    LEDGER = spec.ledger
    PER_PARTICLE = spec.particle_energy
    TRACK = LEDGER or spec.spring


    @cuda.jit
    def k_pairs(position, velocity, velocity_pred, spin, spin_pred, radius, mass, material,
                table, nbr, ncount, hist, touch, rec, pres, pflag, own, pled, pshare, psamp,
                pdiag, dt, sample, record):
        """Particle i's row of the half list: each pair's law, its result row, i's sums."""
        i = cuda.grid(1)
        if i >= position.shape[0]:
            return
        cap = nbr.shape[1]
        xi = position[i, 0]
        yi = position[i, 1]
        zi = position[i, 2]
        ri = radius[i]
        mi = material[i]
        fix = fiy = fiz = qix = qiy = qiz = rolli = 0.0
        l_nd = l_td = l_fr = l_sep = 0.0
        e_nd = e_td = e_fr = e_sep = 0.0
        s_en = s_et = 0.0
        n_cont = n_slide = 0
        max_ov = 0.0
        max_j = -1
        max_app = 0.0
        for k in range(ncount[i]):
            p = i * cap + k
            j = nbr[i, k]
            dx = xi - position[j, 0]
            dy = yi - position[j, 1]
            dz = zi - position[j, 2]
            rj = radius[j]
            sum_r = ri + rj
            dist2 = dx * dx + dy * dy + dz * dz
            if dist2 >= sum_r * sum_r:
                written = False
                if TRACK:
                    if touch[p]:
                        d_nd, d_td, d_fr, released = pp_ended(
                            hist, p, velocity[i, 0] - velocity[j, 0],
                            velocity[i, 1] - velocity[j, 1], velocity[i, 2] - velocity[j, 2],
                            ri * spin[i, 0] + rj * spin[j, 0], ri * spin[i, 1] + rj * spin[j, 1],
                            ri * spin[i, 2] + rj * spin[j, 2], dt)
                        if LEDGER:
                            l_nd += d_nd
                            l_td += d_td
                            l_fr += d_fr
                            l_sep += released
                            if PER_PARTICLE:
                                e_nd += 0.5 * d_nd
                                e_td += 0.5 * d_td
                                e_fr += 0.5 * d_fr
                                e_sep += 0.5 * released
                                for c in range(PR_ND):
                                    pres[p, c] = 0.0
                                pres[p, PR_ND] = 0.5 * d_nd
                                pres[p, PR_TD] = 0.5 * d_td
                                pres[p, PR_FR] = 0.5 * d_fr
                                pres[p, PR_SEP] = 0.5 * released
                                written = True
                        touch[p] = 0
                pflag[p] = 1 if written else 0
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
            if TRACK:
                touch[p] = 1
            fx = fn * nx + ftx
            fy = fn * ny + fty
            fz = fn * nz + ftz
            fix += fx
            fiy += fy
            fiz += fz
            pres[p, PR_F] = fx
            pres[p, PR_F + 1] = fy
            pres[p, PR_F + 2] = fz
            qx = qy = qz = 0.0
            if PP_TANG:
                qx = ny * ftz - nz * fty
                qy = nz * ftx - nx * ftz
                qz = nx * fty - ny * ftx
                qix += qx
                qiy += qy
                qiz += qz
            pres[p, PR_Q] = qx
            pres[p, PR_Q + 1] = qy
            pres[p, PR_Q + 2] = qz
            s = 0.0
            if ROLLING:
                s = table[mi, mj, P_MUR] * fn_el
                rolli += s
            pres[p, PR_S] = s
            if LEDGER and PER_PARTICLE:
                pres[p, PR_ND] = 0.5 * d_nd
                pres[p, PR_TD] = 0.5 * d_td
                pres[p, PR_FR] = 0.5 * d_fr
            else:
                pres[p, PR_ND] = 0.0
                pres[p, PR_TD] = 0.0
                pres[p, PR_FR] = 0.0
            pres[p, PR_SEP] = 0.0
            pflag[p] = 1
            if approach > max_app:
                max_app = approach
            r_min = ri if ri < rj else rj
            ratio = overlap / r_min
            if not (ratio <= max_ov):
                max_ov = ratio
                max_j = j
            if sample:
                n_cont += 1
                if sliding:
                    n_slide += 1
                s_en += hertz_energy(overlap, math.sqrt(r_eff * overlap), table[mi, mj, P_E])
                s_et += pp_energy(hist, p)
            if record:
                _record(rec, p, fn, ftx, fty, ftz, overlap, sliding)
        own[i, 0] = fix
        own[i, 1] = fiy
        own[i, 2] = fiz
        own[i, 3] = qix
        own[i, 4] = qiy
        own[i, 5] = qiz
        own[i, 6] = rolli
        if LEDGER:
            add_ledger(pled, i, l_nd, l_td, l_fr, l_sep)
            if PER_PARTICLE:
                _add_share(pshare, i, e_nd, e_td, e_fr, e_sep)
        pdiag[i, G_OV] = max_ov
        pdiag[i, G_I] = i
        pdiag[i, G_J] = max_j
        if max_app > pdiag[i, G_APP]:
            pdiag[i, G_APP] = max_app
        if sample:
            psamp[i, S_ELASTIC_NORMAL] = s_en
            psamp[i, S_ELASTIC_TANGENTIAL] = s_et
            psamp[i, S_CONTACTS] = n_cont
            psamp[i, S_SLIDING] = n_slide


    return k_pairs
