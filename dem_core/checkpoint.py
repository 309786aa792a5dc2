"""Checkpoints: the full state of a run as plain arrays in original particle ids, and its
restore into a run of the same particles and walls (the contact model may differ: the history
slots both models have carry over, the rest start at zero; the spring energy a model switch
drops is booked as released, like a separating contact's); and the exact state of a run
(``exact_state``: the solver's own arrays and scalars), whose restore continues it bit for bit.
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
    sim.sync_host()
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
    sim.sync_host()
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


# ------------------------------------------------------------------ the exact state
#: the run's Python-side state that the step loop, the watchdog and the samples read
EXACT_SCALARS = ("step", "_time_base", "_step_base", "dt", "courant", "auto_courant", "time_step_rule",
                 "min_steps_per_contact", "rebuilds", "wall_seconds", "compile_seconds", "max_approach_speed",
                 "run_max_approach_speed", "steps_per_contact", "_recent_impacts", "_suspect_ids", "warnings",
                 "_warned", "initial")
#: the solver's arrays (the contact record ``rec`` is left out: only a recorded step writes it)
EXACT_ARRAYS = ("P", "C", "WP", "W", "K")


def solver_layout(sim) -> dict:
    """What an exact state shares with the run it goes into: threads, contact model, sizes."""
    return {"threads": int(sim.threads), "contact_model": sim.spec.canonical(), "device": getattr(sim, "device", "cpu"),
            "particles": int(sim.P.position.shape[0]), "walls": int(sim.W.center.shape[0])}


def exact_state(sim) -> dict:
    """The run's state as the solver holds it, for a bit-for-bit continuation: every array of
    particles (in the solver's cell order), Verlet lists with their history, walls and per-chunk
    buffers, the contact table, the watchdog's limits and the Python-side scalars (step, time
    base, dt, the watchdog's memory, the initial energies). ``checkpoint`` holds the physics
    only; ``restore`` from it renumbers the particles and rebuilds the lists at once, which
    reorders the force sums: the continuation then starts equal to round-off and drifts apart
    as round-off does in a granular flow (1.9 % of the peak shear stress within 0.1 mm of
    shear in the tests' 150-sphere box), where this one continues bit for bit."""
    getattr(sim, "sync_host", lambda: None)()       # (a run whose lists live on a device)
    out = {}
    for group in EXACT_ARRAYS:
        for name, a in getattr(sim, group)._asdict().items():
            if name != "rec":
                out[f"exact_{group}_{name}"] = np.array(a, copy=True)
    out["exact_table"] = sim.table.copy()
    out["exact_limits"] = sim.limits.copy()
    out["exact_scalars"] = json.dumps({k: getattr(sim, k) for k in EXACT_SCALARS}, default=float)
    out["exact_layout"] = json.dumps(solver_layout(sim))
    return out


def restore_scalars(sim, st: dict) -> None:
    """The Python-side scalars of ``exact_state`` (time base, dt, watchdog memory...) into ``sim``;
    the solver seconds add up, the compile seconds of this process are added to the stored ones."""
    compiled = sim.compile_seconds
    for k, v in json.loads(st["exact_scalars"]).items():
        setattr(sim, k, v)
    sim._recent_impacts = [tuple(x) for x in sim._recent_impacts]
    sim.compile_seconds += compiled
    sim.table[...] = st["exact_table"]
    sim.limits[...] = st["exact_limits"]


def restore_exact(sim, st: dict) -> bool:
    """Put an ``exact_state`` into ``sim``, built for the same scene and contact model with the
    same threads; returns False, changing nothing, when its layout differs (then only
    ``restore`` of the ``checkpoint`` applies)."""
    from .contact.columns import N_REC
    from .state import Pairs, WallPairs

    if json.loads(st["exact_layout"]) != solver_layout(sim):
        return False
    for group in ("P", "W", "K"):
        for name, a in getattr(sim, group)._asdict().items():
            if np.shape(st[f"exact_{group}_{name}"]) != a.shape:
                return False
    for group in ("P", "W", "K"):
        for name, a in getattr(sim, group)._asdict().items():
            a[...] = st[f"exact_{group}_{name}"]       # in place: P.force is a view of K.acc_force
    for group, kind in (("C", Pairs), ("WP", WallPairs)):
        fields = {name: np.ascontiguousarray(st[f"exact_{group}_{name}"], dtype=getattr(sim, group)._asdict()[name].dtype)
                  for name in kind._fields if name != "rec"}
        rows = fields["pair_j" if group == "C" else "wpair_i"].shape[0]
        setattr(sim, group, kind(**fields, rec=np.zeros((rows, N_REC))))
    if getattr(sim, "_cuda", None) is not None:
        sim._cuda.host_changed()                     # the device takes the host's lists
    restore_scalars(sim, st)
    sim._record_valid = False
    return True


def continue_from(sim, st: dict) -> bool:
    """Continue a run in ``sim`` from a ``checkpoint`` stored with its ``exact_state``: bit for bit
    when the layout matches (returns True), else through ``restore`` with the scalars and servo
    settings of the exact state (returns False: the same state, summed in another order)."""
    if restore_exact(sim, st):
        return True
    restore(sim, st)
    for name in ("relax", "max_speed"):
        getattr(sim.W, name)[...] = st[f"exact_W_{name}"]
    restore_scalars(sim, st)
    return False
