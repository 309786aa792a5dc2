"""Figures of the sample's structure: its grain-size distribution (paper Fig. 11), its contact
force network in a slab of the x-z plane (Fig. 10 and 16) and the rose of its contact normals
(fabric)."""
from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from energy._io import frame_index, is_shear, open_dataset

from .. import forces as _forces
from .style import _figure, _legend


def grain_size_figure(ds):
    """Grain-size distribution (the paper's Fig. 11): percent finer by mass against the
    diameter on a log axis, the target grading a poly-disperse box was generated from, and
    D10, D50, D60 and Cu."""
    from ..grading import grain_size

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
