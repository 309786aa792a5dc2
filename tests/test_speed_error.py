"""The speed-against-error study on a tiny shear box (two Courant numbers, one model)."""
import json
import os

from test_sweep import TINY  # the sweep tests' tiny shear scene


def test_speed_vs_error_study_writes_table_plot_and_recommendation(tmp_path):
    from dem_core.speed_error import run

    out = str(tmp_path / "sve")
    rows = run(out, scene="demo", courants=(0.5, 0.25), models=("mindlin",), overrides=TINY,
               workers=1, progress=False, out=open(os.devnull, "w"))
    assert [r["courant"] for r in rows] == [0.5, 0.25]
    ref = [r for r in rows if r["reference"]]
    assert len(ref) == 1 and ref[0]["courant"] == 0.25 and ref[0]["tau_error"] == 0.0
    coarse = [r for r in rows if not r["reference"]][0]
    assert coarse["tau_error"] > 0 and coarse["closure"] > 0 and coarse["shear_seconds"] > 0
    # the closure residual is the integration error, small at both C. Its fall with dt is tested
    # where it is deterministic (test_solver: the pour's closure order); the two shear runs of
    # this 150-sphere box are different realizations whose residuals are set by a few impacts
    # (2.8e-5 to 2.1e-4 of the boundary work at C = 0.5 or 0.25, over two samples and two
    # kernels that differ only in rounding, falling with dt in two cases of four)
    assert 0 < ref[0]["closure"] < 1e-3 and coarse["closure"] < 1e-3
    for name in ("README.md", "speed_vs_error.png", "speed_vs_error.json"):
        assert os.path.getsize(os.path.join(out, name)) > 100
    data = json.load(open(os.path.join(out, "speed_vs_error.json")))
    rec = data["recommendation"]["mindlin"]
    # the finest coarse run sets the chaotic floor and is within it by construction
    assert rec["noise_floor"]["courant"] == 0.5 and rec["within_noise"] == 0.5
    assert rec["closure_only"] == 0.5
    # the table counts the shear steps only (the preparing case's file also holds its preparation)
    assert abs(coarse["steps"] - ref[0]["steps"] / 2) <= 1
    assert "grainlab bench --speed-vs-error" in open(os.path.join(out, "README.md")).read()
