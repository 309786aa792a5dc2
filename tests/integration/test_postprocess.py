"""postprocess/: shear response, force networks, fabric, figures, VTK export, reports, CLI."""
import math
import os

import numpy as np
import pytest

import energy
import postprocess
from postprocess import plots as P
from postprocess.vtk import read_vtp
from synthetic_runs import (DILATANCY, GAMMA_PEAK, SIGMA_N, TAU_PEAK, TAU_RES, U_MAX, shear_dataset)
from small_runs import short_pour
from tolerances import (CSV_DIGITS, DILATION_ANGLE, FORMULA5_SUM, GRADING, GRADING_RATIO, PRINCIPAL_ANGLE,
                        REPORT_PERCENT, REPORT_TABLE, RESIDUAL_STRESS, ROUND_OFF)


@pytest.fixture(scope="module")
def shear():
    return shear_dataset()


@pytest.fixture(scope="module")
def shear_file(tmp_path_factory, shear):
    path = tmp_path_factory.getbasetemp() / "synthetic_shear.nc"
    if not path.exists():
        shear.to_netcdf(path)
    return path


@pytest.fixture(scope="module")
def pour(tmp_path_factory):
    return short_pour(tmp_path_factory)


# ---------------------------------------------------------------- shear response
def test_shear_response_recovers_the_known_curve(shear):
    r = postprocess.shear_response(shear)
    v = r.values
    n_shear = int((shear["phase"].values == 2).sum())
    assert v["samples"] == n_shear == r.curve.sizes["time"]
    dgamma = U_MAX / shear.attrs["sample_height_H0"] / (n_shear - 1)
    assert abs(v["gamma_at_peak"] - GAMMA_PEAK) <= dgamma
    assert v["tau_peak"] == pytest.approx(TAU_PEAK, rel=dgamma / GAMMA_PEAK)
    assert v["tau_residual"] == pytest.approx(TAU_RES, rel=RESIDUAL_STRESS)
    assert v["stress_ratio_peak"] == pytest.approx(v["tau_peak"] / SIGMA_N, rel=ROUND_OFF)
    assert v["friction_angle_peak"] == pytest.approx(math.degrees(math.atan(v["tau_peak"] / SIGMA_N)))
    assert v["dilation_angle_max"] == pytest.approx(math.degrees(math.atan(DILATANCY)), abs=DILATION_ANGLE)
    assert v["dilation_angle_at_peak"] == pytest.approx(math.degrees(math.atan(DILATANCY)), abs=DILATION_ANGLE)
    assert v["formula5_imbalance"] == pytest.approx(0.0, abs=ROUND_OFF)
    assert np.all(np.isfinite(r.curve["tau"].values))
    assert "tau_peak" in r.to_markdown()


def test_shear_response_derives_tau_from_the_force_and_area(shear):
    reduced = shear.drop_vars(["shear_stress", "stress_ratio", "shear_strain"])
    r = postprocess.shear_response(reduced)
    full = postprocess.shear_response(shear)
    assert np.allclose(r.curve["tau"].values, full.curve["tau"].values, rtol=ROUND_OFF)
    assert np.allclose(r.curve["gamma"].values, full.curve["gamma"].values, rtol=ROUND_OFF)
    assert np.allclose(r.curve["stress_ratio"].values, full.curve["stress_ratio"].values, rtol=ROUND_OFF)


def test_shear_response_rejects_a_non_shear_run(pour):
    with pytest.raises(ValueError, match="not a shear-box dataset"):
        postprocess.shear_response(pour)


def test_formula5_sums_and_wall_forces(shear):
    f5 = postprocess.formula5_terms(shear)
    ph = shear["phase"].values == 2
    assert np.allclose(f5["F_st"].values[ph], shear["shear_force_upper"].values[ph], rtol=ROUND_OFF)
    assert np.allclose(f5["F_sb"].values[ph], shear["shear_force_lower"].values[ph], rtol=ROUND_OFF)
    fw = postprocess.formula5_from_walls(shear)
    assert np.allclose(fw["F_st"][ph], shear["shear_force_upper"].values[ph], rtol=ROUND_OFF)
    assert np.allclose(fw["F_sb"][ph], shear["shear_force_lower"].values[ph], rtol=ROUND_OFF)
    wf = postprocess.wall_forces(shear)
    assert np.allclose(wf["total"].values, -shear["wall_force"].values)
    # the friction and normal-contact parts of each half's force add up to it (Fig. 6)
    fn = postprocess.formula5_from_walls(shear, part="normal")
    ft = postprocess.formula5_from_walls(shear, part="tangential")
    for k in ("F_st", "F_sb"):
        assert np.allclose(fn[k] + ft[k], fw[k], rtol=ROUND_OFF, atol=0)
        assert np.allclose(ft[k][ph], 0.2 * fw[k][ph], rtol=ROUND_OFF)        # the synthetic split is 80 / 20
    with pytest.raises(ValueError, match="part must be one of"):
        postprocess.formula5_from_walls(shear, part="friction")


# ---------------------------------------------------------------- forces
def test_force_network_segments(shear):
    k = -1
    c = energy.frame_contacts(shear, shear.sizes["frame"] - 1)
    net = postprocess.force_network(shear, k)
    assert net.sizes["segment"] == c.sizes["contact"]
    npart = shear.attrs["n_particle"]
    wall = c["contact_j"].values >= npart
    assert np.array_equal(net["is_wall"].values, wall)
    pos = shear["position"].isel(frame=k).values
    i, j = c["contact_i"].values, c["contact_j"].values
    assert np.allclose(net["a0"].values, pos[i, 0]) and np.allclose(net["b0"].values, pos[i, 2])
    assert np.allclose(net["a1"].values[~wall], pos[j[~wall], 0])
    assert np.allclose(net["b1"].values[wall], c["contact_point"].values[wall, 2])
    assert np.allclose(net["force_normal"].values, np.linalg.norm(c["contact_force_normal"].values, axis=1))
    assert postprocess.force_network(shear, k, include_walls=False).sizes["segment"] == int((~wall).sum())
    w = postprocess.line_widths(net["force_normal"].values, max_width=4.0)
    fn = net["force_normal"].values
    assert w.max() == pytest.approx(4.0) and np.allclose(w[fn > 0.02 * fn.max()], 4.0 * fn[fn > 0.02 * fn.max()] / fn.max())


def test_fabric_of_the_lattice(shear):
    fb = postprocess.fabric(shear, 0, bins=36)
    # simple cubic lattice of a x b x c spheres: a-1 neighbours per row along x, etc.
    pos = shear["position"].isel(frame=0).values
    a, b, c = (np.unique(np.round(pos[:, d], 9)).size for d in range(3))
    nx, ny, nz = (a - 1) * b * c, a * (b - 1) * c, a * b * (c - 1)
    assert fb.n_contacts == nx + ny + nz
    assert fb.counts.sum() == 2 * (nx + nz)                    # y normals have no x-z angle
    assert np.array_equal(fb.counts[:18], fb.counts[18:])       # centrally symmetric
    assert fb.anisotropy == pytest.approx((nx - nz) / (nx + nz))
    assert fb.principal_angle == pytest.approx(0.0, abs=PRINCIPAL_ANGLE) or fb.principal_angle == pytest.approx(np.pi)
    assert np.trace(fb.tensor) == pytest.approx(1.0)
    assert fb.tensor[0, 0] == pytest.approx(nx / fb.n_contacts)


# ---------------------------------------------------------------- figures
def _check_figure(fig, path):
    bad = P.text_overlaps(fig)
    assert bad == [], f"overlapping texts in {path.name}: {bad}"
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        if hasattr(ax, "_colorbar"):
            assert "[" in ax.get_ylabel() + ax.get_xlabel(), f"colorbar without units in {path.name}"
        elif ax.name == "polar":
            assert "[" in ax.get_xlabel(), f"polar axes without units in {path.name}"
        else:
            assert "[" in ax.get_xlabel() and "[" in ax.get_ylabel(), \
                f"axis without units in {path.name}: {ax.get_title()!r}"
    P.save(fig, str(path), dpi=60)
    assert path.stat().st_size > 5000


def test_every_figure_is_labelled_and_free_of_overlaps(shear, tmp_path):
    m = energy.maps(shear, frame=-1, phase="shear")
    figs = {
        "shear_response": lambda: P.shear_response_figure([shear, shear], ["a", "b"]),
        "wall_forces": lambda: P.wall_forces_figure(shear),
        "formula5": lambda: P.formula5_figure(shear),
        "shear_forces": lambda: P.shear_forces_figure(shear),
        "balance": lambda: P.work_energy_balance_figure(shear, "shear"),
        "terms": lambda: P.energy_terms_figure(shear, "shear"),
        "external_work": lambda: P.external_work_figure(shear, "shear"),
        "maps": lambda: P.energy_maps_figure(m),
        "distribution": lambda: P.energy_distribution_figure(m),
        "network": lambda: P.force_network_figure(shear, displacements=[0.0, U_MAX]),
        "fabric": lambda: P.fabric_figure(shear),
        "overlay_tau": lambda: P.overlay_figure([shear, shear], "tau", ["a", "b"]),
        "overlay_term": lambda: P.overlay_figure([shear, shear], "dissipated_sliding_friction", ["a", "b"], phase="shear"),
    }
    for name, build in figs.items():
        fig = build()
        _check_figure(fig, tmp_path / f"{name}.png")
    # one curve per run in an overlay
    fig = P.overlay_figure([shear, shear, shear], "epsilon_v", ["a", "b", "c"])
    assert len(fig.axes[0].get_lines()) == 3


def test_text_overlaps_detects_an_overlap():
    from matplotlib.figure import Figure

    fig = Figure(figsize=(3, 2))
    ax = fig.add_subplot()
    ax.set_title("a title that is long enough")
    ax.text(0.5, 1.02, "a title that is long enough", transform=ax.transAxes, ha="center")
    assert P.text_overlaps(fig)


# ---------------------------------------------------------------- VTK
@pytest.mark.parametrize("encoding", ["raw", "ascii"])
def test_vtk_export_round_trip(shear, tmp_path, encoding):
    out = postprocess.export_vtk(shear, tmp_path, frames=[0, -1], encoding=encoding)
    assert len(out["particles"]) == 2 and os.path.exists(out["pvd"])
    k = shear.sizes["frame"] - 1
    p = read_vtp(out["particles"][1])
    assert np.allclose(p["Points/Points"], shear["position"].isel(frame=k).values)
    assert np.allclose(p["PointData/radius"], shear["radius"].values)
    total = sum(shear[f].isel(frame=k).values for f in shear.data_vars if f.startswith("particle_dissipated_"))
    assert np.allclose(p["PointData/dissipated_total"], total)
    assert np.allclose(p["PointData/kinetic_energy"], shear["particle_kinetic_energy"].isel(frame=k).values)
    assert p["piece"]["NumberOfVerts"] == shear.sizes["particle"]
    c = read_vtp(out["contacts"][1])
    fc = energy.frame_contacts(shear, k)
    assert c["piece"]["NumberOfLines"] == fc.sizes["contact"]
    assert np.allclose(c["CellData/force_normal"], fc["contact_force_normal"].values)
    assert np.array_equal(c["Lines/offsets"], 2 * np.arange(1, fc.sizes["contact"] + 1))
    w = read_vtp(out["walls"][1])
    assert w["piece"]["NumberOfPolys"] == shear.sizes["wall"]
    assert w["Points/Points"].shape == (4 * shear.sizes["wall"], 3)
    with open(out["pvd"]) as fh:
        pvd = fh.read()
    for f in out["particles"] + out["contacts"] + out["walls"]:
        assert os.path.basename(f) in pvd
    assert f'timestep="{float(shear["frame_time"].values[k]):.17g}"' in pvd


# ---------------------------------------------------------------- reports and CLI
def _check_report(outdir, must):
    md = (outdir / "README.md").read_text()
    for s in must:
        assert s in md, f"{s!r} missing from the report"
    assert "not drawn" not in md
    pngs = sorted(outdir.glob("*.png"))
    for p in pngs:
        assert p.stat().st_size > 5000, p
        assert f"({p.name})" in md
    return md, [p.name for p in pngs]


def test_report_of_a_real_non_shear_run(pour, tmp_path):
    from grainlab.cli import main

    out = tmp_path / "rep"
    assert main(["report", str(pour), "-o", str(out), "--dpi", "50"]) == 0
    ds = energy.open_dataset(pour)
    md, pngs = _check_report(out, [f"grainlab report {pour} -o {out} --dpi 50", ds.attrs["title"],
                                   ds.attrs["contact_model"], "time step dt", "Courant number C",
                                   "Energy closure (whole run)", "Not a shear-box run"])
    assert md.splitlines()[5] == f"grainlab report {pour} -o {out} --dpi 50"
    assert {"energy_terms.png", "work_energy_balance.png", "energy_maps.png", "force_network.png",
            "contact_split.png"} <= set(pngs)
    assert "shear_response.png" not in pngs
    # the split table: sphere-sphere + sphere-wall = the term, as the ledger holds it
    split = energy.contact_split(pour)
    row = [l for l in md.splitlines() if l.startswith("| D_f (sliding friction) |")][-1].split("|")
    total, spheres, walls = (float(row[k]) for k in (2, 3, 4))
    assert total == pytest.approx(float(split["dissipated_sliding_friction_spheres"].values[-1])
                                  + float(split["dissipated_sliding_friction_walls"].values[-1]), rel=REPORT_TABLE)
    assert spheres + walls == pytest.approx(total, rel=REPORT_TABLE)


def test_report_of_shear_runs_with_overlays(shear_file, tmp_path):
    out = tmp_path / "rep"
    path = postprocess.make_report([shear_file, shear_file], out, command="grainlab report x.nc y.nc -o rep",
                                   dpi=50, labels=["mu=0.1", "mu=0.9"],
                                   overlays=["tau", "epsilon_v", "stress_ratio", "dissipated_sliding_friction",
                                             "dissipation", "work", "closure"])
    assert path == str(out / "README.md")
    md, pngs = _check_report(out, ["grainlab report x.nc y.nc -o rep", "Energy closure (shear)", "Shear response",
                                   "Dissipation band", "## Overlays", "### Against the paper", "### Sample"])
    assert md.count("| Fig. 7 | the total work of all forces equals the energy variation |") == 2     # one per run
    for name in ("shear_response", "shear_forces", "formula5", "energy_terms_shear", "energy_maps", "fabric",
                 "grain_size"):
        assert f"run1_{name}.png" in pngs and f"run2_{name}.png" in pngs
    for q in ("tau", "epsilon_v", "stress_ratio", "dissipated_sliding_friction", "dissipation", "work", "closure"):
        assert f"overlay_{q}.png" in pngs


def test_vtk_command(shear_file, tmp_path):
    from grainlab.cli import main

    assert main(["vtk", str(shear_file), "-o", str(tmp_path), "--frames", "-1"]) == 0
    assert (tmp_path / "run.pvd").exists() and len(list(tmp_path.glob("particles_*.vtp"))) == 1
    assert main(["vtk", str(tmp_path / "missing.nc"), "-o", str(tmp_path)]) == 2


# ---------------------------------------------------------------- figure defects that stay fixed
def test_every_wall_and_every_term_has_its_own_colour(shear):
    fig = P.wall_forces_figure(shear)
    names = energy.wall_names(shear)
    assert len(names) > 10          # more walls than the default 10-colour cycle
    colors = [tuple(line.get_color()) if not isinstance(line.get_color(), str) else line.get_color()
              for line in fig.axes[0].get_lines()]
    assert len(colors) == len(names) and len(set(colors)) == len(names)
    over = P.energy_terms_figure(shear, "shear").axes[0]
    term_colors = [str(line.get_color()) for line in over.get_lines()]
    assert len(set(term_colors)) == len(term_colors)


def test_formula5_curves_are_the_signed_terms_and_add_up_to_each_total(shear):
    from postprocess import shear as S

    fig = P.formula5_figure(shear)
    f5 = S.formula5_terms(shear)
    idx = S.shear_samples(shear)
    scale, _unit = P.si_scale(np.concatenate([f5[k].values[idx] for k in f5.data_vars]), "N")
    for a, table, total in ((fig.axes[0], S.FORMULA5_UPPER, "F_st"), (fig.axes[1], S.FORMULA5_LOWER, "F_sb")):
        lines = {line.get_label(): np.asarray(line.get_ydata(), dtype=float) for line in a.get_lines()}
        terms = [k for k in lines if k != total]
        assert terms and total in lines
        for label in terms:
            name = label[1:].split(" ")[0]
            sign = -1.0 if label.startswith("-") else 1.0
            data = f5[name].values[idx]
            # the legend's sign is the sign of the plotted data relative to the term
            assert np.allclose(lines[label], sign * data * scale, rtol=ROUND_OFF, atol=0.0)
        assert np.allclose(sum(lines[k] for k in terms), lines[total], rtol=FORMULA5_SUM,
                           atol=FORMULA5_SUM * np.max(np.abs(lines[total])))


def test_log_axes_are_bound_by_the_data(shear):
    fig = P.overlay_figure([shear, shear], "closure_residual_relative", ["a", "b"])
    a = fig.axes[0]
    r = np.abs(energy.balance(shear).series["residual_relative"].values)
    r = r[r > 0]
    lo, hi = a.get_ylim()
    assert np.isfinite(lo) and np.isfinite(hi)
    assert r.min() / 10 <= lo <= r.min() and r.max() <= hi <= 10 * r.max()
    over = P.energy_terms_figure(shear, "shear").axes[0]
    v = np.concatenate([np.asarray(line.get_ydata(), dtype=float) for line in over.get_lines()])
    v = v[np.isfinite(v) & (v > 0)]
    lo, hi = over.get_ylim()
    assert v.min() / 10 <= lo <= v.min() and v.max() <= hi <= 10 * v.max()


def test_a_field_that_is_zero_everywhere_is_named_not_drawn(shear):
    m = energy.maps(shear, frame=-1, phase="shear")
    field = m.fields[0]
    m.particles[field] = m.particles[field] * 0.0
    fig = P.energy_distribution_figure(m)
    hist = fig.axes[0]
    drawn = [p.get_label() for p in hist.patches]
    label = field.replace("dissipated_", "D: ").replace("_", " ")
    assert label not in drawn and len(drawn) == sum(
        1 for f in m.fields if np.any(np.asarray(m.particles[f].values) > 0))
    assert label in fig._suptitle.get_text()


# ---------------------------------------------------------------- measured curves (paper Fig. 3)
def _measured_csv(path, shear, label="bench test", shift=0.0):
    """A 'measurement': the synthetic run's own curve, every 5th point and its peak, stress ratio
    shifted."""
    r = postprocess.shear_response(shear).curve
    keep = np.union1d(np.arange(0, r["gamma"].size, 5), [int(np.argmax(r["stress_ratio"].values))])
    g = r["gamma"].values[keep] * 100
    sr = r["stress_ratio"].values[keep] * (1.0 + shift)
    ev = r["epsilon_v"].values[keep] * 100
    rows = "\n".join(f"{a:.9g},{b:.9g},{c:.9g}" for a, b, c in zip(g, sr, ev))
    path.write_text(f"# label: {label}\n# a comment\nshear_strain_percent,stress_ratio,vertical_strain_percent\n{rows}\n")
    return path


def test_report_compares_runs_with_a_measured_curve(shear_file, shear, tmp_path):
    from grainlab.cli import main
    from postprocess.compare import read_measured

    csv_path = _measured_csv(tmp_path / "lab.csv", shear, shift=0.10)
    m = read_measured(csv_path)
    assert m.label == "bench test" and m.vertical_strain_percent is not None
    sim_peak = postprocess.shear_response(shear).values["stress_ratio_peak"]
    assert m.peak[0] == pytest.approx(1.10 * sim_peak, rel=CSV_DIGITS)      # the peak row is kept
    out = tmp_path / "report"
    assert main(["report", str(shear_file), "-o", str(out), "--compare", str(csv_path)]) == 0
    text = (out / "README.md").read_text()
    assert "## Against measurements" in text and "--compare" in text
    assert (out / "compare_measured.png").stat().st_size > 5000
    # the table's peak difference: the simulation is 1/1.1 of the 'measurement'
    line = [l for l in text.splitlines() if "peak difference" in l][0]
    assert float(line.split("|")[3].strip().rstrip("%").strip()) == pytest.approx((1 / 1.10 - 1) * 100,
                                                                                abs=REPORT_PERCENT)
    fig = P.compare_figure([shear], [m], ["run"])
    markers = [l for l in fig.axes[0].get_lines() if l.get_linestyle() in ("None", "none")]
    assert len(markers) == 1 and len(markers[0].get_xdata()) == len(m.gamma_percent)


@pytest.mark.parametrize("content, message", [
    ("stress_ratio\n0.1\n0.2\n", "lacks column(s) shear_strain_percent"),
    ("shear_strain_percent,stress_ratio\n0,0.1\n1,abc\n", "line 3, column stress_ratio: 'abc' is not a number"),
    ("shear_strain_percent,stress_ratio\n2,0.1\n1,0.2\n", "decreases"),
    ("shear_strain_percent,stress_ratio\n0,0.1\n", "at least two data rows"),
])
def test_a_bad_measured_curve_gets_one_clear_line(shear_file, tmp_path, capsys, content, message):
    from grainlab.cli import main

    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    assert main(["report", str(shear_file), "-o", str(tmp_path / "r"), "--compare", str(bad)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0] and "bad.csv" in err[0]


# ---------------------------------------------------------------- grain size (Fig. 11)
def test_grain_size_recovers_the_grading_a_sample_was_drawn_from():
    import xarray as xr

    from dem_core.scenes.sample import sample_diameters
    from postprocess.grading import grain_size, percent_diameter

    table = [[0.0015, 0.0], [0.0018, 15.0], [0.0021, 35.0], [0.0024, 60.0], [0.0027, 82.0], [0.0030, 100.0]]
    d = sample_diameters(table, 20000, seed=3)
    ds = xr.Dataset({"radius": ("particle", d / 2), "mass": ("particle", 2430.0 * np.pi / 6 * d ** 3)},
                    attrs={"grading_diameter": [r[0] for r in table],
                           "grading_percent_passing": [r[1] for r in table]})
    g = grain_size(ds)
    assert g.percent_finer[-1] == pytest.approx(100.0) and np.all(np.diff(g.percent_finer) >= 0)
    # at every interior point of the table, the mass below its diameter is its percent passing
    for dk, pk in table[1:-1]:
        assert percent_diameter(g.diameter, g.percent_finer, pk) == pytest.approx(dk, rel=GRADING)
    # D60 is a table point; D10 lies in the first interval, log-linear in the mass
    assert g.characteristic["D60"] == pytest.approx(0.0024, rel=GRADING)
    d10 = math.exp(math.log(0.0015) + 10 / 15 * (math.log(0.0018) - math.log(0.0015)))
    assert g.characteristic["D10"] == pytest.approx(d10, rel=GRADING)
    assert g.uniformity == pytest.approx(0.0024 / d10, rel=GRADING_RATIO)
    # a mono-disperse sample: every D is its diameter, Cu = Cc = 1
    mono = grain_size(xr.Dataset({"radius": ("particle", np.full(50, 1e-3))}))
    assert set(mono.characteristic.values()) == {2e-3} and mono.uniformity == 1.0 and mono.curvature == 1.0
    fig = P.grain_size_figure(ds)
    assert len(fig.axes[0].get_lines()) == 5 and P.text_overlaps(fig) == []


# ---------------------------------------------------------------- against the paper
def test_the_paper_claims_of_one_run_use_the_runs_own_numbers(shear):
    from postprocess.paper import AGREES, run_claims, to_markdown

    claims = run_claims(shear)
    by = {(c.figure, c.paper[:30]): c for c in claims}
    text = to_markdown(claims)
    assert text.count("\n") == len(claims) + 1
    b = energy.balance(shear, "shear")
    closure = [c for c in claims if c.figure == "Fig. 7" and "equals" in c.paper][0]
    assert f"{b.summary['residual_relative']:.2e}" in closure.grainlab and closure.verdict == AGREES
    # 'mainly dissipated by friction': D_f / W from the closure table, independently
    rows = b.table.set_index("name")
    share = rows.loc["dissipated_sliding_friction", "change [J]"] / b.summary["work"]
    fig8 = [c for c in claims if c.figure == "Fig. 8"][0]
    assert f"{share:.1%}" in fig8.grainlab and fig8.verdict == (AGREES if share > 0.5 else "differs")
    peak = postprocess.shear_response(shear).values["stress_ratio_peak"]
    assert f"{peak:.3f}" in by[("Fig. 3", "tau = force on the fixed (lowe")].grainlab


def test_the_paper_claims_of_a_friction_study_follow_the_trends():
    from postprocess.paper import AGREES, DIFFERS, sweep_claims

    mu = [0.9, 0.1, 0.5, 0.3]                          # any order
    peak = {0.1: 0.30, 0.3: 0.45, 0.5: 0.52, 0.9: 0.55}     # rising, ever less steeply
    values = {"stress_ratio_peak": [peak[m] for m in mu],
              "shear_dissipation": [0.8, 1.0, 0.9, 1.0],     # falls at the top: not monotonic
              "energy_dissipated_sliding_friction": [4.0, 1.0, 3.0, 2.0]}
    claims = {c.paper: c for c in sweep_claims(mu, values)}
    assert claims["the shear stress grows with the inter-particle friction"].verdict == AGREES
    assert claims["the influence of friction is larger at low coefficients"].verdict == AGREES
    assert "0.75, 0.35, 0.075" in claims["the influence of friction is larger at low coefficients"].grainlab
    assert claims["the energy dissipated during shear grows with the friction coefficient"].verdict == DIFFERS
    assert claims["more energy dissipates by friction as mu grows"].verdict == AGREES
    assert len(claims) == 4                             # no rolling or rotation values given: no rows
