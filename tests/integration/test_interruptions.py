"""Datasets that survive anything short of a power cut: SIGINT, SIGTERM and SIGKILL at a
random instant of a running ``grainlab run`` (one trial each here; ``python
tests/interrupt_trials.py --trials 20`` runs more), and a disk that fills up mid-run."""
import errno
import os

import pytest

import interrupt_trials as T


def test_a_signal_at_a_random_instant_leaves_every_completed_sample_and_frame(tmp_path):
    # the uninterrupted reference runs in this process, on the kernels the full-disk tests use too
    counts = T.run_trials(str(tmp_path), 1, seed=7, log=print,     # shown if the test fails
                          reference_in_process=True)
    assert all(c["passed"] == c["trials"] for c in counts.values()), counts
    assert all(c["finished_first"] == 0 for c in counts.values()), counts      # every one interrupted


def test_a_full_disk_stops_the_run_with_the_cause_and_keeps_what_was_written(tmp_path, monkeypatch):
    """The third frame's write and the consolidation fail with ENOSPC (as a full disk does):
    the run stops naming the file and the cause, and once there is space again the dataset
    opens with its first two frames and every sample before the failure."""
    from dem_core import Scene, run
    from dem_core import parts as P
    from dem_core.errors import OutputError
    from dem_core.output import open_run

    real = P.atomic
    state = {"frames": 0, "full": True}

    def full_disk(path, write, sync=False):
        name = os.path.basename(os.fspath(path))
        if state["full"] and (name.startswith("frame-") and state["frames"] >= 2 or name.endswith(".nc")
                              and not name.startswith(("frame-", "meta", "checkpoint"))):
            raise OutputError(f"cannot write {path}: {P.cause(OSError(errno.ENOSPC, 'No space left on device'), path)}")
        if name.startswith("frame-"):
            state["frames"] += 1
        return real(path, write, sync)

    monkeypatch.setattr(P, "atomic", full_disk)
    scene = str(tmp_path / "trial.toml")
    with open(scene, "w") as fh:
        fh.write(T.SCENE.replace("duration = 0.05", "duration = 0.01").replace("frames = 100", "frames = 5"))
    path = str(tmp_path / "full.nc")
    with pytest.raises(OutputError, match=r"frame-000002\.nc: the disk is full .* kept in .*full\.nc\.parts"):
        run(Scene.from_toml(scene), path, progress=False, log=lambda *a: None)
    assert not os.path.exists(path) and os.path.isdir(P.folder(path))
    state["full"] = False                              # space again: the parts open
    ds = open_run(path)
    assert ds.sizes["frame"] == 2 and ds.sizes["time"] >= 2
    assert ds.attrs["run_status"].startswith("failed: OutputError: cannot write") and "disk is full" in ds.attrs["run_status"]


def test_a_full_disk_under_the_time_log_stops_the_run_cleanly(tmp_path, monkeypatch, capsys):
    """The samples' log on a device that is full (/dev/full answers every write with ENOSPC)
    after 20 samples: one line from the command line (exit 3), and a dataset with those
    samples whose status says why."""
    from dem_core import parts as P
    from dem_core.output import open_run
    from grainlab.cli import main

    class FullAfter(P.TimeLog):
        def append(self, row):
            if self.count == 20:
                self.fh.close()
                self.fh = open("/dev/full", "ab", buffering=0)
            super().append(row)

    monkeypatch.setattr(P, "TimeLog", FullAfter)
    scene = str(tmp_path / "trial.toml")
    with open(scene, "w") as fh:
        fh.write(T.SCENE.replace("duration = 0.05", "duration = 0.01"))
    path = str(tmp_path / "x.nc")
    rc = main(["run", scene, "-o", path, "-q"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("grainlab run:")]
    assert rc == 3 and "Traceback" not in err
    assert len(lines) == 1 and "time sample 20" in lines[0] and "the disk is full" in lines[0]
    ds = open_run(path)
    assert ds.sizes["time"] == 20 and "the disk is full" in ds.attrs["run_status"]
    assert ds.attrs["gravity"].tolist() == [0.0, 0.0, -9.81]       # attributes keep their type
