"""The conservation checks: momentum to round-off in a many-sphere collision with friction,
damping and rolling friction (no walls), and the energy of an undamped frictionless gas in a
closed box (its drift, and the order of its error in dt)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from dem_core.contact.params import Interaction
from dem_core.ledger import E_KR, E_KT, E_N, E_P
from dem_core.materials import Material
from dem_core.scenes import impacts as scenes

from .common import ENERGY_COURANTS, TOL_ENERGY_DRIFT, TOL_ENERGY_ORDER, TOL_ROUND_OFF, Check


@dataclass
class MomentumResult:
    steps: int
    max_contacts: int
    momentum_change: np.ndarray
    scale: float
    relative_change: float
    checks: list = field(default_factory=list)


MOMENTUM_COURANT = 0.2   # round-off does not depend on dt: a production step, many collisions
MOMENTUM_MATERIAL = Material("soft_glass", 2500.0, 5.0e7, 0.25)


def momentum_conservation(courant=None, n=125, steps=4000, seed=5) -> MomentumResult:
    """Many spheres, no walls, no gravity, with friction (Mindlin), damping and rolling friction.

    Every contact applies equal and opposite forces, so sum m v is conserved up to round-off;
    measured: |delta (sum m v)| / sum m |v| (the scale of the momentum that is cancelled).
    """
    from dem_core.scenes.generate import lattice_pack
    from dem_core.solver import Simulation

    C = MOMENTUM_COURANT if courant is None else float(courant)
    rng = np.random.default_rng(seed)
    pos, r = lattice_pack(n, rng.uniform(0.9e-3, 1.1e-3, n), [0, 0, 0], [0.012, 0.012, 0.012],
                          seed=seed, gap=0.02)
    # converging on the centre (0.25 m/s at 6 mm) plus a random part: every sphere collides
    v = -40.0 * (pos - pos.mean(axis=0)) + rng.normal(0.0, 0.2, (n, 3))
    w = rng.normal(0.0, 200.0, (n, 3))
    sim = Simulation(position=pos, radius=r, particle_material=MOMENTUM_MATERIAL.name,
                     materials=[MOMENTUM_MATERIAL],
                     interactions=[Interaction(friction=0.4, restitution=0.7, rolling_friction=2e-5)],
                     velocity=v, spin=w, gravity=(0, 0, 0), courant=C, tangential="mindlin")
    mass = sim.state_by_id()["mass"]
    p0 = (mass[:, None] * sim.state_by_id()["velocity"]).sum(axis=0)
    scale = float((mass[:, None] * np.abs(v)).sum())
    seen = 0
    fewest = math.inf
    for _ in range(40):
        sim.advance(steps // 40)
        seen = max(seen, sim.energies()["contacts"])
        fewest = min(fewest, sim.steps_per_contact)
    p1 = (mass[:, None] * sim.state_by_id()["velocity"]).sum(axis=0)
    dp = p1 - p0
    rel = float(np.linalg.norm(dp)) / scale
    res = MomentumResult(sim.step, seen, dp, scale, rel)
    res.checks = [Check("momentum", "|dP| / sum m|v| (no walls)", 0.0, rel, TOL_ROUND_OFF, mode="abs",
                        steps=fewest)]
    return res


@dataclass
class EnergyResult:
    courants: tuple
    steps: tuple
    drift_per_1e5: tuple
    error_rms: tuple
    order: float
    particles: int
    checks: list = field(default_factory=list)


ENERGY_MATERIAL = Material("soft_glass", 2500.0, 5.0e7, 0.25)


def _energy_gas(courant, n, seed, speed=0.5, box=0.016):
    from dem_core.scenes.generate import lattice_pack
    from dem_core.solver import Simulation
    from dem_core.walls import box_walls

    rng = np.random.default_rng(seed)
    pos, r = lattice_pack(n, rng.uniform(1.0e-3, 1.2e-3, n), [0, 0, 0], [box, box, box], seed=seed)
    v = rng.normal(0.0, speed, (n, 3))
    return Simulation(position=pos, radius=r, particle_material=ENERGY_MATERIAL.name,
                      materials=[ENERGY_MATERIAL, scenes.RIGID_WALL],
                      walls=box_walls([0, 0, 0], [box, box, box], scenes.RIGID_WALL.name),
                      velocity=v, courant=courant, gravity=(0, 0, 0), tangential="none")


def _total_energy(e):
    return (e[E_KT] + e[E_KR] + e[E_N]
            + e[E_P])


def energy_conservation(courants=ENERGY_COURANTS, steps=100_000, n=216, seed=1,
                        samples=400) -> EnergyResult:
    """An undamped frictionless gas of ``n`` spheres in a closed rigid box, no gravity.

    The run at the first Courant number takes ``steps`` steps; the run at the second one covers
    the same simulated time. Reported:

    * drift per 1e5 steps: |E(t) - E(0)| / E(0) after the first ``steps`` steps of each run,
      scaled by 1e5 / steps (linear scaling; for the random walk that collisions produce this
      over-estimates the drift of a longer run),
    * the order p of the energy error in dt, from the RMS of the energy increments between the
      ``samples`` equally spaced samples, sqrt(sum dE_k^2) / E(0), over the same simulated
      time: each collision leaves an error of random sign, so the end value alone is a single
      random-walk draw; the sum of squares averages over every collision.
    """
    drifts, rms, nsteps, fewest = [], [], [], []
    c0 = courants[0]
    duration = None
    for C in courants:
        sim = _energy_gas(C, n, seed)
        if duration is None:
            duration = steps * sim.dt
        total = int(round(duration / sim.dt))
        per = max(total // samples, 1)
        e0 = _total_energy(sim.initial)
        values = [e0]
        drift = None
        low = math.inf
        while sim.step < total:
            sim.advance(min(per, total - sim.step))
            values.append(_total_energy(sim.energies()))
            low = min(low, sim.steps_per_contact)
            if drift is None and sim.step >= steps:
                drift = abs(values[-1] / e0 - 1.0) * 1e5 / sim.step
        values = np.array(values) / e0
        drifts.append(drift)
        rms.append(float(np.sqrt(np.sum(np.diff(values) ** 2))))
        nsteps.append(total)
        fewest.append(low)
    order = math.log(rms[0] / rms[1]) / math.log(courants[0] / courants[1])
    res = EnergyResult(tuple(courants), tuple(nsteps), tuple(drifts), tuple(rms), order, n)
    res.checks = [Check("energy", f"|dE|/E per 1e5 steps, C={C:g}", 0.0, d, TOL_ENERGY_DRIFT,
                        mode="abs", steps=f) for C, d, f in zip(courants, drifts, fewest)]
    res.checks.append(Check("energy", f"order of energy error in dt (C={c0:g}/{courants[1]:g})",
                            2.0, order, TOL_ENERGY_ORDER, mode="abs", steps=min(fewest)))
    return res
