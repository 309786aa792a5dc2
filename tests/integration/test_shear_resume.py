"""A shear run resumed from its last checkpoint (``run_shear_test(..., resume=True)``,
``grainlab run --resume``, a sweep's rerun): the tiny shear box of the sweep tests (150 spheres,
six shear frames) run once without a stop, and once stopped by Ctrl-C after its second shear
frame, resumed and killed (its parts left, as SIGKILL leaves them) after its fourth, and resumed
by the sweep's worker to the end; once more stopped while depositing, resumed and killed while
consolidating, and resumed to the end. The restore is exact (the solver's own arrays, the protocol's
state, the phase's schedule), so the resumed dataset equals the uninterrupted one bit for bit:
every sample, frame, contact and the checkpoint group."""
import json
import os
import shutil
import signal

import netCDF4
import numpy as np
import pytest

from dem_core import Scene, SceneError
from dem_core import parts as P
from dem_core.output.writer import RunWriter
from dem_core.protocols.shear_resume import GROUP, RESUMING, PrepCheckpoints, resume_point
from dem_core.protocols.shear_run import run_shear_test
from dem_core.runner import request_stop
from lab.sweep.worker import run_case
from small_runs import DEMO, TINY
from tolerances import SHEAR_CLOSURE

RESUME = TINY + ["protocol.frames=6"]         # a shear checkpoint at each of 6 shear frames
QUIET = {"progress": False, "log": lambda *a: None}


def scene(extra=()):
    return Scene.from_toml(DEMO, overrides=RESUME + list(extra))


def killed(self, status="complete"):
    """``RunWriter.close`` as SIGKILL leaves a run: nothing consolidated, the parts left."""
    self.closed = True
    self.log.close()
    P.release(self._lock)


def stop_after(monkeypatch, frames, samples, kill=False):
    """Ask for a stop (as Ctrl-C does) ``samples`` samples after the ``frames``-th shear frame of
    the next run; with ``kill``, the writer leaves its parts unconsolidated, as SIGKILL would."""
    seen = {"frames": 0, "after": 0}
    frame, sample = RunWriter.frame, RunWriter.sample

    def count_frame(self, phase="run"):
        seen["frames"] += phase == "shear"
        return frame(self, phase)

    def count_sample(self, phase="run", extra=None):
        if phase == "shear" and seen["frames"] >= frames:
            seen["after"] += 1
            if seen["after"] == samples:
                request_stop(signal.SIGINT)
        return sample(self, phase, extra)

    monkeypatch.setattr(RunWriter, "frame", count_frame)
    monkeypatch.setattr(RunWriter, "sample", count_sample)
    if kill:
        monkeypatch.setattr(RunWriter, "close", killed)


def contents(path):
    """Every variable of a dataset and of its groups, as stored."""
    out = {}
    with netCDF4.Dataset(path) as nc:
        nc.set_auto_mask(False)
        for where in [nc] + list(nc.groups.values()):
            for name, v in where.variables.items():
                out[name if where is nc else f"{where.name}/{name}"] = np.array(v[...])
        out["groups"] = sorted(nc.groups)
        out["attrs"] = {k: nc.getncattr(k) for k in nc.ncattrs()}
    return out


def shear_checkpoint(path):
    with netCDF4.Dataset(path) as nc:
        g = nc.groups[GROUP]
        return {k: g.getncattr(k) for k in ("n_time", "n_frame", "step")}, len(nc.dimensions["time"])


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("resume")
    whole, cut = str(d / "whole.nc"), str(d / "cut.nc")
    summary = run_shear_test(scene(), whole, **QUIET)
    with pytest.MonkeyPatch.context() as mp:                  # Ctrl-C after the 2nd shear frame
        stop_after(mp, frames=2, samples=3)
        with pytest.raises(KeyboardInterrupt):
            run_shear_test(scene(), cut, **QUIET)
    first, rows = shear_checkpoint(cut)
    stopped = str(d / "stopped.nc")
    shutil.copyfile(cut, stopped)                              # kept for the refusals
    lines = []
    with pytest.MonkeyPatch.context() as mp:                  # resumed, killed after the 4th
        stop_after(mp, frames=2, samples=2, kill=True)
        with pytest.raises(KeyboardInterrupt):
            run_shear_test(scene(), cut, resume=True, progress=False, log=lines.append)
    left = (os.path.exists(cut), os.path.isdir(P.folder(cut)))
    # a sweep run again: its worker resumes the case from the parts the kill left
    case = run_case({"name": "cut", "scene": DEMO, "overrides": RESUME, "output": cut, "threads": 1, "log": None})
    return {"whole": whole, "cut": cut, "stopped": stopped, "summary": summary, "first": first, "rows": rows,
            "lines": lines, "left": left, "case": case, "dir": d}


def test_the_interrupted_run_kept_a_shear_checkpoint_at_its_last_frame(runs):
    first, rows = runs["first"], runs["rows"]
    assert rows - first["n_time"] == 3             # the samples after it, dropped on resume
    with netCDF4.Dataset(runs["stopped"]) as nc:
        assert nc.getncattr("run_status").startswith("interrupted at step") and "phase shear" in nc.getncattr("run_status")
        assert first["n_frame"] == len(nc.dimensions["frame"])
        assert np.count_nonzero(nc["frame_phase"][:] == 2) == 2      # its two shear frames
        assert {"checkpoint", GROUP} <= set(nc.groups)
    line = [x for x in runs["lines"] if "resumed from the shear checkpoint" in x]
    assert len(line) == 1 and "bit for bit" in line[0] and "not bit for bit" not in line[0]
    assert runs["left"] == (False, True)           # the kill left only the parts


def test_the_resumed_run_equals_the_uninterrupted_one_bit_for_bit(runs):
    """Every time sample (shear stress, vertical strain, wall forces, energies, closure...), every
    frame and contact and the consolidation checkpoint, exactly; and the summary's numbers."""
    assert runs["case"]["status"] == "complete", runs["case"].get("traceback")
    a, b = contents(runs["whole"]), contents(runs["cut"])
    names = sorted(k for k in a if k not in ("groups", "attrs"))
    assert names == sorted(k for k in b if k not in ("groups", "attrs"))
    different = [k for k in names if not np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")]
    assert different == []
    for k in ("shear_stress", "vertical_strain", "wall_force", "energy_kinetic_translational", "closure_residual"):
        assert k in names
    assert a["groups"] == b["groups"] == ["checkpoint"]       # a complete run keeps no shear checkpoint
    assert "checkpoint/position" in names
    s0, s1 = json.loads(a["attrs"]["summary"]), json.loads(b["attrs"]["summary"])
    assert {k: v for k, v in s0.items() if "seconds" not in k} == {k: v for k, v in s1.items() if "seconds" not in k}
    assert b["attrs"]["run_status"] == "complete"
    assert len(json.loads(b["attrs"]["resumed_at_steps"])) == 2
    assert not os.path.exists(runs["cut"] + RESUMING) and not os.path.exists(P.folder(runs["cut"]))


def test_a_complete_run_is_only_reported(runs, capsys):
    from grainlab.cli import main

    before = os.stat(runs["whole"]).st_mtime_ns
    lines = []
    got = run_shear_test(scene(), runs["whole"], resume=True, progress=False, log=lines.append)
    assert got == json.loads(contents(runs["whole"])["attrs"]["summary"])
    assert lines == [f"{runs['whole']}: its run is complete; nothing to resume"]
    args = ["run", DEMO, "-o", runs["whole"], "--resume", "-q"] + [a for s in RESUME for a in ("--set", s)]
    assert main(args) == 0
    assert "its run is complete; nothing to resume" in capsys.readouterr().out
    assert os.stat(runs["whole"]).st_mtime_ns == before
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    assert "--resume" in capsys.readouterr().out


def test_resume_refuses_another_scenes_run_naming_what_differs(runs):
    point, _ = resume_point(scene(), runs["stopped"])
    assert point.ck["n_frame"] == runs["first"]["n_frame"]
    with pytest.raises(SceneError, match=r"shear checkpoint was written for other scene settings: "
                                         r"protocol\.shear_speed \(unset in the dataset, 0\.02 here\)"):
        run_shear_test(scene(["protocol.shear_speed=0.02"]), runs["stopped"], resume=True, **QUIET)
    with pytest.raises(SceneError, match=r"sample\.count \(150 in the dataset, 160 here\)"):
        run_shear_test(scene(["sample.count=160"]), runs["stopped"], resume=True, **QUIET)
    with pytest.raises(SceneError, match=r"complete run was written for other .*protocol\.frames \(6 in the dataset, 5 here\)"):
        run_shear_test(scene(["protocol.frames=5"]), runs["whole"], resume=True, **QUIET)
    assert resume_point(scene(), str(runs["dir"] / "none.nc")) == (None, f"no dataset {runs['dir'] / 'none.nc'}")
    assert contents(runs["stopped"])["attrs"]["run_status"].startswith("interrupted")   # untouched


def test_a_resume_that_cannot_be_exact_still_finishes_the_run(runs, monkeypatch):
    """Another thread count changes the solver's layout: the resume goes through the portable
    restore (particles renumbered, lists rebuilt: another summation order), says so, and runs
    to the end with the same schedule: the same time rows; the ledger still closes."""
    import dem_core.checkpoint as C

    monkeypatch.setattr(C, "restore_exact", lambda sim, st: False)
    out = str(runs["dir"] / "portable.nc")
    shutil.copyfile(runs["stopped"], out)
    lines = []
    s = run_shear_test(scene(), out, resume=True, progress=False, log=lines.append)
    assert any("not bit for bit" in x for x in lines)
    a, b = contents(runs["whole"]), contents(out)
    for k in ("time", "step", "phase", "frame_time"):
        assert np.array_equal(a[k], b[k])
    assert s["shear_closure_relative_to_work"] < SHEAR_CLOSURE
    # why the exact state is stored: the other summation order alone, amplified by the flow's
    # rearrangements, moved the shear stress by 1.9 % of its peak by the end (measured)
    assert not np.array_equal(a["shear_stress"], b["shear_stress"])


# ------------------------------------------------------------------ stopped while preparing
def stop_in_preparation(monkeypatch, phase, checkpoints, samples, kill=False):
    """A preparation checkpoint every third sample; ask for a stop ``samples`` samples of
    ``phase`` after its ``checkpoints``-th checkpoint (with ``kill``, leave the parts)."""
    seen = {"writes": 0, "after": 0}
    write, sample = PrepCheckpoints.write, RunWriter.sample

    def counting_write(self):
        seen["writes"] += self.test.phase == phase
        return write(self)

    def count_sample(self, ph="run", extra=None):
        if ph == phase and seen["writes"] >= checkpoints:
            seen["after"] += 1
            if seen["after"] == samples:
                request_stop(signal.SIGINT)
        return sample(self, ph, extra)

    monkeypatch.setattr(PrepCheckpoints, "due", lambda self: self.samples % 3 == 0)
    monkeypatch.setattr(PrepCheckpoints, "write", counting_write)
    monkeypatch.setattr(RunWriter, "sample", count_sample)
    if kill:
        monkeypatch.setattr(RunWriter, "close", killed)
    return seen


@pytest.fixture(scope="module")
def prep_runs(runs):
    """Stopped by Ctrl-C while depositing, resumed and killed while consolidating, resumed to
    the end: against the uninterrupted run of ``runs``."""
    cut = str(runs["dir"] / "prep.nc")
    with pytest.MonkeyPatch.context() as mp:
        stop_in_preparation(mp, "deposition", checkpoints=3, samples=2)
        with pytest.raises(KeyboardInterrupt):
            run_shear_test(scene(), cut, **QUIET)
    with netCDF4.Dataset(cut) as nc:
        stopped = {"status": nc.getncattr("run_status"), "groups": sorted(nc.groups),
                   "phase": json.loads(nc.groups[GROUP].getncattr("protocol"))["phase"],
                   "n_time": int(nc.groups[GROUP].getncattr("n_time")), "rows": len(nc.dimensions["time"])}
    lines = []
    with pytest.MonkeyPatch.context() as mp:
        stop_in_preparation(mp, "consolidation", checkpoints=2, samples=2, kill=True)
        with pytest.raises(KeyboardInterrupt):
            run_shear_test(scene(), cut, resume=True, progress=False, log=lines.append)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(PrepCheckpoints, "due", lambda self: self.samples % 3 == 0)
        run_shear_test(scene(), cut, resume=True, progress=False, log=lines.append)
    return {"cut": cut, "stopped": stopped, "lines": lines}


def test_a_run_stopped_while_preparing_kept_a_checkpoint_of_that_phase(prep_runs):
    st = prep_runs["stopped"]
    assert st["status"].startswith("interrupted at step") and "phase deposition" in st["status"]
    assert st["groups"] == [GROUP] and st["phase"] == "deposition"     # no consolidated sample yet
    assert st["rows"] - st["n_time"] == 2          # the samples after the checkpoint, dropped on resume
    for phase in ("deposition", "consolidation"):
        line = [x for x in prep_runs["lines"] if x.startswith(f"{phase} resumed from the shear checkpoint")]
        assert len(line) == 1 and "bit for bit" in line[0] and "not bit for bit" not in line[0], prep_runs["lines"]


def test_a_run_resumed_in_deposition_and_consolidation_equals_the_uninterrupted_one(runs, prep_runs):
    """Every sample, frame, contact and the consolidation checkpoint, bit for bit: the restored
    contact table keeps the preparation friction, the consolidation its count of good samples
    and its servo, and each resumed phase asks its stop condition of the checkpointed sample
    first, as the uninterrupted run did."""
    a, b = contents(runs["whole"]), contents(prep_runs["cut"])
    names = sorted(k for k in a if k not in ("groups", "attrs"))
    assert names == sorted(k for k in b if k not in ("groups", "attrs"))
    assert [k for k in names if not np.array_equal(a[k], b[k], equal_nan=a[k].dtype.kind == "f")] == []
    assert b["groups"] == ["checkpoint"] and b["attrs"]["run_status"] == "complete"
    assert len(json.loads(b["attrs"]["resumed_at_steps"])) == 2
    s0, s1 = json.loads(a["attrs"]["summary"]), json.loads(b["attrs"]["summary"])
    assert {k: v for k, v in s0.items() if "seconds" not in k} == {k: v for k, v in s1.items() if "seconds" not in k}
