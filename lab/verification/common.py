"""What every verification case shares: the suite's Courant number, the tolerances (mirrored
in ``tests/tolerances.py``), the set-ups of Chung & Ooi's Tests 1-4 and their published
numbers, and ``Check``, one row of the verification table."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DEFAULT_COURANT = 0.05
ENERGY_COURANTS = (0.2, 0.1)     # the energy case measures the integrator at production steps

# tolerances (mirrored in tests/tolerances.py)
TOL_HERTZ = 5e-3
TOL_RESTITUTION = 1e-2
TOL_OBLIQUE = 2e-2
TOL_ROUND_OFF = 1e-12
TOL_SLIDING = 1e-3
TOL_ROLLING = 1e-2
TOL_ENERGY_DRIFT = 1e-2          # relative energy change per 1e5 steps
TOL_ENERGY_ORDER = 0.5           # |p - 2| for the order of the energy error in dt

# Chung & Ooi (2011) set-ups
T1_RADIUS, T1_SPEED = 0.010, 10.0          # each sphere at +/- 10 m/s
T2_RADIUS, T2_SPEED = 0.10, 0.2
T3_RADIUS, T3_SPEED = 0.0025, 3.9
T3_RESTITUTIONS = (0.2, 0.4, 0.6, 0.8, 1.0)
T3_SPEED_FACTORS = (1.0, 10.0, 0.1)
T4_RADIUS, T4_SPEED, T4_FRICTION, T4_RESTITUTION = 0.0025, 3.9, 0.092, 0.98
T4_ANGLES = tuple(range(5, 90, 5))
T4_QUICK_ANGLES = (5, 20, 40, 60, 85)
T4_RIGID_MIN_ANGLE = 40.0   # gross sliding from tan(theta) >= 3.5 mu (1 + e), theta >= 32.5 deg

# the published numbers of Chung & Ooi for Tests 1-2 (delta_max [m], F_max [N], t_c [s])
PUBLISHED = {
    ("T1", "glass"): (274.1e-6, 10.70e3, 40.34e-6),
    ("T1", "limestone"): (368.3e-6, 7.11e3, 54.20e-6),
    ("T2", "al_alloy"): (49.7e-6, 11.37e3, 731.6e-6),
}


@dataclass
class Check:
    """One row of the verification table.

    ``mode`` "rel": error = |measured - expected| / |expected|; "abs": error =
    |measured - expected| (for quantities that are themselves relative, or orders); "min":
    error = max(0, expected - measured) (a lower bound, e.g. an order of convergence).
    The row passes when error <= tolerance. ``steps`` is the number of time steps the case's
    contact lasted (or, for many-contact cases, the fewest any impact had; nan: not an impact).
    """

    case: str
    quantity: str
    expected: float
    measured: float
    tolerance: float
    mode: str = "rel"
    unit: str = ""
    steps: float = math.nan

    @property
    def error(self) -> float:
        if self.mode == "min":
            return max(0.0, self.expected - self.measured) if np.isfinite(self.measured) else math.inf
        d = abs(self.measured - self.expected)
        if self.mode == "rel":
            return d / abs(self.expected) if self.expected != 0 else math.inf
        return d

    @property
    def passed(self) -> bool:
        return bool(np.isfinite(self.error) and self.error <= self.tolerance)


def _courant(courant):
    return DEFAULT_COURANT if courant is None else float(courant)
