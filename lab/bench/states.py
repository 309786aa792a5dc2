"""The benchmark's states: the reference packings (where they live, ``load_state``), the large
states tiled from them (``tile_state``, ``seam_overlaps``, ``tiles_for``), the settled copies
(``settle_state``), and the benchmark's ``Simulation`` of a state (``build_simulation``, the
scene of ``config``) with its Numba thread count (``_set_threads``)."""
from __future__ import annotations

import math
import os

import numpy as np

from .config import (DENSITY, DT, FRICTION, GRAVITY, LEDGER_MODES, POISSON, REFERENCE_FILES,
                     RESTITUTION, SHEAR_MODULUS)


def repo_root() -> str:
    """The repository root (this file is <repo>/lab/bench/states.py)."""
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def reference_dir() -> str | None:
    """Where the reference packings live: $GRAINLAB_BENCH_DATA, <repo>/shared/bench or ../shared/bench."""
    cands = [os.environ.get("GRAINLAB_BENCH_DATA", ""), os.path.join(repo_root(), "shared", "bench"),
             os.path.join(os.path.dirname(repo_root()), "shared", "bench")]
    for d in cands:
        if d and all(os.path.exists(os.path.join(d, f)) for f in REFERENCE_FILES):
            return d
    return None


def load_state(path: str) -> dict:
    """A state file (see ``scene.read_state_csv``) with its box ``0<x,y<L`` and lid ``0<z<H``."""
    from dem_core.errors import SceneError
    from dem_core.scene import header_value, read_state_csv

    pos, rad, vel, spin = read_state_csv(path)
    lid = header_value(path, r"0<z<([0-9.eE+-]+)")
    side = header_value(path, r"0<x,y<([0-9.eE+-]+)")
    if lid is None:
        raise SceneError(f"{path}: no lid height '0<z<H' in the header")
    if side is None:
        side = 0.060
    n = pos.shape[0]
    from dem_core.output import portable_path

    source = portable_path(path)
    ref = reference_dir()
    if ref is not None and os.path.dirname(os.path.abspath(path)) == os.path.abspath(ref):
        source = os.path.join("<reference packings>", os.path.basename(path))
    return {"name": os.path.splitext(os.path.basename(path))[0], "source": source,
            "position": pos, "radius": rad,
            "velocity": np.zeros((n, 3)) if vel is None else vel,
            "spin": np.zeros((n, 3)) if spin is None else spin,
            "box": (float(side), float(side), float(lid)), "tiles": (1, 1)}


TILINGS = ("mirror", "shift")


def tile_state(state: dict, nx: int, ny: int, method: str = "mirror") -> dict:
    """The packing repeated nx x ny times in x and y, the box enlarged to (nx Lx, ny Ly, H).

    ``method="shift"``: tile (kx, ky) is the packing shifted by (kx Lx, ky Ly, 0) (periodic
    images). The interior seams become free faces: the side-wall contacts vanish and, since the
    settled packing leans on its side walls, each tile relaxes laterally during the run.
    ``method="mirror"``: tile (kx, ky) is also shifted by (kx Lx, ky Ly, 0), but reflected in x
    when kx is odd and in y when ky is odd (positions, velocities, and spins as axial vectors),
    so each seam is a mirror plane: a sphere that touched a side wall now touches its own image,
    and the lateral confinement of the packing is kept. Velocities and spins are copied.

    The result carries ``seam_contacts``: image pairs closer than R_i + R_j across an interior
    seam (none for "shift"; for "mirror", the mirrored side-wall contacts).
    """
    if method not in TILINGS:
        raise ValueError(f"tiling {method!r}: expected one of {TILINGS}")
    lx, ly, lz = state["box"]
    pos, vel, spin = [], [], []
    for kx in range(nx):
        for ky in range(ny):
            p = state["position"].copy()
            v = state["velocity"].copy()
            w = state["spin"].copy()
            if method == "mirror" and kx % 2:          # reflect x: polar -x, axial (x, -y, -z)
                p[:, 0] = lx - p[:, 0]
                v[:, 0] *= -1.0
                w[:, 1] *= -1.0
                w[:, 2] *= -1.0
            if method == "mirror" and ky % 2:          # reflect y: polar -y, axial (-x, y, -z)
                p[:, 1] = ly - p[:, 1]
                v[:, 1] *= -1.0
                w[:, 0] *= -1.0
                w[:, 2] *= -1.0
            p[:, 0] += kx * lx
            p[:, 1] += ky * ly
            pos.append(p)
            vel.append(v)
            spin.append(w)
    reps = nx * ny
    out = {"name": f"{state['name']}_{method}{nx}x{ny}", "source": state["source"],
           "position": np.ascontiguousarray(np.concatenate(pos)),
           "radius": np.tile(state["radius"], reps),
           "velocity": np.ascontiguousarray(np.concatenate(vel)),
           "spin": np.ascontiguousarray(np.concatenate(spin)),
           "box": (nx * lx, ny * ly, lz), "tiles": (nx, ny), "tiling": method,
           "settled": state.get("settled")}
    out["seam_contacts"] = seam_overlaps(out, lx, ly)
    return out


def seam_overlaps(state: dict, lx: float, ly: float) -> int:
    """Pairs of spheres closer than R_i + R_j across an interior seam x = k lx or y = k ly."""
    from scipy.spatial import cKDTree

    pos, rad = state["position"], state["radius"]
    nx, ny = state["tiles"]
    reach = 2.0 * float(rad.max())
    fx = np.mod(pos[:, 0], lx)
    fy = np.mod(pos[:, 1], ly)
    near = np.minimum(fx, lx - fx) < reach
    near |= np.minimum(fy, ly - fy) < reach
    sel = np.flatnonzero(near)
    if sel.size < 2 or nx * ny == 1:
        return 0
    tree = cKDTree(pos[sel])
    pairs = tree.query_pairs(reach, output_type="ndarray")
    if pairs.size == 0:
        return 0
    a, b = sel[pairs[:, 0]], sel[pairs[:, 1]]
    d = np.linalg.norm(pos[a] - pos[b], axis=1)
    touching = d < rad[a] + rad[b]
    # across a seam: the two lie in different tiles
    ta = np.floor(pos[a, 0] / lx) * ny + np.floor(pos[a, 1] / ly)
    tb = np.floor(pos[b, 0] / lx) * ny + np.floor(pos[b, 1] / ly)
    return int(np.count_nonzero(touching & (ta != tb)))


def tiles_for(target: int, n_source: int) -> tuple:
    """The square tiling (k, k) whose particle count is closest to ``target``."""
    k = max(1, int(round(math.sqrt(target / n_source))))
    return k, k


def settle_state(state: dict, steps: int) -> dict:
    """The state after ``steps`` steps of the benchmark's own law (1 thread, ledger off).

    The reference packings are not at rest under this law: in the first few thousand steps
    dense_3000 loses half its contacts and dense_11700 gains a fifth, and both then climb
    towards about two contacts per particle. A per-particle cost compared across the raw files
    therefore mixes the size with the contact density; after ``SETTLE_STEPS`` steps both
    reference packings hold about 1.9-2.1 contacts per particle, so their costs (and that of the
    settled 11,700 packing tiled) compare the size alone. Positions, velocities and spins are
    carried over; tangential spring history is not (it is rebuilt within a few steps).
    """
    sim = build_simulation(state, threads=1, ledger="off")
    sim.advance(int(steps))
    d = sim.state_by_id()
    return dict(state, name=f"{state['name']}_settled{int(steps)}",
                position=np.ascontiguousarray(d["position"]),
                velocity=np.ascontiguousarray(d["velocity"]),
                spin=np.ascontiguousarray(d["spin"]), settled=int(steps))


def build_simulation(state: dict, threads: int = 1, ledger: str = "on", device: str = "cpu"):
    """The benchmark's ``Simulation`` of a state (the scene of ``config``; see the package docstring)."""
    from dem_core import Interaction, Material, Simulation, box_walls

    led, per_particle = LEDGER_MODES[ledger]
    sphere = Material.from_shear_modulus("chrome_steel", DENSITY, SHEAR_MODULUS, POISSON)
    wall = Material.from_shear_modulus("steel_wall", DENSITY, SHEAR_MODULUS, POISSON)
    return Simulation(position=state["position"], radius=state["radius"],
                      velocity=state["velocity"], spin=state["spin"],
                      particle_material="chrome_steel", materials=[sphere, wall],
                      walls=box_walls([0.0, 0.0, 0.0], state["box"], "steel_wall"),
                      interactions=[Interaction(friction=FRICTION, restitution=RESTITUTION)],
                      tangential="mindlin", dt=DT, gravity=GRAVITY, threads=threads,
                      ledger=led, particle_energy=per_particle, device=device)


def _set_threads(sim):
    """Numba's thread count set to the simulation's (before timing it)."""
    import numba

    numba.set_num_threads(sim.threads)


def _data_rows(path):
    """The data rows of a state file (its particles), without reading them as numbers."""
    with open(path) as fh:
        for line in fh:
            s = line.strip()
            if s and not s.startswith("#") and (s[0].isdigit() or s[0] in "+-."):
                yield s
