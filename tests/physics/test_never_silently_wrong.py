"""Never silently wrong: second-order ledger terms, energy creation caught, no tunnelling,
friction bounded by Coulomb, time steps that follow the scene, stop messages that name the
cause. Each test either checks a number against an independent reference or checks that a run
that would be wrong stops or warns."""
import math
import os
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dem_core import GrainlabWarning, Interaction, Material, Simulation, SimulationError, box_walls
from lab import impact_reference as R
from dem_core import watchdog as wd
from dem_core.materials import effective_modulus, hertz_impact, sphere_mass
from dem_core.scenes import impacts as scenes
from tolerances import (APPROACH_SPEED, COULOMB_CAP, FINEST_PAIR_ORDER, FLOOR, LEDGER_COARSE, LEDGER_ORDER, ORACLE,
                        REBOUND_COARSE, RESTITUTION, ROUND_OFF, STEPS_SLACK)

SOFT = Material.from_shear_modulus("soft", 2500.0, 1.0e6, 0.25)     # G = 1 MPa
STEEL = Material.from_shear_modulus("steel", 7800.0, 79e9, 0.28)


def wall_impact(material, speed, angle=0.0, courant=0.2, radius=1e-3, **kw):
    """A sphere hitting the rigid plane z = 0, touching 2.5 steps after t = 0 (or 1 mm away)."""
    interaction = dict(kw.pop("interaction", {"friction": 0.5, "restitution": 0.9}))
    it = Interaction(pair=interaction.pop("pair", (material.name, scenes.RIGID_WALL.name)), **interaction)
    th = math.radians(angle)
    vn = speed * math.cos(th)
    gap = 2.5 * vn * courant * scenes.rayleigh_time(radius, material) if courant != "auto" else 1e-3
    return Simulation(position=[[0.0, 0.0, radius + gap]], radius=radius, particle_material=material.name,
                      materials=[material, scenes.RIGID_WALL], walls=[scenes.floor_wall()],
                      interactions=[it], velocity=[[speed * math.sin(th), 0.0, -vn]],
                      gravity=(0.0, 0.0, 0.0), courant=courant, **kw)


def run_to_rebound(sim, chunk=10, max_steps=200_000):
    """Advance until the sphere has left the wall; ``sim.fewest_steps`` is the fewest steps per
    contact any sample measured."""
    sim.fewest_steps = math.inf
    while sim.step < max_steps:
        sim.advance(chunk)
        sim.fewest_steps = min(sim.fewest_steps, sim.steps_per_contact)
        if sim.energies()["wall_contacts"] == 0 and sim.state_by_id()["velocity"][0, 2] > 0.0:
            return sim
    raise AssertionError("no rebound")


# ------------------------------------------------------------------ 1. second-order ledger
def test_every_ledger_term_and_rebound_converges_at_second_order():
    """Gross slip, stick, stick-slip and a tangential dashpot in the cap: every rebound quantity
    and every ledger term against the independent solve_ivp integration, RMS over ten touch
    phases, C = 0.1 .. 0.00625 (50 to 800 steps per contact)."""
    rows = R.convergence()
    ordered = [r for r in rows if np.isfinite(r["order"])]
    # every term a case has is measured (the dashpot term only where there is a dashpot)
    assert len(ordered) == len(R.CASES) * (len(R.REBOUND) + len(R.LEDGER)) - (len(R.CASES) - 1)
    low = [(r["case"], r["quantity"], round(r["order"], 3)) for r in ordered if r["order"] < LEDGER_ORDER]
    assert not low, f"below order {LEDGER_ORDER}: {low}"
    # and not only as a fit dominated by the coarse steps: the finest pair is second order too
    # (measured 1.98-2.32; a term whose slip phase spans few steps shows 1.6 there)
    fine = [(r["case"], r["quantity"], round(r["pairwise"][-1], 3)) for r in ordered
            if r["pairwise"][-1] < FINEST_PAIR_ORDER]
    assert not fine, f"finest-pair order below {FINEST_PAIR_ORDER}: {fine}"
    # and the errors are small already at C = 0.1 (about 50 steps per contact): ledger terms
    # within 1e-3 of the impact energy (measured: at most 2.7e-4), e_n and e_t within 0.5 %
    # (1.8e-3), the spin R w' within 0.5 % of the incident tangential speed (in the stick case
    # the rebound spin is only 5 % of it, so its relative error is large: 4.6 %)
    cases = {c.name: c for c in R.CASES}
    for r in ordered:
        err = r["errors"][0]
        if r["quantity"] == "spin":
            err *= abs(r["reference"]) / (3.9 * math.sin(math.radians(cases[r["case"]].angle)))
        assert err < (LEDGER_COARSE if r["quantity"] in R.LEDGER else REBOUND_COARSE), (r["case"], r["quantity"], err)


def test_reference_conserves_energy_and_knows_its_regimes():
    for case in R.CASES:
        ref = R.oblique_reference(case.angle, mu=case.mu, e=case.e, tangential_damping=case.tangential_damping)
        assert abs(ref["closure_error"]) < ORACLE * ref["impact_energy"]
        names = [s[0] for s in ref["switches"]]
        if case.name == "gross slip":
            assert ref["slipping_at_touch"] and "sticks" not in names and "reaches_cap" not in names
            assert abs(ref["tangential_spring_residue"]) < ROUND_OFF * ref["impact_energy"]
        if case.name.startswith("stick"):
            assert "reaches_cap" in names
        if case.name == "stick-slip":
            assert ref["slipping_at_touch"] and names.index("sticks") < names.index("reaches_cap")
        if case.tangential_damping:
            assert ref["dissipated_tangential_damping"] > 1e-3 * ref["impact_energy"]


# ------------------------------------------------------------------ 2. time steps that follow the scene
def test_too_few_steps_per_contact_warn_and_auto_resolves_them():
    """e = 0.2 at 20 m/s (steel on a rigid wall): at C = 0.2 a contact gets about 14 steps and
    the run says so; ``courant = "auto"`` gives it at least 30 and e within 1 %."""
    it = {"restitution": 0.2}
    with pytest.warns(GrainlabWarning, match=r"only \d+\.\d steps .* simulation.courant <="):
        coarse = wall_impact(STEEL, 20.0, courant=0.2, interaction=it)
    assert coarse.warnings and "20 m/s" in coarse.warnings[0]
    with warnings.catch_warnings():
        warnings.simplefilter("error", GrainlabWarning)
        fine = run_to_rebound(wall_impact(STEEL, 20.0, courant="auto", interaction=it))
    assert fine.auto_courant
    assert fine.run_max_approach_speed == pytest.approx(20.0, rel=APPROACH_SPEED)
    # measured at every sample: the shortest Hertz contact at the fastest approach, over the dt
    # in use (the impact at 20 m/s: 2.93 us, against about 14 steps at C = 0.2)
    m = sphere_mass(1e-3, STEEL.density)
    tc = hertz_impact(m, 1e-3, effective_modulus(STEEL, scenes.RIGID_WALL), 20.0).contact_time
    assert tc / coarse.dt < 15
    assert fine.fewest_steps >= wd.MIN_STEPS_PER_CONTACT * (1 - STEPS_SLACK)
    assert fine.state_by_id()["velocity"][0, 2] / 20.0 == pytest.approx(0.2, rel=RESTITUTION)


def test_steps_per_contact_are_measured_and_recorded(tmp_path):
    from dem_core import Scene, run
    from dem_core.output import open_run

    toml = """
[simulation]
duration = 2e-4
courant = 0.05
gravity = [0.0, 0.0, 0.0]
[output]
samples = 20
frames = 1
[[materials]]
name = "steel"
density = 7800.0
shear_modulus = 79e9
poisson_ratio = 0.28
[[materials]]
name = "rigid"
rigid = true
[[interactions]]
restitution = 0.5
[particles]
material = "steel"
radius = 0.001
position = [[0.0, 0.0, 0.00101]]
velocity = [[0.0, 0.0, -5.0]]
[[walls]]
name = "floor"
center = [0.0, 0.0, 0.0]
normal = [0.0, 0.0, 1.0]
axis = [1.0, 0.0, 0.0]
half_extents = [0.01, 0.01]
material = "rigid"
"""
    path = str(tmp_path / "hit.nc")
    run(Scene.from_toml(toml), path, progress=False, log=lambda *a: None)
    ds = open_run(path)
    v = ds["max_approach_speed"].values
    assert ds["max_approach_speed"].attrs["units"] == "m s-1" and ds["steps_per_contact"].attrs["units"] == "1"
    assert v.max() == pytest.approx(5.0, rel=APPROACH_SPEED)        # the impact, seen by the contact pass
    k = int(np.argmax(v))
    expected = ds.attrs["contact_time_coefficient"] * v[k] ** -0.2 / ds["time_step"].values[k]
    assert ds["steps_per_contact"].values[k] == pytest.approx(expected, rel=ROUND_OFF)
    assert ds["steps_per_contact"].values[k] > ds.attrs["min_steps_per_contact"]
    assert ds.attrs["warnings"] == "[]"


# ------------------------------------------------------------------ 3. energy creation is caught
def test_energy_created_at_courant_one_stops_the_run_naming_the_particle():
    """A soft sphere (G = 1 MPa) at 2 m/s, 45 degrees: at C = 1 a contact lasts 1.4 steps and the
    sphere leaves with more energy than the ledger allows; the spring term must not hide it."""
    sim = wall_impact(SOFT, 2.0, angle=45.0, courant=1.0)
    with pytest.raises(SimulationError, match=r"energy runaway .* fastest particle 0 .*spring work") as err:
        run_to_rebound(sim)
    assert err.value.particles and err.value.particles[0] == 0


def test_energy_created_below_the_stop_limit_warns():
    """The same sphere head on at 1.5 m/s and C = 0.7: it leaves with 4 % more energy than the
    ledger allows (between the 1 % warning and the 10 % stop)."""
    sim = wall_impact(SOFT, 1.5, courant=0.7)
    with pytest.warns(GrainlabWarning, match=r"energy created .* more than the walls and gravity gave"):
        run_to_rebound(sim)
    ek = 0.5 * sim.P.mass[0] * float(np.sum(sim.state_by_id()["velocity"] ** 2))
    assert ek > 0.81 * 0.5 * sim.P.mass[0] * 1.5 ** 2      # e = 0.9 would leave 81 %: it gained
    assert any(w.startswith("energy created") for w in sim.warnings)


def test_energy_lost_to_the_integrator_warns():
    """Undamped, frictionless, 1 m/s at C = 1: the rebound keeps a quarter of the energy, and
    the closure residual says the integrator, not a dissipation, took the rest."""
    sim = wall_impact(SOFT, 1.0, courant=1.0, interaction={"restitution": 1.0})
    with pytest.warns(GrainlabWarning, match=r"the ledger does not close: .* lower simulation.courant"):
        run_to_rebound(sim)


def test_a_settled_run_does_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error", GrainlabWarning)
        run_to_rebound(wall_impact(STEEL, 1.0, angle=30.0, courant=0.05))


# ------------------------------------------------------------------ 4. no tunnelling
def test_fast_soft_sphere_never_ends_behind_the_wall():
    """50 m/s at G = 1 MPa: at C = 0.5 a step would move it four radii (refused before it
    moves); at C = 0.05 its Hertz overlap would be 2.4 radii (stopped, and told that no time
    step helps), in front of the wall."""
    from dem_core import SceneError

    with pytest.raises(SceneError, match=r"50 m/s: 4.28 of the smallest radius per step of .*simulation.courant <="):
        wall_impact(SOFT, 50.0, courant=0.5)
    sim = wall_impact(SOFT, 50.0, courant=0.05)
    with pytest.raises(SimulationError) as err:
        run_to_rebound(sim)
    msg = str(err.value)
    assert "overlap runaway" in msg and "genuine Hertz overlap" in msg and "stiffer material" in msg
    assert sim.state_by_id()["position"][0, 2] > 0.0          # in front of the wall when stopped


def test_a_sphere_driven_past_the_plane_is_still_pushed_back():
    """A contact driven across a wall's plane goes on (overlap R - h > R): a touching sphere set
    0.3 R behind the plane, as one step too many would take it, stops the run at once with the
    cause, instead of passing through unseen."""
    sim = Simulation(position=[[0.0, 0.0, 0.99e-3]], radius=1e-3, particle_material="steel",     # touching
                     materials=[STEEL, scenes.RIGID_WALL], walls=[scenes.floor_wall()], gravity=(0, 0, 0),
                     courant=0.1, max_overlap_ratio=1.0)
    sim.advance(1)
    assert sim.energies()["wall_contacts"] == 1
    sim.P.position[0, 2] = -0.3e-3                # driven 0.3 R past the plane
    with pytest.raises(SimulationError, match="overlap runaway .* by 1.3 of the smaller radius .* behind the wall's plane"):
        sim.advance(1)


def test_walls_are_one_sided_a_sphere_passes_under_a_shelf():
    """A shelf facing up, 5 mm over a floor: a sphere rolling on the floor passes under it,
    behind its face, with no contact (walls block only what comes at them from the front)."""
    from dem_core import Wall

    floor = Wall("floor", (0.0, 0.0, 0.0), (0, 0, 1), (1, 0, 0), (0.05, 0.05), "rigid_wall")
    shelf = Wall("shelf", (0.02, 0.0, 0.0025), (0, 0, 1), (1, 0, 0), (0.01, 0.05), "rigid_wall")
    sim = Simulation(position=[[0.0, 0.0, 0.001 - 1e-7]], radius=1e-3, particle_material="steel",
                     materials=[STEEL, scenes.RIGID_WALL], walls=[floor, shelf],
                     velocity=[[1.0, 0.0, 0.0]], gravity=(0, 0, 0), courant=0.2)
    seen = 0
    while sim.state_by_id()["position"][0, 0] < 0.04:
        sim.advance(50)
        seen = max(seen, int(sim.W.contacts[1]))
    assert seen == 0 and sim.energies()["max_overlap_ratio"] < 1e-3


def test_a_sphere_that_crossed_a_wall_unseen_stops_the_run():
    """The per-sample scene check: a centre outside the box the walls close names the particle
    (here set there by hand: in a run the travel guard stops a sphere before it can jump so far)."""
    lo, hi = np.zeros(3), np.full(3, 0.01)
    pos = [[0.005, 0.005, 0.005], [0.003, 0.003, 0.003]]
    for where in ([0.003, 0.003, -0.01], [-0.01, -0.01, -0.01]):      # through the floor, past a corner
        sim = Simulation(position=pos, radius=1e-3, particle_material="steel", materials=[STEEL, scenes.RIGID_WALL],
                         walls=box_walls(lo, hi, scenes.RIGID_WALL.name), gravity=(0, 0, 0), courant=0.1)
        sim.P.position[sim.P.pid == 1] = where
        with pytest.raises(SimulationError, match=r"left the box its walls close .* particle ids \[1\]"):
            sim.advance(1)


def test_a_state_straddling_a_wall_from_behind_is_refused():
    from dem_core import SceneError, Wall

    floor = Wall("floor", (0.0, 0.0, 0.0), (0, 0, 1), (1, 0, 0), (0.05, 0.05), "rigid_wall")
    with pytest.raises(SceneError, match="behind wall 'floor' and straddles it"):
        Simulation(position=[[0.0, 0.0, -0.0005]], radius=1e-3, particle_material="steel",
                   materials=[STEEL, scenes.RIGID_WALL], walls=[floor], gravity=(0, 0, 0))
    # wholly behind a one-sided wall is allowed; a plate of two walls back to back faces both ways
    Simulation(position=[[0.0, 0.0, -0.0015]], radius=1e-3, particle_material="steel",
               materials=[STEEL, scenes.RIGID_WALL], walls=[floor], gravity=(0, 0, 0))
    under = Wall("under", (0.0, 0.0, 0.0), (0, 0, -1), (1, 0, 0), (0.05, 0.05), "rigid_wall")
    Simulation(position=[[0.0, 0.0, 0.00099]], radius=1e-3, particle_material="steel",
               materials=[STEEL, scenes.RIGID_WALL], walls=[floor, under], gravity=(0, 0, 0))


# ------------------------------------------------------------------ 5. friction bounded by Coulomb
def _check_coulomb_every_step(sim, mu, steps):
    """|F_t| <= mu F_el at every contact of every step (F_el = Kn overlap^1.5, the law's cap)."""
    from dem_core.contact.columns import P_E

    worst = 0.0
    for _ in range(steps):
        sim.advance(1, record=True)
        c = sim.contacts()
        n = sim.P.position.shape[0]
        for k in range(c["i"].size):
            i = int(np.flatnonzero(sim.P.pid == c["i"][k])[0])
            if c["j"][k] >= n:
                e_eff = sim.table[sim.P.material[i], sim.W.material[c["j"][k] - n], P_E]
                r_eff = sim.P.radius[i]
            else:
                j = int(np.flatnonzero(sim.P.pid == c["j"][k])[0])
                e_eff = sim.table[sim.P.material[i], sim.P.material[j], P_E]
                r_eff = sim.P.radius[i] * sim.P.radius[j] / (sim.P.radius[i] + sim.P.radius[j])
            f_el = 4.0 / 3.0 * e_eff * math.sqrt(r_eff) * c["overlap"][k] ** 1.5
            ft = float(np.linalg.norm(c["force_tangential"][k]))
            assert ft <= mu * f_el * (1 + COULOMB_CAP) + FLOOR, (sim.step, ft, mu * f_el)
            worst = max(worst, ft / (mu * f_el)) if f_el > 0 else worst
    return worst


@settings(max_examples=int(os.environ.get("GRAINLAB_HYPOTHESIS_EXAMPLES", "16")), deadline=None,
          derandomize=os.environ.get("GRAINLAB_HYPOTHESIS_EXAMPLES") is None,
          suppress_health_check=[HealthCheck.too_slow])
@given(angle=st.floats(0.0, 88.0), speed=st.floats(0.05, 5.0), mu=st.floats(0.01, 1.0),
       e=st.floats(0.1, 1.0), spin=st.floats(-2000.0, 2000.0),
       dashpot=st.sampled_from([None, 0.5]))
def test_friction_never_exceeds_coulomb_in_random_oblique_impacts(angle, speed, mu, e, spin, dashpot):
    """Default settings (no tangential dashpot) and a dashpot inside the cap, Mindlin; in one
    scene a sphere-sphere impact (spheres 0 and 1, high above the floor) and a sphere-wall impact
    (sphere 2), each at the drawn angle, speed and spin. (The Coulomb-only force is bounded by
    construction, min(mu F_el, Ct |v_t|): test_properties checks its leaf law, and the leaf
    laws of the spring and of the dashpot in the cap, for every input.)"""
    r = 1e-3
    th = math.radians(angle)
    it = Interaction(friction=mu, restitution=e, tangential_damping=dashpot)
    d = 2 * r * 1.0005
    vn = speed * math.cos(th)
    pos = [[0.0, 0.0, 0.02], [d * math.sin(th), 0.0, 0.02 + d * math.cos(th)], [0.01, 0.0, r * 1.0005]]
    vel = [[0.0, 0.0, 0.0], [0.0, 0.0, -speed], [speed * math.sin(th), 0.0, -vn]]
    sim = Simulation(position=pos, radius=r, particle_material="steel", materials=[STEEL, scenes.RIGID_WALL],
                     walls=[scenes.floor_wall()], interactions=[it], velocity=vel,
                     spin=[[0, 0, 0], [0, spin, 0], [0, spin, 0]], gravity=(0, 0, 0), courant=0.2)
    tc = max(hertz_impact(sphere_mass(r, STEEL.density) / k, r / k, effective_modulus(STEEL, other), speed).contact_time
             for k, other in ((2, STEEL), (1, scenes.RIGID_WALL)))
    _check_coulomb_every_step(sim, mu, int(1.5 * tc / sim.dt) + int(1e-3 * r / speed / sim.dt) + 10)


def test_the_papers_dashpot_outside_the_cap_exceeds_coulomb_and_the_default_does_not():
    """Dt = Dn, oblique impact: added outside the cap (the paper's Formula 1, coulomb_limit =
    "spring") the tangential force passes mu F_el; inside it (the default) it never does."""
    from dem_core.contact.damping import damping_from_restitution

    # every pair (as in the random impacts above): the same compiled law
    it = {"friction": 0.2, "restitution": 0.5, "tangential_damping": damping_from_restitution(0.5),
          "pair": ("*", "*")}
    outside = wall_impact(STEEL, 2.0, angle=20.0, courant=0.05, interaction=it, coulomb_limit="spring")
    with pytest.raises(AssertionError):
        _check_coulomb_every_step(outside, 0.2, 400)
    inside = wall_impact(STEEL, 2.0, angle=20.0, courant=0.05, interaction=it)
    assert _check_coulomb_every_step(inside, 0.2, 400) == pytest.approx(1.0, rel=COULOMB_CAP)   # it reaches the cap


# ------------------------------------------------------------------ 6. messages that name the cause
def test_overlap_diagnosis_names_the_time_step_when_that_is_the_cause():
    """Steel on a wall at 20 m/s: a Hertz overlap of 0.02 R, but at C = 0.2 a contact gets 14
    steps: the diagnosis asks for a smaller Courant number, not a stiffer material."""
    sim = wall_impact(STEEL, 20.0, courant=0.2, interaction={"restitution": 0.2})
    sim.run_max_approach_speed = 20.0
    msg = wd.diagnose_overlap(sim, 0, -1, 0.3)
    assert "time step is too coarse" in msg and "simulation.courant <=" in msg and "stiffer" not in msg
    slow = wall_impact(STEEL, 0.01, courant=0.2, interaction={"restitution": 0.2})
    slow.run_max_approach_speed = 0.01
    assert "sustained load" in wd.diagnose_overlap(slow, 0, -1, 0.3)
