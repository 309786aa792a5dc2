"""Small per-row operations the CUDA kernels share: plain Numba functions (compiled for the
device when a kernel calls them, as the CPU path's leaf laws are)."""
from numba import njit

from .._config import KERNEL
from ..contact.columns import L_FRICTION, L_NORMAL_DAMPING, L_SEPARATION, L_TANGENTIAL_DAMPING


@njit(inline="always", **KERNEL)
def sort_row(table, row, count):
    """Insertion sort of ``table[row, :count]`` (a few tens of entries) in place."""
    for a in range(1, count):
        v = table[row, a]
        b = a - 1
        while b >= 0 and table[row, b] > v:
            table[row, b + 1] = table[row, b]
            b -= 1
        table[row, b + 1] = v


@njit(inline="always", **KERNEL)
def add_ledger(ledger, i, d_nd, d_td, d_fr, released):
    """A thread's contact-ledger increments into particle i's row of the cumulative ledger."""
    ledger[i, L_NORMAL_DAMPING] += d_nd
    ledger[i, L_TANGENTIAL_DAMPING] += d_td
    ledger[i, L_FRICTION] += d_fr
    ledger[i, L_SEPARATION] += released
