"""The cap's approach speed in consolidation: one deposition, then the consolidation from that
same deposited state under several approach settings, one after another in one process.

    python -m lab.consolidation_approach [--scene mono-paper] [--threads 2]
        [--variant SPEED:LOAD ...] [--out reports/consolidation_approach.json]

A variant ``SPEED:LOAD`` sets ``protocol.servo_approach_speed`` [m/s] and
``protocol.servo_approach_load`` (the fraction of the target load at which the speed limit
drops to ``protocol.servo_max_speed``); ``0:1`` is the servo without an approach (the speed
limit ``servo_max_speed`` throughout). It prints and writes, for each variant, the
consolidation's simulated time, its steps and solver seconds, and the consolidated sample
(H0, porosity, coordination number), so that a faster approach is judged by the sample it
leaves as well as by the time it saves.
"""
from __future__ import annotations

import argparse
import datetime
import json
import time

from lab.bench.machine import git_state, machine_info


def main(argv=None):
    from dem_core import Scene
    from dem_core.checkpoint import checkpoint, continue_from, exact_state
    from dem_core.protocols.shear_test import ShearTest
    from dem_core.scenes import scene_path

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="mono-paper")
    ap.add_argument("--threads", default="2")
    ap.add_argument("--variant", action="append", default=None, help="SPEED:LOAD (repeatable)")
    ap.add_argument("--out", default=None, help="JSON file for the figures")
    a = ap.parse_args(argv)
    variants = a.variant or ["0:1", "0.25:0.1", "0.5:0.1"]
    scene = Scene.from_toml(scene_path(a.scene))
    threads = a.threads if a.threads == "auto" else int(a.threads)
    test = ShearTest.from_scene(scene, threads=threads, log=lambda *x: None)
    t0 = time.perf_counter()
    test.deposit(progress=True)
    deposition_seconds = time.perf_counter() - t0
    deposited = dict(checkpoint(test.sim), **exact_state(test.sim))
    proto = test.protocol_state()
    rows = []
    for v in variants:
        speed, load = (float(x) for x in v.split(":"))
        continue_from(test.sim, deposited)
        test.load_protocol_state(json.loads(json.dumps(proto)))
        test.protocol["servo_approach_speed"] = speed
        test.protocol["servo_approach_load"] = load
        step0, t_start = test.sim.step, test.sim.time
        c0 = time.perf_counter()
        test.consolidate(progress=True)
        r = test.results
        row = {"variant": v, "approach_speed": speed, "approach_load": load,
               "consolidation_time": test.sim.time - t_start, "steps": test.sim.step - step0,
               "solver_seconds": time.perf_counter() - c0,
               "approach_end_time": r.get("approach_end_time", float("nan")) - t_start,
               "H0": r["sample_height_H0"], "porosity": r["porosity"],
               "coordination_number": r["coordination_number"],
               "normal_stress_measured": r["normal_stress_measured"]}
        r.pop("approach_end_time", None)
        rows.append(row)
        print(json.dumps(row), flush=True)
    out = {"git": git_state(), "machine": machine_info(),
           "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
           "scene": a.scene, "threads": a.threads, "deposition_time": test.results["deposition_time"],
           "deposition_seconds": deposition_seconds, "variants": rows}
    if a.out:
        with open(a.out, "w") as fh:
            json.dump(out, fh, indent=1)
    return out


if __name__ == "__main__":
    main()
