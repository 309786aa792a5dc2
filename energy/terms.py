"""Every term of the work-energy ledger (docs/model.md section 7) as a time series.

Terms are found by the ``energy_kind`` attribute of the ``energy_<term>`` variables
(``state``, ``dissipation``, ``model`` or ``work``), never from a hard-coded list, so a term a future
solver adds (``elastic_rolling``, ``dissipated_global_damping``...) appears here unchanged.
The boundary work per wall comes from ``wall_work(time, wall)`` (it sums to the ``work`` terms;
``check_wall_work`` says how well).

Closure, as the solver books it:

    W_b = d(E_kt + E_kr + E_p + E_n + E_t) + D_n + D_t + D_f + D_r + X_t + R

``model`` terms (X_t, the tangential spring residue of the non-conservative incremental Mindlin
spring) enter the closure beside the dissipation but are not dissipation: they may have either
sign.

The paper's rotation energy E_M = sum T . dphi is *not* in the datasets and cannot be derived
from them: it is a transfer inside the tangential work (docs/model.md section 7), and computing it
would need the tangential torque and the rotation increment of every contact at every step,
which the file does not keep (frames hold snapshots, not time integrals). It is listed in
``NOT_DERIVABLE`` and never added to the balance.
"""
from __future__ import annotations

import numpy as np

from ._io import ledger_names, open_dataset, phase_names, phase_start, wall_names

KINDS = ("state", "dissipation", "model", "work")

#: short symbols for the known terms (a term without one is shown by its name)
SYMBOL = {
    # the ledger's terms, from its term table, and symbols for terms a future solver may add
    **ledger_names.SYMBOL,
    "elastic_rolling": "E_r", "elastic_cohesion": "E_c", "dissipated_global_damping": "D_g",
    "work_external": "W_ext",
}

#: diagnostics of the paper a dataset cannot give, with the reason
NOT_DERIVABLE = {
    "rotation_energy_E_M": (
        "the paper's rotation energy E_M = sum T.dphi is a transfer inside the tangential work "
        "(docs/model.md section 7), not a separate sink; the datasets do not keep the per-step "
        "tangential torques and rotation increments it needs, so it is not derivable from a file "
        "and is never added to the balance"),
}


def symbol(term: str) -> str:
    return SYMBOL.get(term, term)


def label(term: str) -> str:
    """'E_kt (kinetic translational)' style label."""
    text = term.replace("dissipated_", "").replace("_", " ")
    return f"{symbol(term)} ({text})" if term in SYMBOL else text


def term_kinds(ds) -> dict:
    """{term: kind} for every ``energy_<term>`` variable with an ``energy_kind`` attribute,
    in dataset order."""
    ds = open_dataset(ds)
    out = {}
    for name, var in ds.data_vars.items():
        kind = var.attrs.get("energy_kind")
        if kind is None or not str(name).startswith("energy_"):
            continue
        if kind not in KINDS:
            raise ValueError(f"variable {name} has energy_kind={kind!r}; expected one of {KINDS}")
        if var.dims != ("time",):
            raise ValueError(f"energy variable {name} has dimensions {var.dims}; expected ('time',)")
        out[str(name)[len("energy_"):]] = str(kind)
    if not out:
        raise ValueError("no energy terms: the dataset has no energy_<term>(time) variables with an "
                         "energy_kind attribute (is it a grainlab run with the ledger on?)")
    return out


def term_names(ds, kind=None) -> list:
    """Names of the terms (without the ``energy_`` prefix), optionally of one kind."""
    if kind is not None and kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, got {kind!r}")
    return [t for t, k in term_kinds(ds).items() if kind is None or k == kind]


def terms(ds, phase=None, *, baseline=True):
    """All ledger terms as an ``xarray.Dataset`` over time.

    Parameters
    ----------
    ds : xarray.Dataset or path
    phase : None (the whole run) or a phase name / index (from ``phase_names``): the series
        starts at the phase's first sample and runs to the end of the run.
    baseline : if True (default) every term is its change since the first sample kept (state
        terms: dE; cumulative terms: what was dissipated / done since then, as the paper counts
        from the start of shearing); if False the stored values.

    Returns
    -------
    xarray.Dataset with one variable per term [J] (attributes ``kind``, ``symbol``,
    ``initial_value``), ``work_boundary_wall(time, wall)`` [J] (per wall, when the dataset has
    ``wall_work``), the sums ``state_change``, ``dissipation``, ``work`` and the residual
    ``residual = work - state_change - dissipation`` [J] (always from the baseline, recomputed
    from the terms), ``phase`` and, for shear datasets, the coordinate ``shear_displacement``.
    """
    import xarray as xr

    ds = open_dataset(ds)
    kinds = term_kinds(ds)
    k0 = phase_start(ds, phase)
    sl = slice(k0, None)
    t = np.asarray(ds["time"].values[sl], dtype=float)
    out = xr.Dataset(coords={"time": ("time", t, {"units": "s", "long_name": "simulated time"})})
    sums = {k: np.zeros(t.size) for k in KINDS}
    for term, kind in kinds.items():
        v = np.asarray(ds[f"energy_{term}"].isel(time=sl).values, dtype=float)
        v0 = float(v[0]) if v.size else 0.0
        delta = v - v0
        sums[kind] += delta
        shown = delta if baseline else v
        attrs = {"units": "J", "kind": kind, "symbol": symbol(term), "initial_value": v0,
                 "long_name": ds[f"energy_{term}"].attrs.get("long_name", term)
                 + (" (change since the start)" if baseline else "")}
        out[term] = ("time", shown, attrs)
    if "wall_work" in ds:
        w = np.asarray(ds["wall_work"].isel(time=sl).values, dtype=float)
        if baseline and w.size:
            w = w - w[0]
        out = out.assign_coords(wall=("wall", wall_names(ds)))
        out["work_boundary_wall"] = (("time", "wall"), w,
                                     {"units": "J", "kind": "work (per wall)",
                                      "long_name": "work done by each wall on the particles"
                                      + (" since the start" if baseline else "")})
    out["state_change"] = ("time", sums["state"], {"units": "J", "long_name": "sum of the state-term changes"})
    out["dissipation"] = ("time", sums["dissipation"], {"units": "J", "long_name": "total dissipation since the start"})
    out["work"] = ("time", sums["work"], {"units": "J", "long_name": "total work of the boundaries since the start"})
    out["model"] = ("time", sums["model"], {"units": "J", "long_name": "total of the model terms since the start"})
    out["residual"] = ("time", sums["work"] - sums["state"] - sums["dissipation"] - sums["model"],
                       {"units": "J", "long_name": "closure residual R = W - dE_state - D - X, recomputed from the terms"})
    if "phase" in ds:
        out["phase"] = ("time", np.asarray(ds["phase"].values[sl]), {"units": "1"})
    if "shear_displacement" in ds:
        out = out.assign_coords(shear_displacement=("time", np.asarray(ds["shear_displacement"].values[sl], dtype=float),
                                                    {"units": "m", "long_name": "shear displacement u"}))
    out.attrs.update({"phase": "whole run" if phase is None else str(phase),
                      "phase_names": ", ".join(phase_names(ds)), "start_index": k0,
                      "not_derivable": "; ".join(f"{k}: {v}" for k, v in NOT_DERIVABLE.items())})
    return out


def kinetic(ds, phase=None, baseline=False):
    """Total kinetic energy (sum of the kinetic_* state terms) [J]."""
    tr = terms(ds, phase, baseline=baseline)
    names = [n for n in term_names(ds, "state") if n.startswith("kinetic")]
    return sum(tr[n] for n in names)


def elastic(ds, phase=None, baseline=False):
    """Total stored elastic energy (sum of the elastic_* state terms) [J]."""
    tr = terms(ds, phase, baseline=baseline)
    names = [n for n in term_names(ds, "state") if n.startswith("elastic")]
    return sum(tr[n] for n in names)


def check_wall_work(ds) -> float:
    """max |sum_walls wall_work - sum of the work terms| [J] (0 when both are absent)."""
    ds = open_dataset(ds)
    if "wall_work" not in ds:
        return float("nan")
    w = np.asarray(ds["wall_work"].values, dtype=float).sum(axis=1)
    total = sum(np.asarray(ds[f"energy_{t}"].values, dtype=float) for t in term_names(ds, "work"))
    return float(np.max(np.abs(w - total))) if w.size else 0.0


def contact_split(ds, phase=None):
    """Each contact term split into its sphere-sphere and sphere-wall parts [J].

    The solver books the part of a term that the contacts with each wall produce in
    ``wall_<term>(time, wall)`` (normal and tangential damping, sliding friction, the spring
    residue; rolling friction acts per particle and has no wall part). Returns an
    ``xarray.Dataset`` over (time) and (time, wall), measured from the phase's first sample:
    ``<term>_wall`` (time, wall), ``<term>_walls`` = their sum, ``<term>_spheres`` = the term
    minus its wall part, for every term the dataset splits; None when it splits none (a dataset
    written before the split, or without the ledger).
    """
    import xarray as xr

    ds = open_dataset(ds)
    kinds = term_kinds(ds)
    split = [t for t in kinds if f"wall_{t}" in ds and ds[f"wall_{t}"].dims == ("time", "wall")]
    if not split:
        return None
    k0 = phase_start(ds, phase)
    sl = slice(k0, None)
    t = np.asarray(ds["time"].values[sl], dtype=float)
    out = xr.Dataset(coords={"time": ("time", t, {"units": "s"}), "wall": ("wall", wall_names(ds))})
    for term in split:
        total = np.asarray(ds[f"energy_{term}"].values[sl], dtype=float)
        per_wall = np.asarray(ds[f"wall_{term}"].values[sl], dtype=float)
        if t.size:
            total = total - total[0]
            per_wall = per_wall - per_wall[0]
        walls = per_wall.sum(axis=1)
        out[f"{term}_wall"] = (("time", "wall"), per_wall,
                               {"units": "J", "long_name": f"{label(term)}: contacts with each wall"})
        out[f"{term}_walls"] = ("time", walls, {"units": "J", "long_name": f"{label(term)}: sphere-wall contacts"})
        out[f"{term}_spheres"] = ("time", total - walls,
                                  {"units": "J", "long_name": f"{label(term)}: sphere-sphere contacts"})
    out.attrs["terms"] = ", ".join(split)
    return out


def boundary_work_split(ds, phase=None):
    """Work of each wall split into its normal-force and tangential-force parts [J].

    Integrated by the trapezoid rule over the *samples* of ``wall_force_normal``,
    ``wall_force_tangential`` and ``wall_velocity`` (the force a wall exerts on the particles is
    minus the stored force on the wall), so it approximates the exact per-step ``wall_work``;
    the returned ``sampled_total`` lets one see the sampling error. Returns an
    ``xarray.Dataset`` with ``normal``, ``tangential``, ``sampled_total``, ``exact`` (time, wall).
    """
    import xarray as xr

    ds = open_dataset(ds)
    k0 = phase_start(ds, phase)
    sl = slice(k0, None)
    t = np.asarray(ds["time"].values[sl], dtype=float)
    v = np.asarray(ds["wall_velocity"].isel(time=sl).values, dtype=float)
    out = xr.Dataset(coords={"time": ("time", t, {"units": "s"}), "wall": ("wall", wall_names(ds))})
    parts = {}
    for part in ("normal", "tangential"):
        f = -np.asarray(ds[f"wall_force_{part}"].isel(time=sl).values, dtype=float)
        p = (f * v).sum(axis=2)  # power (time, wall) [W]
        w = np.zeros_like(p)
        if t.size > 1:
            w[1:] = np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(t)[:, None], axis=0)
        parts[part] = w
        out[part] = (("time", "wall"), w, {"units": "J", "long_name": f"work of the {part} wall forces (sampled)"})
    out["sampled_total"] = (("time", "wall"), parts["normal"] + parts["tangential"], {"units": "J"})
    if "wall_work" in ds:
        ex = np.asarray(ds["wall_work"].isel(time=sl).values, dtype=float)
        out["exact"] = (("time", "wall"), ex - ex[0], {"units": "J", "long_name": "wall work (ledger)"})
    return out
