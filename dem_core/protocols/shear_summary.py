"""The numbers a finished shear run is judged by, and the warnings when they cannot be trusted.

``analyse(dataset)`` reads the shear phase of a run: the peak stress ratio tau/sigma_n with the
shear and vertical strain at the peak, the residual ratio (mean over the last fifth of the
displacement), the servo's accuracy on sigma_n, the Formula 5 balance F_st = F_sb, and the
work-energy closure of the shear phase against the boundary work. ``accuracy_warnings`` turns
them into plain-language warnings.
"""
from __future__ import annotations

import math

import numpy as np

from ..ledger import DISSIPATION, TERMS, W_B, closure, variable
from ..output import attr_list, open_run


def analyse(path_or_ds, residual_fraction=0.2):
    """Peak/residual stress ratio, dilation at peak, servo accuracy and closure of the shear phase."""

    ds = open_run(path_or_ds)
    names = attr_list(ds, "phase_names")
    shear = ds["phase"].values == names.index("shear")
    if not shear.any():
        return {}
    s = ds.isel(time=np.flatnonzero(shear))
    ratio = s["stress_ratio"].values
    gamma = s["shear_strain"].values
    ev = s["vertical_strain"].values
    k = int(np.nanargmax(ratio))
    u = s["shear_displacement"].values
    tail = u >= (1 - residual_fraction) * np.nanmax(u)
    sigma = s["normal_stress"].values
    target = float(ds.attrs["normal_stress_target"])
    f_st, f_sb = s["shear_force_upper"].values, s["shear_force_lower"].values
    peak_force = np.nanmax(np.abs(f_sb))
    # Formula 5 balance in quasi-static shearing: the start-up (the frame accelerating from
    # rest, the first 2 % of the displacement) is a real momentum change, F_st - F_sb = dPx/dt
    steady = u >= 0.02 * np.nanmax(u)
    # closure over the shear phase (relative to the work done on the particles by the walls)
    t0 = np.flatnonzero(shear)[0]
    first = ds.isel(time=max(t0 - 1, 0))
    last = ds.isel(time=np.flatnonzero(shear)[-1])
    before = {t: float(first[variable(t)]) for t in TERMS}
    after = {t: float(last[variable(t)]) for t in TERMS}
    residual, _rel = closure(after, before)
    work = after[W_B] - before[W_B]
    d_diss = sum(after[t] - before[t] for t in DISSIPATION)
    return {
        "peak_stress_ratio": float(ratio[k]), "shear_strain_at_peak": float(gamma[k]),
        "vertical_strain_at_peak": float(ev[k]), "displacement_at_peak": float(u[k]),
        "residual_stress_ratio": float(np.nanmean(ratio[tail])),
        "final_vertical_strain": float(ev[-1]),
        "servo_max_deviation": float(np.nanmax(np.abs(sigma - target)) / target),
        "formula5_max_mismatch": (float(np.nanmax(np.abs(f_st - f_sb)[steady])) / peak_force
                                  if peak_force > 0 and steady.any() else math.nan),
        # the same at 95 % of the samples: single rearrangements (a real momentum change of a
        # small box, F_st - F_sb = dPx/dt) set the maxima; these say whether it shears
        # quasi-statically the rest of the time
        "servo_p95_deviation": float(np.nanpercentile(np.abs(sigma - target), 95) / target),
        "formula5_p95_mismatch": (float(np.nanpercentile(np.abs(f_st - f_sb)[steady], 95)) / peak_force
                                  if peak_force > 0 and steady.any() else math.nan),
        "formula5_startup_mismatch": float(np.nanmax(np.abs(f_st - f_sb)) / peak_force) if peak_force > 0 else math.nan,
        "shear_work": work, "shear_dissipation": d_diss,
        "shear_closure_residual": residual,
        "shear_closure_relative_to_work": abs(residual) / abs(work) if work else math.nan,
        "shear_closure_relative_to_dissipation": abs(residual) / d_diss if d_diss else math.nan,
        "max_inertial_number": float(np.nanmax(s["inertial_number"].values)),
    }


def accuracy_warnings(summary, sim, closure=1e-2, servo=0.02, balance=0.02, inertial=1e-3, events=5.0):
    """Plain-language warnings when a finished run's numbers cannot be trusted.

    The servo and the Formula 5 balance are judged at 95 % of the shear samples against
    ``servo`` and ``balance``, and at every sample against ``events`` times those: a single
    rearrangement of a small sample is a real, brief momentum change, not a dynamic test."""
    out = []
    c = summary.get("shear_closure_relative_to_work", 0.0)
    if c == c and c > closure:
        out.append(f"the shear-phase closure residual is {c:.2e} of the boundary work (> {closure:.0e}): "
                   f"the time step {sim.dt:.3e} s (C = {sim.courant_in_rule:.3g}) is too coarse for this load; "
                   "reduce simulation.courant")
    d95, d = summary.get("servo_p95_deviation", 0.0), summary.get("servo_max_deviation", 0.0)
    if (d95 == d95 and d95 > servo) or (d == d and d > events * servo):
        out.append(f"the cap held sigma_n within {d95:.1%} at 95 % of the samples and {d:.1%} at worst "
                   f"(> {servo:.0%} / {events * servo:.0%}): the sample response is too dynamic for the servo; "
                   "reduce the shear speed or the Courant number")
    f95, f = summary.get("formula5_p95_mismatch", 0.0), summary.get("formula5_max_mismatch", 0.0)
    if (f95 == f95 and f95 > balance) or (f == f and f > events * balance):
        out.append(f"F_st and F_sb differ by {f95:.1%} of the peak shear force at 95 % of the samples and by "
                   f"{f:.1%} at worst (> {balance:.0%} / {events * balance:.0%}): the test is not "
                   "quasi-static; reduce the shear speed or the Courant number")
    i = summary.get("max_inertial_number", 0.0)
    if i == i and i > 1.2 * inertial:
        out.append(f"the inertial number reached {i:.2e} (> {inertial:.0e}): not quasi-static")
    return out
