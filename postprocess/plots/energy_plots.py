"""Figures of the energy ledger (paper Fig. 7, 8, 13 and 15): the work-energy balance with its
residual, each term since the start, the work of the external forces, and the friction
dissipation split between sphere-sphere and sphere-wall contacts (Fig. 6 / 8 argument)."""
from __future__ import annotations

import math

import numpy as np

from dem_core.ledger import D_F
import energy
from energy._io import open_dataset

from .style import _figure, _legend, _plain, _since, distinct_colors, positive_log_limits, si_scale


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
