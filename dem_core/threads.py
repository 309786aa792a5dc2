"""How many threads a simulation runs on.

``simulation.threads`` is a whole number or ``"auto"`` (the preset default). ``"auto"`` takes
the cores this process may use (its CPU affinity, which ``taskset`` or a batch scheduler may
have narrowed, and at most ``NUMBA_NUM_THREADS``) and then asks whether more than one thread
pays for a scene of this size on the threading layer Numba runs on: every step opens four
parallel regions, and a region's fixed cost is a few microseconds with OpenMP but 0.1-0.8 ms
with the workqueue or TBB, so on a small scene two threads can be slower than one.

The sizes below which one thread is faster, ``MIN_PARTICLES_PER_THREAD``, were measured, not
guessed: ``grainlab bench --threading`` times subsets of the dense_11700 reference packing at
1 and 2 threads under every threading layer that loads, alternately in one run, and reports
the crossover (``reports/bench/threading.md``). ``"auto"`` gives a scene one thread per
``MIN_PARTICLES_PER_THREAD[layer]`` spheres, at least one and at most the cores available.
"""
from __future__ import annotations

import numbers
import os
from dataclasses import dataclass

from ._config import threading_layer

#: spheres per thread below which an extra thread does not pay, by threading layer: half the
#: size from which 2 threads beat 1 (2-core VM, reports/bench/threading.md: 800 spheres on omp,
#: 6,000 on workqueue and on tbb). TBB is given more (2 threads from 10,000 spheres) because
#: its region cost grows over a long run.
MIN_PARTICLES_PER_THREAD = {"omp": 400, "workqueue": 3000, "tbb": 5000}
#: a layer not measured is treated like the slowest
_UNMEASURED = max(MIN_PARTICLES_PER_THREAD.values())


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity, which a batch scheduler or
    ``taskset`` may have narrowed), not the machine's count."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def usable_cores() -> int:
    """The cores a simulation may use: the affinity, and no more than Numba's thread pool."""
    import numba

    return max(1, min(available_cores(), numba.config.NUMBA_NUM_THREADS))


def launch_layer() -> str:
    """The threading layer Numba will run parallel regions on, started now if it is not yet
    (Numba picks it at the first parallel region, following ``dem_core._config``'s order)."""
    layer = threading_layer()
    if layer is None:
        from numba.np.ufunc import parallel

        parallel._launch_threads()
        layer = threading_layer() or "unknown"
    return layer


@dataclass(frozen=True)
class ThreadChoice:
    threads: int          # threads the simulation runs on
    requested: str        # what was asked: "auto" or the number
    reason: str           # one line: why this many


def choose_threads(requested, n_particles: int) -> ThreadChoice:
    """The thread count for ``requested`` (a whole number >= 1 or ``"auto"``) and a scene of
    ``n_particles`` spheres. A number above the usable cores is capped (the reason says so);
    ``"auto"`` follows the module docstring."""
    from .errors import SceneError

    cores = usable_cores()
    if requested == "auto":
        if cores == 1:
            return ThreadChoice(1, "auto", "auto: this process may use 1 core")
        layer = launch_layer()
        per_thread = MIN_PARTICLES_PER_THREAD.get(layer, _UNMEASURED)
        threads = max(1, min(cores, int(n_particles) // per_thread))
        if threads == 1:
            why = (f"auto: 1 thread, {n_particles} spheres are fewer than the {2 * per_thread} at which "
                   f"2 threads pay on Numba's '{layer}' threading layer")
        else:
            why = (f"auto: {threads} of {cores} cores ({n_particles} spheres, one thread per "
                   f"{per_thread} on the '{layer}' threading layer)")
        return ThreadChoice(threads, "auto", why)
    if isinstance(requested, bool) or not isinstance(requested, numbers.Integral):
        raise SceneError(f"simulation.threads = {requested!r}: must be a whole number >= 1 or \"auto\"")
    requested = int(requested)
    if requested < 1:
        raise SceneError(f"simulation.threads = {requested!r}: must be a whole number >= 1 or \"auto\"")
    if requested > cores:
        return ThreadChoice(cores, str(requested),
                            f"simulation.threads = {requested}: this process may use {cores} core(s); "
                            f"running on {cores} thread(s)")
    return ThreadChoice(requested, str(requested), f"{requested} thread(s) as asked")
