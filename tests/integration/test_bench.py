"""Smoke test of the throughput benchmark harness (structure only, no timing assertions)."""
import json
import os

import numpy as np
import pytest

from lab import bench
from dem_core.scenes.generate import lattice_pack


def _state_file(path, n=300, seed=3):
    """A small state file of the reference form: a loose lattice of the paper's spheres."""
    side, lid = 0.020, 0.012
    pos, _r = lattice_pack(n, bench.RADIUS, [0, 0, 0], [side, side, lid], seed=seed, gap=0.002)
    rng = np.random.default_rng(seed)
    vel = rng.normal(0.0, 0.01, (n, 3))
    spin = rng.normal(0.0, 1.0, (n, 3))
    with open(path, "w") as fh:
        fh.write(f"# smoke packing in a closed box 0<x,y<{side} m, 0<z<{lid} m\n")
        fh.write(f"# radius {bench.RADIUS} m\n")
        fh.write("x,y,z,vx,vy,vz,wx,wy,wz\n")
        for row in np.hstack([pos, vel, spin]):
            fh.write(",".join(f"{v:.9g}" for v in row) + "\n")
    return path


def test_tiling_keeps_the_packing_and_its_box(tmp_path):
    st = bench.load_state(str(_state_file(tmp_path / "s.csv", n=200)))
    assert st["box"] == pytest.approx((0.020, 0.020, 0.012))
    shift = bench.tile_state(st, 2, 3, "shift")
    assert shift["position"].shape == (1200, 3)
    assert shift["box"] == pytest.approx((0.040, 0.060, 0.012))
    assert np.allclose(shift["position"][:200], st["position"])
    assert np.allclose(shift["position"][200:400] - st["position"], [0.0, 0.020, 0.0])
    assert np.allclose(shift["velocity"][200:400], st["velocity"])
    assert shift["seam_contacts"] == 0
    mirror = bench.tile_state(st, 2, 3)                       # the default: mirror images
    assert mirror["box"] == pytest.approx(shift["box"])
    assert np.allclose(mirror["position"][:200], st["position"])
    # copy (0, 1) is reflected in y: y -> 2 Ly - y, vy -> -vy, spin (-wx, wy, -wz)
    p, v, w = (mirror[k][200:400] for k in ("position", "velocity", "spin"))
    assert np.allclose(p[:, 1], 0.040 - st["position"][:, 1]) and np.allclose(p[:, [0, 2]], st["position"][:, [0, 2]])
    assert np.allclose(v * [1, -1, 1], st["velocity"]) and np.allclose(w * [-1, 1, -1], st["spin"])
    # copy (1, 0) is reflected in x
    p = mirror["position"][600:800]
    assert np.allclose(p[:, 0], 0.040 - st["position"][:, 0])
    for big in (shift, mirror):
        assert np.all((big["position"][:, :2] > 0) & (big["position"][:, :2] < np.array(big["box"][:2])))
    assert bench.tiles_for(100000, 11700) == (3, 3)


def test_harness_output_structure(tmp_path):
    path = _state_file(tmp_path / "smoke.csv")
    proto = bench.Protocol(warmup=5, repeats=2, steps=10, split_blocks=1, split_steps=3,
                           rebuild_repeats=1, sample_repeats=2, max_retries=0)
    opts = bench.BenchOptions(states=[str(path)], tiled=[], threads=[1], ledger=["on", "off"],
                              compile_probe=False, protocol=proto, out_dir=str(tmp_path / "out"),
                              in_process=True, command="grainlab bench --smoke")
    out = bench.run_benchmark(opts, log=lambda msg: None)
    with open(tmp_path / "out" / "bench.json") as fh:
        data = json.load(fh)
    md = (tmp_path / "out" / "README.md").read_text()
    assert md.startswith("# grainlab throughput benchmark")
    assert "`grainlab bench --smoke`" in md
    for section in ("## Machine", "## Acceptance", "## Throughput", "## Time split", "## Scaling",
                    "## Memory", "## Compile time", "## Method"):
        assert section in md
    assert data["machine"]["numba"] and data["machine"]["numpy"] and data["machine"]["cpu_model"]
    (st,) = data["states"]
    assert st["particles"] == 300 and st["split_error"] is None
    assert set(st["configs"]) == {"t1-on", "t1-off"}
    for c in st["configs"].values():
        assert len(c["particle_steps_per_second"]["values"]) == 2
        assert c["particle_steps_per_second"]["median"] > 0
        assert c["contact_steps_per_second"]["median"] >= 0
        assert c["end"]["verlet_pairs_per_particle"] >= c["end"]["contacts_per_particle"] >= 0
        assert c["compile_seconds"] > 0
        assert set(c["split"]["passes"]) == set(bench.PASSES)
        assert c["split"]["advance_step_seconds"] > 0 and c["rebuild_seconds"]["median"] > 0
        # memory: the parts add up, and the particles' arrays are at least their positions,
        # velocities, spins, forces and torques (15 float64 per sphere)
        sb = c["solver_bytes"]
        assert sb["total"] == sum(sb[x] for x in ("P", "C", "WP", "W", "K")) and sb["P"] >= 300 * 15 * 8
    assert st["output"]["sample_seconds"] > 0 and st["output"]["frame_seconds"] > 0
    row = bench._split_table(st, "t1-on", data["output_cadence"])
    assert row["forces"] > 0 and {"ledger", "integration", "detection", "output"} <= set(row)
    assert out["summary"]["scaling"] == {}
    # a worker the busy machine could not host is reported, not silently dropped
    st["not_measured"] = [{"threads": 2, "configs": ["t2-on"], "reason": "other processes used 2 CPUs"}]
    assert "not measured: other processes used 2 CPUs" in bench.render_markdown(data)


def test_settled_copies_are_timed_and_compared_apart(tmp_path):
    """--settle: copies of the reference packings advanced first, scaled among themselves."""
    path = _state_file(tmp_path / "dense_11700.csv")        # stands in for the reference file
    proto = bench.Protocol(warmup=5, repeats=2, steps=10, split_blocks=1, split_steps=3,
                           rebuild_repeats=1, sample_repeats=2, max_retries=0, output=False)
    opts = bench.BenchOptions(states=[str(path)], tiled=[1200], settle=20, threads=[1],
                              ledger=["on", "off"], particle_energy_split=False,
                              compile_probe=False, protocol=proto, out_dir=str(tmp_path / "out"),
                              in_process=True, command="grainlab bench --smoke")
    out = bench.run_benchmark(opts, log=lambda msg: None)
    assert [s["name"] for s in out["states"]] == [
        "dense_11700", "dense_11700_mirror2x2", "dense_11700_settled20",
        "dense_11700_settled20_mirror2x2"]
    assert [s["settled"] for s in out["states"]] == [None, None, 20, 20]
    assert all(set(s["configs"]) == {"t1-on", "t1-off"} for s in out["states"])
    summ = out["summary"]
    # the raw scaling ignores the settled copies; the settled scaling uses only them
    assert [n for n, _c in summ["scaling"]["t1-on"]["points"]] == [300, 1200]
    assert [n for n, _c in summ["scaling_settled"]["t1-on"]["points"]] == [300, 1200]
    raw = {s["name"]: s["configs"]["t1-on"]["ns_per_particle_step"] for s in out["states"]}
    costs = [c for _n, c in summ["scaling_settled"]["t1-on"]["points"]]
    assert costs == [raw["dense_11700_settled20"], raw["dense_11700_settled20_mirror2x2"]]
    assert summ["scaling_settled_ratio"] == pytest.approx(max(costs) / min(costs))
    md = (tmp_path / "out" / "README.md").read_text()
    assert "settled 20 steps first" in md
    # a settled copy is the file advanced by the benchmark's own law, nothing else
    st = bench.load_state(str(path))
    direct = bench.build_simulation(st, threads=1, ledger="off")
    direct.advance(20)
    settled = bench.settle_state(st, 20)
    assert np.array_equal(settled["position"], direct.state_by_id()["position"])
    assert np.array_equal(settled["velocity"], direct.state_by_id()["velocity"])
    assert settled["settled"] == 20 and not np.array_equal(settled["position"], st["position"])


def test_pass_timing_restores_the_state(tmp_path):
    st = bench.load_state(str(_state_file(tmp_path / "s.csv", n=120)))
    sim = bench.build_simulation(st, threads=1, ledger="on")
    sim.advance(5)
    before = [a.copy() for tup in (sim.P, sim.C, sim.WP, sim.W, sim.K) for a in tup
              if isinstance(a, np.ndarray)]
    times = bench._time_passes(sim, 3)
    after = [a for tup in (sim.P, sim.C, sim.WP, sim.W, sim.K) for a in tup if isinstance(a, np.ndarray)]
    assert all(np.array_equal(x, y) for x, y in zip(before, after))
    assert all(len(v) == 3 for v in times.values())


def test_cli_registers_bench():
    import argparse

    from grainlab import _cmd_bench

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers(dest="command")
    _cmd_bench.register(sub)
    args = parser.parse_args(["bench", "--threads", "1", "--no-tiled", "--quick"])
    assert args.threads == [1] and args.no_tiled and args.quick
    assert _cmd_bench._command(args) == "grainlab bench --no-tiled --threads 1 --quick"
    assert _cmd_bench._command(parser.parse_args(["bench"])) == "grainlab bench"
    assert (_cmd_bench._command(parser.parse_args(["bench", "--settle", "0"]))
            == "grainlab bench --settle 0")


def test_cli_speed_vs_error_calls_the_study(monkeypatch, tmp_path):
    import argparse

    from lab import speed_error
    from grainlab import _cmd_bench

    seen = {}
    monkeypatch.setattr(speed_error, "run", lambda outdir, workers, command: seen.update(
        outdir=outdir, workers=workers, command=command))
    parser = argparse.ArgumentParser()
    _cmd_bench.register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["bench", "--speed-vs-error", "--workers", "2", "-o", str(tmp_path)])
    assert args.func(args) == 0
    assert seen == {"outdir": str(tmp_path), "workers": 2,
                    "command": f"grainlab bench --speed-vs-error --workers 2 --out {tmp_path}"}
    args = parser.parse_args(["bench", "--speed-vs-error", "--workers", "0"])
    assert args.func(args) == 2


def test_lockstep_times_each_tree_every_round_and_gives_the_ratio(monkeypatch):
    """Two trees alternate round after round (which goes first swaps each round); the ratio is
    the second tree's median over the first's."""
    from lab.bench import lockstep

    calls = []
    rates = {"old": iter([1.0e6, 3.0e6, 2.0e6]), "new": iter([2.0e6, 6.0e6, 4.0e6])}

    def fake(tree, state_file, **kw):
        calls.append(tree)
        return {"particles": 120, "rate": next(rates[tree])}

    monkeypatch.setattr(lockstep, "time_tree", fake)
    res = lockstep.lockstep({"before": "old", "after": "new"}, "s.csv", rounds=3, log=lambda *a: None)
    assert calls == ["old", "new", "new", "old", "old", "new"]
    assert res["before"]["median"] == 2.0e6 and res["after"]["median"] == 4.0e6 and res["ratio"] == 2.0
    res.update(state="s.csv", settings={"rounds": 3}, revision="before", this_revision="abc1234")
    text = lockstep.render(res)
    assert "this tree / before: 2.000" in text and "abc1234" in text


def test_in_process_ab_gives_the_per_round_speedup_and_its_quartiles(monkeypatch):
    """Both trees' wall times per round come back from one process; a round's speed-up is the
    first tree's time over the second's, and the report gives their median and quartiles."""
    import json
    import types

    from lab.bench import inprocess

    seen = {}

    def fake_run(cmd, cwd, env, capture_output, text):
        seen.update(env=env, argv=cmd[3:])
        out = {"particles": 100, "wall": [[2.0, 3.0, 4.0, 2.2], [1.0, 2.0, 2.0, 2.0]],
               "threads_ran": [2, 2], "same_state": True, "steps_done": [1400, 1400]}
        return types.SimpleNamespace(returncode=0, stdout=json.dumps(out) + "\n", stderr="")

    monkeypatch.setattr(inprocess.subprocess, "run", fake_run)
    res = inprocess.in_process("old", "new", "s.csv", threads=2, steps=300, rounds=4, repo=".")
    # the fresh process never reads or writes Numba's disk cache under borrowed package names
    assert seen["env"]["GRAINLAB_NO_CACHE"] == "1" and seen["env"]["NUMBA_NUM_THREADS"] == "2"
    assert res["speedups"] == [2.0, 1.5, 2.0, 1.1] and res["speedup"] == 1.75
    assert res["quartiles"] == pytest.approx([1.4, 2.0], rel=1e-12)
    assert res["rate_a"] == pytest.approx(100 * 300 / 2.6, rel=1e-12) and res["rate_b"] == 100 * 300 / 2.0
    res.update(state="s.csv", revision="abc1234", this_revision="def5678",
               settings={"rounds": 4, "steps": 300, "warmup": 200, "threads": 2, "ledger": "on"})
    text = inprocess.render(res)
    assert "median 1.750, quartiles 1.400 and 2.000" in text and "bit for bit: yes" in text


def test_a_tree_is_timed_in_its_own_process(tmp_path):
    """One real process of this checkout on a small packing: a positive rate of all its spheres."""
    from lab.bench import lockstep
    from paths import REPO

    state = _state_file(tmp_path / "s.csv", n=120)
    got = lockstep.time_tree(str(REPO), str(state), warmup=5, steps=20, repeats=1)
    assert got["particles"] == 120 and got["rate"] > 0


def _shear_dataset(path, kind="shear_box", checkpoint=True):
    """A stand-in for a complete shear-box run: the attributes ``lab.bench.shear_threads`` reads."""
    import json

    import netCDF4

    with netCDF4.Dataset(path, "w") as d:
        d.setncatts({"scene_kind": kind, "title": "stand-in", "n_particle": 11700, "shear_dt": 1.0e-7,
                     "shear_speed": 0.03, "target_displacement": 0.003, "threads": 2,
                     "scene_toml": "[protocol]\nshear_samples = 1000\n",
                     "summary": json.dumps({"coordination_number": 4.9, "porosity": 0.41,
                                            "shear_seconds": 3600.0})})
        if checkpoint:
            d.createGroup("checkpoint")
    return path


def test_shear_state_bench_alternates_and_projects_the_shear_time(tmp_path):
    """``--shear``: thread counts alternate round by round (the order swapping each round); the
    medians, the speed-up over the first count and the shear phase projected from them (its
    steps over the median rate) are what the stand-in processes measured."""
    from lab.bench import shear_threads

    data = _shear_dataset(tmp_path / "run.nc")
    rates = {1: iter([200.0, 100.0, 300.0]), 2: iter([400.0, 360.0, 500.0])}
    calls, folders = [], set()

    def fake(scene_file, dataset, threads, facts, steps, work):
        calls.append(threads)
        folders.add(work)
        with open(scene_file) as fh:
            assert "shear_samples = 1000" in fh.read()       # the run's own scene
        return {"threads": threads, "steps": steps, "solver_seconds": 1.0,
                "steps_per_s": next(rates[threads]), "threading_layer": "omp"}

    out = shear_threads.run(data, threads=[1, 2], rounds=3, steps=500, log=lambda *a: None, timer=fake)
    assert calls == [1, 2, 2, 1, 1, 2]
    assert len(folders) == 1 and not any(os.path.exists(f) for f in folders)   # removed afterwards
    one, two = out["results"]["1"], out["results"]["2"]
    assert one["median"] == 200.0 and two["median"] == 400.0 and two["speedup"] == 2.0
    assert out["facts"]["shear_steps"] == 1_000_000           # 3 mm at 30 mm/s and dt = 1e-7 s
    assert abs(one["projected_shear_minutes"] - 1_000_000 / 200.0 / 60.0) < 1e-9
    assert one["particle_steps_per_s"] == 200.0 * 11700
    text = shear_threads.render(out, "grainlab bench --shear run.nc")
    assert "| 2 (omp) | 400.0 | 4.68 | 2.00 | 41.7 |" in text and "60.0 min" in text


def test_shear_state_bench_runs_the_first_steps_at_the_runs_sample_interval(tmp_path):
    """One process runs ``steps`` shear steps (the displacement they cover at the run's speed
    and dt) with the run's samples per step, from its consolidated sample; a dataset that is no
    shear-box run, or has no consolidated sample, is refused by name."""
    import pytest

    from lab.bench import shear_threads

    facts = shear_threads.dataset_facts(_shear_dataset(tmp_path / "run.nc"))
    args = shear_threads.run_arguments("scene.toml", "run.nc", "o.nc", 2, facts, 20000)
    sets = dict(a.split("=", 1) for a in args[args.index("--set"):] if "=" in a)
    assert abs(float(sets["protocol.target_displacement"]) - 20000 * 0.03 * 1e-7) < 1e-15
    assert sets["protocol.shear_samples"] == "20"            # 1000 samples per 1e6 steps
    assert args[:2] == ["run", "scene.toml"] and args[args.index("--threads") + 1] == "2"
    assert args[args.index("--from") + 1].endswith("run.nc")
    import netCDF4

    broken = _shear_dataset(tmp_path / "broken.nc")
    with netCDF4.Dataset(broken, "a") as d:
        d.setncattr("scene_toml", "[protocol\n")
    for bad in (broken, _shear_dataset(tmp_path / "pour.nc", kind="pour"),
                _shear_dataset(tmp_path / "nock.nc", checkpoint=False)):
        with pytest.raises(ValueError, match=bad.name):
            shear_threads.dataset_facts(bad)
