"""Small vector helpers for kernels (3-vectors as separate float64 scalars or length-3 arrays)."""
import math

from numba import njit

from ._config import LEAF


@njit(**LEAF)
def cross3(ax, ay, az, bx, by, bz):
    """a x b for 3-vectors given component-wise; returns a tuple of three floats."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(**LEAF)
def rotate_rescale_tangent(fx, fy, fz, nx, ny, nz):
    """Project a tangential spring vector onto the plane normal to unit n, keeping its length.

    The tangent plane turns as a contact rolls; the stored spring force must follow it without
    changing magnitude (LAMMPS ``gk_rotate_rescale_vec``). If the vector lies along n (a
    degenerate turn of 90 degrees) the projection vanishes and the spring is dropped.
    """
    mag2 = fx * fx + fy * fy + fz * fz
    if mag2 == 0.0:
        return 0.0, 0.0, 0.0
    proj = fx * nx + fy * ny + fz * nz
    px = fx - proj * nx
    py = fy - proj * ny
    pz = fz - proj * nz
    pmag2 = px * px + py * py + pz * pz
    if pmag2 <= 1e-30 * mag2:
        return 0.0, 0.0, 0.0
    scale = math.sqrt(mag2 / pmag2)
    return px * scale, py * scale, pz * scale
