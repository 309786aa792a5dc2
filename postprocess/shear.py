"""Shear-box response (docs/model.md section 8; paper Fig. 3, 6, 12): tau and epsilon_v against
gamma, the stress ratio, peak and residual values, the dilation angle.

Written against the names of ``dem_core.scenes.shear_names.SHEAR_TIME`` and ``SHEAR_ATTRS``.
The shear samples are those of the ``shear`` phase (when the dataset has one) with a finite
shear displacement.

Definitions
-----------
tau = F_sb / A0 [Pa], gamma = u / H0 [1], epsilon_v = dh / H0 [1] (dilation > 0),
stress ratio tau / sigma_n [1], friction angle phi = atan(tau / sigma_n) [deg],
dilation angle psi = atan(d epsilon_v / d gamma) = atan(dh / du) [deg] (local least-squares
slope over a moving window), residual values = means over the last ``residual_fraction`` of the
gamma range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from energy._io import is_shear, open_dataset, phase_names, shear_names

SHEAR_TIME = shear_names.SHEAR_TIME
SHEAR_ATTRS = shear_names.SHEAR_ATTRS
FORMULA5_UPPER = shear_names.FORMULA5_UPPER
FORMULA5_LOWER = shear_names.FORMULA5_LOWER


def formula5_entry(value):
    """(walls, sign) of a Formula-5 table entry; accepts ``(walls, sign)`` with walls a name or
    a tuple of names (a wall piece), and the older ``(wall, component, sign)``."""
    walls = value[0]
    walls = (walls,) if isinstance(walls, str) else tuple(walls)
    return walls, int(value[-1])

# curve variable -> SHEAR_TIME name
_CURVE = {"u": "shear_displacement", "gamma": "shear_strain", "tau": "shear_stress",
          "tau_upper": "shear_stress_upper", "epsilon_v": "vertical_strain",
          "stress_ratio": "stress_ratio", "sigma_n": "normal_stress", "F_st": "shear_force_upper",
          "F_sb": "shear_force_lower", "normal_force": "normal_force", "h": "cap_displacement",
          "sample_height": "sample_height", "inertial_number": "inertial_number",
          "momentum_rate_x": "momentum_rate_x"}


@dataclass
class ShearResponse:
    """The shear curve and its characteristic values (see ``shear_response``)."""

    curve: object    # xarray.Dataset over the shear samples (dimension time)
    values: dict     # scalars

    def to_markdown(self) -> str:
        units = {"tau_peak": "Pa", "gamma_at_peak": "1", "u_at_peak": "m", "tau_residual": "Pa",
                 "stress_ratio_peak": "1", "stress_ratio_residual": "1", "friction_angle_peak": "deg",
                 "friction_angle_residual": "deg", "dilation_angle_max": "deg",
                 "dilation_angle_at_peak": "deg", "epsilon_v_final": "1", "epsilon_v_min": "1",
                 "gamma_max": "1", "inertial_number_max": "1", "formula5_imbalance": "1",
                 "sigma_n_mean": "Pa", "samples": "1"}
        lines = ["| quantity | value | units |", "|---|---|---|"]
        for k, v in self.values.items():
            if k in units:
                txt = "-" if v is None or (isinstance(v, float) and math.isnan(v)) else (
                    f"{v:d}" if isinstance(v, int) else f"{v:.4g}")
                lines.append(f"| {k} | {txt} | {units[k]} |")
        return "\n".join(lines)


def _slope(x, y, half):
    """Least-squares slope dy/dx over a centred window of 2*half+1 samples."""
    n = x.size
    out = np.full(n, np.nan)
    for i in range(n):
        a, b = max(0, i - half), min(n, i + half + 1)
        xs, ys = x[a:b], y[a:b]
        if xs.size >= 3 and np.ptp(xs) > 0:
            xm = xs - xs.mean()
            out[i] = float((xm * (ys - ys.mean())).sum() / (xm * xm).sum())
    return out


def shear_samples(ds) -> np.ndarray:
    """Indices of the time samples of the shearing (shear phase, finite displacement)."""
    u = np.asarray(ds["shear_displacement"].values, dtype=float)
    keep = np.isfinite(u)
    names = phase_names(ds)
    if "shear" in names and "phase" in ds:
        keep &= np.asarray(ds["phase"].values) == names.index("shear")
    return np.flatnonzero(keep)


def _attr(ds, name):
    v = ds.attrs.get(name)
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def shear_response(ds, *, residual_fraction: float = 0.2, window: float = 0.05) -> ShearResponse:
    """tau, epsilon_v and the stress ratio against gamma, with peak, residual and dilation values.

    Parameters
    ----------
    ds : xarray.Dataset or path of a shear-box run
    residual_fraction : the last fraction of the gamma range averaged for the residual values
    window : width of the moving least-squares window of the dilation slope, as a fraction of
        the number of shear samples (at least 5 samples)

    Returns
    -------
    ShearResponse: ``curve`` (xarray.Dataset with u [m], gamma [1], tau [Pa], tau_upper [Pa],
    epsilon_v [1], stress_ratio [1], sigma_n [Pa], F_st, F_sb, normal_force [N], dilation_angle
    [deg] ... as present) and ``values`` (tau_peak, gamma_at_peak, u_at_peak, tau_residual,
    stress_ratio_peak / _residual, friction_angle_peak / _residual [deg], dilation_angle_max,
    dilation_angle_at_peak [deg], epsilon_v_final, inertial_number_max, formula5_imbalance =
    mean |F_st - F_sb - dp_x/dt| / max |F_sb|, plus the SHEAR_ATTRS the dataset carries).
    """
    import xarray as xr

    ds = open_dataset(ds)
    if not is_shear(ds):
        raise ValueError("not a shear-box dataset: it lacks shear_displacement and shear_stress "
                         "(see dem_core.scenes.shear_names.SHEAR_TIME)")
    if not 0 < residual_fraction <= 1:
        raise ValueError(f"residual_fraction must be in (0, 1], got {residual_fraction}")
    idx = shear_samples(ds)
    if idx.size < 2:
        raise ValueError("the dataset has fewer than two shear samples")
    t = np.asarray(ds["time"].values, dtype=float)[idx]
    cols = {}
    for key, name in _CURVE.items():
        if name in ds:
            cols[key] = np.asarray(ds[name].values, dtype=float)[idx]
    A0, H0 = _attr(ds, "area_A0"), _attr(ds, "sample_height_H0")
    if "tau" not in cols and "F_sb" in cols and math.isfinite(A0):
        cols["tau"] = cols["F_sb"] / A0
    if "gamma" not in cols and math.isfinite(H0):
        cols["gamma"] = cols["u"] / H0
    if "epsilon_v" not in cols and "h" in cols and math.isfinite(H0):
        cols["epsilon_v"] = cols["h"] / H0
    if "sigma_n" not in cols and "normal_force" in cols and math.isfinite(A0):
        cols["sigma_n"] = cols["normal_force"] / A0
    if "stress_ratio" not in cols and "sigma_n" in cols:
        with np.errstate(divide="ignore", invalid="ignore"):
            cols["stress_ratio"] = cols["tau"] / cols["sigma_n"]
    for need in ("gamma", "tau"):
        if need not in cols:
            raise ValueError(f"cannot form {need}: the dataset lacks its variable and the attributes to derive it")
    gamma, tau = cols["gamma"], cols["tau"]
    half = max(2, int(round(0.5 * window * idx.size)))
    if "epsilon_v" in cols:
        cols["dilation_angle"] = np.degrees(np.arctan(_slope(gamma, cols["epsilon_v"], half)))

    units = {"u": "m", "gamma": "1", "tau": "Pa", "tau_upper": "Pa", "epsilon_v": "1", "stress_ratio": "1",
             "sigma_n": "Pa", "F_st": "N", "F_sb": "N", "normal_force": "N", "h": "m", "sample_height": "m",
             "inertial_number": "1", "momentum_rate_x": "N", "dilation_angle": "deg"}
    curve = xr.Dataset(coords={"time": ("time", t, {"units": "s"})})
    for key, v in cols.items():
        long = SHEAR_TIME.get(_CURVE.get(key, ""), ((), "", key))[2]
        curve[key] = ("time", v, {"units": units.get(key, ""), "long_name": long})

    ok = np.isfinite(tau)
    ipk = int(np.flatnonzero(ok)[np.argmax(tau[ok])])
    gmin, gmax = np.nanmin(gamma), np.nanmax(gamma)
    tail = gamma >= gmax - residual_fraction * (gmax - gmin)
    vals = {"samples": int(idx.size), "tau_peak": float(tau[ipk]), "gamma_at_peak": float(gamma[ipk]),
            "u_at_peak": float(cols["u"][ipk]) if "u" in cols else float("nan"),
            "tau_residual": float(np.nanmean(tau[tail])), "gamma_max": float(gmax)}
    if "stress_ratio" in cols:
        r = cols["stress_ratio"]
        vals["stress_ratio_peak"] = float(np.nanmax(r))
        vals["stress_ratio_residual"] = float(np.nanmean(r[tail]))
        vals["friction_angle_peak"] = math.degrees(math.atan(vals["stress_ratio_peak"]))
        vals["friction_angle_residual"] = math.degrees(math.atan(vals["stress_ratio_residual"]))
    if "sigma_n" in cols:
        vals["sigma_n_mean"] = float(np.nanmean(cols["sigma_n"]))
    if "epsilon_v" in cols:
        ev, psi = cols["epsilon_v"], cols["dilation_angle"]
        vals["epsilon_v_final"] = float(ev[-1])
        vals["epsilon_v_min"] = float(np.nanmin(ev))
        vals["dilation_angle_max"] = float(np.nanmax(psi)) if np.isfinite(psi).any() else float("nan")
        vals["dilation_angle_at_peak"] = float(psi[ipk])
    if "inertial_number" in cols:
        vals["inertial_number_max"] = float(np.nanmax(cols["inertial_number"]))
    if "F_st" in cols and "F_sb" in cols:
        dp = cols.get("momentum_rate_x", np.zeros_like(cols["F_st"]))
        scale = float(np.nanmax(np.abs(cols["F_sb"]))) or 1.0
        vals["formula5_imbalance"] = float(np.nanmean(np.abs(cols["F_st"] - cols["F_sb"] - np.nan_to_num(dp))) / scale)
    for a in SHEAR_ATTRS:
        if a in ds.attrs:
            vals[a] = _attr(ds, a)
    return ShearResponse(curve=curve, values=vals)


def formula5_terms(ds):
    """The ten Formula-5 terms [N] over time (xarray.Dataset), with ``F_st`` and ``F_sb``
    summed from them by the paper's signs; variables absent in the dataset are skipped."""
    import xarray as xr

    ds = open_dataset(ds)
    out = xr.Dataset(coords={"time": ds["time"]})
    for group, table, total in (("upper", FORMULA5_UPPER, "F_st"), ("lower", FORMULA5_LOWER, "F_sb")):
        acc = None
        for term, entry in table.items():
            _walls, sign = formula5_entry(entry)
            name = f"formula5_{term}"
            if name in ds:
                v = np.asarray(ds[name].values, dtype=float)
                out[term] = ("time", v, {"units": "N", "long_name": ds[name].attrs.get("long_name", term)})
                acc = sign * v if acc is None else acc + sign * v
        if acc is not None:
            out[total] = ("time", acc, {"units": "N", "long_name": f"{total} summed from the Formula 5 terms"})
    return out
