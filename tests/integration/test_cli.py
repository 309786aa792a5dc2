"""The command line's exit statuses and messages for bad input (no simulation is compiled)."""
from grainlab.cli import main


def test_run_names_the_bad_field_and_exits_2(tmp_path, capsys):
    out = tmp_path / "x.nc"
    assert main(["run", "pour", "-o", str(out), "--set", "simulation.couran=0.1"]) == 2
    err = capsys.readouterr().err
    assert "grainlab run: invalid scene" in err and "simulation.couran" in err and "courant" in err
    assert main(["run", "no-such-scene", "-o", str(out)]) == 2
    assert "no scene file or preset named 'no-such-scene'" in capsys.readouterr().err
    assert main(["run", "pour", "-o", str(out), "--from", str(tmp_path / "a.nc")]) == 2
    assert "--from works with shear-box scenes only" in capsys.readouterr().err


def test_demo_reports_a_bad_override(tmp_path, capsys):
    assert main(["demo", "-o", str(tmp_path / "d"), "--set", "protocol.normal_stress=-1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("grainlab demo: invalid scene") and "protocol.normal_stress" in err


def test_a_folder_named_like_a_preset_is_not_taken_for_the_scene(tmp_path, monkeypatch, capsys):
    # `make demo` writes into demo/; running it again (or `grainlab run demo`) from that
    # directory must still find the packaged preset
    monkeypatch.chdir(tmp_path)
    (tmp_path / "demo").mkdir()
    assert main(["run", "demo", "-o", "x.nc", "--set", "simulation.couran=0.1"]) == 2
    assert "invalid scene" in capsys.readouterr().err
    assert main(["demo", "-o", "demo", "--set", "simulation.couran=0.1"]) == 2
    assert "grainlab demo: invalid scene" in capsys.readouterr().err
