"""Contact detection on the device: a cell list sorted by cell, the half Verlet list with
history carried over by key, the reverse lists and each particle's wall candidates.

The tables have fixed capacities, sized on the host from the ratio of the largest to the
smallest radius (``backend.capacities``): ``cell_members[c, :ccap]`` the particles of cell c,
``nbr[i, :cap]`` the partners j > i of particle i, sorted by j (as the CPU's rows), and
``rev[j, :cap]`` the slots whose partner is j, sorted. A table that overflows its capacity is
never truncated silently: the kernels count the overflow and the host grows the table and
builds again. The particles keep their order (the CPU path renumbers them at each rebuild; the
device does not, so the host's ids stay valid between transfers).
"""
from __future__ import annotations

from functools import lru_cache

from numba import cuda

from ..contact.geometry import wall_candidate
from .row_ops import sort_row
from .step_kernels import F_OVERFLOW


@lru_cache(maxsize=None)
def build_cell_kernels():
    """The rebuild's kernels (one set per process: they depend on no model choice)."""

    @cuda.jit
    def k_fill_int(a, value):
        k = cuda.grid(1)
        if k < a.shape[0]:
            a[k] = value

    @cuda.jit
    def k_bounds(position, bounds):
        """bounds = (min x, min y, min z, -max x, -max y, -max z) of the positions (atomic
        minima; the host sets +inf first)."""
        i = cuda.grid(1)
        if i < position.shape[0]:
            for k in range(3):
                cuda.atomic.min(bounds, k, position[i, k])
                cuda.atomic.min(bounds, 3 + k, -position[i, k])

    @cuda.jit(device=True)
    def cell_of(x, y, z, lo, size, dims):
        ix = min(int((x - lo[0]) / size), dims[0] - 1)
        iy = min(int((y - lo[1]) / size), dims[1] - 1)
        iz = min(int((z - lo[2]) / size), dims[2] - 1)
        return ix, iy, iz

    @cuda.jit
    def k_bin(position, lo, size, dims, cell_count, cell_members, fstat):
        """Each particle into its cell's member list (counting by atomics)."""
        i = cuda.grid(1)
        if i < position.shape[0]:
            ix, iy, iz = cell_of(position[i, 0], position[i, 1], position[i, 2], lo, size, dims)
            c = (ix * dims[1] + iy) * dims[2] + iz
            slot = cuda.atomic.add(cell_count, c, 1)
            if slot < cell_members.shape[1]:
                cell_members[c, slot] = i
            else:
                cuda.atomic.add(fstat, F_OVERFLOW, 1.0)

    @cuda.jit
    def k_rows(position, radius, skin, lo, size, dims, cell_count, cell_members,
               old_nbr, old_ncount, old_hist, old_touch, nbr, ncount, hist, touch, pflag, rcount,
               wall_center, wall_axis1, wall_axis2, wall_normal, wall_half, wlist, wcount,
               whist, wtouch, ref_position, fstat):
        """Particle i's partners j > i closer than R_i + R_j + skin (sorted by j), their history
        carried from the old row when the contact was touching; its wall candidates (the
        history of a wall that is no longer one is cleared); the reference position reset."""
        i = cuda.grid(1)
        if i >= position.shape[0]:
            return
        cap = nbr.shape[1]
        xi = position[i, 0]
        yi = position[i, 1]
        zi = position[i, 2]
        ri = radius[i]
        ix, iy, iz = cell_of(xi, yi, zi, lo, size, dims)
        k = 0
        for cx in range(max(ix - 1, 0), min(ix + 2, dims[0])):
            for cy in range(max(iy - 1, 0), min(iy + 2, dims[1])):
                base = (cx * dims[1] + cy) * dims[2]
                for cz in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                    c = base + cz
                    for m in range(min(cell_count[c], cell_members.shape[1])):
                        j = cell_members[c, m]
                        if j <= i:
                            continue
                        dx = position[j, 0] - xi
                        dy = position[j, 1] - yi
                        dz = position[j, 2] - zi
                        cut = ri + radius[j] + skin
                        if dx * dx + dy * dy + dz * dz < cut * cut:
                            if k < cap:
                                nbr[i, k] = j
                            k += 1
        if k > cap:
            cuda.atomic.add(fstat, F_OVERFLOW, 1.0)
            k = cap
        sort_row(nbr, i, k)
        ncount[i] = k
        rcount[i] = 0
        # carry the history of touching contacts over (both rows sorted: a merge)
        width = hist.shape[1]
        old_cap = old_nbr.shape[1]
        o = 0
        n_old = old_ncount[i]
        for a in range(k):
            j = nbr[i, a]
            p = i * cap + a
            while o < n_old and old_nbr[i, o] < j:
                o += 1
            op = i * old_cap + o
            pflag[p] = 0
            if o < n_old and old_nbr[i, o] == j and old_touch[op]:
                touch[p] = 1
                for col in range(width):
                    hist[p, col] = old_hist[op, col]
            else:
                touch[p] = 0
                for col in range(width):
                    hist[p, col] = 0.0
        nw = wall_center.shape[0]
        m = 0
        for w in range(nw):
            q = i * nw + w
            if wall_candidate(xi, yi, zi, wall_center[w], wall_axis1[w], wall_axis2[w],
                              wall_normal[w], wall_half[w, 0], wall_half[w, 1], ri, skin):
                wlist[i, m] = w
                m += 1
            else:
                wtouch[q] = 0
                for col in range(whist.shape[1]):
                    whist[q, col] = 0.0
        wcount[i] = m
        for d in range(3):
            ref_position[i, d] = position[i, d]

    @cuda.jit
    def k_reverse(nbr, ncount, rev, rcount, fstat):
        """Each slot into the reverse list of its partner j (order fixed by ``k_sort_rev``)."""
        i = cuda.grid(1)
        if i >= ncount.shape[0]:
            return
        cap = nbr.shape[1]
        for k in range(ncount[i]):
            j = nbr[i, k]
            m = cuda.atomic.add(rcount, j, 1)
            if m < rev.shape[1]:
                rev[j, m] = i * cap + k
            else:
                cuda.atomic.add(fstat, F_OVERFLOW, 1.0)

    @cuda.jit
    def k_sort_rev(rev, rcount):
        """Sort each reverse list by slot (that is, by i), so that the gather adds the pair
        forces in the order of the CPU pass."""
        j = cuda.grid(1)
        if j >= rcount.shape[0]:
            return
        sort_row(rev, j, min(rcount[j], rev.shape[1]))

    @cuda.jit
    def k_walls_reset(center, ref_center):
        if cuda.grid(1) == 0:
            for w in range(center.shape[0]):
                for d in range(3):
                    ref_center[w, d] = center[w, d]

    return {"fill_int": k_fill_int, "bounds": k_bounds, "bin": k_bin, "rows": k_rows,
            "reverse": k_reverse, "sort_rev": k_sort_rev, "walls_reset": k_walls_reset}
