"""Grain-size distribution of a sample (the paper's Fig. 11), as a sieve analysis reports it.

``grain_size(ds)`` gives the percent finer by mass against the diameter of the spheres of a
dataset (every sphere counts with its mass, rho pi d^3 / 6), the characteristic diameters
D10, D30, D50, D60 (the diameter below which that percent of the mass lies, interpolated on
the cumulative curve) and the coefficients of uniformity Cu = D60 / D10 and curvature
Cc = D30^2 / (D10 D60) of geotechnical practice. A poly-disperse shear box also stores the
grading table it was generated from (attributes ``grading_diameter``,
``grading_percent_passing``): the target curve.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from energy._io import open_dataset


@dataclass
class GrainSize:
    diameter: np.ndarray          # [m], sorted
    percent_finer: np.ndarray     # [%] by mass, of the spheres up to and including each
    characteristic: dict          # {"D10": m, "D30": m, "D50": m, "D60": m}
    uniformity: float             # Cu = D60 / D10 [1]
    curvature: float              # Cc = D30^2 / (D10 D60) [1]
    target_diameter: np.ndarray | None
    target_percent: np.ndarray | None
    n_particle: int

    def to_markdown(self) -> str:
        c = self.characteristic
        rows = [f"| {k} | {v * 1e3:.4g} mm |" for k, v in c.items()]
        rows += [f"| Cu = D60 / D10 | {self.uniformity:.4g} |", f"| Cc = D30^2 / (D10 D60) | {self.curvature:.4g} |"]
        return "\n".join(["| grain size | value |", "|---|---|"] + rows)


def percent_diameter(diameter, percent_finer, percent):
    """The diameter [m] below which ``percent`` of the mass lies: the cumulative curve
    (diameter, percent finer), interpolated linearly in log d between its points (a
    mono-disperse sample gives its one diameter)."""
    d = np.asarray(diameter, dtype=float)
    p = np.asarray(percent_finer, dtype=float)
    if d.size == 0:
        return float("nan")
    if np.all(d == d[0]):
        return float(d[0])
    return float(np.exp(np.interp(percent, p, np.log(d))))


def grain_size(ds) -> GrainSize:
    """The grain-size curve of a dataset's spheres (see the module text)."""
    ds = open_dataset(ds)
    if "radius" not in ds:
        raise ValueError("the dataset has no radius(particle): no grain sizes to show")
    d = np.sort(2.0 * np.asarray(ds["radius"].values, dtype=float))
    if d.size == 0:
        raise ValueError("the dataset holds no particles")
    if "mass" in ds:
        order = np.argsort(2.0 * np.asarray(ds["radius"].values, dtype=float), kind="stable")
        m = np.asarray(ds["mass"].values, dtype=float)[order]
    else:
        m = d ** 3
    p = 100.0 * np.cumsum(m) / m.sum()
    char = {f"D{k}": percent_diameter(d, p, k) for k in (10, 30, 50, 60)}
    td = tp = None
    if "grading_diameter" in ds.attrs and "grading_percent_passing" in ds.attrs:
        td = np.atleast_1d(np.asarray(ds.attrs["grading_diameter"], dtype=float))
        tp = np.atleast_1d(np.asarray(ds.attrs["grading_percent_passing"], dtype=float))
    return GrainSize(diameter=d, percent_finer=p, characteristic=char,
                     uniformity=char["D60"] / char["D10"],
                     curvature=char["D30"] ** 2 / (char["D10"] * char["D60"]),
                     target_diameter=td, target_percent=tp, n_particle=int(d.size))
