"""A plain reference of the contact pass: one contact at a time, NumPy vectors and Python
floats, no Numba, written from docs/model.md (sections 1-5 and 7) and sharing no code with
the kernels.

Where the kernel takes a closed form or a Taylor series (the step means of the dashpot's
delta^(1/4) and of the Mindlin stiffness's sqrt(R* delta)), this reference integrates the
definition numerically (``scipy.integrate.quad``); where the kernel reads the pair table, it
computes E* and G* from the materials and takes mu, mu_r, Dn and Dt from the interactions.

``reference_pass(state, dt)`` returns what one pass gives: the force, torque and
rolling-friction strength of every sphere, the loads on every wall, each contact's new
history, and the ledger increments of the step (all contacts, and per wall).

The state (a plain dict, ``snapshot`` builds one from a ``Simulation``):
    position, velocity, velocity_pred, spin, spin_pred (N, 3): the positions and the mid-step
        and predicted velocities and spins the pass reads [m, m/s, rad/s]
    radius (N,), density (N,), material (N,) names
    materials {name: (young_modulus, poisson_ratio)}
    pair {(name_a, name_b): (mu, mu_r, Dn, Dt)} for both orders
    walls [dict(center, axis1, axis2, normal, half (2), velocity, material)]
    law (between spheres), wall_law: "mindlin" | "coulomb" | "coulomb_paper"
    limit: "total" (the dashpot inside the Coulomb cap) or "spring" (outside)
    history {key: dict(spring (3), energy, normal (3), fdn, fd (3), share)} of the contacts
        that touched at the previous step, keyed ("pp", i, j) with i the sphere the normal
        points to, or ("pw", i, w)
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad

from tolerances import QUADRATURE

EMPTY = {"spring": np.zeros(3), "energy": 0.0, "normal": np.zeros(3), "fdn": 0.0,
         "fd": np.zeros(3), "share": 0.0}


def effective_moduli(mat_a, mat_b):
    """E* and G* of two materials (E, nu) [Pa] (docs/model.md section 2)."""
    (ea, na), (eb, nb) = mat_a, mat_b
    ga, gb = ea / (2 * (1 + na)), eb / (2 * (1 + nb))
    e_star = 1.0 / ((1 - na ** 2) / ea + (1 - nb ** 2) / eb)
    g_star = 1.0 / ((2 - na) / ga + (2 - nb) / gb)
    return e_star, g_star


def mean_quarter_power(overlap, half_travel, first):
    """The mean of max(delta, 0)^(1/4) over the interval a force of this step acts for (delta
    from overlap - half_travel to overlap + half_travel; on the contact's first step from the
    touch on), over overlap^(1/4)."""
    if not half_travel > 0:
        return 1.0
    lo = 0.0 if first else max(overlap - half_travel, 0.0)
    hi = overlap + half_travel
    integral = quad(lambda x: x ** 0.25, lo, hi, epsabs=0, epsrel=QUADRATURE)[0]
    return integral / (2 * half_travel) / overlap ** 0.25


def mean_sqrt_r_overlap(r_eff, start, end):
    """The mean of sqrt(R* max(delta, 0)) over a step with delta linear from start to end [m]."""
    if end == start:
        return math.sqrt(r_eff * max(start, 0.0))
    a, b = min(start, end), max(start, end)
    f = lambda x: math.sqrt(r_eff * max(x, 0.0))                                # noqa: E731
    integral = quad(f, max(a, 0.0), b, epsabs=0, epsrel=QUADRATURE)[0] if b > 0 else 0.0
    return integral / (b - a)


def _unit(v):
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else np.zeros(3)


def contact_forces(n, overlap, r_eff, m_eff, e_star, g_star, pair, ds, v_pred, hist, law, limit):
    """One touching contact: the forces on i (normal along n, tangential) and their parts.

    n : unit normal (j to i); ds : displacement of i's contact point relative to j over the
    step; v_pred : predicted relative velocity of the contact point; hist : the contact's
    history (EMPTY at first touch). Returns a dict.
    """
    mu, _mu_r, dn, dt_factor = pair
    sqrt_ro = math.sqrt(r_eff * overlap)
    fn_el = 4.0 / 3.0 * e_star * sqrt_ro * overlap
    ds_n = float(ds @ n)
    first = overlap + ds_n < 0.0                  # not touching at the previous step's overlap
    g = mean_quarter_power(overlap, 0.5 * abs(ds_n), first) if dn > 0 or dt_factor > 0 else 1.0
    base = math.sqrt(6.0 * m_eff * e_star * sqrt_ro)
    v_n = float(v_pred @ n)
    fn = max(fn_el - g * dn * base * v_n, 0.0)
    v_t = v_pred - v_n * n
    cap = mu * fn_el
    dashpot = dt_factor > 0 and not (law == "coulomb_paper" and limit == "total")
    ct = g * dt_factor * base if dashpot else 0.0
    out = {"fn": fn, "fdn": fn - fn_el, "fn_el": fn_el, "spring": np.zeros(3), "fd": np.zeros(3),
           "slip_work": 0.0, "sliding": False, "share": 0.0}
    speed = float(np.linalg.norm(v_t))
    if law == "mindlin":
        old = hist["spring"]
        size = float(np.linalg.norm(old))
        turned = old - (old @ n) * n
        spring = turned * (size / np.linalg.norm(turned)) if size > 0 and np.linalg.norm(turned) > 0 else np.zeros(3)
        kt = 8.0 * g_star * mean_sqrt_r_overlap(r_eff, overlap + ds_n, overlap)
        trial = spring - kt * (ds - ds_n * n)
        trial_size = float(np.linalg.norm(trial))
        if trial_size > cap:
            out["sliding"] = True
            out["slip_work"] = 0.5 * (size + cap) * (trial_size - cap) / kt if kt > 0 else 0.0
            trial = trial * (cap / trial_size)
        out["spring"] = trial
        if dashpot:
            fd = -ct * v_t
            if limit == "total" and np.linalg.norm(trial + fd) > cap:
                fd = (trial + fd) * (cap / np.linalg.norm(trial + fd)) - trial
                out["sliding"] = True
            out["fd"] = fd
    elif law == "coulomb":
        if speed > 0:
            out["sliding"] = ct * speed > cap
            out["fd"] = -min(ct * speed, cap) * v_t / speed
            out["share"] = 1.0 if out["sliding"] else 0.0
    elif law == "coulomb_paper":
        if speed > 0:
            out["sliding"] = True
            out["share"] = 1.0
            out["fd"] = -cap * v_t / speed
            if dashpot:
                out["share"] = cap / (cap + ct * speed) if cap + ct * speed > 0 else 1.0
                out["fd"] = out["fd"] - ct * v_t
    else:
        raise ValueError(law)
    out["ft"] = out["spring"] + out["fd"]
    return out


def work_increments(hist, ds_old, new, n, ds, law):
    """The step's work of a contact by the trapezoid rule (docs/model.md section 7): normal
    damping, tangential damping, friction, and the change of the stored spring work. ``new``
    is None for a contact that has just ended (its new forces are zero)."""
    fdn, fd, spring, share = (0.0, np.zeros(3), np.zeros(3), 0.0) if new is None else (
        new["fdn"], new["fd"], new["spring"], new["share"])
    d_nd = -0.5 * (hist["fdn"] * (hist["normal"] @ ds_old) + fdn * (n @ ds))
    old_t = -0.5 * (hist["fd"] @ ds_old)
    new_t = -0.5 * (fd @ ds)
    d_td = d_fr = d_se = 0.0
    if law == "coulomb":
        d_fr = (old_t if hist["share"] > 0 else 0.0) + (new_t if share > 0 else 0.0)
        d_td = (old_t + new_t) - d_fr
    elif law == "coulomb_paper":
        d_fr = hist["share"] * old_t + share * new_t
        d_td = (1 - hist["share"]) * old_t + (1 - share) * new_t
    else:
        d_td = old_t + new_t
        slip = 0.0 if new is None else new["slip_work"]
        spring_work = -0.5 * (hist["spring"] @ ds_old + spring @ ds)
        d_fr = slip
        d_se = spring_work - slip
    return d_nd, d_td, d_fr, d_se


def wall_geometry(x, radius, wall):
    """(overlap, unit normal from the wall to the centre, height h of the centre above the
    plane) of a sphere and a finite one-sided rectangle; overlap -inf behind the plane beside
    the face (docs/model.md section 1)."""
    r = x - wall["center"]
    h = float(r @ wall["normal"])
    s1, s2 = float(r @ wall["axis1"]), float(r @ wall["axis2"])
    (h1, h2) = wall["half"]
    if abs(s1) <= h1 and abs(s2) <= h2:
        return radius - h, wall["normal"].copy(), h
    if h <= 0:
        return -math.inf, wall["normal"].copy(), h
    nearest = wall["center"] + np.clip(s1, -h1, h1) * wall["axis1"] + np.clip(s2, -h2, h2) * wall["axis2"]
    d = x - nearest
    return radius - float(np.linalg.norm(d)), _unit(d), h


def reference_pass(state, dt):
    """One contact pass of ``state`` with time step dt (see the module text)."""
    x = state["position"]
    n_sph = x.shape[0]
    radius, mats = state["radius"], state["material"]
    mass = 4.0 / 3.0 * math.pi * radius ** 3 * state["density"]
    force = np.zeros((n_sph, 3))
    torque = np.zeros((n_sph, 3))
    roll = np.zeros(n_sph)
    walls = state["walls"]
    wall_load = [{"fn": np.zeros(3), "ft": np.zeros(3), "count": 0, "elastic": 0.0,
                  "ledger": np.zeros(4)} for _ in walls]
    ledger = np.zeros(4)                 # normal damping, tangential damping, friction, released
    history = {}
    contacts = {"touching": 0, "first": 0, "ended": 0, "sliding": 0, "rim": 0, "clamped": 0}

    def visit(key, n, overlap, r_eff, m_eff, mat_b, dv, arm, dv_pred, arm_pred, law, touching):
        """Book one contact (touching or just ended); returns its forces or None."""
        i = key[1]
        hist = state["history"].get(key, EMPTY)
        ds = (dv - np.cross(arm, n)) * dt
        ds_old = (dv - np.cross(arm, hist["normal"])) * dt
        pair = state["pair"][(mats[i], mat_b)]
        if not touching:
            d_nd, d_td, d_fr, d_se = work_increments(hist, ds_old, None, n, ds, law)
            book(key, np.array([d_nd, d_td, d_fr, hist["energy"] + d_se]))
            contacts["ended"] += 1
            return None
        e_star, g_star = effective_moduli(state["materials"][mats[i]], state["materials"][mat_b])
        out = contact_forces(n, overlap, r_eff, m_eff, e_star, g_star, pair, ds,
                             dv_pred - np.cross(arm_pred, n), hist, law, state["limit"])
        d_nd, d_td, d_fr, d_se = work_increments(hist, ds_old, out, n, ds, law)
        book(key, np.array([d_nd, d_td, d_fr, 0.0]))
        history[key] = {"spring": out["spring"], "energy": hist["energy"] + d_se, "normal": n,
                        "fdn": out["fdn"], "fd": out["fd"], "share": out["share"]}
        contacts["touching"] += 1
        contacts["first"] += overlap + float(ds @ n) < 0
        contacts["sliding"] += out["sliding"]
        contacts["clamped"] += out["fn"] == 0.0
        out["roll"] = pair[1] * out["fn_el"]
        return out

    def book(key, increments):
        ledger[:] += increments
        if key[0] == "pw":
            wall_load[key[2]]["ledger"] += increments

    w_ = state["spin"]
    wp_ = state["spin_pred"]
    v_, vp_ = state["velocity"], state["velocity_pred"]
    for lo in range(n_sph):
        for hi in range(lo + 1, n_sph):
            # a contact with history keeps the orientation it was booked with
            i, j = (hi, lo) if ("pp", hi, lo) in state["history"] else (lo, hi)
            key = ("pp", i, j)
            d = x[i] - x[j]
            dist = float(np.linalg.norm(d))
            overlap = radius[i] + radius[j] - dist
            if overlap <= 0 and key not in state["history"]:
                continue
            n = d / dist
            out = visit(key, n, overlap, radius[i] * radius[j] / (radius[i] + radius[j]),
                        mass[i] * mass[j] / (mass[i] + mass[j]), mats[j], v_[i] - v_[j],
                        radius[i] * w_[i] + radius[j] * w_[j], vp_[i] - vp_[j],
                        radius[i] * wp_[i] + radius[j] * wp_[j], state["law"], overlap > 0)
            if out is None:
                continue
            f = out["fn"] * n + out["ft"]
            force[i] += f
            force[j] -= f
            torque[i] += np.cross(-radius[i] * n, out["ft"])
            torque[j] += np.cross(radius[j] * n, -out["ft"])
            roll[i] += out["roll"]
            roll[j] += out["roll"]
    for i in range(n_sph):
        for w, wall in enumerate(walls):
            key = ("pw", i, w)
            overlap, n, h = wall_geometry(x[i], radius[i], wall)
            was = key in state["history"]
            touching = overlap > 0 and (h > 0 or was)
            if not touching and not was:
                continue
            out = visit(key, n, overlap, radius[i], mass[i], wall["material"],
                        v_[i] - wall["velocity"], radius[i] * w_[i], vp_[i] - wall["velocity"],
                        radius[i] * wp_[i], state["wall_law"], touching)
            if out is None:
                continue
            contacts["rim"] += not np.allclose(n, wall["normal"])
            force[i] += out["fn"] * n + out["ft"]
            torque[i] += np.cross(-radius[i] * n, out["ft"])
            roll[i] += out["roll"]
            load = wall_load[w]
            load["fn"] += out["fn"] * n
            load["ft"] += out["ft"]
            load["count"] += 1
            load["elastic"] += out["fn_el"] * float(n @ wall["normal"])
    return {"force": force, "torque": torque, "roll": roll, "walls": wall_load,
            "history": history, "ledger": ledger, "contacts": contacts}
