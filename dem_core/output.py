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
import subprocess

import netCDF4
import numpy as np

from . import __version__
from .ledger import KIND, LONG_NAME, PARTICLE_DISSIPATION, TERMS

F8, I4, I1 = "f8", "i4", "i1"

SCHEMA = {
    # ---- time series
    "time": (("time",), "s", "simulated time", F8),
    "step": (("time",), "1", "step number", "i8"),
    "phase": (("time",), "1", "phase index (see attribute phase_names)", I4),
    "time_step": (("time",), "s", "time step dt in use", F8),
    "courant_number": (("time",), "1", "Courant number C = dt / Rayleigh time in use", F8),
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
    """Appends samples and frames of a ``Simulation`` to a NetCDF4 file.

    ``extra_time`` declares extra time series: name -> (dims after time, units, long_name).
    ``phase_names`` lists the phases a run may go through, in order.
    """

    def __init__(self, path, sim, *, scene_toml: str = "", attrs: dict | None = None,
                 extra_time: dict | None = None, phase_names=("run",), title="grainlab DEM run",
                 contacts=True, buffer=256):
        import numba

        self.path = os.fspath(path)
        d = os.path.dirname(os.path.abspath(self.path))
        os.makedirs(d, exist_ok=True)
        self.nc = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        self.sim = sim
        self.contacts = contacts
        self.phase_names = list(phase_names)
        self.extra_time = dict(extra_time or {})
        nc = self.nc
        n = sim.P.position.shape[0]
        nw = len(sim.walls)
        nc.createDimension("time", None)
        nc.createDimension("frame", None)
        nc.createDimension("contact", None)
        nc.createDimension("particle", n)
        nc.createDimension("wall", nw)
        nc.createDimension("xyz", 3)
        nc.createDimension("two", 2)
        g = {
            "Conventions": "CF-1.10",
            "title": title,
            "source": f"grainlab {__version__}",
            "history": f"{_dt.datetime.now(_dt.timezone.utc).isoformat(timespec='seconds')} created by grainlab {__version__}",
            "contact_model": sim.spec.canonical(),
            "tangential_model": sim.requested_tangential,
            "history_layout": json.dumps({k: [c, c + size] for k, (c, size) in sim.spec.layout().items()}),
            "dt": sim.dt,            # of the last phase; time_step(time) has every change
            "courant": sim.courant,
            "rayleigh_time": sim.rayleigh_time,
            "time_step_definition": "dt = C * min_i T_R,i; T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766)",
            "time_step_rule": ("auto: dt = min(C_max T_R, t_c(v) / N_min) at every sample" if sim.auto_courant
                               else "fixed Courant number"),
            "min_steps_per_contact": sim.min_steps_per_contact,
            "contact_time_coefficient": sim.contact_time_coefficient,
            "contact_time_definition": ("t_c(v) = contact_time_coefficient * v^(-1/5) [s] with v [m/s]: the "
                                        "shortest Hertz contact of the scene (steps_per_contact = t_c / dt)"),
            "coulomb_limit": "spring + tangential dashpot" if sim.spec.dashpot_in_cap else "spring only (the paper)",
            "skin": sim.skin,
            "threads": sim.threads,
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
        g.update(attrs or {})
        for k, v in g.items():
            nc.setncattr(k, v)
        self.vars = {}
        for name, (dims, units, long_name, dtype) in SCHEMA.items():
            if not self.contacts and dims and dims[0] == "contact":
                continue
            self._create(name, dims, units, long_name, dtype)
        for t in TERMS:
            self.vars[f"energy_{t}"].setncattr("energy_kind", KIND[t])
        self.vars["contact_count"].setncattr("sample_dimension", "contact")
        self.vars["phase"].setncattr("flag_values", np.arange(len(self.phase_names), dtype=np.int32))
        self.vars["phase"].setncattr("flag_meanings", " ".join(self.phase_names))
        for name, (dims, units, long_name) in self.extra_time.items():
            self._create(name, ("time",) + tuple(dims), units, long_name, F8)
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
        self.vars["wall_name"] = v
        st = sim.state_by_id()
        self.vars["radius"][:] = st["radius"]
        self.vars["mass"][:] = st["mass"]
        self.vars["material"][:] = st["material"]
        self.vars["wall_normal"][:] = sim.W.normal
        self.vars["wall_axis1"][:] = sim.W.axis1
        self.vars["wall_axis2"][:] = sim.W.axis2
        self.vars["wall_half_extents"][:] = sim.W.half
        self.n_time = 0
        self.n_frame = 0
        self.n_contact = 0
        self.buffer = int(buffer)
        self._rows = []
        self.closed = False

    def _create(self, name, dims, units, long_name, dtype):
        compress = bool(dims) and dims[0] in ("frame", "contact")
        kw = dict(zlib=True, complevel=4, shuffle=True) if compress else {}
        if dims and dims[0] in ("time", "frame", "contact"):
            chunk0 = {"time": 512, "frame": 1, "contact": 65536}[dims[0]]
            sizes = [chunk0] + [len(self.nc.dimensions[d]) or 1 for d in dims[1:]]
            kw["chunksizes"] = sizes
        v = self.nc.createVariable(name, dtype, dims, **kw)
        v.setncattr("units", units)
        v.setncattr("long_name", long_name)
        self.vars[name] = v
        return v

    # ---------------------------------------------------------------- samples
    def sample(self, phase: str = "run", extra: dict | None = None) -> dict:
        """Buffer one time sample of the simulation's current (sample) step; returns it."""
        sim = self.sim
        e = sim.energies()
        residual, rel = sim.closure(e)
        W = sim.W
        row = {
            "time": sim.time, "step": sim.step, "phase": self._phase(phase),
            "time_step": sim.dt, "courant_number": sim.courant,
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
        for name in self.extra_time:
            row[name] = (extra or {}).get(name, np.nan)
        self._rows.append(row)
        if len(self._rows) >= self.buffer:
            self.flush()
        return row

    def _phase(self, phase):
        if phase not in self.phase_names:
            self.phase_names.append(phase)
            self.nc.setncattr("phase_names", json.dumps(self.phase_names))
            self.vars["phase"].setncattr("flag_values", np.arange(len(self.phase_names), dtype=np.int32))
            self.vars["phase"].setncattr("flag_meanings", " ".join(self.phase_names))
        return self.phase_names.index(phase)

    def flush(self):
        if not self._rows:
            return
        k0, k1 = self.n_time, self.n_time + len(self._rows)
        for name in self._rows[0]:
            vals = np.asarray([r[name] for r in self._rows])
            self.vars[name][k0:k1] = vals
        self.n_time = k1
        self._rows = []
        self.nc.sync()

    # ---------------------------------------------------------------- frames
    def frame(self, phase: str = "run"):
        """Write a snapshot of the current step (needs ``advance(..., record=True)`` for contacts)."""
        sim = self.sim
        st = sim.state_by_id()
        k = self.n_frame
        v = self.vars
        v["frame_time"][k] = sim.time
        v["frame_step"][k] = sim.step
        v["frame_phase"][k] = self._phase(phase)
        v["position"][k] = st["position"]
        v["velocity"][k] = st["velocity"]
        v["spin"][k] = st["spin"]
        inertia = 0.4 * st["mass"] * st["radius"] ** 2
        v["particle_kinetic_energy"][k] = (0.5 * st["mass"] * (st["velocity"] ** 2).sum(axis=1)
                                           + 0.5 * inertia * (st["spin"] ** 2).sum(axis=1))
        for col, term in enumerate(PARTICLE_DISSIPATION):
            v[f"particle_{term}"][k] = st["dissipation"][:, col]
        v["frame_wall_position"][k] = sim.W.center
        n = st["position"].shape[0]
        elastic = np.zeros(n)
        count = 0
        if sim._record_valid:
            c = sim.contacts()
            e_c = c["elastic_normal"] + c["elastic_tangential"]
            wall = c["j"] >= n
            np.add.at(elastic, c["i"], np.where(wall, e_c, 0.5 * e_c))
            np.add.at(elastic, c["j"][~wall], 0.5 * e_c[~wall])
            count = c["i"].size
            if self.contacts and count:
                a, b = self.n_contact, self.n_contact + count
                v["contact_i"][a:b] = c["i"]
                v["contact_j"][a:b] = c["j"]
                v["contact_overlap"][a:b] = c["overlap"]
                v["contact_force_normal"][a:b] = c["force_normal"]
                v["contact_force_tangential"][a:b] = c["force_tangential"]
                v["contact_point"][a:b] = c["contact_point"]
                v["contact_sliding"][a:b] = c["sliding"].astype(np.int8)
                v["contact_elastic_energy"][a:b] = e_c
                self.n_contact = b
        v["particle_elastic_energy"][k] = elastic
        v["contact_count"][k] = count if self.contacts else 0
        self.n_frame += 1
        self.flush()

    def set_attrs(self, **attrs):
        for k, val in attrs.items():
            self.nc.setncattr(k, val if not isinstance(val, (dict, list)) else json.dumps(val))

    def close(self, status: str = "complete"):
        if self.closed:
            return
        try:
            self.flush()
            self.nc.setncattr("run_status", status)
            self.nc.setncattr("dt", self.sim.dt)
            self.nc.setncattr("courant", self.sim.courant)
            self.nc.setncattr("wall_seconds", self.sim.wall_seconds)
            self.nc.setncattr("compile_seconds", self.sim.compile_seconds)
            self.nc.setncattr("rebuilds", self.sim.rebuilds)
            self.nc.setncattr("warnings", json.dumps(self.sim.warnings))
        finally:
            self.nc.close()
            self.closed = True


def open_run(path, chunks=None):
    """Open a grainlab dataset as an ``xarray.Dataset`` (lazily, with dask, if ``chunks``)."""
    import xarray as xr

    if isinstance(path, xr.Dataset):
        return path
    kw = {}
    if chunks is not None:
        kw["chunks"] = chunks
    return xr.open_dataset(os.fspath(path), **kw)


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
    ds = netCDF4.Dataset(os.fspath(nc), "a") if own else nc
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

    with netCDF4.Dataset(os.fspath(path), "r") as ds:
        if "checkpoint" not in ds.groups:
            raise SceneError(f"{path}: the dataset holds no checkpoint (was the run completed past consolidation?)")
        g = ds.groups["checkpoint"]
        out = {name: np.array(v[...]) for name, v in g.variables.items()}
        for k in g.ncattrs():
            out[k] = g.getncattr(k)
    return out
