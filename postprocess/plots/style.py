"""What every figure of ``postprocess.plots`` is drawn with: the ``Figure`` factory (constrained
layout, Agg canvas, no pyplot state), SI-prefixed axis scales (``si_scale``), plain tick labels
with no offset text, distinct curve colours, log-axis limits from the positive values, the
abscissa of a run (shear displacement or time), run labels, legends, ``save`` and the
overlapping-text check ``text_overlaps``."""
from __future__ import annotations

import os

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from energy._io import is_shear, open_dataset


_PREFIXES = [(1e-15, "f"), (1e-12, "p"), (1e-9, "n"), (1e-6, "µ"), (1e-3, "m"), (1.0, ""), (1e3, "k"),
             (1e6, "M"), (1e9, "G")]
_DPI = 110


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
