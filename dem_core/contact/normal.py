"""Hertz normal contact (docs/model.md section 3).

F_cn = Kn delta^(3/2) n with Kn = 4/3 E* sqrt(R*) (Hertz 1882; Johnson, Contact Mechanics, 1985).
Kernels take ``sqrt_r_overlap`` = sqrt(R* delta) [m], computed once per contact and shared by
the normal force, the damping coefficient and the Mindlin stiffness.
"""
from numba import njit

from .._config import LEAF


@njit(**LEAF)
def hertz_force(overlap, sqrt_r_overlap, e_eff):
    """Elastic normal force magnitude [N]: 4/3 E* sqrt(R* delta) delta."""
    return (4.0 / 3.0) * e_eff * sqrt_r_overlap * overlap


@njit(**LEAF)
def hertz_tangent_stiffness(sqrt_r_overlap, e_eff):
    """dF/d(delta) [N/m] = 2 E* sqrt(R* delta)."""
    return 2.0 * e_eff * sqrt_r_overlap


@njit(**LEAF)
def hertz_energy(overlap, sqrt_r_overlap, e_eff):
    """Stored normal elastic energy [J]: 2/5 Kn delta^(5/2) = 8/15 E* sqrt(R* delta) delta^2.

    The state function whose derivative is the Hertz force; the ledger computes it from the
    overlap alone so that the closure residual measures the integration error.
    """
    return (8.0 / 15.0) * e_eff * sqrt_r_overlap * overlap * overlap
