"""Planning a sweep: parsing ``--vary`` (values split at the commas outside brackets and
quotes, ``--set`` literals), the short dimension names and the case names derived from the
varied values, and the ``Plan``: every case with its overrides, its scene checked, its
preparation key and its role (prepares its sample, or is seeded from the first case of its
preparation group). Nothing here runs a case or imports Dask."""
from __future__ import annotations

import hashlib
import itertools
import json
import re
import sys
from dataclasses import dataclass, field

from dem_core.errors import SceneError
from dem_core.scenes import scene_path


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
