"""The ledger checks: the sliding-friction term of a sphere sliding on a rough wall against
mu F_n x slip, the rolling-friction stop time and dissipation of a spinning sphere, and the
order rows of the convergence of every ledger term of oblique impacts
(``impact_reference.convergence``)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dem_core.contact.params import Interaction
from dem_core.ledger import D_F, D_R
from dem_core.materials import effective_shear_modulus, sphere_mass
from dem_core.scenes import impacts as scenes
from lab.impact_reference import ORDER_MIN

from .common import T4_RESTITUTION, TOL_ROLLING, TOL_SLIDING, Check, _courant

SLIDE_MATERIAL = "glass"
SLIDE_RADIUS, SLIDE_SPEED, SLIDE_FRICTION = 0.010, 0.2, 0.3
ROLL_RADIUS, ROLL_SPIN, ROLL_FRICTION = 0.010, 1.0, 1.0e-3


@dataclass
class SlidingResult:
    courant: float
    duration: float
    normal_force: float
    slip_distance: float
    max_normal_speed: float
    booked: float
    expected: float
    rigid_body: float
    checks: list = field(default_factory=list)


def sliding_friction(courant=None, fine_steps=200, coarse=1000) -> SlidingResult:
    """A sphere sliding on a rough wall: the ledger's friction term against mu F_n x slip.

    Set-up: glass sphere R = 10 mm resting on the rigid plane at its static Hertz overlap
    (gravity on, so F_n = m g from t = 0 and the normal motion stays at rest), initial velocity
    V0 = 0.2 m/s along x, no spin, mu = 0.3, Mindlin spring, no tangential damping. The
    friction force -mu m g slows the centre and, through its torque, spins the sphere up, so
    the contact point slips at v_x - R omega_y < v_x (sliding without rolling is impossible).
    The run stops at 0.8 of the rigid-body sliding time V0/(3.5 mu g), so the contact slips
    throughout (after the spring's elastic load-up in the first steps) and never sticks.

    Independent slip distance from the trajectory: s = [x(T) - x(0)] - R int_0^T omega_y dt -
    |F_t(T)| / Kt, i.e. the contact point's displacement minus the spring's elastic
    displacement at the end (Kt = 8 G* sqrt(R delta)). The spin integral is the trapezoid rule
    over samples taken every step during the load-up and every ``coarse`` steps after: while
    sliding the torque is constant and omega is linear in t, so the trapezoid is exact there.
    Then mu F_n s with F_n = m g must equal dissipated_sliding_friction: the ledger books the
    Coulomb work |F_t| |du_slip| per step, and F_t = mu F_n while sliding. Also compared: the
    rigid-body value mu m g (V0 T - 1.75 mu g T^2).
    """
    C = _courant(courant)
    mat = scenes.material(SLIDE_MATERIAL)
    g = 9.81
    it = scenes.wall_interaction(mat, friction=SLIDE_FRICTION, restitution=T4_RESTITUTION,
                                 tangential_damping=0.0)
    sim = scenes.sphere_on_wall(mat, SLIDE_RADIUS, velocity=(SLIDE_SPEED, 0.0, 0.0), courant=C,
                                interactions=[it], tangential="mindlin", g=g)
    m = sphere_mass(SLIDE_RADIUS, mat.density)
    t_slide = SLIDE_SPEED / (3.5 * SLIDE_FRICTION * g)
    total = int(0.8 * t_slide / sim.dt)
    s = sim.state_by_id()
    x0 = float(s["position"][0, 0])
    times, spins = [0.0], [float(s["spin"][0, 1])]
    vz_max = 0.0
    while sim.step < total:
        n = 1 if sim.step < fine_steps else min(coarse, total - sim.step)
        sim.advance(n, record=(sim.step + n >= total))
        st = sim.state_by_id()
        times.append(sim.time)
        spins.append(float(st["spin"][0, 1]))
        vz_max = max(vz_max, abs(float(st["velocity"][0, 2])))
    s = sim.state_by_id()
    c = sim.contacts()
    overlap = float(c["overlap"][0])
    kt = 8.0 * effective_shear_modulus(mat, scenes.RIGID_WALL) * math.sqrt(SLIDE_RADIUS * overlap)
    u_el = float(np.linalg.norm(c["force_tangential"][0])) / kt
    spins = np.array(spins)
    phi = float(np.sum(0.5 * (spins[1:] + spins[:-1]) * np.diff(times)))
    slip = float(s["position"][0, 0]) - x0 - SLIDE_RADIUS * phi - u_el
    fn = m * g
    booked = sim.energies()[D_F]
    expected = SLIDE_FRICTION * fn * slip
    T = sim.time
    rigid = SLIDE_FRICTION * fn * (SLIDE_SPEED * T - 1.75 * SLIDE_FRICTION * g * T * T)
    res = SlidingResult(C, T, fn, slip, vz_max, booked, expected, rigid)
    res.checks = [
        Check("sliding", "D_friction [J] vs mu F_n slip (trajectory)", expected, booked, TOL_SLIDING),
        Check("sliding", "D_friction [J] vs rigid-body mu m g s(T)", rigid, booked, TOL_SLIDING),
    ]
    return res


@dataclass
class RollingResult:
    courant: float
    stop_time: float
    expected_stop_time: float
    dissipated: float
    initial_energy: float
    checks: list = field(default_factory=list)


def rolling_friction(courant=None, chunk=100) -> RollingResult:
    """A sphere resting on a wall, spinning about the vertical, stopped by rolling friction.

    Glass sphere R = 10 mm at its static overlap (gravity on), omega0 = 1 rad/s about +z,
    mu_r = 1 mm. Spinning about the contact normal moves the contact point by nothing, so no
    tangential force acts; only the rolling torque mu_r F_n = mu_r m g, which stops the sphere
    at t = I omega0 / (mu_r m g). Measured: omega_z(t) sampled every ``chunk`` steps (it
    decays linearly); the stop time is the zero of the line through the last two samples with
    omega > 0. Also compared: the rolling dissipation booked by the ledger against 1/2 I omega0^2.

    The interactions give the particle pair friction and damping (there is a single sphere, so
    they act on nothing) to share the compiled contact model with ``momentum_conservation``.
    """
    C = _courant(courant)
    mat = scenes.material(SLIDE_MATERIAL)
    g = 9.81
    its = [Interaction(friction=0.4, restitution=0.7, rolling_friction=ROLL_FRICTION),
           scenes.wall_interaction(mat, friction=0.0, restitution=0.7, rolling_friction=ROLL_FRICTION)]
    sim = scenes.sphere_on_wall(mat, ROLL_RADIUS, spin=(0.0, 0.0, ROLL_SPIN), courant=C,
                                interactions=its, tangential="mindlin", g=g)
    m = sphere_mass(ROLL_RADIUS, mat.density)
    inertia = 0.4 * m * ROLL_RADIUS ** 2
    expected = inertia * ROLL_SPIN / (ROLL_FRICTION * m * g)
    t, w = [0.0], [ROLL_SPIN]
    # stopped: the projection leaves the spin at zero or, depending on the rounding of the
    # host's fused multiply-adds, at a denormal-sized remainder (3e-151 rad/s seen)
    stopped = 1e-12 * ROLL_SPIN
    while w[-1] > stopped:
        sim.advance(chunk)
        t.append(sim.time)
        w.append(float(sim.state_by_id()["spin"][0, 2]))
        if sim.time > 10.0 * expected:
            raise RuntimeError("rolling friction did not stop the sphere")
    (t1, w1), (t2, w2) = (t[-3], w[-3]), (t[-2], w[-2])
    stop = t2 + w2 * (t2 - t1) / (w1 - w2)
    e = sim.energies()
    res = RollingResult(C, stop, expected, e[D_R], 0.5 * inertia * ROLL_SPIN ** 2)
    res.checks = [
        Check("rolling", "stop time [s] vs I w0/(mu_r m g)", expected, stop, TOL_ROLLING),
        Check("rolling", "D_rolling [J] vs 1/2 I w0^2", res.initial_energy, res.dissipated, TOL_ROLLING),
    ]
    return res

LEDGER_PHASES = tuple(0.05 + 0.1 * k for k in range(10))
LEDGER_QUICK_PHASES = (0.1, 0.3, 0.5, 0.7, 0.9)


def order_checks(rows) -> list:
    """One check per (case, quantity) of ``impact_reference.convergence``: order >= 1.9."""
    out = []
    for r in rows:
        if not np.isfinite(r["order"]):
            continue
        steps = min(r["steps_in_contact"])
        out.append(Check(f"order {r['case']}", f"{r['quantity']} (C {r['courants'][0]:g}..{r['courants'][-1]:g})",
                         ORDER_MIN, r["order"], 0.0, mode="min", steps=steps))
    return out
