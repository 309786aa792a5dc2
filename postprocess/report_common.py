"""What the run report (``postprocess.report``) and the sweep report (``postprocess.sweep_report``)
share: the report's file name, the Markdown writer that saves each figure as PNG and references
it (a figure that fails is reported in the text), and the frames they draw: the paper's
snapshot at u = 2.5 mm and the energy-map bins of about 1.5 diameters."""
from __future__ import annotations

import os

import numpy as np

from dem_core.scenes.shear_names import PAPER_SNAPSHOT_DISPLACEMENT as PAPER_SNAPSHOT_U

from . import plots as P


#: the report's file name in ``outdir`` (README.md: shown by code browsers for the folder)
REPORT_NAME = "README.md"


class _Writer:
    def __init__(self, outdir, dpi):
        self.outdir, self.dpi, self.lines, self.figures = outdir, dpi, [], []

    def add(self, *text):
        self.lines.extend(text)

    def figure(self, build, name, caption):
        """Build a figure, save it as PNG and reference it; a failure is reported in the text."""
        try:
            fig = build()
        except Exception as exc:  # noqa: BLE001 - one missing figure must not lose the report
            self.add(f"*{caption}: not drawn ({type(exc).__name__}: {exc})*", "")
            return None
        path = os.path.join(self.outdir, name)
        P.save(fig, path, dpi=self.dpi)
        del fig
        self.figures.append(path)
        self.add(f"![{caption}]({name})", "", f"*{caption}*", "")
        return path




def _paper_snapshot(ds, shear_frames, default):
    """The shear frame nearest u = 2.5 mm, the paper's snapshot, when the run sheared that far
    (within 0.05 mm); else ``default`` (the last shear frame)."""
    if not shear_frames or "shear_displacement" not in ds:
        return default
    u = np.asarray(ds["shear_displacement"].values, dtype=float)
    t = np.asarray(ds["time"].values, dtype=float)
    ft = np.asarray(ds["frame_time"].values, dtype=float)[shear_frames]
    uf = np.interp(ft, t, np.nan_to_num(u))
    best = int(np.argmin(np.abs(uf - PAPER_SNAPSHOT_U)))
    return shear_frames[best] if abs(uf[best] - PAPER_SNAPSHOT_U) <= 5e-5 else default


def _map_bins(ds, k, diameters=1.5):
    """Grid bins (n_x, n_z) of about ``diameters`` mean diameters each (a bin much smaller than
    a particle is mostly empty, a much larger one blurs the shear band), 4 to 60 per axis."""
    pos = np.asarray(ds["position"].isel(frame=k).values, dtype=float)
    d = 2.0 * float(np.mean(ds["radius"].values))
    ext = pos.max(axis=0) - pos.min(axis=0) + d
    n = [int(np.clip(round(ext[a] / (diameters * d)), 4, 60)) for a in (0, 2)]
    return tuple(n)
