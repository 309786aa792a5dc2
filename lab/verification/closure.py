"""The energy-closure residual of a multi-particle scene against the Courant number and its
observed order (``grainlab verify --closure``)."""
from __future__ import annotations

import math
import time


def closure_convergence(scene="pour", courants=(0.1, 0.05, 0.025), overrides=(), out=None):
    """The energy-closure residual of a multi-particle scene at several Courant numbers.

    Runs the scene (a preset name or a TOML path; by default ``pour``: 1,200 spheres poured
    into a box with damping, Mindlin friction, wall friction and rolling friction, then
    settled) to its duration at each C and reports |R| / D at the end (D the cumulative
    dissipation of the run), the largest |R| at any time over D, and the observed order
    log(R1/R2)/log(C1/C2). (The ratio |R(t)| / D(t) itself is meaningless at the first impacts,
    where D(t) is a millionth of its final value.) Returns a list of row dicts.
    """
    import os

    from dem_core.scene import Scene

    from dem_core.errors import UsageError

    if any(o.split("=", 1)[0].strip() == "simulation.courant" for o in overrides):
        raise UsageError("--set simulation.courant: the closure study sets the Courant number itself "
                         f"({', '.join(f'{c:g}' for c in courants)})")
    from dem_core.scenes import scene_path

    path = scene_path(scene)
    rows = []
    for C in courants:
        sc = Scene.from_toml(path, overrides=list(overrides) + [f"simulation.courant={C}"])
        sim = sc.build(threads=1)
        steps = int(round(sc.duration() / sim.dt))
        n_chunks = 50
        worst = 0.0
        t0 = time.perf_counter()
        for k in range(n_chunks):
            sim.advance(steps // n_chunks + (1 if k < steps % n_chunks else 0))
            e = sim.energies()
            residual, _ = sim.closure(e)
            worst = max(worst, abs(residual))
        diss = sum(e[t] - sim.initial[t] for t in e if t.startswith("dissipated"))
        if not diss > 0:
            raise UsageError(f"--closure {scene}: the scene dissipates no energy, so its closure residual "
                             "has no measure here; use a scene with damping or friction")
        rows.append({"courant": C, "dt": sim.dt, "steps": sim.step, "residual": residual,
                     "dissipation": diss, "residual_over_dissipation": abs(residual) / diss,
                     "max_residual_over_dissipation": worst / diss, "seconds": time.perf_counter() - t0})
    for a, b in zip(rows[:-1], rows[1:]):
        ok = a["residual"] != 0 and b["residual"] != 0
        b["order"] = (math.log(abs(a["residual"]) / abs(b["residual"])) / math.log(a["courant"] / b["courant"])
                      if ok else math.nan)
    if out is not None:
        print(f"closure residual of scene '{scene}' against the Courant number (R = W_b - dE - D - X at "
              "the end of the run; D = cumulative dissipation)", file=out)
        print(f"{'C':>6} {'dt [s]':>11} {'steps':>8} {'R [J]':>11} {'D [J]':>11} {'|R|/D':>9} "
              f"{'max_t|R|/D':>10} {'order':>6} {'wall [s]':>8}", file=out)
        for r in rows:
            order = f"{r['order']:.2f}" if "order" in r else "-"
            print(f"{r['courant']:>6g} {r['dt']:>11.4e} {r['steps']:>8d} {r['residual']:>11.3e} "
                  f"{r['dissipation']:>11.4e} {r['residual_over_dissipation']:>9.2e} "
                  f"{r['max_residual_over_dissipation']:>10.2e} {order:>6} {r['seconds']:>8.1f}", file=out)
    return rows
