"""Figures of a run (matplotlib through ``Figure`` objects; no pyplot state).

Every builder returns a ``matplotlib.figure.Figure`` with constrained layout; every axis is
labelled with its units; values are shown with an SI prefix chosen from the data (mJ, uJ, kPa...)
so no axis needs an offset text. The figures follow the paper (Roubtsova & Chekired):

=====================================  ===========================================
builder                                paper
=====================================  ===========================================
``shear_response_figure``              Fig. 3 and 12: tau and epsilon_v against gamma
``wall_forces_figure``                 Fig. 5: every wall force against time / displacement
``formula5_figure``                    Fig. 5: the ten Formula-5 terms
``shear_forces_figure``                Fig. 6: F_st, F_sb and the normal force
``work_energy_balance_figure``         Fig. 7: work against energy change + dissipation
``energy_terms_figure``                Fig. 8 and 13: each term (log overview + own panels)
``energy_maps_figure``                 Fig. 9 and 14: energies among the particles (x-z)
``energy_distribution_figure``         distribution of the per-particle energies
``force_network_figure``               Fig. 10 and 16: force network at chosen displacements
``fabric_figure``                      contact-normal rose
``external_work_figure``               Fig. 15: work of the external forces
``overlay_figure``                     several runs: one quantity, one curve per run
=====================================  ===========================================

``text_overlaps(fig)`` lists overlapping texts (labels, titles, tick labels, legends); the tests
require it to be empty for every figure.
"""
from __future__ import annotations

import math
import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.colors import LogNorm
from matplotlib.figure import Figure

from dem_core.ledger import D_F
import energy
from energy._io import frame_index, is_shear, open_dataset, wall_names

from . import forces as _forces
from . import shear as _shear

_PREFIXES = [(1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "µ"), (1e-3, "m"), (1.0, ""), (1e3, "k"),
             (1e6, "M"), (1e9, "G")]
_DPI = 110


# ------------------------------------------------------------------ helpers
def _figure(nrows=1, ncols=1, width=7.0, height=4.5, **kw):
    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, ncols, squeeze=False, **kw)
    return fig, axes


def si_scale(values, unit):
    """(factor, label): multiply the values by factor and label the axis with the prefixed unit."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    m = float(np.max(np.abs(v))) if v.size else 0.0
    if m == 0.0:
        return 1.0, unit
    scale, prefix = _PREFIXES[0]
    for s, p in _PREFIXES:
        if m >= s:
            scale, prefix = s, p
    return 1.0 / scale, f"{prefix}{unit}"


def _plain(ax):
    for axis in (ax.xaxis, ax.yaxis):
        fmt = axis.get_major_formatter()
        if hasattr(fmt, "set_useOffset"):
            fmt.set_useOffset(False)
        if hasattr(fmt, "set_scientific"):
            fmt.set_scientific(False)


def save(fig, path, dpi=_DPI):
    """Write a figure (PNG by the extension) and return the path."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    return path


def run_label(ds, k=None):
    """A short label for a run: its file name, else its title."""
    src = ds.encoding.get("source") if hasattr(ds, "encoding") else None
    if src:
        return os.path.splitext(os.path.basename(src))[0]
    title = ds.attrs.get("title", "")
    return title if title else f"run {k if k is not None else ''}".strip()


def _abscissa(ds, sl_index=None, prefer_displacement=True):
    """(values, label) of the x axis: the shear displacement [mm] in a shear dataset, else time [s]."""
    t = np.asarray(ds["time"].values, dtype=float)
    if prefer_displacement and is_shear(ds):
        u = np.asarray(ds["shear_displacement"].values, dtype=float)
        x, lab = u * 1e3, "shear displacement u [mm]"
    else:
        x, lab = t, "time [s]"
    return (x if sl_index is None else x[sl_index]), lab


def distinct_colors(n):
    """n colours that are all different: the 10-colour cycle up to 10 curves, tab20 up to 20,
    then evenly spaced hues (a 10-colour cycle gives curves 1 and 11 the same colour)."""
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](k) for k in range(n)]
    if n <= 20:
        return [colormaps["tab20"](k) for k in range(n)]
    return [colormaps["hsv"](k / n) for k in range(n)]


def positive_log_limits(values, pad=2.0):
    """(low, high) for a log axis from the finite positive values only (None when there are
    none): a zero or a floor such as 1e-300 must not stretch the axis over 300 decades."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v) & (v > 0)]
    if not v.size:
        return None
    lo, hi = float(v.min()), float(v.max())
    return lo / pad, hi * pad if hi > lo else lo * 10.0


def _since(tr):
    """'over the whole run' or 'since the start of <phase>' for a ``energy.terms`` result."""
    phase = tr.attrs.get("phase", "whole run")
    return "over the whole run" if phase == "whole run" else f"since the start of {phase}"


def _legend(ax, n_items, **kw):
    if n_items:
        ax.legend(fontsize="small", **kw)


def text_overlaps(fig, tol=0.5):
    """Pairs of visible texts (titles, axis labels, tick labels, offset texts, legends,
    colorbar labels, suptitle) whose bounding boxes overlap by more than ``tol`` pixels."""
    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    items = []

    def add(artist, name):
        if artist is None or not artist.get_visible():
            return
        if hasattr(artist, "get_text") and not artist.get_text().strip():
            return
        bb = artist.get_window_extent(renderer)
        if bb.width > 0 and bb.height > 0:
            items.append((name, bb))

    for n, ax in enumerate(fig.axes):
        add(ax.title, f"ax{n}.title")
        add(ax._left_title, f"ax{n}.left_title")
        add(ax._right_title, f"ax{n}.right_title")
        add(ax.xaxis.label, f"ax{n}.xlabel")
        add(ax.yaxis.label, f"ax{n}.ylabel")
        add(ax.xaxis.offsetText, f"ax{n}.xoffset")
        add(ax.yaxis.offsetText, f"ax{n}.yoffset")
        if ax.name != "polar":
            for axis, lim in ((ax.xaxis, ax.get_xlim()), (ax.yaxis, ax.get_ylim())):
                lo, hi = min(lim), max(lim)
                span = hi - lo
                for tick in axis.get_major_ticks():
                    loc = tick.get_loc()
                    if lo - 1e-9 * span <= loc <= hi + 1e-9 * span:
                        add(tick.label1, f"ax{n}.tick{loc:.6g}")
                        add(tick.label2, f"ax{n}.tick2_{loc:.6g}")
        for k, txt in enumerate(ax.texts):
            add(txt, f"ax{n}.text{k}")
        leg = ax.get_legend()
        if leg is not None and leg.get_visible():
            items.append((f"ax{n}.legend", leg.get_window_extent(renderer)))
    for k, leg in enumerate(fig.legends):
        items.append((f"fig.legend{k}", leg.get_window_extent(renderer)))
    if fig._suptitle is not None:
        add(fig._suptitle, "suptitle")
    bad = []
    for a in range(len(items)):
        na, ba = items[a]
        for b in range(a + 1, len(items)):
            nb, bb = items[b]
            w = min(ba.x1, bb.x1) - max(ba.x0, bb.x0)
            h = min(ba.y1, bb.y1) - max(ba.y0, bb.y0)
            if w > tol and h > tol:
                bad.append((na, nb))
    return bad


def _as_list(runs):
    if isinstance(runs, (list, tuple)):
        return [open_dataset(r) for r in runs]
    return [open_dataset(runs)]


# ------------------------------------------------------------------ shear (Fig. 3, 5, 6, 12)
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


# ------------------------------------------------------------------ energy (Fig. 7, 8, 13, 15)
def _energy_x(ds, tr):
    if "shear_displacement" in tr.coords and np.isfinite(tr["shear_displacement"].values).any():
        return tr["shear_displacement"].values * 1e3, "shear displacement u [mm]"
    return tr["time"].values, "time [s]"


def work_energy_balance_figure(ds, phase=None):
    """Work of the boundaries against energy change + dissipation, with the work of each
    moving wall split into its normal and tangential parts (Fig. 7); below, the residual."""
    ds = open_dataset(ds)
    b = energy.balance(ds, phase)
    tr = energy.terms(ds, phase)
    x, xl = _energy_x(ds, tr)
    W, D, dE = tr["work"].values, tr["dissipation"].values, tr["state_change"].values
    fig, ax = _figure(2, 1, 8.5, 7.5, height_ratios=[2, 1])
    es, el = si_scale(np.concatenate([W, D, dE, dE + D]), "J")
    a = ax[0, 0]
    a.plot(x, W * es, "k", lw=2, label="W: work of the boundaries")
    a.plot(x, (dE + D) * es, "--", color="tab:red", lw=1.5, label="dE_state + D")
    a.plot(x, D * es, color="tab:orange", label="D: total dissipation")
    a.plot(x, dE * es, color="tab:blue", label="dE_state: state energy change")
    n = 4
    if "wall_force_normal" in ds and "wall_velocity" in ds:
        split = energy.boundary_work_split(ds, phase)
        size = np.max(np.abs(split["sampled_total"].values), axis=0) if split.sizes["time"] else np.zeros(0)
        moving = [int(k) for k in np.argsort(-size) if size[k] > 0][:5]
        for k in moving:
            name = str(split["wall"].values[k])
            a.plot(x, split["normal"].values[:, k] * es, ":", lw=1.2, label=f"normal-force work of {name}")
            n += 1
    a.set(xlabel=xl, ylabel=f"energy [{el}]", title=f"work-energy balance ({b.phase})")
    _legend(a, n)
    rs, rl = si_scale(b.series["residual"].values, "J")
    ax[1, 0].plot(x, b.series["residual"].values * rs, color="tab:purple",
                  label=f"R = W - dE - D (max abs(R) / exchanged = {b.summary['residual_relative']:.1e})")
    ax[1, 0].axhline(0.0, color="0.6", lw=0.6)
    ax[1, 0].set(xlabel=xl, ylabel=f"residual [{rl}]")
    _legend(ax[1, 0], 1)
    for a in ax[:, 0]:
        _plain(a)
    return fig


def energy_terms_figure(ds, phase=None):
    """Each ledger term since the start (Fig. 8 / 13): a log-scale overview of abs(change) of all
    terms, then one panel per term on its own linear scale, so the small terms are visible."""
    ds = open_dataset(ds)
    tr = energy.terms(ds, phase)
    x, xl = _energy_x(ds, tr)
    names = energy.term_names(ds)
    n = len(names) + 1
    ncol = 4
    nrow = math.ceil(n / ncol)
    fig, ax = _figure(nrow, ncol, 15, 3.0 * nrow + 0.6)
    flat = ax.ravel()
    over = flat[0]
    plotted = 0
    colors = distinct_colors(len(names))
    allv = []
    for k, t in enumerate(names):
        v = np.abs(tr[t].values)
        if np.any(v > 0):
            over.plot(x, np.where(v > 0, v, np.nan), lw=1, color=colors[k], label=energy.symbol(t))
            allv.append(v)
            plotted += 1
    if plotted:
        over.set_yscale("log")
        over.set_ylim(*positive_log_limits(np.concatenate(allv)))
    over.set(xlabel=xl, ylabel="abs(change) [J]", title="all terms, log scale")
    if plotted:
        over.legend(fontsize="x-small", ncol=2)
    for a, t in zip(flat[1:], names):
        v = tr[t].values
        s, lab = si_scale(v, "J")
        a.plot(x, v * s, lw=1.2, color="tab:blue")
        a.set(xlabel=xl, ylabel=f"change [{lab}]", title=f"{energy.symbol(t)}: {t.replace('dissipated_', '').replace('_', ' ')}")
        a.title.set_fontsize("medium")
        _plain(a)
    for a in flat[n:]:
        a.set_visible(False)
    fig.suptitle(f"energy terms {_since(tr)}")
    return fig


def external_work_figure(ds, phase=None):
    """Work of the external forces (Fig. 15): each wall that works and the total, with the
    normal / tangential split of each wall from the sampled forces."""
    ds = open_dataset(ds)
    tr = energy.terms(ds, phase)
    x, xl = _energy_x(ds, tr)
    fig, ax = _figure(1, 2, 12, 4.6)
    W = tr["work"].values
    ww = tr["work_boundary_wall"].values if "work_boundary_wall" in tr else np.zeros((W.size, 0))
    s, lab = si_scale(np.concatenate([W, ww.ravel()]), "J")
    ax[0, 0].plot(x, W * s, "k", lw=2, label="total W_b")
    n = 1
    wall_colors = distinct_colors(ww.shape[1])
    for k, name in enumerate(tr["wall"].values if "wall" in tr.coords else []):
        if np.any(ww[:, k] != 0):
            ax[0, 0].plot(x, ww[:, k] * s, lw=1, color=wall_colors[k], label=f"wall {name}")
            n += 1
    ax[0, 0].set(xlabel=xl, ylabel=f"work [{lab}]", title="work of the walls (ledger)")
    _legend(ax[0, 0], n)
    a = ax[0, 1]
    m = 0
    if "wall_force_normal" in ds and "wall_velocity" in ds:
        split = energy.boundary_work_split(ds, phase)
        vals = np.concatenate([split["normal"].values.ravel(), split["tangential"].values.ravel()])
        s2, lab2 = si_scale(vals, "J")
        big = float(np.max(np.abs(vals))) if vals.size else 0.0
        for k, name in enumerate(split["wall"].values):
            if np.any(split["sampled_total"].values[:, k] != 0):
                color = wall_colors[k] if k < len(wall_colors) else "k"
                a.plot(x, split["normal"].values[:, k] * s2, lw=1, color=color, label=f"{name}: normal")
                if np.max(np.abs(split["tangential"].values[:, k])) > 0.01 * big:
                    a.plot(x, split["tangential"].values[:, k] * s2, "--", lw=1, color=color,
                           label=f"{name}: tangential")
                m += 1
        a.set(ylabel=f"work [{lab2}]")
    else:
        a.set(ylabel="work [J]")
    a.set(xlabel=xl, title="normal / tangential (dashed, if > 1 %) parts, sampled forces")
    if m == 0:
        a.text(0.5, 0.5, "no wall moved", transform=a.transAxes, ha="center", va="center")
    _legend(a, m)
    for a in ax[0]:
        _plain(a)
    return fig


def contact_split_figure(ds, phase=None, min_share=0.05, max_walls=5):
    """Where friction dissipates: sphere-sphere against sphere-wall contacts (the paper's
    Fig. 6 and 8 argument). Left: the sliding-friction dissipation since the start of ``phase``,
    stacked, sphere-sphere and the (at most ``max_walls``) walls holding at least ``min_share``
    of the walls' part each (the others together); right: the share of the walls in each
    dissipation term at the end (the spring residue, a model term of either sign, is in the
    closure table)."""
    ds = open_dataset(ds)
    split = energy.contact_split(ds, phase)
    if split is None:
        raise ValueError("the dataset does not split its contact terms between spheres and walls "
                         "(written before grainlab kept the per-wall ledger, or with the ledger off)")
    tr = energy.terms(ds, phase)
    x, xl = _energy_x(ds, tr)
    names = split.attrs["terms"].split(", ")
    fig, ax = _figure(1, 2, 12, 4.6, width_ratios=[3, 2])
    a = ax[0, 0]
    term = D_F if D_F in names else names[0]
    per_wall = split[f"{term}_wall"].values
    walls_total = float(abs(split[f"{term}_walls"].values[-1])) if x.size else 0.0
    layers = [("sphere-sphere", split[f"{term}_spheres"].values)]
    order = np.argsort(-np.abs(per_wall[-1])) if per_wall.shape[0] else np.arange(per_wall.shape[1])
    big = [int(k) for k in order[:max_walls] if walls_total > 0 and abs(per_wall[-1, k]) >= min_share * walls_total]
    rest = [k for k in range(per_wall.shape[1]) if k not in big]
    layers += [(f"wall {split['wall'].values[k]}", per_wall[:, k]) for k in big]
    if rest and np.any(per_wall[:, rest] != 0):
        layers.append((f"{len(rest)} other wall{'s' if len(rest) > 1 else ''}", per_wall[:, rest].sum(axis=1)))
    s, lab = si_scale(np.sum([v for _l, v in layers], axis=0), "J")
    colors = ["0.55"] + distinct_colors(len(layers) - 1)
    a.stackplot(x, *[v * s for _l, v in layers], labels=[l for l, _v in layers], colors=colors, alpha=0.85)
    a.set(xlabel=xl, ylabel=f"{energy.symbol(term)} since the start [{lab}]",
          title=f"{term.replace('dissipated_', '').replace('_', ' ')}: between spheres and on each wall")
    _plain(a)
    _legend(a, len(layers), loc="upper left")
    b = ax[0, 1]
    rows = []
    kinds = energy.term_kinds(ds)
    for t in names:
        total = float(tr[t].values[-1]) if x.size else 0.0
        if total > 0.0 and kinds.get(t) == "dissipation":
            rows.append((energy.symbol(t), float(split[f"{t}_walls"].values[-1]) / total))
    if rows:
        y = np.arange(len(rows))
        share = np.array([r[1] for r in rows])
        b.barh(y, 1.0 - share, color="0.55", label="sphere-sphere")
        b.barh(y, share, left=1.0 - share, color="tab:red", label="sphere-wall")
        for k, v in enumerate(share):
            b.text(1.0 - share[k] / 2 if v > 0.12 else 1.0 - v - 0.02, k, f"{v:.0%}",
                   ha="center" if v > 0.12 else "right", va="center", fontsize="small",
                   color="white" if v > 0.12 else "k")
        b.set_yticks(y, [r[0] for r in rows])
        b.set_xlim(min(0.0, float((1.0 - share).min())), max(1.0, float(share.max())))
        _legend(b, 2, loc="lower left")
    else:
        b.text(0.5, 0.5, "no contact term changed", transform=b.transAxes, ha="center", va="center")
    b.set(xlabel="share of the term", title="share of the walls in each dissipation term")
    fig.suptitle(f"dissipation by contact kind, {_since(tr)}")
    return fig


def grain_size_figure(ds):
    """Grain-size distribution (the paper's Fig. 11): percent finer by mass against the
    diameter on a log axis, the target grading a poly-disperse box was generated from, and
    D10, D50, D60 and Cu."""
    from .grading import grain_size

    g = grain_size(ds)
    fig, ax = _figure(1, 1, 7.0, 4.6)
    a = ax[0, 0]
    d = g.diameter * 1e3
    lower = np.concatenate([[0.0], g.percent_finer[:-1]])
    # the curve as a sieve sees it: each sphere adds its mass at its diameter
    xs = np.ravel(np.column_stack([d, d]))
    ys = np.ravel(np.column_stack([lower, g.percent_finer]))
    a.plot(xs, ys, lw=1.6, color="tab:blue", label=f"the sample ({g.n_particle} spheres)")
    if g.target_diameter is not None:
        a.plot(g.target_diameter * 1e3, g.target_percent, "o--", color="k", ms=4, lw=1,
               label="target grading of the scene")
    for key, ls in (("D10", ":"), ("D50", "--"), ("D60", "-.")):
        v = g.characteristic[key] * 1e3
        a.axvline(v, color="0.5", ls=ls, lw=0.9, label=f"{key} = {v:.3g} mm")
    if d[-1] > d[0]:
        a.set_xscale("log")
        a.set_xlim(d[0] / 1.1, d[-1] * 1.1)
    else:
        a.set_xlim(d[0] * 0.8, d[0] * 1.2)
    a.set_ylim(0, 100)
    a.set(xlabel="diameter d [mm]", ylabel="percent finer by mass [%]",
          title=f"grain-size distribution: Cu = D60/D10 = {g.uniformity:.3g}")
    _legend(a, 5, loc="upper left")
    return fig


# ------------------------------------------------------------------ maps (Fig. 9, 14)
def energy_maps_figure(emaps, fields=None, max_columns=3):
    """Per-particle energies binned in the x-z plane (Fig. 9 / 14), with the shear band (dashed)
    on the dissipation panels and the dissipation profile along z.

    Kinetic and elastic energy span decades from particle to particle and are drawn on a log
    colour scale; the dissipation fields on a linear one from zero, where the shear band stands
    out (a log scale makes a band that holds half the dissipation in a third of the height look
    uniform). Fields that are zero everywhere get no panel; the title names them."""
    from matplotlib.colors import Normalize

    fields = fields or emaps.fields
    g = emaps.grid
    shown = [f for f in fields if np.any(np.asarray(g[f].values, dtype=float) > 0)]
    empty = [f for f in fields if f not in shown]
    n = len(shown) + (1 if emaps.band is not None else 0)
    ncol = max(1, min(max_columns, n))
    nrow = max(1, math.ceil(n / ncol))
    xe, ze = np.asarray(g.attrs["x_edges"]) * 1e3, np.asarray(g.attrs["z_edges"]) * 1e3
    aspect = (ze[-1] - ze[0]) / max(xe[-1] - xe[0], 1e-12)
    w_ax = 3.0 if aspect <= 1 else 3.0 / aspect     # the panel's data box [in], equal aspect
    h_ax = w_ax * aspect
    fig, ax = _figure(nrow, ncol, (w_ax + 1.5) * ncol, (h_ax + 1.0) * nrow + 0.6)
    flat = ax.ravel()
    for a, f in zip(flat, shown):
        v = np.asarray(g[f].values, dtype=float)
        pos = v[v > 0]
        dissipation = f.startswith("dissipated")
        if dissipation:
            s, lab = si_scale(pos, "J")
            norm, cmap, data = Normalize(vmin=0.0, vmax=float(pos.max()) * s), "inferno", v * s
            if "count" in g:        # bins that hold no particle are no data, not zero
                data = np.where(np.asarray(g["count"].values) > 0, data, np.nan)
        else:
            lab = "J"
            norm = LogNorm(vmin=max(pos.min(), pos.max() * 1e-4), vmax=pos.max())
            cmap, data = "viridis", np.where(v > 0, v, np.nan)
        im = a.pcolormesh(xe, ze, data, norm=norm, cmap=cmap)
        cb = fig.colorbar(im, ax=a, shrink=0.9)
        cb.set_label(f"per bin [{lab}]" + ("" if dissipation else ", log"))
        a.set_xlim(xe[0], xe[-1])
        a.set_ylim(ze[0], ze[-1])
        if emaps.band is not None and dissipation:
            for zz in (emaps.band.z_low, emaps.band.z_high):
                a.axhline(zz * 1e3, color="c", ls="--", lw=1)
        a.set(xlabel="x [mm]", ylabel="z [mm]", title=f.replace("dissipated_", "D: ").replace("_", " "))
        a.title.set_fontsize("medium")
        a.set_aspect("equal", adjustable="box")
    if emaps.band is not None:
        a = flat[len(shown)]
        b = emaps.band
        s, lab = si_scale(b.profile, "J/m")
        a.plot(b.profile * s, b.profile_z * 1e3, color="tab:red")
        a.axhspan(b.z_low * 1e3, b.z_high * 1e3, color="tab:red", alpha=0.15,
                  label=f"band: {b.fraction:.0%} of D\nin {b.thickness * 1e3:.2f} mm")
        a.set(xlabel=f"dissipation per height [{lab}]", ylabel="z [mm]", title="dissipation profile")
        a.title.set_fontsize("medium")
        _legend(a, 1, loc="lower right")
        _plain(a)
    for a in flat[n:]:
        a.set_visible(False)
    ph = "" if emaps.baseline_frame is None else f", dissipation since frame {emaps.baseline_frame}"
    title = f"energies among the particles at frame {emaps.frame} (t = {emaps.time:.4g} s{ph})"
    if empty:
        title += "\nzero everywhere, not drawn: " + ", ".join(f.replace("dissipated_", "D: ").replace("_", " ")
                                                               for f in empty)
    fig.suptitle(title, fontsize="medium")
    return fig


def energy_distribution_figure(emaps, fields=None, bins=30):
    """Distribution of each per-particle energy among the particles: log-binned histograms of
    the positive values, one step curve per field in one log-log axes, and the share of the
    field's total held by the most energetic particles."""
    fields = fields or emaps.fields
    fig, ax = _figure(1, 2, 12, 4.6)
    a, b = ax[0, 0], ax[0, 1]
    n = 0
    empty = []
    for f in fields:
        if not np.any(np.asarray(emaps.particles[f].values, dtype=float) > 0):
            # no particle holds any: a histogram of zeros would be one box over the whole plot
            empty.append(f.replace("dissipated_", "D: ").replace("_", " "))
            continue
        counts, edges = emaps.distribution(f, bins=bins)
        if counts.sum():
            a.stairs(counts, edges, lw=1.2, label=f.replace("dissipated_", "D: ").replace("_", " "))
            v = np.sort(np.asarray(emaps.particles[f].values, dtype=float))[::-1]
            tot = v.sum()
            if tot > 0:
                share = np.cumsum(v) / tot
                b.plot(100.0 * np.arange(1, v.size + 1) / v.size, 100.0 * share, lw=1.2)
            n += 1
    if n:
        a.set_xscale("log")
        a.set_yscale("log")
    a.set(xlabel="energy of a particle [J]", ylabel="number of particles [1]", title="histograms (log bins)")
    b.set(xlabel="most energetic particles [% of all]", ylabel="share of the total [%]",
          title="concentration of each energy", xlim=(0, 100), ylim=(0, 100))
    b.plot([0, 100], [0, 100], color="0.6", lw=0.8, ls=":")
    if n:
        fig.legend(*a.get_legend_handles_labels(), loc="outside right upper", fontsize="small")
    title = f"distribution among the particles, frame {emaps.frame}"
    if empty:
        title += "\nzero for every particle (not drawn): " + ", ".join(empty)
    fig.suptitle(title)
    return fig


# ------------------------------------------------------------------ forces (Fig. 10, 16)
def network_slab(ds, frame=-1, diameters=2.0):
    """(lo, hi) [m] along y of the slab the force network draws: ``diameters`` mean diameters
    about the middle of the sample at ``frame`` (the whole sample when it is thinner)."""
    ds = open_dataset(ds)
    k = frame_index(ds, frame)
    y = np.asarray(ds["position"].isel(frame=k).values, dtype=float)[:, 1]
    radius = np.asarray(ds["radius"].values, dtype=float)
    d = 2.0 * float(np.mean(radius)) if radius.size else 0.0
    lo, hi = float(np.min(y - radius)), float(np.max(y + radius))
    mid, half = 0.5 * (lo + hi), 0.5 * diameters * d
    if hi - lo <= 2.0 * half:
        return lo, hi
    return mid - half, mid + half


def force_network_figure(ds, frames=None, displacements=None, include_walls=True, max_width=4.0,
                         slab="auto", strong=True):
    """Force network in the x-z plane at chosen frames or shear displacements [m] (Fig. 10 / 16).

    A projection of the whole 3-D sample on one plane cannot be read, so by default only a slab
    along y is drawn (``slab="auto"``: two mean diameters about the middle, ``network_slab``; a
    (lo, hi) pair [m]; None: every contact), with the particles whose centres lie in it as grey
    circles. Line width is proportional to the normal force on one scale for all panels; with
    ``strong`` the contacts carrying more than the mean normal force (the strong network that
    carries the load) are black and the weak ones light grey; sliding contacts are red, wall
    contacts blue; the shear plane is dashed."""
    from matplotlib.collections import EllipseCollection
    from matplotlib.lines import Line2D

    ds = open_dataset(ds)
    if displacements is not None:
        ks = [frame_index(ds, displacement=u) for u in displacements]
    else:
        nf = int(ds.sizes["frame"])
        ks = [frame_index(ds, f) for f in (frames if frames is not None else [0, nf // 2, -1])]
    if isinstance(slab, str):
        if slab != "auto":
            raise ValueError(f"slab must be 'auto', None or (lo, hi) in metres; got {slab!r}")
        slab = network_slab(ds, ks[-1])
    nets = [_forces.force_network(ds, k, include_walls=include_walls, slab=slab) for k in ks]
    fmax = max([float(n["force_normal"].max()) if n.sizes["segment"] else 0.0 for n in nets] + [0.0])
    pos = np.asarray(ds["position"].isel(frame=ks[-1]).values, dtype=float)
    radius = np.asarray(ds["radius"].values, dtype=float)
    r = float(np.max(radius)) if radius.size else 0.0
    xr_ = (pos[:, 0].min() - r, pos[:, 0].max() + r)
    zr_ = (pos[:, 2].min() - r, pos[:, 2].max() + r)
    aspect = (zr_[1] - zr_[0]) / max(xr_[1] - xr_[0], 1e-12)
    ncol = len(nets)
    w_ax = 4.6 if ncol > 1 else 6.5
    fig, ax = _figure(1, ncol, w_ax * ncol, min(w_ax * aspect, 8.0) + 1.5)
    plane_z = float(ds.attrs["shear_plane_height"]) if "shear_plane_height" in ds.attrs else None
    weak_color, strong_color = (0.72, 0.72, 0.72, 1.0), (0.05, 0.05, 0.05, 1.0)
    for a, net, k in zip(ax[0], nets, ks):
        p = np.asarray(ds["position"].isel(frame=k).values, dtype=float)
        inside = np.ones(p.shape[0], bool) if slab is None else (p[:, 1] >= slab[0]) & (p[:, 1] <= slab[1])
        if np.any(inside):
            dia = 2e3 * radius[inside]
            a.add_collection(EllipseCollection(dia, dia, np.zeros_like(dia), units="xy",
                                               offsets=p[inside][:, [0, 2]] * 1e3, offset_transform=a.transData,
                                               facecolors=(0.93, 0.93, 0.93), edgecolors=(0.8, 0.8, 0.8),
                                               linewidths=0.3, zorder=0))
        fn = net["force_normal"].values
        widths = max_width * fn / fmax if fmax > 0 else np.zeros_like(fn)
        segs = np.stack([np.stack([net["a0"].values, net["b0"].values], 1),
                         np.stack([net["a1"].values, net["b1"].values], 1)], 1) * 1e3
        mean = float(fn.mean()) if fn.size else 0.0
        is_strong = fn > mean if strong else np.ones(fn.size, bool)
        sliding = net["sliding"].values
        colors = np.where(is_strong[:, None], [strong_color], [weak_color])
        colors = np.where((sliding & is_strong)[:, None], [[0.85, 0.1, 0.1, 1]], colors)
        colors = np.where((sliding & ~is_strong)[:, None], [[0.98, 0.72, 0.72, 1]], colors)
        colors = np.where(net["is_wall"].values[:, None], [[0.2, 0.4, 0.9, 1]], colors)
        order = np.argsort(fn)                  # the strongest drawn last, on top
        a.add_collection(LineCollection(segs[order], linewidths=np.maximum(widths[order], 0.05),
                                        colors=colors[order], capstyle="round", zorder=2))
        if plane_z is not None:
            a.axhline(plane_z * 1e3, color="tab:green", ls="--", lw=1, zorder=3)
        a.set_xlim(xr_[0] * 1e3, xr_[1] * 1e3)
        a.set_ylim(zr_[0] * 1e3, zr_[1] * 1e3)
        a.set_aspect("equal", adjustable="box")
        if is_shear(ds):
            u = np.interp(float(ds["frame_time"].values[k]), ds["time"].values,
                          np.nan_to_num(np.asarray(ds["shear_displacement"].values, dtype=float)))
            title = f"u = {u * 1e3:.2f} mm (frame {k})"
        else:
            title = f"t = {float(ds['frame_time'].values[k]):.3g} s (frame {k})"
        a.set(xlabel="x [mm]", ylabel="z [mm]", title=f"{title}: {int(fn.size)} contacts")
    handles = [Line2D([], [], color=strong_color, lw=max_width, label=f"max |F_n| = {fmax:.3g} N"),
               Line2D([], [], color=strong_color, lw=max_width / 2, label=f"|F_n| = {fmax / 2:.3g} N")]
    if strong:
        handles.append(Line2D([], [], color=weak_color, lw=1.5, label="below the mean |F_n| (weak network)"))
    handles += [Line2D([], [], color=(0.85, 0.1, 0.1), lw=1.5, label="sliding contact (pale: weak)"),
                Line2D([], [], color=(0.2, 0.4, 0.9), lw=1.5, label="wall contact")]
    if plane_z is not None:
        handles.append(Line2D([], [], color="tab:green", ls="--", lw=1, label="shear plane"))
    where = ("every contact, projected on x-z" if slab is None else
             f"contacts in the slab y = {slab[0] * 1e3:.2f} to {slab[1] * 1e3:.2f} mm")
    fig.legend(handles=handles, loc="outside lower center", ncol=min(len(handles), 3), fontsize="small",
               title=f"{where}; line width proportional to the normal force")
    return fig


def fabric_figure(ds, frames=None, bins=36):
    """Rose of contact-normal orientations in the x-z plane (polar histogram), per frame."""
    ds = open_dataset(ds)
    nf = int(ds.sizes["frame"])
    ks = [frame_index(ds, f) for f in (frames if frames is not None else [0, -1])]
    fig = Figure(figsize=(4.2 * len(ks), 4.8), layout="constrained")
    FigureCanvasAgg(fig)
    for n, k in enumerate(ks):
        a = fig.add_subplot(1, len(ks), n + 1, projection="polar")
        fb = _forces.fabric(ds, k, bins=bins)
        width = np.diff(fb.angle_edges)
        total = max(fb.counts.sum(), 1)
        a.bar(fb.angle_centres, fb.counts / total, width=width, bottom=0.0, alpha=0.7, edgecolor="k", lw=0.3)
        if fb.n_contacts == 0:
            a.set_ylim(0.0, 1.0)
            a.text(0.5, 0.5, "no particle-particle contacts", transform=a.transAxes, ha="center",
                   va="center", fontsize="small", bbox={"fc": "w", "ec": "none"})
        a.set_title(f"frame {k} of {nf}: {fb.n_contacts} contacts\nanisotropy {fb.anisotropy:.2f}, "
                    f"major axis {np.degrees(fb.principal_angle):.0f}° from x", fontsize="small")
        a.set_xlabel("angle of the normal in the x-z plane [deg], share of contacts [1]", fontsize="x-small")
        a.tick_params(labelsize="x-small")
    return fig


# ------------------------------------------------------------------ several runs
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


__all__ = ["shear_response_figure", "compare_figure", "wall_forces_figure", "formula5_figure", "shear_forces_figure",
           "work_energy_balance_figure", "energy_terms_figure", "external_work_figure", "energy_maps_figure",
           "energy_distribution_figure", "contact_split_figure", "grain_size_figure", "force_network_figure", "network_slab", "fabric_figure", "overlay_figure",
           "text_overlaps", "save", "si_scale", "run_label", "distinct_colors", "positive_log_limits"]
