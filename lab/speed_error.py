"""Speed against error: the demo shear test at several Courant numbers and tangential models,
each on an ensemble of independently prepared samples.

DEM is chaotic: two runs that differ only in dt diverge particle by particle, so the deviation
of one run from a finer one levels off at the sample's natural fluctuation and says nothing
about the time step once it gets there. The error measure therefore compares ensembles: every
seed of ``sample.seed`` prepares and consolidates its own sample, and every case shears one
of them (``grainlab run --from``) with one tangential model at one Courant number, as the cases
of a Dask sweep (``lab.sweep``). For each model and C, on a common shear-strain grid:

- the ensemble mean of tau(gamma) and eps_v(gamma) over the seeds, and of the peak stress ratio;
- the spread: the standard deviation over the seeds at the finest C (pointwise, then its RMS
  over gamma for the curves), the sample-to-sample scatter a measurement cannot beat;
- the deviation: the RMS over gamma of (ensemble mean at C - ensemble mean at the finest C),
  and the difference of the mean peaks.

A C is **within the spread** when all three deviations are at most their spreads and its
closure residual (the integration error itself, which does fall with dt) is under 1 % of the
boundary work in every seed; the recommendation is the largest C below which every tested C
is within the spread. Curves are relative to the largest |tau| and |eps_v| of the finest
ensemble mean.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np

SEEDS = (7, 8, 9)
COURANTS = (1.0, 0.5, 0.2, 0.1)
MODELS = ("mindlin", "coulomb", "coulomb_paper")
OUTDIR = os.path.join("reports", "speed-vs-error")
GRID = 200          # shear-strain points of the common grid


def _shear_curves(path):
    from dem_core.output import attr_list, open_run

    ds = open_run(path)
    names = attr_list(ds, "phase_names")
    sel = np.flatnonzero(ds["phase"].values == names.index("shear"))
    s = ds.isel(time=sel)
    out = {k: np.asarray(s[k].values, dtype=float) for k in
           ("shear_strain", "shear_stress", "vertical_strain", "max_overlap_ratio", "stress_ratio")}
    out["summary"] = json.loads(ds.attrs.get("summary", "{}"))
    out["courant_paper"] = float(ds.attrs.get("courant_paper", math.nan))
    steps = np.asarray(ds["step"].values)
    # steps of the shear phase alone (the preparing case's file also holds its preparation)
    out["shear_steps"] = int(steps[sel[-1]] - (steps[sel[0] - 1] if sel[0] > 0 else 0))
    ds.close()
    return out


def _rms(x):
    x = np.asarray(x, dtype=float)
    return float(np.sqrt(np.nanmean(x ** 2))) if np.isfinite(x).any() else math.nan


def analyse(manifest, outdir):
    """Rows of the speed-against-error table (one per model and C) from a finished sweep
    folder, and the per-seed rows (one per case)."""
    curves = {}
    for c in manifest["cases"]:
        if c.get("status") == "complete":
            v = c["values"]
            key = (v["model.tangential"], float(v["simulation.courant"]), v.get("sample.seed", 0))
            curves[key] = (c, _shear_curves(os.path.join(outdir, c["output"])))
    rows, per_seed = [], []
    for model in sorted({k[0] for k in curves}):
        mine = {k: cv for k, cv in curves.items() if k[0] == model}
        courants = sorted({k[1] for k in mine}, reverse=True)
        ref_c = courants[-1]
        g_max = min(float(np.nanmax(cv["shear_strain"])) for _c, cv in mine.values())
        grid = np.linspace(0.0, g_max, GRID)

        def ensemble(courant):
            cases = [(k[2], cv) for k, (_c, cv) in sorted(mine.items(), key=lambda t: str(t[0][2]))
                     if k[1] == courant]
            tau = np.array([np.interp(grid, cv["shear_strain"], cv["shear_stress"]) for _s, cv in cases])
            ev = np.array([np.interp(grid, cv["shear_strain"], cv["vertical_strain"]) for _s, cv in cases])
            peak = np.array([cv["summary"].get("peak_stress_ratio", math.nan) for _s, cv in cases])
            return cases, tau, ev, peak

        _r, tau_r, ev_r, peak_r = ensemble(ref_c)
        n_ref = tau_r.shape[0]
        tau_mean_r, ev_mean_r = tau_r.mean(axis=0), ev_r.mean(axis=0)
        tau_scale = float(np.nanmax(np.abs(tau_mean_r))) or 1.0
        ev_scale = max(float(np.nanmax(np.abs(ev_mean_r))), 1e-12)
        spread = {"tau": _rms(tau_r.std(axis=0, ddof=1)) / tau_scale if n_ref > 1 else math.nan,
                  "ev": _rms(ev_r.std(axis=0, ddof=1)) / ev_scale if n_ref > 1 else math.nan,
                  "peak": float(np.std(peak_r, ddof=1)) if n_ref > 1 else math.nan}
        for courant in courants:
            cases, tau, ev, peak = ensemble(courant)
            dev = {"tau": _rms(tau.mean(axis=0) - tau_mean_r) / tau_scale,
                   "ev": _rms(ev.mean(axis=0) - ev_mean_r) / ev_scale,
                   "peak": abs(float(np.mean(peak)) - float(np.mean(peak_r)))}
            within = {k: bool(dev[k] <= spread[k]) if math.isfinite(spread[k]) else None for k in dev}
            closure = max(cv["summary"].get("shear_closure_relative_to_work", math.nan) for _s, cv in cases)
            ok = None if None in within.values() else bool(all(within.values()) and closure < 0.01)
            rows.append({
                "model": model, "courant": courant, "seeds": len(cases),
                "courant_paper": float(np.nanmean([cv["courant_paper"] for _s, cv in cases])),
                "shear_seconds": float(np.median([cv["summary"].get("shear_seconds", math.nan) for _s, cv in cases])),
                "steps": int(cases[0][1]["shear_steps"]),
                "closure": closure,
                "max_overlap_ratio": max(float(np.nanmax(cv["max_overlap_ratio"])) for _s, cv in cases),
                "tau_deviation": dev["tau"], "ev_deviation": dev["ev"], "peak_deviation": dev["peak"],
                "tau_spread": spread["tau"], "ev_spread": spread["ev"], "peak_spread": spread["peak"],
                "peak_stress_ratio": float(np.mean(peak)),
                "final_vertical_strain": float(np.mean(ev[:, -1])),
                "within_spread": within, "acceptable": ok, "reference": courant == ref_c,
                "grid_gamma": grid.tolist(), "tau_mean": tau.mean(axis=0).tolist(),
                "ev_mean": ev.mean(axis=0).tolist(),
                "tau_std": tau.std(axis=0, ddof=1).tolist() if len(cases) > 1 else None,
                "ev_std": ev.std(axis=0, ddof=1).tolist() if len(cases) > 1 else None,
            })
            for seed, cv in cases:
                s = cv["summary"]
                per_seed.append({"model": model, "courant": courant, "seed": seed,
                                 "shear_seconds": s.get("shear_seconds", math.nan),
                                 "closure": s.get("shear_closure_relative_to_work", math.nan),
                                 "peak_stress_ratio": s.get("peak_stress_ratio", math.nan),
                                 "final_vertical_strain": s.get("final_vertical_strain", math.nan)})
    return rows, per_seed


def recommend(rows, tolerance=0.01):
    """Per model: ``within_spread``, the largest C such that it and every finer tested C are
    within the ensemble spread (None: none coarser than the finest, or fewer than two seeds);
    ``closure_only``, the largest C whose closure residual is under ``tolerance`` in every seed;
    and the reference spread."""
    out = {}
    for model in sorted({r["model"] for r in rows}):
        mine = sorted([r for r in rows if r["model"] == model], key=lambda r: r["courant"])
        chain = []
        for r in mine[1:]:
            if r["acceptable"]:
                chain.append(r["courant"])
            else:
                break
        ref = mine[0]
        out[model] = {"within_spread": max(chain) if chain else None,
                      "closure_only": max([r["courant"] for r in mine if r["closure"] < tolerance], default=None),
                      "reference_courant": ref["courant"], "seeds": ref["seeds"],
                      "spread": {"tau": ref["tau_spread"], "ev": ref["ev_spread"], "peak": ref["peak_spread"]}}
    return out


def plot(rows, path):
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    fig = Figure(figsize=(14, 4.2), layout="constrained")
    axes = fig.subplots(1, 4)
    keys = (("closure", "closure residual / boundary work (worst seed)", None),
            ("tau_deviation", "ensemble-mean tau(gamma): RMS deviation / max tau", "tau_spread"),
            ("ev_deviation", "ensemble-mean eps_v(gamma): RMS deviation / max |eps_v|", "ev_spread"),
            ("peak_deviation", "mean peak tau/sigma_n: deviation", "peak_spread"))
    for k, (model, marker) in enumerate(zip(sorted({r["model"] for r in rows}), "os^D")):
        color = f"C{k}"
        rs = sorted([r for r in rows if r["model"] == model], key=lambda r: r["shear_seconds"])
        for ax, (key, label, spread) in zip(axes, keys):
            pts = [r for r in rs if key == "closure" or not r["reference"]]
            ax.loglog([r["shear_seconds"] for r in pts], [max(r[key], 1e-12) for r in pts], marker=marker,
                      color=color, label=model)
            for r in pts:
                ax.annotate(f"C={r['courant']:g}", (r["shear_seconds"], max(r[key], 1e-12)),
                            textcoords="offset points", xytext=(4, 4), fontsize=7)
            if spread and rs and math.isfinite(rs[0][spread]):
                ax.axhline(rs[0][spread], color=color, lw=1, ls="--")
            ax.set_xlabel("median wall time of a shear phase [s]")
            ax.set_ylabel(label + " [1]")
    axes[0].axhline(0.01, color="0.6", lw=0.8, ls="--")
    for ax in axes:
        ax.xaxis.set_minor_formatter(NullFormatter())
        ax.legend(fontsize=8)
        ax.grid(True, which="both", lw=0.3)
    n = max((r["seeds"] for r in rows), default=0)
    fig.suptitle(f"speed against error: demo shear test, {n} samples per case; dashed: the spread of the "
                 "samples at the finest C (closure: 1 %)")
    fig.savefig(path, dpi=130)


def plot_curves(rows, path):
    """Per model: the ensemble-mean tau(gamma) and eps_v(gamma) at every C over the finest C's
    mean +- one standard deviation of the samples."""
    from matplotlib.figure import Figure

    models = sorted({r["model"] for r in rows})
    fig = Figure(figsize=(11, 3.2 * len(models) + 0.6), layout="constrained")
    axes = fig.subplots(len(models), 2, squeeze=False)
    for a_row, model in zip(axes, models):
        mine = sorted([r for r in rows if r["model"] == model], key=lambda r: -r["courant"])
        for ax, key, scale, label in ((a_row[0], "tau", 1e-3, "tau [kPa]"), (a_row[1], "ev", 100.0, "eps_v [%]")):
            for k, r in enumerate(mine):
                g = np.asarray(r["grid_gamma"]) * 100
                m = np.asarray(r[f"{key}_mean"]) * scale
                if r["reference"] and r[f"{key}_std"] is not None:
                    sd = np.asarray(r[f"{key}_std"]) * scale
                    ax.fill_between(g, m - sd, m + sd, color="0.8", label=f"C = {r['courant']:g}: mean +- 1 sd")
                ax.plot(g, m, lw=1.6 if r["reference"] else 1.0, color="k" if r["reference"] else f"C{k}",
                        label=f"C = {r['courant']:g}")
            ax.set(xlabel="shear strain gamma [%]", ylabel=label, title=f"{model}: ensemble means")
            ax.legend(fontsize=7)
    fig.savefig(path, dpi=110)


def markdown(rows, rec, command, meta):
    lines = ["# Speed against error", "", "Regenerate with:", "", "```", command, "```", "", meta, "",
             "Every case shears its own prepared sample (one per seed); the deviations compare the "
             "ensemble mean at each C with the ensemble mean at the finest C, the spreads are the standard "
             "deviation of the samples at the finest C (method: `lab/speed_error.py`). C is the "
             "Courant number of the Rayleigh time; C_paper the same time step in the paper's Formula 4.", "",
             "| model | C | C_paper | seeds | shear wall time [s] (median) | steps | closure / W_b (worst) | "
             "max overlap | tau dev. / spread | eps_v dev. / spread | peak tau/sigma_n (mean) | peak dev. / spread | "
             "within the spread |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        ref = " (finest)" if r["reference"] else ""
        verdict = "-" if r["reference"] else ("needs 2 seeds" if r["acceptable"] is None else
                                               ("yes" if r["acceptable"] else "no"))
        lines.append(f"| {r['model']} | {r['courant']:g}{ref} | {r['courant_paper']:.3g} | {r['seeds']} | "
                     f"{r['shear_seconds']:.1f} | {r['steps']} | {r['closure']:.2e} | {r['max_overlap_ratio']:.2e} | "
                     f"{r['tau_deviation']:.2e} / {r['tau_spread']:.2e} | {r['ev_deviation']:.2e} / {r['ev_spread']:.2e} | "
                     f"{r['peak_stress_ratio']:.4f} | {r['peak_deviation']:.4f} / {r['peak_spread']:.4f} | {verdict} |")
    lines += ["", "![speed against error](speed_vs_error.png)", "",
              "![ensemble means](speed_vs_error_curves.png)", "", "## Recommendation", ""]
    for model, v in rec.items():
        q, c, s = v["within_spread"], v["closure_only"], v["spread"]
        lines.append(
            f"- **{model}**: the largest C whose ensemble means of tau(gamma), eps_v(gamma) and the peak lie within "
            f"the spread of {v['seeds']} samples (tau {s['tau']:.1%}, eps_v {s['ev']:.1%}, peak {s['peak']:.3f}) "
            f"at C = {v['reference_courant']:g}, with every finer C too: "
            f"{q if q is not None else 'none coarser than the finest'}; "
            f"the largest C whose closure residual is under 1 %: {c if c is not None else 'none'}.")
    return "\n".join(lines) + "\n"


def run(outdir=OUTDIR, scene="demo", courants=COURANTS, models=MODELS, seeds=SEEDS, overrides=(), workers=None,
        progress=True, out=None, command=None):
    """Run (or resume) the study into ``outdir``; write the table, plots and JSON; return the
    rows (one per model and C)."""
    import sys

    from lab.sweep import plan_sweep, run_sweep

    out = out or sys.stdout
    if len(seeds) < 2:
        raise ValueError("the speed-against-error study needs at least two seeds (three or more to measure a spread)")
    os.makedirs(outdir, exist_ok=True)
    runs = os.path.join(outdir, "runs")
    plan = plan_sweep(scene, [("sample.seed", list(seeds)), ("model.tangential", list(models)),
                              ("simulation.courant", list(courants))], overrides=list(overrides))
    manifest = run_sweep(plan, runs, workers=workers, progress=progress, out=out)
    rows, per_seed = analyse(manifest, runs)
    rec = recommend(rows)
    plot(rows, os.path.join(outdir, "speed_vs_error.png"))
    plot_curves(rows, os.path.join(outdir, "speed_vs_error_curves.png"))
    command = command or "grainlab bench --speed-vs-error"
    meta = (f"Scene `{scene}` ({' '.join(overrides) or 'preset values'}); samples prepared with seeds "
            f"{', '.join(str(s) for s in seeds)}; models {', '.join(models)}; Courant numbers "
            f"{', '.join(f'{c:g}' for c in courants)}; each case on one thread, the cases run as Dask tasks "
            "(so wall times of concurrent cases share the machine).")
    text = markdown(rows, rec, command, meta)
    with open(os.path.join(outdir, "README.md"), "w") as fh:
        fh.write(text)
    with open(os.path.join(outdir, "speed_vs_error.json"), "w") as fh:
        json.dump({"rows": rows, "per_seed": per_seed, "recommendation": rec}, fh, indent=1)
    print(text, file=out)
    return rows
