"""Straightforward NumPy references (test oracles), written independently of the kernels."""
import numpy as np


def brute_force_pairs(position, radius, skin):
    """All pairs i < j with |x_i - x_j| < R_i + R_j + skin."""
    d = np.linalg.norm(position[:, None, :] - position[None, :, :], axis=2)
    cut = radius[:, None] + radius[None, :] + skin
    i, j = np.nonzero(np.triu(d < cut, k=1))
    return set(zip(i.tolist(), j.tolist()))


def hertz_pair_force(xi, xj, ri, rj, e_eff):
    """Elastic Hertz force on i from j [N] (vector)."""
    d = xi - xj
    dist = np.linalg.norm(d)
    overlap = ri + rj - dist
    if overlap <= 0:
        return np.zeros(3)
    r_eff = ri * rj / (ri + rj)
    return 4.0 / 3.0 * e_eff * np.sqrt(r_eff) * overlap ** 1.5 * d / dist
