"""Compilation settings, in one place.

Floating point: of LLVM's fast-math flags only ``contract`` is on (a * b + c may become one
fused multiply-add, rounded once). It is deterministic for a given machine code, so a run stays
bitwise reproducible for a given CPU and number of chunks, and it makes the step loop about 5 %
faster (dense_11700, one thread, lockstep against the strict build). Re-association,
reciprocal approximations and the no-NaN/no-Inf assumptions stay off: they change results
between builds, would break the reproducibility of the closure residual, and would let the
watchdog miss a NaN.

Caching. Module-level leaf kernels are cached on disk (``cache=True``); kernels composed by a
factory never are (Numba keys its cache by qualified name and line, so the specialisations of
one factory would collide). Numba invalidates a cached function only when *its own* source
file changes, not when a kernel it calls (and inlines) changes in another file, so a stale
cache could silently run old physics. grainlab therefore keeps its cache in a directory keyed by
a hash of every ``dem_core`` source file that uses Numba (and of the Numba version): any edit of
a kernel module starts a fresh cache; editing the drivers (scenes, output, sweeps) does not, nor
does editing ``dem_core/cuda`` (its kernels are never cached and no CPU kernel calls them).
The directory is ``$GRAINLAB_CACHE_DIR`` or ``~/.cache/grainlab`` (``$XDG_CACHE_HOME``); a
``NUMBA_CACHE_DIR`` set by the user is respected as it is. ``GRAINLAB_NO_CACHE=1`` disables
caching.
"""
import hashlib
import os
import shutil

FASTMATH = {"contract"}
CACHE = os.environ.get("GRAINLAB_NO_CACHE", "0") != "1"


def _source_hash() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    h = hashlib.sha256()
    for root, _dirs, files in sorted(os.walk(here)):
        if os.path.relpath(root, here).split(os.sep)[0] == "cuda":
            continue                   # the GPU kernels call the CPU's, never the other way
        for name in sorted(files):
            if name.endswith(".py"):
                path = os.path.join(root, name)
                with open(path, "rb") as fh:
                    text = fh.read()
                if b"numba" not in text:
                    continue
                h.update(os.path.relpath(path, here).encode())
                h.update(text)
    import numba

    h.update(numba.__version__.encode())
    return h.hexdigest()[:16]


#: the order in which Numba tries its threading layers, unless the user chose one
#: (``NUMBA_THREADING_LAYER`` or ``NUMBA_THREADING_LAYER_PRIORITY``). Numba's own order puts
#: TBB first, and a TBB runtime comes with Debian's libtbb12 and with every conda environment;
#: measured on a 2-core VM, one ``prange`` region then costs 120-780 us against 2.4 us with
#: OpenMP and 140 us with the workqueue, so that 2 threads ran a 1,500-sphere demo 30 to 300
#: times slower than 1 thread. OpenMP first, then the workqueue; TBB only when neither loads.
THREADING_PRIORITY = ["omp", "workqueue", "tbb"]
SLOW_LAYERS = ("tbb", "workqueue")


def _setup_threading():
    import numba

    if os.environ.get("NUMBA_THREADING_LAYER") or os.environ.get("NUMBA_THREADING_LAYER_PRIORITY"):
        return                         # the user's choice stands (Simulation says if it is slow)
    numba.config.THREADING_LAYER_PRIORITY = list(THREADING_PRIORITY)


def threading_layer() -> str | None:
    """The threading layer this process runs on (None before its first parallel region)."""
    import numba

    try:
        return numba.threading_layer()
    except ValueError:
        return None


def _setup_cache():
    import numba

    if not CACHE or os.environ.get("NUMBA_CACHE_DIR"):
        return
    base = os.environ.get("GRAINLAB_CACHE_DIR") or os.path.join(
        os.environ.get("XDG_CACHE_HOME", os.path.expanduser("~/.cache")), "grainlab")
    path = os.path.join(base, "numba-" + _source_hash())
    try:
        os.makedirs(path, exist_ok=True)
        # keep the three most recent source versions
        olds = sorted((os.path.join(base, d) for d in os.listdir(base) if d.startswith("numba-")),
                      key=os.path.getmtime)
        for old in olds[:-3]:
            if old != path:
                shutil.rmtree(old, ignore_errors=True)
        os.utime(path)
    except OSError:
        return  # an unwritable home: Numba falls back to __pycache__ next to the sources
    numba.config.CACHE_DIR = path


_setup_cache()
_setup_threading()

#: every kernel: ``contract`` fast-math (above) and NumPy's error model. Under Python's model a
#: float division checks its divisor and raises ZeroDivisionError, an exit that LLVM must keep on
#: every division of the contact pass; it cost a fifth of the contact law's time (dense_11700,
#: one thread) and keeps loops from vectorising. Under NumPy's a division by zero gives inf or
#: NaN as IEEE 754 says; every divisor in the kernels is guarded where zero is possible, and a
#: NaN that got through anyway stops the run at the watchdog's next check.
KERNEL = dict(fastmath=FASTMATH, error_model="numpy")
LEAF = dict(KERNEL, cache=CACHE, nogil=True)
