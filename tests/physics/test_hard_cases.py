"""Hard cases: each either runs stably or stops with a diagnosis naming step and particles.

Never a silent NaN: every case checks the state is finite when it runs, or that the watchdog's
message names what went wrong (and that the dataset written so far is readable).
"""
import math

import numpy as np
import pytest
import xarray as xr

from dem_core import Interaction, Material, Scene, SceneError, Simulation, SimulationError, Wall, box_walls
from dem_core.materials import effective_modulus, hertz_impact
from naive import brute_force_pairs
from tolerances import (CLOSURE_COURANT_ONE, COLUMN_LOAD, HARD_CLOSURE, HERTZ_COARSE, OVERLAP_RELEASE,
                        POSITION_ROUND_OFF, REBOUND_SPEED, RECOMPUTED)

STEEL = Material.from_shear_modulus("steel", 7800.0, 79e9, 0.28)
RIGID = Material("rigid", rigid=True)


def finite_state(sim):
    st = sim.state_by_id()
    return all(np.all(np.isfinite(st[k])) for k in ("position", "velocity", "spin"))


def floor(material="rigid", half=1.0):
    return Wall("floor", (0.0, 0.0, 0.0), (0, 0, 1), (1, 0, 0), (half, half), material)


# ------------------------------------------------------------------ 50 m/s steel impact
def test_50_m_per_s_steel_impact_is_stable_and_hertzian():
    r, v = 1e-3, 25.0   # +/- 25 m/s: 50 m/s relative
    sim = Simulation(position=[[-r - 1e-6, 0, 0], [r + 1e-6, 0, 0]], radius=r, particle_material="steel",
                     materials=[STEEL], velocity=[[v, 0, 0], [-v, 0, 0]], gravity=(0, 0, 0),
                     tangential="none", courant=0.2)
    m = STEEL.density * 4 / 3 * math.pi * r ** 3
    expected = hertz_impact(m / 2, r / 2, effective_modulus(STEEL, STEEL), 2 * v)
    worst = 0.0
    for _ in range(int(3 * expected.contact_time / sim.dt) + 10):
        sim.advance(1, record=True)
        c = sim.contacts()
        worst = max(worst, float(c["overlap"].max()) if c["overlap"].size else 0.0)
    assert finite_state(sim)
    assert worst / r < 0.1                                   # about 5 % of the radius
    assert worst == pytest.approx(expected.max_overlap, rel=HERTZ_COARSE)
    vx = sim.state_by_id()["velocity"][:, 0]
    assert vx[0] == pytest.approx(-v, rel=REBOUND_SPEED) and vx[1] == pytest.approx(v, rel=REBOUND_SPEED)  # elastic


# ------------------------------------------------------------------ 10:1 size ratio
def test_ten_to_one_size_ratio_mixture_settles():
    rng = np.random.default_rng(4)
    from dem_core.scenes.sample import random_placement

    radius = np.concatenate([np.full(30, 1e-3), np.full(600, 1e-4)])
    lo, hi = [0, 0, 0], [0.012, 0.012, 0.012]
    pos = random_placement(radius, lo, hi, seed=4)
    sim = Simulation(position=pos, radius=radius, particle_material="steel", materials=[STEEL, RIGID],
                     walls=box_walls(lo, hi, "rigid"), interactions=[Interaction(friction=0.3, restitution=0.5)],
                     velocity=rng.normal(0, 0.05, pos.shape), courant=0.2, domain=(np.array(lo) - 1e-3,
                                                                                   np.array(hi) + 1e-3))
    assert sim.rayleigh_time < 2e-7          # set by the small spheres
    for _ in range(10):
        sim.advance(400)
    assert finite_state(sim)
    P, C = sim.P, sim.C
    rows = np.repeat(np.arange(P.position.shape[0]), np.diff(C.row_start))
    listed = set(zip(rows.tolist(), C.pair_j[: C.row_start[-1]].astype(int).tolist()))
    assert brute_force_pairs(P.position, P.radius, 0.0) <= listed
    assert sim.closure()[1] < HARD_CLOSURE
    assert sim.energies()["max_overlap_ratio"] < 0.05


# ------------------------------------------------------------------ C = 1 under 1 MPa
def test_courant_one_under_one_megapascal(tmp_path):
    from dem_core.protocols.shear_run import run_shear_test
    from small_runs import DEMO, SMALL

    path = str(tmp_path / "hard.nc")
    over = SMALL + ["sample.count=250", "shear_box.length=0.013", "shear_box.width=0.013",
                    "protocol.normal_stress=1.0e6", "simulation.courant=1.0",
                    "protocol.target_displacement=0.0003"]
    try:
        s = run_shear_test(Scene.from_toml(DEMO, overrides=over), path, progress=False, log=lambda *a: None)
    except SimulationError as exc:
        # a stop must name what ran away, the step and the particles, and keep the file readable
        assert "runaway" in str(exc) and exc.step is not None and exc.particles
        ds = xr.open_dataset(path)
        assert ds.attrs["run_status"].startswith("failed")
        assert ds.sizes["time"] > 0
        return
    # it ran: every series is finite, nothing escaped, the ledger stays bounded ...
    ds = xr.open_dataset(path)
    shear = ds["phase"].values == 2
    for name in ("energy_kinetic_translational", "shear_force_lower", "normal_stress", "closure_residual"):
        assert np.all(np.isfinite(ds[name].values[shear]))
    assert int(ds["escaped_particles"].max()) == 0
    assert s["shear_closure_relative_to_work"] < CLOSURE_COURANT_ONE
    # ... and if its numbers are not to be trusted at this step, the run says so and why
    if (s["shear_closure_relative_to_work"] > 1e-2 or s["servo_p95_deviation"] > 0.02
            or s["servo_max_deviation"] > 0.1):
        assert any("reduce" in w and ("Courant" in w or "courant" in w) for w in s["warnings"])


# ------------------------------------------------------------------ a column at rest
def test_column_of_50_spheres_carries_the_weight_above():
    """50 spheres stacked on a rigid floor, placed at their static Hertz overlaps: each contact
    carries the weight of the spheres above it, within 0.1 %."""
    n, r, g = 50, 1e-3, 9.81
    m = STEEL.density * 4 / 3 * math.pi * r ** 3
    kn_pp = 4 / 3 * effective_modulus(STEEL, STEEL) * math.sqrt(r / 2)
    kn_pw = 4 / 3 * effective_modulus(STEEL, RIGID) * math.sqrt(r)
    z = np.empty(n)
    z[0] = r - (n * m * g / kn_pw) ** (2 / 3)
    for k in range(1, n):
        load = (n - k) * m * g
        z[k] = z[k - 1] + 2 * r - (load / kn_pp) ** (2 / 3)
    pos = np.column_stack([np.zeros(n), np.zeros(n), z])
    sim = Simulation(position=pos, radius=r, particle_material="steel", materials=[STEEL, RIGID],
                     walls=[floor()], interactions=[Interaction(friction=0.3, restitution=0.3)], courant=0.2)
    sim.advance(4000, record=True)
    c = sim.contacts()
    assert c["i"].size == n
    wall = c["j"] >= n
    load_wall = float(np.linalg.norm(c["force_normal"][wall][0]))
    assert load_wall == pytest.approx(n * m * g, rel=COLUMN_LOAD)
    for i, j, f in zip(c["i"][~wall], c["j"][~wall], c["force_normal"][~wall]):
        upper = max(i, j)
        assert np.linalg.norm(f) == pytest.approx((n - upper) * m * g, rel=COLUMN_LOAD)
    assert np.max(np.abs(sim.state_by_id()["position"][:, :2])) < POSITION_ROUND_OFF   # it stays a column


# ------------------------------------------------------------------ a particle pinched in the opening
def test_particle_pinched_in_the_shear_box_opening_stops_with_a_diagnosis():
    """One sphere in a lower frame barely wider than it, sticking out above the shear plane:
    the upper frame's edge shears into it against the lower frame. The watchdog must stop the
    run naming the sphere and a wall (or the run must stay finite and inside the box)."""
    from dem_core.scenes.shear_box import UPPER_WALLS, box_walls as shear_walls

    r = 1e-3
    L, W, zp, top = 2.05 * r, 2.05 * r, 1.2 * r, 4 * r
    walls = shear_walls(L, W, zp, top, 3 * r, "rigid")
    pos = [[1.025 * r, 1.025 * r, 1.0 * r]]
    sim = Simulation(position=pos, radius=r, particle_material="steel", materials=[STEEL, RIGID],
                     walls=walls, interactions=[Interaction(friction=0.2, restitution=0.5)],
                     courant=0.2, max_overlap_ratio=0.05)
    for name in UPPER_WALLS:
        sim.set_wall_velocity(name, (0.5, 0.0, 0.0))
    with pytest.raises(SimulationError, match=r"overlap runaway at step \d+ .*particle 0 and wall") as err:
        sim.advance(int(1.5 * r / 0.5 / sim.dt))
    assert err.value.particles == (0,)
    assert finite_state(sim)


# ------------------------------------------------------------------ rolling friction at vanishing spin
def test_rolling_friction_with_a_vanishing_spin():
    r = 1e-3
    m = STEEL.density * 4 / 3 * math.pi * r ** 3
    kn = 4 / 3 * effective_modulus(STEEL, RIGID) * math.sqrt(r)
    z = r - (m * 9.81 / kn) ** (2 / 3)
    for w0 in (1e-300, 1e-14, 1e-6, 1.0):
        sim = Simulation(position=[[0, 0, z]], radius=r, particle_material="steel", materials=[STEEL, RIGID],
                         walls=[floor()], interactions=[Interaction(friction=0.3, rolling_friction=1e-4)],
                         spin=[[0, 0, w0]], courant=0.2)
        spins = []
        for _ in range(50):            # 5000 steps: the 1 rad/s spin stops after ~1950
            sim.advance(100)
            spins.append(float(sim.state_by_id()["spin"][0, 2]))
        assert all(np.isfinite(spins))
        assert min(spins) >= 0.0                     # never reversed
        assert spins[-1] <= 1e-150                   # stopped (a spin below 1e-150 rad/s is left alone)
        if w0 >= 1e-14:
            assert spins[-1] == 0.0 and spins[-2] == 0.0   # stopped exactly, and stays stopped
        assert sim.energies()["dissipated_rolling_friction"] >= 0.0


# ------------------------------------------------------------------ stiffness from 1 MPa to 1 TPa
@pytest.mark.parametrize("modulus", [1e6, 1e9, 1e12])
def test_young_modulus_from_one_megapascal_to_one_terapascal(modulus):
    """The same impact at a speed giving a 1 % overlap: the Hertz peak and an elastic rebound,
    at the default Courant number, whatever the stiffness."""
    mat = Material("m", 2500.0, modulus, 0.25)
    r = 1e-3
    m = mat.density * 4 / 3 * math.pi * r ** 3
    e_eff = effective_modulus(mat, mat)
    ratio = 0.01
    v_rel = math.sqrt((ratio * r) ** 2.5 * 16 * e_eff * math.sqrt(r / 2) / (15 * m / 2))
    sim = Simulation(position=[[-r - 1e-9, 0, 0], [r + 1e-9, 0, 0]], radius=r, particle_material="m",
                     materials=[mat], velocity=[[v_rel / 2, 0, 0], [-v_rel / 2, 0, 0]],
                     gravity=(0, 0, 0), tangential="none", courant=0.2)
    expected = hertz_impact(m / 2, r / 2, e_eff, v_rel)
    worst = 0.0
    for _ in range(int(2 * expected.contact_time / sim.dt) + 10):
        sim.advance(1, record=True)
        c = sim.contacts()
        worst = max(worst, float(c["overlap"].max()) if c["overlap"].size else 0.0)
    assert worst == pytest.approx(expected.max_overlap, rel=HERTZ_COARSE)
    assert sim.state_by_id()["velocity"][1, 0] == pytest.approx(v_rel / 2, rel=REBOUND_SPEED)


# ------------------------------------------------------------------ a generator that overlaps
def test_large_initial_overlaps_are_refused_and_moderate_ones_run():
    r = 1e-3
    with pytest.raises(SceneError, match="particles 0 and 1 overlap by 0.5"):
        Simulation(position=[[0, 0, 0], [1.5 * r, 0, 0]], radius=r, particle_material="steel",
                   materials=[STEEL], gravity=(0, 0, 0))
    # a 2 % overlap (below the limit) pushes the spheres apart: elastic energy -> kinetic
    sim = Simulation(position=[[0, 0, 0], [1.98 * r, 0, 0]], radius=r, particle_material="steel",
                     materials=[STEEL], gravity=(0, 0, 0), tangential="none", courant=0.2)
    e0 = sim.energies()["elastic_normal"]
    sim.advance(2000)
    e = sim.energies()
    assert finite_state(sim)
    assert e["elastic_normal"] == 0.0
    # the stored elastic energy became kinetic energy, to the integrator's accuracy at C = 0.2
    assert e["kinetic_translational"] == pytest.approx(e0, rel=OVERLAP_RELEASE)
    assert sim.closure()[1] < HARD_CLOSURE


# ------------------------------------------------------------------ a blow-up keeps its file
def test_watchdog_stop_leaves_a_readable_dataset(tmp_path):
    toml = """
[simulation]
duration = 1e-4
courant = 1.0
gravity = [0.0, 0.0, 0.0]
[output]
samples = 50
frames = 5
[model]
tangential = "none"
[watchdog]
max_overlap_ratio = 0.05
[[materials]]
name = "glass"
density = 2500.0
young_modulus = 7.0e10
poisson_ratio = 0.22
[particles]
material = "glass"
radius = 0.001
position = [[-0.001001, 0.0, 0.0], [0.001001, 0.0, 0.0]]
velocity = [[60.0, 0.0, 0.0], [-60.0, 0.0, 0.0]]
"""
    from dem_core import run

    path = str(tmp_path / "blowup.nc")
    with pytest.raises(SimulationError, match="overlap runaway"):
        run(Scene.from_toml(toml), path, progress=False, log=lambda *a: None)
    ds = xr.open_dataset(path)
    assert ds.attrs["run_status"].startswith("failed: overlap runaway")
    assert ds.sizes["frame"] >= 2          # the first frame and the state where it stopped
    assert np.all(np.isfinite(ds["position"].values))
    # the last sample is the state it stopped in, energies recomputed from it (not left from an
    # earlier sample): the spheres still move, overlap, and touch in the last frame
    kt, en = ds["energy_kinetic_translational"].values, ds["energy_elastic_normal"].values
    v = ds["velocity"].values[-1]
    assert kt[-1] == pytest.approx(0.5 * float(np.sum(ds["mass"].values * np.sum(v * v, axis=1))), rel=RECOMPUTED)
    assert en[-1] > 0 and kt[-1] > 0
    assert float(ds["max_overlap_ratio"].values[-1]) > 0.05
    assert int(ds["contact_count"].values[-1]) == 1
