"""energy/: ledger terms, closure, per-particle maps (reads datasets only)."""
import subprocess
import sys

import numpy as np
import pytest

import energy
from synthetic_runs import R as RADIUS
from synthetic_runs import Z_BAND, energy_dataset, residual_of, shear_dataset
from paths import REPO
from small_runs import short_pour
from tolerances import (BALANCE_RESIDUAL, BALANCE_RESIDUAL_J, BALANCE_VS_SOLVER, BALANCE_VS_SOLVER_RELATIVE,
                        DISSIPATION_DROP, FLOOR, FRAME_TIME, RESIDUAL_FLOOR, ROUND_OFF, SHARE_SCALE_FLOOR, SHARES,
                        STORED_DIFFERENCE)

ROOT = str(REPO)


@pytest.fixture(scope="module")
def pour(tmp_path_factory):
    return short_pour(tmp_path_factory)


# ---------------------------------------------------------------- hand-built ledger
def test_balance_finds_the_injected_residual():
    ds = energy_dataset()
    t = ds["time"].values
    b = energy.balance(ds, tolerance=1e-3)
    R = residual_of(t) - residual_of(t[0])
    assert b.summary["residual"] == pytest.approx(R[-1], rel=BALANCE_RESIDUAL, abs=RESIDUAL_FLOOR)
    assert b.summary["residual_max_abs"] == pytest.approx(np.max(np.abs(R)), rel=BALANCE_RESIDUAL)
    assert np.allclose(b.series["residual"].values, R, rtol=0, atol=BALANCE_RESIDUAL_J)
    # hand computation of the denominators
    W = ds["energy_work_boundary"].values - ds["energy_work_boundary"].values[0]
    D = sum(ds[v].values - ds[v].values[0] for v in ds.data_vars if ds[v].attrs.get("energy_kind") == "dissipation")
    assert b.summary["work"] == pytest.approx(W[-1])
    assert b.summary["dissipation"] == pytest.approx(D[-1])
    assert b.summary["residual_relative_work"] == pytest.approx(abs(R[-1]) / abs(W[-1]))
    assert b.summary["residual_relative_dissipation"] == pytest.approx(abs(R[-1]) / D[-1])
    # the energy exchanged: work, dissipation, and the potential energy gravity released
    pot = ds["energy_potential_gravity"].values - ds["energy_potential_gravity"].values[0]
    scale = max(np.max(np.abs(W)), np.max(D), np.max(np.abs(pot)))
    assert b.summary["residual_relative"] == pytest.approx(np.max(np.abs(R)) / scale)
    assert b.summary["stored_consistent"] is True and b.summary["stored_difference"] < BALANCE_RESIDUAL_J
    # the verdict follows the tolerance around the known relative residual
    rel = np.max(np.abs(R)) / scale
    assert energy.balance(ds, tolerance=2 * rel).passed
    assert not energy.balance(ds, tolerance=0.5 * rel).passed
    # the table: one row per term found by energy_kind, plus one per wall
    names = list(b.table["name"])
    assert "dissipated_global_damping" in names and "decoy" not in names
    assert names.count("wall:left") == 1
    row = b.table.set_index("name").loc["dissipated_sliding_friction"]
    assert row["change [J]"] == pytest.approx(8e-3 * t[-1] ** 2)
    md = b.to_markdown()
    assert "D_f (sliding friction)" in md and "pass" in md


def test_balance_reports_a_stored_residual_that_disagrees():
    b = energy.balance(energy_dataset(consistent=False))
    assert b.summary["stored_consistent"] is False
    assert b.summary["stored_difference"] == pytest.approx(1e-6 * 0.5, rel=STORED_DIFFERENCE)
    assert any("differs" in n for n in b.notes)


def test_terms_are_found_by_energy_kind():
    ds = energy_dataset()
    kinds = energy.term_kinds(ds)
    assert kinds["dissipated_global_damping"] == "dissipation"
    assert "decoy" not in kinds and kinds["work_boundary"] == "work"
    assert energy.term_names(ds, "state")[0] == "kinetic_translational"
    bad = ds.copy()
    bad["energy_kinetic_rotational"].attrs["energy_kind"] = "stat"
    with pytest.raises(ValueError, match="energy_kind"):
        energy.term_kinds(bad)
    with pytest.raises(ValueError, match="no energy terms"):
        energy.term_kinds(ds[["closure_residual"]])


def test_terms_from_a_phase_start_at_zero():
    ds = energy_dataset()
    tr = energy.terms(ds, phase="load")
    k0 = int(np.flatnonzero(ds["phase"].values == 1)[0])
    assert tr.sizes["time"] == ds.sizes["time"] - k0
    for t in energy.term_names(ds):
        assert tr[t].values[0] == 0.0
        assert tr[t].attrs["initial_value"] == ds[f"energy_{t}"].values[k0]
    t = ds["time"].values
    assert np.allclose(tr["residual"].values, residual_of(t[k0:]) - residual_of(t[k0]), atol=BALANCE_RESIDUAL_J)
    assert np.allclose(tr["work_boundary_wall"].sum("wall").values, tr["work_boundary"].values)
    b = energy.balance(ds, phase=1)
    assert b.phase == "1" and b.summary["residual"] == pytest.approx(residual_of(t[-1]) - residual_of(t[k0]))
    with pytest.raises(ValueError, match="no phase"):
        energy.terms(ds, phase="shear")
    raw = energy.terms(ds, baseline=False)
    assert raw["potential_gravity"].values[0] == pytest.approx(5e-2)


def test_balance_flags_a_decreasing_dissipation():
    ds = energy_dataset()
    v = ds["energy_dissipated_rolling_friction"].values.copy()
    step = v[100] - v[99]
    v[100:] -= 1e-5
    ds["energy_dissipated_rolling_friction"].values[:] = v
    b = energy.balance(ds)
    assert "dissipated_rolling_friction" in b.summary["decreasing_dissipation"]
    assert b.summary["decreasing_dissipation"]["dissipated_rolling_friction"] == pytest.approx(1e-5 - step,
                                                                                            rel=DISSIPATION_DROP)
    # a model term (the spring residue, either sign) is not flagged
    assert "tangential_spring_residue" not in b.summary["decreasing_dissipation"]


def test_rotation_energy_is_documented_as_not_derivable():
    assert "E_M" in energy.NOT_DERIVABLE["rotation_energy_E_M"]
    assert "rotation_energy" not in " ".join(energy.term_names(energy_dataset()))


# ---------------------------------------------------------------- maps on the synthetic shear box
def test_maps_locate_the_band_and_conserve_the_totals():
    ds = shear_dataset()
    m = energy.maps(ds, frame=-1, bins=(12, 20), y_slices=2)
    assert m.band is not None
    assert m.band.z_low <= Z_BAND <= m.band.z_high
    assert m.band.thickness <= 4 * RADIUS and m.band.fraction >= 0.5 and m.band.concentration > 2
    for f in m.fields:
        total = float(m.particles[f].sum())
        assert float(m.grid[f].sum()) == pytest.approx(total, rel=ROUND_OFF, abs=FLOOR)
        assert np.allclose(m.slices[f].sum("y_slice").values, m.grid[f].values, rtol=ROUND_OFF, atol=FLOOR)
    assert int(m.grid["count"].sum()) == ds.sizes["particle"]
    # frame by shear displacement, and dissipation counted from the start of shearing
    k = energy.frame_index(ds, displacement=ds["shear_displacement"].values[-1])
    assert k == ds.sizes["frame"] - 1
    ms = energy.maps(ds, frame=k, phase="shear")
    kb = ms.baseline_frame
    # frame 1 is the last consolidation sample, one sample before shearing starts
    assert kb == 1 and ms.baseline_gap == pytest.approx(ds["time"].values[99] - ds["time"].values[100])
    fk = np.searchsorted(ds["time"].values, ds["frame_time"].values)
    expect = sum(ds[f"energy_{t}"].values[fk[k]] - ds[f"energy_{t}"].values[fk[kb]]
                 for t in energy.term_names(ds, "dissipation"))
    assert float(ms.particles["dissipated_total"].sum()) == pytest.approx(expect, rel=SHARES)
    summary = m.summary()
    assert set(summary["field"]) == set(m.fields)
    counts, edges = m.distribution("dissipated_total", bins=10)
    assert counts.sum() == int((m.particles["dissipated_total"].values > 0).sum()) and edges.size == 11


def test_shortest_interval_is_exact():
    from energy.maps import shortest_interval

    z = np.array([0.0, 1.0, 2.0, 3.0, 4.0, 5.0])
    w = np.array([1.0, 1.0, 5.0, 5.0, 1.0, 1.0])
    lo, hi, frac = shortest_interval(z, w, 0.5)
    assert (lo, hi) == (2.0, 3.0) and frac == pytest.approx(10 / 14)


# ---------------------------------------------------------------- a real short run
def test_particle_shares_sum_to_the_global_terms(pour):
    ds = energy.open_dataset(pour)
    t, ft = ds["time"].values, ds["frame_time"].values
    fk = np.array([int(np.argmin(np.abs(t - x))) for x in ft])
    assert np.allclose(t[fk], ft, rtol=0, atol=FRAME_TIME)
    kinds = energy.term_kinds(ds)
    checked = 0
    for name in ds.data_vars:
        if name.startswith("particle_dissipated_") or name == "particle_tangential_spring_residue":
            term = name[len("particle_"):]
            assert kinds[term] in ("dissipation", "model")
            s = ds[name].sum("particle").values
            g = ds[f"energy_{term}"].values[fk]
            scale = max(np.max(np.abs(g)), SHARE_SCALE_FLOOR)
            assert np.max(np.abs(s - g)) <= SHARES * scale, term
            checked += 1
    assert checked == 5
    el = ds["particle_elastic_energy"].sum("particle").values
    g = (ds["energy_elastic_normal"] + ds["energy_elastic_tangential"]).values[fk]
    assert np.allclose(el, g, rtol=SHARES, atol=SHARES * np.max(np.abs(g)))
    kin = ds["particle_kinetic_energy"].sum("particle").values
    g = (ds["energy_kinetic_translational"] + ds["energy_kinetic_rotational"]).values[fk]
    assert np.allclose(kin, g, rtol=SHARES, atol=ROUND_OFF * np.max(g))
    assert max(energy.shares_check(ds).values()) < SHARES
    # maps at every frame carry the same totals
    for k in range(ds.sizes["frame"]):
        m = energy.maps(ds, frame=k)
        assert float(m.grid["elastic"].sum()) == pytest.approx(el[k], rel=SHARES, abs=FLOOR)
        assert float(m.grid["kinetic"].sum()) == pytest.approx(kin[k], rel=SHARES, abs=FLOOR)


def test_balance_of_a_real_run_agrees_with_the_solver(pour):
    ds = energy.open_dataset(pour)
    b = energy.balance(ds)
    assert b.summary["stored_consistent"] is True
    assert np.allclose(b.series["residual"].values, ds["closure_residual"].values,
                       rtol=0, atol=BALANCE_VS_SOLVER * b.summary["scale"])
    # the solver's relative residual is |R| over the energy exchanged: at the end of a pour into
    # a closed box, the larger of the dissipation and the potential energy gravity released
    d_pot = abs(float(ds["energy_potential_gravity"].values[-1] - ds["energy_potential_gravity"].values[0]))
    exchanged = max(b.summary["dissipation"], d_pot)
    assert exchanged == d_pot or exchanged == b.summary["dissipation"]
    assert abs(b.summary["residual"]) / exchanged == pytest.approx(
        float(ds["closure_residual_relative"].values[-1]), rel=BALANCE_VS_SOLVER_RELATIVE)
    assert b.summary["residual_relative_dissipation"] == pytest.approx(
        abs(b.summary["residual"]) / b.summary["dissipation"], rel=ROUND_OFF)
    assert np.isnan(b.summary["residual_relative_work"])  # fixed walls do no work
    assert energy.check_wall_work(ds) == 0.0


def test_reader_agrees_with_dem_core_and_opens_lazily(pour):
    from dem_core.output import frame_contacts

    ds = energy.open_dataset(pour)
    assert energy.open_dataset(pour) is ds              # one handle per file
    for k in range(ds.sizes["frame"]):
        a, b = energy.frame_contacts(ds, k), frame_contacts(ds, k)
        assert np.array_equal(a["contact_i"].values, b["contact_i"].values)
        assert np.array_equal(a["contact_force_normal"].values, b["contact_force_normal"].values)
    lazy = energy.open_dataset(pour, chunks="lazy")
    assert lazy["position"].chunks is not None
    assert energy.maps(lazy, frame=-1).grid["count"].sum() == ds.sizes["particle"]


def test_analysis_imports_neither_numba_nor_the_solver():
    code = ("import sys, energy, postprocess, postprocess.report, postprocess.plots, postprocess.vtk;"
            "bad = [m for m in ('numba', 'dem_core.solver', 'dem_core.contact', 'dem_core.scene') if m in sys.modules];"
            "print(bad); sys.exit(1 if bad else 0)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
