"""Speed against error: the demo shear test at several Courant numbers, both tangential models.

One sample is prepared and consolidated once; every case shears it (``grainlab run --from``)
with one tangential model at one Courant number, as the cases of a Dask sweep
(``dem_core.sweep``). For each case: the wall time of the shear phase, the closure residual of
the shear phase (relative to the boundary work), the largest overlap ratio, and the deviation of
tau(gamma) and eps_v(gamma) from the finest run of the same model: the RMS over gamma of the
difference, relative to the largest |tau| (|eps_v|) of the finest run, with both curves
interpolated on the finest run's gamma samples. DEM is chaotic: two runs that differ in dt
diverge particle by particle, so curve deviations level off at the sample's natural
fluctuation and cannot all fall below a tolerance; the peak stress ratio and the final dilation
are also compared, and the closure residual, which measures the integration error itself,
falls as dt falls.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

COURANTS = (1.0, 0.5, 0.2, 0.1, 0.05)
MODELS = ("mindlin", "coulomb")
OUTDIR = os.path.join("reports", "speed-vs-error")


def _shear_curves(path):
    from .output import attr_list, open_run

    ds = open_run(path)
    names = attr_list(ds, "phase_names")
    sel = np.flatnonzero(ds["phase"].values == names.index("shear"))
    s = ds.isel(time=sel)
    out = {k: np.asarray(s[k].values, dtype=float) for k in
           ("shear_strain", "shear_stress", "vertical_strain", "max_overlap_ratio", "stress_ratio")}
    out["summary"] = json.loads(ds.attrs.get("summary", "{}"))
    steps = np.asarray(ds["step"].values)
    # steps of the shear phase alone (the preparing case's file also holds its preparation)
    out["shear_steps"] = int(steps[sel[-1]] - (steps[sel[0] - 1] if sel[0] > 0 else 0))
    ds.close()
    return out


def analyse(manifest, outdir):
    """Rows of the speed-against-error table from a finished sweep folder."""
    cases = manifest["cases"]
    curves = {}
    for c in cases:
        if c.get("status") == "complete":
            curves[c["name"]] = (c, _shear_curves(os.path.join(outdir, c["output"])))
    rows = []
    for model in sorted({c["values"]["model.tangential"] for c, _ in curves.values()}):
        mine = [(c, cv) for c, cv in curves.values() if c["values"]["model.tangential"] == model]
        mine.sort(key=lambda t: -float(t[0]["values"]["simulation.courant"]))
        ref_c, ref = mine[-1]
        g = ref["shear_strain"]
        tau_scale = np.nanmax(np.abs(ref["shear_stress"]))
        ev_scale = max(np.nanmax(np.abs(ref["vertical_strain"])), 1e-12)
        for c, cv in mine:
            tau = np.interp(g, cv["shear_strain"], cv["shear_stress"])
            ev = np.interp(g, cv["shear_strain"], cv["vertical_strain"])
            s = cv["summary"]
            rows.append({
                "model": model, "courant": float(c["values"]["simulation.courant"]),
                "shear_seconds": s.get("shear_seconds", float("nan")),
                "steps": cv["shear_steps"],
                "closure": s.get("shear_closure_relative_to_work", float("nan")),
                "max_overlap_ratio": float(np.nanmax(cv["max_overlap_ratio"])),
                "tau_error": float(np.sqrt(np.nanmean((tau - ref["shear_stress"]) ** 2)) / tau_scale),
                "ev_error": float(np.sqrt(np.nanmean((ev - ref["vertical_strain"]) ** 2)) / ev_scale),
                "peak_stress_ratio": s.get("peak_stress_ratio", float("nan")),
                "peak_error": abs(s.get("peak_stress_ratio", math.nan) / ref["summary"]["peak_stress_ratio"] - 1),
                "final_vertical_strain": s.get("final_vertical_strain", float("nan")),
                "reference": c["name"] == ref_c["name"],
            })
    return rows


def recommend(rows, tolerance=0.01, floor_factor=1.5):
    """Per model, the largest C that passes each of three criteria (None: no tested C does).

    ``closure_only``: closure residual (the integration error itself) under ``tolerance``.
    ``all_errors``: closure, tau(gamma) and eps_v(gamma) deviations all under ``tolerance``.
    ``within_noise``: closure under ``tolerance`` and each curve deviation at most
    ``floor_factor`` times the chaotic floor, the deviation of the second-finest run from the
    finest (two runs that differ only in dt diverge particle by particle, so their curves
    differ by the sample's own fluctuation: a coarser C whose curves differ no more than that
    is indistinguishable from the finest run); ``noise_floor`` gives that floor.
    """
    out = {}
    for model in sorted({r["model"] for r in rows}):
        mine = sorted([r for r in rows if r["model"] == model], key=lambda r: r["courant"])
        coarse = [r for r in mine if not r["reference"]]
        good = [r["courant"] for r in coarse
                if r["closure"] < tolerance and r["tau_error"] < tolerance and r["ev_error"] < tolerance]
        closure_ok = [r["courant"] for r in mine if r["closure"] < tolerance]
        floor = None
        quiet = []
        if coarse:
            f = coarse[0]
            floor = {"courant": f["courant"], "tau_error": f["tau_error"], "ev_error": f["ev_error"]}
            for r in coarse:
                if (r["closure"] < tolerance and r["tau_error"] <= floor_factor * max(f["tau_error"], tolerance / floor_factor)
                        and r["ev_error"] <= floor_factor * max(f["ev_error"], tolerance / floor_factor)):
                    quiet.append(r["courant"])
                else:
                    break           # the largest C of an unbroken run from the finest
        out[model] = {"all_errors": max(good) if good else None,
                      "closure_only": max(closure_ok) if closure_ok else None,
                      "within_noise": max(quiet) if quiet else None,
                      "noise_floor": floor, "floor_factor": floor_factor}
    return out


def plot(rows, path):
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 4.2), layout="constrained")
    axes = fig.subplots(1, 3)
    for model, marker in zip(sorted({r["model"] for r in rows}), "os^"):
        rs = sorted([r for r in rows if r["model"] == model], key=lambda r: r["shear_seconds"])
        t = [r["shear_seconds"] for r in rs]
        for ax, key, label in zip(axes, ("closure", "tau_error", "ev_error"),
                                  ("closure residual / boundary work", "RMS deviation of tau(gamma) / max tau",
                                   "RMS deviation of eps_v(gamma) / max |eps_v|")):
            pts = [(x, r[key]) for x, r in zip(t, rs) if not (key != "closure" and r["reference"])]
            ax.loglog([p[0] for p in pts], [max(p[1], 1e-12) for p in pts], marker=marker, label=model)
            for x, r in zip(t, rs):
                if key == "closure" or not r["reference"]:
                    ax.annotate(f"C={r['courant']:g}", (x, max(r[key], 1e-12)), textcoords="offset points",
                                xytext=(4, 4), fontsize=7)
            ax.set_xlabel("wall time of the shear phase [s]")
            ax.set_ylabel(label + " [1]")
            ax.axhline(0.01, color="0.6", lw=0.8, ls="--")
    from matplotlib.ticker import NullFormatter

    for ax in axes:
        ax.xaxis.set_minor_formatter(NullFormatter())      # log-axis minor labels overlap
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    fig.suptitle("speed against error: demo shear test, one prepared sample (dashed: 1 %)")
    fig.savefig(path, dpi=130)


def markdown(rows, rec, command, meta):
    lines = ["# Speed against error", "", "Regenerate with:", "", "```", command, "```", "",
             meta, "",
             "| model | C | shear-phase wall time [s] | steps | closure residual / W_b | max overlap ratio | "
             "tau(gamma) RMS dev. | eps_v(gamma) RMS dev. | peak stress ratio | peak dev. | final eps_v |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ref = " (reference)" if r["reference"] else ""
        lines.append(f"| {r['model']} | {r['courant']:g}{ref} | {r['shear_seconds']:.1f} | {r['steps']} | "
                     f"{r['closure']:.2e} | {r['max_overlap_ratio']:.2e} | {r['tau_error']:.2e} | "
                     f"{r['ev_error']:.2e} | {r['peak_stress_ratio']:.4f} | {r['peak_error']:.2e} | "
                     f"{r['final_vertical_strain']:+.4f} |")
    lines += ["", "![speed against error](speed_vs_error.png)", "", "## Recommendation", ""]
    for model, v in rec.items():
        a, c, q, f = v["all_errors"], v["closure_only"], v.get("within_noise"), v.get("noise_floor")
        line = (f"- **{model}**: largest C whose closure residual (the integration error itself) is "
                f"under 1 %: {c if c is not None else 'none'}; with every error (closure, tau, eps_v) under "
                f"1 %: {a if a is not None else 'none of the tested'}")
        if f is not None:
            line += (f"; with the curves within {v['floor_factor']:g} x the chaotic floor (the deviation of "
                     f"C = {f['courant']:g} from the finest run: tau {f['tau_error']:.1%}, eps_v "
                     f"{f['ev_error']:.1%}): {q if q is not None else 'none'}")
        lines.append(line + ".")
    lines += ["", "Deviations of the curves are against the finest run (C = 0.05) of the same model. DEM is "
              "chaotic, so two runs with different dt take different particle paths and their curves differ "
              "at the level of the sample's own fluctuations; that floor, not the integration error, sets "
              "the curve deviations of the finer runs."]
    return "\n".join(lines) + "\n"


def run(outdir=OUTDIR, scene="demo", courants=COURANTS, models=MODELS, overrides=(), workers=None,
        progress=True, out=None, command=None):
    """Run (or resume) the study into ``outdir``; write the table, plot and JSON; return rows."""
    import sys

    from .sweep import plan_sweep, run_sweep

    out = out or sys.stdout
    os.makedirs(outdir, exist_ok=True)
    runs = os.path.join(outdir, "runs")
    plan = plan_sweep(scene, [("model.tangential", list(models)), ("simulation.courant", list(courants))],
                      overrides=list(overrides))
    manifest = run_sweep(plan, runs, workers=workers, progress=progress, out=out)
    rows = analyse(manifest, runs)
    rec = recommend(rows)
    plot(rows, os.path.join(outdir, "speed_vs_error.png"))
    command = command or "grainlab bench --speed-vs-error"
    meta = (f"Scene `{scene}` ({' '.join(overrides) or 'preset values'}); one prepared sample, "
            f"models {', '.join(models)}, Courant numbers {', '.join(f'{c:g}' for c in courants)}; "
            "each case on one thread, the cases run as Dask tasks (so wall times of concurrent cases "
            "share the machine).")
    with open(os.path.join(outdir, "README.md"), "w") as fh:
        fh.write(markdown(rows, rec, command, meta))
    with open(os.path.join(outdir, "speed_vs_error.json"), "w") as fh:
        json.dump({"rows": rows, "recommendation": rec}, fh, indent=1)
    print(markdown(rows, rec, command, meta), file=out)
    return rows
