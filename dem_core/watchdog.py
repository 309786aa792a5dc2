"""Run health between samples: steps per contact and the time-step rule, energy creation,
spheres that leave the scene, and stop messages that name the real cause.

Everything here runs in Python at sample steps (``Simulation.advance``), on numbers the
compiled step loop already keeps; nothing adds work to the step loop but one running maximum
(the largest approach speed of any contact, ``D_APPROACH``).

* **Steps per contact.** A Hertz contact at approach speed v lasts t_c(v) = 2.94 delta_max / v
  = k v^(-1/5) (``materials.hertz_impact``); k is smallest for the smallest spheres of the
  softest pair, so ``contact_time_coefficient`` takes the minimum over every pair of particle
  materials (each at its smallest radius) and every particle-wall pair. At the start the speeds
  that can meet are bounded by max(2 v_max, v_max + v_wall); at each sample the largest
  approach speed any contact had since the previous one is measured. A contact resolved by
  fewer than ``min_steps_per_contact`` steps (default 30) gets a warning that names the speed
  and the Courant number that would resolve it; ``simulation.courant = "auto"`` sets
  dt = min(C_max T_R, t_c(v) / N_min) at the start and at every sample instead (v the bound
  above, at least the measured speed).
* **Energy creation.** W_b - dE_state - D is what the particles hold beyond what the walls and
  gravity gave them, model term X_t included (a Mindlin spring that returns more work than it
  took creates energy, and subtracting X_t would hide it). Above ``energy_warning`` (1 %) of
  the energy exchanged the run warns, naming the fastest particle and the contacts involved;
  above ``max_energy_growth`` (10 %) it stops. A closure residual that says the integrator
  lost more than ``energy_warning`` warns too.
* **Leaving the scene.** Every scene with walls is checked at each sample: a centre outside
  the box the walls close (axes with walls facing both ways) stops the run naming the
  particle. A contact driven across a wall's plane goes on with an overlap past the radius,
  which the watchdog stops (``contact.geometry``), and a particle that would move more than
  ``STEP_TRAVEL`` of the smallest radius in one step is stopped before it moves, so no sphere
  crosses a wall unseen. Before the run, centres outside that box and spheres that straddle a
  one-sided wall from behind are refused.
"""
from __future__ import annotations

import math

import numpy as np

from .errors import SimulationError
from .contact.columns import D_I, D_J, D_MAX_OVERLAP
from .materials import hertz_impact

MIN_STEPS_PER_CONTACT = 30.0
AUTO_MAX_COURANT = 0.5
STEP_TRAVEL = 0.5          # largest travel per step, in units of the smallest radius
ENERGY_WARNING = 0.01      # energy created, relative to the energy exchanged: warn
ENERGY_STOP = 0.1          # ... stop (``watchdog.max_energy_growth``)


# --------------------------------------------------------------------------- contact time
def contact_time_coefficient(sim) -> float:
    """k [s (m/s)^(1/5)] with the shortest Hertz contact of the scene t_c(v) = k v^(-1/5)."""
    from .contact.columns import P_E

    P = sim.P
    best = math.inf
    classes = []
    for a in np.unique(P.material):
        sel = P.material == a
        k = int(np.argmin(np.where(sel, P.radius, np.inf)))
        classes.append((int(a), float(P.radius[k]), float(P.mass[k])))
    for ia, (a, ra, ma) in enumerate(classes):
        for b, rb, mb in classes[ia:]:
            m_eff, r_eff = ma * mb / (ma + mb), ra * rb / (ra + rb)
            best = min(best, hertz_impact(m_eff, r_eff, float(sim.table[a, b, P_E]), 1.0).contact_time)
        for w in np.unique(sim.W.material):
            e_eff = float(sim.table[a, int(w), P_E])
            best = min(best, hertz_impact(ma, ra, e_eff, 1.0).contact_time)
    return best


def contact_time(sim, speed: float) -> float:
    """Shortest Hertz contact duration of the scene at approach speed ``speed`` [s]."""
    return sim.contact_time_coefficient * speed ** -0.2 if speed > 0.0 else math.inf


def speed_bound(sim) -> float:
    """Bound on the approach speed of a contact that could form now [m/s]: two spheres meeting
    head on at the largest speed, or the fastest sphere meeting the fastest wall."""
    v = np.sqrt(np.einsum("ij,ij->i", sim.P.velocity, sim.P.velocity))
    vmax = float(v.max()) if v.size else 0.0
    vwall = float(np.sqrt((sim.W.velocity ** 2).sum(axis=1)).max()) if sim.W.velocity.shape[0] else 0.0
    pairs = 2.0 * vmax if v.size > 1 else 0.0
    return max(pairs, vmax + vwall if sim.W.velocity.shape[0] else 0.0)


def auto_dt(sim, speed: float) -> float:
    return min(sim.max_courant * sim.rayleigh_time, contact_time(sim, speed) / sim.min_steps_per_contact)


def check_time_step(sim, initial: bool = False) -> None:
    """The time-step rule at a sample (or at the start): measure, warn, or adapt dt."""
    from .contact.columns import D_APPROACH

    diag = sim.K.diag
    measured = float(diag[:, D_APPROACH].max()) if diag.shape[0] else 0.0
    diag[:, D_APPROACH] = 0.0
    sim.max_approach_speed = measured
    sim.run_max_approach_speed = max(sim.run_max_approach_speed, measured)
    dt_used = sim.dt                    # the dt of the steps since the last sample
    sim.steps_per_contact = contact_time(sim, measured) / dt_used
    bound = speed_bound(sim)
    if sim.auto_courant:
        # a contact that began at speed v lasts t_c(v): until then dt stays short enough for it
        # (the spheres of a contact slow down, but its duration was set at the touch)
        now = sim.time
        if measured > 0.0:
            sim._recent_impacts.append((now, measured))
        sim._recent_impacts = [(t, v) for t, v in sim._recent_impacts if now - t <= 2.0 * contact_time(sim, v)]
        speed = max([bound] + [v for _t, v in sim._recent_impacts])
        dt = auto_dt(sim, speed)
        if abs(dt / sim.dt - 1.0) > 0.02:
            sim.set_time_step(dt=dt, auto=True)
        if initial or sim.steps_per_contact >= sim.min_steps_per_contact * (1.0 - 1e-9):
            return
        # the speeds rose faster between two samples than the rule could follow: say so
    speed = bound if initial else measured
    steps = contact_time(sim, speed) / dt_used
    if steps >= sim.min_steps_per_contact * (1.0 - 1e-9):
        return
    need = math.floor(sim.courant_of(contact_time(sim, speed) / sim.min_steps_per_contact) * 1e3) / 1e3
    when = (f"the initial speeds let contacts form at up to {speed:.3g} m/s" if initial else
            f"contacts formed at up to {speed:.3g} m/s (by step {sim.step}, t = {sim.time:.4g} s)")
    sim.warn("steps_per_contact",
             f"{when}: such a contact lasts {contact_time(sim, speed):.3g} s, only {steps:.1f} "
             f"steps of dt = {dt_used:.3g} s (C = {sim.courant_of(dt_used):.3g}); at least "
             f"{sim.min_steps_per_contact:g} are needed (30 keep a restitution of 0.2 within 1 %): set simulation.courant "
             f"<= {need:.3g} or simulation.courant = \"auto\"", worse_than=steps)


# --------------------------------------------------------------------------- energy
def check_energy(sim) -> None:
    """Energy the particles hold beyond what walls and gravity gave them: warn, or stop."""
    from .ledger import MODEL, energy_scale

    if not sim.spec.ledger:
        return
    e = sim.energies()
    residual, _rel = sim.closure(e)
    i = sim.initial
    # energy created by the model term (a spring that gave back more than it took) or by the
    # integrator: a positive X_t must not hide a negative R of the same size
    created = max(-(residual + sum(e[k] - i[k] for k in MODEL)), -residual)
    scale = energy_scale(e, i)
    ratio = created / scale
    if residual > sim.energy_warning * scale:
        sim.warn("closure", f"the ledger does not close: by step {sim.step} (t = {sim.time:.6g} s) the "
                 f"integrator lost {residual:.3e} J that no term books ({residual / scale:.3g} of the "
                 f"{scale:.3e} J exchanged); the time step {sim.dt:.3e} s (C = {sim.courant_in_rule:.3g}) is too "
                 "coarse for this scene: lower simulation.courant or set it to \"auto\"",
                 worse_than=-residual / scale)
    if ratio <= min(sim.energy_warning, sim.max_energy_growth):
        return
    text = (f"by step {sim.step} (t = {sim.time:.6g} s) the particles hold {created:.3e} J more than the "
            f"walls and gravity gave them ({ratio:.3g} of the {scale:.3e} J exchanged; model term "
            f"X_t {sum(e[k] - i[k] for k in MODEL):+.3e} J included): {energy_suspects(sim)}; "
            f"the time step {sim.dt:.3e} s (C = {sim.courant_in_rule:.3g}) is too coarse for this scene: "
            f"lower simulation.courant or set it to \"auto\"")
    if ratio > sim.max_energy_growth:
        raise SimulationError(f"energy runaway {text}", step=sim.step, particles=sim._suspect_ids)
    sim.warn("energy", f"energy created {text}", worse_than=-ratio)


def energy_suspects(sim) -> str:
    """The fastest particle and the contacts most likely to have created the energy."""
    P, K = sim.P, sim.K
    v2 = (P.velocity ** 2).sum(axis=1)
    k = int(np.nanargmax(np.where(np.isfinite(v2), v2, np.inf)))
    parts = [f"fastest particle {int(P.pid[k])} at {math.sqrt(v2[k]):.3g} m/s"]
    ids = [int(P.pid[k])]
    c = int(np.argmax(K.diag[:, D_MAX_OVERLAP])) if K.diag.shape[0] else 0
    i, j = int(K.diag[c, D_I]), int(K.diag[c, D_J])
    if i >= 0 and K.diag[c, D_MAX_OVERLAP] > 0:
        parts.append(f"largest overlap {K.diag[c, D_MAX_OVERLAP]:.3g} R between {_who(sim, i, j)}")
        ids.append(int(P.pid[i]))
    from .contact.columns import PP_SEPARATION

    share = K.dissipation[..., PP_SEPARATION].sum(axis=0)
    if sim.spec.particle_energy and share.size and share.min() < 0.0:
        worst = np.argsort(share)[:3]
        worst = [w for w in worst if share[w] < 0.0]
        parts.append("contacts that gave back more spring work than they took, at particles "
                     + ", ".join(f"{int(P.pid[w])} ({share[w]:.2e} J)" for w in worst))
        ids += [int(P.pid[w]) for w in worst]
    sim._suspect_ids = ids
    return "; ".join(parts)


def _who(sim, i, j) -> str:
    if j >= 0:
        return f"particles {int(sim.P.pid[i])} and {int(sim.P.pid[j])}"
    return f"particle {int(sim.P.pid[i])} and wall '{sim.walls[-1 - j].name}'"


# --------------------------------------------------------------------------- leaving the scene
def closed_box(sim, margin=None) -> tuple:
    """Lower and upper bounds of the box the walls close now, per axis (+-inf where open):
    axis k is closed when walls face +e_k and -e_k; ``margin`` (default 2 R_max + skin) past
    the outermost of them."""
    W = sim.W
    lo = np.full(3, -np.inf)
    hi = np.full(3, np.inf)
    if margin is None:
        margin = 2.0 * float(sim.P.radius.max()) + sim.skin
    for k in range(3):
        up = W.normal[:, k] > 0.999
        down = W.normal[:, k] < -0.999
        # walls facing in (+e_k below, -e_k above) close the axis; a plate of two walls back
        # to back, or walls facing out, close nothing
        if up.any() and down.any() and W.center[down, k].max() > W.center[up, k].min():
            lo[k] = W.center[up, k].min() - margin
            hi[k] = W.center[down, k].max() + margin
    return lo, hi


def _straddlers(sim):
    """(particle, wall, depth) of the first sphere that straddles a wall's face from behind
    (its centre behind the plane by less than its radius, over the face) with no wall facing it
    there (a plate of two walls back to back faces it from the other side), or None."""
    P, W = sim.P, sim.W
    for w in range(W.center.shape[0]):
        r = P.position - W.center[w]
        h = r @ W.normal[w]
        over = (np.abs(r @ W.axis1[w]) <= W.half[w, 0]) & (np.abs(r @ W.axis2[w]) <= W.half[w, 1])
        for i in np.flatnonzero(over & (h < 0.0) & (h > -P.radius)):
            faced = False
            for v in range(W.center.shape[0]):
                rv = P.position[i] - W.center[v]
                if (v != w and W.normal[v] @ W.normal[w] < -0.999 and abs(rv @ W.normal[v] + h[i]) < 1e-12 * (1 + abs(h[i]))
                        and abs(rv @ W.axis1[v]) <= W.half[v, 0] and abs(rv @ W.axis2[v]) <= W.half[v, 1]):
                    faced = True
            if not faced:
                return int(i), w, float(-h[i])
    return None


def check_inside(sim, during_run: bool = True) -> None:
    """Stop a particle that left the box the walls close (or the scene's own domain); before
    the run, also refuse centres outside that box and spheres that straddle a one-sided wall
    from behind (the wall would let them through)."""
    from .errors import SceneError

    P = sim.P
    err = SimulationError if during_run else SceneError
    when = f" at step {sim.step} (t = {sim.time:.6g} s)" if during_run else ""
    if not during_run:
        hit = _straddlers(sim)
        if hit is not None:
            i, w, depth = hit
            raise SceneError(f"particle {int(P.pid[i])} at {P.position[i].tolist()} lies {depth:.3g} m behind "
                             f"wall '{sim.walls[w].name}' and straddles it: walls are one-sided, it would pass "
                             "through; place it in front of the wall (or wholly behind it)")
    boxes = [("the box its walls close", *closed_box(sim, None if during_run else 0.0))]
    if sim.domain is not None:
        boxes.append(("the domain", *sim.domain))
    for label, lo, hi in boxes:
        out = np.any((P.position < lo) | (P.position > hi), axis=1)
        if np.any(out):
            idx = np.flatnonzero(out)
            ids = [int(P.pid[i]) for i in idx[:10]]
            bounds = f"{np.round(lo, 9).tolist()} .. {np.round(hi, 9).tolist()}"
            msg = (f"{idx.size} particle(s) {'left' if during_run else 'lie outside'} {label} ({bounds}){when}: "
                   f"particle ids {ids}; first at {P.position[idx[0]].tolist()}")
            raise err(msg, step=sim.step, particles=ids) if during_run else err(msg)


def check_initial_speed(sim) -> None:
    """A particle that would move more than ``STEP_TRAVEL`` smallest radii in the first step is
    refused before it moves (the watchdog checks every later step)."""
    from .errors import SceneError

    v = np.sqrt((sim.P.velocity ** 2).sum(axis=1))
    if v.size and not float(v.max()) <= step_speed_limit(sim):
        k = int(np.nanargmax(np.where(np.isfinite(v), v, np.inf)))
        rmin = float(sim.P.radius.min())
        raise SceneError(f"particles.velocity of particle {int(sim.P.pid[k])} = {v[k]:.3g} m/s: "
                         f"{v[k] * sim.dt / rmin:.3g} of the smallest radius per step of {sim.dt:.3g} s (at "
                         f"most {STEP_TRAVEL:g}): it could cross a wall or a neighbour unseen; set "
                         f"simulation.courant <= {sim.courant_of(STEP_TRAVEL * rmin / v[k]):.3g} or \"auto\"")


def step_speed_limit(sim) -> float:
    """The speed [m/s] at which a particle would move ``STEP_TRAVEL`` smallest radii in a step."""
    return STEP_TRAVEL * float(sim.P.radius.min()) / sim.dt


# --------------------------------------------------------------------------- stop messages
def diagnose_overlap(sim, i: int, j: int, ratio: float) -> str:
    """Why the overlap of the pair (i, j) (j = -1 - w for wall w) ran away: the Hertz overlap
    of an impact at the pair's speed, the steps per contact at that speed, or a load."""
    from .contact.geometry import wall_overlap
    from .contact.columns import D_APPROACH, P_E

    P, W = sim.P, sim.W
    ri = float(P.radius[i])
    if j >= 0:
        d = P.position[i] - P.position[j]
        n = d / np.linalg.norm(d)
        vn = float((P.velocity[i] - P.velocity[j]) @ n)
        rj = float(P.radius[j])
        r_eff = ri * rj / (ri + rj)
        m_eff = float(P.mass[i] * P.mass[j] / (P.mass[i] + P.mass[j]))
        e_eff = float(sim.table[P.material[i], P.material[j], P_E])
        overlap = ri + rj - float(np.linalg.norm(d))
        r_small = min(ri, rj)
        behind = ""
    else:
        w = -1 - j
        overlap, nx, ny, nz, h = wall_overlap(*P.position[i], W.center[w], W.axis1[w], W.axis2[w],
                                              W.normal[w], W.half[w, 0], W.half[w, 1], ri)
        vn = float((P.velocity[i] - W.velocity[w]) @ np.array([nx, ny, nz]))
        r_eff, m_eff, r_small = ri, float(P.mass[i]), ri
        e_eff = float(sim.table[P.material[i], W.material[w], P_E])
        behind = (f"its centre is {-h:.3g} m behind the wall's plane, being driven through the "
                  "wall;" if h < 0 else "")
    # the speed the pair met at: at most the fastest approach of any contact since the last
    # sample (the running maximum of D_APPROACH), at least the pair's own approach now
    speed = max(-vn, float(sim.K.diag[:, D_APPROACH].max()))
    limit = sim.limits[0]
    where = behind + " " if behind else ""
    if not speed > 0.0:
        return f" {where}no contact is approaching: a sustained load drives it"
    imp = hertz_impact(m_eff, r_eff, e_eff, speed)
    ratio_hertz = imp.max_overlap / r_small
    steps = imp.contact_time / sim.dt
    if ratio_hertz > limit:
        more = ("" if limit >= 1.0 else ", or raise watchdog.max_overlap_ratio (at most 1)")
        return (f" {where}a genuine Hertz overlap: at {speed:.3g} m/s (the fastest approach since the last sample) "
                f"this contact (E* = {e_eff:.3g} Pa) overlaps {ratio_hertz:.3g} of the radius, beyond "
                f"the limit {limit:.3g}, whatever the time step: use a stiffer material or a lower "
                f"speed{more}")
    if steps < sim.min_steps_per_contact:
        need = sim.courant_of(imp.contact_time / sim.min_steps_per_contact)
        return (f" {where}the time step is too coarse for this impact: at {speed:.3g} m/s (the fastest "
                f"approach since the last sample) the contact lasts {steps:.1f} steps of {sim.dt:.3g} s and Hertz "
                f"allows only {ratio_hertz:.3g} R; set simulation.courant <= {need:.3g} or \"auto\"")
    return (f" {where}not an impact (the fastest approach since the last sample, {speed:.3g} m/s, gives a Hertz "
            f"overlap of {ratio_hertz:.3g} R in {steps:.0f} steps): a sustained load drives it, for "
            "example a sphere pinched between walls, a wall pressing faster than the sample can "
            f"respond, or a step too long for the stiffness of a dense packing under load (C = "
            f"{sim.courant_in_rule:.3g}: try a smaller simulation.courant)")


def raise_stop(sim, status) -> None:
    """Raise the ``SimulationError`` of a watchdog stop of the step loop (``K.out`` holds the
    status, the step, the particle, its partner and the value), naming step and particles."""
    from .stepper import STATUS_OVERLAP

    out = sim.K.out
    step = sim.step
    i = int(out[2])
    j = int(out[3])
    value = float(out[4])
    pid_i = int(sim.P.pid[i]) if i >= 0 else -1
    if status == STATUS_OVERLAP:
        if j >= 0:
            partner = f"particle {int(sim.P.pid[j])}"
            ids = [pid_i, int(sim.P.pid[j])]
        else:
            partner = f"wall '{sim.walls[-1 - j].name}'"
            ids = [pid_i]
        raise SimulationError(
            f"overlap runaway at step {step} (t = {sim.time:.6g} s): particle {pid_i} and "
            f"{partner} overlap by {value:.3g} of the smaller radius (limit "
            f"{sim.limits[0]:.3g});{diagnose_overlap(sim, i, j, value)}",
            step=step, particles=ids)
    if value <= sim.max_speed:
        raise SimulationError(
            f"velocity runaway at step {step} (t = {sim.time:.6g} s): particle {pid_i} moves at "
            f"{value:.3g} m/s, {value * sim.dt / float(sim.P.radius.min()):.3g} of the smallest "
            f"radius per step (at most {STEP_TRAVEL:g}): in one step it could cross a wall or a "
            f"neighbour unseen, and a contact at this speed lasts "
            f"{contact_time(sim, value) / sim.dt:.1f} steps; set simulation.courant <= "
            f"{sim.courant_of(STEP_TRAVEL * float(sim.P.radius.min()) / value):.3g} "
            "or \"auto\"", step=step, particles=[pid_i])
    raise SimulationError(
        f"velocity runaway at step {step} (t = {sim.time:.6g} s): particle {pid_i} moves at "
        f"{value:.3g} m/s (limit watchdog.max_speed = {sim.max_speed:.3g} m/s)", step=step,
        particles=[pid_i])
