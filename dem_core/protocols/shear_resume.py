"""A shear-box run resumed from its last checkpoint, in whichever phase it stopped.

``run_shear_test`` keeps the group ``shear_checkpoint`` (the checkpoint of the shear test; the
part ``shear_checkpoint.nc`` while the run goes) in its dataset, replacing the one before: while
it deposits and consolidates, every five minutes of wall time (``PrepCheckpoints``), and
while it shears, at every shear frame (every twentieth of the phase when it has no frames;
``ShearCheckpoints``). A checkpoint holds ``checkpoint(sim)``, the solver's
``exact_state`` (its arrays as they are: cell order, Verlet lists, per-chunk buffers, the
contact table with a preparation friction, the watchdog's memory), the protocol's state
(``ShearTest.protocol_state``: the phase, H0, the shear speed, x0 and the cap height at shear
start, the energies then, the results, the momentum rate's last sample, the running phase's
schedule, the consolidation's count of good samples), how many samples, frames and contacts the
dataset held, the preparation key and every scene setting with its hash. A complete run leaves
it out.

``resume_point`` reads what a dataset offers (nothing, a complete run, or a checkpoint of this
scene: another scene's is a ``SceneError`` naming the settings that differ);
``ResumePoint.start`` rebuilds the stopped phase's simulation (the preparation's or the shear
phase's contact model), and ``seed`` reopens the dataset with its samples and frames up to the
checkpoint, puts the state back and carries the run on from that phase. With the threads and
contact model it was written with, the continuation is bit for bit the uninterrupted run's;
with others, the same run to round-off.
"""
from __future__ import annotations

import datetime as _dt
import hashlib
import json
import os
import time as _time

GROUP = "shear_checkpoint"
FORMAT = "grainlab-shear-checkpoint/1"
#: what a dataset being resumed is renamed to while its rows are copied into the new parts
RESUMING = ".resuming"
#: settings that leave a run's numbers as they are
IGNORED = ("simulation.threads", "scene.title", "scene.description")


def shear_settings(scene) -> dict:
    """Every setting of ``scene`` (overrides applied) as flat dotted keys, ``IGNORED`` left out."""
    flat = {}

    def walk(key, value):
        if isinstance(value, dict):
            for k in sorted(value):
                walk(f"{key}.{k}" if key else str(k), value[k])
        elif isinstance(value, list) and value and all(isinstance(v, dict) for v in value):
            for k, v in enumerate(value):
                walk(f"{key}.{k}", v)
        elif key not in IGNORED:
            flat[key] = value

    walk("", scene.data)
    return json.loads(json.dumps(flat, default=str))


def settings_hash(settings: dict) -> str:
    return hashlib.sha256(json.dumps(settings, sort_keys=True, default=str).encode()).hexdigest()[:16]


def differences(stored: dict, here: dict) -> str:
    """'key (A in the dataset, B here), ...' over the keys whose values differ."""
    def text(d, k):
        return json.dumps(d[k]) if k in d else "unset"

    keys = sorted(k for k in set(stored) | set(here) if text(stored, k) != text(here, k))
    return ", ".join(f"{k} ({text(stored, k)} in the dataset, {text(here, k)} here)" for k in keys)


def _refuse(output, what, stored_settings, settings, stored_hash, new_hash):
    from ..errors import SceneError

    diff = differences(stored_settings, settings) if stored_settings else ""
    raise SceneError(f"{output}: {what} was written for other scene settings: "
                     f"{diff or f'settings hash {stored_hash} vs {new_hash}'}; --resume carries a run on "
                     "with the settings it started with (run without --resume to start it again)")


def resume_point(scene, output):
    """What ``output`` offers a resume of ``scene``: ``(None, why)`` when there is nothing to
    resume (no dataset, or no shear checkpoint in it), ``("complete", summary)`` for a complete
    run of this scene, or ``(ResumePoint, None)``. Raises ``SceneError`` for another scene's run
    and ``OutputError`` for a run still being written."""
    from .. import parts
    from ..errors import OutputError
    from ..output import dataset_file, read_checkpoint
    from ..scenes.shear_box import preparation_key

    output = os.fspath(output)
    source = output + RESUMING
    if not os.path.exists(source):
        folder = parts.folder(output)
        if os.path.isdir(folder) and parts.writer_alive(folder):
            raise OutputError(f"{output}: its run is still being written by another process "
                              f"({parts.read_json(os.path.join(folder, parts.PID), {})}); resume it once it has stopped")
        if not os.path.exists(output) and not os.path.isdir(folder):
            return None, f"no dataset {output}"
        source = dataset_file(output)              # a killed run's parts are recovered first
    import netCDF4

    settings = shear_settings(scene)
    new_hash = settings_hash(settings)
    with netCDF4.Dataset(source, "r") as nc:
        attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
        has_checkpoint = GROUP in nc.groups
    status = str(attrs.get("run_status", ""))
    if status == "complete":
        stored = attrs.get("shear_settings_hash")
        if stored is not None and stored != new_hash:
            _refuse(output, "its complete run", json.loads(attrs.get("shear_settings", "{}")), settings, stored, new_hash)
        return "complete", json.loads(attrs.get("summary", "{}"))
    if not has_checkpoint:
        return None, f"{output} holds no shear checkpoint (run status: {status})"
    ck = read_checkpoint(source, group=GROUP)
    if ck.get("preparation_key") != preparation_key(scene) or ck.get("shear_settings_hash") != new_hash:
        _refuse(output, "its shear checkpoint", json.loads(ck.get("shear_settings", "{}")), settings,
                ck.get("shear_settings_hash"), new_hash)
    return ResumePoint(output, source, ck), None


class ResumePoint:
    """A shear checkpoint of this scene in the dataset ``output`` (read from ``source``);
    ``phase`` is the phase it was written in (deposition, consolidation or shear)."""

    def __init__(self, output, source, ck):
        self.output, self.source, self.ck = os.fspath(output), os.fspath(source), ck
        self.protocol = json.loads(ck["protocol"])
        self.elapsed = json.loads(ck["elapsed"])
        self.phase = self.protocol["phase"]

    def start(self, test):
        """The stopped phase's ``Simulation`` for ``test`` (built without one): built as the run
        was, on the scene's placement and walls (every check of a new scene holds there, and
        none is asked of a deposited or sheared state), with the contact model of that phase
        (the preparation's or the shear phase's); the state goes in with ``seed``."""
        from ..solver import Simulation

        box = test.box
        model = box.shear_tangential if self.phase == "shear" else box.prep_tangential
        test.sim = Simulation(position=box.position, tangential=model, **test._simulation_args)
        return test.sim

    def set_aside(self) -> None:
        """Rename the dataset out of the way of the new writer (kept until ``seed`` has copied it)."""
        if self.source == self.output or os.path.realpath(self.source) == os.path.realpath(self.output):
            os.replace(self.output, self.output + RESUMING)
            self.source = self.output + RESUMING

    def seed(self, writer, test, clock, log=print) -> None:
        """Reopen the dataset in ``writer`` up to the checkpoint, put the simulation's and the
        protocol's state back, and shift ``clock`` by the time the run had already spent."""
        from .. import __version__
        from ..checkpoint import continue_from
        from ..output.resume import seed_parts

        ck, sim = self.ck, test.sim
        exact = continue_from(sim, ck)
        test.load_protocol_state(self.protocol)
        now = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        seed_parts(writer, self.source, int(ck["n_time"]), int(ck["n_frame"]))
        old_history = str(writer.attrs.get("history", ""))
        resumes = json.loads(writer.attrs.get("resumed_at_steps", "[]")) + [int(sim.step)]
        writer.set_attrs(history=f"{old_history}\n{now} resumed at step {sim.step} by grainlab {__version__}",
                         resumed_at_steps=json.dumps(resumes))
        if self.source.endswith(RESUMING):
            os.remove(self.source)
        clock["wall"] -= float(self.elapsed["wall_seconds"])
        clock["shear_before"] = float(self.elapsed["shear_seconds"])
        how = "bit for bit" if exact else f"from the same state, not bit for bit ({layout_change(sim, ck)})"
        if self.phase != "shear":
            loop = test.prep_loop
            log(f"{self.phase} resumed from the shear checkpoint of {self.output} at t = {sim.time:.6g} s "
                f"(step {sim.step}, {loop['done']} of at most {loop['steps']} steps of the phase, {writer.n_time} "
                f"samples and {writer.n_frame} frames kept; the run continues {how})")
            return
        loop = test.shear_loop
        log(f"shearing at {test.shear_speed * 1e3:.4g} mm/s resumed from the shear checkpoint of {self.output} "
            f"at u = {test.u * 1e3:.4g} of {test.box.target_displacement * 1e3:.3g} mm (step {sim.step}, "
            f"{loop['done']} of {loop['steps']} shear steps, {writer.n_time} samples and {writer.n_frame} frames kept; "
            f"the run continues {how})")


def layout_change(sim, ck) -> str:
    """Why an exact state does not fit ``sim``: its solver layout then and now."""
    from ..checkpoint import solver_layout

    then, now = json.loads(ck["exact_layout"]), solver_layout(sim)
    diff = ", ".join(f"{k} {then.get(k)} then, {now[k]} now" for k in now if then.get(k) != now[k])
    return (f"{diff or 'its arrays do not fit'}: the particles are renumbered and the lists rebuilt, which "
            "reorders the force sums, and round-off grows as a granular flow lets it")


class _Checkpoints:
    """A phase's ``on_sample`` that writes the shear checkpoint (``write``); the subclasses say when."""

    def __init__(self, writer, test, key, settings, clock):
        self.writer, self.test, self.key, self.clock = writer, test, key, clock
        self.settings = json.dumps(settings)
        self.hash = settings_hash(settings)
        self.samples = 0

    def write(self) -> None:
        """Store the checkpoint now (replacing the one before)."""
        from ..checkpoint import checkpoint, exact_state

        w, sim, now = self.writer, self.test.sim, _time.perf_counter()
        ck = checkpoint(sim)
        ck.update(exact_state(sim))
        sheared = now - self.clock["shear"] if "shear" in self.clock else 0.0
        elapsed = {"wall_seconds": now - self.clock["wall"],
                   "shear_seconds": sheared + self.clock.get("shear_before", 0.0)}
        w.log.sync()                       # the samples it counts are on disk before it is
        w.write_checkpoint(ck, group=GROUP, format=FORMAT, preparation_key=self.key, shear_settings=self.settings,
                           shear_settings_hash=self.hash, protocol=json.dumps(self.test.protocol_state(), default=float),
                           n_time=w.n_time, n_frame=w.n_frame, n_contact=w.n_contact, elapsed=json.dumps(elapsed))


class ShearCheckpoints(_Checkpoints):
    """The shear phase's ``on_sample``: the shear checkpoint, at every shear frame (every
    twentieth of the phase when it has none)."""

    def __init__(self, writer, test, key, settings, clock):
        super().__init__(writer, test, key, settings, clock)
        self.frames = writer.n_frame

    def __call__(self, sim, extra) -> None:
        self.samples += 1
        every = max(1, -(-self.test.shear_loop["n_samples"] // 20))
        if self.writer.n_frame > self.frames or (not self.test.shear_run["frames"] and self.samples % every == 0):
            self.frames = self.writer.n_frame
            self.write()


class PrepCheckpoints(_Checkpoints):
    """The preparation phases' ``on_sample`` (deposition and consolidation): the shear
    checkpoint after the first sample at least ``INTERVAL`` seconds of wall time after the one
    before (or after the preparation began). Both phases end when the sample has settled, long
    before their scheduled end, so a share of their schedule would be no measure of the work a
    stop loses; a stopped preparation loses at most ``INTERVAL`` seconds of it."""

    #: wall time between two preparation checkpoints [s]
    INTERVAL = 300.0

    def __init__(self, writer, test, key, settings, clock):
        super().__init__(writer, test, key, settings, clock)
        self.last = _time.perf_counter()

    def due(self) -> bool:
        return _time.perf_counter() - self.last >= self.INTERVAL

    def __call__(self, sim, extra) -> None:
        self.samples += 1
        if self.due():
            self.write()
            self.last = _time.perf_counter()


def can_resume(scene, output) -> bool:
    """Whether ``output`` holds a shear checkpoint of ``scene`` to resume from (any fault: no)."""
    try:
        point, _why = resume_point(scene, output)
    except Exception:  # noqa: BLE001 - another scene's run, a damaged file: start again
        return False
    return isinstance(point, ResumePoint)
