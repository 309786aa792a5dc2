"""The store: NetCDF4 output (through netCDF4, appended as the run goes) and the xarray reader.

One schema, here, for every variable: name -> (dimensions, units, long_name, dtype). The writer
appends along the unlimited ``time``, ``frame`` and ``contact`` dimensions and syncs the file at
every frame, so a run that stops (watchdog, exception, Ctrl-C) leaves a readable dataset with
everything written so far; ``run_status`` says how it ended. xarray cannot append along a
dimension of an existing NetCDF file, which is why the writer talks to netCDF4 directly; every
reader goes through ``open_run`` and gets an ``xarray.Dataset``.

Contacts are a contiguous ragged array (CF conventions, section 9.3.3): ``contact_count(frame)``
with ``sample_dimension = "contact"``; ``frame_contacts(ds, k)`` slices frame k.

The one schema and the one reader of grainlab datasets, in three modules: ``schema`` (every
variable's dimensions, units, long name and type), ``writer`` (``RunWriter``) and ``reader``
(``dataset_file``, ``open_run``, ``frame_contacts``, the checkpoint groups). Import from here.
``resume`` (``seed_parts``) reopens a stopped run's dataset for the run to carry on.
"""
from .reader import (HDF5_SIGNATURE, attr_list, dataset_file, frame_contacts, open_run, read_checkpoint,
                     write_checkpoint)
from .schema import F8, FRAME_VARS, I1, I4, SCHEMA
from .writer import RunWriter, git_revision, portable_path

__all__ = ["F8", "FRAME_VARS", "HDF5_SIGNATURE", "I1", "I4", "SCHEMA", "RunWriter", "attr_list",
           "dataset_file", "frame_contacts", "git_revision", "open_run", "portable_path",
           "read_checkpoint", "write_checkpoint"]
