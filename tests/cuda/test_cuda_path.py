"""The CUDA backend (``simulation.device = "cuda"``) against the CPU path and the closed-form
benchmarks, on Numba's CUDA simulator: Chung & Ooi Tests 1-4, a pour with walls, friction and
rolling friction (positions, every ledger term, the closure residual, the contact record and a
checkpoint), the watchdog's stop, tables that grow instead of truncating, and (where the CUDA
toolkit's NVVM is installed) every kernel compiled for an H100."""
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest

pytest.importorskip("numba_cuda")

from paths import REPO, SCENES  # noqa: E402
from tolerances import CUDA_AGREEMENT, FLOOR  # noqa: E402

POUR = ["particles.generate.count=200", "particles.generate.upper=[0.012,0.012,0.05]",
        "box.upper=[0.012,0.012,0.05]", "simulation.threads=1", "simulation.courant=0.2"]


def _rel(a, b):
    return abs(a - b) / max(abs(a), abs(b), FLOOR)


@pytest.fixture(scope="module")
def settled():
    """A 200-sphere pour run on the CPU until the spheres pile up on the floor (about 90
    sphere-sphere and 30 wall contacts, most of them sliding): its checkpoint."""
    from dem_core.checkpoint import checkpoint
    from dem_core.scene import Scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Scene.from_toml(str(SCENES / "pour.toml"), overrides=POUR + ["simulation.device=cpu"]).build()
        sim.advance(8000)
    return checkpoint(sim)


def _continue(ck, device, steps=40, chunks=4, rebuild=False):
    from dem_core.checkpoint import restore
    from dem_core.scene import Scene

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        sim = Scene.from_toml(str(SCENES / "pour.toml"), overrides=POUR + [f"simulation.device={device}"]).build()
        restore(sim, ck)
        e0 = sim.energies()
        for k in range(chunks):
            sim.advance(steps // chunks, record=k == chunks - 1)
            if rebuild:
                sim._cuda.rebuild()
    return sim, e0


@pytest.fixture(scope="module")
def pair(settled):
    return _continue(settled, "cpu"), _continue(settled, "cuda")


def test_pour_with_walls_friction_and_rolling_agrees_with_the_cpu(pair):
    (cpu, e0_cpu), (gpu, e0_gpu) = pair
    assert gpu.device == "cuda" and cpu.device == "cpu"
    a, b = cpu.energies(), gpu.energies()
    # the state is a real test: contacts between spheres and with walls, sliding, rebuilds
    assert a["contacts"] > 50 and a["wall_contacts"] > 10 and a["sliding_contacts"] > 20
    assert gpu.rebuilds == cpu.rebuilds and gpu._cuda.rebuilds >= 1
    for key in ("contacts", "wall_contacts", "sliding_contacts"):
        assert a[key] == b[key], key
    for key, value in a.items():
        if isinstance(value, float) and np.isfinite(value):
            assert _rel(value, b[key]) <= CUDA_AGREEMENT, (key, value, b[key])
    sa, sb = cpu.state_by_id(), gpu.state_by_id()
    r = float(sa["radius"].min())
    assert np.abs(sa["position"] - sb["position"]).max() <= CUDA_AGREEMENT * r
    v = np.abs(sa["velocity"]).max()
    assert np.abs(sa["velocity"] - sb["velocity"]).max() <= CUDA_AGREEMENT * v
    np.testing.assert_allclose(sb["dissipation"], sa["dissipation"], rtol=CUDA_AGREEMENT,
                               atol=CUDA_AGREEMENT * float(np.abs(sa["dissipation"]).max()))
    np.testing.assert_allclose(gpu.W.force, cpu.W.force, rtol=CUDA_AGREEMENT,
                               atol=CUDA_AGREEMENT * float(np.abs(cpu.W.force).max()))
    ra, rb = cpu.closure(e0=e0_cpu), gpu.closure(e0=e0_gpu)
    assert abs(ra[0] - rb[0]) <= CUDA_AGREEMENT * max(abs(a["work_boundary"]), a["dissipated_normal_damping"])
    assert rb[1] < 1e-3          # and it closes (the pour's closure at C = 0.2 over these steps)


def test_contact_record_and_checkpoint_come_back_from_the_device(pair):
    from dem_core.checkpoint import checkpoint

    (cpu, _), (gpu, _) = pair
    ca, cb = cpu.contacts(), gpu.contacts()
    ka = np.lexsort((ca["j"], ca["i"]))
    kb = np.lexsort((cb["j"], cb["i"]))
    np.testing.assert_array_equal(ca["i"][ka], cb["i"][kb])
    np.testing.assert_array_equal(ca["j"][ka], cb["j"][kb])
    np.testing.assert_array_equal(ca["sliding"][ka], cb["sliding"][kb])
    scale = float(np.abs(ca["force_normal"]).max())
    np.testing.assert_allclose(cb["force_normal"][kb], ca["force_normal"][ka], rtol=0, atol=CUDA_AGREEMENT * scale)
    np.testing.assert_allclose(cb["force_tangential"][kb], ca["force_tangential"][ka], rtol=0,
                               atol=CUDA_AGREEMENT * scale)
    pa, pb = checkpoint(cpu), checkpoint(gpu)
    for key in ("pair_key", "wall_pair_key"):
        np.testing.assert_array_equal(np.unique(pa[key], axis=0), np.unique(pb[key], axis=0))
    hist = np.abs(pa["pair_history"]).max()
    oa, ob = np.lexsort(pa["pair_key"].T[::-1]), np.lexsort(pb["pair_key"].T[::-1])
    np.testing.assert_allclose(pb["pair_history"][ob], pa["pair_history"][oa], rtol=0, atol=CUDA_AGREEMENT * hist)


def test_tables_that_overflow_grow_instead_of_truncating(settled, monkeypatch):
    """Row and cell capacities of 1 (far below the radius-ratio bound): every build overflows,
    the device grows its tables and builds again, and the run is the one with room to spare."""
    import dem_core.cuda.backend as backend

    monkeypatch.setattr(backend, "capacities", lambda *a, **k: (1, 1))
    small, _ = _continue(settled, "cuda", steps=8, chunks=2, rebuild=True)
    monkeypatch.undo()
    roomy, _ = _continue(settled, "cuda", steps=8, chunks=2, rebuild=True)
    assert small._cuda.grows >= 2 and small._cuda.cap > 1 and roomy._cuda.grows == 0
    np.testing.assert_array_equal(small.P.position, roomy.P.position)


def test_the_watchdog_stops_a_device_run_at_the_step_and_particles_of_the_cpu(monkeypatch):
    """Two spheres driven into each other at 40 m/s with an overlap limit of 1 %: both paths stop
    at the same step naming the same pair, with the state of the step that fired."""
    from dem_core.errors import SimulationError
    from dem_core.scenes.impacts import two_sphere_impact

    out = {}
    for device in ("cpu", "cuda"):
        monkeypatch.setenv("GRAINLAB_DEVICE", device)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = two_sphere_impact("glass", 1e-3, 40.0, courant=0.2)
            sim.limits[0] = 0.01
            with pytest.raises(SimulationError) as err:
                sim.advance(400)
        out[device] = (sim.step, err.value.particles, str(err.value).split(":")[0], sim.P.position.copy())
    assert out["cuda"][:3] == out["cpu"][:3]
    np.testing.assert_array_equal(out["cuda"][3], out["cpu"][3])


def test_chung_and_ooi_tests_1_to_4_pass_on_the_cuda_path(monkeypatch):
    """The four particle-level benchmarks of ``grainlab verify`` (Hertz two spheres and sphere on
    wall, restitution, an oblique impact with friction) and its sliding- and rolling-friction
    ledger cases through the CUDA path: every row passes with the CPU path's tolerances and
    measures what the CPU path measures."""
    from lab.verification.common import T3_SPEED
    from lab.verification.impacts import hertz_sphere_wall, hertz_two_spheres, oblique_impact, restitution
    from lab.verification.ledger import rolling_friction, sliding_friction

    cases = [lambda: hertz_two_spheres("glass", 0.2), lambda: hertz_sphere_wall("al_alloy", 0.2),
             lambda: restitution("al_oxide", 0.6, T3_SPEED, 0.2), lambda: oblique_impact(30.0, 0.2),
             # the ledger's closed forms: sliding friction mu F_n s, rolling friction's stop time
             lambda: sliding_friction(0.2), lambda: rolling_friction(0.2)]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for case in cases:
            monkeypatch.setenv("GRAINLAB_DEVICE", "cpu")
            on_cpu = case().checks
            monkeypatch.setenv("GRAINLAB_DEVICE", "cuda")
            on_gpu = case().checks
            for a, b in zip(on_cpu, on_gpu):
                assert b.passed, (b.case, b.quantity, b.error, b.tolerance)
                assert _rel(a.measured, b.measured) <= CUDA_AGREEMENT, (b.case, b.quantity)


def _nvvm_available() -> bool:
    if os.environ.get("GRAINLAB_SKIP_PTX"):
        return False
    try:
        import importlib.util
        return importlib.util.find_spec("nvidia.cuda_nvcc") is not None or bool(os.environ.get("CUDA_HOME"))
    except ModuleNotFoundError:
        return False


@pytest.mark.skipif(not _nvvm_available(), reason="needs the CUDA toolkit's NVVM (pip install \"numba-cuda[cu12]\")")
def test_every_kernel_compiles_for_an_h100():
    """The simulator runs the kernels as Python; this compiles each one, with the leaf laws it
    calls, to PTX for compute capability 9.0 (``python -m lab.cuda_compile``), no GPU needed."""
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_ENABLE_CUDASIM"}
    res = subprocess.run([sys.executable, "-m", "lab.cuda_compile", "--cc", "9.0"], cwd=REPO, env=env,
                         capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    assert "13 kernels" in res.stdout, res.stdout
