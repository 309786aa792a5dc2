"""Measured shear curves beside simulated ones (the paper's Fig. 3 compares SiGran with the
physical test of Cui & O'Sullivan 2006; no public copy of those curves exists to bundle, so a
user brings their own).

File format (``grainlab report RUN.nc --compare FILE.csv``): a CSV text file with one header row
naming the columns, any number of comment lines starting with ``#``, and one row per measured
point:

    # label: Cui & O'Sullivan (2006), chrome steel, 55 kPa
    shear_strain_percent,stress_ratio,vertical_strain_percent
    0.0,0.0,0.0
    0.5,0.21,-0.05
    ...

- ``shear_strain_percent``: shear strain gamma = u / H0 [%] (required);
- ``stress_ratio``: tau / sigma_n [1] (required);
- ``vertical_strain_percent``: vertical strain [%], dilation positive (optional).

Column order is free and other columns are ignored; a ``# label:`` comment names the curve in
legends (default: the file name). Rows must be numbers; the strain must not decrease.
"""
from __future__ import annotations

import csv
import os
from dataclasses import dataclass

import numpy as np

REQUIRED = ("shear_strain_percent", "stress_ratio")
OPTIONAL = ("vertical_strain_percent",)


@dataclass
class Measured:
    """One measured curve: strain [%], stress ratio [1], vertical strain [%] or None."""
    label: str
    path: str
    gamma_percent: np.ndarray
    stress_ratio: np.ndarray
    vertical_strain_percent: np.ndarray | None

    @property
    def peak(self) -> tuple:
        """(stress ratio at its peak, strain there [%])."""
        k = int(np.argmax(self.stress_ratio))
        return float(self.stress_ratio[k]), float(self.gamma_percent[k])


def read_measured(path) -> Measured:
    """Read a measured-curve CSV (module docstring); ValueError naming the file, line and column."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"--compare {path}: no such file")
    label = os.path.splitext(os.path.basename(path))[0]
    rows = []
    header = None
    with open(path, newline="", encoding="utf-8-sig") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                body = text[1:].strip()
                if body.lower().startswith("label:"):
                    label = body[len("label:"):].strip() or label
                continue
            cells = next(csv.reader([text]))
            if header is None:
                header = [c.strip() for c in cells]
                missing = [c for c in REQUIRED if c not in header]
                if missing:
                    raise ValueError(f"--compare {path}, line {lineno}: the header lacks column(s) "
                                     f"{', '.join(missing)} (it has {', '.join(header)}; see grainlab's "
                                     "postprocess/compare.py for the format)")
                continue
            if len(cells) != len(header):
                raise ValueError(f"--compare {path}, line {lineno}: {len(cells)} values for {len(header)} columns")
            row = {}
            for name in REQUIRED + OPTIONAL:
                if name in header:
                    cell = cells[header.index(name)].strip()
                    try:
                        row[name] = float(cell)
                    except ValueError:
                        raise ValueError(f"--compare {path}, line {lineno}, column {name}: {cell!r} is not a number") from None
                    if not np.isfinite(row[name]):
                        raise ValueError(f"--compare {path}, line {lineno}, column {name}: {cell!r} is not finite")
            rows.append(row)
    if header is None or len(rows) < 2:
        raise ValueError(f"--compare {path}: needs a header row and at least two data rows")
    gamma = np.array([r["shear_strain_percent"] for r in rows])
    bad = np.flatnonzero(np.diff(gamma) < 0)
    if bad.size:
        raise ValueError(f"--compare {path}: shear_strain_percent decreases after data row {bad[0] + 1} "
                         f"({gamma[bad[0]]} -> {gamma[bad[0] + 1]})")
    ev = (np.array([r["vertical_strain_percent"] for r in rows])
          if "vertical_strain_percent" in header else None)
    return Measured(label, path, gamma, np.array([r["stress_ratio"] for r in rows]), ev)


def comparison_table(responses, labels, measured) -> str:
    """Markdown: peak stress ratio and the strain at it, and the last vertical strain, of every
    simulated run and every measured curve, with the simulation's difference to each measurement."""
    lines = ["| curve | source | peak tau/sigma_n | gamma at peak [%] | eps_v at the last point [%] |",
             "|---|---|---|---|---|"]
    for r, lab in zip(responses, labels):
        v = r.values
        ev = r.curve["epsilon_v"].values[-1] * 100 if "epsilon_v" in r.curve else float("nan")
        lines.append(f"| {lab} | simulation | {v['stress_ratio_peak']:.4g} | {v['gamma_at_peak'] * 100:.3g} | {ev:.3g} |")
    for m in measured:
        peak, at = m.peak
        ev = m.vertical_strain_percent[-1] if m.vertical_strain_percent is not None else float("nan")
        lines.append(f"| {m.label} | measured (`{os.path.basename(m.path)}`) | {peak:.4g} | {at:.3g} | {ev:.3g} |")
    for r, lab in zip(responses, labels):
        for m in measured:
            peak, _at = m.peak
            lines.append(f"| {lab} vs {m.label} | peak difference | "
                         f"{(r.values['stress_ratio_peak'] / peak - 1) * 100:+.1f} % | | |")
    return "\n".join(lines)
