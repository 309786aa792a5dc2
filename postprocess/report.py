"""Markdown reports with PNG figures: ``make_report(paths, outdir, command=...)``.

The report is headed by the exact command that regenerates it. Per run: the scene title, the
model choices (``contact_model``), dt and C, the energy closure table (whole run, and the
shear phase of a shear run), the shear response (shear runs), the energy-map statistics and
the figures of ``postprocess.plots``. With several runs, an overlay section draws one figure
per quantity with one curve per run. Files are opened lazily (dask chunks of one frame), so a
dataset larger than memory is read a frame at a time.

The tables and notes of a section are in ``postprocess.report_tables``; the writer and the
choice of snapshot frames, shared with the sweep report, in ``postprocess.report_common``.
"""
from __future__ import annotations

import math
import os
import shlex

import numpy as np

import energy
from energy._io import frame_index, is_shear, open_dataset, phase_names, reached

from . import plots as P
from . import shear as _shear
from .report_common import PAPER_SNAPSHOT_U, REPORT_NAME, _map_bins, _paper_snapshot, _Writer
from .report_tables import TANGENTIAL_NOTES, _df_markdown, _meta_table, _missing_notes, _pair_table, _split_table


def default_command(paths, outdir):
    """The CLI line that regenerates a report of ``paths`` into ``outdir``."""
    return "grainlab report " + " ".join(shlex.quote(os.fspath(p)) for p in paths) + f" -o {shlex.quote(os.fspath(outdir))}"


def _shear_frames(ds, resp):
    """Frames for the force networks of a shear run: start of shear, peak, u = 2.5 mm (the
    paper's Fig. 10) when the run sheared that far, end."""
    u_end = float(np.nanmax(resp.curve["u"].values))
    u = [0.0, resp.values.get("u_at_peak", float("nan"))]
    u += [PAPER_SNAPSHOT_U] if u_end >= PAPER_SNAPSHOT_U - 5e-5 else []
    u = sorted(x for x in u if math.isfinite(x)) + [u_end]
    ks = []
    for x in u:
        if math.isfinite(x):
            try:
                k = frame_index(ds, displacement=x)
            except ValueError:
                continue
            if k not in ks:
                ks.append(k)
    return ks


def make_report(paths, outdir, command=None, *, frame=-1, tolerance=1e-3, dpi=110, chunks="lazy",
                labels=None, overlays=None, compare=()):
    """Write ``outdir/README.md`` and its PNG figures for one or several runs; returns the path.

    Parameters
    ----------
    paths : a path (or Dataset) or a list of them
    outdir : output folder (created)
    command : the exact command line that regenerates the report (default: the equivalent
        ``grainlab report ...`` line)
    frame : the frame of the energy maps of a non-shear run (shear runs: the last shear frame)
    tolerance : closure tolerance of the verdicts
    chunks : how files are opened (``"lazy"``: dask, one frame per chunk; ``None``: eagerly)
    labels : names of the runs in the overlays (default: the file names)
    overlays : quantities overlaid when there are several runs (default: tau, epsilon_v and
        stress_ratio for shear runs, every common energy term, dissipation, work and the
        relative closure residual ``closure``); see ``plots.overlay_figure``
    compare : measured shear curves (CSV files, format in ``postprocess.compare``) drawn against
        the shear runs (paper Fig. 3), with a table of peaks
    """
    if isinstance(paths, (str, os.PathLike)) or not isinstance(paths, (list, tuple)):
        paths = [paths]
    if not paths:
        raise ValueError("make_report needs at least one run")
    os.makedirs(outdir, exist_ok=True)
    shown = [p if isinstance(p, (str, os.PathLike)) else f"<dataset {k + 1}>" for k, p in enumerate(paths)]
    command = command or default_command(shown, outdir)
    dss = [open_dataset(p, chunks=chunks) if isinstance(p, (str, os.PathLike)) else open_dataset(p) for p in paths]
    labels = labels or [os.path.splitext(os.path.basename(os.fspath(s)))[0] if isinstance(s, (str, os.PathLike)) else s
                        for s in shown]
    if len(set(labels)) < len(labels):
        labels = [f"{k + 1}: {l}" for k, l in enumerate(labels)]
    w = _Writer(outdir, dpi)
    w.add("# grainlab report", "", "Regenerate this report with:", "", "```", command, "```", "")
    if len(dss) > 1:
        w.add("Runs: " + ", ".join(f"**{l}** (`{s}`)" for l, s in zip(labels, shown)), "")
    verdicts = []
    for k, (ds, label, src) in enumerate(zip(dss, labels, shown)):
        pre = f"run{k + 1}_" if len(dss) > 1 else ""
        box = is_shear(ds)
        shear = box and reached(ds, "shear")      # a shear box stopped before shearing is not
        w.add(f"## {'Run ' + str(k + 1) + ': ' if len(dss) > 1 else ''}{ds.attrs.get('title', label)}", "",
              _meta_table(ds, src), "")
        pairs = _pair_table(ds)
        if pairs:
            w.add("Material pairs as the contact pass used them:", "", pairs, "")
        for note in _missing_notes(ds):
            w.add(f"> **{note}**", "")
        if not ds.sizes.get("time", 0):
            w.add("*The dataset holds no time samples: there is nothing more to report.*", "")
            continue
        # -------- closure
        phases = [None] + (["shear"] if shear else [])
        for ph in phases:
            b = energy.balance(ds, ph, tolerance=tolerance)
            verdicts.append((label, b.phase, b.passed))
            w.add(f"### Energy closure ({b.phase})", "",
                  f"Terms found by their `energy_kind` attribute; R = W - dE_state - D recomputed from them "
                  f"and compared with the stored `closure_residual`. **Verdict: {b.verdict}.**", "",
                  b.to_markdown(), "")
        w.add("The paper's rotation energy E_M is not in the table: " + energy.NOT_DERIVABLE["rotation_energy_E_M"] + ".", "")
        note = TANGENTIAL_NOTES.get(str(ds.attrs.get("tangential_model", "")))
        if note:
            w.add(note, "")
        shares = None
        if ds.sizes.get("frame", 0) and "particle_kinetic_energy" in ds:
            shares = energy.shares_check(ds)
            w.add("Per-particle shares against the global terms (largest relative difference over the frames): "
                  + ", ".join(f"`{n[len('particle_'):]}` {v:.1e}" for n, v in shares.items()), "")
        # -------- friction between spheres and on walls
        last = phases[-1]
        split = energy.contact_split(ds, last)
        if split is not None:
            w.add(f"### Dissipation between spheres and on walls ({'since the start of shearing' if last else 'whole run'})", "",
                  _split_table(ds, split, last), "")
            w.figure(lambda: P.contact_split_figure(ds, last), f"{pre}contact_split.png",
                     "Sliding friction between spheres and on each wall; the walls' share of each contact term "
                     "(the paper's Fig. 6 / 8 argument)")
        else:
            w.add("*The dataset does not split its contact terms between spheres and walls (written before "
                  "the per-wall ledger): no friction split.*", "")
        # -------- figures: energy
        w.add("### Energy", "")
        w.figure(lambda: P.energy_terms_figure(ds), f"{pre}energy_terms.png",
                 "Each energy term since the start of the run: log overview and one panel per term")
        if shear and "shear" in phases:
            w.figure(lambda: P.energy_terms_figure(ds, "shear"), f"{pre}energy_terms_shear.png",
                     "Each energy term since the start of shearing (paper Fig. 8 / 13)")
        w.figure(lambda: P.work_energy_balance_figure(ds, last), f"{pre}work_energy_balance.png",
                 "Work-energy balance and residual (paper Fig. 7)")
        w.figure(lambda: P.external_work_figure(ds, last), f"{pre}external_work.png",
                 "Work of the external forces (paper Fig. 15)")
        # -------- shear
        resp = None
        if shear:
            resp = _shear.shear_response(ds)
            w.add("### Shear response", "", resp.to_markdown(), "")
            w.figure(lambda: P.shear_response_figure(ds, [label]), f"{pre}shear_response.png",
                     "Shear stress and vertical strain against shear strain (paper Fig. 3 / 12)")
            w.figure(lambda: P.shear_forces_figure(ds), f"{pre}shear_forces.png",
                     "F_st, F_sb and the normal force (paper Fig. 6)")
            w.figure(lambda: P.formula5_figure(ds), f"{pre}formula5.png", "The ten Formula-5 terms (paper Fig. 5)")
        elif box:
            w.add("*No shear phase in this dataset: the shear figures (paper Fig. 3, 5, 6, 12) are skipped.*", "")
        else:
            w.add("*Not a shear-box run: the shear figures (paper Fig. 3, 5, 6, 12) are skipped.*", "")
        if box and "radius" in ds:
            from .grading import grain_size

            w.add("### Sample", "", grain_size(ds).to_markdown(), "")
            w.figure(lambda: P.grain_size_figure(ds), f"{pre}grain_size.png",
                     "Grain-size distribution of the sample (paper Fig. 11)")
        w.add("### Forces", "")
        w.figure(lambda: P.wall_forces_figure(ds), f"{pre}wall_forces.png",
                 "Every wall force on the particles against " + ("the shear displacement" if shear else "time")
                 + " (paper Fig. 5)")
        # -------- frames: maps, networks, fabric
        em = None
        if ds.sizes.get("frame", 0):
            if shear:
                idx = [i for i, p in enumerate(np.asarray(ds["frame_phase"].values))
                       if p == phase_names(ds).index("shear")]
                kmap = idx[-1] if idx else frame_index(ds, -1)
                mph = "shear" if idx else None
                kmap = _paper_snapshot(ds, idx, kmap)
            else:
                kmap, mph = frame_index(ds, frame), None
            try:
                em = energy.maps(ds, kmap, phase=mph, bins=_map_bins(ds, kmap))
            except ValueError as exc:
                em = None
                w.add(f"*Energy maps not drawn: {exc}*", "")
            if em is not None:
                w.add("### Energies among the particles", "",
                      f"Frame {em.frame} (t = {em.time:.4g} s)"
                      + (f", dissipation counted from frame {em.baseline_frame} (start of {mph}"
                         + (f"; that frame is {em.baseline_gap:.3g} s after the phase starts, the "
                            "dataset has no frame at its start" if em.baseline_gap > 0 else "") + ")" if mph else "")
                      + ".", "",
                      _df_markdown(em.summary()), "")
                if em.band is not None:
                    bd = em.band
                    w.add(f"Dissipation band: z = {bd.z_low * 1e3:.3f} to {bd.z_high * 1e3:.3f} mm "
                          f"(thickness {bd.thickness * 1e3:.3f} mm) holds {bd.fraction:.0%} of the dissipation, "
                          f"{bd.concentration:.2f} times the uniform density"
                          + (f"; shear plane at {float(ds.attrs['shear_plane_height']) * 1e3:.3f} mm"
                             if "shear_plane_height" in ds.attrs else "") + ".", "")
                w.figure(lambda: P.energy_maps_figure(em), f"{pre}energy_maps.png",
                         "Energies among the particles in the x-z plane (paper Fig. 9 / 14)")
                w.figure(lambda: P.energy_distribution_figure(em), f"{pre}energy_distribution.png",
                         "Distribution of the per-particle energies")
            if "contact_i" in ds:
                ks = _shear_frames(ds, resp) if shear else None
                w.figure(lambda: P.force_network_figure(ds, frames=ks), f"{pre}force_network.png",
                         "Force network, line width proportional to the normal force (paper Fig. 10 / 16)")
                w.figure(lambda: P.fabric_figure(ds, frames=[ks[0], ks[-1]] if ks else None), f"{pre}fabric.png",
                         "Contact-normal orientation in the x-z plane")
        # -------- the paper's claims
        if shear:
            from .paper import run_claims, to_markdown

            w.add("### Against the paper", "",
                  "Each figure or claim of the paper beside this run's own number (`postprocess/paper.py` says "
                  "how each is measured and what threshold a verdict uses).", "",
                  to_markdown(run_claims(ds, em)), "")
    # -------- overlays
    if len(dss) > 1:
        w.add("## Overlays", "", "One figure per quantity, one curve per run.", "")
        all_shear = all(is_shear(d) for d in dss)
        ph = "shear" if all(is_shear(d) and reached(d, "shear") for d in dss) else None
        common = [t for t in energy.term_names(dss[0]) if all(t in energy.term_names(d) for d in dss[1:])]
        if overlays is None:
            overlays = (["tau", "epsilon_v", "stress_ratio"] if all_shear else []) + common + [
                "dissipation", "work", "closure"]
        for q in overlays:
            if q in P._OVERLAY_UNITS:
                if all_shear:
                    w.figure(lambda q=q: P.overlay_figure(dss, q, labels), f"overlay_{q}.png", f"{q} against γ, all runs")
            elif q == "closure":
                w.figure(lambda: P.overlay_figure(dss, "closure_residual_relative", labels), "overlay_closure.png",
                         "relative closure residual, all runs")
            else:
                w.figure(lambda q=q: P.overlay_figure(dss, q, labels, phase=ph), f"overlay_{q}.png",
                         f"{q} since the start{' of shearing' if ph else ''}, all runs")
    # -------- measurements (paper Fig. 3)
    if compare:
        from .compare import comparison_table, read_measured

        measured = [m if not isinstance(m, (str, os.PathLike)) else read_measured(m) for m in compare]
        sheared = [(d, l) for d, l in zip(dss, labels) if is_shear(d) and reached(d, "shear")]
        w.add("## Against measurements", "",
              "Measured curves given with `--compare` (format: `postprocess/compare.py`), markers, "
              "against the shear runs, lines.", "")
        if sheared:
            runs, labs = [d for d, _l in sheared], [l for _d, l in sheared]
            w.figure(lambda: P.compare_figure(runs, measured, labs), "compare_measured.png",
                     "Stress ratio and vertical strain against shear strain, simulation and measurement (paper Fig. 3)")
            w.add(comparison_table([_shear.shear_response(d) for d in runs], labs, measured), "")
        else:
            w.add("*No run reached its shear phase: there is nothing to compare with the measurements.*", "")
    w.add("## Summary", "", "| run | balance | verdict |", "|---|---|---|")
    w.add(*[f"| {l} | {p} | {'pass' if ok else 'FAIL'} |" for l, p, ok in verdicts])
    w.add("")
    path = os.path.join(outdir, REPORT_NAME)
    with open(path, "w") as fh:
        fh.write("\n".join(w.lines))
    return path
