"""An independent reference for one oblique sphere-wall impact, ledger terms included, and
the convergence of the solver's rebound and ledger terms towards it (``grainlab verify``).

``oblique_reference`` integrates the contact law of ``docs/model.md`` in continuous time with
``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-11), written without the solver's kernels: a
sphere against a rigid plane, planar motion, state

    y = (delta, w = d delta/dt, v_x, omega_y, F, D_n, D_t, D_f, E_t)

with F the tangential spring force on the sphere (along x) and the last four the cumulative
normal-damping, tangential-damping and slip dissipation and the spring's stored work:

    m dw/dt  = -F_n,  F_n = max(0, Kn delta^1.5 + Cn w),  Cn = Dn sqrt(6 m E* sqrt(R delta))
    m dv_x/dt = T,    I d omega_y/dt = -R T,   v_t = v_x - R omega_y (contact-point slip)
    T = F + F_d,      F_d = -Ct v_t, limited so that |T| <= mu F_el when the dashpot acts
                      inside the Coulomb limit (the default), Ct = Dt sqrt(6 m E* sqrt(R delta))
    stick (|F| < mu F_el):  dF/dt = -Kt v_t,  Kt = 8 G* sqrt(R delta)
    slip (F = s mu F_el):   dF/dt = s mu 1.5 Kn delta^0.5 w

    dD_n/dt = (F_n - F_el) w,   dD_t/dt = -(T - F) v_t,
    dE_t/dt = F dF/dt / Kt   (the spring's elastic displacement rate is -dF/dt / Kt),
    dD_f/dt = -F v_t - dE_t/dt   (zero in stick, |F| |slip rate| in slip).

A slipping contact sticks again when the spring would move inside the cap
(s (-Kt v_t) < d(cap)/dt); a sticking one slips when |F| reaches the cap. Each switch, the
clamp of the normal force (after which F_n = 0 until separation) and separation are located by
events and the integration restarts there. At first touch delta = F = cap = 0; the contact
starts slipping iff 4 G* |v_t| > mu E* w (the limit ratio of |F| to the cap as t -> 0). The
spring's stored work at separation is the ledger's ``tangential_spring_residue``. Energy is
conserved exactly by these equations (kinetic + Hertz + E_t + the dissipations), which
``oblique_reference`` checks on its own result.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dem_core.contact.damping import damping_from_restitution
from dem_core.ledger import CONTACT_LEDGER, D_F, D_N, D_T, X_T
from dem_core.materials import effective_modulus, effective_shear_modulus, hertz_impact, hertz_stiffness, sphere_mass
from dem_core.scenes import impacts as scenes

# the quantities compared: rebound (ratios) and ledger terms (over the impact energy)
REBOUND = ("normal_restitution", "tangential_restitution", "spin")
LEDGER = CONTACT_LEDGER      # normal damping, tangential damping, sliding friction, spring residue
ORDER_MIN = 1.9
ORDER_COURANTS = (0.1, 0.05, 0.025, 0.0125, 0.00625)


def oblique_reference(angle, material="al_oxide", radius=0.0025, speed=3.9, mu=0.092, e=0.98,
                      tangential_damping=0.0, dashpot_in_cap=True, rtol=1e-11) -> dict:
    """The impact at ``angle`` degrees from the wall normal; see the module docstring.

    Returns the rebound (``tangential_restitution`` v_x'/v_x, ``spin`` R omega_y' [m/s],
    ``normal_restitution`` -w'/w), the ledger terms at separation [J] (the four of ``LEDGER``),
    the impact energy [J], the contact time [s], the stick/slip switches and the oracle's own
    energy-closure error [J].
    """
    from scipy.integrate import solve_ivp

    mat = scenes.material(material)
    wall = scenes.RIGID_WALL
    es = effective_modulus(mat, wall)
    gs = effective_shear_modulus(mat, wall)
    m = sphere_mass(radius, mat.density)
    inertia = 0.4 * m * radius ** 2
    kn = hertz_stiffness(es, radius)
    dn = damping_from_restitution(e) if e < 1.0 else 0.0
    dt_factor = float(tangential_damping)
    th = math.radians(angle)
    w0 = speed * math.cos(th)
    vt0 = speed * math.sin(th)
    energy0 = 0.5 * m * speed ** 2
    ref = hertz_impact(m, radius, es, w0)
    scale = np.array([ref.max_overlap, w0, speed, speed / radius, max(mu, 1e-3) * ref.max_force]
                     + [energy0] * 4)
    atol = 1e-13 * scale

    def normal(y):
        d = y[0] if y[0] > 0.0 else 0.0
        fel = kn * d ** 1.5
        visc = math.sqrt(6.0 * m * es * math.sqrt(radius * d))
        return d, fel, visc

    def tangential(y, d, fel, visc, mode):
        """(dF/dt, applied total T) for the spring F = y[4]."""
        vt = y[2] - radius * y[3]
        if mu == 0.0:
            return 0.0, 0.0, vt
        if mode == 0:
            dfs = -8.0 * gs * math.sqrt(radius * d) * vt
        else:
            dfs = mode * mu * 1.5 * kn * math.sqrt(d) * y[1]
        total = y[4] - dt_factor * visc * vt
        cap = mu * fel
        if dashpot_in_cap and abs(total) > cap:
            total = math.copysign(cap, total)
        return dfs, total, vt

    def rhs(_t, y, normal_on, mode):
        d, fel, visc = normal(y)
        w = y[1]
        fn = max(fel + dn * visc * w, 0.0) if normal_on else 0.0
        dfs, total, vt = tangential(y, d, fel, visc, mode)
        ksp = 8.0 * gs * math.sqrt(radius * d)
        de_t = y[4] * dfs / ksp if ksp > 0.0 else 0.0
        return [w, -fn / m, total / m, -radius * total / inertia, dfs,
                (fn - fel) * w, -(total - y[4]) * vt, -y[4] * vt - de_t, de_t]

    def separated(_t, y, *_a):
        return y[0]

    def clamped(_t, y, *_a):
        _d, fel, visc = normal(y)
        return fel + dn * visc * y[1]

    def reaches_cap(_t, y, *_a):
        return mu * normal(y)[1] - abs(y[4])

    def make_sticks(mode):
        def sticks(_t, y, *_a):
            d, _fel, _v = normal(y)
            vt = y[2] - radius * y[3]
            return mode * (-8.0 * gs * math.sqrt(radius * d) * vt) - mu * 1.5 * kn * math.sqrt(d) * y[1]
        sticks.terminal = True
        sticks.direction = -1
        return sticks

    for ev in (separated, clamped, reaches_cap):
        ev.terminal = True
        ev.direction = -1
    slipping_at_touch = mu > 0 and 4.0 * gs * vt0 > mu * es * w0
    mode = -1 if slipping_at_touch else 0          # F = -cap: friction opposes +x slip
    normal_on = True
    y = np.array([0.0, w0, vt0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])
    t = 0.0
    switches = []
    for _ in range(1000):
        events = [separated]
        if normal_on:
            events.append(clamped)
        if mu > 0:
            events.append(reaches_cap if mode == 0 else make_sticks(mode))
        sol = solve_ivp(rhs, (t, t + 10.0 * ref.contact_time), y, args=(normal_on, mode),
                        method="DOP853", rtol=rtol, atol=atol, events=events,
                        max_step=ref.contact_time / 50.0)
        fired = [(sol.t_events[k][0], k) for k in range(len(events)) if len(sol.t_events[k])]
        if not fired:
            raise RuntimeError(f"oblique reference at {angle} deg: no event ({sol.message})")
        t, k = min(fired)
        y = np.array(sol.y_events[k][0], dtype=float)
        ev = events[k]
        switches.append((ev.__name__, t))
        if ev is separated:
            break
        if ev is clamped:
            normal_on = False
        elif ev is reaches_cap:
            mode = 1 if y[4] > 0 else -1
            y[4] = mode * mu * normal(y)[1]
        else:
            mode = 0
    else:
        raise RuntimeError("oblique reference: too many stick/slip switches")
    kinetic = 0.5 * m * (y[1] ** 2 + y[2] ** 2) + 0.5 * inertia * y[3] ** 2
    closure = energy0 - kinetic - y[5] - y[6] - y[7] - y[8]
    return {"tangential_restitution": y[2] / vt0 if vt0 else 1.0, "spin": radius * y[3],
            "normal_restitution": -y[1] / w0, "contact_time": t, "switches": switches,
            "slipping_at_touch": slipping_at_touch, "impact_energy": energy0,
            D_N: y[5], D_T: y[6], D_F: y[7], X_T: y[8],
            "closure_error": closure}


@dataclass(frozen=True)
class ImpactCase:
    """One oblique impact of the convergence study (Al-oxide sphere, R = 2.5 mm, 3.9 m/s)."""

    name: str
    angle: float
    mu: float
    e: float
    tangential_damping: float = 0.0


CASES = (
    ImpactCase("gross slip", 60.0, 0.092, 0.5),
    ImpactCase("stick", 10.0, 0.5, 0.5),
    ImpactCase("stick-slip", 8.0, 0.092, 0.5),
    ImpactCase("stick-slip, dashpot in the cap", 8.0, 0.092, 0.5, tangential_damping=0.3),
)


def solver_impact(case: ImpactCase, courant: float, phase: float = 0.5, material="al_oxide",
                  radius=0.0025, speed=3.9) -> dict:
    """The solver's rebound and ledger terms for ``case`` at Courant number ``courant``; the
    sphere first touches the wall ``2 + phase`` steps after t = 0."""
    mat = scenes.material(material)
    it = scenes.wall_interaction(mat, friction=case.mu, restitution=case.e,
                                 tangential_damping=case.tangential_damping)
    sim = scenes.sphere_wall_impact(mat, radius, speed, angle_deg=case.angle, courant=courant,
                                    interactions=[it], tangential="mindlin", gap_steps=2.0 + phase)
    touched = False
    while sim.step < 10_000_000:
        sim.advance(16)
        e = sim.energies()
        touched = touched or e["wall_contacts"] > 0
        if touched and not e["wall_contacts"] and sim.state_by_id()["velocity"][0, 2] > 0.0:
            break
    s = sim.state_by_id()
    th = math.radians(case.angle)
    out = {"normal_restitution": float(s["velocity"][0, 2]) / (speed * math.cos(th)),
           "tangential_restitution": float(s["velocity"][0, 0]) / (speed * math.sin(th)),
           "spin": radius * float(s["spin"][0, 1]), "dt": sim.dt}
    out.update({k: e[k] for k in LEDGER})
    return out


PHASES = tuple(0.05 + 0.1 * k for k in range(10))


def convergence(cases=CASES, courants=ORDER_COURANTS, phases=PHASES) -> list:
    """Error against ``oblique_reference`` and observed order of every compared quantity.

    Rebound quantities: relative error. Ledger terms: error over the impact energy (the spring
    residue of gross sliding is nearly zero and has no relative error). A contact's error
    depends on where in a step its touch and its stick/slip switches fall, so each error is the
    RMS over impacts whose first touch falls at the fractions ``phases`` of a step. The order is
    the least-squares slope of log(error) against log(C) over ``courants``, with the pairwise
    orders beside it. A term that is zero in the reference and in every run (a tangential
    dashpot the case does not have) gets no order. Returns one dict per (case, quantity).
    """
    rows = []
    for case in cases:
        ref = oblique_reference(case.angle, mu=case.mu, e=case.e,
                                tangential_damping=case.tangential_damping)
        runs = [[solver_impact(case, C, ph) for ph in phases] for C in courants]
        e0 = ref["impact_energy"]
        steps = [ref["contact_time"] / r[0]["dt"] for r in runs]
        for q in REBOUND + LEDGER:
            if q in LEDGER:
                err = [[(x[q] - ref[q]) / e0 for x in r] for r in runs]
            else:
                err = [[x[q] / ref[q] - 1.0 for x in r] for r in runs]
            errs = [float(np.sqrt(np.mean(np.square(e)))) for e in err]
            row = {"case": case.name, "quantity": q, "reference": ref[q], "errors": errs,
                   "phase_errors": err, "courants": tuple(courants), "steps_in_contact": tuple(steps)}
            if max(errs) < 1e-10:
                row["order"] = math.nan
                row["note"] = "zero in this case"
            else:
                x = np.log(np.asarray(courants))
                row["order"] = float(np.polyfit(x, np.log(errs), 1)[0])
                row["pairwise"] = [math.log(errs[k] / errs[k + 1]) / math.log(courants[k] / courants[k + 1])
                                   for k in range(len(errs) - 1)]
            rows.append(row)
    return rows


def print_convergence(rows, out) -> None:
    """The convergence table of ``convergence`` as plain text."""
    cs = rows[0]["courants"]
    head = f"{'case':<32} {'quantity':<30} " + " ".join(f"{'C=' + format(c, 'g'):>10}" for c in cs) + "  order"
    print(head, file=out)
    print("-" * len(head), file=out)
    for r in rows:
        order = f"{r['order']:.2f}" if np.isfinite(r["order"]) else "- (" + r["note"] + ")"
        print(f"{r['case']:<32} {r['quantity']:<30} " + " ".join(f"{e:>10.2e}" for e in r["errors"])
              + f"  {order}", file=out)
