"""Carrying a dataset's run on (``seed_parts``): the fresh parts of a new ``RunWriter`` filled with
the first samples and frames of the dataset the run wrote before it stopped, its attributes and
its checkpoint groups, so that the run appends after them as if it had never stopped."""
from __future__ import annotations

import json
import os

import netCDF4
import numpy as np

from .. import parts


def seed_parts(writer, source, n_time: int, n_frame: int, attrs: dict | None = None) -> None:
    """Seed ``writer`` (just made, nothing written) with the first ``n_time`` time samples and
    ``n_frame`` frames (with their contacts) of the dataset ``source``, every global attribute of
    it (then ``attrs``; ``run_status`` back to running) and its checkpoint groups. Raises
    ``DatasetError`` if ``source`` holds fewer rows or lacks a variable the writer logs."""
    from ..errors import DatasetError

    with netCDF4.Dataset(os.fspath(source), "r") as nc:
        nc.set_auto_mask(False)
        n_have, f_have = len(nc.dimensions["time"]), len(nc.dimensions["frame"])
        if n_have < n_time or f_have < n_frame:
            raise DatasetError(f"{source}: holds {n_have} samples and {f_have} frames, fewer than its "
                               f"checkpoint's {n_time} and {n_frame}")
        old = {k: nc.getncattr(k) for k in nc.ncattrs()}
        writer.attrs.update(old)
        writer.attrs.update(attrs or {})
        writer.attrs["run_status"] = "running"
        writer.phase_names = json.loads(old.get("phase_names", json.dumps(writer.phase_names)))
        writer.attrs["phase_names"] = json.dumps(writer.phase_names)
        writer._write_attrs()
        rec = np.zeros(n_time, writer.log.dtype)
        for name in rec.dtype.names:
            if name not in nc.variables:
                raise DatasetError(f"{source}: no time series {name!r} (written by another grainlab version)")
            rec[name] = nc.variables[name][:n_time]
        writer.log.extend(rec)
        writer.n_time = n_time
        counts = np.asarray(nc.variables["contact_count"][:n_frame], dtype=np.int64)
        start = 0
        for k in range(n_frame):
            parts.atomic(os.path.join(writer.parts, parts.frame_name(k)),
                         lambda tmp, k=k, start=start: _frame(nc, tmp, k, start, int(counts[k])), sync=True)
            start += int(counts[k])
        writer.n_frame, writer.n_contact = n_frame, start
        for group in parts.CHECKPOINT_GROUPS:
            if group in nc.groups:
                parts.atomic(os.path.join(writer.parts, parts.checkpoint_part(group)),
                             lambda tmp, group=group: _group(nc, tmp, group), sync=True)


def _frame(nc, tmp, k, start, count):
    """Frame ``k`` of the open dataset ``nc`` as a frame part (as ``RunWriter.frame`` writes one)."""
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as fr:
        fr.createDimension("frame", 1)
        fr.createDimension("contact", count)
        for name, v in nc.variables.items():
            if not v.dimensions or v.dimensions[0] not in ("frame", "contact"):
                continue
            for d in v.dimensions[1:]:
                if d not in fr.dimensions:
                    fr.createDimension(d, len(nc.dimensions[d]))
            value = v[k:k + 1] if v.dimensions[0] == "frame" else v[start:start + count]
            fr.createVariable(name, v.dtype, v.dimensions, zlib=True, complevel=1)[...] = value


def _group(nc, tmp, group):
    with netCDF4.Dataset(tmp, "w", format="NETCDF4") as out:
        parts.copy_group(nc.groups[group], out.createGroup(group))
