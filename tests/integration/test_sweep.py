"""Parameter studies on Dask (lab.sweep, grainlab sweep, grainlab report DIR, lab.speed_error).

One real 4-case sweep of a tiny shear box (150 spheres, one prepared sample) runs on a
LocalCluster of 2 worker processes (module fixture); the failure/resume and existing-scheduler
tests extend a copy of it by new cases, so only a few extra shear runs (seconds each) are paid.
The speed-against-error study, a sweep of its own, runs its cases on the same workers, whose
kernels are compiled by then.
"""
import functools
import json
import math
import os
import shutil
import socket
import subprocess
import sys

import netCDF4
import numpy as np
import pytest

pytest.importorskip("distributed")

from dem_core.errors import SceneError  # noqa: E402
from lab.sweep import (case_name, dataset_status, dimension_names, local_cluster,  # noqa: E402
                       plan_sweep, preset, read_manifest, run_sweep, split_values)
from grainlab.cli import main  # noqa: E402
from small_runs import TINY  # noqa: E402
from tolerances import ROUND_OFF, SHEAR_START_WORK, TINY_CLOSURE, TINY_SHEAR_CLOSURE  # noqa: E402


BASE_VARY = ["interactions.0.friction=0.1,0.3", "simulation.courant=0.3,0.25"]
NAMES = ["friction-0.1__courant-0.3", "friction-0.1__courant-0.25",
         "friction-0.3__courant-0.3", "friction-0.3__courant-0.25"]
BIN = os.path.dirname(sys.executable)


def _args(vary, out, workers=2):
    a = ["sweep", "demo", "-o", str(out), "--workers", str(workers), "--threads-per-case", "1", "--interval", "60"]
    for v in vary:
        a += ["--vary", v]
    for s in TINY:
        a += ["--set", s]
    return a


def _attrs(path):
    with netCDF4.Dataset(path) as nc:
        return {k: nc.getncattr(k) for k in nc.ncattrs()}, list(nc.groups)


def _phases(path):
    with netCDF4.Dataset(path) as nc:
        names = json.loads(nc.getncattr("phase_names"))
        return sorted({names[int(p)] for p in np.unique(nc["phase"][:])})


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 worker processes (one case, one Numba thread each), as a sweep builds it."""
    from distributed import Client

    cluster = local_cluster(2, threads_per_case=1)
    c = Client(cluster)
    yield c
    c.close()
    cluster.close()


@pytest.fixture(scope="module")
def base(tmp_path_factory, client):
    """The 4-case sweep: friction x Courant number, one prepared sample."""
    out = tmp_path_factory.mktemp("sweep") / "base"
    plan = plan_sweep("demo", BASE_VARY, overrides=TINY)
    man = run_sweep(plan, out, client=client, progress=False)
    return out, man


def _copy(base_dir, dest):
    shutil.copytree(base_dir, dest)
    return dest


# ------------------------------------------------------------------ planning (no runs)
def test_plan_names_groups_and_presets():
    assert split_values("0.1,0.3") == ["0.1", "0.3"]
    assert split_values("[1, 2],[3, 4],'a,b'") == ["[1, 2]", "[3, 4]", "'a,b'"]
    assert dimension_names(["interactions.0.friction", "interactions.1.friction", "model.tangential"]) == [
        "0_friction", "1_friction", "tangential"]
    assert case_name(["tangential", "courant"], ["coulomb", 1.0]) == "tangential-coulomb__courant-1.0"
    assert case_name(["file"], ["a b/c"]) == "file-a_b_c"
    # product: the seed shapes the sample (two groups); friction and C do not (sample.preparation_friction)
    plan = plan_sweep("demo", ["interactions.0.friction=0.1,0.3", "sample.seed=1,2"], overrides=TINY)
    assert [c.name for c in plan.cases] == ["friction-0.1__seed-1", "friction-0.1__seed-2",
                                            "friction-0.3__seed-1", "friction-0.3__seed-2"]
    groups = plan.groups()
    assert sorted(map(sorted, groups.values())) == [["friction-0.1__seed-1", "friction-0.3__seed-1"],
                                                    ["friction-0.1__seed-2", "friction-0.3__seed-2"]]
    assert [c.prepares for c in plan.cases] == [True, True, False, False]
    assert plan.case("friction-0.3__seed-2").seed == "friction-0.1__seed-2"
    # the names do not depend on the order of the values, and --force-prepare prepares every case
    again = plan_sweep("demo", ["interactions.0.friction=0.3,0.1", "sample.seed=2,1"], overrides=TINY,
                       force_prepare=True)
    assert sorted(c.name for c in again.cases) == sorted(c.name for c in plan.cases)
    assert all(c.prepares and c.seed is None for c in again.cases)
    # zip pairs the values; unequal lengths are an error
    z = plan_sweep("demo", ['model.tangential=mindlin,"coulomb"', "simulation.courant=0.1,0.2"], zip=True,
                   overrides=TINY)
    assert [c.name for c in z.cases] == ["tangential-mindlin__courant-0.1", "tangential-coulomb__courant-0.2"]
    assert len(z.groups()) == 1
    with pytest.raises(SceneError, match="same length"):
        plan_sweep("demo", ["model.tangential=mindlin,coulomb", "simulation.courant=0.1"], zip=True)
    with pytest.raises(SceneError, match="shear-box scenes"):
        plan_sweep("pour", ["simulation.courant=0.1,0.2"])
    with pytest.raises(SceneError, match="repeated"):
        plan_sweep("demo", ["simulation.courant=0.1,0.10"])
    # an invalid scene is kept as a failed case, not an exception for the whole sweep
    bad = plan_sweep("demo", ["protocol.frames=2,two"], overrides=TINY)
    assert bad.cases[0].error is None and "SceneError" in bad.cases[1].error
    # the presets: the friction study prepares one sample per friction (at that friction, no
    # tangential dashpot, half the shear rate); the Courant study one sample for all four cases
    pf = preset("poly-friction", reduced=True)
    p = plan_sweep(pf["scene"], pf["vary"], zip=pf["zip"], overrides=pf["overrides"])
    assert [c.values["interactions.0.friction"] for c in p.cases] == [0.1, 0.3, 0.5, 0.7, 0.9]
    assert [c.values["sample.preparation_friction"] for c in p.cases] == [0.1, 0.3, 0.5, 0.7, 0.9]
    assert len(p.groups()) == 5 and p.cases[0].scene_data["sample"]["count"] == 3000
    assert p.cases[0].scene_data["interactions"][0]["tangential_damping"] == 0.0
    assert p.cases[0].scene_data["protocol"]["max_inertial_number"] == 5e-4
    mc = preset("model-courant")
    p = plan_sweep(mc["scene"], mc["vary"], overrides=mc["overrides"])
    assert [c.name for c in p.cases] == ["tangential-mindlin__courant-1.0", "tangential-mindlin__courant-0.1",
                                         "tangential-coulomb_paper__courant-1.0",
                                         "tangential-coulomb_paper__courant-0.1"]
    assert len(p.groups()) == 1 and p.cases[0].scene_data["sample"]["count"] == 11700
    assert p.cases[0].scene_data["simulation"]["time_step_rule"] == "paper"


# ------------------------------------------------------------------ the 4-case sweep
def test_sweep_runs_every_case_and_prepares_once(base, client):
    out, returned = base
    # worker processes, one task and one Numba thread each
    assert set(client.run(lambda: os.environ.get("NUMBA_NUM_THREADS")).values()) == {"1"}
    assert set(client.nthreads().values()) == {1} and len(set(client.run(os.getpid).values())) == 2
    man = read_manifest(out)
    assert man["cases"] == returned["cases"]
    assert [c["name"] for c in man["cases"]] == NAMES
    assert [v["key"] for v in man["varied"]] == ["interactions.0.friction", "simulation.courant"]
    assert man["varied"][0]["values"] == [0.1, 0.3] and man["varied"][1]["values"] == [0.3, 0.25]
    assert man["counts"] == {"pending": 0, "running": 0, "complete": 4, "failed": 0}
    assert man["workers"] == 2 and man["scheduler"] == "client"
    keys = {c["preparation_key"] for c in man["cases"]}
    assert len(keys) == 1 and len(man["groups"]) == 1
    first = NAMES[0]
    for c in man["cases"]:
        path = os.path.join(out, c["output"])
        assert c["status"] == "complete" and c["error"] is None and c["wall_seconds"] > 0
        assert c["values"]["interactions.0.friction"] in (0.1, 0.3)
        attrs, groups = _attrs(path)
        assert attrs["run_status"] == "complete" and attrs["preparation_key"] in keys
        assert c["summary"]["peak_stress_ratio"] > 0
        if c["name"] == first:      # prepared: deposition + consolidation + checkpoint
            assert c["prepares"] and "seeded_from" not in attrs and groups == ["checkpoint"]
            assert _phases(path) == ["consolidation", "deposition", "shear"]
        else:                       # started from the first case's checkpoint, shearing only
            assert not c["prepares"] and c["seeded_from"] == first
            assert attrs["seeded_from"] == os.path.join(str(out), first + ".nc") and groups == []
            assert "deposition" not in _phases(path)
        assert os.path.getsize(os.path.join(out, c["log"])) > 0
    # the friction and Courant number of each case reached its run
    for c in man["cases"]:
        attrs, _ = _attrs(os.path.join(out, c["output"]))
        assert attrs["shear_courant"] == pytest.approx(c["values"]["simulation.courant"])
    # a seeded case shears much faster than the preparing one
    w = {c["name"]: c["wall_seconds"] for c in man["cases"]}
    assert max(w[n] for n in NAMES[1:]) < w[first]


def test_combined_dataset_and_report(base, tmp_path):
    from postprocess.sweep_report import combine_sweep, unstack_cases

    out, _ = base
    comb = combine_sweep(out, points=101)
    assert comb["shear_stress"].dims == ("u", "friction", "courant")
    assert comb.sizes["friction"] == 2 and comb.sizes["courant"] == 2
    assert sorted(comb["friction"].values.tolist()) == [0.1, 0.3]
    assert np.all(np.isfinite(comb["shear_stress"].values))
    # the energies count from the start of shearing; the work grows with u in every case
    W = comb["energy_work_boundary"].transpose("friction", "courant", "u").values
    assert np.all(np.abs(W[..., 0]) < SHEAR_START_WORK * W[..., -1]) and np.all(W[..., -1] > 0)
    assert np.all(comb["closure_residual_max_relative"].values < TINY_CLOSURE)
    flat = combine_sweep(out, points=101, unstack=False)
    assert flat.sizes["case"] == 4 and list(flat["case"].values) == NAMES
    assert flat["prepared"].values.tolist() == [1, 0, 0, 0]
    # the dissipation as an effective friction coefficient, D / (sigma_n A u), from the case's file
    import energy
    import xarray as xr

    with xr.open_dataset(os.path.join(out, NAMES[0] + ".nc")) as ds:
        D = energy.balance(ds, "shear").summary["dissipation"]
        plane = (float(ds.attrs["normal_stress_target"]) * float(ds.attrs["area_A0"])
                 * float(np.nanmax(ds["shear_displacement"].values)))
    assert float(flat["dissipation_normalised"].values[0]) == pytest.approx(D / plane, rel=ROUND_OFF)
    assert np.all((flat["sliding_fraction"].values >= 0) & (flat["sliding_fraction"].values <= 1))
    # a one-key sweep: the key's values become the dimension
    one = flat.isel(case=[0, 2]).drop_vars("courant")
    one.attrs["varied_dimensions"] = '["friction"]'
    one = unstack_cases(one)
    assert one["shear_stress"].dims == ("friction", "u") and one["friction"].values.tolist() == [0.1, 0.3]
    # the command line: a sweep folder gives one report with every case
    rep = tmp_path / "report"
    assert main(["report", str(out), "-o", str(rep), "--dpi", "60"]) == 0
    text = (rep / "README.md").read_text()
    assert "grainlab report " + str(out) in text
    for n in NAMES:
        assert f"| `{n}` |" in text
    assert "not drawn" not in text
    for png in ("sweep_shear.png", "sweep_energy.png", "sweep_dissipation_shares.png",
                f"sweep_force_network_{NAMES[0]}.png", f"sweep_force_network_{NAMES[-1]}.png"):
        assert (rep / png).stat().st_size > 5_000
    assert "## Force networks (paper Fig. 16)" in text and "| D/(σ_n A u) |" in text
    assert (rep / "sweep_combined.nc").is_file()
    # a folder that is not a sweep is refused
    assert main(["report", str(tmp_path), "-o", str(tmp_path / "r2")]) == 2


# ------------------------------------------------------------------ failures and resuming
def test_failure_is_contained_and_rerun_resumes(base, client, tmp_path):
    out = _copy(base[0], tmp_path / "sweep")
    vary = ["interactions.0.friction=0.1,0.3,0.5", "simulation.courant=0.3,0.25"]
    plan = plan_sweep("demo", vary, overrides=TINY)
    failing = "friction-0.5__courant-0.25"

    def flaky(spec):
        if spec["name"] == failing:
            raise RuntimeError("injected failure")
        from lab.sweep import run_case

        return run_case(spec)

    # an incomplete file (a run that stopped) must be redone too
    stopped = os.path.join(out, NAMES[3] + ".nc")
    with netCDF4.Dataset(stopped, "a") as nc:
        nc.setncattr("run_status", "interrupted at step 10 (phase shear)")
    before = {n: os.path.getmtime(os.path.join(out, n + ".nc")) for n in NAMES}
    man = run_sweep(plan, out, client=client, runner=flaky, progress=False)
    st = {c["name"]: c for c in man["cases"]}
    assert st[failing]["status"] == "failed" and st[failing]["error"] == "RuntimeError: injected failure"
    assert "injected failure" in st[failing]["traceback"]
    assert st["friction-0.5__courant-0.3"]["status"] == "complete"
    assert st[NAMES[3]]["status"] == "complete" and not st[NAMES[3]]["reused"]
    for n in NAMES[:3]:
        assert st[n]["status"] == "complete" and st[n]["reused"]
        assert os.path.getmtime(os.path.join(out, n + ".nc")) == before[n]   # not rewritten
    assert dataset_status(os.path.join(out, NAMES[3] + ".nc"))[0]
    on_disk = read_manifest(out)
    assert on_disk["counts"] == {"pending": 0, "running": 0, "complete": 5, "failed": 1}
    # the combined data of a sweep with a hole: the failed case is NaN in the friction x C grid
    from postprocess.sweep_report import combine_sweep

    comb = combine_sweep(out, points=51)
    assert dict(comb["stress_ratio_peak"].sizes) == {"friction": 3, "courant": 2}
    hole = comb["stress_ratio_peak"].sel(friction=0.5, courant=0.25)
    assert np.isnan(float(hole)) and np.isfinite(float(comb["stress_ratio_peak"].sel(friction=0.5, courant=0.3)))
    comb.to_netcdf(tmp_path / "combined.nc")
    # rerun the same sweep: only the failed case runs, from the prepared sample
    t_mid = {c["name"]: c["finished"] for c in on_disk["cases"]}
    man = run_sweep(plan, out, client=client, progress=False)
    st = {c["name"]: c for c in man["cases"]}
    assert all(c["status"] == "complete" for c in man["cases"])
    assert st[failing]["attempts"] == 2 and not st[failing]["reused"] and "traceback" not in st[failing]
    assert [n for n, c in st.items() if not c["reused"]] == [failing]
    assert all(st[n]["finished"] == t_mid[n] for n in st if n != failing)
    attrs, _ = _attrs(os.path.join(out, failing + ".nc"))
    assert attrs["run_status"] == "complete" and attrs["seeded_from"].endswith(NAMES[0] + ".nc")


# ------------------------------------------------------------------ the speed-against-error study
def test_speed_vs_error_study_compares_ensembles_with_their_spread(client, tmp_path, monkeypatch):
    """The study on the tiny box: two seeds, two Courant numbers, one model. Its sweep is given
    this module's client (the LocalCluster it starts without one is the sweep's own, which
    test_failed_preparation_fails_its_group runs)."""
    import lab.sweep
    from lab.speed_error import run

    monkeypatch.setattr(lab.sweep, "run_sweep", functools.partial(lab.sweep.run_sweep, client=client))
    out = str(tmp_path / "sve")
    rows = run(out, scene="demo", courants=(0.5, 0.25), models=("mindlin",), seeds=(7, 8), overrides=TINY,
               workers=1, progress=False, out=open(os.devnull, "w"))
    assert [r["courant"] for r in rows] == [0.5, 0.25] and all(r["seeds"] == 2 for r in rows)
    ref = [r for r in rows if r["reference"]]
    assert len(ref) == 1 and ref[0]["courant"] == 0.25 and ref[0]["tau_deviation"] == 0.0
    coarse = [r for r in rows if not r["reference"]][0]
    assert coarse["tau_deviation"] > 0 and coarse["shear_seconds"] > 0
    # two independently prepared samples differ: the spread is the scatter between them
    assert coarse["tau_spread"] > 0 and coarse["ev_spread"] > 0 and coarse["peak_spread"] > 0
    data = json.load(open(os.path.join(out, "speed_vs_error.json")))
    peaks = [s["peak_stress_ratio"] for s in data["per_seed"] if s["courant"] == 0.25]
    assert len(peaks) == 2
    assert coarse["peak_spread"] == pytest.approx(abs(peaks[0] - peaks[1]) / math.sqrt(2), rel=ROUND_OFF)
    coarse_peaks = [s["peak_stress_ratio"] for s in data["per_seed"] if s["courant"] == 0.5]
    assert coarse["peak_deviation"] == pytest.approx(abs(np.mean(coarse_peaks) - np.mean(peaks)), rel=ROUND_OFF)
    # the verdict is the stated rule, recomputed here
    expect = (coarse["tau_deviation"] <= coarse["tau_spread"] and coarse["ev_deviation"] <= coarse["ev_spread"]
              and coarse["peak_deviation"] <= coarse["peak_spread"] and coarse["closure"] < 0.01)
    assert coarse["acceptable"] is expect
    rec = data["recommendation"]["mindlin"]
    assert rec["within_spread"] == (0.5 if expect else None) and rec["seeds"] == 2
    # the closure residual is the integration error, small at both C (its fall with dt is tested
    # where it is deterministic: test_solver, the pour's closure order)
    assert 0 < ref[0]["closure"] < TINY_SHEAR_CLOSURE and coarse["closure"] < TINY_SHEAR_CLOSURE
    assert rec["closure_only"] == 0.5
    # the table counts the shear steps only (the preparing case's file also holds its preparation)
    assert abs(coarse["steps"] - ref[0]["steps"] / 2) <= 1
    for name in ("README.md", "speed_vs_error.png", "speed_vs_error_curves.png", "speed_vs_error.json"):
        assert os.path.getsize(os.path.join(out, name)) > 100
    assert "grainlab bench --speed-vs-error" in open(os.path.join(out, "README.md")).read()


def test_the_study_refuses_a_single_seed(tmp_path):
    from lab.speed_error import run

    with pytest.raises(ValueError, match="at least two seeds"):
        run(str(tmp_path), seeds=(7,), out=open(os.devnull, "w"))


def test_failed_preparation_fails_its_group(tmp_path, capsys):
    """A preparing case that fails (a real error inside the run, on the sweep's own LocalCluster,
    through the command line) fails the cases that wait for its checkpoint, with the reason."""
    out = tmp_path / "bad"
    rc = main(_args(["protocol.normal_stress=-1", "interactions.0.friction=0.1,0.3"], out, workers=1))
    assert rc == 1
    err = capsys.readouterr().err
    man = read_manifest(out)
    st = {c["name"]: c for c in man["cases"]}
    first, second = "normal_stress--1__friction-0.1", "normal_stress--1__friction-0.3"
    assert man["scheduler"] == "LocalCluster" and man["workers"] == 1
    assert st[first]["status"] == "failed" and "protocol.normal_stress" in st[first]["error"]
    assert "SceneError" in st[first]["traceback"]
    assert st[second]["status"] == "failed" and st[second]["attempts"] == 0
    assert st[second]["error"].startswith(f"preparation case {first} failed: SceneError")
    assert f"failed: {second}: preparation case {first} failed" in err
    assert not os.path.exists(out / (second + ".nc"))


# ------------------------------------------------------------------ an existing scheduler
def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_existing_scheduler_on_loopback(base, tmp_path):
    from distributed import Client

    out = _copy(base[0], tmp_path / "sweep")
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    logs = open(tmp_path / "dask.log", "w")
    sched = subprocess.Popen([os.path.join(BIN, "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
                              "--no-dashboard"], stdout=logs, stderr=subprocess.STDOUT, env=env)
    worker = None
    try:
        worker = subprocess.Popen([os.path.join(BIN, "dask"), "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                                   "--nworkers", "1", "--no-dashboard", "--name", "by-hand"],
                                  stdout=logs, stderr=subprocess.STDOUT, env=env, cwd=str(tmp_path))
        with Client(addr, timeout="60s") as c:
            c.wait_for_workers(1, timeout=90)
            waddr = list(c.scheduler_info()["workers"])[0]
        rc = main(_args(["interactions.0.friction=0.1,0.3,0.2", "simulation.courant=0.3"], out)
                  + ["--scheduler", addr])
        assert rc == 0
        man = read_manifest(out)
        st = {c["name"]: c for c in man["cases"]}
        assert man["scheduler"] == addr and man["workers"] == 1
        new = st["friction-0.2__courant-0.3"]
        assert new["status"] == "complete" and not new["reused"] and new["worker"] == waddr
        assert st[NAMES[0]]["reused"] and st[NAMES[2]]["reused"]
        assert _attrs(os.path.join(out, new["output"]))[0]["run_status"] == "complete"
        # the scheduler and its worker are still up (the sweep does not own them): shut them down
        with Client(addr, timeout="30s") as c:
            assert len(c.scheduler_info()["workers"]) == 1
            c.shutdown()
        assert (sched.wait(timeout=60), worker.wait(timeout=60)) == (0, 0)
    finally:
        for p in (worker, sched):
            if p is not None and p.poll() is None:
                p.terminate()
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        logs.close()
