"""Contact geometry (physics.md section 1): overlap, normal, relative velocity at the contact."""
import math

from numba import njit

from .._config import LEAF
from .._math import cross3


@njit(**LEAF)
def sphere_sphere(xi, yi, zi, ri, xj, yj, zj, rj):
    """Overlap delta = R_i + R_j - |x_i - x_j| [m] and unit normal n (from j to i).

    Returns (overlap, nx, ny, nz); the overlap is <= 0 when the spheres do not touch (then the
    normal is not computed and is returned as zero).
    """
    dx = xi - xj
    dy = yi - yj
    dz = zi - zj
    dist2 = dx * dx + dy * dy + dz * dz
    sum_r = ri + rj
    if dist2 >= sum_r * sum_r:
        return sum_r - math.sqrt(dist2), 0.0, 0.0, 0.0
    dist = math.sqrt(dist2)
    inv = 1.0 / dist
    return sum_r - dist, dx * inv, dy * inv, dz * inv


@njit(**LEAF)
def contact_velocity(vx, vy, vz, wx, wy, wz, arm, nx, ny, nz):
    """Velocity of the material point of a sphere at arm * n from its centre: v + w x (arm n)."""
    cx, cy, cz = cross3(wx, wy, wz, nx, ny, nz)
    return vx + arm * cx, vy + arm * cy, vz + arm * cz
