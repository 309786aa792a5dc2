"""Rolling friction (docs/model.md section 5): M_ij = -mu_r |F_cn| omega_i / |omega_i|.

The torque acts against the absolute spin of each sphere, so the contacts of one sphere all
push the same way and add to one scalar strength S_i = sum_j mu_r |F_cn,ij| [N m]. It is applied
per particle as a projection that can slow the spin to zero but never reverse it within a step:
omega_new = omega_trial * max(0, 1 - dt S / (I |omega_trial|)).
"""
import math

from numba import njit

from .._config import LEAF


@njit(**LEAF)
def rolling_projection(wx, wy, wz, strength, inertia, dt):
    """Spin after rolling friction of strength S [N m] acts for dt on spin omega_trial [rad/s].

    Returns the new spin (3 floats) and the rolling torque that produced it (3 floats) [N m].
    """
    w2 = wx * wx + wy * wy + wz * wz
    if strength == 0.0 or w2 < 1e-300:
        # no friction, or a spin below 1e-150 rad/s: physically stopped; acting on it would
        # only let round-off in the denormal range flip its sign
        return wx, wy, wz, 0.0, 0.0, 0.0
    w = math.sqrt(w2)
    dw = dt * strength / inertia
    factor = 1.0 - dw / w if dw < w else 0.0
    nwx = wx * factor
    nwy = wy * factor
    nwz = wz * factor
    k = inertia / dt
    return nwx, nwy, nwz, (nwx - wx) * k, (nwy - wy) * k, (nwz - wz) * k
