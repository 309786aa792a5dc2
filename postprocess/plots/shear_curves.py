"""Figures of the shear test (paper Fig. 3, 5, 6 and 12): the shear response of one or several
runs, simulation against measurement, every wall force, the ten Formula-5 terms, and the shear
forces F_st, F_sb with the normal force."""
from __future__ import annotations

import numpy as np

from energy._io import open_dataset, wall_names

from .. import forces as _forces
from .. import shear as _shear
from .style import _abscissa, _as_list, _figure, _legend, _plain, distinct_colors, run_label, si_scale


def shear_response_figure(runs, labels=None):
    """Shear stress and vertical strain against shear strain (paper Fig. 3 / 12); one curve per run."""
    dss = _as_list(runs)
    labels = labels or [run_label(d, k) for k, d in enumerate(dss)]
    resp = [_shear.shear_response(d) for d in dss]
    fig, ax = _figure(1, 2, 11, 4.3)
    fs, fl = si_scale(np.concatenate([r.curve["tau"].values for r in resp]), "Pa")
    for r, lab in zip(resp, labels):
        g = r.curve["gamma"].values * 100
        ax[0, 0].plot(g, r.curve["tau"].values * fs, label=lab)
        v = r.values
        ax[0, 0].plot([v["gamma_at_peak"] * 100], [v["tau_peak"] * fs], "o", ms=4, color=ax[0, 0].lines[-1].get_color())
        if "epsilon_v" in r.curve:
            ax[0, 1].plot(g, r.curve["epsilon_v"].values * 100, label=lab)
    ax[0, 0].set(xlabel="shear strain γ [%]", ylabel=f"shear stress τ [{fl}]", title="shear stress (dot: peak)")
    ax[0, 1].set(xlabel="shear strain γ [%]", ylabel="vertical strain ε_v [%] (dilation > 0)", title="vertical strain")
    ax[0, 1].axhline(0.0, color="0.6", lw=0.6)
    for a in ax[0]:
        _plain(a)
        _legend(a, len(dss))
    return fig


def compare_figure(runs, measured, labels=None):
    """Simulated runs against measured curves (paper Fig. 3): tau/sigma_n and the vertical
    strain against the shear strain, lines for the runs, markers for each measurement
    (``postprocess.compare.read_measured``)."""
    dss = _as_list(runs)
    labels = labels or [run_label(d, k) for k, d in enumerate(dss)]
    fig, ax = _figure(1, 2, 11, 4.3)
    n = 0
    for d, lab in zip(dss, labels):
        r = _shear.shear_response(d)
        g = r.curve["gamma"].values * 100
        ax[0, 0].plot(g, r.curve["stress_ratio"].values, lw=1.4, label=f"{lab} (simulation)")
        if "epsilon_v" in r.curve:
            ax[0, 1].plot(g, r.curve["epsilon_v"].values * 100, lw=1.4, label=f"{lab} (simulation)")
        n += 1
    for m, marker in zip(measured, "osD^v<>ph*"):
        ax[0, 0].plot(m.gamma_percent, m.stress_ratio, marker, ms=4, ls="none", mfc="none",
                      color="k", label=f"{m.label} (measured)")
        if m.vertical_strain_percent is not None:
            ax[0, 1].plot(m.gamma_percent, m.vertical_strain_percent, marker, ms=4, ls="none", mfc="none",
                          color="k", label=f"{m.label} (measured)")
        n += 1
    ax[0, 0].set(xlabel="shear strain γ [%]", ylabel="stress ratio τ/σ_n [1]", title="stress ratio")
    ax[0, 1].set(xlabel="shear strain γ [%]", ylabel="vertical strain ε_v [%] (dilation > 0)",
                 title="vertical strain")
    ax[0, 1].axhline(0.0, color="0.6", lw=0.6)
    for a in ax[0]:
        _plain(a)
        _legend(a, n)
    fig.suptitle("simulation against measurement (paper Fig. 3)")
    return fig


def wall_forces_figure(ds, against="auto"):
    """Every wall's force on the particles, one panel per component, one curve per wall (Fig. 5)."""
    ds = open_dataset(ds)
    wf = _forces.wall_forces(ds)
    x, xl = _abscissa(ds, prefer_displacement=(against != "time"))
    keep = np.isfinite(x)
    f = wf["total"].values
    fs, fl = si_scale(f[keep], "N")
    names = wall_names(ds)
    fig, ax = _figure(1, 3, 13, 4.6, sharex=True)
    colors = distinct_colors(len(names))
    for c, comp in enumerate("xyz"):
        a = ax[0, c]
        for w, name in enumerate(names):
            a.plot(x[keep], f[keep, w, c] * fs, lw=1, color=colors[w], label=name)
        a.set(xlabel=xl, ylabel=f"F_{comp} of the wall on the particles [{fl}]", title=f"{comp} component")
        _plain(a)
    fig.legend(*ax[0, 0].get_legend_handles_labels(), loc="outside right upper", fontsize="small", title="wall")
    return fig


def formula5_figure(ds):
    """The ten Formula-5 terms of the upper and lower halves against the shear displacement (Fig. 5).

    Each curve is the term as it enters its half's sum, sign included (a curve labelled
    "-F_ntr" is -F_ntr), so the curves of a half add up to its total (F_st, F_sb)."""
    ds = open_dataset(ds)
    f5 = _shear.formula5_terms(ds)
    idx = _shear.shear_samples(ds)
    x = np.asarray(ds["shear_displacement"].values, dtype=float)[idx] * 1e3
    fig, ax = _figure(1, 2, 11, 4.5)
    allv = [f5[k].values[idx] for k in f5.data_vars]
    fs, fl = si_scale(np.concatenate(allv) if allv else [0.0], "N")
    for a, table, total, title in ((ax[0, 0], _shear.FORMULA5_UPPER, "F_st", "upper half"),
                                   (ax[0, 1], _shear.FORMULA5_LOWER, "F_sb", "lower half")):
        n = 0
        for term, entry in table.items():
            walls, sign = _shear.formula5_entry(entry)
            if term in f5:
                a.plot(x, sign * f5[term].values[idx] * fs, lw=1,
                       label=f"{'+' if sign > 0 else '-'}{term} ({walls[0]})")
                n += 1
        if total in f5:
            a.plot(x, f5[total].values[idx] * fs, "k", lw=1.6, label=total)
            n += 1
        a.set(xlabel="shear displacement u [mm]", ylabel=f"force [{fl}]", title=f"Formula 5, {title}")
        _plain(a)
        _legend(a, n, ncol=2)
    return fig


def shear_forces_figure(ds):
    """F_st, F_sb and the normal force against the shear displacement (Fig. 6); below, the
    Formula-5 equilibrium F_st - F_sb against the x-momentum rate."""
    ds = open_dataset(ds)
    r = _shear.shear_response(ds)
    c = r.curve
    x = c["u"].values * 1e3
    fig, ax = _figure(2, 1, 8, 7.0, height_ratios=[2, 1])
    keys = [k for k in ("F_st", "F_sb", "normal_force") if k in c]
    fs, fl = si_scale(np.concatenate([c[k].values for k in keys]), "N")
    lab = {"F_st": "F_st (upper half)", "F_sb": "F_sb (lower half)", "normal_force": "normal force on the cap"}
    color = {"F_st": "tab:blue", "F_sb": "tab:orange", "normal_force": "tab:green"}
    for k in keys:
        ax[0, 0].plot(x, c[k].values * fs, color=color[k], label=lab[k])
    # the paper's Fig. 6 point: how much of the force that drives the upper half, and of the
    # force that holds the lower half, is friction on the box walls
    parts = _forces.formula5_from_walls(ds, part="tangential")
    n = len(keys)
    if parts is not None:
        idx = _shear.shear_samples(ds)
        for k in ("F_st", "F_sb"):
            ax[0, 0].plot(x, parts[k][idx] * fs, ":", lw=1.4, color=color[k],
                          label=f"wall-friction part of {k}")
            n += 1
    ax[0, 0].set(xlabel="shear displacement u [mm]", ylabel=f"force [{fl}]",
                 title="shear forces (Formula 5), their wall-friction parts and the normal force")
    _legend(ax[0, 0], n)
    if "F_st" in c and "F_sb" in c:
        d = c["F_st"].values - c["F_sb"].values
        series = [d] + ([c["momentum_rate_x"].values] if "momentum_rate_x" in c else [])
        gs, gl = si_scale(np.concatenate(series), "N")
        ax[1, 0].plot(x, d * gs, label="F_st - F_sb")
        if "momentum_rate_x" in c:
            ax[1, 0].plot(x, c["momentum_rate_x"].values * gs, "--", label="dp_x/dt")
        ax[1, 0].set(ylabel=f"force [{gl}]")
        _legend(ax[1, 0], 2)
    ax[1, 0].set(xlabel="shear displacement u [mm]")
    for a in ax[:, 0]:
        _plain(a)
    return fig
