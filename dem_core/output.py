"""NetCDF4 output (through netCDF4, appended as the run goes) and the xarray reader.

One schema, here, for every variable: name -> (dimensions, units, long_name, dtype). The writer
appends along the unlimited ``time``, ``frame`` and ``contact`` dimensions and syncs the file at
every frame, so a run that stops (watchdog, exception, Ctrl-C) leaves a readable dataset with
everything written so far; ``run_status`` says how it ended. xarray cannot append along a
dimension of an existing NetCDF file, which is why the writer talks to netCDF4 directly; every
reader goes through ``open_run`` and gets an ``xarray.Dataset``.

Contacts are a contiguous ragged array (CF conventions, section 9.3.3): ``contact_count(frame)``
with ``sample_dimension = "contact"``; ``frame_contacts(ds, k)`` slices frame k.
"""
from __future__ import annotations

import datetime as _dt
import json
import os
import shutil
import subprocess

import netCDF4
import numpy as np

from . import __version__, parts
from .ledger import E_N, E_T, KIND, LONG_NAME, PARTICLE_DISSIPATION, TERMS, WALL_DISSIPATION

F8, I4, I1 = "f8", "i4", "i1"

SCHEMA = {
    # ---- time series
    "time": (("time",), "s", "simulated time", F8),
    "step": (("time",), "1", "step number", "i8"),
    "phase": (("time",), "1", "phase index (see attribute phase_names)", I4),
    "time_step": (("time",), "s", "time step dt in use", F8),
    "courant_number": (("time",), "1", "Courant number C = dt / Rayleigh time in use", F8),
    "courant_number_paper": (("time",), "1", "the paper's Courant number dt / min sqrt(m/Kn) (Formula 4, literal SI)", F8),
    "closure_residual": (("time",), "J", "energy closure residual R = W_b - dE_state - D", F8),
    "closure_residual_relative": (("time",), "1",
                                  "|R| / energy exchanged (max of |W_b|, D, E_kinetic+elastic(0), |dE_p|, round-off)", F8),
    "max_approach_speed": (("time",), "m s-1",
                           "largest normal approach speed of any contact since the previous sample", F8),
    "steps_per_contact": (("time",), "1",
                          "time steps within the shortest Hertz contact at max_approach_speed (inf: no impact)", F8),
    "contacts": (("time",), "1", "number of particle-particle contacts", I4),
    "wall_contacts": (("time",), "1", "number of particle-wall contacts", I4),
    "sliding_contacts": (("time",), "1", "number of contacts at the Coulomb limit", I4),
    "max_overlap_ratio": (("time",), "1", "largest overlap divided by the smaller radius", F8),
    "momentum": (("time", "xyz"), "kg m s-1", "total linear momentum of the particles", F8),
    "wall_position": (("time", "wall", "xyz"), "m", "centre of each wall", F8),
    "wall_velocity": (("time", "wall", "xyz"), "m s-1", "velocity of each wall", F8),
    "wall_force": (("time", "wall", "xyz"), "N", "force the particles exert on each wall", F8),
    "wall_force_normal": (("time", "wall", "xyz"), "N",
                          "normal-contact part of the force the particles exert on each wall", F8),
    "wall_force_tangential": (("time", "wall", "xyz"), "N",
                              "tangential (friction) part of the force the particles exert on each wall", F8),
    "wall_work": (("time", "wall"), "J", "cumulative work done by each wall on the particles", F8),
    "wall_impulse": (("time", "wall", "xyz"), "N s", "cumulative impulse of each wall on the particles", F8),
    "wall_contact_count": (("time", "wall"), "1", "number of particles touching each wall", I4),
    # ---- static
    "radius": (("particle",), "m", "particle radius", F8),
    "mass": (("particle",), "kg", "particle mass", F8),
    "material": (("particle",), "1", "particle material index (see attribute material_names)", I4),
    "wall_normal": (("wall", "xyz"), "1", "unit normal of each wall, into the sample", F8),
    "wall_axis1": (("wall", "xyz"), "1", "first in-plane axis of each wall", F8),
    "wall_axis2": (("wall", "xyz"), "1", "second in-plane axis of each wall", F8),
    "wall_half_extents": (("wall", "two"), "m", "half-extents of each wall along its axes", F8),
    # the pair table the contact pass reads, material by material (names: material_name)
    "pair_friction": (("material_a", "material_b"), "1", "sliding friction coefficient mu of the pair", F8),
    "pair_rolling_friction": (("material_a", "material_b"), "m", "rolling friction mu_r of the pair", F8),
    "pair_damping_normal": (("material_a", "material_b"), "1",
                            "normal damping factor Dn of the pair (from its restitution coefficient)", F8),
    "pair_damping_tangential": (("material_a", "material_b"), "1",
                                "tangential damping factor Dt of the pair as the contact pass uses it (the "
                                "regularised Coulomb law borrows Dn where none is given)", F8),
    "pair_effective_modulus": (("material_a", "material_b"), "Pa", "effective Young's modulus E* of the pair", F8),
    "pair_effective_shear_modulus": (("material_a", "material_b"), "Pa",
                                     "effective shear modulus G* of the pair (Mindlin)", F8),
    # ---- frames
    "frame_time": (("frame",), "s", "simulated time of the frame", F8),
    "frame_step": (("frame",), "1", "step number of the frame", "i8"),
    "frame_phase": (("frame",), "1", "phase index of the frame", I4),
    "position": (("frame", "particle", "xyz"), "m", "particle centre", F8),
    "velocity": (("frame", "particle", "xyz"), "m s-1", "particle velocity", F8),
    "spin": (("frame", "particle", "xyz"), "rad s-1", "particle angular velocity", F8),
    "particle_kinetic_energy": (("frame", "particle"), "J", "kinetic energy of each particle", F8),
    "particle_elastic_energy": (("frame", "particle"), "J",
                                "elastic energy share of each particle (half of each contact, all of a wall contact)", F8),
    "frame_wall_position": (("frame", "wall", "xyz"), "m", "centre of each wall at the frame", F8),
    "contact_count": (("frame",), "1", "number of active contacts in frame", I4),
    "contact_i": (("contact",), "1", "first particle of the contact (original id)", I4),
    "contact_j": (("contact",), "1", "second particle, or n_particle + wall index for a wall", I4),
    "contact_overlap": (("contact",), "m", "normal overlap", F8),
    "contact_force_normal": (("contact", "xyz"), "N", "normal force on i (elastic + damping)", F8),
    "contact_force_tangential": (("contact", "xyz"), "N", "tangential force on i (spring + damping)", F8),
    "contact_point": (("contact", "xyz"), "m", "contact point", F8),
    "contact_sliding": (("contact",), "1", "1 if the contact is at the Coulomb limit", I1),
    "contact_elastic_energy": (("contact",), "J", "elastic energy of the contact (normal + tangential)", F8),
}
for _t in TERMS:
    SCHEMA[f"energy_{_t}"] = (("time",), "J", LONG_NAME[_t], F8)
for _t in WALL_DISSIPATION:
    SCHEMA[f"wall_{_t}"] = (("time", "wall"), "J",
                            f"the part of each wall's contacts in {LONG_NAME[_t]}", F8)
for _t in PARTICLE_DISSIPATION:
    SCHEMA[f"particle_{_t}"] = (("frame", "particle"), "J",
                                f"per-particle share of {LONG_NAME[_t]}", F8)

FRAME_VARS = [k for k, v in SCHEMA.items() if v[0][0] == "frame" and k not in ("frame_time", "frame_step", "frame_phase", "contact_count")]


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
    project = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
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
            from .contact.model import P_DN, P_DT, P_E, P_G, P_MU, P_MUR   # the solver's (Numba) side only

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
        with the global attributes: what ``shear_box.analyse`` needs before the file is closed."""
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

    def write_checkpoint(self, ck: dict, **attrs) -> None:
        """Store a checkpoint (``solver.checkpoint``): the group ``checkpoint`` of the dataset."""
        parts.atomic(os.path.join(self.parts, parts.CHECKPOINT),
                     lambda tmp: write_checkpoint(tmp, ck, **attrs), sync=True)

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


HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"


def dataset_file(path) -> str:
    """The readable file of a grainlab dataset ``path``, checked: a run killed mid-write (only
    its parts left) is recovered first (``parts.recover``). Raises ``DatasetError`` naming
    the file and the fault: missing, a folder, not NetCDF, truncated or damaged, or not
    written by grainlab."""
    from .errors import DatasetError, OutputError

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


def open_run(path, chunks=None):
    """Open a grainlab dataset as an ``xarray.Dataset`` (lazily, with dask, if ``chunks``),
    after the checks of ``dataset_file`` (a killed run's parts are recovered)."""
    import xarray as xr

    if isinstance(path, xr.Dataset):
        return path
    kw = {}
    if chunks is not None:
        kw["chunks"] = chunks
    return xr.open_dataset(dataset_file(path), **kw)


def frame_contacts(ds, k: int):
    """The contacts of frame k (a slice of the ragged ``contact`` dimension)."""
    counts = np.asarray(ds["contact_count"].values, dtype=np.int64)
    start = int(counts[:k].sum())
    return ds.isel(contact=slice(start, start + int(counts[k])))


def attr_list(ds, name):
    return json.loads(ds.attrs.get(name, "[]"))


# ---------------------------------------------------------------------- checkpoints
def write_checkpoint(nc, ck: dict, **attrs):
    """Store a checkpoint (``solver.checkpoint``) in the group ``checkpoint`` of an open
    netCDF4 dataset (or a path, opened for appending)."""
    own = isinstance(nc, (str, os.PathLike))
    fresh = own and not (os.path.exists(nc) and os.path.getsize(nc) > 0)     # (an empty placeholder too)
    ds = netCDF4.Dataset(os.fspath(nc), "w" if fresh else "a") if own else nc
    try:
        g = ds.createGroup("checkpoint")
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


def read_checkpoint(path) -> dict:
    """The checkpoint stored in a dataset (raises ``SceneError`` if it has none)."""
    from .errors import SceneError

    path = os.fspath(path)
    ck = os.path.join(parts.folder(path), parts.CHECKPOINT)
    if not os.path.exists(path) and os.path.isfile(ck):
        path = ck                     # a run still going (or killed) after its checkpoint
    else:
        path = dataset_file(path)
    with netCDF4.Dataset(path, "r") as ds:
        if "checkpoint" not in ds.groups:
            raise SceneError(f"{path}: the dataset holds no checkpoint (was the run completed past consolidation?)")
        g = ds.groups["checkpoint"]
        out = {name: np.array(v[...]) for name, v in g.variables.items()}
        for k in g.ncattrs():
            out[k] = g.getncattr(k)
    return out
