"""The scene file's schema: every table and key a scene may have with its type, the defaults,
the validation that names every bad field (an unknown key is an error with a suggestion, so a
typo never silently falls back to a default), and the ``--set key=value`` overrides.
"""
from __future__ import annotations

import copy
import difflib
import math
import sys

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from .errors import SceneError
from .time_step import DEFAULT_COURANT

NUM = (int, float)
VEC3 = "vec3"
COURANT = "courant"     # a number, or "auto" (the time-step rule of dem_core.watchdog)

SCHEMA = {
    "scene": {"title": str, "description": str, "preset": str, "kind": str},
    "simulation": {"duration": NUM, "courant": COURANT, "time_step_rule": str, "dt": NUM, "gravity": VEC3,
                   "threads": "threads", "device": str,
                   "skin": NUM, "seed": int, "min_steps_per_contact": NUM, "max_courant": NUM},
    "output": {"samples": int, "sample_interval": NUM, "frames": int, "contacts": bool},
    "model": {"tangential": str, "ledger": bool, "particle_energy": bool, "coulomb_limit": str},
    "watchdog": {"max_overlap_ratio": NUM, "max_speed": NUM, "max_energy_growth": NUM,
                 "energy_warning": NUM},
    "materials": {"name": str, "density": NUM, "young_modulus": NUM, "shear_modulus": NUM,
                  "poisson_ratio": NUM, "rigid": bool},
    "interactions": {"pair": list, "friction": NUM, "rolling_friction": NUM, "restitution": NUM,
                     "normal_damping": NUM, "tangential_damping": NUM},
    "particles": {"material": str, "radius": (int, float, list), "position": list,
                  "velocity": list, "spin": list, "file": str, "generate": dict,
                  "max_initial_overlap": NUM},
    "generate": {"kind": str, "count": int, "radius": NUM, "radius_max": NUM,
                 "lower": VEC3, "upper": VEC3, "seed": int, "velocity": VEC3},
    "box": {"lower": VEC3, "upper": VEC3, "material": str, "open_top": bool},
    "shear_box": {"length": NUM, "width": NUM, "lower_height": NUM, "upper_height": NUM,
                  "rim_width": NUM, "wall_material": str, "particle_material": str},
    "sample": {"count": int, "radius": NUM, "grading": list, "seed": int,
               "preparation_friction": NUM, "preparation_tangential": str, "column_fill": NUM},
    "protocol": {"normal_stress": NUM, "shear_speed": NUM, "target_displacement": NUM,
                 "max_inertial_number": NUM, "consolidation_tolerance": NUM, "kinetic_ratio": NUM,
                 "deposition_kinetic_ratio": NUM, "preparation_courant": NUM, "servo_relax": NUM,
                 "servo_max_speed": NUM, "servo_approach_speed": NUM, "servo_approach_load": NUM,
                 "samples": int, "frames": int, "max_deposition_time": NUM,
                 "max_consolidation_time": NUM, "shear_samples": int,
                 "preparation_min_steps_per_contact": NUM},
    "walls": {"name": str, "center": VEC3, "normal": VEC3, "axis": VEC3, "half_extents": list,
              "material": str, "motion": str, "velocity": VEC3, "target_force": NUM,
              "target_stress": NUM, "area": NUM, "servo_relax": NUM, "servo_max_speed": NUM,
              "group": str},
}
ARRAYS = ("materials", "interactions", "walls")
SHEAR_TABLES = ("shear_box", "sample", "protocol")

DEFAULTS = {
    "simulation": {"courant": DEFAULT_COURANT, "gravity": [0.0, 0.0, -9.81], "threads": "auto", "seed": 0},
    "output": {"samples": 500, "frames": 10, "contacts": True},
    "model": {"tangential": "mindlin", "ledger": True, "particle_energy": True, "coulomb_limit": "total"},
    "watchdog": {"max_overlap_ratio": 0.25},
}


def _check_type(where, value, kind):
    if kind == "threads":
        if value == "auto" or (isinstance(value, int) and not isinstance(value, bool)):
            return
        raise SceneError(f"{where} = {value!r}: expected a whole number of threads or \"auto\"")
    if kind == COURANT:
        if value == "auto":
            return
        if isinstance(value, str):
            raise SceneError(f"{where} = {value!r}: expected a number or \"auto\"")
        kind = NUM
    if kind == VEC3:
        ok = isinstance(value, list) and len(value) == 3 and all(
            isinstance(v, NUM) and not isinstance(v, bool) and math.isfinite(v) for v in value)
        if not ok:
            raise SceneError(f"{where} = {value!r}: expected a list of three finite numbers")
        return
    if kind is NUM or kind == (int, float):
        if isinstance(value, bool) or not isinstance(value, NUM) or not math.isfinite(value):
            raise SceneError(f"{where} = {value!r}: expected a finite number")
        return
    if isinstance(kind, tuple):
        if isinstance(value, bool) or not isinstance(value, kind):
            raise SceneError(f"{where} = {value!r}: expected one of {[k.__name__ for k in kind]}")
        return
    if kind is int and isinstance(value, bool):
        raise SceneError(f"{where} = {value!r}: expected an integer")
    if not isinstance(value, kind):
        raise SceneError(f"{where} = {value!r}: expected {kind.__name__}")


def _check_keys(where, table, schema):
    if not isinstance(table, dict):
        raise SceneError(f"{where}: expected a table")
    for key, value in table.items():
        if key not in schema:
            hint = difflib.get_close_matches(key, list(schema), n=1)
            more = f" (did you mean '{hint[0]}'?)" if hint else f"; known keys: {sorted(schema)}"
            raise SceneError(f"{where}.{key}: unknown key{more}")
        _check_type(f"{where}.{key}", value, schema[key])


def validate(data: dict) -> dict:
    """Check every table and key; returns a copy with defaults filled in."""
    data = copy.deepcopy(data)
    for key in data:
        if key not in SCHEMA or key == "generate":
            hint = difflib.get_close_matches(key, [k for k in SCHEMA if k != "generate"], n=1)
            more = f" (did you mean '{hint[0]}'?)" if hint else ""
            raise SceneError(f"{key}: unknown table{more}")
    for key in SCHEMA:
        if key == "generate":
            continue
        if key in ARRAYS:
            items = data.get(key, [])
            if not isinstance(items, list):
                raise SceneError(f"{key}: expected an array of tables ([[{key}]])")
            for k, item in enumerate(items):
                label = item.get("name", k) if isinstance(item, dict) else k
                _check_keys(f"{key}[{label}]", item, SCHEMA[key])
        elif key in data:
            _check_keys(key, data[key], SCHEMA[key])
    gen = data.get("particles", {}).get("generate")
    if gen is not None:
        _check_keys("particles.generate", gen, SCHEMA["generate"])
    out = data.get("output", {})
    for key, low in (("samples", 1), ("frames", 0)):
        if key in out and out[key] < low:
            raise SceneError(f"output.{key} = {out[key]!r}: must be >= {low}")
    if "sample_interval" in out and not out["sample_interval"] > 0:
        raise SceneError(f"output.sample_interval = {out['sample_interval']!r}: must be a positive time [s]")
    threads = data.get("simulation", {}).get("threads")
    if threads is not None and threads != "auto" and not threads >= 1:
        raise SceneError(f"simulation.threads = {threads!r}: must be a whole number >= 1 or \"auto\"")
    for table, key in (("simulation", "duration"), ("simulation", "dt"),
                       ("simulation", "skin"), ("particles", "max_initial_overlap")):
        value = data.get(table, {}).get(key)
        if value is not None and not value > 0:
            raise SceneError(f"{table}.{key} = {value!r}: must be positive")
    for key, defaults in DEFAULTS.items():
        table = data.setdefault(key, {})
        for k, v in defaults.items():
            table.setdefault(k, v)
    if not data.get("materials"):
        raise SceneError("materials: at least one [[materials]] table is required")
    for k, m in enumerate(data["materials"]):
        if "name" not in m:
            raise SceneError(f"materials[{k}].name: required")
    kind = data.get("scene", {}).get("kind", "generic")
    if kind not in ("generic", "shear_box"):
        raise SceneError(f"scene.kind = {kind!r}: expected 'generic' or 'shear_box'")
    if kind == "shear_box":
        for t in ("shear_box", "sample", "protocol"):
            if t not in data:
                raise SceneError(f"{t}: a [{t}] table is required for scene.kind = 'shear_box'")
        if "particles" in data or "box" in data or data.get("walls"):
            raise SceneError("a shear_box scene builds its own particles and walls: remove [particles], [box] and [[walls]]")
    else:
        for t in SHEAR_TABLES:
            if t in data:
                raise SceneError(f"[{t}] belongs to shear-box scenes: set scene.kind = 'shear_box'")
        if "particles" not in data:
            raise SceneError("particles: a [particles] table is required")
    return data


def apply_overrides(data: dict, overrides) -> dict:
    """Apply ``key=value`` overrides; keys are dotted paths, array items by name or index.

    Values are TOML literals (``simulation.courant=0.1``, ``model.tangential="coulomb"``,
    ``walls.cap.target_stress=55e3``); a bare word that is not a TOML literal is a string.
    """
    data = copy.deepcopy(data)
    for item in overrides or ():
        if "=" not in item:
            raise SceneError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        if not key or any(not part for part in key.split(".")):
            raise SceneError(f"--set {item!r}: expected key=value with a dotted key before '=' "
                             "(for example simulation.courant=0.1)")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        parts = key.split(".")
        node = data
        for depth, part in enumerate(parts[:-1]):
            if isinstance(node, list):
                node = _array_item(node, part, ".".join(parts[:depth + 1]))
            else:
                if part not in node:
                    if depth == 0 and part in ARRAYS:
                        raise SceneError(f"--set {key}: the scene has no {part}")
                    node[part] = {}
                node = node[part]
            if not isinstance(node, (dict, list)):
                raise SceneError(f"--set {key}: {'.'.join(parts[:depth + 1])} is a value ({node!r}), "
                                 "not a table: it has no keys to set")
        last = parts[-1]
        if isinstance(node, list):
            raise SceneError(f"--set {key}: name an item of '{parts[-2]}' and then a key")
        node[last] = value
    return data


def _array_item(items, part, where):
    if part.isdigit() and int(part) < len(items):
        return items[int(part)]
    for it in items:
        if isinstance(it, dict) and it.get("name") == part:
            return it
    names = [it.get("name") for it in items if isinstance(it, dict)]
    raise SceneError(f"--set {where}: no item named {part!r} (items: {names})")
