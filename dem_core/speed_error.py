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
                "steps": s.get("steps"),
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


def recommend(rows, tolerance=0.01):
    """Per model: the largest C whose closure residual, tau and eps_v errors are all below tolerance."""
    out = {}
    for model in sorted({r["model"] for r in rows}):
        good = [r["courant"] for r in rows if r["model"] == model and not r["reference"]
                and r["closure"] < tolerance and r["tau_error"] < tolerance and r["ev_error"] < tolerance]
        closure_ok = [r["courant"] for r in rows if r["model"] == model and r["closure"] < tolerance]
        out[model] = {"all_errors": max(good) if good else None,
                      "closure_only": max(closure_ok) if closure_ok else None}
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
    for ax in axes:
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    fig.suptitle("speed against error: demo shear test, one prepared sample (dashed: 1 %)")
    fig.savefig(path, dpi=130)


def markdown(rows, rec, command, meta):
    lines = [f"# Speed against error", "", "Regenerate with:", "", "```", command, "```", "",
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
        a, c = v["all_errors"], v["closure_only"]
        lines.append(f"- **{model}**: largest C with every error (closure, tau, eps_v) under 1 %: "
                     f"{a if a is not None else 'none of the tested'}; largest C whose closure residual "
                     f"(the integration error itself) is under 1 %: {c if c is not None else 'none'}.")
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
