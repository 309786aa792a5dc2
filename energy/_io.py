"""Dataset access shared by ``energy`` and ``postprocess``: opening, names, phases, frames.

The analysis side reads datasets only. It takes the schema's names from ``dem_core.ledger``
and ``dem_core.scenes.shear_names`` (two modules without imports; ``dem_core``'s attributes
load lazily, so neither the solver nor Numba comes with them). ``open_dataset`` is ``dem_core.output.open_run`` (the one reader); ``frame_contacts`` follows
``dem_core.output.frame_contacts`` (CF contiguous ragged array, ``contact_count(frame)``; lazy
with dask), and a test checks they agree.
"""
from __future__ import annotations

import json

import numpy as np

# the term table and the shear-box names: modules without imports, in a package whose
# attributes load lazily (dem_core/__init__.py), so reading them loads neither the solver nor
# Numba (tests/test_energy.py holds the analysis to that)
from dem_core import ledger as ledger_names
from dem_core.scenes import shear_names


def open_dataset(data, chunks=None):
    """An ``xarray.Dataset`` from a Dataset (returned as is) or a path: ``dem_core.output.open_run``,
    the one reader (numba-free: it checks the file and recovers a killed run; ``chunks="lazy"``
    reads with dask; a file already open is not opened twice)."""
    from dem_core.output import open_run

    return open_run(data, chunks=chunks)


def attr_json(ds, name, default=None):
    """A JSON-encoded global attribute (``phase_names``, ``wall_names``...)."""
    raw = ds.attrs.get(name)
    if raw is None:
        return [] if default is None else default
    if isinstance(raw, str):
        try:
            return json.loads(raw)
        except json.JSONDecodeError:
            return raw.split()
    return list(np.atleast_1d(raw))


def n_particle(ds) -> int:
    if "n_particle" in ds.attrs:
        return int(ds.attrs["n_particle"])
    return int(ds.sizes["particle"])


def wall_names(ds) -> list[str]:
    names = attr_json(ds, "wall_names")
    nw = int(ds.sizes.get("wall", 0))
    if len(names) != nw and "wall_name" in ds:
        names = [str(v) for v in ds["wall_name"].values]
    if len(names) != nw:
        names = [f"wall{k}" for k in range(nw)]
    return [str(n) for n in names]


def phase_names(ds) -> list[str]:
    names = attr_json(ds, "phase_names")
    if not names and "phase" in ds:
        names = str(ds["phase"].attrs.get("flag_meanings", "")).split()
    return [str(n) for n in names]


def phase_index(ds, phase) -> int:
    """Index of ``phase`` (a name from ``phase_names`` or an int)."""
    names = phase_names(ds)
    if isinstance(phase, (int, np.integer)):
        k = int(phase)
        if not 0 <= k < max(len(names), 1) and names:
            raise ValueError(f"phase index {k} out of range; the phases are {names}")
        return k
    if phase not in names:
        raise ValueError(f"no phase {phase!r} in this dataset; its phases are {names}")
    return names.index(phase)


def phase_start(ds, phase) -> int:
    """First time-sample index of ``phase`` (``None``: 0)."""
    if phase is None:
        return 0
    k = phase_index(ds, phase)
    ph = np.asarray(ds["phase"].values)
    hit = np.flatnonzero(ph == k)
    if hit.size == 0:
        raise ValueError(f"phase {phase!r} has no time samples in this dataset")
    return int(hit[0])


def frame_index(ds, frame=-1, *, time=None, displacement=None) -> int:
    """A non-negative frame index: ``frame`` (negative counts from the end), or the frame nearest
    to simulated ``time`` [s], or to the shear ``displacement`` [m] (shear datasets)."""
    nf = int(ds.sizes.get("frame", 0))
    if nf == 0:
        raise ValueError("the dataset has no frames (snapshots)")
    ft = np.asarray(ds["frame_time"].values, dtype=float)
    if displacement is not None:
        if "shear_displacement" not in ds:
            raise ValueError("displacement= needs a shear dataset (variable shear_displacement)")
        t = np.asarray(ds["time"].values, dtype=float)
        u = np.asarray(ds["shear_displacement"].values, dtype=float)
        ok = np.isfinite(u)
        if not ok.any():
            raise ValueError("shear_displacement has no finite samples")
        u_frame = np.interp(ft, t[ok], u[ok], left=np.nan, right=np.nan)
        if "shear" in phase_names(ds) and "frame_phase" in ds:
            u_frame = np.where(np.asarray(ds["frame_phase"].values) == phase_names(ds).index("shear"),
                               u_frame, np.nan)
        if not np.isfinite(u_frame).any():
            raise ValueError("no frame lies in the shear phase")
        return int(np.nanargmin(np.abs(u_frame - float(displacement))))
    if time is not None:
        return int(np.argmin(np.abs(ft - float(time))))
    k = int(frame)
    if not -nf <= k < nf:
        raise IndexError(f"frame {k} out of range: the dataset has {nf} frames")
    return k % nf


def frame_sample(ds, k: int) -> int:
    """The time-sample index closest to frame k."""
    t = np.asarray(ds["time"].values, dtype=float)
    return int(np.argmin(np.abs(t - float(ds["frame_time"].values[k]))))


def contact_offsets(ds) -> np.ndarray:
    counts = np.asarray(ds["contact_count"].values, dtype=np.int64)
    return np.concatenate([[0], np.cumsum(counts)])


def frame_contacts(ds, k: int):
    """The contacts of frame k (a slice of the ragged ``contact`` dimension; lazy with dask)."""
    off = contact_offsets(ds)
    return ds.isel(contact=slice(int(off[k]), int(off[k + 1])))


def has_contacts(ds) -> bool:
    return "contact_i" in ds and "contact_count" in ds


def reached(ds, phase: str) -> bool:
    """Whether the run wrote any time sample in ``phase`` (a run may declare phases it never
    reached, as a shear box stopped in consolidation does)."""
    names = phase_names(ds)
    if phase not in names or "phase" not in ds:
        return False
    return bool(np.any(np.asarray(ds["phase"].values) == names.index(phase)))


def is_shear(ds) -> bool:
    """True for a shear-box dataset (it has the shear time series)."""
    return "shear_displacement" in ds and ("shear_stress" in ds or "shear_force_lower" in ds)


def values(ds, name, sl=slice(None)):
    """A time series as a float numpy array."""
    return np.asarray(ds[name].isel(time=sl).values, dtype=float)
