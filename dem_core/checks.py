"""Checks that run before any work: output paths, and the physical and geometric sanity of a
state (coincident or overlapping spheres, walls that cross, a box too small, the memory a
scene needs). Each raises an error that names the path, the field or the particles.
"""
from __future__ import annotations

import math
import os
import tempfile

import numpy as np

from .errors import OutputError, SceneError

#: largest overlap of two spheres in a given state, over the smaller radius, before it is an
#: error (``particles.max_initial_overlap`` raises it): a generator or a file that leaves
#: spheres interpenetrating starts the run with a burst of elastic energy
MAX_INITIAL_OVERLAP = 0.05


# --------------------------------------------------------------------------- output paths
def _existing_ancestor(path: str) -> str:
    d = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(d):
        parent = os.path.dirname(d)
        if parent == d:
            break
        d = parent
    return d


def _writable_folder(folder: str, what: str) -> None:
    """Create ``folder`` if needed and prove it writable with a probe file."""
    anc = folder if os.path.exists(folder) else _existing_ancestor(os.path.join(folder, "x"))
    if os.path.exists(anc) and not os.path.isdir(anc):
        raise OutputError(f"cannot create {what}: {anc} is a file, not a folder")
    try:
        os.makedirs(folder, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".grainlab-probe-", dir=folder)
        os.close(fd)
        os.remove(probe)
    except OSError as exc:
        from .parts import cause

        raise OutputError(f"cannot write {what}: {cause(exc, os.path.join(folder, 'x'))}") from None


def output_file(path, inputs=(), what="the dataset") -> str:
    """Check that a dataset can be written at ``path`` before a run starts: not a folder, not
    under a file, in a writable folder, and not one of the ``inputs`` (the scene, a dataset
    read from). Returns the path."""
    path = os.fspath(path)
    if not path or path.endswith(os.sep):
        raise OutputError(f"-o {path!r}: name a file for {what} (for example run.nc)")
    if os.path.isdir(path):
        raise OutputError(f"-o {path}: a folder; name a file for {what} (for example {os.path.join(path, 'run.nc')})")
    real = os.path.realpath(path)
    for item in inputs:
        if item and os.path.exists(os.fspath(item)) and os.path.realpath(os.fspath(item)) == real:
            raise OutputError(f"-o {path}: that is also an input of this command ({item}); writing "
                              f"{what} there would destroy it")
    _writable_folder(os.path.dirname(os.path.abspath(path)), f"{what} {path}")
    return path


def output_folder(path, what="the report") -> str:
    """Check that ``path`` is (or can be made) a writable folder."""
    path = os.fspath(path)
    if os.path.exists(path) and not os.path.isdir(path):
        raise OutputError(f"-o {path}: a file, not a folder; {what} is a folder of files")
    _writable_folder(path, f"{what} in {path}")
    return path


# --------------------------------------------------------------------------- the state
def check_particles(position, radius, tolerance=MAX_INITIAL_OVERLAP, where="particles") -> None:
    """No two spheres coincide or overlap by more than ``tolerance`` of the smaller radius
    (a cell-list search, O(N))."""
    from scipy.spatial import cKDTree

    n = position.shape[0]
    if n < 2:
        return
    tree = cKDTree(position)
    pairs = tree.query_pairs(2.0 * float(radius.max()), output_type="ndarray")
    if not pairs.size:
        return
    i, j = pairs[:, 0], pairs[:, 1]
    dist = np.linalg.norm(position[i] - position[j], axis=1)
    small = np.minimum(radius[i], radius[j])
    ratio = (radius[i] + radius[j] - dist) / small
    k = int(np.argmax(ratio))
    if dist.min() == 0.0:
        z = int(np.argmin(dist))
        raise SceneError(f"{where}: particles {int(i[z])} and {int(j[z])} lie at the same position "
                         f"{position[i[z]].tolist()}")
    if ratio[k] > tolerance:
        bad = int(np.count_nonzero(ratio > tolerance))
        raise SceneError(f"{where}: particles {int(i[k])} and {int(j[k])} overlap by {ratio[k]:.3g} of the "
                         f"smaller radius ({bad} pair(s) beyond {tolerance:g}); the state must leave the "
                         "spheres apart, or raise particles.max_initial_overlap")


def check_walls(walls, radius_max=0.0) -> None:
    """Walls with an area, none lying in another with the same facing (a duplicate), none
    crossing another's face through its interior; a closed box at least one sphere wide."""
    from .walls import Wall  # noqa: F401 - documents the type

    data = []
    for w in walls:
        n, a1, a2 = w.axes()
        h = np.asarray(w.half_extents, float)
        data.append((w.name, np.asarray(w.center, float), n, a1, a2, h))
    for k, (name, c, n, a1, a2, h) in enumerate(data):
        for name2, c2, n2, b1, b2, h2 in data[k + 1:]:
            if abs(abs(n @ n2) - 1.0) < 1e-9:
                if abs((c2 - c) @ n) > 1e-12 * (1 + np.abs(c).max()) or n @ n2 < 0:
                    continue            # parallel planes, or back to back (a plate): fine
                # coplanar and facing the same way: do the rectangles share area?
                if _coplanar_overlap(c, a1, a2, h, c2, b1, b2, h2):
                    raise SceneError(f"walls: '{name}' and '{name2}' lie in one plane, facing the same way, "
                                     "and overlap: one of them is a duplicate")
                continue
            seg = _crossing(c, n, a1, a2, h, c2, n2, b1, b2, h2)
            if seg > 1e-9 * max(h.max(), h2.max()):
                raise SceneError(f"walls: '{name}' and '{name2}' cut through each other (their faces cross "
                                 f"along {seg:.3g} m inside both); walls may meet only at their edges")
    if radius_max > 0:
        for axis in range(3):
            up = [d for d in data if d[2][axis] > 0.999]
            down = [d for d in data if d[2][axis] < -0.999]
            if up and down:
                gap = min(d[1][axis] for d in down) - max(d[1][axis] for d in up)
                if 0 < gap < 2.0 * radius_max:
                    raise SceneError(f"walls: the box is {gap:.4g} m wide along {'xyz'[axis]}, narrower than "
                                     f"its largest sphere ({2 * radius_max:.4g} m across)")


def _coplanar_overlap(c, a1, a2, h, c2, b1, b2, h2) -> bool:
    # separating-axis test of two rectangles in one plane
    corners = lambda c0, u, v, hh: [c0 + s * hh[0] * u + t * hh[1] * v for s in (-1, 1) for t in (-1, 1)]
    p, q = corners(c, a1, a2, h), corners(c2, b1, b2, h2)
    for axis in (a1, a2, b1, b2):
        pa, qa = [x @ axis for x in p], [x @ axis for x in q]
        if max(pa) <= min(qa) + 1e-12 or max(qa) <= min(pa) + 1e-12:
            return False
    return True


def _crossing(c, n, a1, a2, h, c2, n2, b1, b2, h2) -> float:
    """Length of the part of the two planes' intersection line that lies strictly inside
    both rectangles (0 if they meet only at an edge or not at all)."""
    d = np.cross(n, n2)
    d /= np.linalg.norm(d)
    # a point on both planes: solve n.x = n.c, n2.x = n2.c2, d.x = d.c
    A = np.array([n, n2, d])
    p0 = np.linalg.solve(A, np.array([n @ c, n2 @ c2, d @ c]))
    lo, hi = -math.inf, math.inf
    for center, u, v, hh in ((c, a1, a2, h), (c2, b1, b2, h2)):
        for axis, half in ((u, hh[0]), (v, hh[1])):
            s = d @ axis
            off = (p0 - center) @ axis
            if abs(s) < 1e-15:
                if abs(off) >= half * (1 - 1e-12):
                    return 0.0       # the line runs along (or outside) an edge of this face
                continue
            t1, t2 = (-half - off) / s, (half - off) / s
            lo, hi = max(lo, min(t1, t2)), min(hi, max(t1, t2))
    return max(0.0, hi - lo)


# --------------------------------------------------------------------------- memory
# resident memory a run takes per particle, ledger on: 0.93 kB (1 thread) and 0.90 kB (2
# threads) measured as the growth from the 11,700-sphere bench packing to its 105,300-sphere
# tiling (3.9 Verlet pairs per particle), rounded up; plus the interpreter, Numba and the
# compiled kernels (about 300 MB at 11,700 spheres)
BYTES_PER_PARTICLE = 1000
BASE_BYTES = 300 * 2 ** 20


def check_memory(n_particles: int, where: str) -> None:
    """Refuse, before allocating, a scene whose particles would not fit in the memory this
    machine has available (``BYTES_PER_PARTICLE`` each, plus ``BASE_BYTES``)."""
    need = BASE_BYTES + int(n_particles) * BYTES_PER_PARTICLE
    avail = available_memory()
    if avail is not None and need > 0.8 * avail:
        raise SceneError(f"{where} = {n_particles:,}: the run would need about {need / 2**30:.3g} GiB, and this "
                         f"machine has {avail / 2**30:.3g} GiB available; use fewer particles")


def available_memory() -> int | None:
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
