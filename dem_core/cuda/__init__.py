"""The CUDA backend (``simulation.device = "cuda"``): the step loop of ``dem_core.stepper`` on a
GPU, with contact detection, the contact laws, the integration and the energy ledger on the
device and the host's arrays brought up to date at every sample step.

It needs the optional ``numba-cuda`` package (``pip install "grainlab[cuda]"`` on a machine
with an NVIDIA driver); ``NUMBA_ENABLE_CUDASIM=1`` runs the same kernels on Numba's CUDA
simulator, on the CPU (slow: for tests of small scenes). Nothing here is imported by the CPU
path.
"""
from __future__ import annotations

import os

DEVICES = ("cpu", "cuda")


def check_device(device) -> str:
    """The name of a device (``DEVICES``), or a SceneError naming the field. None is the
    process default: ``$GRAINLAB_DEVICE`` (what ``--device`` on the command line sets), else
    "cpu"."""
    from ..errors import SceneError

    if device is None:
        device = os.environ.get("GRAINLAB_DEVICE") or "cpu"
        if device not in DEVICES:
            raise SceneError(f"GRAINLAB_DEVICE = {device!r}: expected one of {DEVICES}")
    if device not in DEVICES:
        raise SceneError(f"simulation.device = {device!r}: expected one of {DEVICES}")
    return device


def scene_device(simulation_table: dict):
    """The device of a scene's run: ``$GRAINLAB_DEVICE`` (set by ``--device``) over the scene's
    ``simulation.device``; None (the CPU) when neither says."""
    return os.environ.get("GRAINLAB_DEVICE") or simulation_table.get("device")


def simulator() -> bool:
    """Whether Numba's CUDA simulator is on (``NUMBA_ENABLE_CUDASIM=1``)."""
    return os.environ.get("NUMBA_ENABLE_CUDASIM", "0") not in ("", "0")


def require_cuda():
    """``numba.cuda`` with a usable device (or the simulator), else a SceneError that says how
    to get one."""
    from ..errors import SceneError

    try:
        from numba import cuda
    except ImportError as err:  # pragma: no cover - numba ships a cuda module
        raise SceneError(f"simulation.device = 'cuda' needs numba-cuda ({err}); "
                         "pip install \"grainlab[cuda]\"") from None
    if not simulator():
        try:
            import numba_cuda  # noqa: F401 - the maintained CUDA target
        except ImportError:
            raise SceneError("simulation.device = 'cuda' needs the numba-cuda package: "
                             "pip install \"grainlab[cuda]\" (or set NUMBA_ENABLE_CUDASIM=1 to run "
                             "the CUDA kernels on Numba's simulator, on the CPU)") from None
    if simulator():
        _simulator_passes_arrays()
    if not cuda.is_available():
        raise SceneError("simulation.device = 'cuda': no CUDA device is available here "
                         "(numba.cuda.is_available() is False: no NVIDIA driver or GPU); use "
                         "device 'cpu', or NUMBA_ENABLE_CUDASIM=1 for Numba's CUDA simulator")
    return cuda


def _simulator_passes_arrays() -> None:
    """Let simulated kernels see their arrays as NumPy arrays.

    The simulator wraps every device array a kernel receives in a Python proxy, which the CPU
    path's compiled leaf functions (the contact laws, the kicks) cannot take as an argument; on a
    device the kernels call those same functions compiled for the GPU. The proxy's only extra
    (record fields as attributes) is not used here, so grainlab hands simulated kernels the
    arrays themselves: the same memory, indexed the same way.
    """
    from numba.cuda.simulator import kernel as simulated

    if getattr(simulated, "_grainlab_arrays", False):
        return
    simulated.FakeWithinKernelCUDAArray = lambda fake: fake._ary
    manager = getattr(simulated, "BlockManager", None)
    if manager is not None and hasattr(simulated, "BlockThread"):
        manager.run = _run_block
    simulated._grainlab_arrays = True


def _run_block(self, grid_point, *args):
    """The simulator's block runner, polling its threads with a pause between polls.

    The simulator runs each thread of a block as a Python thread and, in its own runner, polls
    them without a pause for their ``syncthreads``; that loop holds the interpreter lock most of
    the time, and the threads' work (the contact laws of a simulated kernel) crawls. Same
    protocol (a thread marks itself blocked at a barrier and waits on its event; the barrier is
    released when every live thread is blocked), with a 20 us sleep per poll; the threads of a
    kernel that has no barrier run one after the other.
    """
    import threading
    import time

    import numpy as np
    from numba.cuda.simulator import kernel as simulated

    # a kernel without a barrier runs its threads one after the other, on one Python thread
    # that takes each thread's index in turn (the simulator reads the index from the running
    # thread): no thread start per CUDA thread, no lock contention
    if "syncthreads" not in getattr(getattr(self._f, "__code__", None), "co_names", ("syncthreads",)):
        points = list(np.ndindex(*self._block_dim))
        bx, by = self._block_dim[0], self._block_dim[1] if len(self._block_dim) > 1 else 1

        def each():
            me = threading.current_thread()
            for p in points:
                me.threadIdx = simulated.Dim3(*p)
                me.thread_id = p[0] + bx * ((p[1] if len(p) > 1 else 0) + by * (p[2] if len(p) > 2 else 0))
                self._f(*args)

        t = simulated.BlockThread(each, self, grid_point, points[0], self._debug)
        t.start()
        t.join()
        if t.exception:
            raise t.exception[0].with_traceback(t.exception[1])
        return
    threads = []
    for point in np.ndindex(*self._block_dim):
        t = simulated.BlockThread(lambda: self._f(*args), self, grid_point, point, self._debug)
        t.start()
        threads.append(t)
    live = [t for t in threads if t.is_alive()]
    while live:
        time.sleep(2e-5)
        failed = next((t for t in threads if t.exception), None)
        if failed is not None:
            for other in threads:
                other.abort = True
                other.syncthreads_blocked = False
                other.syncthreads_event.set()
            raise failed.exception[0].with_traceback(failed.exception[1])
        live = [t for t in live if t.is_alive()]
        if live and all(t.syncthreads_blocked for t in live):
            for t in live:
                t.syncthreads_blocked = False
                t.syncthreads_event.set()


def device_name() -> str:
    """The CUDA device in words, for datasets and bench output."""
    if simulator():
        return "Numba CUDA simulator (on the CPU)"
    from numba import cuda

    dev = cuda.get_current_device()
    name = dev.name.decode() if isinstance(dev.name, bytes) else str(dev.name)
    return f"{name} (compute capability {dev.compute_capability[0]}.{dev.compute_capability[1]})"
