"""The report of a sweep folder (``grainlab sweep``): every case overlaid, one summary table.

``combine_sweep(folder)`` combines the shear phase of every complete case into one
``xarray.Dataset`` with ``xarray.open_mfdataset``; ``make_sweep_report(folder, outdir)`` writes
``outdir/README.md`` with the paper's Fig. 12 (shear stress and vertical displacement) and
Fig. 13 (each energy term) against the shear displacement, one curve per case labelled by its
varied values, the dissipation shares, the energy maps of the first and last case (Fig. 14),
and a table of peak and residual stress ratio, dilation, dissipation shares, closure residual
and wall time per case.

How the cases are combined (and why)
------------------------------------
The time axes of the runs differ: every case has its own time step (C and the shear speed are
sweep keys, and dt follows the sample), its own shear start time (a seeded case starts at the
checkpoint's time, a preparing case after its own deposition) and its own number of samples,
so the ``time`` coordinates neither align nor have the same length. Concatenating the raw files
along a new ``case`` dimension would give a mostly-NaN outer join on ``time``, in which no two
cases share a time value. The paper compares the cases against the shear displacement u
(Fig. 12, 13), which *is* common to them. So each case's shear-phase series is interpolated
(linearly) onto a common grid ``u = 0 .. max target displacement`` (``points`` values;
NaN beyond a case's own end) in the ``preprocess`` step of ``open_mfdataset``, and the results
are concatenated along a ``case`` dimension. The series are therefore directly comparable
point by point (differences, ratios, means across cases). The varied keys are coordinates along
``case``; for a product sweep ``unstack=True`` turns ``case`` into one dimension per varied key
(``friction``, ``tangential`` x ``courant``; a failed case leaves NaN), for a zip sweep the
dimension stays ``case``. The energies are changes since the start of shearing, as the paper
counts them; the per-case scalars (peak, residual, shares...) are computed from the full-rate
samples before the interpolation.

Where it lives: the reading and combining in ``postprocess.sweep_combine``, the figures in
``postprocess.sweep_figures``, the Markdown here (their names are importable from here too).
"""
from __future__ import annotations

import math
import os
import shlex

import numpy as np

from dem_core.ledger import D_F, D_R
import energy
from energy._io import frame_index, phase_names

from .paper import trend
# the combining and the figures: used below, and importable from here as before the split
from .sweep_combine import SERIES, _manifest, combine_sweep, unstack_cases
from .sweep_figures import _short, case_label, energy_figure, shares_figure, shear_figure, work_figure


def _cell(v, fmt="{:.4g}"):
    if v is None:
        return "-"
    if isinstance(v, (float, np.floating)):
        return "-" if not math.isfinite(float(v)) else fmt.format(float(v))
    return str(v)


def _shear_frames(ds):
    """Indices of a case's frames taken during its shear phase."""
    shear = phase_names(ds).index("shear")
    return [i for i, p in enumerate(np.asarray(ds["frame_phase"].values)) if p == shear]


def _courant_section(w, comb, cases):
    """The Courant study's table and its claims (``paper.courant_claims``)."""
    from .paper import courant_claims, courant_measures, to_markdown

    rows = []
    for k, c in enumerate(cases):
        one = comb.isel(case=k)
        rows.append({"model": str(c["values"]["model.tangential"]), "courant": float(c["values"]["simulation.courant"]),
                     "ratio": one["stress_ratio"].values, "ev": one["vertical_strain"].values,
                     "peak": float(one["stress_ratio_peak"]), "residual": float(one["stress_ratio_residual"]),
                     "ev_final": float(one["epsilon_v_final"])})
    m = courant_measures(rows)
    if not m:
        return
    w.add("### Against the paper (Courant study)", "",
          "Each tangential model at its coarsest against its finest Courant number (in the scene's rule): "
          "the change of the peak and residual stress ratio (relative), of the tau/sigma_n curve (its mean "
          "absolute difference over the common displacement grid, relative to the finer run's peak) and "
          "of the final vertical strain. One sample per case: two runs that differ only in dt diverge "
          "particle by particle, so a difference is bounded below by that divergence (`postprocess/paper.py`).", "",
          "| model | C | peak change | residual change | curve change | final eps_v change |",
          "|---|---|---|---|---|---|")
    for model, x in m.items():
        w.add(f"| {model} | {x['coarse']:g} vs {x['fine']:g} | {x['peak_change']:.1%} | {x['residual_change']:.1%} | "
              f"{x['curve_change']:.1%} | {x['ev_change']:.4f} |")
    w.add("", to_markdown(courant_claims(rows)), "")


def make_sweep_report(folder, outdir, command=None, *, tolerance=1e-3, dpi=110, points=201):
    """Write ``outdir/README.md`` (and PNG figures, and ``sweep_combined.nc``) for a sweep folder;
    returns the path of the report."""
    from . import plots as P
    from .report_common import REPORT_NAME, _Writer

    folder = os.fspath(folder)
    man = _manifest(folder)
    os.makedirs(outdir, exist_ok=True)
    command = command or f"grainlab report {shlex.quote(folder)} -o {shlex.quote(os.fspath(outdir))}"
    comb = combine_sweep(folder, points=points, unstack=False)
    nc_path = os.path.join(outdir, "sweep_combined.nc")
    unstack_cases(comb).to_netcdf(nc_path)
    by_name = {c["name"]: c for c in man["cases"]}
    names = [str(n) for n in comb["case"].values]
    labels = [case_label(by_name[n], man) for n in names]
    w = _Writer(outdir, dpi)
    w.add("# grainlab sweep report", "", "Regenerate this report with:", "", "```", command, "```", "")
    if man.get("command"):
        w.add("The sweep was run with:", "", "```", man["command"], "```", "")
    varied = "; ".join(f"`{v['key']}` = {', '.join(_short(x) for x in v['values'])}" for v in man["varied"])
    n_ok = len(names)
    w.add(f"Scene `{os.path.basename(man['scene'])}`"
          + (f" (sweep preset `{man['preset']}`{', reduced size' if man.get('reduced') else ''})" if man.get("preset") else "")
          + f"; {man['mode']} of {varied}; {len(man['cases'])} case(s), {n_ok} complete.", "")
    if man.get("overrides"):
        w.add("Settings of every case: " + ", ".join(f"`{o}`" for o in man["overrides"]), "")
    groups = man.get("groups", {})
    w.add(f"Prepared samples: {len(groups)} (cases that share a preparation key start from the checkpoint of "
          "the first case of their group).", "")
    total = man.get("wall_seconds")
    if total:
        w.add(f"Sweep wall time (last invocation): {total:.0f} s on {man.get('workers', '?')} worker slot(s).", "")
    w.add("Combined data: `sweep_combined.nc` (each case's shear phase on a common shear-displacement grid "
          "of " + str(points) + " points, combined with `xarray.open_mfdataset`; see "
          "`postprocess.sweep_report` for why).", "")

    # -------- summary table
    share_names = [str(v) for v in comb.data_vars if str(v).startswith("share_")]
    model_names = [str(v) for v in comb.data_vars if str(v).startswith("work_share_")]
    cols = (["case"] + [v["dimension"] for v in man["varied"]]
            + ["peak τ/σ_n", "residual τ/σ_n", "ε_v end", "dh end [mm]", "ψ max [deg]", "W [J]", "D [J]",
               "D/(σ_n A u)", "sliding fraction"]
            + [f"{energy.symbol(n[len('share_'):])} share" for n in share_names]
            + [f"{energy.symbol(n[len('work_share_'):])} / W" for n in model_names]
            + ["closure max abs(R)/scale", "band z [mm]", "shear plane z [mm]", "band share", "prepared",
               "wall [s]"])
    w.add("## Summary", "", "Stress ratios, dilation and energies of the shear phase (energies counted from the start of "
          "shearing, as the paper does). Dissipation shares are each term's part of the total dissipation "
          "at the end; the closure column is max over the shear phase of abs(R) over the energy exchanged "
          f"(tolerance {tolerance:g}); the band is the narrowest z-interval holding half of the dissipation "
          "of the particles at the last frame. D/(σ_n A u) is the dissipation over the work a frictional plane of "
          "the box's area would take at the target normal stress over the same displacement (an effective "
          "friction coefficient of the dissipation); the sliding fraction is the mean share of contacts at "
          "their Coulomb limit over the shear.", "")
    w.add("| " + " | ".join(cols) + " |", "|" + "---|" * len(cols))
    for k, n in enumerate(names):
        c = comb.isel(case=k)
        row = [f"`{n}`"] + [_short(by_name[n]["values"][v["key"]]) for v in man["varied"]]
        g = lambda key, f="{:.4g}", scale=1.0: _cell(float(c[key].values) * scale if key in c else None, f)  # noqa: E731
        row += [g("stress_ratio_peak"), g("stress_ratio_residual"), g("epsilon_v_final", "{:+.4f}"),
                g("vertical_displacement_final", "{:+.4f}", 1e3), g("dilation_angle_max", "{:.1f}"),
                g("shear_work"), g("shear_dissipation"), g("dissipation_normalised", "{:.3f}"),
                g("sliding_fraction", "{:.1%}")]
        row += [g(s, "{:.1%}") for s in share_names] + [g(s, "{:+.2%}") for s in model_names]
        resid = float(c["closure_residual_max_relative"].values)
        row.append(f"{resid:.2e}" + ("" if resid <= tolerance else " (over)"))
        if "band_z_low" in c and np.isfinite(float(c["band_z_low"].values)):
            row.append(f"{float(c['band_z_low']) * 1e3:.1f}-{float(c['band_z_high']) * 1e3:.1f}")
        else:
            row.append("-")
        row += [g("shear_plane_height", "{:.1f}", 1e3), g("band_fraction", "{:.0%}"), "yes" if bool(c["prepared"].values) else "seeded",
                g("wall_seconds", "{:.0f}")]
        w.add("| " + " | ".join(row) + " |")
    w.add("")
    failed = [c for c in man["cases"] if c["status"] != "complete"]
    if failed:
        w.add("### Cases not complete", "", "| case | status | error |", "|---|---|---|")
        for c in failed:
            w.add(f"| `{c['name']}` | {c['status']} | {str(c.get('error') or '-').replace('|', '/')} |")
        w.add("")
    # -------- trends of a one-key numeric sweep
    # one key, or keys zipped together (friction with its preparation friction): the first is
    # the abscissa
    if (len(man["varied"]) == 1 or man.get("mode") == "zip") and n_ok >= 2:
        v = man["varied"][0]
        xs = comb[v["dimension"]].values
        try:
            xs = xs.astype(float)
            rows = [("peak stress ratio", "stress_ratio_peak"), ("residual stress ratio", "stress_ratio_residual"),
                    ("final dilation ε_v", "epsilon_v_final"), ("work of the boundaries W", "shear_work"),
                    ("total dissipation D", "shear_dissipation"),
                    ("D / (σ_n A u)", "dissipation_normalised"), ("sliding-contact fraction", "sliding_fraction")]
            rows += [(f"work of the {x[len('work_walls_'):]} walls", x) for x in
                     [str(x) for x in comb.data_vars if str(x).startswith("work_walls_")]]
            rows += [(f"{energy.symbol(t)} ({t})", f"energy_{t}") for t in
                     [str(x)[len("energy_"):] for x in comb.data_vars if str(x).startswith("energy_")]]
            rows += [(f"share of {energy.symbol(s[len('share_'):])}", s) for s in share_names]
            w.add(f"### Trends with {v['dimension']}", "", f"Each quantity at the end of shearing against `{v['key']}`.", "",
                  "| quantity | " + " | ".join(_short(x) for x in xs) + " | trend |",
                  "|---|" + "---|" * (len(xs) + 1))
            for lab, key in rows:
                arr = comb[key].values
                vals = arr[:, -1] if arr.ndim == 2 else arr
                if arr.ndim == 2:   # a series: its last finite value
                    vals = np.array([r[np.isfinite(r)][-1] if np.isfinite(r).any() else np.nan for r in arr])
                fmt = "{:.1%}" if key.startswith("share_") else "{:.4g}"
                w.add(f"| {lab} | " + " | ".join(_cell(float(x), fmt) for x in vals) + f" | {trend(xs, vals)} |")
            w.add("")
            if "friction" in v["key"]:
                from .paper import sweep_claims, to_markdown

                ends = {}
                for key in ["stress_ratio_peak", "shear_dissipation"] + [str(x) for x in comb.data_vars
                                                                         if str(x).startswith("energy_")]:
                    arr = comb[key].values
                    ends[key] = (np.array([r[np.isfinite(r)][-1] if np.isfinite(r).any() else np.nan for r in arr])
                                 if arr.ndim == 2 else arr)
                w.add("### Against the paper (friction study)", "",
                      "The paper's claims about its friction study beside this sweep's values at the end of "
                      "shearing (`postprocess/paper.py`).", "", to_markdown(sweep_claims(xs, ends)), "")
        except (TypeError, ValueError):
            pass
    keys = {v["key"] for v in man["varied"]}
    if {"model.tangential", "simulation.courant"} <= keys and n_ok >= 2:
        _courant_section(w, comb, [by_name[n] for n in names])
    # -------- figures
    w.add("## Overlays", "", "One curve per case, labelled by its varied values.", "")
    w.figure(lambda: shear_figure(comb, labels), "sweep_shear.png",
             "Shear stress, stress ratio and vertical displacement against the shear displacement (paper Fig. 12)")
    w.figure(lambda: energy_figure(comb, labels), "sweep_energy.png",
             "Each energy term, the work and the dissipation since the start of shearing (paper Fig. 13)")
    if any(str(v).startswith("work_walls_") for v in comb.data_vars):
        w.figure(lambda: work_figure(comb, labels), "sweep_work.png",
                 "Work done on the particles by each group of walls since the start of shearing (paper Fig. 15): "
                 "the upper frame drives the shear, the cap holds σ_n (negative work while the sample dilates)")
    w.figure(lambda: shares_figure(comb, labels), "sweep_dissipation_shares.png",
             "Dissipation shares at the end of shearing")
    ends = [0, n_ok - 1] if n_ok > 1 else [0]
    if ends:
        w.add("## Energies among the particles (paper Fig. 14)", "",
              "The first and last case of the sweep, at u = 2.5 mm (the paper's snapshot) or their last frame; "
              "dissipation counted from the start of shearing; the dashed lines bound the shear band.", "")
        for k in ends:
            path = os.path.join(folder, by_name[names[k]]["output"])

            def build(path=path):
                from energy._io import open_dataset

                from .report_common import _map_bins, _paper_snapshot

                ds = open_dataset(path)
                idx = _shear_frames(ds)

                k = _paper_snapshot(ds, idx, idx[-1]) if idx else frame_index(ds, -1)
                em = energy.maps(ds, k, phase="shear", bins=_map_bins(ds, k))
                fields = [f for f in ("dissipated_total", D_F, D_R, "elastic") if f in em.fields]
                return P.energy_maps_figure(em, fields)
            w.figure(build, f"sweep_energy_maps_{names[k]}.png", f"Energies among the particles: {labels[k]}")
        w.add("## Force networks (paper Fig. 16)", "",
              "The first and last case of the sweep, at the start of shearing and at u = 2.5 mm (or the last "
              "shear frame), in a slab two diameters thick about the middle of the box.", "")
        for k in ends:
            path = os.path.join(folder, by_name[names[k]]["output"])

            def network(path=path):
                from energy._io import open_dataset

                from .report_common import _paper_snapshot

                ds = open_dataset(path)
                idx = _shear_frames(ds)
                if not idx:
                    raise ValueError("no shear frames")
                snap = _paper_snapshot(ds, idx, idx[-1])
                return P.force_network_figure(ds, frames=sorted({idx[0], snap}))
            if "contact_i" in energy.open_dataset(path):
                w.figure(network, f"sweep_force_network_{names[k]}.png", f"Force network: {labels[k]}")
            else:
                w.add(f"*{labels[k]}: the dataset holds no contacts (output.contacts = false).*", "")
    w.add("## Cases", "", "| case | file | log | status | prepared | attempts |", "|---|---|---|---|---|---|")
    for c in man["cases"]:
        role = "yes" if c.get("prepares") else f"from `{c.get('seeded_from')}`"
        w.add(f"| {case_label(c, man)} | `{c['output']}` | `{c.get('log', '-')}` | {c['status']} | {role} | "
              f"{c.get('attempts', '-')} |")
    w.add("")
    path = os.path.join(outdir, REPORT_NAME)
    with open(path, "w") as fh:
        fh.write("\n".join(w.lines))
    return path


__all__ = ["combine_sweep", "unstack_cases", "make_sweep_report", "shear_figure", "energy_figure", "work_figure",
           "shares_figure", "case_label"]
