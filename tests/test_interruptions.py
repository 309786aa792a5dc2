"""Datasets that survive anything short of a power cut: SIGINT, SIGTERM and SIGKILL at a
random instant of a running ``grainlab run`` (one trial each here; ``python
tests/interrupt_trials.py --trials 20`` runs more), and a disk that fills up mid-run."""
import errno
import os
import signal

import pytest

import interrupt_trials as T


def test_a_signal_at_a_random_instant_leaves_every_completed_sample_and_frame(tmp_path):
    counts = T.run_trials(str(tmp_path), 1, seed=7, log=lambda *a: None)
    assert all(c["passed"] == c["trials"] for c in counts.values()), counts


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


def test_the_command_line_says_the_disk_is_full_in_one_line(tmp_path, monkeypatch, capsys):
    from dem_core import parts as P
    from dem_core.errors import OutputError
    from grainlab.cli import main

    def full(path, write, sync=False):
        raise OutputError(f"cannot write {path}: the disk is full (0 bytes free in {os.path.dirname(path)})")

    monkeypatch.setattr(P, "atomic", full)
    scene = str(tmp_path / "trial.toml")
    with open(scene, "w") as fh:
        fh.write(T.SCENE)
    rc = main(["run", scene, "-o", str(tmp_path / "x.nc"), "-q"])
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("grainlab run:")]
    assert rc == 2 and len(lines) == 1 and "the disk is full" in lines[0] and "Traceback" not in err
    assert signal.getsignal(signal.SIGTERM) is not None
