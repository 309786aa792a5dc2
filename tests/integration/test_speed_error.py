"""The speed-against-error study on a tiny shear box (two seeds, two Courant numbers, one model)."""
import json
import math
import os

import numpy as np
import pytest

from small_runs import TINY  # the sweep tests' tiny shear scene
from tolerances import ROUND_OFF, TINY_SHEAR_CLOSURE


def test_speed_vs_error_study_compares_ensembles_with_their_spread(tmp_path):
    from lab.speed_error import run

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
