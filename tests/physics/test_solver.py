"""Solver-level properties: neighbour lists, history carry-over, conservation laws, errors."""
import os

import numba
import numpy as np
import pytest

from dem_core import Interaction, Material, SceneError, Simulation, SimulationError, box_walls
from dem_core.scenes.generate import lattice_pack
from naive import brute_force_pairs
from tolerances import (CARRIED_OVER, CLOSURE_GAS, CLOSURE_ORDER, CLOSURE_POUR, MOMENTUM, POSITION_ROUND_OFF,
                        REBUILD_LEDGER, REBUILD_POSITION, ROUND_OFF, SHARES, SPRING_RESIDUE_FLOOR, THREADS_FORCE,
                        THREADS_LEDGER)

GLASS = Material("glass", 2500.0, 5.0e7, 0.25)
STEEL = Material("steel", 7800.0, 2.0e11, 0.3)


def gas(n=200, mu=0.0, e=None, mur=0.0, courant=0.1, gravity=0.0, seed=1, speed=0.5, box=0.016,
        tangential="mindlin", **kw):
    rng = np.random.default_rng(seed)
    r = rng.uniform(1.0e-3, 1.2e-3, n)
    pos, r = lattice_pack(n, r, [0, 0, 0], [box, box, 0.03], seed=seed)
    v = rng.normal(0.0, speed, (n, 3))
    its = [Interaction(("glass", "glass"), friction=mu, rolling_friction=mur, restitution=e),
           Interaction(("glass", "steel"), friction=mu, rolling_friction=mur, restitution=e)]
    return Simulation(position=pos, radius=r, particle_material="glass", materials=[GLASS, STEEL],
                      walls=box_walls([0, 0, 0], [box, box, 0.03], "steel"), interactions=its,
                      velocity=v, courant=courant, gravity=(0, 0, gravity), tangential=tangential, **kw)


def test_verlet_list_equals_brute_force_pairs():
    sim = gas(n=150)
    for _ in range(3):
        sim.advance(200)
        P, C = sim.P, sim.C
        rows = np.repeat(np.arange(P.position.shape[0]), np.diff(C.row_start))
        listed = set(zip(rows.tolist(), C.pair_j[: C.row_start[-1]].astype(int).tolist()))
        # between builds the particles moved by at most `moved` since the list was built, so the
        # list holds every pair closer than skin - 2 moved and none farther than skin + 2 moved
        moved = float(np.max(np.linalg.norm(P.position - P.ref_position, axis=1)))
        assert 2 * moved < sim.skin
        assert brute_force_pairs(P.position, P.radius, sim.skin - 2 * moved) <= listed
        assert listed <= brute_force_pairs(P.position, P.radius, sim.skin + 2 * moved)
        # every pair that touches now must be in the list (the list stays valid between builds)
        touching = brute_force_pairs(P.position, P.radius, 0.0)
        assert touching <= listed


def test_fresh_build_equals_brute_force():
    sim = gas(n=120)
    sim._rebuild()
    P, C = sim.P, sim.C
    rows = np.repeat(np.arange(P.position.shape[0]), np.diff(C.row_start))
    listed = set(zip(rows.tolist(), C.pair_j[: C.row_start[-1]].astype(int).tolist()))
    assert listed == brute_force_pairs(P.position, P.radius, sim.skin)


def test_history_carried_over_rebuild_equals_no_rebuild():
    """Forcing extra rebuilds (renumbering + history transfer) must not change the physics."""
    a = gas(n=120, mu=0.3, e=0.6, seed=3)
    b = gas(n=120, mu=0.3, e=0.6, seed=3)
    for _ in range(40):
        a.advance(25)
        b.advance(25)
        b._rebuild()
    sa, sb = a.state_by_id(), b.state_by_id()
    # rebuild order changes the summation order of forces, so compare to round-off growth
    assert np.allclose(sa["position"], sb["position"], rtol=0, atol=REBUILD_POSITION)
    ea, eb = a.energies(), b.energies()
    assert ea["dissipated_sliding_friction"] == pytest.approx(eb["dissipated_sliding_friction"], rel=REBUILD_LEDGER)


def test_momentum_conserved_without_walls_and_gravity():
    rng = np.random.default_rng(5)
    pos, r = lattice_pack(100, 1e-3, [0, 0, 0], [0.02, 0.02, 0.02], seed=5, gap=0.01)
    v = rng.normal(0, 0.3, (100, 3))
    sim = Simulation(position=pos, radius=r, particle_material="glass", materials=[GLASS],
                     interactions=[Interaction(friction=0.4, restitution=0.7, rolling_friction=1e-5)],
                     velocity=v, gravity=(0, 0, 0), courant=0.2)
    p0 = (sim.P.mass[:, None] * sim.P.velocity).sum(axis=0)
    most = 0
    for _ in range(30):
        sim.advance(100)
        most = max(most, sim.energies()["contacts"])
    assert most > 0          # collisions did happen
    p1 = (sim.P.mass[:, None] * sim.P.velocity).sum(axis=0)
    scale = (sim.P.mass[:, None] * np.abs(v)).sum()
    assert np.all(np.abs(p1 - p0) <= MOMENTUM * scale)


@pytest.mark.parametrize("kw", [dict(), dict(e=0.5), dict(mu=0.3), dict(mu=0.3, e=0.5, mur=2e-5),
                                dict(mu=0.3, e=0.5, tangential="coulomb")],
                         ids=["elastic", "damped", "mindlin", "all", "coulomb"])
def test_closure_residual_is_second_order(kw):
    residuals = []
    for courant in (0.1, 0.05):
        sim = gas(n=200, courant=courant, gravity=-9.81, **kw)
        sim.advance(int(0.02 / sim.dt))
        residual, rel = sim.closure()
        e = sim.energies()
        diss = sum(v for k, v in e.items() if k.startswith("dissipated"))
        residuals.append(abs(residual))
        assert rel < CLOSURE_GAS
    if kw:  # the undamped frictionless gas closes to round-off-like levels already
        order = np.log2(residuals[0] / residuals[1])
        assert order > CLOSURE_ORDER, f"closure residual order {order:.2f}"


def test_bad_input_is_named():
    pos = np.array([[0.0, 0, 0.005], [0.003, 0, 0.005]])
    with pytest.raises(SceneError, match="radius of particle 1"):
        Simulation(position=pos, radius=[1e-3, -1e-3], particle_material="glass", materials=[GLASS])
    with pytest.raises(SceneError, match="poisson_ratio"):
        Simulation(position=pos, radius=1e-3, particle_material="g",
                   materials=[Material("g", 2500, 1e9, 0.7)])
    with pytest.raises(SceneError, match="stability limit"):
        Simulation(position=pos, radius=1e-3, particle_material="glass", materials=[GLASS], courant=1.5)
    with pytest.raises(SceneError, match=r"lie outside the box its walls close .* particle ids \[1\]"):
        walls = box_walls([0, -0.01, 0], [0.002, 0.01, 0.01], "steel")
        Simulation(position=pos, radius=1e-3, particle_material="glass", materials=[GLASS, STEEL], walls=walls)
    with pytest.raises(SceneError, match="position of particle 0 is not finite"):
        Simulation(position=[[np.nan, 0, 0]], radius=1e-3, particle_material="glass", materials=[GLASS])


def test_watchdog_names_step_and_particles():
    # a 100 m/s impact of stiff glass spheres overlaps by ~8 % of the radius: past a 5 % limit
    hard = Material("hardglass", 2500.0, 7.0e10, 0.22)
    pos = [[-1.001e-3, 0, 0], [1.001e-3, 0, 0]]
    sim = Simulation(position=pos, radius=1e-3, particle_material="hardglass", materials=[hard],
                     velocity=[[50.0, 0, 0], [-50.0, 0, 0]], gravity=(0, 0, 0), courant=0.5,
                     max_overlap_ratio=0.05)
    with pytest.raises(SimulationError, match=r"overlap runaway at step \d+.*particle [01] and particle [01]") as err:
        sim.advance(1000)
    assert set(err.value.particles) == {0, 1}
    assert err.value.step is not None
    # and a speed limit names the fastest particle
    sim = Simulation(position=pos, radius=1e-3, particle_material="hardglass", materials=[hard],
                     velocity=[[0.0, 0, 0], [-50.0, 0, 0]], gravity=(0, 0, 0), max_speed=10.0)
    with pytest.raises(SimulationError, match=r"velocity runaway at step \d+ .*particle 1 moves at"):
        sim.advance(10)


def test_pour_closure_order_command_reports_second_order():
    """The closure-order table (grainlab verify --closure) on a shortened pour."""
    from lab.verification import closure_convergence

    rows = closure_convergence("pour", courants=(0.2, 0.1),
                               overrides=["simulation.duration=0.04", "particles.generate.count=300"])
    assert rows[1]["order"] > CLOSURE_ORDER
    assert rows[1]["residual_over_dissipation"] < CLOSURE_POUR


def test_friction_cannot_be_switched_on_without_a_compiled_law():
    sim = gas(n=20, mu=0.0)
    assert sim.spec.tangential == "none"
    with pytest.raises(SceneError, match=r"\(glass, glass\) cannot be switched on"):
        sim.set_friction("glass", "glass", 0.2)
    sim.set_friction("glass", "glass", 0.0)     # switching it off (or leaving it off) is fine


def test_switch_to_coulomb_books_the_spring_energy_and_keeps_the_closure():
    """Restoring a Mindlin checkpoint into a Coulomb-only simulation (the shear box's model
    switch): the springs' stored work leaves the state as released spring work, so every other
    term and the closure residual are unchanged."""
    from dem_core.checkpoint import checkpoint, restore

    old = gas(n=120, mu=0.3, e=0.6, seed=3, gravity=-9.81)
    old.advance(3000)
    before = old.energies()
    r_before, _ = old.closure(before)
    assert before["elastic_tangential"] != 0 and before["contacts"] > 0
    new = gas(n=120, mu=0.3, e=0.6, seed=3, gravity=-9.81, tangential="coulomb")
    restore(new, checkpoint(old))
    after = new.energies()
    assert after["elastic_tangential"] == 0.0
    assert after["tangential_spring_residue"] == pytest.approx(
        before["tangential_spring_residue"] + before["elastic_tangential"], rel=ROUND_OFF, abs=SPRING_RESIDUE_FLOOR)
    for k in ("kinetic_translational", "elastic_normal", "dissipated_sliding_friction", "work_boundary"):
        assert after[k] == pytest.approx(before[k], rel=ROUND_OFF)
    r_after, _ = new.closure(after)
    assert r_after == pytest.approx(r_before, rel=CARRIED_OVER, abs=ROUND_OFF * abs(before["elastic_tangential"]))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two Numba threads")
def test_two_threads_equal_one_thread():
    """Chunked parallel pass (private accumulators over each chunk's span, reduced in chunk
    order) against the serial pass: the same physics to round-off, the same ledger, and
    per-particle dissipation shares that still sum to the ledger's totals."""
    kw = dict(n=200, mu=0.3, e=0.6, mur=2e-5, gravity=-9.81, seed=4)
    one, two = gas(threads=1, **kw), gas(threads=2, **kw)
    assert two.K.chunk_lo.shape[0] == 2
    crossed = False
    for _ in range(8):
        one.advance(100)
        two.advance(100)
        # chunk 0 writes into chunk 1's particles through pairs across the boundary
        crossed |= bool(two.K.span_hi[0] > two.K.chunk_hi[0])
    assert crossed
    sa, sb = one.state_by_id(), two.state_by_id()
    assert np.allclose(sa["position"], sb["position"], rtol=0, atol=POSITION_ROUND_OFF)
    assert np.allclose(sa["force"], sb["force"], rtol=THREADS_FORCE, atol=ROUND_OFF * np.abs(sa["force"]).max())
    ea, eb = one.energies(), two.energies()
    assert ea["contacts"] == eb["contacts"] > 0
    for key in ("dissipated_normal_damping", "dissipated_tangential_damping",
                "dissipated_sliding_friction", "dissipated_rolling_friction", "work_boundary"):
        assert eb[key] == pytest.approx(ea[key], rel=THREADS_LEDGER), key
    for sim, e in ((one, ea), (two, eb)):
        shares = sim.state_by_id()["dissipation"].sum(axis=0)
        assert shares[0] == pytest.approx(e["dissipated_normal_damping"], rel=SHARES)
        assert shares[1] == pytest.approx(e["dissipated_tangential_damping"], rel=SHARES)
        assert shares[2] == pytest.approx(e["dissipated_sliding_friction"], rel=SHARES)


def test_numba_prefers_openmp_to_tbb_unless_told():
    """The threading layer is chosen, not fallen into: OpenMP first (TBB's region cost makes
    two threads slower than one on small scenes); a user's NUMBA_THREADING_LAYER stands."""
    import subprocess
    import sys

    code = ("import dem_core.solver, numba, numpy as np\n"
            "from numba import njit, prange\n"
            "@njit(parallel=True)\n"
            "def f(a):\n"
            "    for i in prange(a.size): a[i] += 1\n"
            "f(np.zeros(8)); print(numba.config.THREADING_LAYER_PRIORITY, numba.threading_layer())")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
    assert out.startswith("['omp', 'workqueue', 'tbb']")
    import numba.np.ufunc.omppool  # noqa: F401 - OpenMP is available here, so it is the one used
    assert out.split()[-1] == "omp"
    forced = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                            env=dict(env, NUMBA_THREADING_LAYER="workqueue")).stdout
    assert forced.split()[-1] == "workqueue"


def test_a_slow_threading_layer_is_named_in_a_warning():
    import subprocess
    import sys

    code = ("import warnings; warnings.simplefilter('always')\n"
            "from dem_core import Simulation, Material\n"
            "m = Material('g', 2500.0, 7e10, 0.22)\n"
            "s = Simulation(position=[[0, 0, 0], [0.003, 0, 0]], radius=0.001, particle_material='g', materials=[m],\n"
            "               gravity=(0, 0, 0), threads=2)\n"
            "print(s.threading_layer, len(s.warnings))")
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         env=dict(env, NUMBA_THREADING_LAYER="workqueue", NUMBA_NUM_THREADS="2"))
    assert res.stdout.split() == ["workqueue", "1"]
    assert "'workqueue' threading layer" in res.stderr and "NUMBA_THREADING_LAYER=omp" in res.stderr
