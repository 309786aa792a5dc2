"""Crash-safe storage of a run while it is written: a folder of parts, consolidated at the end.

A run that writes ``RUN.nc`` keeps, until it ends, a folder ``RUN.nc.parts/``:

    meta.nc           dimensions, static variables and global attributes, no rows
    attrs.json        the global attributes set since (phase names, results, run status)
    time.json         the layout of one time sample (field names, dtypes, shapes)
    time.bin          the time samples, one fixed-size binary record each, appended
    frame-000007.nc   one frame: the particle state and its contacts
    checkpoint.nc     the consolidated sample of a shear box (group ``checkpoint``)
    shear_checkpoint.nc  the state at the last shear frame, to resume from (its own group)
    writer.pid        the process writing it

Every part but the time log is written under a temporary name and renamed into place (frames
are synced to disk first), and the time log only grows by whole records, a record cut short
by a kill being ignored: a kill at any instant, SIGKILL included, leaves every completed frame
and sample readable. ``RunWriter.close`` consolidates the parts into ``RUN.nc`` (itself
written under a temporary name and renamed) and removes the folder. A run that was killed
leaves the folder; ``output.open_run`` recovers it into ``RUN.nc`` (or, while its writer still
runs, into a temporary copy) with a ``run_status`` that says what happened.
"""
from __future__ import annotations

import errno
import json
import os
import shutil
import tempfile

import numpy as np

from .errors import OutputError

SUFFIX = ".parts"
META, ATTRS, TIME_LAYOUT, TIME_LOG, CHECKPOINT, PID, LOCK = (
    "meta.nc", "attrs.json", "time.json", "time.bin", "checkpoint.nc", "writer.pid", "writer.lock")


#: the checkpoint groups a dataset may hold, each written as the part ``<group>.nc``
CHECKPOINT_GROUPS = ("checkpoint", "shear_checkpoint")


def checkpoint_part(group: str) -> str:
    return group + ".nc"


def folder(path) -> str:
    return os.fspath(path) + SUFFIX


def frame_name(k: int) -> str:
    return f"frame-{k:06d}.nc"


def cause(exc: BaseException, path) -> str:
    """Plain words for an OS or HDF5 error while writing ``path`` (disk full is named as such,
    with the free space, because HDF5 reports it as a bare 'HDF error')."""
    d = os.path.dirname(os.path.abspath(os.fspath(path))) or "."
    try:
        free = shutil.disk_usage(d).free
    except OSError:
        free = None
    if getattr(exc, "errno", None) == errno.ENOSPC or (free is not None and free < 1 << 20):
        return f"the disk is full ({free if free is not None else '?'} bytes free in {d})"
    if getattr(exc, "errno", None) in (errno.EACCES, errno.EPERM, errno.EROFS):
        return f"no permission to write in {d}"
    return f"{type(exc).__name__}: {exc}"


def atomic(path, write, sync=False) -> None:
    """Write ``path`` through ``write(tmp_path)`` under a temporary name of its own (two
    writers never share one), then rename it into place (optionally synced to disk first):
    readers see the old file or the new, never half."""
    path = os.fspath(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp",
                                   dir=os.path.dirname(os.path.abspath(path)))
        os.close(fd)
        write(tmp)
        if sync:
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            if tmp is not None:
                os.remove(tmp)
        except OSError:
            pass
        if isinstance(exc, (OSError, RuntimeError)) and not isinstance(exc, OutputError):
            raise OutputError(f"cannot write {path}: {cause(exc, path)}") from exc
        raise


def write_json(path, data) -> None:
    def w(tmp):
        with open(tmp, "w") as fh:
            json.dump(data, fh, default=_plain)
    atomic(path, w)


def _plain(x):
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, np.ndarray):
        return {"__ndarray__": x.tolist(), "dtype": str(x.dtype)}
    return str(x)


def attr_value(value):
    """An attribute as ``attrs.json`` holds it, back in the type NetCDF stores: arrays as arrays,
    lists and tables as JSON text."""
    if isinstance(value, dict) and "__ndarray__" in value:
        return np.array(value["__ndarray__"], dtype=value.get("dtype", "float64"))
    if isinstance(value, (dict, list)):
        return json.dumps(value)
    return value


def read_json(path, default=None):
    try:
        with open(path) as fh:
            return json.load(fh)
    except (OSError, ValueError):
        return default


# --------------------------------------------------------------------------- the time log
class TimeLog:
    """Time samples as fixed-size binary records appended to ``time.bin``; the layout (name,
    dtype, shape of each field, in order) is in ``time.json``."""

    def __init__(self, parts: str, fields: list):
        self.dtype = np.dtype([(name, dt, tuple(shape)) for name, dt, shape in fields])
        write_json(os.path.join(parts, TIME_LAYOUT), [[n, str(np.dtype(d)), list(s)] for n, d, s in fields])
        self.path = os.path.join(parts, TIME_LOG)
        self.fh = open(self.path, "ab", buffering=0)       # straight to the OS: nothing held back
        self.count = 0

    def append(self, row: dict) -> None:
        rec = np.zeros(1, self.dtype)
        for name in self.dtype.names:
            rec[name] = row.get(name, np.nan)
        self.extend(rec)

    def extend(self, records) -> None:
        """Append whole records (a structured array of this log's dtype)."""
        data = memoryview(np.ascontiguousarray(records, dtype=self.dtype).tobytes())
        try:
            while len(data):
                n = self.fh.write(data)
                if not n:
                    raise OSError(errno.ENOSPC, "no byte written")
                data = data[n:]
        except OSError as exc:
            raise OutputError(f"cannot write time sample {self.count} to {self.path}: {cause(exc, self.path)}") from exc
        self.count += len(records)

    def sync(self) -> None:
        """Flush the records written so far to disk (before a checkpoint that counts them)."""
        try:
            os.fsync(self.fh.fileno())
        except OSError as exc:
            raise OutputError(f"cannot write {self.path}: {cause(exc, self.path)}") from exc

    def close(self):
        try:
            self.fh.close()
        except OSError:
            pass                    # a failed write was reported when it happened


def read_time_log(parts: str):
    """The whole records of a parts folder's time log (a structured array), or None."""
    layout = read_json(os.path.join(parts, TIME_LAYOUT))
    if layout is None:
        return None
    dtype = np.dtype([(n, d, tuple(s)) for n, d, s in layout])
    path = os.path.join(parts, TIME_LOG)
    size = os.path.getsize(path) if os.path.exists(path) else 0
    n = size // dtype.itemsize if dtype.itemsize else 0
    return np.fromfile(path, dtype=dtype, count=n) if n else np.zeros(0, dtype)


def frames(parts: str) -> list:
    return sorted(f for f in os.listdir(parts) if f.startswith("frame-") and f.endswith(".nc"))


# --------------------------------------------------------------------------- consolidation
def hold_lock(parts: str, wait: bool = False):
    """The exclusive lock of a parts folder (an open file holding an ``flock``), or None if
    another process holds it. The writer holds it from its first part to its consolidation;
    a reader takes it to recover a run whose writer is gone, so no two processes consolidate
    one folder and a live run (on this host or any other sharing the folder) is never taken
    for a killed one."""
    import fcntl

    try:
        fh = open(os.path.join(parts, LOCK), "a")
    except OSError:
        return None
    try:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except OSError:
        fh.close()
        return None
    return fh


def release(lock) -> None:
    if lock is not None:
        try:
            lock.close()
        except OSError:
            pass


def writer_alive(parts: str) -> bool:
    lock = hold_lock(parts)
    release(lock)
    return lock is None


def consolidate(parts: str, final: str, status: str | None = None, remove: bool = True) -> str:
    """Write the parts as one dataset ``final`` (through a temporary name); returns its path.

    ``status`` replaces ``run_status`` when given. The parts folder is removed afterwards if
    ``remove``. The time samples and frames are appended in order; a frame whose part is missing
    (a kill while it was written) ends the frames there.
    """
    import netCDF4

    meta = os.path.join(parts, META)
    if not os.path.isfile(meta):
        raise OutputError(f"{parts}: no {META}: the run was stopped before it wrote anything")
    attrs = read_json(os.path.join(parts, ATTRS), {})
    if status is not None:
        attrs["run_status"] = status
    records = read_time_log(parts)

    def write(tmp):
        shutil.copyfile(meta, tmp)
        with netCDF4.Dataset(tmp, "a") as nc:
            if records is not None and records.size:
                for name in records.dtype.names:
                    if name in nc.variables:
                        nc.variables[name][0:records.size] = records[name]
            n_contact = 0
            for k, name in enumerate(frames(parts)):
                if name != frame_name(k):
                    break
                with netCDF4.Dataset(os.path.join(parts, name)) as fr:
                    count = int(fr.variables["contact_count"][0])
                    for var, v in fr.variables.items():
                        if var not in nc.variables:
                            continue
                        if v.dimensions and v.dimensions[0] == "frame":
                            nc.variables[var][k] = v[0]
                        elif v.dimensions and v.dimensions[0] == "contact" and count:
                            nc.variables[var][n_contact:n_contact + count] = v[:]
                    n_contact += count
            for group in CHECKPOINT_GROUPS:
                ck = os.path.join(parts, checkpoint_part(group))
                if os.path.isfile(ck):
                    with netCDF4.Dataset(ck) as src:
                        copy_group(src.groups[group], nc.createGroup(group))
            for key, value in attrs.items():
                nc.setncattr(key, attr_value(value))
            if "phase_names" in attrs and "phase" in nc.variables:
                names = json.loads(attrs["phase_names"])
                nc.variables["phase"].setncattr("flag_values", np.arange(len(names), dtype=np.int32))
                nc.variables["phase"].setncattr("flag_meanings", " ".join(names))

    atomic(final, write, sync=True)
    if remove:
        shutil.rmtree(parts, ignore_errors=True)
    return final


def copy_group(src, dst) -> None:
    """Copy a netCDF4 group (dimensions, variables, attributes) into an empty one."""
    for name, dim in src.dimensions.items():
        dst.createDimension(name, len(dim))
    for name, v in src.variables.items():
        out = dst.createVariable(name, v.dtype, v.dimensions, zlib=True, complevel=4)
        out[...] = v[...]
    for key in src.ncattrs():
        dst.setncattr(key, src.getncattr(key))


def recover(path: str) -> str:
    """A readable dataset for ``path`` whose run left only its parts: ``path`` itself when the
    writer is gone (its status says it was killed unless it said more), else a temporary copy,
    removed when this process ends (the run goes on writing)."""
    import atexit

    parts = folder(path)
    lock = hold_lock(parts)
    try:
        records = read_time_log(parts)
        last = int(records["step"][-1]) if records is not None and records.size else 0
        if lock is None:                              # its writer holds the folder: a view
            view = tempfile.mkdtemp(prefix="grainlab-view-")
            atexit.register(shutil.rmtree, view, True)
            return consolidate(parts, os.path.join(view, os.path.basename(path)),
                               status=f"running (read at step {last} from its parts)", remove=False)
        status = read_json(os.path.join(parts, ATTRS), {}).get("run_status", "running")
        if status == "running":
            status = (f"killed at step {last} (the process ended without closing the dataset; "
                      "recovered from its parts: every completed frame and sample is kept)")
        return consolidate(parts, path, status=status)
    finally:
        release(lock)
