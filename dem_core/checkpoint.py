"""Checkpoints: the full state of a run as plain arrays in original particle ids, and its
restore into a run of the same particles and walls (the contact model may differ: the history
slots both models have carry over, the rest start at zero; the spring energy a model switch
drops is booked as released, like a separating contact's).
"""
from __future__ import annotations

import json

import numpy as np

from .contact.columns import L_SEPARATION
from .errors import SceneError
from .ledger import WALL_DISSIPATION, X_T


def match_keys(old_keys, new_keys, base) -> tuple:
    """The one place contact history is merged by key: (``idx``, ``src``) such that
    ``new_keys[idx] == old_keys[src]`` row for row, over the rows of ``new_keys`` found in
    ``old_keys``. Keys are integer pairs (a, b) with 0 <= b < ``base``: (smaller id, larger id)
    of a sphere pair, or (sphere id, wall index) of a wall contact."""
    old_keys = np.asarray(old_keys, dtype=np.int64).reshape(-1, 2)
    new_keys = np.asarray(new_keys, dtype=np.int64).reshape(-1, 2)
    if not len(old_keys) or not len(new_keys):
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    key_old = old_keys[:, 0] * base + old_keys[:, 1]
    key_new = new_keys[:, 0] * base + new_keys[:, 1]
    srt = np.argsort(key_old)
    pos = np.minimum(np.searchsorted(key_old[srt], key_new), len(key_old) - 1)
    idx = np.flatnonzero(key_old[srt][pos] == key_new)
    return idx, srt[pos[idx]]


def checkpoint(sim) -> dict:
    """The full state of a run as plain arrays (original ids), enough to continue it.

    Particles (position, velocity v(n), spin), walls (centre, velocity, mode, servo target and
    load), and the history of every touching contact keyed by (id_i, id_j) with slot names, so
    it can be restored into a run of the same scene even if the contact model differs (shared
    slots carry over, the rest start at zero).
    """
    P, C, WP, W = sim.P, sim.C, sim.WP, sim.W
    order = np.argsort(P.pid)
    n = P.position.shape[0]
    m = int(C.row_start[-1])
    rows = np.repeat(np.arange(n), np.diff(C.row_start))
    live = np.flatnonzero(C.touch[:m] > 0) if C.hist.shape[1] else np.zeros(0, np.int64)
    mw = int(WP.count[0])
    wlive = np.flatnonzero(WP.touch[:mw] > 0) if WP.hist.shape[1] else np.zeros(0, np.int64)
    a, b = P.pid[rows[live]], P.pid[C.pair_j[live]]
    flip = a > b
    hist = C.hist[live].copy()
    sign = sim.spec.history_swap_sign
    hist[flip] *= sign
    return {
        "position": P.position[order].copy(), "velocity": P.velocity[order].copy(),
        "spin": P.spin[order].copy(), "radius": P.radius[order].copy(),
        "wall_center": W.center.copy(), "wall_velocity": W.velocity.copy(),
        "wall_base_velocity": W.base_velocity.copy(), "wall_mode": W.mode.copy(),
        "wall_target": W.target.copy(), "wall_force": W.force.copy(),
        "wall_elastic_load": W.elastic_load.copy(), "wall_stiffness": W.stiffness.copy(),
        "wall_servo_bias": W.servo_bias.copy(),
        "pair_key": np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1).astype(np.int64).reshape(-1, 2),
        "pair_history": hist.reshape(live.size, C.hist.shape[1]),
        "wall_pair_key": np.stack([P.pid[WP.wpair_i[wlive]], WP.wpair_w[wlive]], axis=1).astype(np.int64).reshape(-1, 2),
        "wall_pair_history": WP.hist[wlive].copy().reshape(wlive.size, WP.hist.shape[1]),
        "history_slots": json.dumps(list(sim.spec.layout().items())),
        "time": sim.time, "step": sim.step,
        # the cumulative ledger, so a continued run books from where this one stopped
        "ledger": sim.K.ledger.sum(axis=0), "ledger_global": sim.K.glob.copy(),
        "wall_work": W.work.copy(), "wall_impulse": W.impulse.copy(),
        "wall_dissipation": W.dissipation.copy(),
        "particle_dissipation": sim.K.dissipation.sum(axis=0)[order],
        "roll_torque": P.roll_torque[order].copy(),
        "initial_energies": json.dumps(sim.initial),
        "contact_model": sim.spec.canonical(),
    }


def restore(sim, ck: dict) -> None:
    """Put a checkpoint's state into ``sim`` (a run of the same particles and walls)."""
    P, W = sim.P, sim.W
    n = P.position.shape[0]
    if ck["position"].shape != (n, 3):
        raise SceneError(f"checkpoint holds {ck['position'].shape[0]} particles, the scene {n}")
    order = np.argsort(P.pid)
    if not np.allclose(P.radius[order], ck["radius"], rtol=1e-12):
        raise SceneError("checkpoint radii differ from the scene's: it was written for another sample")
    if ck["wall_center"].shape != W.center.shape:
        raise SceneError("checkpoint walls differ from the scene's")
    P.position[order] = ck["position"]
    P.velocity[order] = ck["velocity"]
    P.velocity_pred[order] = ck["velocity"]
    P.spin[order] = ck["spin"]
    P.spin_pred[order] = ck["spin"]
    P.roll_torque[order] = ck["roll_torque"] if "roll_torque" in ck else 0.0
    for name in ("center", "velocity", "base_velocity", "mode", "target", "force", "elastic_load",
                 "stiffness", "servo_bias"):
        getattr(W, name)[...] = ck[f"wall_{name}"]
    sim.C = sim.C._replace(touch=np.zeros_like(sim.C.touch))
    sim.WP = sim.WP._replace(touch=np.zeros_like(sim.WP.touch))
    sim._rebuild()
    old_slots = dict((k, tuple(v)) for k, v in json.loads(ck["history_slots"]))
    new_slots = sim.spec.layout()
    shared = [(old_slots[k][0], new_slots[k][0], new_slots[k][1]) for k in new_slots
              if k in old_slots and old_slots[k][1] == new_slots[k][1]]
    P, C, WP = sim.P, sim.C, sim.WP
    inv = np.empty(n, np.int64)
    inv[P.pid] = np.arange(n)
    if shared and len(ck["pair_key"]):
        m = int(C.row_start[-1])
        rows = np.repeat(np.arange(n), np.diff(C.row_start))
        a, b = P.pid[rows], P.pid[C.pair_j[:m]]
        idx, src = match_keys(ck["pair_key"], np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1), n)
        flip = a[idx] > b[idx]
        sign = sim.spec.history_swap_sign
        for o0, n0, size in shared:
            vals = ck["pair_history"][src, o0:o0 + size].copy()
            vals[flip] *= sign[n0:n0 + size]
            C.hist[idx, n0:n0 + size] = vals
        C.touch[idx] = 1
    if shared and len(ck["wall_pair_key"]):
        mw = int(WP.count[0])
        idx, src = match_keys(ck["wall_pair_key"], np.stack([P.pid[WP.wpair_i[:mw]], WP.wpair_w[:mw]], axis=1),
                              W.center.shape[0])
        for o0, n0, size in shared:
            WP.hist[idx, n0:n0 + size] = ck["wall_pair_history"][src, o0:o0 + size]
        WP.touch[idx] = 1
    K = sim.K
    K.ledger[...] = 0.0
    K.ledger[0] = ck["ledger"]
    if "tangential_spring_energy" in old_slots and "tangential_spring_energy" not in new_slots:
        # a switch to a model without spring energy (Mindlin -> Coulomb): the energy the springs
        # held leaves the state; book it as spring work released, like a separating contact
        col = old_slots["tangential_spring_energy"][0]
        K.ledger[0, L_SEPARATION] += sum(float(np.sum(ck[k][:, col])) for k in ("pair_history", "wall_pair_history")
                                         if len(ck[k]))
        switched_wall_energy = np.zeros(W.dissipation.shape[0])
        if len(ck["wall_pair_history"]):
            np.add.at(switched_wall_energy, ck["wall_pair_key"][:, 1], ck["wall_pair_history"][:, col])
    else:
        switched_wall_energy = 0.0
    K.glob[...] = ck["ledger_global"]
    W.work[...] = ck["wall_work"]
    W.impulse[...] = ck["wall_impulse"]
    # checkpoints older than the per-wall split restart it at zero
    W.dissipation[...] = ck["wall_dissipation"] if "wall_dissipation" in ck else 0.0
    W.dissipation[:, WALL_DISSIPATION.index(X_T)] += switched_wall_energy
    K.dissipation[...] = 0.0
    K.dissipation[0][inv] = ck["particle_dissipation"]
    sim._initial_forces()
    sim.initial = json.loads(ck["initial_energies"]) if "initial_energies" in ck else sim.energies()
