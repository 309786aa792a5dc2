"""Views of a run's state for the outputs: the list of active contacts with their geometry,
forces and elastic energies (what the force networks and the per-contact datasets show).
"""
from __future__ import annotations

import numpy as np

from .contact.geometry import wall_overlap
from .contact.columns import P_E, R_FN, R_FT, R_OVERLAP, R_SLIDING
from .contact.tangential import has_spring
from .ledger import E_N, E_T


def contact_list(sim) -> dict:
    """The active contacts of ``sim`` at its last recorded step (``advance(..., record=True)``).

    Returns arrays: i, j (original ids; a wall w is ``n_particle + w``), overlap [m],
    normal (unit, j to i), force_normal (3) [N], force_tangential (3) [N] (force on i),
    contact point [m], sliding flag.
    """
    if not sim._record_valid:
        raise RuntimeError("contacts() needs the last advance() to have record=True")
    P, C, WP, W = sim.P, sim.C, sim.WP, sim.W
    n = P.position.shape[0]
    m = int(C.row_start[-1])
    rows = np.repeat(np.arange(n), np.diff(C.row_start))
    sel = np.flatnonzero(C.rec[:m, R_OVERLAP] > 0)
    i = rows[sel]
    j = C.pair_j[sel].astype(np.int64)
    d = P.position[i] - P.position[j]
    normal = d / np.linalg.norm(d, axis=1)[:, None]
    ov = C.rec[sel, R_OVERLAP]
    point = P.position[j] + (P.radius[j] - 0.5 * ov)[:, None] * normal
    fn = C.rec[sel, R_FN][:, None] * normal
    ft = C.rec[sel, R_FT:R_FT + 3]
    slide = C.rec[sel, R_SLIDING] > 0
    mw = int(WP.count[0])
    wsel = np.flatnonzero(WP.rec[:mw, R_OVERLAP] > 0)
    wi = WP.wpair_i[wsel].astype(np.int64)
    ww = WP.wpair_w[wsel].astype(np.int64)
    wov = WP.rec[wsel, R_OVERLAP]
    # the wall-contact normal: from the nearest point of the rectangle to the centre
    wn = np.empty((wsel.size, 3))
    wpoint = np.empty((wsel.size, 3))
    for k in range(wsel.size):
        a, w = wi[k], ww[k]
        _ov, ux, uy, uz, _h = wall_overlap(P.position[a, 0], P.position[a, 1], P.position[a, 2],
                                           W.center[w], W.axis1[w], W.axis2[w], W.normal[w],
                                           W.half[w, 0], W.half[w, 1], P.radius[a])
        wn[k] = (ux, uy, uz)
        wpoint[k] = P.position[a] - (P.radius[a] - 0.5 * wov[k]) * wn[k]
    wfn = WP.rec[wsel, R_FN][:, None] * wn
    r_eff = P.radius[i] * P.radius[j] / (P.radius[i] + P.radius[j])
    en = 8.0 / 15.0 * sim.table[P.material[i], P.material[j], P_E] * np.sqrt(r_eff * ov) * ov ** 2
    wen = (8.0 / 15.0 * sim.table[P.material[wi], W.material[ww], P_E]
           * np.sqrt(P.radius[wi] * wov) * wov ** 2)
    col = sim.spec.layout().get("tangential_spring_energy", (None,))[0]
    et = C.hist[sel, col] if (col is not None and has_spring(sim.spec.tangential)) else np.zeros(sel.size)
    wet = (WP.hist[wsel, col] if (col is not None and has_spring(sim.spec.wall_tangential))
           else np.zeros(wsel.size))
    return {
        E_N: np.concatenate([en, wen]),
        E_T: np.concatenate([et, wet]),
        "i": np.concatenate([P.pid[i], P.pid[wi]]),
        "j": np.concatenate([P.pid[j], n + ww]),
        "overlap": np.concatenate([ov, wov]),
        "normal": np.concatenate([normal, wn]),
        "force_normal": np.concatenate([fn, wfn]),
        "force_tangential": np.concatenate([ft, WP.rec[wsel, R_FT:R_FT + 3]]),
        "contact_point": np.concatenate([point, wpoint]),
        "sliding": np.concatenate([slide, WP.rec[wsel, R_SLIDING] > 0]),
    }
