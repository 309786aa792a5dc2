"""Compose the contact laws a scene needs into one specialised contact pass.

``ContactSpec`` is the build key; ``build_contact_pass(spec)`` is a memoised closure factory
(the pytreegrav pattern): model choices are Python constants captured by the nested kernels, so
Numba removes every branch of a law the scene does not use (no per-contact switch on a model
id, no history work without history, no ledger arithmetic with the ledger off). These
closures are not cached on disk (see ``_config``); the leaf laws they call are.
"""
from __future__ import annotations

import math
from functools import lru_cache

import numpy as np
from numba import njit, prange

from .._config import KERNEL
from .._math import cross3
from .columns import (D_APPROACH, D_I, D_J, D_MAX_OVERLAP, L_FRICTION,
                      L_NORMAL_DAMPING, L_SEPARATION, L_TANGENTIAL_DAMPING, P_DN,
                      P_DT, P_E, P_G, P_MU, P_MUR, R_OVERLAP, S_CONTACTS,
                      S_ELASTIC_NORMAL, S_ELASTIC_TANGENTIAL, S_MAX_OVERLAP, S_SLIDING,
                      S_WALL_CONTACTS, TANGENTIAL_MODELS, W_DISS, W_FEL, W_FN, W_FT, W_K, W_NC)  # noqa: F401 - the pass's columns, imported from here
from .pair import _make_pair, _record, _relative_motion, _row_scratch, contact_share_adders
from .spec import ContactSpec
from .geometry import wall_overlap
from .normal import hertz_energy, hertz_tangent_stiffness


@lru_cache(maxsize=None)
def build_contact_pass(spec: ContactSpec):
    """The contact pass for ``spec``: forces, torques, wall loads and ledger increments.

    ``contact_pass(P, C, WP, W, K, table, dt, sample, record)`` takes the solver's named
    structures (``state.Particles``, ``Pairs``, ``WallPairs``, ``WallState``, ``Work``). Two
    loops walk the slots of the two pair tables, sphere-sphere (the half Verlet list) and
    sphere-wall; each finds its slot's geometry and kinematics and hands them to the same pair
    function (``_make_pair``), then applies the forces to its bodies.

    Work is split into chunks of consecutive particles (``chunk_lo``/``chunk_hi``), each
    accumulating into its own force arrays, so the pass runs in parallel without races and a
    run is bitwise reproducible for a given number of chunks.
    """
    pp_touching, pp_ended, pp_energy = _make_pair(spec, spec.tangential, True)
    pw_touching, pw_ended, pw_energy = _make_pair(spec, spec.wall_tangential, True)
    # share adders for the terms each table's law can make (bit for bit the same); a row's sums
    # hold its touching and its ended contacts' terms
    pp_share, pp_share_end, (pw_share, pw_wall_share), (pw_share_end, pw_wall_share_end) = contact_share_adders(spec)
    PP_TANG = spec.tangential != "none"
    PW_TANG = spec.wall_tangential != "none"
    ROLLING = spec.rolling
    LEDGER = spec.ledger
    PER_PARTICLE = spec.particle_energy
    TRACK = LEDGER or spec.spring           # contacts keep a touch flag and a history row

    @njit(parallel=spec.parallel, **KERNEL)
    def contact_pass(P, C, WP, W, K, table, dt, sample, record):
        position = P.position.reshape(-1)
        velocity = P.velocity.reshape(-1)
        velocity_pred = P.velocity_pred.reshape(-1)
        spin = P.spin.reshape(-1)
        spin_pred = P.spin_pred.reshape(-1)
        radius = P.radius
        mass = P.mass
        material = P.material
        row_start = C.row_start
        pair_j = C.pair_j
        hist = C.hist.reshape(-1)
        touch = C.touch
        rec = C.rec
        wpair_i = WP.wpair_i
        wpair_w = WP.wpair_w
        whist = WP.hist.reshape(-1)
        wtouch = WP.touch
        wrec = WP.rec
        wall_center, wall_axis1, wall_axis2, wall_normal = W.center, W.axis1, W.axis2, W.normal
        wall_half, wall_velocity, wall_material = W.half, W.velocity, W.material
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
            force = acc_force[c].reshape(-1)
            torque = acc_torque[c].reshape(-1)
            roll = acc_roll[c]
            wacc = acc_wall[c]
            share = dissipation[c]
            # a chunk writes only to its own particles and to the partners j > i of its pairs,
            # all in [chunk_lo, span_hi) (particles are in spatial order); the rest of its
            # private arrays is never read (see chunks.reduce_chunks)
            for i in range(chunk_lo[c], span_hi[c]):
                for k in range(3):
                    force[3 * i + k] = 0.0
                    torque[3 * i + k] = 0.0
                if ROLLING:
                    roll[i] = 0.0
            for w in range(n_wall):
                for k in range(wacc.shape[1]):
                    wacc[w, k] = 0.0
            l_nd = l_td = l_fr = l_sep = 0.0
            s_en = s_et = 0.0
            n_cont = n_wcont = n_slide = 0
            max_ov = 0.0
            max_i = max_j = -1
            max_app = 0.0
            # ---------------------------------------------------------- sphere-sphere
            # each row in two sweeps: the first lists, with no branch on the distance test, the
            # slots that need work (touching, or until this step) with the distance and 1 / it (a
            # short loop that overlaps its iterations), the second works them in order (same sums)
            work_slot, work_dist, work_inv = _row_scratch(row_start, chunk_lo[c], chunk_hi[c])
            # indices as uint32 (i, j, p, q, materials; a signed one is wrapped for negative values
            # at each access) and (n, 3) arrays as flat views, 3 i + k (reports/bench/notes.md)
            for i_s in range(chunk_lo[c], chunk_hi[c]):
                i = np.uint32(i_s)
                i3 = 3 * i
                xi = position[i3]
                yi = position[i3 + 1]
                zi = position[i3 + 2]
                ri = radius[i]
                mi = np.uint32(material[i])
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
                n_work = 0
                for p_s in range(row_start[i_s], row_start[i_s + 1]):
                    p = np.uint32(p_s)
                    j = np.uint32(pair_j[p])
                    j3 = 3 * j
                    dx = xi - position[j3]
                    dy = yi - position[j3 + 1]
                    dz = zi - position[j3 + 2]
                    sum_r = ri + radius[j]
                    dist2 = dx * dx + dy * dy + dz * dz
                    needed = not dist2 >= sum_r * sum_r
                    if TRACK:
                        needed = needed | (touch[p] != 0)
                    if record:
                        if not needed:
                            rec[p, R_OVERLAP] = -1.0
                    work_slot[n_work] = p
                    work_dist[n_work] = dist = math.sqrt(dist2)
                    work_inv[n_work] = 1.0 / dist
                    n_work += 1 if needed else 0
                for w_k in range(n_work):
                    p = work_slot[w_k]
                    dist = work_dist[w_k]
                    j = np.uint32(pair_j[p])
                    j3 = 3 * j
                    dx = xi - position[j3]
                    dy = yi - position[j3 + 1]
                    dz = zi - position[j3 + 2]
                    rj = radius[j]
                    sum_r = ri + rj
                    overlap = sum_r - dist
                    if not overlap > 0.0:
                        if TRACK:
                            if touch[p]:
                                if LEDGER:
                                    dvx, dvy, dvz, awx, awy, awz = _relative_motion(
                                        velocity, spin, i3, j3, ri, rj)
                                    d_nd, d_td, d_fr, released = pp_ended(
                                        hist, p, dvx, dvy, dvz, awx, awy, awz, dt)
                                    l_nd += d_nd
                                    l_td += d_td
                                    l_fr += d_fr
                                    l_sep += released
                                    if PER_PARTICLE:
                                        e_nd += 0.5 * d_nd
                                        e_td += 0.5 * d_td
                                        e_fr += 0.5 * d_fr
                                        e_sep += 0.5 * released
                                        pp_share_end(share, j, 0.5 * d_nd, 0.5 * d_td, 0.5 * d_fr, 0.5 * released)
                                else:
                                    pp_ended(hist, p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, dt)
                                touch[p] = 0
                        if record:
                            rec[p, R_OVERLAP] = -1.0
                        continue
                    inv = work_inv[w_k]
                    nx = dx * inv
                    ny = dy * inv
                    nz = dz * inv
                    mj = np.uint32(material[j])
                    r_eff = ri * rj / sum_r
                    dvx, dvy, dvz, awx, awy, awz = _relative_motion(velocity, spin, i3, j3, ri, rj)
                    pvx, pvy, pvz, pwx, pwy, pwz = _relative_motion(velocity_pred, spin_pred, i3,
                                                                    j3, ri, rj)
                    (fn, ftx, fty, ftz, fn_el, sliding, approach, d_nd, d_td, d_fr) = pp_touching(
                        hist, p, nx, ny, nz, overlap, r_eff, mass[i] * mass[j] / (mass[i] + mass[j]),
                        table[mi, mj, P_E], table[mi, mj, P_G], table[mi, mj, P_MU],
                        table[mi, mj, P_DN], table[mi, mj, P_DT],
                        dvx, dvy, dvz, awx, awy, awz, pvx, pvy, pvz, pwx, pwy, pwz, dt)
                    if LEDGER:
                        l_nd += d_nd
                        l_td += d_td
                        l_fr += d_fr
                        if PER_PARTICLE:
                            e_nd += 0.5 * d_nd
                            e_td += 0.5 * d_td
                            e_fr += 0.5 * d_fr
                            pp_share(share, j, 0.5 * d_nd, 0.5 * d_td, 0.5 * d_fr, 0.0)
                    if TRACK:
                        touch[p] = 1
                    fx = fn * nx + ftx
                    fy = fn * ny + fty
                    fz = fn * nz + ftz
                    fix += fx
                    fiy += fy
                    fiz += fz
                    force[j3] -= fx
                    force[j3 + 1] -= fy
                    force[j3 + 2] -= fz
                    if PP_TANG:
                        # torque on i: (-R_i n) x F_t; on j: (+R_j n) x (-F_t)
                        qx, qy, qz = cross3(nx, ny, nz, ftx, fty, ftz)
                        qix += qx
                        qiy += qy
                        qiz += qz
                        torque[j3] -= rj * qx
                        torque[j3 + 1] -= rj * qy
                        torque[j3 + 2] -= rj * qz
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
                force[i3] += fix
                force[i3 + 1] += fiy
                force[i3 + 2] += fiz
                if PP_TANG:
                    torque[i3] -= ri * qix
                    torque[i3 + 1] -= ri * qiy
                    torque[i3 + 2] -= ri * qiz
                if ROLLING:
                    roll[i] += rolli
                if PER_PARTICLE:
                    pp_share_end(share, i, e_nd, e_td, e_fr, e_sep)
            # ---------------------------------------------------------- sphere-wall
            for q_s in range(wchunk_lo[c], wchunk_hi[c]):
                q = np.uint32(q_s)
                i = np.uint32(wpair_i[q])
                i3 = 3 * i
                w = np.uint32(wpair_w[q])
                ri = radius[i]
                # the face (signed distance) or the nearest rim point; a contact starts only in
                # front of the plane, and one that is driven across it goes on (its overlap past
                # the radius then stops the run): walls are one-sided, and never let a sphere
                # through unseen
                overlap, nx, ny, nz, h = wall_overlap(
                    position[i3], position[i3 + 1], position[i3 + 2], wall_center[w], wall_axis1[w],
                    wall_axis2[w], wall_normal[w], wall_half[w, 0], wall_half[w, 1], ri)
                if not (overlap > 0.0 and (h > 0.0 or wtouch[q])):
                    if wtouch[q]:
                        d_nd, d_td, d_fr, released = pw_ended(
                            whist, q, velocity[i3] - wall_velocity[w, 0],
                            velocity[i3 + 1] - wall_velocity[w, 1],
                            velocity[i3 + 2] - wall_velocity[w, 2],
                            ri * spin[i3], ri * spin[i3 + 1], ri * spin[i3 + 2], dt)
                        if LEDGER:
                            l_nd += d_nd
                            l_td += d_td
                            l_fr += d_fr
                            l_sep += released
                            pw_wall_share_end(wacc, w, d_nd, d_td, d_fr, released)
                            if PER_PARTICLE:
                                pw_share_end(share, i, d_nd, d_td, d_fr, released)
                        wtouch[q] = 0
                    if record:
                        wrec[q, R_OVERLAP] = -1.0
                    continue
                mi = np.uint32(material[i])
                mw = np.uint32(wall_material[w])
                (fn, ftx, fty, ftz, fn_el, sliding, approach, d_nd, d_td, d_fr) = pw_touching(
                    whist, q, nx, ny, nz, overlap, ri, mass[i],
                    table[mi, mw, P_E], table[mi, mw, P_G], table[mi, mw, P_MU],
                    table[mi, mw, P_DN], table[mi, mw, P_DT],
                    velocity[i3] - wall_velocity[w, 0], velocity[i3 + 1] - wall_velocity[w, 1],
                    velocity[i3 + 2] - wall_velocity[w, 2],
                    ri * spin[i3], ri * spin[i3 + 1], ri * spin[i3 + 2],
                    velocity_pred[i3] - wall_velocity[w, 0],
                    velocity_pred[i3 + 1] - wall_velocity[w, 1],
                    velocity_pred[i3 + 2] - wall_velocity[w, 2],
                    ri * spin_pred[i3], ri * spin_pred[i3 + 1], ri * spin_pred[i3 + 2], dt)
                if LEDGER:
                    l_nd += d_nd
                    l_td += d_td
                    l_fr += d_fr
                    pw_wall_share(wacc, w, d_nd, d_td, d_fr, 0.0)
                    if PER_PARTICLE:
                        pw_share(share, i, d_nd, d_td, d_fr, 0.0)
                wtouch[q] = 1
                fx = fn * nx + ftx
                fy = fn * ny + fty
                fz = fn * nz + ftz
                force[i3] += fx
                force[i3 + 1] += fy
                force[i3 + 2] += fz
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
                    torque[i3] -= ri * qx
                    torque[i3 + 1] -= ri * qy
                    torque[i3 + 2] -= ri * qz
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
