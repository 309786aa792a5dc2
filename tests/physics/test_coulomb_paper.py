"""The paper's Coulomb-only law (``model.tangential = "coulomb_paper"``) against Coulomb's
closed form, and its dependence on the time step.

A sphere launched sliding (speed v0, no spin) on a rough floor decelerates at mu g while
friction spins it up, until it rolls: t* = 2 v0 / (7 mu g), v* = 5/7 v0 (the rigid-body
solution). Every law with a Coulomb limit must reproduce that.

A sphere on an incline (gravity tilted by 20 degrees, mu well above 2/7 tan 20) rolls without
slipping at a = 5/7 g sin(theta), held by a static friction force below the Coulomb limit. The
paper's law has no sticking state: its force is always mu Fn against the slip velocity
s = v - R w, which flips sign from step to step (ds/dt = -7/2 mu g cos(theta) sign s), so the
slip chatters with an amplitude below 7/2 mu g cos(theta) dt, the contact counts as sliding at
every step, and friction dissipates in proportion to dt: the dependence on the number of steps
per contact the paper reports. Mindlin's spring sticks (its elastic slip oscillation does not
depend on dt); the regularised Coulomb law creeps viscously below the cap, by the same amount
at every dt.
"""
import math

import numpy as np
import pytest

from dem_core import Interaction, Simulation
from dem_core.contact.tangential import TANGENTIAL_LAWS
from dem_core.materials import effective_modulus
from dem_core.scenes.impacts import RIGID_WALL, floor_wall, material
from tolerances import CLOSURE_ROLL, FIRST_ORDER, MINDLIN_SLIP_RATIO, OBLIQUE, ROLLING_INCLINE

RADIUS = 1e-3
V0 = 0.05          # [m/s]
MU = 0.5
G = 9.81


def rolling_start():
    return 2.0 * V0 / (7.0 * MU * G)


def launched(tangential, courant):
    """A glass sphere resting on the floor at its static Hertz overlap, launched along x."""
    mat = material("glass")
    mass = mat.density * 4.0 / 3.0 * math.pi * RADIUS ** 3
    kn = 4.0 / 3.0 * effective_modulus(mat, RIGID_WALL) * math.sqrt(RADIUS)
    static = (mass * G / kn) ** (2.0 / 3.0)
    return Simulation(position=[[0.0, 0.0, RADIUS - static]], radius=RADIUS, particle_material=mat.name,
                      materials=[mat, RIGID_WALL], walls=[floor_wall()],
                      interactions=[Interaction(friction=MU, restitution=0.5)],
                      velocity=[[V0, 0.0, 0.0]], tangential=tangential, courant=courant,
                      gravity=(0.0, 0.0, -G), threads=1)


def slip(sim):
    """Contact-point slip velocity v_x - R w_y [m/s]."""
    return float(sim.P.velocity[0, 0] - RADIUS * sim.P.spin[0, 1])


def rolled(tangential, courant):
    """(v at 1.5 t* of the launched sphere, closure residual relative to the dissipation)."""
    sim = launched(tangential, courant)
    sim.advance(int(round(1.5 * rolling_start() / sim.dt)))
    e = sim.energies()
    residual, _rel = sim.closure(e)
    dissipated = sum(e[k] for k in ("dissipated_normal_damping", "dissipated_tangential_damping",
                                     "dissipated_sliding_friction"))
    return float(sim.P.velocity[0, 0]), abs(residual) / dissipated


TILT = math.radians(20.0)
INCLINE_TIME = 5e-3     # [s]


def on_incline(tangential, courant):
    """A glass sphere released at rest on the floor under gravity tilted by TILT, for
    INCLINE_TIME; returns its velocity against 5/7 g sin(theta) t, the rms slip velocity over
    the last 200 steps [m/s], the friction and tangential-damping work [J], the sliding-contact
    count and dt."""
    mat = material("glass")
    mass = mat.density * 4.0 / 3.0 * math.pi * RADIUS ** 3
    kn = 4.0 / 3.0 * effective_modulus(mat, RIGID_WALL) * math.sqrt(RADIUS)
    g_normal = G * math.cos(TILT)
    static = (mass * g_normal / kn) ** (2.0 / 3.0)
    sim = Simulation(position=[[0.0, 0.0, RADIUS - static]], radius=RADIUS, particle_material=mat.name,
                     materials=[mat, RIGID_WALL], walls=[floor_wall()],
                     interactions=[Interaction(friction=MU, restitution=0.5)], tangential=tangential,
                     courant=courant, gravity=(G * math.sin(TILT), 0.0, -g_normal), threads=1)
    sim.advance(int(round(INCLINE_TIME / sim.dt)) - 200)
    slips = []
    for _ in range(200):
        sim.advance(1)
        slips.append(slip(sim))
    e = sim.energies()
    rolling = 5.0 / 7.0 * G * math.sin(TILT) * sim.time
    return dict(v=float(sim.P.velocity[0, 0]) / rolling, rms_slip=float(np.sqrt(np.mean(np.square(slips)))),
                friction=e["dissipated_sliding_friction"], damping=e["dissipated_tangential_damping"],
                sliding=e["sliding_contacts"], dt=sim.dt)


def test_the_papers_law_is_registered_and_history_free():
    row = TANGENTIAL_LAWS["coulomb_paper"]
    assert row.kinetic and row.stiffness is None and not row.viscous


@pytest.mark.parametrize("tangential", ["coulomb_paper", "mindlin", "coulomb"])
def test_sliding_then_rolling_matches_coulombs_closed_form(tangential):
    v, closure = rolled(tangential, 0.2)
    assert v == pytest.approx(5.0 / 7.0 * V0, rel=OBLIQUE)
    assert closure < CLOSURE_ROLL


def test_on_an_incline_the_papers_law_chatters_in_proportion_to_dt():
    cases = [on_incline("coulomb_paper", c) for c in (0.2, 0.1, 0.05)]
    for case in cases:
        assert case["v"] == pytest.approx(1.0, abs=ROLLING_INCLINE)  # it rolls
        assert case["sliding"] == 1                                 # but never sticks
        assert 0.0 < case["rms_slip"] < 3.5 * MU * G * math.cos(TILT) * case["dt"]
        assert case["friction"] > 0.0 and case["damping"] == 0.0
    for coarse, fine in zip(cases, cases[1:]):
        assert coarse["rms_slip"] / fine["rms_slip"] == pytest.approx(2.0, rel=FIRST_ORDER)
        assert coarse["friction"] / fine["friction"] == pytest.approx(2.0, rel=FIRST_ORDER)


def test_on_an_incline_mindlin_sticks_and_the_regularised_law_creeps_whatever_dt():
    mindlin = [on_incline("mindlin", c) for c in (0.2, 0.1)]
    for case in mindlin:
        assert case["v"] == pytest.approx(1.0, abs=ROLLING_INCLINE)
        assert case["sliding"] == 0 and case["friction"] == 0.0
    # the spring's elastic slip oscillation is set by the stiffness, not by dt
    assert mindlin[0]["rms_slip"] / mindlin[1]["rms_slip"] == pytest.approx(1.0, rel=MINDLIN_SLIP_RATIO)
    regularised = [on_incline("coulomb", c) for c in (0.2, 0.1)]
    for case in regularised:
        # below the cap it is a dashpot: no sliding friction, its work is tangential damping
        assert case["sliding"] == 0 and case["friction"] == 0.0 and case["damping"] > 0.0
    assert regularised[0]["damping"] / regularised[1]["damping"] == pytest.approx(1.0, rel=FIRST_ORDER)
