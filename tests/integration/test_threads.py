"""Thread counts: ``simulation.threads = "auto"`` and the choice of Numba's threading layer.

Whether a second thread pays is measured by ``grainlab bench --threading`` (a benchmark, not a
test); here the rule built from those figures, and the layer choice itself, are under test."""
import os
import subprocess
import sys

import pytest

from dem_core import threads as th
from dem_core.errors import SceneError
from tolerances import SUBSET_EDGE

CLEAN_ENV = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING")}


def test_auto_follows_the_measured_rule(monkeypatch):
    monkeypatch.setattr(th, "usable_cores", lambda: 4)
    monkeypatch.setattr(th, "launch_layer", lambda: "omp")
    per = th.MIN_PARTICLES_PER_THREAD["omp"]
    assert th.choose_threads("auto", per - 1).threads == 1
    assert th.choose_threads("auto", 2 * per).threads == 2
    assert th.choose_threads("auto", 100 * per).threads == 4          # never more than the cores
    monkeypatch.setattr(th, "launch_layer", lambda: "tbb")
    small = th.choose_threads("auto", 2 * per)
    assert small.threads == 1 and "'tbb'" in small.reason             # a slow layer: one thread
    monkeypatch.setattr(th, "launch_layer", lambda: "some-new-layer")
    assert th.choose_threads("auto", 2 * per).threads == 1            # unmeasured: as the slowest


def test_auto_on_one_core_never_starts_the_thread_pool(monkeypatch):
    monkeypatch.setattr(th, "usable_cores", lambda: 1)
    monkeypatch.setattr(th, "launch_layer", lambda: pytest.fail("the layer was started"))
    assert th.choose_threads("auto", 10 ** 6).threads == 1


def test_numbers_are_capped_and_bad_values_refused(monkeypatch):
    monkeypatch.setattr(th, "usable_cores", lambda: 2)
    capped = th.choose_threads(64, 1000)
    assert capped.threads == 2 and "64" in capped.reason and "2 core" in capped.reason
    assert th.choose_threads(1, 1000).threads == 1
    for bad in (0, -3, 1.5, "many", True, None):
        with pytest.raises(SceneError, match="simulation.threads"):
            th.choose_threads(bad, 1000)


def test_scene_and_cli_accept_auto():
    from dem_core.scene import Scene
    from grainlab.cli import threads_arg

    toml = ('[simulation]\nthreads = "auto"\n[[materials]]\nname = "g"\ndensity = 2500.0\n'
            'young_modulus = 7e10\npoisson_ratio = 0.22\n[particles]\nmaterial = "g"\nradius = 0.001\n'
            'position = [[0.0, 0.0, 0.0]]\n')
    assert Scene.from_toml(toml).data["simulation"]["threads"] == "auto"
    with pytest.raises(SceneError, match="simulation.threads"):
        Scene.from_toml(toml.replace('"auto"', '"many"'))
    assert threads_arg("auto") == "auto" and threads_arg("3") == 3


def _auto_in_subprocess(sizes, env):
    """``choose_threads("auto", n)`` in a fresh process (the threading layer is launched there)."""
    code = ("import dem_core\n"
            "from dem_core.threads import choose_threads, threading_layer\n"
            f"for n in {list(sizes)!r}:\n"
            "    c = choose_threads('auto', n)\n"
            "    print(n, c.threads, threading_layer(), '|', c.reason)")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, env=env)
    rows = {}
    for line in res.stdout.strip().splitlines():
        head, reason = line.split(" | ", 1)
        n, threads, layer = head.split()
        rows[int(n)] = (int(threads), layer, reason)
    return rows


@pytest.mark.skipif(th.available_cores() < 2, reason="needs two cores")
def test_auto_picks_one_thread_on_a_slow_layer_and_names_it():
    env = dict(CLEAN_ENV, NUMBA_THREADING_LAYER="workqueue", NUMBA_NUM_THREADS="2")
    per = th.MIN_PARTICLES_PER_THREAD["workqueue"]
    rows = _auto_in_subprocess([50, 2 * per], env)
    assert rows[50][:2] == (1, "workqueue") and "'workqueue'" in rows[50][2]
    assert rows[2 * per][0] == 2


@pytest.mark.skipif(th.available_cores() < 2, reason="needs two cores")
def test_auto_runs_on_openmp_when_it_loads_even_with_tbb_installed():
    """Numba's own order would take TBB where a TBB runtime is installed; grainlab's takes OpenMP."""
    pytest.importorskip("numba.np.ufunc.omppool")
    env = dict(CLEAN_ENV, NUMBA_NUM_THREADS="2")
    per = th.MIN_PARTICLES_PER_THREAD["omp"]
    rows = _auto_in_subprocess([per, 2 * per], env)
    assert rows[per][:2] == (1, "omp") and rows[2 * per][:2] == (2, "omp")


def test_threading_bench_columns_crossover_and_verdict():
    """The benchmark's pieces (its figures come from ``grainlab bench --threading``)."""
    import numpy as np

    from lab import bench_threads as bt

    rng = np.random.default_rng(1)
    n = 2000
    pos = rng.uniform([0.001, 0.001, 0.001], [0.059, 0.059, 0.02], (n, 3))
    state = {"name": "s", "position": pos, "radius": np.full(n, 0.001), "velocity": np.zeros((n, 3)),
             "spin": np.zeros((n, 3)), "box": (0.06, 0.06, 0.021)}
    col = bt.subset_state(state, 500)
    a, b, _ = col["box"]
    assert abs(len(col["position"]) - 500) <= 10 and a == b
    assert np.all(col["position"][:, :2] + 0.001 <= a + SUBSET_EDGE)            # whole spheres inside
    rows = [{"n": 100, "mps_1": 4.0, "mps_2": 2.0, "auto_threads": 1},
            {"n": 400, "mps_1": 4.0, "mps_2": 4.4, "auto_threads": 2},
            {"n": 800, "mps_1": 4.0, "mps_2": 3.9, "auto_threads": 2},    # one dip above: not yet paying
            {"n": 1600, "mps_1": 4.0, "mps_2": 7.0, "auto_threads": 2}]
    for r in rows:
        r["speedup_2"] = r["mps_2"] / r["mps_1"]
    res = {"rows": rows}
    bt._verdicts(res)
    assert res["crossover"] == 1600 and res["ok"]                         # auto at 800 is 2.5 % slower: within 10 %
    rows[0]["auto_threads"] = 2                                           # auto on 2 threads at half speed
    bt._verdicts(res)
    assert not res["ok"] and not rows[0]["ok"]
    assert bt.crossover([{"n": 100, "speedup_2": 0.5}]) is None
    assert bt.region_cost(threads=1, batches=2, per_batch=10) > 0
