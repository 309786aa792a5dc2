"""The sweep folder's records: the manifest ``DIR/sweep.json`` (its format, reading it, and the
client's ``_Manifest`` that writes it atomically after every change) and the status of a case's
dataset (complete, and written for the same scene settings?) with the summary values the
manifest keeps."""
from __future__ import annotations

import datetime as _dt
import json
import math
import os
import threading
import time as _time

from dem_core.errors import SceneError
from dem_core.output import portable_path

from .plan import Plan, parse_value

MANIFEST = "sweep.json"
FORMAT = "grainlab-sweep/1"


def _stored_scene(text: str):
    """The scene data of a dataset's ``scene_toml`` attribute (base text + ``# --set`` lines)."""
    from dem_core.scene import Scene

    marker = "\n# --set overrides\n"
    ov = []
    if marker in text:
        text, tail = text.split(marker, 1)
        ov = [ln[2:] for ln in tail.splitlines() if ln.startswith("# ")]
    return Scene.from_toml(text, overrides=ov).data


def dataset_status(path, scene_data=None) -> tuple:
    """(complete, reason): is ``path`` a finished run (``run_status == "complete"``) of the
    scene ``scene_data`` (when given)?"""
    import netCDF4

    if not os.path.isfile(path):
        return False, "no file"
    try:
        with netCDF4.Dataset(path, "r") as nc:
            status = nc.getncattr("run_status") if "run_status" in nc.ncattrs() else None
            text = nc.getncattr("scene_toml") if "scene_toml" in nc.ncattrs() else None
    except (OSError, RuntimeError) as exc:
        return False, f"unreadable ({exc})"
    if status != "complete":
        return False, f"run_status = {status!r}"
    if scene_data is not None:
        try:
            same = text is not None and _stored_scene(text) == scene_data
        except SceneError:
            same = False
        if not same:
            return False, "written for other scene settings"
    return True, "complete"


def _summary_of(path) -> dict:
    import netCDF4

    try:
        with netCDF4.Dataset(path, "r") as nc:
            return json.loads(nc.getncattr("summary")) if "summary" in nc.ncattrs() else {}
    except (OSError, RuntimeError, ValueError):
        return {}


#: summary values kept in the manifest
SUMMARY_KEYS = ("peak_stress_ratio", "residual_stress_ratio", "final_vertical_strain", "shear_strain_at_peak",
                "porosity", "coordination_number", "sample_height_H0", "shear_closure_relative_to_work",
                "servo_max_deviation", "servo_p95_deviation", "formula5_p95_mismatch", "steps",
                "solver_seconds", "compile_seconds", "wall_seconds")


def _clean(summary: dict) -> dict:
    out = {}
    for k in SUMMARY_KEYS:
        v = summary.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            out[k] = None if (isinstance(v, float) and not math.isfinite(v)) else v
    if summary.get("warnings"):
        out["warnings"] = [str(w) for w in summary["warnings"]]
    return out

def _iso(t):
    return None if t is None else _dt.datetime.fromtimestamp(t, _dt.timezone.utc).isoformat(timespec="seconds")


def read_manifest(outdir) -> dict:
    """The manifest of a sweep folder (``DIR/sweep.json``)."""
    path = os.path.join(os.fspath(outdir), MANIFEST) if os.path.isdir(outdir) else os.fspath(outdir)
    with open(path) as fh:
        m = json.load(fh)
    if m.get("format") != FORMAT:
        raise ValueError(f"{path}: not a grainlab sweep manifest (format {m.get('format')!r})")
    return m


def is_sweep_dir(path) -> bool:
    return os.path.isdir(path) and os.path.isfile(os.path.join(path, MANIFEST))


def _write_json(path, data):
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as fh:
        json.dump(data, fh, indent=1, default=str)
        fh.write("\n")
    os.replace(tmp, path)


class _Manifest:
    def __init__(self, plan: Plan, outdir, meta: dict):
        self.path = os.path.join(outdir, MANIFEST)
        old = {}
        if os.path.isfile(self.path):
            try:
                old = {c["name"]: c for c in read_manifest(self.path).get("cases", [])}
            except (ValueError, OSError, KeyError):
                old = {}
        self.old = old
        self.lock = threading.Lock()
        self.data = {
            "format": FORMAT, "scene": portable_path(plan.scene), "preset": plan.preset, "reduced": plan.reduced,
            "mode": plan.mode, "overrides": plan.overrides, "force_prepare": plan.force_prepare,
            "varied": [{"key": k, "dimension": d, "values": [parse_value(v) for v in vals], "literals": vals}
                       for k, d, vals in zip(plan.keys, plan.dims, plan.values)],
            "groups": plan.groups(), **meta,
            "cases": [{
                "name": c.name, "index": c.index, "values": c.values, "overrides": c.overrides,
                "output": c.output, "log": c.name + ".log", "preparation_key": c.preparation_key,
                "prepares": c.prepares, "seeded_from": c.seed, "status": "pending", "error": None,
                "wall_seconds": None, "shear_seconds": None, "started": None, "finished": None,
                "worker": None, "process": None,
                "attempts": int(old.get(c.name, {}).get("attempts", 0) or 0), "reused": False,
                "summary": {},
            } for c in plan.cases],
        }
        self.by_name = {c["name"]: c for c in self.data["cases"]}
        self.t_started = {}     # name -> start time (s since the epoch) of the running cases

    def update(self, name, **kw):
        with self.lock:
            self.by_name[name].update(kw)

    def counts(self):
        out = {"pending": 0, "running": 0, "complete": 0, "failed": 0}
        for c in self.data["cases"]:
            out[c["status"]] = out.get(c["status"], 0) + 1
        return out

    def write(self):
        with self.lock:
            self.data["updated"] = _iso(_time.time())
            self.data["counts"] = self.counts()
            _write_json(self.path, self.data)
