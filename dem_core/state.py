"""The solver's state as typed arrays: particles, the two Verlet lists with their contact
history, the walls and the per-chunk work buffers (NamedTuples of NumPy arrays, which the
compiled passes take as they are), and their allocation for a new run.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .contact.columns import N_DIAG, N_LEDGER, N_PP, N_REC, N_STATE, N_WALL_DISS, N_WALLACC
from .integrate import N_KIN
from .walls import MOTION_MODES


def contiguous(a, dtype=np.float64):
    """``a`` as a C-contiguous array of ``dtype`` (what the compiled passes expect)."""
    return np.ascontiguousarray(a, dtype=dtype)


class Particles(NamedTuple):
    """Per-particle arrays, in the solver's (cell-sorted) order; ``pid`` maps to original ids."""
    position: np.ndarray
    velocity: np.ndarray
    velocity_pred: np.ndarray
    spin: np.ndarray
    spin_pred: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    roll_torque: np.ndarray
    roll_strength: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    inertia: np.ndarray
    inv_inertia: np.ndarray
    material: np.ndarray
    pid: np.ndarray
    ref_position: np.ndarray


class Pairs(NamedTuple):
    """The sphere-sphere Verlet list in CSR form (``row_start``, ``pair_j`` with j > i) and its
    per-pair contact history, touch flags and contact record."""
    row_start: np.ndarray
    pair_j: np.ndarray
    hist: np.ndarray
    touch: np.ndarray
    rec: np.ndarray


class WallPairs(NamedTuple):
    """The sphere-wall Verlet list (``count[0]`` live entries) with history, touch and record."""
    wpair_i: np.ndarray
    wpair_w: np.ndarray
    count: np.ndarray
    hist: np.ndarray
    touch: np.ndarray
    rec: np.ndarray


class WallState(NamedTuple):
    """Per-wall geometry, motion (mode, servo target) and the loads and work the particles exert."""
    center: np.ndarray
    axis1: np.ndarray
    axis2: np.ndarray
    normal: np.ndarray
    half: np.ndarray
    velocity: np.ndarray
    base_velocity: np.ndarray
    material: np.ndarray
    mode: np.ndarray
    target: np.ndarray
    relax: np.ndarray
    max_speed: np.ndarray
    ref_center: np.ndarray
    force: np.ndarray
    force_normal: np.ndarray
    force_tangential: np.ndarray
    stiffness: np.ndarray
    contacts: np.ndarray
    elastic_load: np.ndarray
    servo_bias: np.ndarray
    work: np.ndarray
    impulse: np.ndarray
    dissipation: np.ndarray


class Work(NamedTuple):
    """Per-thread-chunk buffers of the passes (forces, wall loads, ledger, state sums, diagnostics)
    and the chunk bounds."""
    chunk_lo: np.ndarray
    chunk_hi: np.ndarray
    wchunk_lo: np.ndarray
    wchunk_hi: np.ndarray
    span_hi: np.ndarray
    acc_force: np.ndarray
    acc_torque: np.ndarray
    acc_roll: np.ndarray
    acc_wall: np.ndarray
    ledger: np.ndarray
    state: np.ndarray
    diag: np.ndarray
    dissipation: np.ndarray
    kin: np.ndarray
    disp: np.ndarray
    glob: np.ndarray
    out: np.ndarray


def _in_plane(wall):
    n = wall.axes()[0]
    v = np.asarray(wall.velocity, dtype=np.float64)
    return v - np.dot(v, n) * n


def new_particles(position, velocity, spin, radius, mass, inertia, material, acc_force, acc_torque,
                  acc_roll) -> Particles:
    """The particle arrays of a new run (force, torque and rolling strength are the first chunk's
    accumulators, which the chunk reduction sums into)."""
    _c = contiguous
    n = position.shape[0]
    return Particles(position=_c(position.copy()), velocity=velocity.copy(), velocity_pred=velocity.copy(),
                     spin=spin.copy(), spin_pred=spin.copy(), force=acc_force[0],
                     torque=acc_torque[0], roll_torque=np.zeros((n, 3)),
                     roll_strength=acc_roll[0], radius=_c(radius), mass=_c(mass),
                     inv_mass=_c(1.0 / mass), inertia=_c(inertia), inv_inertia=_c(1.0 / inertia),
                     material=_c(material, np.int64), pid=np.arange(n, dtype=np.int64),
                     ref_position=_c(position.copy()))


def new_walls(walls, material_index) -> WallState:
    """The wall arrays of ``walls`` (``Wall`` objects); ``material_index`` maps material names."""
    _c = contiguous
    nw = len(walls)
    axes = [w.axes() for w in walls]
    return WallState(
        center=_c([w.center for w in walls]).reshape(nw, 3),
        axis1=_c([a[1] for a in axes]).reshape(nw, 3),
        axis2=_c([a[2] for a in axes]).reshape(nw, 3),
        normal=_c([a[0] for a in axes]).reshape(nw, 3),
        half=_c([w.half_extents for w in walls]).reshape(nw, 2),
        velocity=_c([w.velocity if w.motion == "velocity" else (0, 0, 0) for w in walls]).reshape(nw, 3),
        base_velocity=_c([_in_plane(w) if w.motion == "servo" else (0, 0, 0) for w in walls]).reshape(nw, 3),
        material=_c([material_index[w.material] for w in walls], np.int64).reshape(nw),
        mode=_c([MOTION_MODES[w.motion] for w in walls], np.int64).reshape(nw),
        target=_c([w.target() for w in walls]).reshape(nw),
        relax=_c([w.servo_relax for w in walls]).reshape(nw),
        max_speed=_c([w.servo_max_speed for w in walls]).reshape(nw),
        ref_center=_c([w.center for w in walls]).reshape(nw, 3),
        force=np.zeros((nw, 3)), force_normal=np.zeros((nw, 3)),
        force_tangential=np.zeros((nw, 3)), stiffness=np.zeros(nw), contacts=np.zeros(nw),
        elastic_load=np.zeros(nw), servo_bias=np.zeros(nw), work=np.zeros(nw),
        impulse=np.zeros((nw, 3)), dissipation=np.zeros((nw, N_WALL_DISS)))


def empty_pairs(n, history_width) -> tuple:
    """Empty sphere-sphere and sphere-wall lists (``Pairs``, ``WallPairs``); the first rebuild fills them."""
    hw = history_width
    pairs = Pairs(row_start=np.zeros(n + 1, np.int64), pair_j=np.zeros(0, np.int32),
                  hist=np.zeros((0, hw)), touch=np.zeros(0, np.uint8), rec=np.zeros((0, N_REC)))
    wall_pairs = WallPairs(wpair_i=np.zeros(0, np.int32), wpair_w=np.zeros(0, np.int32),
                           count=np.zeros(1, np.int64), hist=np.zeros((0, hw)),
                           touch=np.zeros(0, np.uint8), rec=np.zeros((0, N_REC)))
    return pairs, wall_pairs


def new_work(n_chunks, n, n_walls, acc_force, acc_torque, acc_roll) -> Work:
    """The per-chunk buffers of ``n_chunks`` threads for ``n`` particles and ``n_walls`` walls."""
    return Work(chunk_lo=np.zeros(n_chunks, np.int64), chunk_hi=np.zeros(n_chunks, np.int64),
                wchunk_lo=np.zeros(n_chunks, np.int64), wchunk_hi=np.zeros(n_chunks, np.int64),
                span_hi=np.zeros(n_chunks, np.int64),
                acc_force=acc_force, acc_torque=acc_torque, acc_roll=acc_roll,
                acc_wall=np.zeros((n_chunks, n_walls, N_WALLACC)),
                ledger=np.zeros((n_chunks, N_LEDGER)), state=np.zeros((n_chunks, N_STATE)),
                diag=np.zeros((n_chunks, N_DIAG)),
                dissipation=np.zeros((n_chunks, n, N_PP)),
                kin=np.zeros((n_chunks, N_KIN)), disp=np.zeros(n_chunks), glob=np.zeros(4),
                out=np.zeros(5))
