"""What a ``Simulation`` is built from, read and checked: the particles' arrays, the materials
they and the walls are made of, the walls and the interactions, and from the materials'
pair table the ``ContactSpec`` of the laws the scene needs (a frictionless scene compiles no
tangential law, an undamped one no dashpot). Every error names the field and, where there is
one, the particle.
"""
from __future__ import annotations

import math

import numpy as np

from .contact.columns import P_DN, P_DT, P_MU, P_MUR
from .contact.spec import ContactSpec
from .contact.tangential import TANGENTIAL_LAWS
from .errors import SceneError

# model.coulomb_limit: what the Coulomb limit mu F_cn bounds -> ContactSpec.dashpot_in_cap
#   "total": spring + tangential dashpot (the default; friction never exceeds Coulomb)
#   "spring": the spring alone, the dashpot added outside (the paper's Formula 1 as written)
COULOMB_LIMITS = {"total": True, "spring": False}


def positive(field, value, default, allow_inf=False):
    """A positive number from a scene or API value (``default`` when None; infinity, which
    switches a limit off, only where ``allow_inf``)."""
    if value is None:
        return default
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and value > 0
          and (math.isfinite(value) or (allow_inf and value == math.inf)))
    if not ok:
        raise SceneError(f"{field} = {value!r}: must be a positive number" + (" (or inf)" if allow_inf else ""))
    return float(value)


def read_particles(position, radius, velocity, spin, check_state, max_initial_overlap) -> tuple:
    """(position (N, 3), radius (N,), velocity (N, 3), spin (N, 3)) as float64 arrays, checked:
    finite, positive radii, and (``check_state``) no initial overlap past the limit."""
    from . import checks

    position = np.asarray(position, dtype=np.float64)
    n = position.shape[0] if position.ndim == 2 else -1
    if position.ndim != 2 or position.shape[1] != 3 or n < 1:
        raise SceneError(f"particles.position: expected an (N, 3) array, got shape {position.shape}")
    bad = np.flatnonzero(~np.all(np.isfinite(position), axis=1))
    if bad.size:
        raise SceneError(f"particles.position of particle {bad[0]} is not finite: {position[bad[0]]}")
    radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)).copy()
    bad = np.flatnonzero(~(np.isfinite(radius) & (radius > 0)))
    if bad.size:
        raise SceneError(f"particles.radius of particle {bad[0]} = {radius[bad[0]]!r}: must be positive [m]")
    if check_state:       # False for a state the solver itself produced (a checkpoint)
        checks.check_particles(position, radius, positive("particles.max_initial_overlap",
                                                          max_initial_overlap, checks.MAX_INITIAL_OVERLAP))
    arrays = []
    for label, given in (("velocity", velocity), ("spin", spin)):
        arr = np.zeros((n, 3)) if given is None else np.ascontiguousarray(np.broadcast_to(given, (n, 3)),
                                                                          dtype=np.float64)
        bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
        if bad.size:
            raise SceneError(f"particles.{label} of particle {bad[0]} is not finite")
        arrays.append(arr)
    return position, radius, arrays[0], arrays[1]


def particle_materials(materials, particle_material, n) -> tuple:
    """({name: index}, material index of each of the ``n`` particles) from names or indices."""
    names = [m.name for m in materials]
    if len(set(names)) != len(names):
        raise SceneError(f"materials: duplicate names in {names}")
    index = {m.name: k for k, m in enumerate(materials)}
    pm = np.broadcast_to(np.asarray(particle_material), (n,))
    if pm.dtype.kind in "US":
        try:
            mat = np.array([index[str(s)] for s in pm], dtype=np.int64)
        except KeyError as exc:
            raise SceneError(f"particles.material: unknown material {exc.args[0]!r}; known: {names}") from None
    else:
        mat = pm.astype(np.int64)
        if mat.min() < 0 or mat.max() >= len(materials):
            raise SceneError("particles.material: index out of range")
    for k in np.unique(mat):
        materials[k].validate("materials", for_particles=True)
    return index, mat


def check_walls_and_interactions(walls, interactions, materials, index, largest_radius) -> None:
    """Unique, valid walls of known materials; interactions naming known materials."""
    from . import checks

    names = [m.name for m in materials]
    wall_names = [w.name for w in walls]
    if len(set(wall_names)) != len(wall_names):
        raise SceneError(f"walls: duplicate names in {wall_names}")
    for w in walls:
        w.validate()
    checks.check_walls(walls, largest_radius)
    for w in walls:
        if w.material not in index:
            raise SceneError(f"walls.{w.name}.material = {w.material!r}: unknown material; known: {names}")
        materials[index[w.material]].validate("materials", for_particles=False)
    for k, it in enumerate(interactions):
        it.validate(f"interactions[{k}]")
        for name in it.pair:
            if name != "*" and name not in index:
                raise SceneError(f"interactions[{k}].pair names unknown material {name!r}; known: {names}")


def choose_spec(table, materials, particle_mats, wall_mats, tangential, coulomb_limit, ledger,
                particle_energy, parallel) -> ContactSpec:
    """The laws the scene needs, from the pair table of the materials its spheres and walls use.

    A Coulomb-only (viscous) tangential law needs a dashpot to regularise min(mu F_n, Ct |v_t|):
    a pair with friction but no tangential damping borrows its normal damping factor (Dt = Dn),
    written into ``table`` here."""
    if tangential not in TANGENTIAL_LAWS:
        raise SceneError(f"model.tangential = {tangential!r}: expected one of "
                         + ", ".join(repr(k) for k in TANGENTIAL_LAWS))
    if coulomb_limit not in COULOMB_LIMITS:
        raise SceneError(f"model.coulomb_limit = {coulomb_limit!r}: expected one of {list(COULOMB_LIMITS)}")
    pm_set, wm_set = sorted(set(particle_mats)), sorted(set(wall_mats))

    def blocks():
        pp = table[np.ix_(pm_set, pm_set)]
        pw = table[np.ix_(pm_set, wm_set)] if wm_set else np.zeros((1, 1, table.shape[2]))
        return pp, pw

    pp, pw = blocks()
    wall_tangential = tangential if np.any(pw[..., P_MU] > 0) else "none"
    if TANGENTIAL_LAWS[tangential].viscous:
        for a in range(table.shape[0]):
            for b in range(table.shape[1]):
                row = table[a, b]
                if row[P_MU] > 0 and row[P_DT] <= 0:
                    if row[P_DN] <= 0:
                        raise SceneError(
                            f"model.tangential = {tangential!r}: the pair ({materials[a].name}, "
                            f"{materials[b].name}) has friction but neither tangential_damping nor "
                            "normal damping (restitution < 1) to regularise the Coulomb force")
                    row[P_DT] = row[P_DN]
        pp, pw = blocks()
    pp_t = tangential if np.any(pp[..., P_MU] > 0) else "none"
    damping = bool(np.any(pp[..., [P_DN, P_DT]] > 0) or np.any(pw[..., [P_DN, P_DT]] > 0))
    t_damping = bool(np.any((pp[..., P_MU] > 0) & (pp[..., P_DT] > 0))
                     or np.any((pw[..., P_MU] > 0) & (pw[..., P_DT] > 0)))
    rolling = bool(np.any(pp[..., P_MUR] > 0) or np.any(pw[..., P_MUR] > 0))
    return ContactSpec(tangential=pp_t, wall_tangential=wall_tangential, damping=damping,
                       tangential_damping=t_damping, dashpot_in_cap=COULOMB_LIMITS[coulomb_limit],
                       rolling=rolling, ledger=bool(ledger), particle_energy=bool(ledger and particle_energy),
                       parallel=parallel)
