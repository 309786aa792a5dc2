"""The writer of a run's dataset (``RunWriter``): samples along ``time``, frames along
``frame`` with their contacts along ``contact``, written crash-safe through ``dem_core.parts``
and consolidated into one NetCDF file when the run ends.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import subprocess

import netCDF4
import numpy as np

from .. import __version__, parts
from ..ledger import E_N, E_T, KIND, PARTICLE_DISSIPATION, TERMS, WALL_DISSIPATION
from .reader import write_checkpoint
from .schema import F8, SCHEMA


def git_revision() -> str:
    try:
        here = os.path.dirname(os.path.abspath(__file__))
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=here, capture_output=True,
                              text=True, timeout=5).stdout.strip() or "unknown"
    except Exception:  # noqa: BLE001 - no git is fine
        return "unknown"


def portable_path(path) -> str:
    """``path`` as recorded in datasets, manifests and reports: relative to the working directory
    or to the project (the folder holding ``dem_core``) when it lies inside one of them, so that
    files made here say nothing about this machine's layout; otherwise unchanged."""
    path = os.path.abspath(os.fspath(path))
    project = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    for root in (os.getcwd(), project):
        if os.path.dirname(root) != root and os.path.commonpath([path, root]) == root:
            return os.path.relpath(path, root)
    return path


class RunWriter:
    """Writes a ``Simulation``'s samples and frames to ``path`` (NetCDF4), crash-safe.

    While the run goes, the data lives in ``path + ".parts"`` (``dem_core.parts``): every
    sample is appended to a binary time log at once and every frame is a file of its own,
    renamed into place, so a kill at any instant leaves every completed sample and frame
    readable; ``close`` consolidates them into ``path``. An existing ``path`` is replaced.
    ``extra_time`` declares extra time series: name -> (dims after time, units, long_name).
    ``phase_names`` lists the phases a run may go through, in order. ``buffer`` is unused (kept
    for callers of the former buffered writer).
    """

    def __init__(self, path, sim, *, scene_toml: str = "", attrs: dict | None = None,
                 extra_time: dict | None = None, phase_names=("run",), title="grainlab DEM run",
                 contacts=True, buffer=256):
        import socket

        import numba

        self.path = os.fspath(path)
        self.parts = parts.folder(self.path)
        if os.path.isdir(self.path):
            raise parts.OutputError(f"{self.path} is a directory: name a file for the dataset")
        d = os.path.dirname(os.path.abspath(self.path))
        try:
            os.makedirs(d, exist_ok=True)
            if os.path.lexists(self.path):
                os.remove(self.path)
            shutil.rmtree(self.parts, ignore_errors=True)
            os.makedirs(self.parts)
        except OSError as exc:
            raise parts.OutputError(f"cannot create {self.path}: {parts.cause(exc, self.path)}") from exc
        self.sim = sim
        self.contacts = contacts
        self.phase_names = list(phase_names)
        self.extra_time = dict(extra_time or {})
        n = sim.P.position.shape[0]
        self.attrs = {
            "Conventions": "CF-1.10",
            "title": title,
            "source": f"grainlab {__version__}",
            "history": f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')} created by grainlab {__version__}",
            "contact_model": sim.spec.canonical(),
            "tangential_model": sim.requested_tangential,
            "history_layout": json.dumps({k: [c, c + size] for k, (c, size) in sim.spec.layout().items()}),
            "dt": sim.dt,            # of the last phase; time_step(time) has every change
            "courant": sim.courant,
            "courant_paper": sim.courant_paper,
            "rayleigh_time": sim.rayleigh_time,
            "paper_time": sim.paper_time,
            "time_step_definition": ("courant = dt / min_i T_R,i, T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s]; "
                                     "courant_paper = dt / min_i sqrt(m_i / Kn_i), the paper's Formula 4 evaluated "
                                     "literally in SI, Kn_i = 4/3 E*_ii sqrt(R_i / 2) taken as if in N/m"),
            "time_step_rule": sim.time_step_rule,
            "time_step_mode": ("auto: dt = min(C_max T_R, t_c(v) / N_min) at every sample" if sim.auto_courant
                               else "fixed Courant number"),
            "min_steps_per_contact": sim.min_steps_per_contact,
            "contact_time_coefficient": sim.contact_time_coefficient,
            "contact_time_definition": ("t_c(v) = contact_time_coefficient * v^(-1/5) [s] with v [m/s]: the "
                                        "shortest Hertz contact of the scene (steps_per_contact = t_c / dt)"),
            "coulomb_limit": "spring + tangential dashpot" if sim.spec.dashpot_in_cap else "spring only (the paper)",
            "skin": sim.skin,
            "threads": sim.threads,
            "threads_requested": getattr(sim, "threads_requested", str(sim.threads)),
            "threads_reason": getattr(sim, "threads_reason", ""),
            "threading_layer": sim.threading_layer,
            "device": getattr(sim, "device", "cpu"),
            "device_name": sim._cuda.device_name if getattr(sim, "_cuda", None) is not None else "cpu",
            "gravity": sim.gravity,
            "normal_force_clamp": "total normal force (elastic + damping) clamped at >= 0",
            "scene_toml": scene_toml,
            "numba_version": numba.__version__,
            "git_revision": git_revision(),
            "material_names": json.dumps([m.name for m in sim.materials]),
            "wall_names": json.dumps([w.name for w in sim.walls]),
            "wall_groups": json.dumps([w.group for w in sim.walls]),
            "phase_names": json.dumps(self.phase_names),
            "n_particle": n,
            "run_status": "running",
            "featureType": "trajectory",
        }
        self.attrs.update(attrs or {})
        self._lock = parts.hold_lock(self.parts)
        parts.write_json(os.path.join(self.parts, parts.PID),
                         {"pid": os.getpid(), "host": socket.gethostname()})
        parts.atomic(os.path.join(self.parts, parts.META), self._write_meta)
        self._write_attrs()
        fields = []
        for name, (dims, _u, _l, dtype) in list(SCHEMA.items()) + [
                (k, (("time",) + tuple(v[0]), v[1], v[2], F8)) for k, v in self.extra_time.items()]:
            if dims and dims[0] == "time":
                fields.append((name, dtype, [self._dim_size(dd) for dd in dims[1:]]))
        self.log = parts.TimeLog(self.parts, fields)
        self.n_time = 0
        self.n_frame = 0
        self.n_contact = 0
        self.closed = False

    def _dim_size(self, dim):
        return {"xyz": 3, "two": 2, "wall": len(self.sim.walls), "material_a": len(self.sim.materials),
                "material_b": len(self.sim.materials), "particle": self.sim.P.position.shape[0]}[dim]

    def _write_meta(self, tmp):
        """The dataset's skeleton: dimensions, every variable (no rows), static data, attributes."""
        sim = self.sim
        with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
            nc.createDimension("time", None)
            nc.createDimension("frame", None)
            nc.createDimension("contact", None)
            for dim in ("particle", "wall", "xyz", "two", "material_a", "material_b"):
                nc.createDimension(dim, self._dim_size(dim))
            for k, v in self.attrs.items():
                nc.setncattr(k, v)
            for name, (dims, units, long_name, dtype) in SCHEMA.items():
                if not self.contacts and dims and dims[0] == "contact":
                    continue
                _create(nc, name, dims, units, long_name, dtype)
            for t in TERMS:
                nc.variables[f"energy_{t}"].setncattr("energy_kind", KIND[t])
            nc.variables["contact_count"].setncattr("sample_dimension", "contact")
            _phase_flags(nc, self.phase_names)
            for name, (dims, units, long_name) in self.extra_time.items():
                _create(nc, name, ("time",) + tuple(dims), units, long_name, F8)
            # wall names as a fixed-length character array (CF strings): variable-length strings
            # trip an HDF5 bug when a file is opened twice in one process (netcdf4-python #1444)
            width = max([len(w.name) for w in sim.walls] + [1])
            nc.createDimension("name_strlen", width)
            v = nc.createVariable("wall_name", "S1", ("wall", "name_strlen"))
            v.setncattr("long_name", "wall name")
            v.setncattr("units", "1")
            v._Encoding = "utf-8"
            if sim.walls:
                v[:] = netCDF4.stringtochar(np.array([w.name for w in sim.walls], dtype=f"S{width}"))
            from ..contact.columns import P_DN, P_DT, P_E, P_G, P_MU, P_MUR   # the solver's (Numba) side only

            m_width = max([len(m.name) for m in sim.materials] + [1])
            nc.createDimension("material_strlen", m_width)
            v = nc.createVariable("material_name", "S1", ("material_a", "material_strlen"))
            v.setncattr("long_name", "material name (index along material_a and material_b)")
            v.setncattr("units", "1")
            v._Encoding = "utf-8"
            v[:] = netCDF4.stringtochar(np.array([m.name for m in sim.materials], dtype=f"S{m_width}"))
            for name, col in (("pair_friction", P_MU), ("pair_rolling_friction", P_MUR),
                              ("pair_damping_normal", P_DN), ("pair_damping_tangential", P_DT),
                              ("pair_effective_modulus", P_E), ("pair_effective_shear_modulus", P_G)):
                nc.variables[name][:] = sim.table[:, :, col]
            st = sim.state_by_id()
            nc.variables["radius"][:] = st["radius"]
            nc.variables["mass"][:] = st["mass"]
            nc.variables["material"][:] = st["material"]
            nc.variables["wall_normal"][:] = sim.W.normal
            nc.variables["wall_axis1"][:] = sim.W.axis1
            nc.variables["wall_axis2"][:] = sim.W.axis2
            nc.variables["wall_half_extents"][:] = sim.W.half

    def _write_attrs(self):
        parts.write_json(os.path.join(self.parts, parts.ATTRS), self.attrs)

    # ---------------------------------------------------------------- samples
    def sample(self, phase: str = "run", extra: dict | None = None) -> dict:
        """Write one time sample of the simulation's current (sample) step; returns it."""
        sim = self.sim
        e = sim.energies()
        residual, rel = sim.closure(e)
        W = sim.W
        row = {
            "time": sim.time, "step": sim.step, "phase": self._phase(phase),
            "time_step": sim.dt, "courant_number": sim.courant, "courant_number_paper": sim.courant_paper,
            "max_approach_speed": e["max_approach_speed"], "steps_per_contact": e["steps_per_contact"],
            "closure_residual": residual, "closure_residual_relative": rel,
            "contacts": e["contacts"], "wall_contacts": e["wall_contacts"],
            "sliding_contacts": e["sliding_contacts"], "max_overlap_ratio": e["max_overlap_ratio"],
            "momentum": (sim.P.mass[:, None] * sim.P.velocity).sum(axis=0),
            "wall_position": W.center.copy(), "wall_velocity": W.velocity.copy(),
            "wall_force": -(W.force_normal + W.force_tangential),
            "wall_force_normal": -W.force_normal.copy(),
            "wall_force_tangential": -W.force_tangential.copy(),
            "wall_work": W.work.copy(), "wall_contact_count": W.contacts.copy(),
            "wall_impulse": W.impulse.copy(),
        }
        for t in TERMS:
            row[f"energy_{t}"] = e[t]
        for k, t in enumerate(WALL_DISSIPATION):
            row[f"wall_{t}"] = W.dissipation[:, k].copy()
        for name in self.extra_time:
            row[name] = (extra or {}).get(name, np.nan)
        self.log.append(row)
        self.n_time += 1
        return row

    def _phase(self, phase):
        if phase not in self.phase_names:
            self.phase_names.append(phase)
            self.attrs["phase_names"] = json.dumps(self.phase_names)
            self._write_attrs()
        return self.phase_names.index(phase)

    def flush(self):
        """Samples are written as they come; nothing is held back."""

    def time_series(self):
        """The samples written so far as an ``xarray.Dataset`` (time series only, in memory),
        with the global attributes: what ``protocols.shear_summary.analyse`` needs before the file is closed."""
        import xarray as xr

        rec = parts.read_time_log(self.parts)
        out = {}
        for name in rec.dtype.names:
            dims = SCHEMA[name][0] if name in SCHEMA else ("time",) + tuple(self.extra_time[name][0])
            out[name] = (dims, rec[name])
        ds = xr.Dataset(out)
        ds.attrs.update({k: v for k, v in self.attrs.items()})
        return ds

    # ---------------------------------------------------------------- frames
    def frame(self, phase: str = "run"):
        """Write a snapshot of the current step (needs ``advance(..., record=True)`` for contacts)."""
        sim = self.sim
        st = sim.state_by_id()
        k = self.n_frame
        inertia = 0.4 * st["mass"] * st["radius"] ** 2
        data = {
            "frame_time": sim.time, "frame_step": sim.step, "frame_phase": self._phase(phase),
            "position": st["position"], "velocity": st["velocity"], "spin": st["spin"],
            "particle_kinetic_energy": (0.5 * st["mass"] * (st["velocity"] ** 2).sum(axis=1)
                                        + 0.5 * inertia * (st["spin"] ** 2).sum(axis=1)),
            "frame_wall_position": sim.W.center.copy(),
        }
        for col, term in enumerate(PARTICLE_DISSIPATION):
            data[f"particle_{term}"] = st["dissipation"][:, col]
        n = st["position"].shape[0]
        elastic = np.zeros(n)
        count = 0
        contacts = {}
        if sim._record_valid:
            c = sim.contacts()
            e_c = c[E_N] + c[E_T]
            wall = c["j"] >= n
            np.add.at(elastic, c["i"], np.where(wall, e_c, 0.5 * e_c))
            np.add.at(elastic, c["j"][~wall], 0.5 * e_c[~wall])
            count = c["i"].size
            if self.contacts and count:
                contacts = {"contact_i": c["i"], "contact_j": c["j"], "contact_overlap": c["overlap"],
                            "contact_force_normal": c["force_normal"],
                            "contact_force_tangential": c["force_tangential"],
                            "contact_point": c["contact_point"],
                            "contact_sliding": c["sliding"].astype(np.int8), "contact_elastic_energy": e_c}
        data["particle_elastic_energy"] = elastic
        count = count if self.contacts else 0
        data["contact_count"] = count

        def write(tmp):
            with netCDF4.Dataset(tmp, "w", format="NETCDF4") as nc:
                nc.createDimension("frame", 1)
                nc.createDimension("contact", count)
                for dim in ("particle", "wall", "xyz"):
                    nc.createDimension(dim, self._dim_size(dim))
                for name, value in list(data.items()) + list(contacts.items()):
                    dims, units, long_name, dtype = SCHEMA[name]
                    v = nc.createVariable(name, dtype, dims, zlib=np.ndim(value) > 0, complevel=1)
                    v[:] = np.reshape(value, (1,) + np.shape(value)) if dims[0] == "frame" else value

        parts.atomic(os.path.join(self.parts, parts.frame_name(k)), write, sync=True)
        self.n_frame += 1
        self.n_contact += count

    def write_checkpoint(self, ck: dict, *, group="checkpoint", **attrs) -> None:
        """Store a checkpoint (``checkpoint.checkpoint``): the group ``group`` of the dataset
        (``parts.CHECKPOINT_GROUPS``), replacing the one stored before."""
        parts.atomic(os.path.join(self.parts, parts.checkpoint_part(group)),
                     lambda tmp: write_checkpoint(tmp, ck, group=group, **attrs), sync=True)

    def drop_checkpoint(self, group: str) -> None:
        """Leave the checkpoint group ``group`` out of the dataset."""
        try:
            os.remove(os.path.join(self.parts, parts.checkpoint_part(group)))
        except FileNotFoundError:
            pass

    def set_attrs(self, **attrs):
        for k, val in attrs.items():
            self.attrs[k] = val if not isinstance(val, (dict, list)) else json.dumps(val)
        self._write_attrs()

    def close(self, status: str = "complete"):
        """Record how the run ended and consolidate the parts into the dataset."""
        if self.closed:
            return
        self.closed = True
        self.log.close()
        self.attrs.update(run_status=status, dt=self.sim.dt, courant=self.sim.courant,
                          courant_paper=self.sim.courant_paper, time_step_rule=self.sim.time_step_rule,
                          wall_seconds=self.sim.wall_seconds, compile_seconds=self.sim.compile_seconds,
                          rebuilds=self.sim.rebuilds, warnings=json.dumps(self.sim.warnings))
        try:
            self._write_attrs()
            parts.consolidate(self.parts, self.path)
        except parts.OutputError as exc:
            ended = "" if status == "complete" else f"the run ended ({status}), and "
            err = parts.OutputError(f"{ended}{exc}; everything the run wrote is kept in {self.parts} "
                                    f"(dem_core.open_run({self.path!r}) reads it)")
            err.during_run = True
            raise err from exc
        finally:
            parts.release(self._lock)               # a reader may now recover what is left


def _create(nc, name, dims, units, long_name, dtype):
    compress = bool(dims) and dims[0] in ("frame", "contact")
    kw = dict(zlib=True, complevel=4, shuffle=True) if compress else {}
    if dims and dims[0] in ("time", "frame", "contact"):
        chunk0 = {"time": 512, "frame": 1, "contact": 65536}[dims[0]]
        kw["chunksizes"] = [chunk0] + [len(nc.dimensions[d]) or 1 for d in dims[1:]]
    v = nc.createVariable(name, dtype, dims, **kw)
    v.setncattr("units", units)
    v.setncattr("long_name", long_name)
    return v


def _phase_flags(nc, names):
    nc.variables["phase"].setncattr("flag_values", np.arange(len(names), dtype=np.int32))
    nc.variables["phase"].setncattr("flag_meanings", " ".join(names))
