"""One whole shear run into a dataset (``run_shear_test``): the phases of
``shear_test.ShearTest`` in order, the consolidated sample stored as a checkpoint in the dataset
(group ``checkpoint``, with its preparation key) and the restart from such a checkpoint, the
shear checkpoint kept through every phase and the resume from it in the phase it was written in
(``shear_resume``), the run's status when it stops (complete, interrupted, failed in which
phase), and its summary.
"""
from __future__ import annotations

import json
import time as _time

from ..errors import SceneError
from ..output import RunWriter, portable_path
from ..scenes.sample import mass_grading
from ..scenes.shear_box import preparation_key
from ..scenes.shear_names import PHASES, SHEAR_TIME
from .shear_summary import accuracy_warnings, analyse
from .shear_test import ShearTest


def shear_attrs(test: ShearTest) -> dict:
    """The box's geometry and the sample's measured numbers as dataset attributes."""
    box, r = test.box, test.results
    attrs = {
        "box_length": box.length, "box_width": box.width, "box_height": box.top,
        "shear_plane_height": box.lower_height, "area_A0": box.area,
        "normal_stress_target": box.normal_stress, "target_displacement": box.target_displacement,
        "mean_diameter": box.mean_diameter, "rim_width": box.rim_width,
        "particle_material": box.particle_material, "wall_material": box.wall_material,
        "scene_kind": "shear_box",
    }
    if box.grading is not None:
        d, p = box.grading
        attrs["grading_diameter"] = d
        attrs["grading_percent_passing"] = p
        attrs["generated_percent_passing"] = mass_grading(2 * box.radius, d)
    for key in ("sample_height_H0", "porosity", "coordination_number", "coordination_number_with_walls",
                "shear_speed", "inertial_number", "normal_stress_measured"):
        if key in r:
            attrs[key] = r[key]
    if "shear_start_time" in r:
        attrs["shear_start_time"] = r["shear_start_time"]
    return attrs



def run_shear_test(scene, output, *, progress=True, threads=None, log=print, from_checkpoint=None, resume=False):
    """Prepare, consolidate and shear; write ``output``; return the summary dict.

    The consolidated state is stored in the dataset (group ``checkpoint``, with the
    preparation key). ``from_checkpoint`` names a dataset holding one: preparation is then
    skipped and the run starts at shearing from that sample (its key must match this scene's).
    ``resume``: if ``output`` holds a shear checkpoint of this scene (``shear_resume``; written
    in deposition, consolidation or shear), carry its run on from there, in that phase, keeping
    what it wrote before; a complete run is only reported; with nothing to resume the run starts
    from the beginning.
    """
    from ..api import describe
    from ..checks import output_file
    from ..output import read_checkpoint
    from ..checkpoint import checkpoint, restore
    from .shear_resume import GROUP, PrepCheckpoints, ShearCheckpoints, resume_point, settings_hash, shear_settings

    t_start = _time.perf_counter()
    output_file(output, inputs=[scene.source, from_checkpoint])     # before the compile
    point = None
    if resume:
        point, why = resume_point(scene, output)
        if point == "complete":
            log(f"{output}: its run is complete; nothing to resume")
            return why
        if point is None:
            log(f"nothing to resume ({why}): the run starts from the beginning")
    ck = read_checkpoint(from_checkpoint) if from_checkpoint is not None and point is None else None
    test = ShearTest.from_scene(scene, threads=threads, log=log, build=point is None)
    box, sim = test.box, (test.sim if point is None else point.start(test))
    key = preparation_key(scene)
    settings = shear_settings(scene)
    log(describe(sim))
    log(f"shear box {box.length * 1e3:.4g} x {box.width * 1e3:.4g} mm, shear plane at "
        f"{box.lower_height * 1e3:.4g} mm, {sim.P.position.shape[0]} spheres (mean d = "
        f"{box.mean_diameter * 1e3:.4g} mm), sigma_n = {box.normal_stress / 1e3:.4g} kPa")
    if ck is not None:
        if ck.get("preparation_key") != key:
            raise SceneError(f"{from_checkpoint}: its sample was prepared with other settings "
                             f"(key {ck.get('preparation_key')} vs this scene's {key}); a checkpoint "
                             "seeds only runs that differ in shear-phase settings")
    if point is not None:
        point.set_aside()
    writer = RunWriter(output, sim, scene_toml=scene.text_with_overrides(), title=scene.title,
                       extra_time=SHEAR_TIME, phase_names=PHASES, contacts=scene.data["output"]["contacts"])
    status = "complete"
    clock = {"wall": t_start}
    # the phase a resumed run carries on in (None: a new run, or one seeded by a checkpoint)
    resumed = None if point is None else point.phase
    try:
        writer.set_attrs(**shear_attrs(test), preparation_key=key)
        if point is not None:
            point.seed(writer, test, clock, log=log)
        if resumed in ("deposition", "consolidation") or (point is None and ck is None):
            if resumed is None:
                writer.sample("deposition", test.extra(sim))
                writer.frame("deposition")
            prep = PrepCheckpoints(writer, test, key, settings, clock)
            if resumed != "consolidation":
                test.deposit(writer, progress, on_sample=prep, resume=resumed == "deposition")
            test.consolidate(writer, progress, on_sample=prep, resume=resumed == "consolidation")
            test.results["shear_start_time"] = sim.time
            writer.write_checkpoint(checkpoint(sim), preparation_key=key,
                                    **{k: v for k, v in test.results.items() if isinstance(v, float)})
        elif point is None:
            restore(sim, ck)
            test.phase = "consolidation"
            for k in ("sample_height_H0", "porosity", "coordination_number", "coordination_number_with_walls",
                      "deposition_time", "consolidation_time", "normal_stress_measured", "shear_start_time"):
                if k in ck:
                    test.results[k] = float(ck[k])
            test.H0 = test.results["sample_height_H0"]
            sim._time_base = float(ck["time"])
            sim._step_base = sim.step
            writer.set_attrs(seeded_from=portable_path(from_checkpoint))
            log(f"sample from checkpoint {from_checkpoint}: H0 = {test.H0 * 1e3:.3f} mm, porosity "
                f"{test.results['porosity']:.4f}")
            writer.sample("consolidation", test.extra(sim))
            writer.frame("consolidation")
        writer.set_attrs(**shear_attrs(test), shear_settings=json.dumps(settings),
                         shear_settings_hash=settings_hash(settings))
        clock["shear"] = _time.perf_counter()
        test.shear(writer, progress, on_sample=ShearCheckpoints(writer, test, key, settings, clock),
                   resume=resumed == "shear")
        test.results["shear_seconds"] = _time.perf_counter() - clock["shear"] + clock.get("shear_before", 0.0)
        # the summary goes into the dataset before it is closed (one consolidation, no rewrite)
        summary = dict(test.results)
        writer.set_attrs(**shear_attrs(test))
        summary.update(analyse(writer.time_series()))
        summary["wall_seconds"] = _time.perf_counter() - clock["wall"]
        sim = test.sim
        summary["solver_seconds"] = sim.wall_seconds
        summary["compile_seconds"] = sim.compile_seconds
        summary["steps"] = sim.step
        summary["tangential_model"] = sim.requested_tangential
        summary["warnings"] = accuracy_warnings(summary, sim) + list(sim.warnings)
        writer.set_attrs(summary=json.dumps(summary))
        writer.drop_checkpoint(GROUP)                   # a complete run has nothing to resume
    except KeyboardInterrupt as exc:
        status = f"{getattr(exc, 'verb', 'interrupted')} at step {test.sim.step} (phase {test.phase})"
        raise
    except Exception as exc:
        status = f"failed in phase {test.phase}: {type(exc).__name__}: {exc}"
        exc.during_run = True            # an error of the run, not of its input (exit status 3)
        raise
    finally:
        writer.set_attrs(**shear_attrs(test))
        writer.close(status)
    for w in summary["warnings"]:
        if w not in sim.warnings:
            log(f"warning: {w}")
    log("summary: peak stress ratio {peak_stress_ratio:.4f} at gamma = {shear_strain_at_peak:.4f} "
        "(vertical strain {vertical_strain_at_peak:+.4f}); residual {residual_stress_ratio:.4f}; "
        "dilation at end {final_vertical_strain:+.4f}; servo within {servo_p95_deviation:.2%} "
        "(95 % of samples; {servo_max_deviation:.2%} at worst); F_st vs F_sb within "
        "{formula5_p95_mismatch:.2%} of peak (95 %; {formula5_max_mismatch:.2%} at worst); shear-phase closure residual "
        "{shear_closure_relative_to_work:.2e} of the boundary work; wall time {wall_seconds:.1f} s".format(**summary))
    return summary
