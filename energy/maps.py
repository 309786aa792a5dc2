"""Per-particle energies at a frame, binned in the x-z plane (paper Fig. 9 and 14).

Fields, per particle [J]: ``kinetic`` (``particle_kinetic_energy``), ``elastic``
(``particle_elastic_energy``: half of each contact, all of a wall contact), and the cumulative
dissipation of each kind (``particle_dissipated_*``), with their sum ``dissipated_total``.
With ``phase=`` the dissipation counts from the start of that phase, as the paper counts from
the start of shearing: the frame closest to the phase's first sample (the last one before it or
the phase's first) is subtracted; ``baseline_gap`` says how far from the start it lies (the
dissipation between the start and a later baseline frame is then missing from the maps).

A particle's energy goes to the bin of its centre. ``grid`` sums over the whole depth (y),
``slices`` over ``y_slices`` slabs of equal thickness along y.

The shear band is located from the dissipation field: the narrowest z-interval that holds
``band_fraction`` of the particles' dissipation (a weighted shortest interval; no bin size
enters). ``concentration`` = band_fraction / (band thickness / sample height) says how much
denser the dissipation is in the band than on average (1 = uniform).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._io import frame_index, open_dataset, phase_index

_DISS_PREFIX = "particle_dissipated_"


def particle_fields(ds) -> list:
    """The per-particle energy variables of the dataset (``particle_*`` with dims (frame, particle))."""
    ds = open_dataset(ds)
    return [str(n) for n, v in ds.data_vars.items()
            if str(n).startswith("particle_") and v.dims == ("frame", "particle")]


@dataclass
class ShearBand:
    z_low: float            # [m]
    z_high: float           # [m]
    z_center: float         # [m] dissipation-weighted mean height inside the band
    fraction: float         # share of the dissipation inside [z_low, z_high]
    thickness: float        # [m]
    concentration: float    # fraction / (thickness / sample height)
    z_peak: float           # [m] height of the largest bin of the profile
    profile_z: np.ndarray   # [m] bin centres of the dissipation profile
    profile: np.ndarray     # [J m-1] dissipation per unit height

    def as_dict(self):
        return {k: getattr(self, k) for k in ("z_low", "z_high", "z_center", "fraction", "thickness",
                                               "concentration", "z_peak")}


@dataclass
class EnergyMaps:
    """Energies of the particles at one frame and their maps (see ``maps``)."""

    frame: int
    time: float
    baseline_frame: int | None
    baseline_gap: float     # [s] baseline frame time minus the phase's start (0: exact)
    particles: object       # xarray.Dataset (particle): x, y, z, radius and one variable per field [J]
    grid: object            # xarray.Dataset (z_bin, x_bin): energy per bin [J], count
    slices: object          # xarray.Dataset (y_slice, z_bin, x_bin)
    band: ShearBand | None
    fields: list

    def distribution(self, field: str, bins: int = 40, log: bool = True):
        """Histogram of one field among the particles: (counts, edges [J]); with ``log``,
        log-spaced edges over the positive values (zeros are counted in ``counts_zero``)."""
        v = np.asarray(self.particles[field].values, dtype=float)
        pos = v[v > 0]
        if log and pos.size:
            lo, hi = pos.min(), pos.max()
            hi = hi if hi > lo else lo * 10
            edges = np.geomspace(lo, hi, bins + 1)
            counts, edges = np.histogram(pos, edges)
        else:
            counts, edges = np.histogram(v, bins)
        return counts, edges

    def summary(self):
        """pandas.DataFrame: per field total, mean, median, max, share held by the top 10 % of
        the particles, number of particles with a non-zero value."""
        import pandas as pd

        rows = []
        for f in self.fields:
            v = np.asarray(self.particles[f].values, dtype=float)
            tot = float(v.sum())
            top = np.sort(v)[::-1][: max(1, int(np.ceil(0.1 * v.size)))].sum()
            rows.append({"field": f, "total [J]": tot, "mean [J]": float(v.mean()) if v.size else 0.0,
                         "median [J]": float(np.median(v)) if v.size else 0.0,
                         "max [J]": float(v.max()) if v.size else 0.0,
                         "top 10% share": float(top / tot) if tot > 0 else float("nan"),
                         "non-zero": int((v > 0).sum())})
        return pd.DataFrame(rows)


def _baseline_frame(ds, phase, k):
    """Frame whose dissipation is subtracted for ``phase`` and the gap [s] between its time and
    the phase's first sample: of the last frame at or before the start and the first frame of
    the phase, the one closer in time to the start."""
    pk = phase_index(ds, phase)
    ph = np.asarray(ds["phase"].values)
    hit = np.flatnonzero(ph == pk)
    if hit.size == 0:
        raise ValueError(f"phase {phase!r} has no time samples")
    t0 = float(ds["time"].values[hit[0]])
    ft = np.asarray(ds["frame_time"].values, dtype=float)
    cands = []
    before = np.flatnonzero(ft <= t0)
    if before.size:
        cands.append(int(before[-1]))
    if "frame_phase" in ds:
        inside = np.flatnonzero(np.asarray(ds["frame_phase"].values) == pk)
        if inside.size:
            cands.append(int(inside[0]))
    if not cands:
        raise ValueError(f"no frame lies in or before phase {phase!r}")
    b = min(cands, key=lambda c: (abs(ft[c] - t0), c))
    if b > k:
        raise ValueError(f"frame {k} is before the start of phase {phase!r} (baseline frame {b})")
    return b, float(ft[b] - t0)


def _bin(coord, edges):
    """Bin index of each coordinate (values on or beyond the last edge go to the last bin)."""
    return np.clip(np.searchsorted(edges, coord, side="right") - 1, 0, edges.size - 2)


def shortest_interval(z, w, fraction):
    """Narrowest [z_a, z_b] holding ``fraction`` of the weights ``w`` >= 0 at heights ``z``."""
    order = np.argsort(z, kind="stable")
    z, w = np.asarray(z, float)[order], np.asarray(w, float)[order]
    c = np.concatenate([[0.0], np.cumsum(w)])
    total = c[-1]
    if total <= 0:
        return None
    need = fraction * total
    # for each start a, the first end b with c[b+1] - c[a] >= need
    b = np.searchsorted(c, c[:-1] + need * (1 - 1e-12), side="left") - 1
    ok = b < z.size
    a = np.flatnonzero(ok)
    b = b[ok]
    width = z[b] - z[a]
    m = int(np.argmin(width))
    return float(z[a[m]]), float(z[b[m]]), float((c[b[m] + 1] - c[a[m]]) / total)


def maps(ds, frame=-1, *, time=None, displacement=None, phase=None, bins=(24, 24), y_slices=3,
         extent=None, band_fraction=0.5, band_bins=40):
    """Energies of every particle at one frame and their spatial maps.

    Parameters
    ----------
    ds : xarray.Dataset or path (a lazily opened file reads one frame only)
    frame : frame index (negative from the end); or ``time`` [s] / ``displacement`` [m, shear
        datasets] to take the nearest frame
    phase : count the dissipation from the start of this phase (None: from the start of the run)
    bins : (n_x, n_z) bins of the x-z grid
    y_slices : number of slabs along y for ``slices``
    extent : ((x0, x1), (z0, z1)) [m] of the grid (default: the particles' extent at the frame)
    band_fraction : share of the dissipation the shear band must hold (0 < f < 1)
    band_bins : bins of the dissipation profile along z

    Returns
    -------
    EnergyMaps
    """
    import xarray as xr

    ds = open_dataset(ds)
    if not 0 < band_fraction < 1:
        raise ValueError(f"band_fraction must be in (0, 1), got {band_fraction}")
    nx, nz = (int(bins), int(bins)) if np.isscalar(bins) else (int(bins[0]), int(bins[1]))
    if nx < 1 or nz < 1 or int(y_slices) < 1:
        raise ValueError("bins and y_slices must be >= 1")
    fields_present = particle_fields(ds)
    for need in ("particle_kinetic_energy", "particle_elastic_energy"):
        if need not in fields_present:
            raise ValueError(f"the dataset has no {need}(frame, particle): per-particle energies were not written")
    k = frame_index(ds, frame, time=time, displacement=displacement)
    fr = ds.isel(frame=k)
    pos = np.asarray(fr["position"].values, dtype=float)
    radius = np.asarray(ds["radius"].values, dtype=float)
    fields = {"kinetic": np.asarray(fr["particle_kinetic_energy"].values, dtype=float),
              "elastic": np.asarray(fr["particle_elastic_energy"].values, dtype=float)}
    base, gap = _baseline_frame(ds, phase, k) if phase is not None else (None, 0.0)
    diss_names = [f for f in fields_present if f.startswith(_DISS_PREFIX)]
    total = np.zeros(pos.shape[0])
    for f in diss_names:
        v = np.asarray(fr[f].values, dtype=float)
        if base is not None:
            v = v - np.asarray(ds[f].isel(frame=base).values, dtype=float)
        name = "dissipated_" + f[len(_DISS_PREFIX):]
        fields[name] = v
        total += v
    if diss_names:
        fields["dissipated_total"] = total
    names = list(fields)

    x, y, z = pos[:, 0], pos[:, 1], pos[:, 2]
    if extent is None:
        rmax = float(radius.max()) if radius.size else 0.0
        (x0, x1), (z0, z1) = (x.min() - rmax, x.max() + rmax), (z.min() - rmax, z.max() + rmax)
    else:
        (x0, x1), (z0, z1) = extent
    xe, ze = np.linspace(x0, x1, nx + 1), np.linspace(z0, z1, nz + 1)
    ye = np.linspace(y.min() - 1e-12, y.max() + 1e-12, int(y_slices) + 1)
    ix, iz, iy = _bin(x, xe), _bin(z, ze), _bin(y, ye)
    inside = (x >= x0) & (x <= x1) & (z >= z0) & (z <= z1)

    coords = {"x_bin": ("x_bin", 0.5 * (xe[1:] + xe[:-1]), {"units": "m", "long_name": "bin centre, x"}),
              "z_bin": ("z_bin", 0.5 * (ze[1:] + ze[:-1]), {"units": "m", "long_name": "bin centre, z"})}
    grid = xr.Dataset(coords=coords)
    sl = xr.Dataset(coords={**coords, "y_slice": ("y_slice", 0.5 * (ye[1:] + ye[:-1]),
                                                  {"units": "m", "long_name": "slab centre, y"})})
    flat2 = iz * nx + ix
    flat3 = (iy * nz + iz) * nx + ix
    for name, v in list(fields.items()) + [("count", np.ones(pos.shape[0]))]:
        g = np.bincount(flat2[inside], weights=v[inside], minlength=nz * nx).reshape(nz, nx)
        s = np.bincount(flat3[inside], weights=v[inside], minlength=int(y_slices) * nz * nx).reshape(int(y_slices), nz, nx)
        units = "1" if name == "count" else "J"
        grid[name] = (("z_bin", "x_bin"), g, {"units": units})
        sl[name] = (("y_slice", "z_bin", "x_bin"), s, {"units": units})
    grid.attrs.update({"x_edges": xe, "z_edges": ze})
    sl.attrs.update({"x_edges": xe, "z_edges": ze, "y_edges": ye})

    pdata = xr.Dataset({"x": ("particle", x, {"units": "m"}), "y": ("particle", y, {"units": "m"}),
                        "z": ("particle", z, {"units": "m"}), "radius": ("particle", radius, {"units": "m"})})
    for name, v in fields.items():
        pdata[name] = ("particle", v, {"units": "J"})

    band = None
    if "dissipated_total" in fields and total.sum() > 0:
        w = np.clip(total, 0.0, None)
        lo_hi = shortest_interval(z, w, band_fraction)
        if lo_hi is not None:
            lo, hi, frac = lo_hi
            zin = (z >= lo) & (z <= hi)
            height = float(z.max() - z.min()) or 1.0
            thick = hi - lo
            pe = np.linspace(z.min(), z.max() + 1e-12, int(band_bins) + 1)
            prof = np.bincount(_bin(z, pe), weights=w, minlength=int(band_bins)) / np.diff(pe)
            band = ShearBand(z_low=lo, z_high=hi, z_center=float(np.average(z[zin], weights=w[zin] + 1e-300)),
                             fraction=frac, thickness=thick,
                             concentration=frac / max(thick / height, 1e-12),
                             z_peak=float(0.5 * (pe[:-1] + pe[1:])[np.argmax(prof)]),
                             profile_z=0.5 * (pe[:-1] + pe[1:]), profile=prof)
    return EnergyMaps(frame=k, time=float(fr["frame_time"].values), baseline_frame=base, baseline_gap=gap,
                      particles=pdata,
                      grid=grid, slices=sl, band=band, fields=names)


def shares_check(ds):
    """Per frame, the largest |sum over particles - global term| / scale for each share
    (kinetic, elastic, each dissipation kind); a consistency check of a dataset.

    Returns {share: max relative difference over the frames}.
    """
    from ._io import frame_sample
    from .terms import term_names

    ds = open_dataset(ds)
    nf = int(ds.sizes.get("frame", 0))
    idx = np.array([frame_sample(ds, k) for k in range(nf)], dtype=int)
    state = term_names(ds, "state")
    groups = {"particle_kinetic_energy": [t for t in state if t.startswith("kinetic")],
              "particle_elastic_energy": [t for t in state if t.startswith("elastic")]}
    for f in particle_fields(ds):
        if f.startswith(_DISS_PREFIX) and f"energy_{f[len('particle_'):]}" in ds:
            groups[f] = [f[len("particle_"):]]
    out = {}
    for f, ts in groups.items():
        s = np.asarray(ds[f].sum("particle").values, dtype=float)
        g = sum(np.asarray(ds[f"energy_{t}"].values, dtype=float)[idx] for t in ts)
        scale = max(float(np.max(np.abs(g))) if g.size else 0.0, 1e-300)
        out[f] = float(np.max(np.abs(s - g)) / scale) if g.size else 0.0
    return out


__all__ = ["maps", "EnergyMaps", "ShearBand", "particle_fields", "shortest_interval", "shares_check"]
