"""Compilation settings, in one place.

``fastmath`` stays off for every kernel that feeds the energy ledger: re-association changes
results bit for bit between builds and breaks reproducibility of the closure residual.
``CACHE`` applies only to module-level leaf kernels; kernels composed by a factory are never
cached on disk (Numba keys its cache by qualified name and line, so specialisations of one
factory would collide).
"""
import os

FASTMATH = False
CACHE = os.environ.get("GRAINLAB_NO_CACHE", "0") != "1"

LEAF = dict(cache=CACHE, fastmath=FASTMATH, nogil=True)
