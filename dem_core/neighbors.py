"""O(N) contact detection: a cell list, a half Verlet list with skin, spatial reordering.

The Verlet list holds every pair (i < j) closer than R_i + R_j + skin, as a CSR table
(``row_start[i] .. row_start[i+1]`` index ``pair_j``). It stays valid while no two spheres can
have closed the skin, i.e. until the largest displacement since the build exceeds skin / 2
(or, for a wall, until a particle and the wall together moved more than the skin). At each
rebuild the particles are renumbered in cell order (a lexicographic space-filling order) so that
neighbours sit together in memory, and the per-contact history is carried over by pair key.
"""

import math

import numpy as np
from numba import njit, prange

from ._config import LEAF
from .contact.geometry import wall_candidate

_PAR = dict(LEAF, parallel=True)


@njit(**LEAF)
def grid_for(position, cell_size, max_cells):
    """Origin, cell size and dimensions of a grid covering all particles.

    The cell size grows if the box would need more than ``max_cells`` cells (a dilute gas in a
    large box), so memory stays O(N).
    """
    n = position.shape[0]
    lo = np.empty(3)
    hi = np.empty(3)
    for k in range(3):
        lo[k] = position[0, k]
        hi[k] = position[0, k]
    for i in range(1, n):
        for k in range(3):
            v = position[i, k]
            if v < lo[k]:
                lo[k] = v
            if v > hi[k]:
                hi[k] = v
    size, dims = grid_size(lo, hi, cell_size, max_cells)
    return lo, size, dims


@njit(**LEAF)
def grid_size(lo, hi, cell_size, max_cells):
    """Cell size and dimensions of a grid over the box [lo, hi] (``grid_for``): the cell size
    grows until the grid has at most ``max_cells`` cells."""
    size = cell_size
    dims = np.empty(3, np.int64)
    # counted in floats: a tiny cell in a large box would overflow int64
    for _ in range(400):
        total = 1.0
        for k in range(3):
            total *= math.floor((hi[k] - lo[k]) / size) + 1.0
        if total <= max_cells:
            break
        size *= max(1.25, (total / max_cells) ** (1.0 / 3.0))
    for k in range(3):
        dims[k] = int((hi[k] - lo[k]) / size) + 1
    return size, dims


@njit(**LEAF)
def cell_order(position, lo, size, dims):
    """Counting sort of particles by cell. Returns (order, cell_start) with order[new] = old."""
    n = position.shape[0]
    ncell = dims[0] * dims[1] * dims[2]
    cell = np.empty(n, np.int64)
    count = np.zeros(ncell + 1, np.int64)
    for i in range(n):
        ix = min(int((position[i, 0] - lo[0]) / size), dims[0] - 1)
        iy = min(int((position[i, 1] - lo[1]) / size), dims[1] - 1)
        iz = min(int((position[i, 2] - lo[2]) / size), dims[2] - 1)
        c = (ix * dims[1] + iy) * dims[2] + iz
        cell[i] = c
        count[c + 1] += 1
    for c in range(ncell):
        count[c + 1] += count[c]
    cell_start = count.copy()
    fill = count[:-1].copy()
    order = np.empty(n, np.int64)
    for i in range(n):
        c = cell[i]
        order[fill[c]] = i
        fill[c] += 1
    return order, cell_start


@njit(**_PAR)
def count_pairs(position, radius, skin, lo, size, dims, cell_start, row_count):
    """Number of Verlet partners j > i of each particle (particles already in cell order)."""
    n = position.shape[0]
    for i in prange(n):
        row_count[i] = _scan_row(i, position, radius, skin, lo, size, dims, cell_start,
                                 row_count, 0, False)


@njit(**_PAR)
def fill_pairs(position, radius, skin, lo, size, dims, cell_start, row_start, pair_j):
    n = position.shape[0]
    for i in prange(n):
        _scan_row(i, position, radius, skin, lo, size, dims, cell_start, pair_j, row_start[i], True)


@njit(**LEAF)
def _scan_row(i, position, radius, skin, lo, size, dims, cell_start, out, offset, write):
    xi = position[i, 0]
    yi = position[i, 1]
    zi = position[i, 2]
    ri = radius[i]
    ix = min(int((xi - lo[0]) / size), dims[0] - 1)
    iy = min(int((yi - lo[1]) / size), dims[1] - 1)
    iz = min(int((zi - lo[2]) / size), dims[2] - 1)
    k = 0
    for cx in range(max(ix - 1, 0), min(ix + 2, dims[0])):
        for cy in range(max(iy - 1, 0), min(iy + 2, dims[1])):
            base = (cx * dims[1] + cy) * dims[2]
            for cz in range(max(iz - 1, 0), min(iz + 2, dims[2])):
                c = base + cz
                for j in range(cell_start[c], cell_start[c + 1]):
                    if j <= i:
                        continue
                    dx = position[j, 0] - xi
                    dy = position[j, 1] - yi
                    dz = position[j, 2] - zi
                    cut = ri + radius[j] + skin
                    if dx * dx + dy * dy + dz * dz < cut * cut:
                        if write:
                            out[offset + k] = j
                        k += 1
    if write:
        # sort the row so that searches and memory access go in order
        row = out[offset:offset + k]
        row.sort()
    return k


@njit(**LEAF)
def build_wall_pairs(position, radius, skin, wall_center, wall_axis1, wall_axis2, wall_normal,
                     wall_half, wpair_i, wpair_w, count_only):
    """Particle-wall candidates (``contact.geometry.wall_candidate``)."""
    n = position.shape[0]
    nw = wall_center.shape[0]
    k = 0
    for i in range(n):
        for w in range(nw):
            if wall_candidate(position[i, 0], position[i, 1], position[i, 2], wall_center[w],
                              wall_axis1[w], wall_axis2[w], wall_normal[w], wall_half[w, 0],
                              wall_half[w, 1], radius[i], skin):
                if not count_only:
                    wpair_i[k] = i
                    wpair_w[k] = w
                k += 1
    return k


@njit(**LEAF)
def transfer_pair_history(order, old_row_start, old_pair_j, old_hist, old_touch,
                          new_row_start, new_pair_j, new_hist, new_touch, swap_sign):
    """Carry per-contact history over a rebuild (with renumbering ``order[new] = old``).

    History is stored for the pair (a, b), a < b, as seen from a. A pair whose order flips
    under renumbering takes the history times ``swap_sign`` (-1 for vector springs, +1 for
    scalars). Rows of pairs that are not touching are not carried: history ends at separation.
    """
    n = new_row_start.shape[0] - 1
    ncol = new_hist.shape[1]
    carried = 0
    for i in range(n):
        oi = order[i]
        for p in range(new_row_start[i], new_row_start[i + 1]):
            oj = order[new_pair_j[p]]
            a = oi if oi < oj else oj
            b = oj if oi < oj else oi
            found = -1
            lo = old_row_start[a]
            hi = old_row_start[a + 1]
            # rows are sorted: binary search for b
            while lo < hi:
                mid = (lo + hi) // 2
                if old_pair_j[mid] < b:
                    lo = mid + 1
                else:
                    hi = mid
            if lo < old_row_start[a + 1] and old_pair_j[lo] == b and old_touch[lo]:
                found = lo
            if found >= 0:
                new_touch[p] = 1
                for c in range(ncol):
                    s = swap_sign[c] if oi > oj else 1.0
                    new_hist[p, c] = s * old_hist[found, c]
                carried += 1
            else:
                new_touch[p] = 0
                for c in range(ncol):
                    new_hist[p, c] = 0.0
    return carried


@njit(**LEAF)
def transfer_wall_history(order, old_wpair_i, old_wpair_w, old_hist, old_touch, n_old,
                          new_wpair_i, new_wpair_w, new_hist, new_touch, n_new):
    """Carry particle-wall history over a rebuild; wall pairs are keyed by (old particle, wall)."""
    ncol = new_hist.shape[1]
    nwall_max = 0
    for k in range(n_old):
        if old_wpair_w[k] + 1 > nwall_max:
            nwall_max = old_wpair_w[k] + 1
    # key = old particle * nwall + wall, old list sorted by particle then wall
    carried = 0
    for p in range(n_new):
        oi = order[new_wpair_i[p]]
        w = new_wpair_w[p]
        lo = 0
        hi = n_old
        while lo < hi:
            mid = (lo + hi) // 2
            if old_wpair_i[mid] < oi or (old_wpair_i[mid] == oi and old_wpair_w[mid] < w):
                lo = mid + 1
            else:
                hi = mid
        if lo < n_old and old_wpair_i[lo] == oi and old_wpair_w[lo] == w and old_touch[lo]:
            new_touch[p] = 1
            for c in range(ncol):
                new_hist[p, c] = old_hist[lo, c]
            carried += 1
        else:
            new_touch[p] = 0
            for c in range(ncol):
                new_hist[p, c] = 0.0
    return carried


#: the contact pass and the kicks index particles and list slots as unsigned 32-bit integers
#: (no negative-index wraparound on each array access: 7 % of a step on dense_11700); the
#: partner list stores particle indices as int32
MAX_PARTICLES = 2 ** 31 - 1
MAX_SLOTS = 2 ** 32 - 1


def _check_index_range(n_particles, n_slots):
    """Refuse a scene the 32-bit indices of the kernels cannot address (instead of a silent
    wraparound)."""
    from .errors import SceneError
    if n_particles > MAX_PARTICLES:
        raise SceneError(f"{n_particles:,} particles: the kernels index at most "
                         f"{MAX_PARTICLES:,} (32-bit indices); split the scene")
    if n_slots > MAX_SLOTS:
        raise SceneError(f"{n_slots:,} pairs in a Verlet list of {n_particles:,} particles: the "
                         f"kernels index at most {MAX_SLOTS:,} (32-bit indices); shrink the "
                         "skin or split the scene")


def rebuild_lists(P, C, WP, W, K, skin, spec) -> tuple:
    """A rebuild of both Verlet lists at the current positions: the particles renumbered in cell
    order (their per-particle dissipation with them), the sphere-sphere list (CSR, j > i) and the
    sphere-wall list, each contact's history and touch flag carried over by key, the thread chunks
    balanced by work, and the reference positions reset. Returns the new (``Pairs``, ``WallPairs``)."""
    from .contact.columns import N_REC
    from .state import Pairs, WallPairs

    n = P.position.shape[0]
    _check_index_range(n, 0)            # before anything is renumbered
    if K.dissipation.shape[0] > 1:
        K.dissipation[0] += K.dissipation[1:].sum(axis=0)
        K.dissipation[1:] = 0.0
    cell = 2.0 * float(P.radius.max()) + skin
    lo, size, dims = grid_for(P.position, cell, max(8 * n, 64))
    order, cell_start = cell_order(P.position, lo, size, dims)
    for arr in (P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred, P.force, P.torque,
                P.roll_torque, P.roll_strength, P.radius, P.mass, P.inv_mass, P.inertia,
                P.inv_inertia, P.material, P.pid):
        arr[...] = arr[order]
    K.dissipation[0] = K.dissipation[0][order]
    row_count = np.empty(n, np.int64)
    count_pairs(P.position, P.radius, skin, lo, size, dims, cell_start, row_count)
    row_start = np.zeros(n + 1, np.int64)
    np.cumsum(row_count, out=row_start[1:])
    m = int(row_start[-1])
    _check_index_range(n, m)            # the list's slots
    hw = spec.history_width
    cap = max(m, 1)
    pair_j = np.empty(cap, np.int32)
    fill_pairs(P.position, P.radius, skin, lo, size, dims, cell_start, row_start, pair_j)
    hist = np.zeros((cap, hw))
    touch = np.zeros(cap, np.uint8)
    swap = spec.history_swap_sign
    if hw:
        transfer_pair_history(order, C.row_start, C.pair_j, C.hist, C.touch, row_start, pair_j, hist,
                              touch, swap)
    C = Pairs(row_start=row_start, pair_j=pair_j, hist=hist, touch=touch, rec=np.zeros((cap, N_REC)))
    args = (P.position, P.radius, skin, W.center, W.axis1, W.axis2, W.normal, W.half)
    mw = build_wall_pairs(*args, np.zeros(0, np.int32), np.zeros(0, np.int32), True)
    _check_index_range(n, mw)
    wcap = max(mw, 1)
    wi = np.zeros(wcap, np.int32)
    ww = np.zeros(wcap, np.int32)
    build_wall_pairs(*args, wi, ww, False)
    whist = np.zeros((wcap, hw))
    wtouch = np.zeros(wcap, np.uint8)
    # always: a wall contact's touch flag decides whether a sphere past the plane is still
    # in contact (driven through it) or was never in front of it (see contact.model)
    transfer_wall_history(order, WP.wpair_i, WP.wpair_w, WP.hist, WP.touch, int(WP.count[0]), wi, ww,
                          whist, wtouch, mw)
    WP = WallPairs(wpair_i=wi, wpair_w=ww, count=np.array([mw], np.int64), hist=whist,
                   touch=wtouch, rec=np.zeros((wcap, N_REC)))
    # balance chunks by work: pairs + wall pairs + 1 per particle
    cost = row_count.astype(np.float64) + 1.0
    if mw:
        cost += np.bincount(wi[:mw], minlength=n)
    csum = np.cumsum(cost)
    n_chunks = K.chunk_lo.shape[0]
    bounds = np.searchsorted(csum, csum[-1] * np.arange(1, n_chunks) / n_chunks)
    edges = np.concatenate([[0], bounds, [n]]).astype(np.int64)
    K.chunk_lo[:] = edges[:-1]
    K.chunk_hi[:] = edges[1:]
    K.wchunk_lo[:] = np.searchsorted(wi[:mw], K.chunk_lo)
    K.wchunk_hi[:] = np.searchsorted(wi[:mw], K.chunk_hi)
    # the particles a chunk's pairs write to: its own and their partners j > i
    for c in range(n_chunks):
        a, b = row_start[K.chunk_lo[c]], row_start[K.chunk_hi[c]]
        top = int(pair_j[a:b].max()) + 1 if b > a else 0
        K.span_hi[c] = max(int(K.chunk_hi[c]), top)
    P.ref_position[...] = P.position
    W.ref_center[...] = W.center
    return C, WP
