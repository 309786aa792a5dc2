"""Work-energy closure of a run (docs/model.md section 7), recomputed from the terms.

``balance(ds, phase=None, tolerance=1e-3)`` rebuilds the residual

    R(t) = dW(t) - dE_state(t) - D(t)        (every term measured from the first sample kept)

from the individual ``energy_<term>`` series (found by ``energy_kind``), compares it with the
solver's stored ``closure_residual`` (rebased to the same start), and gives a verdict: the
largest |R(t)| over the run, relative to the largest energy exchanged
``scale = max_t energy_scale(t)``, must not exceed ``tolerance``. The scale is the solver's
own (``dem_core.ledger.energy_scale``, the one scale of every closure grainlab reports): the
largest of |W(t)|, D(t), |dE_p(t)| and the initial kinetic and elastic energy, and never below
the round-off of the energies the state holds (1e-12 of them).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ._io import open_dataset
from .terms import contact_split, label, symbol, term_kinds, terms

_SIGN = {"work": +1.0, "state": -1.0, "dissipation": -1.0, "model": -1.0}


@dataclass
class Balance:
    """Closure of one run (or one phase). All energies in J."""

    table: object                  # pandas.DataFrame, one row per term (and per wall)
    summary: dict                  # scalars (see ``balance``)
    series: object                 # xarray.Dataset: residual(t), stored residual(t), relative(t)
    tolerance: float
    passed: bool
    phase: str = "whole run"
    notes: list = field(default_factory=list)

    @property
    def verdict(self) -> str:
        s = self.summary
        word = "closes" if self.passed else "DOES NOT CLOSE"
        return (f"{word}: max |R| = {s['residual_max_abs']:.3e} J is {s['residual_relative']:.2e} of the "
                f"energy exchanged ({s['scale']:.3e} J); tolerance {self.tolerance:.1e}")

    def to_markdown(self) -> str:
        """The closure table and the summary as Markdown."""
        cols = ["term", "symbol", "kind", "start [J]", "end [J]", "change [J]",
                "share of work", "share of dissipation"]
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for _, r in self.table.iterrows():
            lines.append("| " + " | ".join(_fmt(r[c]) for c in cols) + " |")
        s = self.summary
        lines += ["", "| closure | value |", "|---|---|",
                  f"| work of the boundaries W [J] | {_fmt(s['work'])} |",
                  f"| change of the state energy dE [J] | {_fmt(s['state_change'])} |",
                  f"| total dissipation D [J] | {_fmt(s['dissipation'])} |",
                  f"| model terms X (spring residue) [J] | {_fmt(s['model'])} |",
                  f"| residual R = W - dE - D - X at the end [J] | {_fmt(s['residual'])} |",
                  f"| max over time of abs(R) [J] | {_fmt(s['residual_max_abs'])} |",
                  f"| abs(R) / abs(W) at the end | {_fmt(s['residual_relative_work'])} |",
                  f"| abs(R) / D at the end | {_fmt(s['residual_relative_dissipation'])} |",
                  f"| max abs(R) / energy exchanged | {_fmt(s['residual_relative'])} |",
                  f"| stored closure_residual, max abs difference [J] | {_fmt(s['stored_difference'])} |",
                  f"| verdict (tolerance {self.tolerance:g}) | {'pass' if self.passed else 'FAIL'} |"]
        if self.notes:
            lines += [""] + [f"- {n}" for n in self.notes]
        return "\n".join(lines)

    def __str__(self):
        return f"energy balance ({self.phase}): {self.verdict}"


def _fmt(v):
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return f"{float(v):.4e}"


def _ratio(a, b):
    return abs(a) / abs(b) if b != 0 else float("nan")


def balance(ds, phase=None, tolerance: float = 1e-3) -> Balance:
    """The closure table of a run, recomputed from its terms.

    Parameters
    ----------
    ds : xarray.Dataset or path
    phase : None for the whole run, or a phase name / index: the balance from the start of
        that phase to the end of the run (the paper counts dissipation from the start of shear).
    tolerance : largest acceptable max_t |R(t)| / scale (dimensionless).

    Returns
    -------
    Balance with ``table`` (per term: start, end, change, share of the work and of the
    dissipation; per wall the work it did; each contact term's sphere-sphere, sphere-wall and
    per-wall parts, from ``contact_split``), ``summary`` (``work``, ``state_change``,
    ``dissipation``, ``residual`` at the end, ``residual_max_abs``, ``residual_relative_work``
    = |R|/|W|, ``residual_relative_dissipation`` = |R|/D, ``residual_relative`` =
    max|R|/scale, ``scale``, ``stored_difference`` = max |R - stored R|, ``stored_consistent``,
    ``decreasing_dissipation`` = {term: largest drop} for cumulative terms that ever decrease),
    ``series`` and ``passed``.
    """
    import pandas as pd
    import xarray as xr

    if not (tolerance > 0 and math.isfinite(tolerance)):
        raise ValueError(f"tolerance must be a positive number, got {tolerance!r}")
    ds = open_dataset(ds)
    tr = terms(ds, phase, baseline=True)
    kinds = term_kinds(ds)
    n = tr.sizes["time"]
    if n == 0:
        raise ValueError("the dataset has no time samples")
    # the independent recomputation: signed sum of every term's change
    residual = np.zeros(n)
    for term, kind in kinds.items():
        residual += _SIGN[kind] * np.asarray(tr[term].values, dtype=float)
    work = np.asarray(tr["work"].values)
    diss = np.asarray(tr["dissipation"].values)
    dstate = np.asarray(tr["state_change"].values)
    W, D, dE, R = float(work[-1]), float(diss[-1]), float(dstate[-1]), float(residual[-1])
    # the energy exchanged, measured as the solver measures it (dem_core.ledger.energy_scale:
    # work, dissipation, the initial kinetic and elastic energy, the potential energy gravity
    # released; never below the round-off of the energies the state holds, so that a run at
    # rest, with a residual of 1e-17 J, is no failure), at its largest over the samples
    from dem_core.ledger import TERMS, energy_scale

    initial = {t: float(tr[t].attrs["initial_value"]) for t in kinds}
    values = {t: initial[t] + np.asarray(tr[t].values, dtype=float) for t in kinds}
    for t in TERMS:              # a term the dataset does not hold is zero throughout
        initial.setdefault(t, 0.0)
        values.setdefault(t, np.zeros(n))
    scale = float(np.max(energy_scale(values, initial)))
    pot = [t for t, k in kinds.items() if k == "state" and t.startswith("potential")]
    d_pot = max((float(np.max(np.abs(np.asarray(tr[t].values, dtype=float)))) for t in pot), default=0.0)
    exchanged = float(max(np.max(np.abs(work)), np.max(diss), d_pot, 0.0))
    e0 = sum(abs(initial[t]) for t, k in kinds.items() if k == "state" and not t.startswith("potential"))
    notes = []
    if exchanged == 0.0:
        notes.append("no work and no dissipation: the residual is measured against the initial "
                     "non-potential state energy" if e0 >= scale else
                     "no energy was exchanged: the residual is measured against the round-off of the "
                     "energies the state holds (1e-12 of them)")
    rmax = float(np.max(np.abs(residual)))
    rel = rmax / scale if scale > 0 else (0.0 if rmax == 0 else float("inf"))
    if W == 0:
        notes.append("the boundaries did no work (fixed walls): abs(R)/abs(W) is undefined")
    # the stored residual, rebased to the same start
    stored_diff = float("nan")
    stored = np.full(n, np.nan)
    if "closure_residual" in ds:
        k0 = int(tr.attrs["start_index"])
        st = np.asarray(ds["closure_residual"].values[k0:], dtype=float)
        stored = st - st[0]
        stored_diff = float(np.max(np.abs(stored - residual)))
    else:
        notes.append("the dataset has no closure_residual to compare with")
    consistent = bool(stored_diff <= 1e-9 * max(scale, 1e-300) + 1e-18) if np.isfinite(stored_diff) else None
    if consistent is False:
        notes.append(f"the stored closure_residual differs from the recomputed one by {stored_diff:.3e} J")

    decreasing = {}
    for term, kind in kinds.items():
        if kind == "dissipation":
            v = np.asarray(tr[term].values, dtype=float)
            drop = float(-np.min(np.diff(v))) if v.size > 1 else 0.0
            if drop > 1e-12 * max(scale, 1e-300):
                decreasing[term] = drop
                notes.append(f"the cumulative term {term} decreases between samples "
                             f"({int((np.diff(v) < 0).sum())} times, at most by {drop:.3e} J): "
                             "a dissipation should only grow")

    rows = []
    for term, kind in kinds.items():
        v = np.asarray(tr[term].values, dtype=float)
        start = float(tr[term].attrs["initial_value"])
        change = float(v[-1])
        rows.append({"term": label(term), "name": term, "symbol": symbol(term), "kind": kind,
                     "start [J]": start, "end [J]": start + change, "change [J]": change,
                     "share of work": change / W if W != 0 else float("nan"),
                     "share of dissipation": change / D if (kind == "dissipation" and D != 0) else float("nan")})
    if "work_boundary_wall" in tr:
        ww = np.asarray(tr["work_boundary_wall"].values, dtype=float)
        raw = np.asarray(ds["wall_work"].values[int(tr.attrs["start_index"])], dtype=float)
        for k, name in enumerate(tr["wall"].values):
            rows.append({"term": f"work of wall {name}", "name": f"wall:{name}", "symbol": f"W_b[{name}]",
                         "kind": "work (wall, part of W_b)", "start [J]": float(raw[k]),
                         "end [J]": float(raw[k] + ww[-1, k]), "change [J]": float(ww[-1, k]),
                         "share of work": float(ww[-1, k]) / W if W != 0 else float("nan"),
                         "share of dissipation": float("nan")})
    split = contact_split(ds, phase)
    for term in ([] if split is None else split.attrs["terms"].split(", ")):
        total = float(tr[term].values[-1])
        if total == 0.0:
            continue
        kind = kinds[term]
        parts = [("sphere-sphere", "spheres", float(split[f"{term}_spheres"].values[-1])),
                 ("sphere-wall, all walls", "walls", float(split[f"{term}_walls"].values[-1]))]
        per_wall = np.asarray(split[f"{term}_wall"].values[-1], dtype=float)
        parts += [(f"wall {name}", f"wall:{name}", float(v)) for name, v in zip(split["wall"].values, per_wall)
                  if v != 0.0]
        for text, key, change in parts:
            rows.append({"term": f"{label(term)}: {text}", "name": f"{term}:{key}",
                         "symbol": f"{symbol(term)}[{key}]", "kind": f"{kind} (part of {symbol(term)})",
                         "start [J]": float("nan"), "end [J]": float("nan"), "change [J]": change,
                         "share of work": change / W if W != 0 else float("nan"),
                         "share of dissipation": change / D if (kind == "dissipation" and D != 0) else float("nan")})
    table = pd.DataFrame(rows)
    denom = np.maximum(np.maximum(np.abs(work), diss), scale if scale > 0 else 1e-300)
    series = xr.Dataset(
        {"residual": ("time", residual, {"units": "J", "long_name": "recomputed closure residual"}),
         "stored_residual": ("time", stored, {"units": "J", "long_name": "stored closure_residual (rebased)"}),
         "residual_relative": ("time", np.abs(residual) / denom,
                               {"units": "1", "long_name": "abs(R) / max(abs(W), D, scale floor)"}),
         "work": tr["work"], "dissipation": tr["dissipation"], "state_change": tr["state_change"]},
        coords={"time": tr["time"]})
    summary = {"work": W, "state_change": dE, "dissipation": D, "model": float(tr["model"].values[-1]),
               "residual": R,
               "residual_max_abs": rmax, "residual_relative_work": _ratio(R, W),
               "residual_relative_dissipation": _ratio(R, D), "residual_relative": rel, "scale": scale,
               "stored_difference": stored_diff, "stored_consistent": consistent,
               "decreasing_dissipation": decreasing,
               "time_start": float(tr["time"].values[0]), "time_end": float(tr["time"].values[-1])}
    return Balance(table=table, summary=summary, series=series, tolerance=float(tolerance),
                   passed=bool(rel <= tolerance), phase=tr.attrs["phase"], notes=notes)
