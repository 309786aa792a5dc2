"""Reading a sweep folder (``grainlab sweep``) into one table: ``combine_sweep(folder)`` puts the
shear phase of every complete case on a common shear-displacement grid and concatenates them
along ``case`` (``xarray.open_mfdataset``), with each case's scalars (peak and residual stress
ratio, dilation, dissipation shares, closure, shear band) from its full-rate samples;
``unstack_cases`` gives a product sweep one dimension per varied key. Why the cases are
interpolated onto the u grid: the docstring of ``postprocess.sweep_report`` (which the sweep
report cites)."""
from __future__ import annotations

import json
import os

import numpy as np

import energy
from energy._io import attr_json, frame_index, phase_names

from . import shear as _shear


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
    shear-displacement grid ``u``; ``postprocess.sweep_report`` says why), concatenated along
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
