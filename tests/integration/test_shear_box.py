"""A reduced shear box end to end: preparation, consolidation, shearing, Formula 5, servo."""
import numpy as np
import pytest
import xarray as xr

from dem_core import Scene
from dem_core.output import attr_list
from dem_core.protocols.shear_run import run_shear_test
from dem_core.scenes.sample import mass_grading, sample_diameters
from dem_core.scenes.shear_names import FORMULA5_LOWER, FORMULA5_UPPER
from small_runs import DEMO, SMALL
from tolerances import (CARRIED_OVER, FORCE_FLOOR, FORMULA5_EVENT, FORMULA5_EVENTS, FORMULA5_P95, GRADING_PERCENT,
                        IMPULSE_MOMENTUM, INERTIAL_NUMBER, MOMENTUM_RATE, POSITION_ROUND_OFF, RECOMPUTED, ROUND_OFF,
                        SERVO_MAX, SERVO_MEDIAN, SERVO_P95, SHEAR_CLOSURE)

# the seeded runs differ from the module's run in a shear setting only: they shear to 0.1 mm (a
# sixth of its 0.6 mm, in 200 samples still), all their checks need (the restored start, the servo
# from the first step, the carried-over ledger and its closure); the module's run covers the rest
SEEDED = "protocol.target_displacement=0.0001"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("shear") / "small.nc")
    summary = run_shear_test(Scene.from_toml(DEMO, overrides=SMALL), path, progress=False, log=lambda *a: None)
    return path, summary


def assert_servo_holds(path, summary):
    ds = xr.open_dataset(path)
    shear = ds.isel(time=np.flatnonzero(ds["phase"].values == 2))
    target = float(ds.attrs["normal_stress_target"])
    deviation = np.abs(shear["normal_stress"].values - target) / target
    assert np.isclose(np.percentile(deviation, 95), summary["servo_p95_deviation"], rtol=RECOMPUTED)
    assert np.median(deviation) < SERVO_MEDIAN
    assert summary["servo_p95_deviation"] < SERVO_P95 and summary["servo_max_deviation"] < SERVO_MAX


def test_runs_all_phases_and_keeps_every_particle(run):
    path, summary = run
    ds = xr.open_dataset(path)
    assert ds.attrs["run_status"] == "complete"
    names = attr_list(ds, "phase_names")
    assert [n for n in names] == ["deposition", "consolidation", "shear"]
    assert set(np.unique(ds["phase"].values)) == {0, 1, 2}
    assert int(ds["escaped_particles"].max()) == 0
    assert 0.3 < summary["porosity"] < 0.6
    assert summary["coordination_number"] > 3.0
    assert ds.attrs["sample_height_H0"] > 0


def test_deposition_ends_at_the_first_settled_sample(run):
    """The deposition stops at the first sample past its floor (half the free-fall time of the
    box's height) whose translational kinetic energy is below the bound (a fraction of lifting
    every sphere by a mean diameter): not later, and never while the sample is falling."""
    from dem_core.scenes.shear_box import PROTOCOL_DEFAULTS, ShearBox

    path, summary = run
    ds = xr.open_dataset(path)
    box = ShearBox(Scene.from_toml(DEMO, overrides=SMALL))
    g = 9.81
    t_fall = np.sqrt(2.0 * box.top / g)
    bound = PROTOCOL_DEFAULTS["deposition_kinetic_ratio"] * float(ds["mass"].sum()) * g * box.mean_diameter
    dep = ds.isel(time=np.flatnonzero(ds["phase"].values == 0))
    t = dep["time"].values
    kinetic = dep["energy_kinetic_translational"].values
    eligible = t > 0.5 * t_fall
    assert eligible.sum() >= 2 and t[-1] == pytest.approx(summary["deposition_time"], rel=ROUND_OFF)
    # the sample fell: its kinetic energy rose far above the bound before it settled
    assert kinetic.max() > 100 * bound
    # it stopped at the first eligible sample below the bound (the phase then records one more
    # step for its closing frame)
    below = np.flatnonzero(eligible & (kinetic < bound))
    assert below.size >= 1
    first = below[0]
    assert first >= len(t) - 2
    assert t[-1] - t[first] <= 1.5 * float(dep["time_step"].values[-1])
    # the old floor, 1.5 t_fall, would have held this settled sample for longer
    assert t[-1] < 1.5 * t_fall


def test_cap_approaches_fast_until_it_carries_a_tenth_of_the_load(run):
    """Consolidation: the cap comes down at the approach speed limit until its load reaches
    ``servo_approach_load`` of the target, and from the next sample on its speed stays within
    ``servo_max_speed``, through the rest of the consolidation and the shear."""
    from dem_core.scenes.shear_box import PROTOCOL_DEFAULTS

    path, _summary = run
    ds = xr.open_dataset(path)
    names = [str(n) for n in ds["wall_name"].values]
    top = names.index("top")
    target = float(ds.attrs["normal_stress_target"]) * float(ds.attrs["area_A0"])
    approach, slow = PROTOCOL_DEFAULTS["servo_approach_speed"], PROTOCOL_DEFAULTS["servo_max_speed"]
    assert approach > slow
    after = np.flatnonzero(ds["phase"].values >= 1)
    speed = np.abs(ds["wall_velocity"].values[after, top, 2])
    load = ds["normal_force"].values[after]
    reached = np.flatnonzero(load >= PROTOCOL_DEFAULTS["servo_approach_load"] * target)
    assert reached.size and reached[0] >= 2
    first = reached[0]
    # before: the cap falls freely at the approach limit (no contact, no servo gain yet) ...
    assert speed[:first].max() == pytest.approx(approach, rel=ROUND_OFF)
    assert np.all(speed[:first] <= approach * (1 + ROUND_OFF))
    # ... after: never faster than the servo's limit
    assert np.all(speed[first + 1:] <= slow * (1 + ROUND_OFF))


def test_approach_load_must_be_a_fraction():
    from dem_core.errors import SceneError
    from dem_core.scenes.shear_box import ShearBox

    with pytest.raises(SceneError, match="servo_approach_load"):
        ShearBox(Scene.from_toml(DEMO, overrides=SMALL + ["protocol.servo_approach_load=1.5"]))


def test_formula5_terms_add_up_and_halves_agree(run):
    path, summary = run
    ds = xr.open_dataset(path)
    shear = ds.isel(time=np.flatnonzero(ds["phase"].values == 2))
    upper = sum(sign * shear[f"formula5_{name}"] for name, (_w, sign) in FORMULA5_UPPER.items())
    lower = sum(sign * shear[f"formula5_{name}"] for name, (_w, sign) in FORMULA5_LOWER.items())
    assert np.allclose(upper, shear["shear_force_upper"], rtol=ROUND_OFF, atol=FORCE_FLOOR)
    assert np.allclose(lower, shear["shear_force_lower"], rtol=ROUND_OFF, atol=FORCE_FLOOR)
    # and each term is the x-force of its wall piece as the dataset stores it per wall
    names = [str(n) for n in ds["wall_name"].values]
    fx = -shear["wall_force"].isel(xyz=0)   # force of the walls on the particles
    ntl = fx.isel(wall=names.index("upper_left")) + fx.isel(wall=names.index("rim_upper"))
    assert np.allclose(shear["formula5_F_ntl"], ntl, rtol=ROUND_OFF, atol=FORCE_FLOOR)
    # quasi-static: the two halves carry the same shear force within 2 % of the peak at 95 % of
    # the samples, and rarely differ by more than 5 %. Single rearrangements of this 400-sphere
    # box are real momentum changes (F_st - F_sb = dPx/dt) whose size is one event's: the same
    # sample sheared by kernels that differ only in rounding had its worst sample at 6.9 % and
    # at 16 % (3 and 2 of 197 samples above 5 %; p95 1.9 % and 1.1 %; seeds 1-3: 1.7-6.7 % at
    # worst, 0-1 samples above 5 %). So the test counts the events instead of bounding the
    # largest: a dynamic test would exceed 5 % at many samples.
    assert summary["formula5_p95_mismatch"] < FORMULA5_P95
    f_st = shear["shear_force_upper"].values
    f_sb = shear["shear_force_lower"].values
    u = shear["shear_displacement"].values
    steady = u >= 0.02 * np.nanmax(u)
    mismatch = np.abs(f_st - f_sb)[steady] / np.nanmax(np.abs(f_sb))
    assert np.isclose(mismatch.max(), summary["formula5_max_mismatch"], rtol=RECOMPUTED)
    assert np.count_nonzero(mismatch > FORMULA5_EVENT) <= FORMULA5_EVENTS * mismatch.size


def test_wall_impulses_equal_momentum_change(run):
    """F_st - F_sb is the rate of change of the particles' x-momentum: in integrated form the
    walls' x-impulse between two samples equals the change of x-momentum, to round-off."""
    path, _ = run
    ds = xr.open_dataset(path)
    px = ds["momentum"].isel(xyz=0).values
    jx = ds["wall_impulse"].isel(xyz=0).sum("wall").values
    scale = np.abs(ds["wall_impulse"].isel(xyz=0)).sum("wall").values.max()
    assert np.max(np.abs((px - px[0]) - (jx - jx[0]))) < IMPULSE_MOMENTUM * scale
    # and the sampled F_st - F_sb tracks the momentum rate on average over the shear phase
    sel = ds["phase"].values == 2
    t = ds["time"].values[sel]
    mean_rate = (px[sel][-1] - px[sel][0]) / (t[-1] - t[0])
    mean_diff = np.trapezoid((ds["shear_force_upper"] - ds["shear_force_lower"]).values[sel], t) / (t[-1] - t[0])
    peak = float(np.abs(ds["shear_force_lower"].values[sel]).max())
    assert abs(mean_rate - mean_diff) < MOMENTUM_RATE * peak


def test_servo_holds_normal_stress_and_ledger_closes(run):
    path, summary = run
    assert_servo_holds(path, summary)
    assert summary["max_inertial_number"] <= INERTIAL_NUMBER
    assert summary["shear_closure_relative_to_work"] < SHEAR_CLOSURE
    assert summary["peak_stress_ratio"] > 0.1


def test_grading_sampler_matches_mass_grading():
    table = [[1.5e-3, 0.0], [1.8e-3, 15.0], [2.1e-3, 35.0], [2.4e-3, 60.0], [2.7e-3, 82.0], [3.0e-3, 100.0]]
    d = sample_diameters(table, 20000, seed=3)
    got = mass_grading(d, [row[0] for row in table])
    assert np.max(np.abs(got - np.array([row[1] for row in table]))) < GRADING_PERCENT


def test_checkpoint_seeds_a_shear_run(run, tmp_path):
    """The consolidated sample stored in the dataset seeds a run that differs only in shear
    settings; a run with other preparation settings is refused."""
    from dem_core import SceneError
    from dem_core.output import read_checkpoint

    path, summary = run
    ck = read_checkpoint(path)
    assert ck["preparation_key"] == xr.open_dataset(path).attrs["preparation_key"]
    out = str(tmp_path / "seeded.nc")
    seeded = run_shear_test(Scene.from_toml(DEMO, overrides=SMALL + [SEEDED]),
                            out, progress=False, log=lambda *a: None, from_checkpoint=path)
    assert seeded["sample_height_H0"] == pytest.approx(summary["sample_height_H0"])
    ds0, ds1 = xr.open_dataset(path), xr.open_dataset(out)
    # the seeded run starts where the first one started shearing: same particles, same cap
    k0 = int(np.flatnonzero(ds0["frame_phase"].values == 1)[-1])
    assert np.allclose(ds1["position"].isel(frame=0), ds0["position"].isel(frame=k0), atol=POSITION_ROUND_OFF)
    assert_servo_holds(out, seeded)
    with pytest.raises(SceneError, match="prepared with other settings"):
        run_shear_test(Scene.from_toml(DEMO, overrides=SMALL + ["protocol.normal_stress=80e3"]),
                       str(tmp_path / "bad.nc"), progress=False, log=lambda *a: None, from_checkpoint=path)


def test_tangential_model_switch_keeps_the_ledger_continuous(run, tmp_path):
    """Shearing with the Coulomb-only model a sample prepared with Mindlin: the state and the
    cumulative ledger carry over, and the closure still holds over the shear phase."""
    path, summary = run
    out = str(tmp_path / "coulomb.nc")
    s = run_shear_test(Scene.from_toml(DEMO, overrides=SMALL + ['model.tangential="coulomb"', SEEDED]),
                       out, progress=False, log=lambda *a: None, from_checkpoint=path)
    assert s["tangential_model"] == "coulomb"
    ds = xr.open_dataset(out)
    assert "tangential=coulomb" in ds.attrs["contact_model"]
    assert s["shear_closure_relative_to_work"] < SHEAR_CLOSURE
    d0 = xr.open_dataset(path)
    k = int(np.flatnonzero(d0["phase"].values == 1)[-1])
    # cumulative dissipation continues from the prepared sample's value
    assert float(ds["energy_dissipated_normal_damping"][0]) == pytest.approx(
        float(d0["energy_dissipated_normal_damping"][k]), rel=CARRIED_OVER)
    # the Coulomb model holds no spring energy (test_solver checks that the switch books it)
    shear = np.flatnonzero(ds["phase"].values == 2)
    assert np.all(ds["energy_elastic_tangential"].values[shear] == 0.0)
