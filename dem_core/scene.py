"""Scene descriptions in TOML: validation that names every bad field, and ``--set`` overrides.

A scene file has the tables ``[scene]``, ``[simulation]``, ``[output]``, ``[model]``,
``[watchdog]``, ``[[materials]]``, ``[[interactions]]``, ``[particles]``, ``[box]`` and
``[[walls]]`` (see ``dem_core/scenes/pour.toml`` for a commented example). Every key is checked
against the schema (``scene_schema``); an unknown key is an error with a suggestion, so a typo never
silently falls back to a default.
"""
from __future__ import annotations

import math
import os
import sys
from dataclasses import dataclass

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .contact.params import Interaction
from .errors import SceneError
from .scene_schema import ARRAYS, DEFAULTS, SCHEMA, SHEAR_TABLES, apply_overrides, validate  # noqa: F401 - API
from .materials import Material
from .walls import Wall, box_walls

@dataclass
class Scene:
    """A validated scene: the TOML tables plus the text they came from."""

    data: dict
    text: str = ""
    source: str = "<string>"
    overrides: tuple = ()

    @classmethod
    def from_toml(cls, path_or_text, overrides=()):
        if os.path.isdir(str(path_or_text)):
            raise SceneError(f"{path_or_text}: a folder, not a scene file (a .toml file or a preset name)")
        if os.path.exists(str(path_or_text)):
            try:
                with open(path_or_text, "rb") as fh:
                    raw = fh.read()
            except OSError as exc:
                raise SceneError(f"{path_or_text}: cannot be read ({exc.strerror})") from None
            try:
                text, source = raw.decode("utf-8"), os.fspath(path_or_text)
            except UnicodeDecodeError as exc:
                raise SceneError(f"{path_or_text}: not a text (UTF-8) scene file: byte {exc.start} is "
                                 f"{raw[exc.start:exc.start + 1]!r}") from None
        elif str(path_or_text).endswith(".toml"):
            raise SceneError(f"scene file {path_or_text!r} does not exist")
        else:
            text, source = str(path_or_text), "<string>"
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise SceneError(f"{source}: not valid TOML: {exc}") from None
        data = apply_overrides(data, overrides)
        scene = cls(validate(data), text, source, tuple(overrides))
        scene.base_dir = os.path.dirname(os.path.abspath(source)) if source != "<string>" else os.getcwd()
        return scene

    # --------------------------------------------------------------- pieces
    @property
    def kind(self):
        return self.data.get("scene", {}).get("kind", "generic")

    @property
    def title(self):
        return self.data.get("scene", {}).get("title", os.path.basename(self.source))

    def materials(self):
        out = []
        for k, m in enumerate(self.data["materials"]):
            where = f"materials[{m['name']}]"
            if m.get("rigid", False):
                out.append(Material(m["name"], rigid=True))
                continue
            if ("young_modulus" in m) == ("shear_modulus" in m):
                raise SceneError(f"{where}: give exactly one of young_modulus or shear_modulus [Pa]")
            for req in ("density", "poisson_ratio"):
                if req not in m:
                    raise SceneError(f"{where}.{req}: required")
            for key in ("young_modulus", "shear_modulus", "density"):
                if key in m and not m[key] > 0:
                    raise SceneError(f"{where}.{key} = {m[key]!r}: must be a positive number "
                                     f"[{'kg/m^3' if key == 'density' else 'Pa'}]")
            if "shear_modulus" in m:
                mat = Material.from_shear_modulus(m["name"], float(m["density"]), float(m["shear_modulus"]),
                                                  float(m["poisson_ratio"]))
            else:
                mat = Material(m["name"], float(m["density"]), float(m["young_modulus"]), float(m["poisson_ratio"]))
            mat.validate("materials")
            out.append(mat)
        return out

    def interactions(self):
        out = []
        for k, it in enumerate(self.data.get("interactions", [])):
            pair = tuple(it.get("pair", ["*", "*"]))
            if len(pair) != 2 or not all(isinstance(p, str) for p in pair):
                raise SceneError(f"interactions[{k}].pair = {pair!r}: expected two material names")
            kw = {k2: float(v) for k2, v in it.items() if k2 != "pair"}
            obj = Interaction(pair=pair, **kw)
            obj.validate(f"interactions[{k}]")
            out.append(obj)
        return out

    def walls(self):
        out = []
        box = self.data.get("box")
        if box is not None:
            for req in ("lower", "upper"):
                if req not in box:
                    raise SceneError(f"box.{req}: required")
            lo, hi = np.array(box["lower"], float), np.array(box["upper"], float)
            if np.any(hi <= lo):
                raise SceneError(f"box: upper {hi.tolist()} must exceed lower {lo.tolist()} on every axis")
            bw = box_walls(lo, hi, material=box.get("material", "rigid"))
            if box.get("open_top", False):
                bw = [w for w in bw if w.name != "z+"]
            out += bw
        for k, w in enumerate(self.data.get("walls", [])):
            if "name" not in w:
                raise SceneError(f"walls[{k}].name: required")
            for req in ("center", "normal", "axis", "half_extents"):
                if req not in w:
                    raise SceneError(f"walls[{w['name']}].{req}: required")
            kw = dict(w)
            for key in ("center", "normal", "axis", "velocity", "half_extents"):
                if key in kw:
                    kw[key] = _numbers(f"walls[{w['name']}].{key}", kw[key], 2 if key == "half_extents" else 3)
            out.append(Wall(**kw))
        return out

    def particles(self):
        """(position, radius, material name, velocity, spin) from the [particles] table."""
        p = self.data["particles"]
        material = p.get("material", self.data["materials"][0]["name"])
        sources = [k for k in ("file", "position", "generate") if k in p]
        if len(sources) != 1:
            raise SceneError(f"particles: give exactly one of file, position or generate (got {sources or 'none'})")
        velocity = spin = None
        if "generate" in p:
            from .scenes.generate import lattice_pack

            g = p["generate"]
            kind = g.get("kind", "lattice")
            if kind != "lattice":
                raise SceneError(f"particles.generate.kind = {kind!r}: expected 'lattice'")
            for req in ("count", "radius", "lower", "upper"):
                if req not in g:
                    raise SceneError(f"particles.generate.{req}: required")
            if g["count"] < 1:
                raise SceneError(f"particles.generate.count = {g['count']}: must be >= 1")
            from .checks import check_memory

            check_memory(int(g["count"]), "particles.generate.count")
            rng = np.random.default_rng(g.get("seed", self.data["simulation"]["seed"]))
            r = float(g["radius"])
            if r <= 0:
                raise SceneError(f"particles.generate.radius = {r!r}: must be positive [m]")
            if "radius_max" in g:
                rmax = float(g["radius_max"])
                if rmax < r:
                    raise SceneError(f"particles.generate.radius_max = {rmax!r} < radius = {r!r}")
                r = rng.uniform(r, rmax, int(g["count"]))
            pos, rad = lattice_pack(int(g["count"]), r, g["lower"], g["upper"],
                                    seed=int(g.get("seed", self.data["simulation"]["seed"])))
            if "velocity" in g:
                velocity = np.broadcast_to(np.array(g["velocity"], float), pos.shape).copy()
            return pos, rad, material, velocity, spin
        if "file" in p:
            path = p["file"]
            if not os.path.isabs(path):
                path = os.path.join(getattr(self, "base_dir", os.getcwd()), path)
            pos, rad, velocity, spin = read_state_csv(path, p.get("radius"))
            return pos, rad, material, velocity, spin
        pos = _rows("particles.position", p["position"])
        if "radius" not in p:
            raise SceneError("particles.radius: required with particles.position")
        r = p["radius"]
        rad = (np.array(_numbers("particles.radius", r, len(r)), float) if isinstance(r, list)
               else np.full(pos.shape[0], float(r)))
        if rad.shape[0] != pos.shape[0]:
            raise SceneError(f"particles.radius: {rad.shape[0]} values for {pos.shape[0]} particles")
        for key in ("velocity", "spin"):
            if key in p:
                arr = _rows(f"particles.{key}", p[key])
                if arr.shape[0] not in (1, pos.shape[0]):
                    raise SceneError(f"particles.{key}: {arr.shape[0]} rows for {pos.shape[0]} particles")
                if key == "velocity":
                    velocity = arr
                else:
                    spin = arr
        return pos, rad, material, velocity, spin

    # --------------------------------------------------------------- build
    def build(self, threads=None):
        from .cuda import scene_device
        from .solver import Simulation

        sim_t = self.data["simulation"]
        model = self.data["model"]
        wd = self.data["watchdog"]
        pos, rad, material, velocity, spin = self.particles()
        if material not in [m["name"] for m in self.data["materials"]]:
            raise SceneError(f"particles.material = {material!r}: no such material")
        return Simulation(position=pos, radius=rad, particle_material=material,
                          materials=self.materials(), walls=self.walls(),
                          interactions=self.interactions(), velocity=velocity, spin=spin,
                          tangential=model["tangential"], ledger=model["ledger"],
                          particle_energy=model["particle_energy"],
                          coulomb_limit=model["coulomb_limit"],
                          courant=sim_t.get("courant"), dt=sim_t.get("dt"),
                          time_step_rule=sim_t.get("time_step_rule", "rayleigh"),
                          gravity=sim_t["gravity"], skin=sim_t.get("skin"),
                          threads=threads if threads is not None else sim_t["threads"],
                          device=scene_device(sim_t),
                          max_overlap_ratio=wd["max_overlap_ratio"], max_speed=wd.get("max_speed"),
                          max_energy_growth=wd.get("max_energy_growth"),
                          energy_warning=wd.get("energy_warning"),
                          min_steps_per_contact=sim_t.get("min_steps_per_contact"),
                          max_courant=sim_t.get("max_courant"),
                          max_initial_overlap=self.data["particles"].get("max_initial_overlap"))

    def duration(self):
        d = self.data["simulation"].get("duration")
        if d is None or not (d > 0):
            raise SceneError(f"simulation.duration = {d!r}: required, a positive time [s]")
        return float(d)

    def text_with_overrides(self):
        if not self.overrides:
            return self.text
        return self.text + "\n# --set overrides\n" + "\n".join(f"# {o}" for o in self.overrides) + "\n"


def _numbers(where, value, count):
    """A tuple of ``count`` finite numbers from a TOML value, or a SceneError naming ``where``."""
    ok = (isinstance(value, (list, tuple)) and len(value) == count
          and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value))
    if not ok:
        raise SceneError(f"{where} = {value!r}: expected {count} finite number{'s' if count > 1 else ''}")
    return tuple(float(x) for x in value)


def _rows(where, value):
    """An (N, 3) array from a list of [x, y, z] rows (or one row), or a SceneError."""
    if isinstance(value, list) and value and not isinstance(value[0], list):
        value = [value]
    if not isinstance(value, list) or not value:
        raise SceneError(f"{where}: expected a list of [x, y, z] rows")
    for k, row in enumerate(value):
        _numbers(f"{where}[{k}]", row, 3)
    return np.array(value, dtype=float)


def read_state_csv(path, radius=None):
    """Read a state file: '#' header lines, then columns x,y,z[,vx,vy,vz,wx,wy,wz][,radius].

    A header line ``# radius R m`` (or ``radius R``) gives a common radius; ``radius`` overrides it.
    """
    if not os.path.exists(path):
        raise SceneError(f"particles.file = {path!r}: no such file")
    with open(path) as fh:
        lines = fh.readlines()
    header = [ln for ln in lines if ln.startswith("#")]
    body = [ln for ln in lines if ln.strip() and not ln.startswith("#")]
    if not body:
        raise SceneError(f"{path}: no data rows")
    first = [c.strip() for c in body[0].split(",")]
    if not _isnum(first[0]):
        cols, body = first, body[1:]
    else:
        cols = ["x", "y", "z", "vx", "vy", "vz", "wx", "wy", "wz"][:len(first)]
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=2)
    except ValueError as exc:
        raise SceneError(f"{path}: bad number in the data rows ({exc})") from None
    col = {c: k for k, c in enumerate(cols)}
    for req in ("x", "y", "z"):
        if req not in col:
            raise SceneError(f"{path}: missing column {req!r}")
    pos = data[:, [col["x"], col["y"], col["z"]]]
    vel = data[:, [col["vx"], col["vy"], col["vz"]]] if "vx" in col else None
    spin = data[:, [col["wx"], col["wy"], col["wz"]]] if "wx" in col else None
    if radius is not None:
        rad = np.broadcast_to(np.asarray(radius, float), (pos.shape[0],)).copy()
    elif "radius" in col:
        rad = data[:, col["radius"]]
    else:
        import re

        m = None
        for h in header:
            m = re.search(r"radius\s+([0-9.eE+-]+)", h)
            if m:
                break
        if not m:
            raise SceneError(f"{path}: no radius column and no 'radius R' in the header; set particles.radius")
        rad = np.full(pos.shape[0], float(m.group(1)))
    return pos, rad, vel, spin


def header_value(path, key):
    """A number following ``key`` in a state file's header (e.g. the lid height), or None."""
    import re

    with open(path) as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            m = re.search(key, line)
            if m:
                return float(m.group(1))
    return None


def _isnum(s):
    try:
        float(s)
        return True
    except ValueError:
        return False
