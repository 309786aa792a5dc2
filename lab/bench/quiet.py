"""Fair timings on a shared machine: this process's CPU use, the CPUs other processes keep busy
(from /proc/stat), waiting for a quiet machine (``wait_quiet``), and the gate (``_QuietGate``)
that discards a round disturbed by other processes and reruns it, or gives up with
``MachineBusy`` when the patience is spent."""
from __future__ import annotations

import os
import time

from .config import Protocol


def _usage() -> tuple:
    """(CPU seconds of all threads of this process, involuntary context switches so far)."""
    try:
        import resource

        ru = resource.getrusage(resource.RUSAGE_SELF)
        return ru.ru_utime + ru.ru_stime, ru.ru_nivcsw
    except ImportError:
        return time.process_time(), 0


def _machine_busy():
    """(busy CPU seconds of the whole machine so far, wall clock) from /proc/stat, or None."""
    try:
        with open("/proc/stat") as fh:
            f = [int(x) for x in fh.readline().split()[1:]]
    except (OSError, ValueError):
        return None
    idle = f[3] + (f[4] if len(f) > 4 else 0)
    return (sum(f[:8]) - idle) / os.sysconf("SC_CLK_TCK"), time.perf_counter()


def other_load(start, ours_start) -> float | None:
    """CPUs kept busy by other processes since ``start`` (machine busy minus this process)."""
    end = _machine_busy()
    if start is None or end is None:
        return None
    ours = _usage()[0] - ours_start
    return max(0.0, (end[0] - start[0] - ours) / (end[1] - start[1]))


def wait_quiet(max_wait: float, log, threshold: float = 0.15) -> dict:
    """Wait up to ``max_wait`` s until other processes use less than ``threshold`` CPUs."""
    t0 = time.perf_counter()
    busy = None
    while True:
        a, u = _machine_busy(), _usage()[0]
        time.sleep(2.0)
        busy = other_load(a, u)
        waited = time.perf_counter() - t0
        if busy is None or busy < threshold or waited >= max_wait:
            break
        log(f"  waiting for a quiet machine: other processes use {busy:.2f} CPUs ({waited:.0f} s)")
    return {"waited_seconds": time.perf_counter() - t0, "other_load_cpus": busy}


class MachineBusy(RuntimeError):
    """Other processes kept the CPUs this measurement needs, and the patience is spent."""


class _QuietGate:
    """Decides whether a measured round was disturbed by other processes and must be redone."""

    def __init__(self, protocol: Protocol, log, threads: int = 1):
        self.p = protocol
        self.log = log
        # others may use the CPUs this worker's threads leave free
        self.allowed = max(protocol.max_other_load, _cpus() - threads + 0.1)
        self.tries = 0
        self.discarded = 0
        self.kept_disturbed = 0
        self.waited = 0.0

    def retry(self, busy, what: str, detail: str = "") -> bool:
        if busy is None or busy <= self.allowed:
            self.tries = 0
            return False
        if self.tries >= self.p.max_retries or self.waited >= self.p.max_wait_total:
            if self.p.abort_when_busy:
                raise MachineBusy(f"{what}: other processes used {busy:.2f} CPUs (more than the "
                                  f"{self.allowed:.2f} this worker leaves free) and the patience is spent")
            self.log(f"  {what}: other processes used {busy:.2f} CPUs; kept (retries exhausted)")
            self.kept_disturbed += 1
            self.tries = 0
            return False
        self.tries += 1
        self.discarded += 1
        self.log(f"  {what}: discarded ({detail}; other processes used {busy:.2f} CPUs), "
                 "waiting for a quiet machine")
        left = max(0.0, self.p.max_wait_total - self.waited)
        self.waited += wait_quiet(min(60.0, left), self.log, self.allowed)["waited_seconds"]
        return True


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _loadavg():
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None
