"""Parameter studies on Dask: many shear-box runs from one scene, one NetCDF file per case.

A sweep varies scene settings (the ``--set`` keys of ``Scene.from_toml``) over a product of
values, or over a zip of equally long value lists, and runs each case as one Dask task on a
``dask.distributed`` cluster: a ``LocalCluster`` of worker *processes* sized to the machine
(one case per worker at a time, ``threads_per_case`` Numba threads each), or an existing
cluster named by its scheduler address.

One prepared sample seeds many shear runs
    Cases are grouped by ``preparation_key(scene)`` (the hash of every setting that shapes the
    consolidated sample). The first case of each group runs fully (placement, deposition,
    consolidation, shearing) and its dataset keeps the checkpoint; when it has finished, the
    other cases of the group are submitted with ``from_checkpoint`` = that dataset and only
    shear. A friction sweep with ``sample.preparation_friction`` set therefore prepares its
    sample once. ``force_prepare=True`` gives every case its own preparation. (The dependent
    cases wait for the whole first case, shearing included: HDF5 does not let a file being
    written be read by another process, and the first case's file is the one that holds the
    checkpoint.)

The manifest ``DIR/sweep.json``
    Written atomically by the client after every change: the scene, the varied keys and their
    values, and per case its name, values, overrides, output file, preparation key, role
    (prepares or seeded from which case), status (``pending``, ``running``, ``complete``,
    ``failed``), error message and traceback, wall time, worker and the run's summary.

Failure is contained, a rerun resumes
    A case that raises is recorded with its message; the others go on. The cases of a group
    whose first case failed are marked failed with that reason (they need its checkpoint).
    Running the same sweep again skips every case whose file is complete (dataset attribute
    ``run_status == "complete"``) *and* was written for the same scene settings (the scene
    stored in the file equals the case's scene), and redoes the rest; ``force=True`` redoes
    everything.

File names are derived from the varied values only (``friction-0.1``, ``tangential-coulomb__
courant-1.0``): stable across reruns, independent of the order of the cases, and restricted
to ``[A-Za-z0-9._+-]``.

Dask is an optional dependency (``pip install grainlab[dask]``): it is imported only when a
sweep runs. Nothing here plots; ``postprocess.sweep_report`` reads a sweep folder.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import itertools
import json
import math
import os
import queue
import re
import sys
import threading
import time as _time
import traceback
import uuid
from dataclasses import dataclass, field

from dem_core.errors import SceneError
from dem_core.output import portable_path
from dem_core.scenes import scene_path

MANIFEST = "sweep.json"
FORMAT = "grainlab-sweep/1"
EVENT_TOPIC = "grainlab-sweep"

# --------------------------------------------------------------------------------- presets
#: Sweep presets: ``scene`` (a scene preset or file), ``vary`` [(key, [values])], ``zip``,
#: ``overrides`` (always applied), ``reduced`` (applied with ``reduced=True``), and a text.
#:
#: Reduced sizes keep the paper's materials, grading, stresses, friction values and shear
#: rate (inertial number); they shrink the sample and, in proportion, the box: the box side is
#: scaled by sqrt(N_reduced / N_paper) so the sample height (hence the deposition and the
#: column) stays the same, and the shear displacement stays 10 % of the box length.
PRESETS = {
    "poly-friction": {
        "scene": "poly-paper",
        # each friction prepares its own sample at that friction (zipped with the preparation
        # friction), as the paper's samples were made; no tangential dashpot; half the preset's
        # shear rate (inertial number 5e-4), so that the trend with mu is neither the reuse of a
        # sample made at mu = 0.1, nor a dashpot, nor inertia
        "vary": [("interactions.0.friction", ["0.1", "0.3", "0.5", "0.7", "0.9"]),
                 ("sample.preparation_friction", ["0.1", "0.3", "0.5", "0.7", "0.9"])],
        "zip": True,
        "overrides": ["interactions.0.tangential_damping=0.0", "protocol.max_inertial_number=5.0e-4"],
        # 9000 -> 3000 spheres: box 55 mm -> 55 x sqrt(3000/9000) = 31.8 mm (10.6 largest
        # bead diameters), shear displacement 3.18 mm (10 % of L, as the paper's 5.5 mm of 55 mm)
        "reduced": ["sample.count=3000", "shear_box.length=0.0318", "shear_box.width=0.0318",
                    "protocol.target_displacement=0.00318"],
        "description": "paper section 4.4, Fig. 12-16: inter-particle friction 0.1 to 0.9 on the "
                       "poly-disperse glass-bead sample (each friction its own prepared sample, no "
                       "tangential dashpot, inertial number 5e-4)",
    },
    "model-courant": {
        "scene": "mono-paper",
        # the paper's study as it ran it: Mindlin and its Coulomb-only law, C of its Formula 4
        "vary": [("model.tangential", ["mindlin", "coulomb_paper"]), ("simulation.courant", ["1.0", "0.1"])],
        "zip": False,
        "overrides": ['simulation.time_step_rule="paper"'],
        # 11700 -> 2000 spheres: box 60 mm -> 60 x sqrt(2000/11700) = 24.8 mm (12.5 diameters),
        # shear displacement 2.48 mm (10 % of L, as the paper's 6 mm of 60 mm)
        "reduced": ["sample.count=2000", "shear_box.length=0.0248", "shear_box.width=0.0248",
                    "protocol.target_displacement=0.00248"],
        "description": "paper sections 4.1-4.3: Mindlin-Deresiewicz and the paper's Coulomb-only law "
                       "at its C = 1.0 and 0.1 (Formula 4, simulation.time_step_rule = paper) on the "
                       "mono-disperse chrome-steel sample (one prepared sample: both are shear-phase "
                       "settings)",
    },
}


def preset(name: str, reduced: bool = False) -> dict:
    """A sweep preset: {scene, vary, zip, overrides} with the reduced overrides if asked."""
    if name not in PRESETS:
        raise SceneError(f"no sweep preset named {name!r}; presets: {sorted(PRESETS)}")
    p = PRESETS[name]
    return {"scene": p["scene"], "vary": [(k, list(v)) for k, v in p["vary"]], "zip": p["zip"],
            "overrides": list(p["overrides"]) + (list(p["reduced"]) if reduced else []),
            "description": p["description"], "preset": name, "reduced": bool(reduced)}


# --------------------------------------------------------------------------------- parsing
def split_values(text: str) -> list:
    """Split ``v1,v2,...`` at the commas outside brackets and quotes (``[1, 2],[3, 4]`` is two)."""
    out, cur, depth, quote = [], [], 0, None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
        elif ch == "," and depth == 0:
            out.append("".join(cur).strip())
            cur = []
            continue
        cur.append(ch)
    out.append("".join(cur).strip())
    return out


def tomllib_loads(text: str) -> dict:
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"not valid TOML: {exc}") from None


def parse_value(raw: str):
    """The value a ``--set`` literal gives (TOML literal, else the bare word as a string)."""
    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return raw.strip()


def parse_vary(item) -> tuple:
    """``"key=v1,v2"`` (or a ``(key, values)`` pair) -> (key, [raw value strings])."""
    if isinstance(item, (tuple, list)):
        key, values = item
        values = [str(v) for v in values]
    else:
        if "=" not in item:
            raise SceneError(f"--vary {item!r}: expected key=v1,v2,...")
        key, text = item.split("=", 1)
        values = split_values(text)
    key = key.strip()
    if not key or any(not v for v in values):
        raise SceneError(f"--vary {item!r}: an empty key or value")
    parsed = [json.dumps(parse_value(v), sort_keys=True, default=str) for v in values]
    dup = sorted({v for v, p in zip(values, parsed) if parsed.count(p) > 1})
    if dup:
        raise SceneError(f"--vary {key}: repeated value(s) {dup}")
    return key, values


def dimension_names(keys) -> list:
    """Short, distinct names of the varied keys: the last dotted part, with more parts where
    two keys end alike (``interactions.0.friction`` -> ``friction``)."""
    keys = list(keys)
    parts = [k.split(".") for k in keys]
    n = [1] * len(keys)
    while True:
        names = ["_".join(p[-m:]) for p, m in zip(parts, n)]
        clash = {x for x in names if names.count(x) > 1}
        if not clash:
            break
        grown = False
        for i, x in enumerate(names):
            if x in clash and n[i] < len(parts[i]):
                n[i] += 1
                grown = True
        if not grown:
            names = [f"{x}_{i}" for i, x in enumerate(names)]
            break
    return [re.sub(r"[^A-Za-z0-9_]", "_", x) for x in names]


def _text(value) -> str:
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._+-]", "_", text).strip("._") or "_"


def case_name(dims, values) -> str:
    """File stem of a case from its varied values: ``dim-value`` pairs joined by ``__``."""
    name = "__".join(f"{d}-{_safe(_text(v))}" for d, v in zip(dims, values))
    if len(name) > 120:
        h = hashlib.sha256(name.encode()).hexdigest()[:10]
        name = name[:100].rstrip("._-") + "-" + h
    return name


# --------------------------------------------------------------------------------- plan
@dataclass
class Case:
    """One run of a sweep."""

    index: int
    name: str
    values: dict            # key -> value (parsed)
    raw: dict               # key -> the literal given
    overrides: list         # every --set of the case: the sweep's, then the varied ones
    output: str             # file name in the sweep folder
    preparation_key: str | None = None
    prepares: bool = True   # runs preparation + consolidation itself
    seed: str | None = None  # name of the case whose checkpoint seeds this one
    error: str | None = None  # the scene is invalid (found while planning)
    scene_data: dict | None = field(default=None, repr=False)


@dataclass
class Plan:
    scene: str              # scene file
    keys: list              # varied keys
    dims: list              # their short names
    values: list            # per key, the raw values
    mode: str               # "product" or "zip"
    overrides: list         # applied to every case
    cases: list
    force_prepare: bool = False
    preset: str | None = None
    reduced: bool = False

    def groups(self) -> dict:
        """{preparation key: [case names]} in case order (invalid cases left out)."""
        out = {}
        for c in self.cases:
            if c.preparation_key is not None:
                out.setdefault(c.preparation_key, []).append(c.name)
        return out

    def case(self, name):
        return next(c for c in self.cases if c.name == name)

    def validate(self) -> list:
        """(case name, message) of every case whose scene is invalid."""
        return [(c.name, c.error.removeprefix("SceneError: ")) for c in self.cases if c.error]

    def describe(self) -> str:
        lines = [f"sweep of {self.scene}: {len(self.cases)} case(s), {self.mode} of "
                 + ", ".join(f"{k} = {v}" for k, v in zip(self.keys, self.values))]
        if self.overrides:
            lines.append("  --set " + " ".join(self.overrides))
        for c in self.cases:
            role = ("invalid: " + c.error) if c.error else ("prepares" if c.prepares else f"seeded from {c.seed}")
            lines.append(f"  {c.output:<40s} key {c.preparation_key or '-':<16s} {role}")
        return "\n".join(lines)


def plan_sweep(scene, vary, *, zip=False, overrides=(), force_prepare=False, preset_name=None,
               reduced=False) -> Plan:
    """The cases of a sweep: the product (or zip) of the varied values, each a scene.

    ``scene``: a scene file or preset name; ``vary``: ``["key=v1,v2", ...]`` or
    ``[(key, [v1, v2]), ...]``; ``overrides``: ``--set`` items applied to every case (a varied
    key given here too is overridden by the varied value). Cases whose scene is invalid are kept
    with ``error`` set (they are recorded as failed, never run).
    """
    import builtins

    from dem_core.scene import Scene
    from dem_core.scenes.shear_box import preparation_key

    path = scene_path(scene)
    pairs = [parse_vary(v) for v in vary]
    if not pairs:
        raise SceneError("a sweep needs at least one --vary key=v1,v2,...")
    keys = [k for k, _ in pairs]
    if len(set(keys)) < len(keys):
        raise SceneError(f"--vary: a key is given twice ({keys})")
    lists = [v for _, v in pairs]
    if zip:
        if len({len(v) for v in lists}) > 1:
            raise SceneError("--zip needs value lists of the same length: "
                             + ", ".join(f"{k} has {len(v)}" for k, v in pairs))
        combos = list(builtins.zip(*lists))
    else:
        combos = list(itertools.product(*lists))
    dims = dimension_names(keys)
    base = [o for o in overrides if o.split("=", 1)[0].strip() not in keys]
    from dem_core.scene import apply_overrides

    with open(path, "rb") as fh:
        kind = apply_overrides(tomllib_loads(fh.read().decode()), base).get("scene", {}).get("kind", "generic")
    if kind != "shear_box":
        raise SceneError(f"{path}: a sweep runs shear-box scenes (scene.kind = 'shear_box'); this one is {kind!r}")
    cases, seen = [], {}
    for i, combo in enumerate(combos):
        vals = {k: parse_value(r) for k, r in builtins.zip(keys, combo)}
        name = case_name(dims, [vals[k] for k in keys])
        if name in seen:
            name = f"{name}-{hashlib.sha256(repr(combo).encode()).hexdigest()[:6]}"
        seen[name] = i
        ov = list(base) + [f"{k}={r}" for k, r in builtins.zip(keys, combo)]
        c = Case(index=i, name=name, values=vals, raw=dict(builtins.zip(keys, combo)),
                 overrides=ov, output=name + ".nc")
        try:
            sc = Scene.from_toml(path, overrides=ov)
            if sc.kind != "shear_box":
                raise SceneError(f"{path}: a sweep runs shear-box scenes (scene.kind = 'shear_box'), "
                                 f"this one is {sc.kind!r}")
            sc.materials()
            sc.interactions()           # the values, checked now rather than when the case runs
            c.preparation_key = preparation_key(sc)
            c.scene_data = sc.data
        except SceneError as exc:
            c.error = f"SceneError: {exc}"
        cases.append(c)
    first = {}
    for c in cases:
        if c.preparation_key is None:
            continue
        if force_prepare or c.preparation_key not in first:
            first.setdefault(c.preparation_key, c.name)
            c.prepares, c.seed = True, None
        else:
            c.prepares, c.seed = False, first[c.preparation_key]
    return Plan(scene=path, keys=keys, dims=dims, values=lists, mode="zip" if zip else "product",
                overrides=list(overrides), cases=cases, force_prepare=bool(force_prepare),
                preset=preset_name, reduced=bool(reduced))


# --------------------------------------------------------------------------------- datasets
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


# --------------------------------------------------------------------------------- the task
def _announce(kind: str, spec: dict, **more):
    """Tell the client (through a Dask event) that a case started on this worker."""
    try:
        from distributed import get_worker

        w = get_worker()
        w.log_event(spec.get("topic", EVENT_TOPIC), {"event": kind, "name": spec["name"], "worker": w.address,
                                                     "time": _time.time(), **more})
    except Exception:  # noqa: BLE001 - not on a worker (a plain call): nothing to tell
        pass


def _worker_address():
    try:
        from distributed import get_worker

        return get_worker().address
    except Exception:  # noqa: BLE001 - not on a worker
        return None


def run_case(spec: dict) -> dict:
    """Run one case (a Dask task); never raises for a failing run: the result says how it ended.

    ``spec``: ``name``, ``scene`` (file), ``overrides``, ``output`` (absolute path),
    ``from_checkpoint`` (a dataset or None), ``threads``, ``log`` (a log file or None).
    """
    threads = int(spec.get("threads", 1))
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    started = _time.time()
    t0 = _time.perf_counter()
    _announce("start", spec)
    host = f"{os.uname().nodename}:{os.getpid()}"
    fh = open(spec["log"], "w") if spec.get("log") else None
    marks = {}

    def log(*args):
        text = " ".join(str(a) for a in args)
        now = _time.perf_counter() - t0
        if text.startswith("shearing at") and "shear" not in marks:
            marks["shear"] = now        # the shear phase starts (see ShearBox.shear)
        if fh is not None:
            print(f"[{now:9.1f} s] {text}", file=fh, flush=True)

    result = {"name": spec["name"], "started": started, "process": host, "worker": _worker_address()}
    try:
        from dem_core.scene import Scene
        from dem_core.scenes.shear_box import run_shear_test

        log(f"case {spec['name']}: {spec['scene']} --set {' '.join(spec['overrides'])}"
            + (f" --from {spec['from_checkpoint']}" if spec.get("from_checkpoint") else ""))
        scene = Scene.from_toml(spec["scene"], overrides=spec["overrides"])
        summary = run_shear_test(scene, spec["output"], progress=False, threads=threads, log=log,
                                 from_checkpoint=spec.get("from_checkpoint"))
        result.update(status="complete", error=None, summary=_clean(summary))
    except Exception as exc:  # noqa: BLE001 - contained: the sweep records it and goes on
        tb = traceback.format_exc()
        log(tb)
        result.update(status="failed", error=f"{type(exc).__name__}: {exc}", traceback=tb)
    finally:
        if fh is not None:
            fh.close()
    result["finished"] = _time.time()
    result["wall_seconds"] = _time.perf_counter() - t0
    if "shear" in marks and result.get("status") == "complete":
        result["shear_seconds"] = result["wall_seconds"] - marks["shear"]
    return result


def warm_up(spec: dict) -> dict:
    """Compile a case's kernels in this worker process, without running it (a Dask task).

    Submitted to every worker while the preparing cases run, so that the workers waiting for
    a checkpoint compile their (per-process, memoised) Numba kernels meanwhile instead of on the
    critical path: it builds the case's ``ShearBox`` and takes a few steps with the preparation
    model and with the shear model. Never raises; returns {ok, seconds, error}.
    """
    threads = int(spec.get("threads", 1))
    os.environ.setdefault("NUMBA_NUM_THREADS", str(threads))
    t0 = _time.perf_counter()
    try:
        from dem_core.scene import Scene
        from dem_core.scenes.shear_box import ShearBox

        scene = Scene.from_toml(spec["scene"], overrides=spec["overrides"])
        box = ShearBox(scene, threads=threads, log=lambda *a: None)
        for model in dict.fromkeys([box.prep_tangential, box.shear_tangential]):
            box.switch_model(model)
            box.sim.advance(2, record=True)
            box.sim.energies()
        return {"ok": True, "seconds": _time.perf_counter() - t0, "error": None}
    except Exception as exc:  # noqa: BLE001 - a failed warm-up costs nothing but its time
        return {"ok": False, "seconds": _time.perf_counter() - t0, "error": f"{type(exc).__name__}: {exc}"}


# --------------------------------------------------------------------------------- manifest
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


# --------------------------------------------------------------------------------- cluster
def default_workers(threads_per_case=1, n_cases=None) -> int:
    """Worker processes for this machine: the usable cores divided by the threads per case."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover
        cores = os.cpu_count() or 1
    n = max(1, cores // max(1, int(threads_per_case)))
    return max(1, min(n, n_cases)) if n_cases else n


def local_cluster(workers, threads_per_case=1):
    """A ``LocalCluster`` of ``workers`` processes, one task (case) each, with
    ``NUMBA_NUM_THREADS`` (and the BLAS pools) set to ``threads_per_case``."""
    import dask
    from distributed import LocalCluster

    t = str(int(threads_per_case))
    env = {"NUMBA_NUM_THREADS": t, "OMP_NUM_THREADS": t, "OPENBLAS_NUM_THREADS": t, "MKL_NUM_THREADS": t}
    # a worker that dies (a crash, the OOM killer) is retried once, not three times
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                            dashboard_address=":0", env=env, host="127.0.0.1")


def _fmt_seconds(s):
    if s is None or not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else (f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s")


class _Progress:
    """A periodic status line: cases done, running, failed, waiting, elapsed time and ETA.

    The ETA sums, over the cases not finished, the mean wall time of the finished cases of the
    same role (preparing or seeded; before a seeded case has finished, the shear-phase time of
    the prepared ones; unknown, "?", before any case has finished), less what the running ones have already spent,
    and divides by the worker slots (it ignores that seeded cases wait for their preparation).
    """

    def __init__(self, manifest, slots, out, interval=10.0, enabled=True):
        self.m, self.slots, self.out, self.interval, self.enabled = manifest, max(1, slots), out, interval, enabled
        self.t0 = _time.time()
        self.last_line, self.last_time = None, 0.0

    def eta(self):
        cases = self.m.data["cases"]
        done = {True: [], False: []}
        for c in cases:
            if c["status"] == "complete" and not c["reused"] and c["wall_seconds"]:
                done[bool(c["prepares"])].append(c["wall_seconds"])
        mean = {k: (sum(v) / len(v) if v else None) for k, v in done.items()}
        if mean[False] is None:   # no seeded case yet: a seeded case costs a prepared case's shearing
            sh = [c["shear_seconds"] for c in cases if c.get("shear_seconds") and c["prepares"] and not c["reused"]]
            mean[False] = sum(sh) / len(sh) if sh else None
        now, left = _time.time(), 0.0
        for c in cases:
            if c["status"] not in ("pending", "running"):
                continue
            est = mean[bool(c["prepares"])] or mean[not c["prepares"]]
            if est is None:
                return None
            t = self.m.t_started.get(c["name"])
            if c["status"] == "running" and t is not None:
                est = max(0.0, est - (now - t))
            left += est
        return left / self.slots

    def line(self):
        n = self.m.counts()
        total = len(self.m.data["cases"])
        return (f"sweep: {n['complete']}/{total} done, {n['running']} running, {n['failed']} failed, "
                f"{n['pending']} waiting; elapsed {_fmt_seconds(_time.time() - self.t0)}, "
                f"ETA {_fmt_seconds(self.eta()) if n['pending'] + n['running'] else '0s'}")

    def show(self, force=False):
        if not self.enabled:
            return
        line = self.line()
        now = _time.time()
        state = line.split("; elapsed")[0]
        if force or state != self.last_line or now - self.last_time >= self.interval:
            print(line, file=self.out, flush=True)
            self.last_line, self.last_time = state, now


# --------------------------------------------------------------------------------- the sweep
def run_sweep(plan: Plan, outdir, *, client=None, scheduler=None, workers=None, threads_per_case=1,
              force=False, runner=None, progress=True, out=None, interval=10.0,
              command=None, warm_up=True) -> dict:
    """Run (or resume) the sweep ``plan`` into the folder ``outdir``; returns the manifest.

    Parameters
    ----------
    client : a ``distributed.Client`` to use (kept open)
    scheduler : address of an existing scheduler (``tcp://127.0.0.1:8786``); else a
        ``LocalCluster`` of ``workers`` processes (default ``default_workers``) is started
        and closed at the end
    threads_per_case : Numba threads of each case
    force : redo every case, complete or not
    runner : the task function (default ``run_case``); a test hook (it must accept and return
        what ``run_case`` does and be importable or picklable on the workers)
    progress : print a status line to ``out`` (default stderr) when a case starts or ends and
        every ``interval`` s
    warm_up : while the preparing cases run, let every worker compile the kernels of the cases
        that wait for them (``warm_up``)
    """
    from distributed import Client, wait

    outdir = os.path.abspath(os.fspath(outdir))
    os.makedirs(outdir, exist_ok=True)
    runner = runner or run_case
    out = out if out is not None else sys.stderr
    t_start = _time.time()
    meta = {"command": command, "threads_per_case": int(threads_per_case), "started": _iso(t_start),
            "scheduler": scheduler or ("client" if client is not None else "LocalCluster")}
    man = _Manifest(plan, outdir, meta)
    todo = []
    for c in plan.cases:
        path = os.path.join(outdir, c.output)
        if c.error:
            man.update(c.name, status="failed", error=c.error, finished=_iso(_time.time()))
            continue
        if not force:
            ok, _why = dataset_status(path, c.scene_data)
            if ok:
                prev = man.old.get(c.name, {})
                summ = _clean(_summary_of(path))
                man.update(c.name, status="complete", reused=True, error=None,
                           wall_seconds=prev.get("wall_seconds") or summ.get("wall_seconds"),
                           shear_seconds=prev.get("shear_seconds"),
                           started=prev.get("started"), finished=prev.get("finished"),
                           worker=prev.get("worker"), process=prev.get("process"),
                           summary=prev.get("summary") or summ)
                continue
        todo.append(c)
    man.write()
    if not todo:
        if progress:
            print(f"sweep: nothing to do, all {len(plan.cases)} case(s) are complete or invalid "
                  f"({outdir}/{MANIFEST})", file=out, flush=True)
        man.data["finished"] = _iso(_time.time())
        man.write()
        return man.data

    own_cluster = own_client = None
    if client is None:
        if scheduler:
            own_client = client = Client(scheduler, timeout="30s")
        else:
            n = workers or default_workers(threads_per_case, len(todo))
            own_cluster = local_cluster(n, threads_per_case)
            own_client = client = Client(own_cluster)
    try:
        slots = sum(client.nthreads().values()) or 1
        man.data["workers"] = slots
        if progress:
            print(f"sweep: {len(todo)} case(s) to run of {len(plan.cases)} on {slots} worker slot(s) "
                  f"({client.scheduler.address}); manifest {man.path}", file=out, flush=True)
        _execute(plan, outdir, client, todo, man, runner, int(threads_per_case),
                 _Progress(man, slots, out, interval, progress), wait, warm_up_workers=warm_up)
    finally:
        man.data["finished"] = _iso(_time.time())
        man.data["wall_seconds"] = _time.time() - t_start
        for c in man.data["cases"]:
            if c["status"] in ("pending", "running"):
                c.update(status="failed", error=c["error"] or "the sweep stopped before this case finished")
        man.write()
        if own_client is not None:
            own_client.close()
        if own_cluster is not None:
            own_cluster.close()
    if progress:
        n = man.counts()
        print(f"sweep: finished in {_fmt_seconds(man.data['wall_seconds'])}: {n['complete']} complete, "
              f"{n['failed']} failed", file=out, flush=True)
        for c in man.data["cases"]:
            if c["status"] == "failed":
                print(f"  failed: {c['name']}: {c['error']}", file=out, flush=True)
    return man.data


def _execute(plan, outdir, client, todo, man, runner, threads, prog, wait, warm_up_workers=True):
    token = uuid.uuid4().hex[:8]
    topic = f"{EVENT_TOPIC}-{token}"
    events = queue.Queue()
    try:
        client.subscribe_topic(topic, lambda ev: events.put(ev))
    except Exception:  # noqa: BLE001 - no events: "running" is then inferred from submission
        topic = None
    todo_names = {c.name for c in todo}
    waiting = {}     # preparing case -> [dependent cases]
    ready = []
    for c in todo:
        if c.prepares or c.seed not in todo_names:
            ready.append(c)
        else:
            waiting.setdefault(c.seed, []).append(c)
    futures = {}

    def submit(c):
        seed = None
        if not c.prepares:
            seed = os.path.join(outdir, plan.case(c.seed).output)
        spec = {"name": c.name, "scene": plan.scene, "overrides": c.overrides,
                "output": os.path.join(outdir, c.output), "from_checkpoint": seed,
                "threads": threads, "log": os.path.join(outdir, c.name + ".log"), "topic": topic or EVENT_TOPIC}
        rec = man.by_name[c.name]
        man.update(c.name, status="pending", error=None, attempts=rec["attempts"] + 1, reused=False)
        fut = client.submit(runner, spec, key=f"grainlab-sweep-{c.name}-{token}", pure=False, retries=0)
        futures[fut] = c

    for c in ready:
        submit(c)
    warm = []
    if waiting and warm_up_workers:
        # the workers idle while the preparing cases run compile the dependents' kernels
        first = next(iter(waiting.values()))[0]
        spec = {"scene": plan.scene, "overrides": first.overrides, "threads": threads}
        for addr in client.nthreads():
            warm.append(client.submit(warm_up, spec, workers=[addr], allow_other_workers=False, pure=False,
                                      key=f"grainlab-sweep-warm-up-{token}-{addr}", priority=-1))
    man.write()
    prog.show(force=True)

    def drain():
        changed = False
        while True:
            try:
                ev = events.get_nowait()
            except queue.Empty:
                return changed
            msg = ev[1] if isinstance(ev, tuple) and len(ev) == 2 else ev
            if isinstance(msg, dict) and msg.get("event") == "start" and msg.get("name") in man.by_name:
                rec = man.by_name[msg["name"]]
                if rec["status"] == "pending":
                    man.update(msg["name"], status="running", started=_iso(msg.get("time")), worker=msg.get("worker"))
                    man.t_started[msg["name"]] = msg.get("time", _time.time())
                    changed = True

    def fail_dependents(name, reason):
        for d in waiting.pop(name, []):
            man.update(d.name, status="failed", error=f"preparation case {name} failed: {reason}",
                       finished=_iso(_time.time()))

    while futures:
        try:
            done, _ = wait(list(futures), timeout=1.0, return_when="FIRST_COMPLETED")
        except TimeoutError:   # distributed.TimeoutError is the builtin one: nothing finished yet
            done = set()
        changed = drain()
        for fut in done:
            c = futures.pop(fut)
            if fut.status == "finished":
                res = fut.result()
            else:
                try:
                    exc = fut.exception()
                    msg = f"{type(exc).__name__}: {exc}"
                    tb = "".join(traceback.format_exception(type(exc), exc, fut.traceback()))
                except Exception as e2:  # noqa: BLE001
                    msg, tb = f"task {fut.status}: {e2}", None
                res = {"status": "failed", "error": msg, "traceback": tb, "finished": _time.time()}
            fut.release()
            rec = man.by_name[c.name]
            upd = {"status": res.get("status", "failed"), "error": res.get("error"),
                   "finished": _iso(res.get("finished")), "wall_seconds": res.get("wall_seconds"),
                   "shear_seconds": res.get("shear_seconds"), "summary": res.get("summary", {})}
            if res.get("traceback"):
                upd["traceback"] = res["traceback"]
            else:
                rec.pop("traceback", None)
            if res.get("started"):
                upd["started"] = _iso(res["started"])
            for k in ("worker", "process"):
                if res.get(k):
                    upd[k] = res[k]
            man.update(c.name, **upd)
            man.t_started.pop(c.name, None)
            if warm and c.name in waiting:
                # the dependents go now: a warm-up not yet started would only delay them
                client.cancel([f for f in warm if not f.done()])
                warm = []
            if upd["status"] == "complete":
                for d in waiting.pop(c.name, []):
                    submit(d)
            else:
                fail_dependents(c.name, upd["error"])
            changed = True
        if changed:
            man.write()
        prog.show()
    for name in list(waiting):   # dependents of a case that never ran (cannot happen; be safe)
        fail_dependents(name, "it did not run")
    if warm:
        client.cancel([f for f in warm if not f.done()])
    drain()
    if topic is not None:
        try:
            client.unsubscribe_topic(topic)
        except Exception:  # noqa: BLE001 - the client may be closing
            pass
    prog.show(force=True)


__all__ = ["PRESETS", "preset", "plan_sweep", "run_sweep", "run_case", "Plan", "Case", "read_manifest",
           "is_sweep_dir", "dataset_status", "case_name", "dimension_names", "parse_vary", "split_values",
           "default_workers", "local_cluster", "warm_up", "MANIFEST"]
