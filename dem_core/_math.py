"""Small vector helpers for kernels (3-vectors as separate float64 scalars or length-3 arrays)."""
import math

from numba import njit

from ._config import LEAF


@njit(**LEAF)
def cross3(ax, ay, az, bx, by, bz):
    """a x b for 3-vectors given component-wise; returns a tuple of three floats."""
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


# the series of 1 / sqrt(1 - x) to x^3: below this x the terms it drops (35/128 x^4 and on)
# are under 3e-17, about an eighth of an ulp of the factor
_ROTATE_SERIES_MAX = 1e-4


@njit(**LEAF)
def rotate_rescale_tangent(fx, fy, fz, nx, ny, nz):
    """Project a tangential spring vector onto the plane normal to unit n, keeping its length.

    The tangent plane turns as a contact rolls; the stored spring force must follow it without
    changing magnitude (LAMMPS ``gk_rotate_rescale_vec``). If the vector lies along n (a
    degenerate turn of 90 degrees) the projection vanishes and the spring is dropped.

    The rescale factor is |f| / |p| = 1 / sqrt(1 - x) with x = (f.n)^2 / |f|^2, at most the
    squared sine of the angle the line of centres turned through since the last step (about
    (omega dt)^2 for its turn rate omega: far below 1e-4 in a contact that rolls). There it is evaluated as its series to x^3, exact to rounding, with
    1 / |f|^2 taken from the stored spring alone: no division or square root then waits for
    the new normal, which every other term of the contact's force already waits for. A larger
    turn takes the direct quotient sqrt(|f|^2 / |p|^2).
    """
    mag2 = fx * fx + fy * fy + fz * fz
    if mag2 == 0.0:
        return 0.0, 0.0, 0.0
    inv_mag2 = 1.0 / mag2
    proj = fx * nx + fy * ny + fz * nz
    px = fx - proj * nx
    py = fy - proj * ny
    pz = fz - proj * nz
    x = proj * proj * inv_mag2
    if x < _ROTATE_SERIES_MAX:
        scale = 1.0 + x * (0.5 + x * (0.375 + x * 0.3125))
        return px * scale, py * scale, pz * scale
    pmag2 = px * px + py * py + pz * pz
    if pmag2 <= 1e-30 * mag2:
        return 0.0, 0.0, 0.0
    scale = math.sqrt(mag2 / pmag2)
    return px * scale, py * scale, pz * scale
