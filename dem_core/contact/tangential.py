"""Tangential contact force: two models (physics.md section 4).

``mindlin``: Mindlin-Deresiewicz incremental spring with per-contact history,
dF_ct = -Kt du_t with Kt = 8 G* sqrt(R* delta) (Mindlin & Deresiewicz 1953; the no-slip
stiffness used by Di Renzo & Di Maio 2004 and LIGGGHTS), capped by Coulomb |F_ct| <= mu |F_cn|.

``coulomb``: history-free Coulomb force regularised by the tangential dashpot,
F_ct = -min(mu |F_cn|, Ct |v_t|) v_t / |v_t| (the paper's "maximum Coulomb force" model).
"""
import math

from numba import njit

from .._config import LEAF


@njit(**LEAF)
def mindlin_stiffness(sqrt_r_overlap, g_eff):
    """Kt [N/m] = 8 G* sqrt(R* delta)."""
    return 8.0 * g_eff * sqrt_r_overlap


@njit(**LEAF)
def mindlin_update(fx, fy, fz, kt, dux, duy, duz, cap):
    """Increment a tangential spring force by a tangential displacement and apply Coulomb.

    fx, fy, fz : spring force at the start of the step, already in the current tangent plane [N]
    kt : tangential stiffness [N/m]; du : relative tangential displacement of i w.r.t. j [m]
    cap : Coulomb limit mu |F_cn| [N]

    Returns the new spring force (3 floats), the slip work |F_new| |F_trial - F_new| / kt [J]
    (>= 0; Luding 2008, YADE ``Law2_ScGeom_FrictPhys_CundallStrack``) and whether it slid.
    """
    tx = fx - kt * dux
    ty = fy - kt * duy
    tz = fz - kt * duz
    mag = math.sqrt(tx * tx + ty * ty + tz * tz)
    if mag > cap:
        scale = cap / mag
        slip_work = cap * (mag - cap) / kt if kt > 0.0 else 0.0
        return tx * scale, ty * scale, tz * scale, slip_work, True
    return tx, ty, tz, 0.0, False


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
