"""The figures of a sweep report, one curve (or bar) per case of the combined dataset
(``postprocess.sweep_combine``): the shear response (paper Fig. 12), each energy term (Fig. 13),
the work of each group of walls (Fig. 15) and the dissipation shares; the cases' labels from
their varied values. Matplotlib is imported only when a figure is drawn."""
from __future__ import annotations

import math

import numpy as np

import energy


def case_label(case, man) -> str:
    return ", ".join(f"{v['dimension']} = {_short(case['values'][v['key']])}" for v in man["varied"])


def _short(v):
    return f"{v:g}" if isinstance(v, float) else str(v)


def _colors(n):
    from matplotlib import colormaps

    cmap = colormaps["viridis"]
    return [cmap(0.9 * k / max(n - 1, 1)) for k in range(n)]


def shear_figure(comb, labels):
    """Paper Fig. 12: shear stress, stress ratio and vertical displacement against u, per case."""
    from . import plots as P

    fig, ax = P._figure(1, 3, 15, 4.4)
    u = comb["u"].values * 1e3
    cols = _colors(comb.sizes["case"])
    fs, fl = P.si_scale(comb["shear_stress"].values, "Pa")
    for k, lab in enumerate(labels):
        c = comb.isel(case=k)
        ax[0, 0].plot(u, c["shear_stress"].values * fs, color=cols[k], label=lab)
        ax[0, 1].plot(u, c["stress_ratio"].values, color=cols[k], label=lab)
        if "vertical_displacement" in c:
            ax[0, 2].plot(u, c["vertical_displacement"].values * 1e3, color=cols[k], label=lab)
    ax[0, 0].set(xlabel="shear displacement u [mm]", ylabel=f"shear stress τ [{fl}]", title="shear stress (Fig. 12a)")
    ax[0, 1].set(xlabel="shear displacement u [mm]", ylabel="stress ratio τ/σ_n [1]", title="stress ratio")
    ax[0, 2].set(xlabel="shear displacement u [mm]", ylabel="vertical displacement of the cap [mm]",
                 title="vertical displacement (Fig. 12b)")
    ax[0, 2].axhline(0.0, color="0.6", lw=0.6)
    for a in ax[0]:
        P._plain(a)
    P._legend(ax[0, 2], len(labels))
    return fig


def energy_figure(comb, labels):
    """Paper Fig. 13: each energy term (change since the start of shearing), the boundary work
    and the total dissipation against u, one curve per case."""
    from . import plots as P

    terms = [str(v)[len("energy_"):] for v in comb.data_vars if str(v).startswith("energy_")]
    work_terms = [t for t in terms if comb[f"energy_{t}"].attrs.get("kind") == "work"]
    panels = ([] if len(work_terms) == 1 else [("work", "W: work of the boundaries")]) + [
        ("dissipation", "D: total dissipation")] + [
        (f"energy_{t}", f"{energy.symbol(t)}: {t.replace('dissipated_', 'dissipated ').replace('_', ' ')}")
        for t in terms]
    ncol = 4
    nrow = math.ceil(len(panels) / ncol)
    fig, ax = P._figure(nrow, ncol, 16, 3.1 * nrow + 0.8)
    flat = ax.ravel()
    u = comb["u"].values * 1e3
    cols = _colors(comb.sizes["case"])
    for a, (name, title) in zip(flat, panels):
        s, lab = P.si_scale(comb[name].values, "J")
        for k in range(comb.sizes["case"]):
            a.plot(u, comb[name].isel(case=k).values * s, color=cols[k], lw=1.2, label=labels[k])
        a.set(xlabel="u [mm]", ylabel=f"change [{lab}]", title=title)
        a.title.set_fontsize("medium")
        P._plain(a)
    for a in flat[len(panels):]:
        a.set_visible(False)
    fig.legend(*flat[0].get_legend_handles_labels(), loc="outside right upper", fontsize="small")
    fig.suptitle("energy terms since the start of shearing, one curve per case (paper Fig. 13)")
    return fig


def work_figure(comb, labels):
    """Paper Fig. 15: the work done on the particles by each group of walls (the moving upper
    frame, the servo-controlled cap, the fixed lower frame) since the start of shearing."""
    from . import plots as P

    names = [str(v) for v in comb.data_vars if str(v).startswith("work_walls_")]
    fig, ax = P._figure(1, max(1, len(names)), 4.6 * max(1, len(names)) + 1.5, 4.2)
    u = comb["u"].values * 1e3
    cols = _colors(comb.sizes["case"])
    for a, n in zip(ax[0], names):
        s, lab = P.si_scale(comb[n].values, "J")
        for k in range(comb.sizes["case"]):
            a.plot(u, comb[n].isel(case=k).values * s, color=cols[k], label=labels[k])
        a.axhline(0.0, color="0.6", lw=0.6)
        a.set(xlabel="shear displacement u [mm]", ylabel=f"work on the particles [{lab}]",
              title=f"walls: {n[len('work_walls_'):]}")
        P._plain(a)
    P._legend(ax[0, -1], len(labels))
    return fig


def shares_figure(comb, labels):
    """Share of each dissipation term in the total dissipation of the shear phase, per case."""
    from . import plots as P

    names = [str(v) for v in comb.data_vars if str(v).startswith("share_")]
    fig, ax = P._figure(1, 1, max(6.0, 1.1 * len(labels) + 3), 4.6)
    a = ax[0, 0]
    x = np.arange(len(labels))
    bottom = np.zeros(len(labels))
    for n in names:
        v = np.nan_to_num(comb[n].values.astype(float))
        term = n[len("share_"):]
        a.bar(x, 100 * v, bottom=100 * bottom, label=f"{energy.symbol(term)} ({term.replace('dissipated_', '').replace('_', ' ')})")
        bottom += v
    a.set_xticks(x, labels, rotation=20 if len(labels) > 4 else 0, ha="right" if len(labels) > 4 else "center",
                 fontsize="small")
    a.set(ylabel="share of the dissipation [%]", title="dissipation shares at the end of shearing", ylim=(0, 105))
    a.legend(fontsize="small", loc="lower right")
    return fig
