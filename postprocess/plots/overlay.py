"""Several runs in one figure: one quantity (a shear curve, an energy term or aggregate, the
relative closure residual), one curve per run."""
from __future__ import annotations

import numpy as np

import energy

from .. import shear as _shear
from .energy_plots import _energy_x
from .style import _as_list, _figure, _legend, _plain, positive_log_limits, run_label, si_scale


_OVERLAY_UNITS = {"tau": ("shear stress τ", "Pa"), "epsilon_v": ("vertical strain ε_v", "%"),
                  "stress_ratio": ("stress ratio τ/σ_n", "1"), "sigma_n": ("normal stress σ_n", "Pa"),
                  "F_st": ("F_st", "N"), "F_sb": ("F_sb", "N"), "dilation_angle": ("dilation angle", "deg"),
                  "normal_force": ("normal force", "N")}


def overlay_figure(runs, quantity, labels=None, phase=None):
    """One quantity of several runs in one axes, one curve per run.

    ``quantity``: a shear-curve key (tau, epsilon_v, stress_ratio, sigma_n, F_st, F_sb,
    dilation_angle, normal_force; against gamma), an energy term name, ``work``,
    ``dissipation``, ``state_change`` or ``residual`` (against time, or the shear displacement
    for shear runs), or ``closure_residual_relative``.
    """
    dss = _as_list(runs)
    labels = labels or [run_label(d, k) for k, d in enumerate(dss)]
    fig, ax = _figure(1, 1, 7.5, 4.5)
    a = ax[0, 0]
    if quantity in _OVERLAY_UNITS:
        name, unit = _OVERLAY_UNITS[quantity]
        curves = [_shear.shear_response(d).curve for d in dss]
        if unit == "%":
            f, lab = 100.0, "%"
        elif unit in ("1", "deg"):
            f, lab = 1.0, unit
        else:
            f, lab = si_scale(np.concatenate([c[quantity].values for c in curves if quantity in c]), unit)
        for c, l in zip(curves, labels):
            if quantity in c:
                a.plot(c["gamma"].values * 100, c[quantity].values * f, label=l)
        a.set(xlabel="shear strain γ [%]", ylabel=f"{name} [{lab}]")
    elif quantity == "closure_residual_relative":
        allv = []
        for d, l in zip(dss, labels):
            b = energy.balance(d, phase)
            r = np.abs(np.asarray(b.series["residual_relative"].values, dtype=float))
            # a zero residual (the first sample) has no place on a log axis: left out
            a.semilogy(b.series["time"].values, np.where(r > 0, r, np.nan), label=l)
            allv.append(r)
        lim = positive_log_limits(np.concatenate(allv) if allv else [])
        if lim:
            a.set_ylim(*lim)
        a.set(xlabel="time [s]", ylabel="abs(R) / energy exchanged [1]")
    else:
        trs = [energy.terms(d, phase) for d in dss]
        if any(quantity not in t for t in trs):
            missing = [l for t, l in zip(trs, labels) if quantity not in t]
            raise ValueError(f"quantity {quantity!r} is not in run(s) {missing}")
        s, lab = si_scale(np.concatenate([t[quantity].values for t in trs]), "J")
        xls = set()
        for d, t, l in zip(dss, trs, labels):
            x, xl = _energy_x(d, t)
            xls.add(xl)
            a.plot(x, t[quantity].values * s, label=l)
        a.set(xlabel=" / ".join(sorted(xls)), ylabel=f"{quantity.replace('_', ' ')} since the start [{lab}]")
    a.set_title(f"{quantity}: {len(dss)} runs")
    _plain(a)
    _legend(a, len(dss))
    return fig
