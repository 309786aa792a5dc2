"""The Markdown tables and notes of a run's section in the report (``postprocess.report``): the
run's metadata (scene, model, dt and both Courant numbers, shear attributes), the material pairs
the contact pass used, a DataFrame as a table (the energy-map summary), the contact terms split
between spheres and walls, what a stopped run's dataset lacks, and what the tangential terms
mean under the history-free laws."""
from __future__ import annotations

import math

import numpy as np

import energy
from energy._io import is_shear, phase_names, reached

from . import shear as _shear


#: what the tangential terms mean under each history-free law (printed under the closure table)
TANGENTIAL_NOTES = {
    "coulomb": ("With the regularised Coulomb law (`model.tangential = \"coulomb\"`, "
                "F = -min(mu Fn, Ct |v_t|) t) the force below its cap is a dashpot: D_t "
                "(tangential damping) is that law's **sub-cap friction**, and D_f only the work "
                "done while the cap holds it (sliding)."),
    "coulomb_paper": ("With the paper's Coulomb-only law (`model.tangential = \"coulomb_paper\"`, "
                      "the full mu Fn against the slip velocity, no history) every moving contact "
                      "slides: its work is D_f, and contacts that should stick chatter, so D_f "
                      "depends on the time step (about in proportion to dt)."),
}


def _fmt(v, unit=""):
    if v is None:
        return "-"
    if isinstance(v, (float, np.floating)):
        if math.isnan(v):
            return "-"
        return f"{v:.4g}" + (f" {unit}" if unit else "")
    return f"{v}" + (f" {unit}" if unit else "")


def _meta_table(ds, path):
    a = ds.attrs
    rows = [("file", f"`{path}`"), ("scene title", a.get("title", "-")), ("run status", a.get("run_status", "-")),
            ("software", a.get("source", "-")), ("git revision", a.get("git_revision", "-")),
            ("contact model", f"`{a.get('contact_model', '-')}`"), ("tangential model", a.get("tangential_model", "-")),
            ("time step dt", _fmt(float(a["dt"]), "s") if "dt" in a else "-"),
            ("Courant number C: Rayleigh / paper Formula 4",
             (_fmt(float(a["courant"])) + " / " + (_fmt(float(a["courant_paper"])) if "courant_paper" in a else "-"))
             if "courant" in a else "-"),
            ("time-step rule of the scene", a.get("time_step_rule", "rayleigh") if a.get("time_step_rule") in
             ("rayleigh", "paper") else "rayleigh"),
            ("time step definition", a.get("time_step_definition", "-")),
            ("normal force clamp", a.get("normal_force_clamp", "-")),
            ("particles", _fmt(int(ds.sizes.get("particle", 0)))), ("walls", ", ".join(energy.wall_names(ds)) or "-"),
            ("time samples / frames", f"{ds.sizes.get('time', 0)} / {ds.sizes.get('frame', 0)}"),
            ("simulated time", _fmt(float(ds["time"].values[-1]), "s") if ds.sizes.get("time", 0) else "-"),
            ("phases", ", ".join(phase_names(ds)) or "-"),
            ("wall-clock / compile time", f"{_fmt(a.get('wall_seconds'), 's')} / {_fmt(a.get('compile_seconds'), 's')}")]
    for key in _shear.SHEAR_ATTRS:
        if key in a:
            rows.append((key, _fmt(a[key])))
    lines = ["| item | value |", "|---|---|"] + [f"| {k} | {str(v).replace('|', '/')} |" for k, v in rows]
    return "\n".join(lines)


def _pair_table(ds):
    """The material pairs the contact pass used (dataset variables pair_*), or None for a
    dataset written before they were stored."""
    if "pair_friction" not in ds or "material_name" not in ds:
        return None
    raw = np.asarray(ds["material_name"].values)
    names = [x.decode() if isinstance(x, bytes) else str(x) for x in
             (raw if raw.ndim == 1 else [b"".join(r).rstrip(b"\0") for r in raw])]
    cols = [("pair_friction", "mu"), ("pair_rolling_friction", "mu_r [m]"), ("pair_damping_normal", "Dn"),
            ("pair_damping_tangential", "Dt"), ("pair_effective_modulus", "E* [Pa]"),
            ("pair_effective_shear_modulus", "G* [Pa]")]
    vals = {k: np.asarray(ds[k].values, dtype=float) for k, _l in cols if k in ds}
    lines = ["| pair | " + " | ".join(l for k, l in cols if k in vals) + " |", "|---|" + "---|" * len(vals)]
    for a in range(len(names)):
        for b in range(a, len(names)):
            if vals["pair_effective_modulus"][a, b] <= 0 if "pair_effective_modulus" in vals else False:
                continue                      # two walls never meet
            lines.append(f"| {names[a]} - {names[b]} | " + " | ".join(f"{vals[k][a, b]:.4g}" for k in vals) + " |")
    return "\n".join(lines)


def _df_markdown(df, float_fmt="{:.4g}"):
    cols = list(df.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in df.iterrows():
        cells = []
        for c in cols:
            v = r[c]
            cells.append(float_fmt.format(v) if isinstance(v, (float, np.floating)) and math.isfinite(v)
                         else ("-" if isinstance(v, (float, np.floating)) else str(v)))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _missing_notes(ds) -> list:
    """What a stopped run's dataset lacks, in words, for the top of its section."""
    notes = []
    status = str(ds.attrs.get("run_status", "unknown"))
    if status != "complete":
        notes.append(f"The run did not complete: {status}. Everything below is what it wrote before it ended.")
    if not ds.sizes.get("frame", 0):
        notes.append("The dataset holds no frames: no energy maps, force networks or fabric.")
    if is_shear(ds) and not reached(ds, "shear"):
        notes.append("The run never reached the shear phase: no shear response, Formula 5 or shear-phase closure.")
    warn = ds.attrs.get("warnings")
    if warn and warn != "[]":
        import json

        for text in json.loads(warn):
            notes.append(f"Warning from the run: {text}")
    return notes


def _split_table(ds, split, phase):
    """Markdown: each contact term, its sphere-sphere and sphere-wall parts, the walls that
    hold at least 1 % of it."""
    tr = energy.terms(ds, phase)
    lines = ["| term | total [J] | sphere-sphere [J] | sphere-wall [J] | walls' share | largest wall parts |",
             "|---|---|---|---|---|---|"]
    for t in split.attrs["terms"].split(", "):
        total = float(tr[t].values[-1])
        if total == 0.0:
            continue
        walls = float(split[f"{t}_walls"].values[-1])
        per = np.asarray(split[f"{t}_wall"].values[-1], dtype=float)
        order = [k for k in np.argsort(-np.abs(per)) if abs(per[k]) >= 0.01 * abs(total)][:4]
        top = ", ".join(f"{split['wall'].values[k]} {per[k] / total:.1%}" for k in order) or "-"
        lines.append(f"| {energy.label(t)} | {total:.4g} | {float(split[f'{t}_spheres'].values[-1]):.4g} | "
                     f"{walls:.4g} | {walls / total:.1%} | {top} |")
    return "\n".join(lines)
