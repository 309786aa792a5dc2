"""What a benchmark ran on: the machine (``machine_info``), the checkout's git revision and
modified solver files (``git_state``), and a fingerprint of the sources each worker ran
(``solver_fingerprint``)."""
from __future__ import annotations

import os
import platform
import re
import subprocess

import numpy as np

from .states import repo_root


def machine_info() -> dict:
    import llvmlite
    import numba

    info = {"cpu_model": platform.processor() or "unknown", "python": platform.python_version(),
            "platform": platform.platform(), "numpy": np.__version__, "numba": numba.__version__,
            "llvmlite": llvmlite.__version__, "os_cpu_count": os.cpu_count()}
    try:
        info["usable_cpus"] = len(os.sched_getaffinity(0))
    except AttributeError:
        info["usable_cpus"] = os.cpu_count()
    try:
        with open("/proc/cpuinfo") as fh:
            text = fh.read()
        first = text.split("\n\n")[0]
        fields = {}
        for line in first.splitlines():
            if ":" in line:
                a, b = line.split(":", 1)
                fields[a.strip()] = b.strip()
        info["cpu_model"] = fields.get("model name", info["cpu_model"])
        info["cpu_family_model_stepping"] = "/".join(fields.get(x, "?") for x in ("cpu family", "model", "stepping"))
        info["cpu_mhz"] = fields.get("cpu MHz")
        info["cache_size"] = fields.get("cache size")
        flags = set(fields.get("flags", "").split())
        info["simd"] = [f for f in ("sse4_2", "avx", "avx2", "fma", "avx512f", "avx512vl", "amx_tile") if f in flags]
        info["hypervisor"] = "hypervisor" in flags
        info["logical_cpus"] = text.count("processor\t:")
    except OSError:
        pass
    try:
        with open("/proc/meminfo") as fh:
            m = re.search(r"MemTotal:\s+(\d+) kB", fh.read())
        info["memory_gib"] = round(int(m.group(1)) / 2 ** 20, 1) if m else None
    except OSError:
        info["memory_gib"] = None
    info["load_average"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return info


def solver_fingerprint() -> str:
    """A hash of the solver's sources (``dem_core/**/*.py``): the checkout may be edited while a
    long benchmark runs, and each worker records the code it ran. (Since the laboratory wing
    left ``dem_core`` this walked ``lab/`` instead and missed solver edits; it finds the solver
    by its package now.)"""
    import hashlib

    import dem_core

    h = hashlib.sha256()
    root = os.path.dirname(os.path.abspath(dem_core.__file__))
    for d, _dirs, files in sorted(os.walk(root)):
        for f in sorted(files):
            if f.endswith(".py"):
                h.update(os.path.relpath(os.path.join(d, f), root).encode())
                with open(os.path.join(d, f), "rb") as fh:
                    h.update(fh.read())
    return h.hexdigest()[:12]


def git_state() -> dict:
    def git(*a):
        try:
            return subprocess.run(["git", *a], cwd=repo_root(), capture_output=True, text=True,
                                  timeout=10).stdout
        except Exception:  # noqa: BLE001 - no git is fine
            return ""
    dirty = git("status", "--porcelain", "--", "dem_core")
    return {"revision": git("rev-parse", "--short", "HEAD").strip() or "unknown",
            "solver_files_modified": [ln[3:] for ln in dirty.splitlines() if len(ln) > 3]}
