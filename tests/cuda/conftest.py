"""The CUDA path's tests run on Numba's CUDA simulator (``NUMBA_ENABLE_CUDASIM=1``, set here
unless the caller chose otherwise) and need the numba-cuda package; without it they skip.

The simulator runs every kernel as Python on the CPU, so the scenes are small: the same
kernels, the same leaf laws and the same host code as on a GPU, at a few steps per second."""
import os

os.environ.setdefault("NUMBA_ENABLE_CUDASIM", "1")
