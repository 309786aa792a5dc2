"""Figures of the energies among the particles (paper Fig. 9 and 14): the per-particle energies
binned in the x-z plane with the shear band and the dissipation profile, and the distribution of
each per-particle energy (log histograms, concentration)."""
from __future__ import annotations

import math

import numpy as np
from matplotlib.colors import LogNorm

from .style import _figure, _legend, _plain, si_scale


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
