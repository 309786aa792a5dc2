"""``run(scene, output)``: build a scene, run it to its duration, write the dataset."""
from __future__ import annotations


from .errors import SimulationError
from .ledger import E_KR, E_KT
from .output import RunWriter
from .runner import run_phase
from .scene import Scene


def health(sim, e=None) -> dict:
    """One-line run health: closure residual, largest overlap ratio, kinetic energy."""
    e = sim.energies() if e is None else e
    residual, rel = sim.closure(e)
    return {"time": sim.time, "steps": sim.step, "closure_residual": residual,
            "closure_residual_relative": rel, "max_overlap_ratio": e["max_overlap_ratio"],
            "kinetic": e[E_KT] + e[E_KR],
            "wall_seconds": sim.wall_seconds, "compile_seconds": sim.compile_seconds}


def describe(sim) -> str:
    return (f"{sim.P.position.shape[0]} particles, {len(sim.walls)} walls; "
            f"dt = {sim.dt:.4e} s (C = {sim.courant:.3g} x Rayleigh time {sim.rayleigh_time:.4e} s); "
            f"model: {sim.spec.canonical()}; "
            + (f"device cuda: {sim._cuda.device_name}" if getattr(sim, "_cuda", None) is not None
               else f"threads {sim.threads}") + f"; compile {sim.compile_seconds:.1f} s")


def run(scene, output, *, progress=True, threads=None, log=print):
    """Run a TOML scene (``Scene`` or path) for its duration and write ``output`` (NetCDF).

    Returns the health summary. On a watchdog stop or Ctrl-C the file is closed with
    ``run_status`` saying why and the exception propagates.
    """
    from .checks import output_file

    if not isinstance(scene, Scene):
        scene = Scene.from_toml(scene)
    output_file(output, inputs=[scene.source])       # before the compile, not after it
    sim = scene.build(threads=threads)
    log(describe(sim))
    duration = scene.duration()
    out = scene.data["output"]
    steps = max(1, int(round(duration / sim.dt)))
    if "sample_interval" in out:
        sample_every = max(1, int(round(out["sample_interval"] / sim.dt)))
    else:
        sample_every = max(1, steps // max(1, out["samples"]))
    writer = RunWriter(output, sim, scene_toml=scene.text_with_overrides(),
                       title=scene.title, contacts=out["contacts"])
    status = "complete"
    try:
        writer.sample("run")
        writer.frame("run")
        run_phase(sim, writer, duration=duration, sample_every=sample_every, frames=out["frames"],
                  phase="run", progress=progress)
    except SimulationError as exc:
        status = f"failed: {exc}"
        raise
    except KeyboardInterrupt as exc:
        status = f"{getattr(exc, 'verb', 'interrupted')} at step {sim.step}"
        raise
    except Exception as exc:
        status = f"failed: {type(exc).__name__}: {exc}"
        exc.during_run = True            # an error of the run, not of its input (exit status 3)
        raise
    finally:
        writer.close(status)
    h = health(sim)
    log(f"done: {sim.step} steps, t = {sim.time:.4g} s, closure residual {h['closure_residual']:.3e} J "
        f"({h['closure_residual_relative']:.2e} relative), max overlap ratio {h['max_overlap_ratio']:.2e}, "
        f"wall time {sim.wall_seconds:.1f} s -> {output}")
    return h
