"""Drive a ``Simulation`` through phases, writing samples and frames, with a progress bar.

``run_phase`` advances to a target time (or until a stop condition) in sample-sized chunks,
writes a time sample after each and a frame (with contacts) every ``frame_every`` samples, and
shows a tqdm bar with ETA and a health read-out (closure residual, largest overlap). Errors and
Ctrl-C propagate after the writer has flushed, so the file keeps everything so far.
"""
from __future__ import annotations

import math
import sys
import time as _time

from tqdm.auto import tqdm



#: a stop asked for by a signal (``grainlab.cli`` sets it from its SIGINT and SIGTERM handlers,
#: which also raise at once): checked after every sample, because an exception a handler raises
#: while Python runs a finaliser or a callback is printed and dropped, and the run would go on
STOP = {"signal": None}


def request_stop(signum) -> None:
    STOP["signal"] = signum


def _check_stop() -> None:
    import signal

    from .errors import Terminated

    signum = STOP["signal"]
    if signum is None:
        return
    STOP["signal"] = None
    raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()


def run_phase(sim, writer=None, *, duration=None, steps=None, sample_every=None, frames=0,
              phase="run", stop=None, extra=None, progress=True, desc=None, max_duration=None,
              on_sample=None, loop=None, frame_fractions=()):
    """Advance ``sim`` by ``duration`` [s] (or ``steps``) or until ``stop(sim)`` is true.

    sample_every : steps between time samples (default: 1/500 of the phase); with
        ``duration``, the same share of the phase in simulated time, so that a time step that
        changes during the phase (``simulation.courant = "auto"``) keeps the sampling in time
    frames : number of frames (snapshots with contacts) spread over the phase
    frame_fractions : fractions of the phase (0 < f < 1) at which to write a frame as well, at
        the sample nearest each (the shear box's u = 2.5 mm, the paper's snapshot)
    stop : callable checked at every sample; with it, ``max_duration`` [s] bounds the phase
    extra : callable(sim) -> dict of extra time series for the writer
    loop : a dict in which the phase keeps its schedule (steps, end time, sample spacing, steps
        done, frames still due), updated after every sample (``on_sample`` sees it current);
        a schedule saved from it (plain JSON) carries that phase on where it was, to the step
    A phase given as a duration ends at that simulated time whatever dt does on the way.
    Returns the number of steps taken.

    Order after each sample: the writer's sample (and frame), ``loop`` updated, ``on_sample``,
    a requested stop (signal), then ``stop``. A schedule saved by ``on_sample`` therefore
    predates that sample's ``stop`` verdict, so a phase carried on from it asks ``stop`` first
    (and ends there, with its closing frame, where the uninterrupted run ended).
    """
    resumed = bool(loop and "done" in loop)
    if resumed:                                # carry on a phase from its saved schedule
        steps, t_end, sample_every, every, n_samples, start, done = (
            loop[k] for k in ("steps", "t_end", "sample_every", "every", "n_samples", "start", "done"))
        frame_at = set(loop["frame_at"])
    else:
        dt = sim.dt
        t_end = None
        if steps is None:
            span = duration if duration is not None else max_duration
            if span is None:
                raise ValueError("run_phase needs duration, steps or max_duration")
            t_end = sim.time + float(span)
            steps = max(1, int(round(span / dt)))
        steps = int(steps)
        if sample_every is None:
            sample_every = max(1, steps // 500)
        sample_every = max(1, int(sample_every))
        # the sample spacing in the unit the phase is given in: steps, or simulated time
        every = sample_every if t_end is None else sample_every * dt
        n_samples = math.ceil(steps / sample_every)
        frame_at = set()
        if frames:
            frame_at = {min(n_samples - 1, round((k + 1) * n_samples / frames) - 1) for k in range(int(frames))}
            frame_at |= {min(n_samples - 1, max(0, round(f * n_samples) - 1)) for f in frame_fractions}
        done = 0
        start = sim.time
    if loop is not None:
        loop.update(steps=steps, t_end=t_end, sample_every=sample_every, every=every, n_samples=n_samples,
                    start=start, done=done, frame_at=sorted(frame_at), recorded=bool(loop.get("recorded")))

    def finish(recorded):
        """A phase that ends early still ends with a frame (one more recorded step)."""
        if frames and writer is not None and not recorded:
            sim.advance(1, record=True)
            writer.sample(phase, extra(sim) if extra is not None else None)
            writer.frame(phase)
            return 1
        return 0

    if resumed and stop is not None and stop(sim):
        return done + finish(loop["recorded"])
    bar = tqdm(total=steps, initial=done, desc=desc or phase, unit="step", unit_scale=True, dynamic_ncols=True,
               disable=not progress, file=sys.stderr, mininterval=0.5)
    last_post = 0.0
    from .errors import SimulationError as _SimErr

    def left():
        """What remains of the phase, in steps at the current dt."""
        if t_end is None:
            return steps - done
        return int(round((t_end - sim.time) / sim.dt))

    try:
        while left() > 0:
            n = min(sample_every if t_end is None else max(1, int(round(every / sim.dt))), left())
            # the sample index the phase has reached (in its own unit), and frames by it
            reached = (done + n) if t_end is None else (sim.time + n * sim.dt - start)
            index = min(n_samples - 1, math.ceil(reached / every - 1e-9) - 1)
            due = {f for f in frame_at if f <= index}
            record = bool(due)
            frame_at -= due
            try:
                sim.advance(n, record=record)
            except _SimErr:
                # keep the failing state: a last sample and frame of it, energies recomputed
                if writer is not None:
                    try:
                        sim.refresh()
                        writer.sample(phase, None)
                        writer.frame(phase)
                    except Exception:  # noqa: BLE001 - the original error matters more
                        pass
                raise
            done += n
            if t_end is not None and bar.total != done + left():
                bar.total = done + left()          # the step count follows dt
            bar.update(n)
            ex = extra(sim) if extra is not None else None
            if writer is not None:
                writer.sample(phase, ex)
                if record:
                    writer.frame(phase)
            if loop is not None:
                loop.update(done=done, frame_at=sorted(frame_at), recorded=record)
            if on_sample is not None:
                on_sample(sim, ex)
            _check_stop()
            now = _time.perf_counter()
            if progress and now - last_post > 1.0:
                res, rel = sim.closure()
                e = sim.energies()
                bar.set_postfix_str(f"t={sim.time:.4g}s R={rel:.1e} ov={e['max_overlap_ratio']:.1e}",
                                    refresh=False)
                last_post = now
            if stop is not None and stop(sim):
                done += finish(record)
                break
    finally:
        bar.close()
    return done
