"""Sample generation: particle sizes (mono- or poly-disperse) and random placement.

Poly-disperse sizes follow a grading table (diameter [m] against percent passing by mass, as a
sieve analysis reports it). Sizes are drawn so that the *mass* distribution of the sample
matches the table: each grading interval is split into fine log-spaced bins, every bin gets its
mass share, the number of spheres in a bin is mass / (rho pi d^3 / 6) (rounded by largest
remainder to the requested count), and diameters are drawn uniformly inside each bin.
Placement is random sequential addition (RSA) in a column: each sphere, largest first, is put at
a uniform random position and kept if it overlaps nothing, so the column holds a dilute,
non-overlapping random gas that gravity then deposits.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from .._config import LEAF
from ..errors import SceneError


def validate_grading(table, where="sample.grading"):
    g = np.asarray(table, dtype=np.float64)
    if g.ndim != 2 or g.shape[1] != 2 or g.shape[0] < 2:
        raise SceneError(f"{where}: expected a list of [diameter_m, percent_passing] rows (at least 2)")
    d, p = g[:, 0], g[:, 1]
    if np.any(d <= 0) or np.any(np.diff(d) <= 0):
        raise SceneError(f"{where}: diameters must be positive and strictly increasing (got {d.tolist()})")
    if np.any(np.diff(p) < 0) or p[0] < 0 or p[-1] > 100:
        raise SceneError(f"{where}: percent passing must rise from >= 0 to <= 100 (got {p.tolist()})")
    if p[0] != 0 or p[-1] != 100:
        raise SceneError(f"{where}: the table must start at 0 % and end at 100 % passing (got {p[0]}, {p[-1]})")
    return d, p


def sample_diameters(grading, count: int, seed: int = 0, bins_per_interval: int = 16):
    """Diameters [m] of ``count`` spheres whose mass grading follows ``grading``."""
    d, p = validate_grading(grading)
    rng = np.random.default_rng(seed)
    edges, masses = [], []
    for k in range(len(d) - 1):
        share = (p[k + 1] - p[k]) / 100.0
        if share <= 0:
            continue
        e = np.geomspace(d[k], d[k + 1], bins_per_interval + 1)
        for a, b in zip(e[:-1], e[1:]):
            edges.append((a, b))
            masses.append(share * (math.log(b) - math.log(a)) / (math.log(d[k + 1]) - math.log(d[k])))
    edges = np.array(edges)
    masses = np.array(masses)
    mid = np.sqrt(edges[:, 0] * edges[:, 1])
    numbers = masses / mid ** 3
    expected = numbers / numbers.sum() * count
    n_bin = np.floor(expected).astype(int)
    rest = count - n_bin.sum()
    if rest > 0:
        n_bin[np.argsort(expected - n_bin)[::-1][:rest]] += 1
    out = np.concatenate([rng.uniform(a, b, n) for (a, b), n in zip(edges, n_bin)])
    rng.shuffle(out)
    return out


def mass_grading(diameters, sieves):
    """Percent passing by mass at each sieve size for a set of diameters."""
    m = np.asarray(diameters) ** 3
    total = m.sum()
    return np.array([100.0 * m[np.asarray(diameters) <= s].sum() / total for s in sieves])


@njit(**LEAF)
def _rsa(radius, lo, hi, seed, max_tries):
    np.random.seed(seed)
    n = radius.shape[0]
    rmax = radius.max()
    size = 2.0 * rmax
    dims = np.empty(3, np.int64)
    for k in range(3):
        dims[k] = max(1, int((hi[k] - lo[k]) / size) + 1)
    head = -np.ones(dims[0] * dims[1] * dims[2], np.int64)
    nxt = -np.ones(n, np.int64)
    pos = np.zeros((n, 3))
    for i in range(n):
        r = radius[i]
        placed = False
        for _t in range(max_tries):
            x = lo[0] + r + np.random.random() * (hi[0] - lo[0] - 2 * r)
            y = lo[1] + r + np.random.random() * (hi[1] - lo[1] - 2 * r)
            z = lo[2] + r + np.random.random() * (hi[2] - lo[2] - 2 * r)
            cx = min(int((x - lo[0]) / size), dims[0] - 1)
            cy = min(int((y - lo[1]) / size), dims[1] - 1)
            cz = min(int((z - lo[2]) / size), dims[2] - 1)
            ok = True
            for ax in range(max(cx - 1, 0), min(cx + 2, dims[0])):
                for ay in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                    for az in range(max(cz - 1, 0), min(cz + 2, dims[2])):
                        j = head[(ax * dims[1] + ay) * dims[2] + az]
                        while j >= 0:
                            dx = pos[j, 0] - x
                            dy = pos[j, 1] - y
                            dz = pos[j, 2] - z
                            s = radius[j] + r
                            if dx * dx + dy * dy + dz * dz < s * s:
                                ok = False
                                break
                            j = nxt[j]
                        if not ok:
                            break
                    if not ok:
                        break
                if not ok:
                    break
            if ok:
                pos[i, 0] = x
                pos[i, 1] = y
                pos[i, 2] = z
                c = (cx * dims[1] + cy) * dims[2] + cz
                nxt[i] = head[c]
                head[c] = i
                placed = True
                break
        if not placed:
            return pos, i
    return pos, n


def random_placement(radius, lower, upper, seed=0, max_tries=20000):
    """Non-overlapping random positions (RSA, largest first) inside the box lower..upper."""
    r = np.asarray(radius, dtype=np.float64)
    order = np.argsort(-r, kind="stable")
    pos, placed = _rsa(np.ascontiguousarray(r[order]), np.asarray(lower, float), np.asarray(upper, float),
                       int(seed), int(max_tries))
    if placed < r.size:
        raise SceneError(f"sample: random placement found room for only {placed} of {r.size} spheres in "
                         f"{list(lower)}..{list(upper)}; lower sample.column_fill")
    out = np.empty_like(pos)
    out[order] = pos
    return out
