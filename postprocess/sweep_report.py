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
"""
from __future__ import annotations

import json
import math
import os
import shlex

import numpy as np

from dem_core.ledger import D_F, D_R
import energy
from energy._io import attr_json, frame_index, phase_names

from . import shear as _shear
from .paper import trend

#: shear-phase series carried into the combined dataset (dataset name -> combined name)
SERIES = {"shear_stress": "shear_stress", "stress_ratio": "stress_ratio", "normal_stress": "normal_stress",
          "cap_displacement": "vertical_displacement", "vertical_strain": "vertical_strain",
          "shear_strain": "shear_strain"}


def _manifest(folder):
    from lab.sweep import read_manifest  # noqa: PLC0415 - the manifest format lives with the engine

    return read_manifest(folder)


def _complete_cases(folder, man):
    import netCDF4

    out = []
    for c in man["cases"]:
        path = os.path.join(folder, c["output"])
        if c.get("status") != "complete" or not os.path.isfile(path):
            continue
        with netCDF4.Dataset(path) as nc:
            if nc.getncattr("run_status") != "complete":
                continue
            target = float(nc.getncattr("target_displacement"))
        out.append((c, path, target))
    return out


def _case_scalars(ds):
    """Per-case values from the full-rate shear samples (stress ratios, dilation, energy shares,
    closure, shear band)."""
    out = {}
    resp = _shear.shear_response(ds)
    v = resp.values
    for k in ("stress_ratio_peak", "stress_ratio_residual", "tau_peak", "tau_residual", "gamma_at_peak",
              "u_at_peak", "epsilon_v_final", "epsilon_v_min", "dilation_angle_max", "dilation_angle_at_peak"):
        out[k] = float(v.get(k, np.nan))
    if "cap_displacement" in ds:
        h = resp.curve["h"].values if "h" in resp.curve else np.asarray(ds["cap_displacement"].values)
        out["vertical_displacement_final"] = float(h[-1])
    b = energy.balance(ds, "shear")
    s = b.summary
    out.update(shear_work=s["work"], shear_dissipation=s["dissipation"], shear_state_change=s["state_change"],
               shear_model=s["model"], closure_residual=s["residual"],
               closure_residual_max_relative=s["residual_relative"])
    tr = energy.terms(ds, "shear")
    D = float(s["dissipation"])
    W = float(s["work"])
    # the dissipation per unit of the work a frictional plane would take, sigma_n A u: the
    # sample's dissipation as an effective friction coefficient, comparable across sizes
    sig, area = (float(ds.attrs.get(k, np.nan)) for k in ("normal_stress_target", "area_A0"))
    u_end = float(np.nanmax(np.asarray(ds["shear_displacement"].values, dtype=float)))
    out["dissipation_normalised"] = D / (sig * area * u_end) if sig * area * u_end > 0 else np.nan
    idx = _shear.shear_samples(ds)
    if "sliding_contacts" in ds and "contacts" in ds:
        n_all = np.asarray(ds["contacts"].values[idx], dtype=float) + (
            np.asarray(ds["wall_contacts"].values[idx], dtype=float) if "wall_contacts" in ds else 0.0)
        slide = np.asarray(ds["sliding_contacts"].values[idx], dtype=float)
        out["sliding_fraction"] = float(np.nanmean(np.where(n_all > 0, slide / np.maximum(n_all, 1.0), np.nan)))
    for t in energy.term_names(ds, "dissipation"):
        out[f"share_{t}"] = float(tr[t].values[-1]) / D if D else np.nan
    for t in energy.term_names(ds, "model"):
        out[f"work_share_{t}"] = float(tr[t].values[-1]) / W if W else np.nan
    try:
        idx = [i for i, p in enumerate(np.asarray(ds["frame_phase"].values)) if p == phase_names(ds).index("shear")]
        em = energy.maps(ds, idx[-1] if idx else frame_index(ds, -1), phase="shear")
        if em.band is not None:
            out.update(band_z_low=em.band.z_low, band_z_high=em.band.z_high, band_thickness=em.band.thickness,
                       band_fraction=em.band.fraction, band_concentration=em.band.concentration,
                       band_z_center=em.band.z_center)
    except (ValueError, IndexError, KeyError):
        pass
    return out


def _preprocess(grid):
    """``open_mfdataset`` preprocess: one case's shear phase on the common u grid."""
    import xarray as xr

    def pre(ds):
        tr = energy.terms(ds, "shear")
        u_all = np.asarray(tr["shear_displacement"].values, dtype=float)
        ok = np.isfinite(u_all)
        u = u_all[ok]
        order = np.argsort(u, kind="stable")
        u = u[order]
        k0 = int(tr.attrs["start_index"])
        sel = np.flatnonzero(ok)[order]
        out = xr.Dataset(coords={"u": ("u", grid, {"units": "m", "long_name": "shear displacement"})})

        def put(name, values, attrs):
            vals = np.asarray(values, dtype=float)[sel]
            out[name] = ("u", np.interp(grid, u, vals, right=np.nan), attrs)

        for src, dst in SERIES.items():
            if src in ds:
                put(dst, ds[src].values[k0:], {"units": ds[src].attrs.get("units", ""),
                                               "long_name": ds[src].attrs.get("long_name", src)})
        for t in energy.term_names(ds):
            put(f"energy_{t}", tr[t].values, {"units": "J", "kind": tr[t].attrs["kind"],
                                              "long_name": tr[t].attrs["long_name"] + " (since the start of shearing)"})
        for agg in ("work", "dissipation", "state_change", "model", "residual"):
            put(agg, tr[agg].values, {"units": "J", "long_name": tr[agg].attrs["long_name"] + " (shear phase)"})
        groups = attr_json(ds, "wall_groups")
        if "work_boundary_wall" in tr and len(groups) == tr.sizes.get("wall", -1):
            ww = np.asarray(tr["work_boundary_wall"].values, dtype=float)
            for g in dict.fromkeys(groups):
                cols = [k for k, x in enumerate(groups) if x == g]
                put(f"work_walls_{g}", ww[:, cols].sum(axis=1),
                    {"units": "J", "long_name": f"work done on the particles by the walls of group {g!r} "
                                                "since the start of shearing"})
        for k, v in _case_scalars(ds).items():
            out[k] = ((), v)
        for a in ("sample_height_H0", "porosity", "coordination_number", "shear_speed", "inertial_number",
                  "courant", "courant_paper", "dt", "shear_plane_height"):
            if a in ds.attrs:
                out[a] = ((), float(ds.attrs[a]))
        out["u_end"] = ((), float(u[-1]) if u.size else np.nan, {"units": "m"})
        out.attrs = {}
        return out

    return pre


def combine_sweep(folder, points=201, unstack=True):
    """The shear phase of every complete case of a sweep folder, in one ``xarray.Dataset``.

    Read with ``xarray.open_mfdataset`` (``preprocess`` puts each case on the common
    shear-displacement grid ``u``; see the module docstring for why), concatenated along
    ``case``; the varied keys are coordinates along ``case`` (named by the manifest's short
    dimension names, the full key in their ``key`` attribute), and with ``unstack`` (product
    sweeps) ``case`` becomes one dimension per varied key. ``wall_seconds`` (the sweep's wall
    time of each case) and ``prepared`` (the case ran its own preparation) come from the
    manifest. Loaded into memory; the files are closed on return.
    """
    import xarray as xr

    folder = os.fspath(folder)
    man = _manifest(folder)
    cases = _complete_cases(folder, man)
    if not cases:
        raise ValueError(f"{folder}: no complete case to combine")
    umax = max(t for _, _, t in cases)
    grid = np.linspace(0.0, umax, int(points))
    paths = [p for _, p, _ in cases]
    import dask

    # the files are read here, in this process: a distributed Client that happens to be open
    # (a sweep's) would otherwise become dask's scheduler and ship every read to its workers
    with dask.config.set(scheduler="synchronous"), \
            xr.open_mfdataset(paths, preprocess=_preprocess(grid), combine="nested", concat_dim="case",
                              data_vars="all", coords="minimal", compat="override", join="exact",
                              decode_timedelta=False, parallel=False) as mf:
        comb = mf.load()
    names = [c["name"] for c, _, _ in cases]
    comb = comb.assign_coords(case=("case", names))
    dims = []
    for v in man["varied"]:
        d = v["dimension"]
        vals = [c["values"][v["key"]] for c, _, _ in cases]
        comb = comb.assign_coords({d: ("case", vals, {"key": v["key"]})})
        dims.append(d)
    comb["wall_seconds"] = ("case", np.array([c.get("wall_seconds") or np.nan for c, _, _ in cases], dtype=float),
                            {"units": "s", "long_name": "wall time of the case in the sweep"})
    comb["prepared"] = ("case", np.array([1 if c.get("prepares") else 0 for c, _, _ in cases], dtype=np.int8),
                        {"units": "1", "long_name": "1 if the case ran its own preparation and consolidation, "
                                                    "0 if it started from another case's checkpoint"})
    comb.attrs.update({"sweep_folder": os.fspath(folder), "scene": man.get("scene", ""),
                       "varied_keys": json.dumps([v["key"] for v in man["varied"]]),
                       "varied_dimensions": json.dumps(dims), "mode": man.get("mode", "product"),
                       "combination": "each case's shear phase interpolated onto a common shear-displacement "
                                      "grid u, concatenated along case (xarray.open_mfdataset, nested)"})
    return unstack_cases(comb) if unstack else comb


def unstack_cases(comb):
    """A product sweep's combined dataset with ``case`` replaced by one dimension per varied key
    (a zip sweep's is returned as it is)."""
    if comb.attrs.get("mode", "product") != "product" or "case" not in comb.dims:
        return comb
    dims = json.loads(comb.attrs["varied_dimensions"])
    comb = comb.drop_vars("case")
    if len(dims) == 1:          # one key: its values index the cases directly
        return comb.swap_dims({"case": dims[0]})
    return comb.set_index(case=dims).unstack("case")


# ------------------------------------------------------------------ figures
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


# ------------------------------------------------------------------ the report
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


def make_sweep_report(folder, outdir, command=None, *, tolerance=1e-3, dpi=110, points=201):
    """Write ``outdir/README.md`` (and PNG figures, and ``sweep_combined.nc``) for a sweep folder;
    returns the path of the report."""
    from . import plots as P
    from .report import REPORT_NAME, _Writer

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

                from .report import _map_bins, _paper_snapshot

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

                from .report import _paper_snapshot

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
