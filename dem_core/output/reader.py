"""The reader of grainlab datasets: ``dataset_file`` (checks a file, recovers a killed run's
parts), ``open_run`` (an ``xarray.Dataset``), ``frame_contacts`` (the ragged contact slice of a
frame), and the checkpoint group of a dataset (write and read).
"""
from __future__ import annotations

import json
import os
import weakref

import netCDF4
import numpy as np

from .. import parts


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def dataset_file(path) -> str:
    """The readable file of a grainlab dataset ``path``, checked: a run killed mid-write (only
    its parts left) is recovered first (``parts.recover``). Raises ``DatasetError`` naming
    the file and the fault: missing, a folder, not NetCDF, truncated or damaged, or not
    written by grainlab."""
    from ..errors import DatasetError, OutputError

    path = os.fspath(path)
    if not os.path.exists(path) and os.path.isdir(parts.folder(path)):
        try:
            path = parts.recover(path)
        except (OutputError, OSError) as exc:
            if not os.path.exists(path):      # (else its writer consolidated it meanwhile)
                raise DatasetError(f"{path}: its run left a parts folder that cannot be read: {exc}") from None
    if not os.path.exists(path):
        raise DatasetError(f"{path}: no such dataset")
    if os.path.isdir(path):
        raise DatasetError(f"{path}: a folder, not a dataset (name a .nc file written by grainlab run)")
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise DatasetError(f"{path}: cannot be read ({exc.strerror})") from None
    if not (head == HDF5_SIGNATURE or head[:3] == b"CDF"):
        what = "an empty file" if not head else f"it starts with {head[:8]!r}"
        raise DatasetError(f"{path}: not a NetCDF file ({what})")
    try:
        with netCDF4.Dataset(path, "r") as nc:
            source = nc.getncattr("source") if "source" in nc.ncattrs() else ""
            if not str(source).startswith("grainlab"):
                raise DatasetError(f"{path}: a NetCDF file, but not a grainlab dataset (its 'source' "
                                   f"attribute is {source!r}, not 'grainlab ...')")
            for var in ("time", "radius"):
                if var not in nc.variables:
                    raise DatasetError(f"{path}: a grainlab file without the variable {var!r}: not a run dataset")
    except DatasetError:
        raise
    except (OSError, RuntimeError, KeyError, IndexError) as exc:
        raise DatasetError(f"{path}: truncated or damaged, NetCDF cannot read it ({exc})") from None
    return path


#: chunks of a file opened lazily (one frame, 2**16 contacts, 4096 samples per chunk)
LAZY_CHUNKS = {"time": 4096, "frame": 1, "contact": 65536}

_OPEN = weakref.WeakValueDictionary()


def open_run(path, chunks=None):
    """Open a grainlab dataset as an ``xarray.Dataset``, after the checks of ``dataset_file``
    (a killed run's parts are recovered): the one reader of grainlab datasets (the analysis
    packages read through it).

    ``path``: a path, or a Dataset (returned as is). ``chunks``: ``None`` reads eagerly on
    access (numpy), ``"lazy"`` uses ``LAZY_CHUNKS`` (dask; for files larger than memory), or any
    xarray ``chunks`` value.

    A file already opened here (and still referenced) is not opened a second time: the open
    Dataset is returned (rechunked if asked). HDF5 can crash when a NetCDF4 file holding a
    variable-length string variable is opened again while it is open (HDFGroup/hdf5#5359,
    Unidata/netcdf4-python#1444); grainlab files have one (``wall_name``).
    """
    import xarray as xr

    if isinstance(path, xr.Dataset):
        return path
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"expected an xarray.Dataset or a path to a grainlab NetCDF file, got {type(path).__name__}")
    want = None if chunks is None else (dict(LAZY_CHUNKS) if chunks == "lazy" else chunks)
    key = os.path.realpath(dataset_file(os.fspath(path)))
    ds = _OPEN.get(key)
    if ds is not None:
        if want is not None and not ds.chunks:
            ds = ds.chunk(want)
        return ds
    kw = {"decode_timedelta": False}
    if want is not None:
        kw["chunks"] = want
    ds = xr.open_dataset(key, **kw)
    _OPEN[key] = ds
    return ds


def frame_contacts(ds, k: int):
    """The contacts of frame k (a slice of the ragged ``contact`` dimension)."""
    counts = np.asarray(ds["contact_count"].values, dtype=np.int64)
    start = int(counts[:k].sum())
    return ds.isel(contact=slice(start, start + int(counts[k])))


def attr_list(ds, name):
    return json.loads(ds.attrs.get(name, "[]"))


# ---------------------------------------------------------------------- checkpoints
def write_checkpoint(nc, ck: dict, *, group="checkpoint", **attrs):
    """Store a checkpoint (``checkpoint.checkpoint``) in the group ``group`` (default
    ``checkpoint``) of an open netCDF4 dataset (or a path, opened for appending)."""
    own = isinstance(nc, (str, os.PathLike))
    fresh = own and not (os.path.exists(nc) and os.path.getsize(nc) > 0)     # (an empty placeholder too)
    ds = netCDF4.Dataset(os.fspath(nc), "w" if fresh else "a") if own else nc
    try:
        g = ds.createGroup(group)
        for name, value in ck.items():
            if isinstance(value, np.ndarray):
                dims = []
                for k, size in enumerate(value.shape):
                    dname = f"{name}_d{k}"
                    g.createDimension(dname, size)
                    dims.append(dname)
                v = g.createVariable(name, value.dtype.str[1:], tuple(dims), zlib=True, complevel=4)
                v[...] = value
            else:
                g.setncattr(name, value)
        for k, v in attrs.items():
            g.setncattr(k, v)
        ds.sync()
    finally:
        if own:
            ds.close()


def read_checkpoint(path, group="checkpoint") -> dict:
    """The checkpoint stored in a dataset (group ``group``; raises ``SceneError`` if it has none)."""
    from ..errors import SceneError

    path = os.fspath(path)
    ck = os.path.join(parts.folder(path), parts.checkpoint_part(group))
    if not os.path.exists(path) and os.path.isfile(ck):
        path = ck                     # a run still going (or killed) after its checkpoint
    else:
        path = dataset_file(path)
    with netCDF4.Dataset(path, "r") as ds:
        if group not in ds.groups:
            what = "checkpoint (was the run completed past consolidation?)" if group == "checkpoint" else f"group {group!r}"
            raise SceneError(f"{path}: the dataset holds no {what}")
        g = ds.groups[group]
        out = {name: np.array(v[...]) for name, v in g.variables.items()}
        for k in g.ncattrs():
            out[k] = g.getncattr(k)
    return out
