"""``CudaBackend``: a ``Simulation``'s step loop on a CUDA device.

The host's arrays (``Simulation.P``, ``W``, ``K``) stay the run's record: every ``advance``
uploads them, runs its steps on the device and brings them back, so datasets, checkpoints,
the watchdog's checks between samples and every protocol see the same state as on the CPU.
The contact tables (the half Verlet list with its history, the reverse lists, the wall
candidates) live on the device; they are converted to the CPU's CSR lists (``state.Pairs``,
``WallPairs``) only when the host needs them: a contact record (frames), a checkpoint, a
rebuild on the host (a wall moved between phases) or a watchdog stop. Per step the host reads
one status word of 8 numbers (the Verlet-list test and the watchdog's verdict).
"""
from __future__ import annotations

import math

import numpy as np

from ..contact.columns import (N_LEDGER, N_PP, N_REC,
                               N_STATE, N_WALLACC)
from ..integrate import N_KIN
from ..state import Pairs, WallPairs
from . import require_cuda
from .cell_kernels import build_cell_kernels
from . import simulator
from .step_kernels import (BLOCK, SIMULATOR_BLOCK, SUM_ROWS, F_OVERFLOW, N_FSTAT, N_PDIAG, N_PRES, build_step_kernels)

KEPLER = math.pi / (3.0 * math.sqrt(2.0))     # the densest packing of equal spheres


def capacities(radius, skin, max_overlap_ratio, cell_size=None) -> tuple:
    """(row capacity, cell capacity) from the ratio of the largest to the smallest radius.

    Hard cores of radius r' = r_min (1 - ratio/2) (two spheres overlap by at most ``ratio`` of
    the smaller radius before the watchdog stops the run) at most Kepler-dense in the ball of
    radius R_max + r_min + skin + r' around a sphere, or in a cell widened by r' on each side.
    The bound is a starting size, not a promise: a table that overflows grows (``CudaBackend``).
    """
    r_min = float(np.min(radius))
    r_max = float(np.max(radius))
    core = r_min * (1.0 - 0.5 * max_overlap_ratio)
    cut = r_max + r_min + skin
    rows = KEPLER * ((cut + core) ** 3 - (r_max * (1.0 - 0.5 * max_overlap_ratio)) ** 3) / core ** 3
    cap = int(min(max(radius.size - 1, 1), math.ceil(rows) + 2))
    size = 2.0 * r_max + skin if cell_size is None else cell_size
    cell = KEPLER * (size + 2.0 * core) ** 3 / (4.0 / 3.0 * math.pi * core ** 3)
    return cap, int(min(radius.size, math.ceil(cell) + 1))


class CudaBackend:
    """The device copies of one ``Simulation`` and its step loop on them."""

    def __init__(self, sim):
        self.cuda = cuda = require_cuda()
        from . import device_name

        self.device_name = device_name()
        self.sim = sim
        P, W = sim.P, sim.W
        self.n = n = P.position.shape[0]
        self.nw = nw = W.center.shape[0]
        self.step_k = build_step_kernels(sim.spec, nw)
        self.cell_k = build_cell_kernels()
        sim_mode = simulator()
        self.block = SIMULATOR_BLOCK if sim_mode else BLOCK
        self.grid = (n + self.block - 1) // self.block
        self.cap, self.ccap = capacities(P.radius, sim.skin, float(sim.limits[0]))
        self.grows = 0
        hw = max(1, sim.spec.history_width)
        self.hw = sim.spec.history_width
        dev = cuda.device_array
        self.fstat_host = np.zeros(N_FSTAT)
        self.fstat = cuda.to_device(self.fstat_host)
        self.dp = {}                         # device copies of sim.P's arrays, by field
        self.dw = {}                         # and of sim.W's
        self._alloc_rows(self.cap)
        self.wlist = dev((n, max(nw, 1)), np.int32)
        self.wcount = cuda.to_device(np.zeros(n, np.int32))
        self.whist = cuda.to_device(np.zeros((n * max(nw, 1), hw)))
        self.wtouch = cuda.to_device(np.zeros(n * max(nw, 1), np.uint8))
        # the contact records (frames) are allocated at the first recorded step
        self.wrec = None
        self.rec_none = cuda.to_device(np.zeros((1, N_REC)))
        self.own = dev((n, 7))
        self.pled = cuda.to_device(np.zeros((n, N_LEDGER)))
        self.pshare3 = cuda.to_device(np.zeros((1, n, N_PP)))
        self.psamp = cuda.to_device(np.zeros((n, N_STATE)))
        self.pdiag = cuda.to_device(np.zeros((n, N_PDIAG)))
        self.pkin = cuda.to_device(np.zeros((n, N_KIN)))
        self.proll = cuda.to_device(np.zeros(n))
        self.ident_lo = cuda.to_device(np.arange(n, dtype=np.int64))
        self.ident_hi = cuda.to_device(np.arange(1, n + 1, dtype=np.int64))
        self.wblock = cuda.to_device(np.zeros((self.grid, max(1, nw * N_WALLACC))))
        nacc = max(1, nw * N_WALLACC)
        self.wmid = cuda.to_device(np.zeros(((self.grid + SUM_ROWS - 1) // SUM_ROWS, nacc)))
        self.acc_wall = cuda.to_device(np.zeros((1, max(nw, 1), N_WALLACC)))
        self.acc_flat = self.acc_wall.reshape(1, max(nw, 1) * N_WALLACC)
        self.pairs_on_device = False         # the device tables hold the latest contacts
        self.pairs_on_host = True            # sim.C / sim.WP hold them
        self.rebuilds = 0

    # ------------------------------------------------------------------ tables
    def _alloc_rows(self, cap):
        cuda, n, hw = self.cuda, self.n, max(1, self.sim.spec.history_width)
        new = {}
        for side in ("a", "b"):
            new[side] = {"nbr": cuda.to_device(np.zeros((n, cap), np.int32)),
                         "ncount": cuda.to_device(np.zeros(n, np.int32)),
                         "hist": cuda.to_device(np.zeros((n * cap, hw))),
                         "touch": cuda.to_device(np.zeros(n * cap, np.uint8))}
        self.rows, self.spare = new["a"], new["b"]
        self.rev = cuda.device_array((n, cap), np.int32)
        self.rcount = cuda.to_device(np.zeros(n, np.int32))
        self.pres = cuda.device_array((n * cap, N_PRES))
        self.pflag = cuda.to_device(np.zeros(n * cap, np.uint8))
        self.rec = None
        self.cap = cap

    def records(self):
        """The sphere-sphere and sphere-wall contact records (allocated on first use: a run
        without frames never holds them)."""
        if self.rec is None:
            self.rec = self.cuda.to_device(np.zeros((self.n * self.cap, N_REC)))
        if self.wrec is None:
            self.wrec = self.cuda.to_device(np.zeros((self.n * max(self.nw, 1), N_REC)))
        return self.rec, self.wrec

    def _grow_rows(self, need):
        """Larger row tables, the current rows copied into them (their slots renumbered)."""
        old = {k: v.copy_to_host() for k, v in self.rows.items()}
        old_cap = self.cap
        self._alloc_rows(int(max(need, math.ceil(1.5 * old_cap))))
        self._put_rows(old["nbr"], old["ncount"], old["hist"].reshape(self.n, old_cap, -1),
                       old["touch"].reshape(self.n, old_cap))
        self.grows += 1

    def _put_rows(self, nbr, ncount, hist, touch):
        """Rows given per particle (nbr (n, c), hist (n, c, hw), touch (n, c)) onto the device."""
        n, cap = self.n, self.cap
        c = nbr.shape[1]
        full_nbr = np.zeros((n, cap), np.int32)
        full_hist = np.zeros((n, cap, max(1, self.sim.spec.history_width)))
        full_touch = np.zeros((n, cap), np.uint8)
        full_nbr[:, :c] = nbr
        full_hist[:, :c, :hist.shape[2]] = hist
        full_touch[:, :c] = touch
        r = self.rows
        r["nbr"].copy_to_device(full_nbr)
        r["ncount"].copy_to_device(np.ascontiguousarray(ncount, np.int32))
        r["hist"].copy_to_device(full_hist.reshape(n * cap, -1))
        r["touch"].copy_to_device(full_touch.reshape(-1))
        self._reverse()

    def _reverse(self):
        k, g = self.cell_k, self.grid
        self.pflag.copy_to_device(np.zeros(self.n * self.cap, np.uint8))
        k["fill_int"][g, self.block](self.rcount, 0)
        k["reverse"][g, self.block](self.rows["nbr"], self.rows["ncount"], self.rev, self.rcount, self.fstat)
        k["sort_rev"][g, self.block](self.rev, self.rcount)

    def pairs_from_host(self):
        """The host's CSR lists (``sim.C``, ``sim.WP``) into the device tables."""
        sim, n, nw = self.sim, self.n, self.nw
        C, WP = sim.C, sim.WP
        counts = np.diff(C.row_start).astype(np.int64)
        need = int(counts.max()) if n else 0
        if need > self.cap:
            self._alloc_rows(int(math.ceil(1.25 * need)))
            self.grows += 1
        m = int(C.row_start[-1])
        rows = np.repeat(np.arange(n), counts)
        col = np.arange(m) - C.row_start[rows]
        c = max(need, 1)
        nbr = np.zeros((n, c), np.int32)
        hist = np.zeros((n, c, max(1, self.hw)))
        touch = np.zeros((n, c), np.uint8)
        nbr[rows, col] = C.pair_j[:m]
        if self.hw:
            hist[rows, col, :] = C.hist[:m]
        touch[rows, col] = C.touch[:m]
        self._put_rows(nbr, counts, hist, touch)
        mw = int(WP.count[0])
        wi, ww = WP.wpair_i[:mw].astype(np.int64), WP.wpair_w[:mw].astype(np.int64)
        wcount = np.bincount(wi, minlength=n).astype(np.int32)
        start = np.concatenate([[0], np.cumsum(wcount)])
        wlist = np.zeros((n, max(nw, 1)), np.int32)
        wlist[wi, np.arange(mw) - start[wi]] = ww
        q = wi * max(nw, 1) + ww
        whist = np.zeros((n * max(nw, 1), max(1, self.hw)))
        wtouch = np.zeros(n * max(nw, 1), np.uint8)
        if self.hw:
            whist[q] = WP.hist[:mw]
        wtouch[q] = WP.touch[:mw]
        self.wlist.copy_to_device(wlist)
        self.wcount.copy_to_device(wcount)
        self.whist.copy_to_device(whist)
        self.wtouch.copy_to_device(wtouch)
        self.pairs_on_device = True

    def pairs_to_host(self, record=False):
        """The device tables as the CPU's CSR lists in ``sim.C`` / ``sim.WP`` (with the contact
        record when ``record``)."""
        if self.pairs_on_host:
            return
        sim, n, cap, nw = self.sim, self.n, self.cap, max(self.nw, 1)
        r = self.rows
        ncount = r["ncount"].copy_to_host().astype(np.int64)
        mask = np.arange(cap)[None, :] < ncount[:, None]
        m = int(ncount.sum())
        size = max(m, 1)
        pair_j = np.zeros(size, np.int32)
        pair_j[:m] = r["nbr"].copy_to_host()[mask]
        hist = np.zeros((size, self.hw))
        if self.hw:
            hist[:m] = r["hist"].copy_to_host().reshape(n, cap, -1)[mask][:, :self.hw]
        touch = np.zeros(size, np.uint8)
        touch[:m] = r["touch"].copy_to_host().reshape(n, cap)[mask]
        rec = np.zeros((size, N_REC))
        if record:
            rec[:m] = self.rec.copy_to_host().reshape(n, cap, N_REC)[mask]
        row_start = np.zeros(n + 1, np.int64)
        np.cumsum(ncount, out=row_start[1:])
        sim.C = Pairs(row_start=row_start, pair_j=pair_j, hist=hist, touch=touch, rec=rec)
        wcount = self.wcount.copy_to_host().astype(np.int64)
        wmask = np.arange(nw)[None, :] < wcount[:, None]
        mw = int(wcount.sum())
        wsize = max(mw, 1)
        wi = np.zeros(wsize, np.int32)
        ww = np.zeros(wsize, np.int32)
        wi[:mw] = np.repeat(np.arange(n), wcount)
        ww[:mw] = self.wlist.copy_to_host()[wmask]
        q = wi[:mw].astype(np.int64) * nw + ww[:mw]
        whist = np.zeros((wsize, self.hw))
        if self.hw:
            whist[:mw] = self.whist.copy_to_host()[q][:, :self.hw]
        wtouch = np.zeros(wsize, np.uint8)
        wtouch[:mw] = self.wtouch.copy_to_host()[q]
        wrec = np.zeros((wsize, N_REC))
        if record:
            wrec[:mw] = self.wrec.copy_to_host()[q]
        sim.WP = WallPairs(wpair_i=wi, wpair_w=ww, count=np.array([mw], np.int64), hist=whist,
                           touch=wtouch, rec=wrec)
        K = sim.K
        K.chunk_lo[:] = 0
        K.chunk_hi[:] = n
        K.wchunk_lo[:] = 0
        K.wchunk_hi[:] = mw
        K.span_hi[:] = n
        self.pairs_on_host = True

    def host_changed(self):
        """The host rebuilt or restored its lists (and may have renumbered the particles)."""
        self.pairs_on_host = True
        self.pairs_on_device = False

    def rebuild(self):
        """A rebuild of the device tables at the current positions (history by key)."""
        sim, cuda, k, g, n = self.sim, self.cuda, self.cell_k, self.grid, self.n
        d, W = self.dp, self.dw
        bounds = cuda.to_device(np.array([np.inf] * 6))
        k["bounds"][g, self.block](d["position"], bounds)
        b = bounds.copy_to_host()
        lo, hi = b[:3], -b[3:]
        from ..neighbors import grid_size
        size, dims = grid_size(lo, hi, 2.0 * float(sim.P.radius.max()) + sim.skin, max(2 * n, 64))
        ccap = capacities(sim.P.radius, sim.skin, float(sim.limits[0]), size)[1]
        n_cells = int(dims[0] * dims[1] * dims[2])
        d_lo, d_dims = cuda.to_device(lo.copy()), cuda.to_device(dims.astype(np.int64))
        while True:
            count = cuda.to_device(np.zeros(n_cells, np.int32))
            members = cuda.device_array((n_cells, ccap), np.int32)
            self._set_overflow(0.0)
            k["bin"][g, self.block](d["position"], d_lo, size, d_dims, count, members, self.fstat)
            if self._overflow() == 0:
                break
            ccap = int(ccap * 2)
            self.grows += 1
        while True:
            self._set_overflow(0.0)
            old, new = self.rows, self.spare
            k["rows"][g, self.block](d["position"], d["radius"], sim.skin, d_lo, size, d_dims, count,
                                members, old["nbr"], old["ncount"], old["hist"], old["touch"],
                                new["nbr"], new["ncount"], new["hist"], new["touch"], self.pflag,
                                self.rcount, W["center"], W["axis1"], W["axis2"], W["normal"],
                                W["half"], self.wlist, self.wcount, self.whist, self.wtouch,
                                d["ref_position"], self.fstat)
            if self._overflow() == 0:
                break
            self._grow_rows(self.cap + 1)
        self.rows, self.spare = new, old
        k["reverse"][g, self.block](self.rows["nbr"], self.rows["ncount"], self.rev, self.rcount, self.fstat)
        if self._overflow() != 0:      # a reverse list longer than a row: grow and build again
            self._grow_rows(self.cap + 1)
            return self.rebuild()
        k["sort_rev"][g, self.block](self.rev, self.rcount)
        k["walls_reset"][1, 1](W["center"], W["ref_center"])
        self.rebuilds += 1
        sim.rebuilds += 1

    def _set_overflow(self, value):
        self.fstat_host[F_OVERFLOW] = value
        self.fstat.copy_to_device(self.fstat_host)

    def _overflow(self):
        self.fstat.copy_to_host(self.fstat_host)
        return self.fstat_host[F_OVERFLOW]
