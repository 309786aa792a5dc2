"""Every bad input a clear error: a table of bad inputs through every subcommand.

Each row runs ``grainlab <cmd> ...`` (in this process, under an alarm: no row may hang) and
asserts the exit status, exactly one message line of the form ``grainlab <cmd>: ...`` that
contains the culprit, and no traceback. A second table checks the odd datasets that stopped
runs leave: ``report`` and ``vtk`` either work on them, saying what is missing, or refuse them
in one line.
"""
import os
import signal

import netCDF4
import pytest

from grainlab.cli import main
from paths import SCENES

OK_SCENE = """
[simulation]
duration = 2e-6
courant = 0.1
gravity = [0.0, 0.0, 0.0]
[output]
samples = 4
frames = 2
[[materials]]
name = "glass"
density = 2500.0
young_modulus = 7.0e10
poisson_ratio = 0.22
[[materials]]
name = "rigid"
rigid = true
[particles]
material = "glass"
radius = 0.001
position = [[0.003, 0.003, 0.003], [0.0055, 0.003, 0.003]]
[box]
lower = [0.0, 0.0, 0.0]
upper = [0.01, 0.01, 0.01]
material = "rigid"
"""

SHEAR = str(SCENES / "demo.toml")


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """Scenes, states and datasets, good and bad, in one folder."""
    d = tmp_path_factory.mktemp("corpus")
    (d / "ok.toml").write_text(OK_SCENE)
    (d / "binary.toml").write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00garbage")
    (d / "bad.toml").write_text("[simulation\nduration = 1")
    (d / "a_file").write_text("not a folder")
    (d / "folder").mkdir()
    (d / "text.nc").write_text("this is not NetCDF\n")
    (d / "empty.nc").write_bytes(b"")

    def state(name, rows, header="# radius 0.001\n"):
        (d / name).write_text(header + "x,y,z\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n")

    state("coincident.csv", [(0.003, 0.003, 0.003), (0.003, 0.003, 0.003)])
    state("overlapping.csv", [(0.003, 0.003, 0.003), (0.0048, 0.003, 0.003)])     # 10 % of R
    state("behind_wall.csv", [(0.003, 0.003, 0.003), (0.005, 0.005, -0.002)])
    state("beyond_corner.csv", [(0.003, 0.003, 0.003), (-0.02, -0.02, -0.02)])
    state("straddling.csv", [(0.003, 0.003, 0.003), (0.005, 0.005, -0.0005)])
    state("bad_number.csv", [(0.003, "abc", 0.003)])
    (d / "no_z.csv").write_text("# radius 0.001\nx,y\n0.003,0.003\n")
    with netCDF4.Dataset(d / "foreign.nc", "w") as nc:
        nc.createDimension("t", 2)
        nc.createVariable("t", "f8", ("t",))[:] = [0, 1]
        nc.setncattr("source", "some other code")
    # a real (tiny) run: a dataset with frames and no checkpoint
    assert main(["run", str(d / "ok.toml"), "-o", str(d / "good.nc"), "-q"]) == 0
    data = (d / "good.nc").read_bytes()
    (d / "truncated.nc").write_bytes(data[: len(data) // 2])
    # a dataset with no frames, as a run stopped before its first frame leaves it
    from dem_core import Scene
    from dem_core.output import RunWriter

    sim = Scene.from_toml(str(d / "ok.toml")).build()
    w = RunWriter(str(d / "no_frames.nc"), sim)
    w.sample("run")
    w.close("failed: stopped before the first frame")
    return d


def scene_with(files, name, old, new):
    text = OK_SCENE.replace(old, new)
    assert text != OK_SCENE, (old, new)
    (files / name).write_text(text)
    return str(files / name)


ROWS = [
    # id, argv (with {d} for the folder), exit status, fragment the one message line must hold
    # --- scene files
    ("binary scene", ["run", "{d}/binary.toml", "-o", "{d}/x.nc"], 2, "not a text (UTF-8) scene file"),
    ("missing scene", ["run", "{d}/nosuch.toml", "-o", "{d}/x.nc"], 2, "no scene file or preset"),
    ("unknown preset", ["run", "nosuchpreset", "-o", "{d}/x.nc"], 2, "no scene file or preset named 'nosuchpreset'"),
    ("invalid toml", ["run", "{d}/bad.toml", "-o", "{d}/x.nc"], 2, "not valid TOML"),
    ("misspelt key", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.couran=0.1"], 2,
     "did you mean 'courant'"),
    ("unknown table", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulaton.courant=0.1"], 2, "unknown table"),
    ("courant word", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.courant='fast'"], 2,
     'a number or "auto"'),
    ("courant above 1", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.courant=2"], 2,
     "exceeds the stability limit"),
    ("courant negative", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.courant=-1"], 2,
     "simulation.courant = -1"),
    ("time-step rule unknown", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", 'simulation.time_step_rule="sqrt"'],
     2, "simulation.time_step_rule = 'sqrt'"),
    ("paper courant above its limit", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", 'simulation.time_step_rule="paper"',
                                       "--set", "simulation.courant=20"], 2, "in this rule"),
    ("negative samples", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "output.samples=-5"], 2,
     "output.samples = -5"),
    ("negative frames", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "output.frames=-1"], 2, "output.frames"),
    ("zero sample interval", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "output.sample_interval=0"], 2,
     "output.sample_interval"),
    ("zero duration", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.duration=0"], 2,
     "simulation.duration"),
    ("negative radius", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "particles.radius=-0.001"], 2,
     "particles.radius"),
    ("position strings", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", 'particles.position=[["a", 0, 0]]'], 2,
     "particles.position[0]"),
    ("position length", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "particles.position=[[0.003, 0.003]]"], 2,
     "expected 3 finite numbers"),
    ("velocity rows", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "particles.velocity=[[0,0,0],[0,0,0],[0,0,0]]"],
     2, "particles.velocity: 3 rows for 2 particles"),
    ("zero threads scene", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.threads=0"], 2,
     "simulation.threads"),
    ("negative shear modulus", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "materials.0.shear_modulus=-1e9",
                                "--set", "materials.0.young_modulus=1e9"], 2, "young_modulus or shear_modulus"),
    ("negative young modulus", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "materials.glass.young_modulus=-7e10"],
     2, "young_modulus = -7"),
    ("poisson too large", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "materials.glass.poisson_ratio=0.6"], 2,
     "poisson_ratio"),
    ("zero density", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "materials.glass.density=0"], 2, "density"),
    ("box too narrow", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "box.upper=[0.01, 0.01, 0.0015]",
                        "--set", "particles.position=[[0.003, 0.003, 0.00075]]"], 2, "narrower than its largest sphere"),
    ("box inverted", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "box.upper=[-0.01, 0.01, 0.01]"], 2,
     "must exceed lower"),
    ("1e9 generated particles", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set",
                                 "particles={generate = {count = 1000000000, radius = 0.001, lower = [0.0, 0.0, 0.0], upper = [1.0, 1.0, 1.0]}}"],
     2, "would need about"),
    # --- walls
    ("wall extents strings", ["run", "{d}/wall_strings.toml", "-o", "{d}/x.nc"], 2, "half_extents"),
    ("wall extents length", ["run", "{d}/wall_three.toml", "-o", "{d}/x.nc"], 2, "expected 2 finite numbers"),
    ("wall extents negative", ["run", "{d}/wall_negative.toml", "-o", "{d}/x.nc"], 2, "half_extents"),
    ("wall zero normal", ["run", "{d}/wall_zero_normal.toml", "-o", "{d}/x.nc"], 2, "non-zero 3-vector"),
    ("duplicate wall", ["run", "{d}/wall_duplicate.toml", "-o", "{d}/x.nc"], 2, "duplicate"),
    ("crossing walls", ["run", "{d}/wall_crossing.toml", "-o", "{d}/x.nc"], 2, "cut through each other"),
    # --- states
    ("coincident particles", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='coincident.csv'"],
     2, "lie at the same position"),
    ("overlapping particles", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='overlapping.csv'"],
     2, "overlap by 0.2"),
    ("particle behind a wall", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='behind_wall.csv'"],
     2, "lie outside the box its walls close"),
    ("particle straddling a wall", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='straddling.csv'"],
     2, "behind wall 'z-' and straddles it"),
    ("particle outside the box", ["run", "{d}/state.toml", "-o", "{d}/x.nc",
                                  "--set", "particles.file='beyond_corner.csv'"], 2, "lie outside the box its walls close"),
    ("bad number in state", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='bad_number.csv'"],
     2, "bad number"),
    ("missing state file", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='nosuch.csv'"], 2,
     "no such file"),
    ("state without z", ["run", "{d}/state.toml", "-o", "{d}/x.nc", "--set", "particles.file='no_z.csv'"], 2,
     "missing column 'z'"),
    # --- --set
    ("set without key", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "=1"], 2, "dotted key before '='"),
    ("set without value", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.courant"], 2,
     "expected key=value"),
    ("set under a scalar", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "simulation.courant.x=1"], 2,
     "simulation.courant is a value"),
    ("set a missing array", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "walls.cap.target_force=1"], 2,
     "the scene has no walls"),
    ("set a missing item", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--set", "materials.steel.density=1"], 2,
     "no item named 'steel'"),
    # --- output paths and values
    ("output is a folder", ["run", "{d}/ok.toml", "-o", "{d}/folder"], 2, "a folder; name a file"),
    ("output under a file", ["run", "{d}/ok.toml", "-o", "{d}/a_file/x.nc"], 2, "is a file, not a folder"),
    ("output is the scene", ["run", "{d}/ok.toml", "-o", "{d}/ok.toml"], 2, "also an input"),
    ("output cannot be made", ["run", "{d}/ok.toml", "-o", "/proc/grainlab/x.nc"], 2, "cannot write"),
    ("zero threads", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--threads", "0"], 2, "--threads 0"),
    ("negative threads", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--threads", "-2"], 2, "--threads -2"),
    # --- --from
    ("from missing", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/nosuch.nc"], 2, "no such dataset"),
    ("from text", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/text.nc"], 2, "not a NetCDF file"),
    ("from empty", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/empty.nc"], 2, "an empty file"),
    ("from truncated", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/truncated.nc"], 2, "truncated or damaged"),
    ("from foreign", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/foreign.nc"], 2, "not a grainlab dataset"),
    ("from without checkpoint", ["run", SHEAR, "-o", "{d}/x.nc", "--from", "{d}/good.nc"], 2, "holds no checkpoint"),
    ("from a generic scene", ["run", "{d}/ok.toml", "-o", "{d}/x.nc", "--from", "{d}/good.nc"], 2,
     "shear-box scenes only"),
    ("output is the from dataset", ["run", SHEAR, "-o", "{d}/good.nc", "--from", "{d}/good.nc"], 2, "also an input"),
    # --- shear boxes: refused before any preparation
    ("shear speed negative", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "protocol.shear_speed=-0.01"], 2,
     "protocol.shear_speed"),
    ("shear courant above 1", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "simulation.courant=2"], 2, "exceeds"),
    ("shear paper courant above its limit", ["run", SHEAR, "-o", "{d}/x.nc", "--set", 'simulation.time_step_rule="paper"',
                                             "--set", "simulation.courant=20"], 2, "in this rule"),
    ("shear time-step rule unknown", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "simulation.time_step_rule=1"], 2,
     "simulation.time_step_rule"),
    ("shear box narrower than a sphere", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "shear_box.length=0.0015"], 2,
     "narrower than the largest sphere"),
    ("shear displacement too large", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "protocol.target_displacement=0.02"], 2,
     "protocol.target_displacement"),
    ("shear 1e9 spheres", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "sample.count=1000000000"], 2, "would need about"),
    ("shear zero samples", ["run", SHEAR, "-o", "{d}/x.nc", "--set", "protocol.shear_samples=0"], 2,
     "protocol.shear_samples"),
    # --- report
    ("report missing", ["report", "{d}/nosuch.nc", "-o", "{d}/rep"], 2, "no such dataset"),
    ("report text", ["report", "{d}/text.nc", "-o", "{d}/rep"], 2, "not a NetCDF file"),
    ("report truncated", ["report", "{d}/truncated.nc", "-o", "{d}/rep"], 2, "truncated or damaged"),
    ("report foreign", ["report", "{d}/foreign.nc", "-o", "{d}/rep"], 2, "not a grainlab dataset"),
    ("report negative dpi", ["report", "{d}/good.nc", "-o", "{d}/rep", "--dpi", "-5"], 2, "--dpi -5"),
    ("report zero tolerance", ["report", "{d}/good.nc", "-o", "{d}/rep", "--tolerance", "0"], 2, "--tolerance"),
    ("report frame out of range", ["report", "{d}/good.nc", "-o", "{d}/rep", "--frame", "99"], 2, "--frame 99"),
    ("report into a file", ["report", "{d}/good.nc", "-o", "{d}/a_file"], 2, "a file, not a folder"),
    ("report under a file", ["report", "{d}/good.nc", "-o", "{d}/a_file/rep"], 2, "is a file, not a folder"),
    ("report a plain folder", ["report", "{d}/folder", "-o", "{d}/rep"], 2, "one sweep folder"),
    # --- vtk
    ("vtk missing", ["vtk", "{d}/nosuch.nc", "-o", "{d}/vtk"], 2, "no such dataset"),
    ("vtk truncated", ["vtk", "{d}/truncated.nc", "-o", "{d}/vtk"], 2, "truncated or damaged"),
    ("vtk frames out of range", ["vtk", "{d}/good.nc", "-o", "{d}/vtk", "--frames", "99"], 2, "--frames 99"),
    ("vtk frames not numbers", ["vtk", "{d}/good.nc", "-o", "{d}/vtk", "--frames", "a,b"], 2, "comma-separated"),
    ("vtk no frames", ["vtk", "{d}/no_frames.nc", "-o", "{d}/vtk"], 2, "holds no frames"),
    ("vtk into a file", ["vtk", "{d}/good.nc", "-o", "{d}/a_file"], 2, "a file, not a folder"),
    # --- verify
    ("verify courant above 1", ["verify", "--courant", "5"], 2, "exceeds the stability limit"),
    ("verify courant negative", ["verify", "--courant", "-0.1"], 2, "simulation.courant = -0.1"),
    ("verify unknown scene", ["verify", "--closure", "nosuch"], 2, "no scene file or preset"),
    # --- sweep
    ("sweep zero workers", ["sweep", SHEAR, "--vary", "interactions.0.friction=0.1,0.2", "-o", "{d}/sw",
                            "--workers", "0"], 2, "--workers 0"),
    ("sweep negative workers", ["sweep", SHEAR, "--vary", "interactions.0.friction=0.1", "-o", "{d}/sw",
                                "--workers", "-1"], 2, "--workers -1"),
    ("sweep zero threads", ["sweep", SHEAR, "--vary", "interactions.0.friction=0.1", "-o", "{d}/sw",
                            "--threads-per-case", "0"], 2, "--threads-per-case 0"),
    ("sweep unknown key", ["sweep", SHEAR, "--vary", "interactions.0.frction=0.1,0.2", "-o", "{d}/sw"], 2,
     "did you mean 'friction'"),
    ("sweep negative friction", ["sweep", SHEAR, "--vary", "interactions.0.friction=-0.1,0.2", "-o", "{d}/sw"], 2,
     "friction = -0.1"),
    ("sweep dry run invalid", ["sweep", SHEAR, "--vary", "interactions.0.friction=-0.1", "-o", "{d}/sw",
                               "--dry-run"], 2, "invalid scene"),
    ("sweep into a file", ["sweep", SHEAR, "--vary", "interactions.0.friction=0.1", "-o", "{d}/a_file"], 2,
     "a file, not a folder"),
    # --- demo
    ("demo bad override", ["demo", "-o", "{d}/demo", "--set", "sample.count=-3"], 2, "sample.count"),
    ("demo into a file", ["demo", "-o", "{d}/a_file"], 2, "a file, not a folder"),
]


def _wall(name, center, normal, axis, half):
    return (f'[[walls]]\nname = "{name}"\ncenter = {center}\nnormal = {normal}\naxis = {axis}\n'
            f'half_extents = {half}\nmaterial = "rigid"\n')


def _walls_scene(files):
    base = OK_SCENE.replace('[box]\nlower = [0.0, 0.0, 0.0]\nupper = [0.01, 0.01, 0.01]\nmaterial = "rigid"\n', "")
    assert base != OK_SCENE
    floor = dict(center="[0.005, 0.005, 0.0]", normal="[0.0, 0.0, 1.0]", axis="[1.0, 0.0, 0.0]")
    for name, half in (("wall_strings", '["a", "b"]'), ("wall_three", "[0.01, 0.01, 0.01]"),
                       ("wall_negative", "[-0.01, 0.01]")):
        (files / f"{name}.toml").write_text(base + _wall("w", half=half, **floor))
    (files / "wall_zero_normal.toml").write_text(
        base + _wall("w", "[0.005, 0.005, 0.0]", "[0.0, 0.0, 0.0]", "[1.0, 0.0, 0.0]", "[0.01, 0.01]"))
    (files / "wall_duplicate.toml").write_text(base + _wall("w", half="[0.01, 0.01]", **floor)
                                               + _wall("w2", half="[0.005, 0.005]", **floor))
    # a floor at z = 1 mm and a wall x = 5 mm through it: their faces cross along a line
    (files / "wall_crossing.toml").write_text(
        base + _wall("w", "[0.005, 0.005, 0.001]", "[0.0, 0.0, 1.0]", "[1.0, 0.0, 0.0]", "[0.01, 0.01]")
        + _wall("w2", "[0.005, 0.005, 0.0]", "[1.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]", "[0.01, 0.01]"))
    state = OK_SCENE.replace("radius = 0.001\nposition = [[0.003, 0.003, 0.003], [0.0055, 0.003, 0.003]]\n",
                             "file = 'coincident.csv'\n")
    assert state != OK_SCENE
    (files / "state.toml").write_text(state)


class Alarm(Exception):
    pass


def _alarm(signum, frame):
    raise Alarm()


@pytest.mark.parametrize("row", ROWS, ids=[r[0] for r in ROWS])
def test_bad_input_gets_one_clear_line(row, files, capsys):
    name, argv, status, fragment = row
    if not (files / "state.toml").exists():
        _walls_scene(files)
    argv = [a.replace("{d}", str(files)) for a in argv]
    capsys.readouterr()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(120)                                 # no row may hang
    try:
        rc = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith(f"grainlab {argv[0]}:")]
    assert "Traceback" not in err, err
    assert rc == status, err
    assert len(lines) == 1, err
    assert fragment in lines[0], lines[0]


def test_the_corpus_covers_every_class():
    assert len(ROWS) >= 60
    assert len({r[0] for r in ROWS}) == len(ROWS)


# ------------------------------------------------------------------ odd datasets
def test_report_and_vtk_work_on_what_stopped_runs_leave(files, tmp_path, capsys):
    """A dataset with no frames, and the parts of a run killed mid-write, are reported on,
    saying what is missing."""
    from dem_core import Scene
    from dem_core import parts as P
    from dem_core.output import RunWriter, open_run

    assert main(["report", str(files / "no_frames.nc"), "-o", str(tmp_path / "r0")]) == 0
    text = (tmp_path / "r0" / "README.md").read_text()
    assert "stopped before the first frame" in text and "no frames" in text
    # a run killed after two frames: only its parts are on disk, its writer is gone
    sim = Scene.from_toml(str(files / "ok.toml")).build()
    path = str(tmp_path / "killed.nc")
    w = RunWriter(path, sim)
    for _ in range(2):
        sim.advance(3, record=True)
        w.sample("run")
        w.frame("run")
    # while the writer holds its folder, a reader gets a copy and leaves the folder alone
    view = open_run(path)
    assert view.attrs["run_status"].startswith("running (read at step 6") and view.sizes["frame"] == 2
    assert os.path.isdir(P.folder(path)) and not os.path.exists(path)
    w.log.close()
    P.release(w._lock)                       # the writer is gone, as a killed process is
    assert not os.path.exists(path)
    assert main(["vtk", path, "-o", str(tmp_path / "v")]) == 0
    ds = open_run(path)
    assert ds.attrs["run_status"].startswith("killed at step 6")
    assert ds.sizes["frame"] == 2 and ds.sizes["time"] == 2
    assert not os.path.exists(P.folder(path))            # recovered into the dataset itself
    assert main(["report", path, "-o", str(tmp_path / "r1")]) == 0
    capsys.readouterr()


def test_report_on_a_shear_run_stopped_in_consolidation(tmp_path, capsys):
    """A shear box that never sheared (its consolidation did not converge): the report says so
    and draws what there is."""
    path = str(tmp_path / "stopped.nc")
    rc = main(["run", SHEAR, "-o", path, "-q", "--set", "sample.count=150", "--set", "shear_box.length=0.01",
               "--set", "shear_box.width=0.01", "--set", "protocol.max_consolidation_time=1e-5",
               "--set", "simulation.threads=1"])
    assert rc == 3
    assert "consolidation did not converge" in capsys.readouterr().err
    assert main(["report", path, "-o", str(tmp_path / "rep")]) == 0
    text = (tmp_path / "rep" / "README.md").read_text()
    assert "never reached the shear phase" in text and "did not complete: failed in phase consolidation" in text
