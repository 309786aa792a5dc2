"""The device step loop of a ``CudaBackend`` and the transfers around it: ``advance`` uploads
the host's state, runs the steps, and brings the state, the ledger and the sample sums back.

A step, as on the CPU (``dem_core.stepper``): the walls' servo and drift and the particles'
opening kick and drift; the Verlet-list test (the host reads the status word); a rebuild on the
device when a list expired; the pair pass; the gather with the wall contacts and the closing
kick; the wall loads. The watchdog's verdict on a step is taken on the device at the start of
the next one, which then does nothing, so a run stops in the state of the step that fired.
"""
from __future__ import annotations

import math

import numpy as np

from ..contact.columns import (D_APPROACH, D_I, D_J, D_MAX_OVERLAP, N_WALLACC, S_MAX_OVERLAP)
from ..integrate import K_EKR, K_EKT, K_EPOT, K_IMAX, K_ROLL, K_VMAX2
from ..stepper import STATUS_OK, STATUS_OVERLAP, STATUS_SPEED
from .step_kernels import (SUM_ROWS, F_DISP2, F_OVERLAP, F_STOP, F_VMAX2, F_WALL2, G_APP, G_I,
                           G_J, G_OV)

_PARTICLE_OUT = ("position", "velocity", "velocity_pred", "spin", "spin_pred", "force", "torque",
                 "roll_torque", "roll_strength", "ref_position")
_WALL_OUT = ("center", "velocity", "force", "force_normal", "force_tangential", "stiffness",
             "contacts", "elastic_load", "servo_bias", "work", "impulse", "dissipation",
             "ref_center")


def _put(cuda, store, name, array):
    a = np.ascontiguousarray(array)
    old = store.get(name)
    if old is not None and old.shape == a.shape and old.dtype == a.dtype:
        old.copy_to_device(a)
    else:
        store[name] = cuda.to_device(a)


def upload(b):
    """The host's particles, walls, parameters and accumulators onto the device."""
    sim, cuda = b.sim, b.cuda
    for name, array in sim.P._asdict().items():
        _put(cuda, b.dp, name, array)
    for name, array in sim.W._asdict().items():
        _put(cuda, b.dw, name, array)
    _put(cuda, b.dp, "table", sim.table)
    _put(cuda, b.dp, "gravity", sim.gravity)
    _put(cuda, b.dp, "limits", sim.limits)
    K = sim.K
    b.base_ledger = K.ledger.sum(axis=0)
    b.base_roll = float(K.glob[0])
    b.base_approach = float(K.diag[:, D_APPROACH].max())
    b.pled.copy_to_device(np.zeros(b.pled.shape))
    b.proll.copy_to_device(np.zeros(b.n))
    b.pdiag.copy_to_device(np.zeros(b.pdiag.shape))
    b.pshare3.copy_to_device(np.ascontiguousarray(K.dissipation.sum(axis=0)[None]))
    b.fstat_host[:] = 0.0
    b.fstat.copy_to_device(b.fstat_host)
    if not b.pairs_on_device:
        b.pairs_from_host()


def download(b, sample):
    """The device's state back into the host's arrays; the ledger, the sums of the sample step
    and the diagnostics into ``sim.K`` in its one-chunk layout."""
    sim = b.sim
    P, W, K = sim.P, sim.W, sim.K
    for name in _PARTICLE_OUT:
        b.dp[name].copy_to_host(getattr(P, name))
    for name in _WALL_OUT:
        b.dw[name].copy_to_host(getattr(W, name))
    K.ledger[...] = 0.0
    K.ledger[0] = b.base_ledger + b.pled.copy_to_host().sum(axis=0)
    K.glob[0] = b.base_roll + float(b.proll.copy_to_host().sum())
    K.dissipation[...] = 0.0
    K.dissipation[0] = b.pshare3.copy_to_host()[0]
    pdiag = b.pdiag.copy_to_host()
    worst = int(np.argmax(np.where(np.isnan(pdiag[:, G_OV]), np.inf, pdiag[:, G_OV])))
    K.diag[...] = 0.0
    K.diag[0, D_MAX_OVERLAP] = pdiag[worst, G_OV]
    K.diag[0, D_I] = pdiag[worst, G_I] if pdiag[worst, G_OV] > 0 else -1
    K.diag[0, D_J] = pdiag[worst, G_J] if pdiag[worst, G_OV] > 0 else -1
    K.diag[0, D_APPROACH] = max(b.base_approach, float(pdiag[:, G_APP].max()))
    pkin = b.pkin.copy_to_host()
    K.kin[...] = 0.0
    for col in (K_EKT, K_EKR, K_EPOT, K_ROLL):
        K.kin[0, col] = pkin[:, col].sum()
    v2 = np.where(np.isnan(pkin[:, K_VMAX2]), np.inf, pkin[:, K_VMAX2])
    imax = int(np.argmax(v2))
    K.kin[0, K_VMAX2] = pkin[imax, K_VMAX2]
    K.kin[0, K_IMAX] = imax
    if sample:
        psamp = b.psamp.copy_to_host()
        K.state[...] = 0.0
        K.state[0] = psamp.sum(axis=0)
        K.state[0, S_MAX_OVERLAP] = psamp[:, S_MAX_OVERLAP].max()
    return pdiag, pkin


def advance(b, n_steps, record_last):
    """Run ``n_steps`` steps on the device (the last a sample step). Returns (status, steps
    done) as ``stepper.advance`` does, with ``sim.K.out`` filled on a watchdog stop."""
    sim, k = b.sim, b.step_k
    upload(b)
    b.pairs_on_host = False
    dp, dw, g, bs = b.dp, b.dw, b.grid, b.block
    dt, skin = sim.dt, sim.skin
    rows = b.rows
    status, done = STATUS_OK, n_steps
    for s in range(n_steps):
        k["pre"][1, 1](dp["limits"], b.fstat, dt, dw["mode"], dw["normal"], dw["velocity"],
                       dw["base_velocity"], dw["force"], dw["elastic_load"], dw["servo_bias"],
                       dw["stiffness"], dw["target"], dw["relax"], dw["max_speed"], dw["center"],
                       dw["ref_center"])
        k["open"][g, bs](b.fstat, b.wblock, dp["position"], dp["velocity"], dp["velocity_pred"],
                            dp["spin"], dp["spin_pred"], dp["force"], dp["torque"],
                            dp["roll_torque"], dp["inv_mass"], dp["inv_inertia"], dp["gravity"],
                            dt, dp["ref_position"])
        b.fstat.copy_to_host(b.fstat_host)
        st = b.fstat_host
        if st[F_STOP] != 0.0:
            status, done = (STATUS_OVERLAP if st[F_STOP] == 1.0 else STATUS_SPEED), s
            break
        worst = math.sqrt(st[F_DISP2])
        if not (2.0 * worst <= skin and worst + math.sqrt(st[F_WALL2]) <= skin):
            b.rebuild()
            rows = b.rows
        sample = s == n_steps - 1
        record = record_last and sample
        rec, wrec = b.records() if record else (b.rec_none, b.rec_none)
        k["pairs"][g, bs](dp["position"], dp["velocity"], dp["velocity_pred"], dp["spin"],
                             dp["spin_pred"], dp["radius"], dp["mass"], dp["material"],
                             dp["table"], rows["nbr"], rows["ncount"], rows["hist"],
                             rows["touch"], rec, b.pres, b.pflag, b.own, b.pled,
                             b.pshare3[0], b.psamp, b.pdiag, dt, sample, record)
        k["gather"][g, bs](b.fstat, dp["position"], dp["velocity"], dp["velocity_pred"],
                              dp["spin"], dp["spin_pred"], dp["force"], dp["torque"],
                              dp["roll_torque"], dp["roll_strength"], dp["radius"], dp["mass"],
                              dp["inv_mass"], dp["inertia"], dp["inv_inertia"], dp["material"],
                              dp["gravity"], dp["table"], b.rev, b.rcount, b.pres, b.pflag,
                              b.own, b.wlist, b.wcount, b.whist, b.wtouch, wrec, dw["center"],
                              dw["axis1"], dw["axis2"], dw["normal"], dw["half"], dw["velocity"],
                              dw["material"], b.wblock, b.pled, b.pshare3[0], b.pshare3,
                              b.psamp, b.pdiag, b.pkin, b.proll, b.ident_lo, b.ident_hi, dt,
                              sample, record)
        if b.nw:
            nacc = b.nw * N_WALLACC
            mid = b.wmid.shape[0]
            k["sum_rows"][(mid * nacc + bs - 1) // bs, bs](b.wblock, b.wmid, SUM_ROWS)
            k["sum_rows"][(nacc + bs - 1) // bs, bs](b.wmid, b.acc_flat, mid)
        k["wall_loads"][1, 1](b.acc_wall, dt, dw["velocity"], dw["force"], dw["force_normal"],
                              dw["force_tangential"], dw["stiffness"], dw["contacts"],
                              dw["elastic_load"], dw["work"], dw["impulse"], dw["dissipation"])
    else:
        b.fstat.copy_to_host(b.fstat_host)
        st = b.fstat_host
        if not (st[F_OVERLAP] <= sim.limits[0]):
            status = STATUS_OVERLAP
        elif not (st[F_VMAX2] <= sim.limits[1] * sim.limits[1]):
            status = STATUS_SPEED
    # the sums of the sample step are current only when the last step ran (a stop leaves them
    # to the host's refresh, as on the CPU)
    pdiag, pkin = download(b, sample=status == STATUS_OK)
    if status != STATUS_OK:
        _fill_out(sim.K.out, status, done - 1, pdiag, pkin)
    if record_last and status == STATUS_OK:
        b.pairs_to_host(record=True)
    return status, done


def _fill_out(out, status, step, pdiag, pkin):
    """``K.out`` of a watchdog stop: [status, step, particle, partner, value]."""
    out[0] = status
    out[1] = step
    if status == STATUS_OVERLAP:
        ov = np.where(np.isnan(pdiag[:, G_OV]), np.inf, pdiag[:, G_OV])
        i = int(np.argmax(ov))
        out[2], out[3], out[4] = i, pdiag[i, G_J], pdiag[i, G_OV]
    else:
        v2 = np.where(np.isnan(pkin[:, K_VMAX2]), np.inf, pkin[:, K_VMAX2])
        i = int(np.argmax(v2))
        out[2], out[3] = i, -1
        out[4] = math.sqrt(pkin[i, K_VMAX2]) if pkin[i, K_VMAX2] == pkin[i, K_VMAX2] else pkin[i, K_VMAX2]
