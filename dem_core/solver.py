"""The step loop and the ``Simulation`` object that owns the state of a run.

Data flow per step (kick-drift-kick, see ``integrate``):

    servo walls pick their velocity from the wall loads at t(n)
    opening kick + drift of particles and walls          -> x(n+1), v(n+1/2), v_pred(n+1)
    Verlet-list test; a rebuild (renumbering, history carry-over) when needed
    contact pass at x(n+1)                                -> F(n+1), work increments of [n, n+1]
    chunk reduction, wall loads, boundary work of [n, n+1]
    closing kick                                          -> v(n+1), rolling friction, energies

Everything in the loop is compiled; Python sees the run only between samples (and at rebuilds,
which allocate). Specialisation: ``build_stepper(spec)`` composes the contact pass of the scene's
``ContactSpec`` with the generic passes, once per process and spec.
"""
from __future__ import annotations

import json
import math
import time as _time
import warnings
from functools import lru_cache
from typing import NamedTuple

import numba
import numpy as np
from numba import njit

from . import neighbors as nb
from . import watchdog as wd
from ._config import KERNEL
from .contact.geometry import wall_overlap
from .contact.tangential import TANGENTIAL_LAWS, has_spring
from .contact.model import (D_I, D_J, D_MAX_OVERLAP, L_SEPARATION, N_DIAG, N_LEDGER, N_PP, N_REC, N_STATE, N_WALL_DISS, N_WALLACC, P_E,
                            R_FN, R_FT, R_OVERLAP, R_SLIDING, S_CONTACTS, S_MAX_OVERLAP, S_SLIDING,
                            S_WALL_CONTACTS, W_DISS, W_FEL, W_FN, W_FT, W_K, W_NC,
                            ContactSpec, build_contact_pass)
from .ledger import E_N, E_P, E_T, TABLE, WALL_DISSIPATION, X_T
from .errors import GrainlabWarning, SceneError, SimulationError
from .threads import available_cores, choose_threads  # noqa: F401 - available_cores is API
from .integrate import K_IMAX, K_ROLL, K_VMAX2, N_KIN, integrators, reduce_chunks, servo_velocities
from .walls import MOTION_MODES

STATUS_OK, STATUS_REBUILD, STATUS_OVERLAP, STATUS_SPEED = 0, 1, 2, 3
# model.coulomb_limit: what the Coulomb limit mu F_cn bounds -> ContactSpec.dashpot_in_cap
#   "total": spring + tangential dashpot (the default; friction never exceeds Coulomb)
#   "spring": the spring alone, the dashpot added outside (the paper's Formula 1 as written)
COULOMB_LIMITS = {"total": True, "spring": False}


class Particles(NamedTuple):
    position: np.ndarray
    velocity: np.ndarray
    velocity_pred: np.ndarray
    spin: np.ndarray
    spin_pred: np.ndarray
    force: np.ndarray
    torque: np.ndarray
    roll_torque: np.ndarray
    roll_strength: np.ndarray
    radius: np.ndarray
    mass: np.ndarray
    inv_mass: np.ndarray
    inertia: np.ndarray
    inv_inertia: np.ndarray
    material: np.ndarray
    pid: np.ndarray
    ref_position: np.ndarray


class Pairs(NamedTuple):
    row_start: np.ndarray
    pair_j: np.ndarray
    hist: np.ndarray
    touch: np.ndarray
    rec: np.ndarray


class WallPairs(NamedTuple):
    wpair_i: np.ndarray
    wpair_w: np.ndarray
    count: np.ndarray
    hist: np.ndarray
    touch: np.ndarray
    rec: np.ndarray


class WallState(NamedTuple):
    center: np.ndarray
    axis1: np.ndarray
    axis2: np.ndarray
    normal: np.ndarray
    half: np.ndarray
    velocity: np.ndarray
    base_velocity: np.ndarray
    material: np.ndarray
    mode: np.ndarray
    target: np.ndarray
    relax: np.ndarray
    max_speed: np.ndarray
    ref_center: np.ndarray
    force: np.ndarray
    force_normal: np.ndarray
    force_tangential: np.ndarray
    stiffness: np.ndarray
    contacts: np.ndarray
    elastic_load: np.ndarray
    servo_bias: np.ndarray
    work: np.ndarray
    impulse: np.ndarray
    dissipation: np.ndarray


class Work(NamedTuple):
    chunk_lo: np.ndarray
    chunk_hi: np.ndarray
    wchunk_lo: np.ndarray
    wchunk_hi: np.ndarray
    span_hi: np.ndarray
    acc_force: np.ndarray
    acc_torque: np.ndarray
    acc_roll: np.ndarray
    acc_wall: np.ndarray
    ledger: np.ndarray
    state: np.ndarray
    diag: np.ndarray
    dissipation: np.ndarray
    kin: np.ndarray
    disp: np.ndarray
    glob: np.ndarray
    out: np.ndarray


@lru_cache(maxsize=None)
def build_stepper(spec: ContactSpec):
    """The compiled step loop for ``spec`` (memoised per process)."""
    contact_pass = build_contact_pass(spec)
    opening_kick_drift, closing_kick = integrators(spec.parallel)
    ROLLING = spec.rolling

    @njit(**KERNEL)
    def advance(n_steps, resume, sample_last, record_last, dt, gravity, skin, limits, table,
                P, C, WP, W, K):
        """Run up to n_steps steps. Returns (status, steps completed).

        STATUS_REBUILD: the Verlet list expired after the drift of step ``steps``; the caller
        rebuilds and calls again with ``resume=True`` to finish that step.
        STATUS_OVERLAP / STATUS_SPEED: the watchdog fired; ``K.out`` holds [status, step,
        particle i, partner j (-1-w for wall w), value].
        """
        n_chunks = K.chunk_lo.shape[0]
        n_wall = W.center.shape[0]
        for s in range(n_steps):
            if not (resume and s == 0):
                servo_velocities(W.mode, W.normal, W.velocity, W.base_velocity, W.force,
                                 W.elastic_load, W.servo_bias, W.stiffness, W.target, W.relax,
                                 W.max_speed, dt)
                opening_kick_drift(P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred,
                                   P.force, P.torque, P.roll_torque, P.inv_mass, P.inv_inertia,
                                   gravity, dt, P.ref_position, K.chunk_lo, K.chunk_hi, K.disp)
                worst = 0.0
                for c in range(n_chunks):
                    d = K.disp[c]
                    if not (d <= worst):
                        worst = d
                worst = math.sqrt(worst)
                wall_worst = 0.0
                for w in range(n_wall):
                    if W.mode[w] != 0:
                        d2 = 0.0
                        for k in range(3):
                            W.center[w, k] += dt * W.velocity[w, k]
                            d = W.center[w, k] - W.ref_center[w, k]
                            d2 += d * d
                        if d2 > wall_worst:
                            wall_worst = d2
                wall_worst = math.sqrt(wall_worst)
                if not (2.0 * worst <= skin and worst + wall_worst <= skin):
                    K.out[1] = s
                    return STATUS_REBUILD, s
            sample = sample_last and s == n_steps - 1
            record = record_last and s == n_steps - 1
            contact_pass(P, C, WP, W, K, table, dt, sample, record)
            if n_chunks > 1:
                reduce_chunks(K.acc_force, K.acc_torque, K.acc_roll, ROLLING, K.chunk_lo,
                              K.span_hi)
            _wall_loads(W, K.acc_wall, dt)
            closing_kick(P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
                         P.roll_strength, P.mass, P.inv_mass, P.inertia, P.inv_inertia, gravity,
                         dt, ROLLING, False, sample, K.chunk_lo, K.chunk_hi, K.kin, K.dissipation)
            vmax2 = 0.0
            imax = -1
            for c in range(n_chunks):
                if ROLLING:
                    K.glob[0] += K.kin[c, K_ROLL]
                if not (K.kin[c, K_VMAX2] <= vmax2):
                    vmax2 = K.kin[c, K_VMAX2]
                    imax = int(K.kin[c, K_IMAX])
            worst_ov = 0.0
            wi = -1
            wj = -1
            for c in range(n_chunks):
                if not (K.diag[c, D_MAX_OVERLAP] <= worst_ov):
                    worst_ov = K.diag[c, D_MAX_OVERLAP]
                    wi = int(K.diag[c, D_I])
                    wj = int(K.diag[c, D_J])
            if not (worst_ov <= limits[0]):
                K.out[0] = STATUS_OVERLAP
                K.out[1] = s
                K.out[2] = wi
                K.out[3] = wj
                K.out[4] = worst_ov
                return STATUS_OVERLAP, s + 1
            if not (vmax2 <= limits[1] * limits[1]):
                K.out[0] = STATUS_SPEED
                K.out[1] = s
                K.out[2] = imax
                K.out[3] = -1
                K.out[4] = math.sqrt(vmax2) if vmax2 == vmax2 else vmax2
                return STATUS_SPEED, s + 1
        return STATUS_OK, n_steps

    return advance


@njit(**KERNEL)
def _wall_loads(W, acc_wall, dt):
    """Sum the chunks' wall loads; boundary work and impulse of [n, n+1] by the trapezoid rule.

    The velocity-Verlet kicks change the particles' momentum by exactly the trapezoid of the
    forces, so the summed wall impulses equal the change of total momentum (minus gravity) to
    round-off.
    """
    n_chunks = acc_wall.shape[0]
    for w in range(W.center.shape[0]):
        k_sum = 0.0
        n_c = 0.0
        for k in range(3):
            fn = 0.0
            ft = 0.0
            for c in range(n_chunks):
                fn += acc_wall[c, w, W_FN + k]
                ft += acc_wall[c, w, W_FT + k]
            W.force_normal[w, k] = fn
            W.force_tangential[w, k] = ft
        f_el = 0.0
        for c in range(n_chunks):
            k_sum += acc_wall[c, w, W_K]
            n_c += acc_wall[c, w, W_NC]
            f_el += acc_wall[c, w, W_FEL]
        W.stiffness[w] = k_sum
        W.contacts[w] = n_c
        W.elastic_load[w] = f_el
        work = 0.0
        for k in range(3):
            f_new = W.force_normal[w, k] + W.force_tangential[w, k]
            work += 0.5 * (W.force[w, k] + f_new) * W.velocity[w, k] * dt
            W.impulse[w, k] += 0.5 * (W.force[w, k] + f_new) * dt
            W.force[w, k] = f_new
        W.work[w] += work
        for k in range(W.dissipation.shape[1]):
            d = 0.0
            for c in range(n_chunks):
                d += acc_wall[c, w, W_DISS + k]
            W.dissipation[w, k] += d


def _positive(field, value, default, allow_inf=False):
    """A positive number from a scene or API value (``default`` when None; infinity, which
    switches a limit off, only where ``allow_inf``)."""
    if value is None:
        return default
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and value > 0
          and (math.isfinite(value) or (allow_inf and value == math.inf)))
    if not ok:
        raise SceneError(f"{field} = {value!r}: must be a positive number" + (" (or inf)" if allow_inf else ""))
    return float(value)


def _in_plane(wall):
    n = wall.axes()[0]
    v = np.asarray(wall.velocity, dtype=np.float64)
    return v - np.dot(v, n) * n


def _c(a, dtype=np.float64):
    return np.ascontiguousarray(a, dtype=dtype)


class Simulation:
    """The state of one DEM run: particles, walls, contacts and the energy ledger.

    Build one from a ``Scene`` (``Scene.build()``) or directly:

    position (N, 3) [m], radius (N,) [m], particle_material (N,) names or indices into
    ``materials``; ``materials`` lists every material (particles' and walls'), ``walls`` a list
    of ``Wall``, ``interactions`` a list of ``Interaction``. ``tangential`` is "mindlin",
    "coulomb" (regularised), "coulomb_paper" (the paper's) or "none" (``contact.tangential``). Time step: ``dt`` [s] or ``courant`` C (dt = C min T_R).
    """

    def __init__(self, *, position, radius, particle_material, materials, walls=(),
                 interactions=(), velocity=None, spin=None, tangential="mindlin", ledger=True,
                 particle_energy=True, courant=0.2, dt=None, gravity=(0.0, 0.0, -9.81),
                 skin=None, threads=1, max_overlap_ratio=0.25, max_speed=None,
                 max_energy_growth=None, potential_reference=(0.0, 0.0, 0.0), domain=None,
                 coulomb_limit="total", min_steps_per_contact=None, max_courant=None,
                 energy_warning=None, max_initial_overlap=None, check_state=True,
                 time_step_rule="rayleigh"):
        from .contact.params import build_table
        from .integrate import check_courant, check_time_step_rule, reference_times

        position = np.asarray(position, dtype=np.float64)
        n = position.shape[0] if position.ndim == 2 else -1
        if position.ndim != 2 or position.shape[1] != 3 or n < 1:
            raise SceneError(f"particles.position: expected an (N, 3) array, got shape {position.shape}")
        bad = np.flatnonzero(~np.all(np.isfinite(position), axis=1))
        if bad.size:
            raise SceneError(f"particles.position of particle {bad[0]} is not finite: {position[bad[0]]}")
        radius = np.broadcast_to(np.asarray(radius, dtype=np.float64), (n,)).copy()
        bad = np.flatnonzero(~(np.isfinite(radius) & (radius > 0)))
        if bad.size:
            raise SceneError(f"particles.radius of particle {bad[0]} = {radius[bad[0]]!r}: must be positive [m]")
        from . import checks

        if check_state:       # False for a state the solver itself produced (a checkpoint)
            checks.check_particles(position, radius, _positive("particles.max_initial_overlap",
                                                               max_initial_overlap, checks.MAX_INITIAL_OVERLAP))
        self.materials = list(materials)
        names = [m.name for m in self.materials]
        if len(set(names)) != len(names):
            raise SceneError(f"materials: duplicate names in {names}")
        index = {m.name: k for k, m in enumerate(self.materials)}
        pm = np.broadcast_to(np.asarray(particle_material), (n,))
        if pm.dtype.kind in "US":
            try:
                mat = np.array([index[str(s)] for s in pm], dtype=np.int64)
            except KeyError as exc:
                raise SceneError(f"particles.material: unknown material {exc.args[0]!r}; known: {names}") from None
        else:
            mat = pm.astype(np.int64)
            if mat.min() < 0 or mat.max() >= len(self.materials):
                raise SceneError("particles.material: index out of range")
        for k in np.unique(mat):
            self.materials[k].validate("materials", for_particles=True)
        self.walls = list(walls)
        wall_names = [w.name for w in self.walls]
        if len(set(wall_names)) != len(wall_names):
            raise SceneError(f"walls: duplicate names in {wall_names}")
        for w in self.walls:
            w.validate()
        checks.check_walls(self.walls, float(radius.max()))
        for w in self.walls:
            if w.material not in index:
                raise SceneError(f"walls.{w.name}.material = {w.material!r}: unknown material; known: {names}")
            self.materials[index[w.material]].validate("materials", for_particles=False)
        self.interactions = list(interactions)
        for k, it in enumerate(self.interactions):
            it.validate(f"interactions[{k}]")
            for name in it.pair:
                if name != "*" and name not in index:
                    raise SceneError(f"interactions[{k}].pair names unknown material {name!r}; known: {names}")
        self.table = build_table(self.materials, self.interactions)
        if tangential not in TANGENTIAL_LAWS:
            raise SceneError(f"model.tangential = {tangential!r}: expected one of "
                             + ", ".join(repr(k) for k in TANGENTIAL_LAWS))
        if coulomb_limit not in COULOMB_LIMITS:
            raise SceneError(f"model.coulomb_limit = {coulomb_limit!r}: expected one of {list(COULOMB_LIMITS)}")

        density = np.array([self.materials[k].density for k in mat])
        mass = density * 4.0 / 3.0 * np.pi * radius ** 3
        inertia = 0.4 * mass * radius ** 2

        # which laws the scene needs
        pm_set = sorted(set(mat.tolist()))
        wm_set = sorted({index[w.material] for w in self.walls})
        from .contact.model import P_DN, P_DT, P_MU, P_MUR
        pp = self.table[np.ix_(pm_set, pm_set)]
        pw = self.table[np.ix_(pm_set, wm_set)] if wm_set else np.zeros((1, 1, self.table.shape[2]))
        wall_tangential = tangential if np.any(pw[..., P_MU] > 0) else "none"
        if TANGENTIAL_LAWS[tangential].viscous:
            # the Coulomb-only force min(mu F_n, Ct |v_t|) needs a dashpot to regularise it: a
            # pair without tangential damping borrows its normal damping factor (Dt = Dn)
            for a in range(self.table.shape[0]):
                for b in range(self.table.shape[1]):
                    row = self.table[a, b]
                    if row[P_MU] > 0 and row[P_DT] <= 0:
                        if row[P_DN] <= 0:
                            raise SceneError(
                                f"model.tangential = {tangential!r}: the pair ({self.materials[a].name}, "
                                f"{self.materials[b].name}) has friction but neither tangential_damping nor "
                                "normal damping (restitution < 1) to regularise the Coulomb force")
                        row[P_DT] = row[P_DN]
            pp = self.table[np.ix_(pm_set, pm_set)]
            pw = self.table[np.ix_(pm_set, wm_set)] if wm_set else np.zeros((1, 1, self.table.shape[2]))
        pp_t = tangential if np.any(pp[..., P_MU] > 0) else "none"
        damping = bool(np.any(pp[..., [P_DN, P_DT]] > 0) or np.any(pw[..., [P_DN, P_DT]] > 0))
        t_damping = bool(np.any((pp[..., P_MU] > 0) & (pp[..., P_DT] > 0))
                         or np.any((pw[..., P_MU] > 0) & (pw[..., P_DT] > 0)))
        rolling = bool(np.any(pp[..., P_MUR] > 0) or np.any(pw[..., P_MUR] > 0))
        choice = choose_threads(threads, n)
        threads = choice.threads
        self.threads_requested = choice.requested
        self.threads_reason = choice.reason
        self._capped_threads = choice.requested != "auto" and int(choice.requested) > threads
        numba.set_num_threads(threads)
        self.threads = threads
        self.spec = ContactSpec(tangential=pp_t, wall_tangential=wall_tangential, damping=damping,
                                tangential_damping=t_damping,
                                dashpot_in_cap=COULOMB_LIMITS[coulomb_limit],
                                rolling=rolling, ledger=bool(ledger),
                                particle_energy=bool(ledger and particle_energy),
                                parallel=threads > 1)
        self.requested_tangential = tangential

        # time step
        self.rayleigh_time, self.paper_time = reference_times(radius, [self.materials[k] for k in mat])
        self.time_step_rule = check_time_step_rule(time_step_rule)
        self.min_steps_per_contact = _positive("simulation.min_steps_per_contact", min_steps_per_contact,
                                               wd.MIN_STEPS_PER_CONTACT)
        # the auto rule's cap is a Rayleigh Courant number whatever the scene's rule
        self.max_courant = _positive("simulation.max_courant", max_courant, wd.AUTO_MAX_COURANT)
        check_courant(self.max_courant, key="simulation.max_courant")
        self.auto_courant = dt is None and courant == "auto"
        self.warnings = []
        self._warned = {}
        if self._capped_threads:
            self.warn("threads", self.threads_reason)
        if self.auto_courant:
            self.dt = self.max_courant * self.rayleigh_time      # set from the speeds below
            self.courant = self.max_courant
        elif dt is None:
            self.courant = self.rayleigh_courant(courant)
            self.dt = self.courant * self.rayleigh_time
        else:
            if not (math.isfinite(dt) and dt > 0):
                raise SceneError(f"simulation.dt = {dt!r}: must be a positive number [s]")
            self.dt = float(dt)
            self.courant = self.dt / self.rayleigh_time
            if self.courant > 1.0:
                raise SceneError(f"simulation.dt = {dt:.3e} s exceeds the stability limit: it is "
                                 f"{self.courant:.2f} Rayleigh times (at most 1)")
        self.gravity = _c(gravity)
        if self.gravity.shape != (3,) or not np.all(np.isfinite(self.gravity)):
            raise SceneError(f"simulation.gravity = {gravity!r}: expected three finite numbers [m/s^2]")
        self.skin = float(skin) if skin is not None else 0.2 * float(radius.min())
        if not (self.skin > 0):
            raise SceneError(f"simulation.skin = {skin!r}: must be > 0 [m]")
        if not (isinstance(max_overlap_ratio, (int, float)) and 0.0 < max_overlap_ratio <= 1.0):
            raise SceneError(f"watchdog.max_overlap_ratio = {max_overlap_ratio!r}: must lie in (0, 1] "
                             "(an overlap of the whole radius puts a centre on a wall's plane)")
        self.max_speed = np.inf if max_speed is None else _positive("watchdog.max_speed", max_speed, None)
        self.limits = _c([max_overlap_ratio, self.max_speed])
        self.max_energy_growth = _positive("watchdog.max_energy_growth", max_energy_growth, wd.ENERGY_STOP,
                                           allow_inf=True)
        self.energy_warning = _positive("watchdog.energy_warning", energy_warning, wd.ENERGY_WARNING)
        self.potential_reference = _c(potential_reference)
        self.domain = None if domain is None else (_c(domain[0]), _c(domain[1]))

        # particles
        vel = np.zeros((n, 3)) if velocity is None else _c(np.broadcast_to(velocity, (n, 3)))
        spn = np.zeros((n, 3)) if spin is None else _c(np.broadcast_to(spin, (n, 3)))
        for label, arr in (("velocity", vel), ("spin", spn)):
            bad = np.flatnonzero(~np.all(np.isfinite(arr), axis=1))
            if bad.size:
                raise SceneError(f"particles.{label} of particle {bad[0]} is not finite")
        n_chunks = threads
        acc_force = np.zeros((n_chunks, n, 3))
        acc_torque = np.zeros((n_chunks, n, 3))
        acc_roll = np.zeros((n_chunks, n))
        self.P = Particles(position=_c(position.copy()), velocity=vel.copy(), velocity_pred=vel.copy(),
                           spin=spn.copy(), spin_pred=spn.copy(), force=acc_force[0],
                           torque=acc_torque[0], roll_torque=np.zeros((n, 3)),
                           roll_strength=acc_roll[0], radius=_c(radius), mass=_c(mass),
                           inv_mass=_c(1.0 / mass), inertia=_c(inertia), inv_inertia=_c(1.0 / inertia),
                           material=_c(mat, np.int64), pid=np.arange(n, dtype=np.int64),
                           ref_position=_c(position.copy()))
        nw = len(self.walls)
        axes = [w.axes() for w in self.walls]
        self.W = WallState(
            center=_c([w.center for w in self.walls]).reshape(nw, 3),
            axis1=_c([a[1] for a in axes]).reshape(nw, 3),
            axis2=_c([a[2] for a in axes]).reshape(nw, 3),
            normal=_c([a[0] for a in axes]).reshape(nw, 3),
            half=_c([w.half_extents for w in self.walls]).reshape(nw, 2),
            velocity=_c([w.velocity if w.motion == "velocity" else (0, 0, 0) for w in self.walls]).reshape(nw, 3),
            base_velocity=_c([_in_plane(w) if w.motion == "servo" else (0, 0, 0) for w in self.walls]).reshape(nw, 3),
            material=_c([index[w.material] for w in self.walls], np.int64).reshape(nw),
            mode=_c([MOTION_MODES[w.motion] for w in self.walls], np.int64).reshape(nw),
            target=_c([w.target() for w in self.walls]).reshape(nw),
            relax=_c([w.servo_relax for w in self.walls]).reshape(nw),
            max_speed=_c([w.servo_max_speed for w in self.walls]).reshape(nw),
            ref_center=_c([w.center for w in self.walls]).reshape(nw, 3),
            force=np.zeros((nw, 3)), force_normal=np.zeros((nw, 3)),
            force_tangential=np.zeros((nw, 3)), stiffness=np.zeros(nw), contacts=np.zeros(nw),
            elastic_load=np.zeros(nw), servo_bias=np.zeros(nw), work=np.zeros(nw),
            impulse=np.zeros((nw, 3)), dissipation=np.zeros((nw, N_WALL_DISS)))
        self.wall_index = {w.name: k for k, w in enumerate(self.walls)}
        wd.check_inside(self, during_run=False)
        hw = self.spec.history_width
        self.C = Pairs(row_start=np.zeros(n + 1, np.int64), pair_j=np.zeros(0, np.int32),
                       hist=np.zeros((0, hw)), touch=np.zeros(0, np.uint8), rec=np.zeros((0, N_REC)))
        self.WP = WallPairs(wpair_i=np.zeros(0, np.int32), wpair_w=np.zeros(0, np.int32),
                            count=np.zeros(1, np.int64), hist=np.zeros((0, hw)),
                            touch=np.zeros(0, np.uint8), rec=np.zeros((0, N_REC)))
        self.K = Work(chunk_lo=np.zeros(n_chunks, np.int64), chunk_hi=np.zeros(n_chunks, np.int64),
                      wchunk_lo=np.zeros(n_chunks, np.int64), wchunk_hi=np.zeros(n_chunks, np.int64),
                      span_hi=np.zeros(n_chunks, np.int64),
                      acc_force=acc_force, acc_torque=acc_torque, acc_roll=acc_roll,
                      acc_wall=np.zeros((n_chunks, nw, N_WALLACC)),
                      ledger=np.zeros((n_chunks, N_LEDGER)), state=np.zeros((n_chunks, N_STATE)),
                      diag=np.zeros((n_chunks, N_DIAG)),
                      dissipation=np.zeros((n_chunks, n, N_PP)),
                      kin=np.zeros((n_chunks, N_KIN)), disp=np.zeros(n_chunks), glob=np.zeros(4),
                      out=np.zeros(5))
        self.step = 0
        self._time_base = 0.0
        self._step_base = 0
        self.rebuilds = 0
        self.compile_seconds = 0.0
        self.wall_seconds = 0.0
        self._record_valid = False
        t0 = _time.perf_counter()
        self._advance = build_stepper(self.spec)
        self._contact_pass = build_contact_pass(self.spec)
        self._rebuild()
        self._initial_forces()
        self._check_initial_overlaps()
        # compile the step loop now (a zero-step call), so its cost is counted here
        self._advance(0, False, True, False, self.dt, self.gravity, self.skin, self.limits,
                      self.table, self.P, self.C, self.WP, self.W, self.K)
        self.compile_seconds = _time.perf_counter() - t0
        from ._config import SLOW_LAYERS, threading_layer

        self.threading_layer = threading_layer() if threads > 1 else "none (1 thread)"
        from .threads import MIN_PARTICLES_PER_THREAD

        pays = MIN_PARTICLES_PER_THREAD.get(self.threading_layer, 0) * threads
        if self.threading_layer in SLOW_LAYERS and n < pays:
            self.warn("threading_layer", f"Numba runs the {threads} threads on its '{self.threading_layer}' "
                      f"threading layer, where each parallel region costs 0.1-0.8 ms: below about {pays} "
                      f"spheres {threads} threads are slower than 1 (this scene has {n}); set "
                      "simulation.threads = \"auto\" (or 1), or NUMBA_THREADING_LAYER=omp (OpenMP, about "
                      "2 us a region)")
        self.contact_time_coefficient = wd.contact_time_coefficient(self)
        self.max_approach_speed = 0.0
        self.run_max_approach_speed = 0.0
        self._recent_impacts = []
        self.steps_per_contact = math.inf
        self._suspect_ids = []
        wd.check_time_step(self, initial=True)
        self._update_limits()
        wd.check_initial_speed(self)
        self.initial = self.energies()

    # ------------------------------------------------------------------ set-up
    def _check_initial_overlaps(self):
        """A generator that leaves overlaps past the watchdog limit is a scene error."""
        d = self.K.diag
        c = int(np.argmax(d[:, 0]))
        worst = float(d[c, 0])
        if worst > self.limits[0]:
            i, j = int(d[c, 1]), int(d[c, 2])
            who = (f"particles {int(self.P.pid[i])} and {int(self.P.pid[j])}" if j >= 0 else
                   f"particle {int(self.P.pid[i])} and wall '{self.walls[-1 - j].name}'")
            raise SceneError(f"initial state: {who} overlap by {worst:.3g} of the smaller radius "
                             f"(watchdog limit {self.limits[0]:.3g}); the placement must leave the "
                             "spheres apart (or raise watchdog.max_overlap_ratio)")

    def _rebuild(self):
        P, K = self.P, self.K
        n = P.position.shape[0]
        if K.dissipation.shape[0] > 1:
            K.dissipation[0] += K.dissipation[1:].sum(axis=0)
            K.dissipation[1:] = 0.0
        cell = 2.0 * float(P.radius.max()) + self.skin
        lo, size, dims = nb.grid_for(P.position, cell, max(8 * n, 64))
        order, cell_start = nb.cell_order(P.position, lo, size, dims)
        for arr in (P.position, P.velocity, P.velocity_pred, P.spin, P.spin_pred, P.force, P.torque,
                    P.roll_torque, P.roll_strength, P.radius, P.mass, P.inv_mass, P.inertia,
                    P.inv_inertia, P.material, P.pid):
            arr[...] = arr[order]
        K.dissipation[0] = K.dissipation[0][order]
        row_count = np.empty(n, np.int64)
        nb.count_pairs(P.position, P.radius, self.skin, lo, size, dims, cell_start, row_count)
        row_start = np.zeros(n + 1, np.int64)
        np.cumsum(row_count, out=row_start[1:])
        m = int(row_start[-1])
        hw = self.spec.history_width
        cap = max(m, 1)
        pair_j = np.empty(cap, np.int32)
        nb.fill_pairs(P.position, P.radius, self.skin, lo, size, dims, cell_start, row_start, pair_j)
        hist = np.zeros((cap, hw))
        touch = np.zeros(cap, np.uint8)
        swap = self.spec.history_swap_sign
        if hw:
            nb.transfer_pair_history(order, self.C.row_start, self.C.pair_j, self.C.hist,
                                     self.C.touch, row_start, pair_j, hist, touch, swap)
        self.C = Pairs(row_start=row_start, pair_j=pair_j, hist=hist, touch=touch,
                       rec=np.zeros((cap, N_REC)))
        W = self.W
        args = (P.position, P.radius, self.skin, W.center, W.axis1, W.axis2, W.normal, W.half)
        mw = nb.build_wall_pairs(*args, np.zeros(0, np.int32), np.zeros(0, np.int32), True)
        wcap = max(mw, 1)
        wi = np.zeros(wcap, np.int32)
        ww = np.zeros(wcap, np.int32)
        nb.build_wall_pairs(*args, wi, ww, False)
        whist = np.zeros((wcap, hw))
        wtouch = np.zeros(wcap, np.uint8)
        # always: a wall contact's touch flag decides whether a sphere past the plane is still
        # in contact (driven through it) or was never in front of it (see contact.model)
        nb.transfer_wall_history(order, self.WP.wpair_i, self.WP.wpair_w, self.WP.hist,
                                 self.WP.touch, int(self.WP.count[0]), wi, ww, whist, wtouch, mw)
        self.WP = WallPairs(wpair_i=wi, wpair_w=ww, count=np.array([mw], np.int64), hist=whist,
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
        self.rebuilds += 1
        self._record_valid = False

    def refresh(self) -> None:
        """Recompute forces, energies and the contact record of the current state without a step
        (dt = 0: no ledger increment): after a watchdog stop, so the last sample and frame
        written describe the state the run stopped in."""
        self._initial_forces()

    def _initial_forces(self):
        P, C, WP, W, K = self.P, self.C, self.WP, self.W, self.K
        self._contact_pass(P, C, WP, W, K, self.table, 0.0, True, True)
        if K.chunk_lo.shape[0] > 1:
            reduce_chunks(K.acc_force, K.acc_torque, K.acc_roll, self.spec.rolling, K.chunk_lo,
                          K.span_hi)
        _wall_loads(W, K.acc_wall, 0.0)
        closing_kick = integrators(self.spec.parallel)[1]
        closing_kick(P.position, P.velocity, P.spin, P.force, P.torque, P.roll_torque,
                     P.roll_strength, P.mass, P.inv_mass, P.inertia, P.inv_inertia, self.gravity,
                     self.dt, self.spec.rolling, True, True, K.chunk_lo, K.chunk_hi, K.kin,
                     K.dissipation)
        self._record_valid = True

    # ------------------------------------------------------------------ stepping
    @property
    def time(self) -> float:
        """Simulated time [s] (counted in steps since the last change of dt, so it never drifts)."""
        return self._time_base + (self.step - self._step_base) * self.dt

    def set_time_step(self, courant=None, dt=None, auto=False, rule=None) -> None:
        """Change the time step between phases (dt = C x the rule's time, or dt itself);
        ``courant="auto"`` hands it to the time-step rule (``watchdog``), any other value takes
        it back. ``rule`` ("rayleigh" | "paper") changes how this and later Courant numbers are
        read (``integrate``).

        Safe at any step boundary: velocity Verlet carries only v(n) and F(n) from one step
        to the next, and the ledger's trapezoid of [n, n+1] uses the dt of that step.
        """
        if rule is not None:
            from .integrate import check_time_step_rule

            self.time_step_rule = check_time_step_rule(rule)
        self._time_base = self.time
        self._step_base = self.step
        if not auto:
            self.auto_courant = dt is None and courant == "auto"
        if self.auto_courant and not auto:
            self.dt = wd.auto_dt(self, wd.speed_bound(self))
            self.courant = self.dt / self.rayleigh_time
        elif dt is None:
            self.courant = self.rayleigh_courant(courant)
            self.dt = self.courant * self.rayleigh_time
        else:
            self.dt = float(dt)
            self.courant = self.dt / self.rayleigh_time
            if not (0 < self.courant <= 1.0):
                raise SceneError(f"dt = {dt!r} s: must be positive and at most the Rayleigh time "
                                 f"{self.rayleigh_time:.3e} s")
        self._update_limits()

    # ------------------------------------------------------------------ time-step rules
    def rule_scale(self, rule=None) -> float:
        """The reference time of a time-step rule (default: the scene's) in Rayleigh times: 1 for
        "rayleigh", min sqrt(m/Kn) / min T_R for "paper" (0.093 for steel spheres; ``integrate``)."""
        from .integrate import check_time_step_rule

        rule = self.time_step_rule if rule is None else check_time_step_rule(rule)
        return 1.0 if rule == "rayleigh" else self.paper_time / self.rayleigh_time

    @property
    def courant_scale(self) -> float:
        """``rule_scale()`` of the scene's rule."""
        return self.rule_scale()

    @property
    def courant_paper(self) -> float:
        """The time step as the paper's Courant number, dt / min sqrt(m/Kn) (Formula 4)."""
        return self.dt / self.paper_time

    @property
    def courant_in_rule(self) -> float:
        """The time step as a Courant number of the scene's own rule."""
        return self.user_courant(self.courant)

    def courant_of(self, dt: float) -> float:
        """A time step [s] as a Courant number of the scene's rule."""
        return dt / (self.rayleigh_time * self.courant_scale)

    def user_courant(self, rayleigh_courant: float) -> float:
        """A Rayleigh Courant number expressed in the scene's rule (for messages and outputs
        that tell the user what to set)."""
        return rayleigh_courant / self.courant_scale

    def rayleigh_courant(self, courant, key="simulation.courant", rule=None) -> float:
        """A Courant number given in a rule (default: the scene's), checked (positive, time step
        at most one Rayleigh time) and converted to the Rayleigh C the solver uses."""
        from .integrate import check_courant

        rule = self.time_step_rule if rule is None else rule
        scale = self.rule_scale(rule)
        check_courant(courant, scale, rule, key)
        return float(courant) * scale

    def time_step_text(self) -> str:
        """'dt = 1.06e-07 s (C = 0.1 Rayleigh, 1.07 paper)' with the scene's rule first."""
        if self.time_step_rule == "paper":
            return f"dt = {self.dt:.3e} s (C = {self.courant_paper:.3g} paper Formula 4, {self.courant:.3g} Rayleigh)"
        return f"dt = {self.dt:.3e} s (C = {self.courant:.3g} Rayleigh, {self.courant_paper:.3g} paper Formula 4)"

    def _update_limits(self):
        """The speed watchdog: the user's limit, and never more than ``watchdog.STEP_TRAVEL``
        smallest radii per step (a faster sphere could cross a wall or a neighbour unseen)."""
        self.limits[1] = min(self.max_speed, wd.step_speed_limit(self))

    def warn(self, key: str, message: str, worse_than: float | None = None) -> None:
        """Record and emit a ``GrainlabWarning`` once per ``key`` (again when ``worse_than``
        drops below half of the value it was last given)."""
        last = self._warned.get(key)
        if last is not None and (worse_than is None or worse_than > 0.5 * last):
            return
        self._warned[key] = worse_than if worse_than is not None else 0.0
        self.warnings.append(message)
        warnings.warn(message, GrainlabWarning, stacklevel=3)

    def set_friction(self, material_a: str, material_b: str, friction: float) -> None:
        """Change the sliding friction of a material pair from the next step on.

        The compiled model is fixed at construction (a pair built frictionless has no
        tangential law), so a scene that changes friction must be built with its largest value.
        """
        from .contact.model import P_MU

        idx = {m.name: k for k, m in enumerate(self.materials)}
        a, b = idx[material_a], idx[material_b]
        if friction > 0 and self.table[a, b, P_MU] == 0 and self._pair_law_absent(a, b):
            raise SceneError(f"friction of ({material_a}, {material_b}) cannot be switched on: "
                             "the scene was built without a tangential law for it")
        self.table[a, b, P_MU] = friction
        self.table[b, a, P_MU] = friction

    def _pair_law_absent(self, a, b):
        """Some use of the material pair (a, b) has no compiled tangential law: between spheres
        if both are sphere materials, sphere-wall if one is a sphere and the other a wall material
        (one material may be both)."""
        spheres = {int(k) for k in np.unique(self.P.material)}
        walls = {int(k) for k in self.W.material}
        between_spheres = a in spheres and b in spheres
        sphere_wall = (a in spheres and b in walls) or (b in spheres and a in walls)
        return ((between_spheres and self.spec.tangential == "none")
                or (sphere_wall and self.spec.wall_tangential == "none"))

    def move_wall(self, name: str, center) -> None:
        """Place a wall's centre (a set-up move between phases: no work is booked)."""
        w = self._wall(name)
        self.W.center[w] = _c(center)
        self._rebuild()

    def advance(self, n_steps: int, record: bool = False) -> None:
        """Advance ``n_steps`` steps; the last one is a sample step (energies are current).

        ``record=True`` also stores every contact's forces at the last step (``contacts()``).
        Raises ``SimulationError`` (naming step and particles) if the watchdog fires.
        """
        if n_steps <= 0:
            return
        remaining = int(n_steps)
        resume = False
        self._record_valid = False
        t0 = _time.perf_counter()
        while remaining > 0:
            status, done = self._advance(remaining, resume, True, record, self.dt, self.gravity,
                                         self.skin, self.limits, self.table, self.P, self.C,
                                         self.WP, self.W, self.K)
            if status == STATUS_REBUILD:
                self.step += done
                remaining -= done
                self._rebuild()
                resume = True
                continue
            self.step += done
            remaining -= done
            if status != STATUS_OK:
                self.wall_seconds += _time.perf_counter() - t0
                self._raise_watchdog(status)
            resume = False
        self.wall_seconds += _time.perf_counter() - t0
        self._record_valid = record
        wd.check_energy(self)
        wd.check_inside(self)
        wd.check_time_step(self)

    def _raise_watchdog(self, status):
        out = self.K.out
        step = self.step
        i = int(out[2])
        j = int(out[3])
        value = float(out[4])
        pid_i = int(self.P.pid[i]) if i >= 0 else -1
        if status == STATUS_OVERLAP:
            if j >= 0:
                partner = f"particle {int(self.P.pid[j])}"
                ids = [pid_i, int(self.P.pid[j])]
            else:
                partner = f"wall '{self.walls[-1 - j].name}'"
                ids = [pid_i]
            raise SimulationError(
                f"overlap runaway at step {step} (t = {self.time:.6g} s): particle {pid_i} and "
                f"{partner} overlap by {value:.3g} of the smaller radius (limit "
                f"{self.limits[0]:.3g});{wd.diagnose_overlap(self, i, j, value)}",
                step=step, particles=ids)
        if value <= self.max_speed:
            raise SimulationError(
                f"velocity runaway at step {step} (t = {self.time:.6g} s): particle {pid_i} moves at "
                f"{value:.3g} m/s, {value * self.dt / float(self.P.radius.min()):.3g} of the smallest "
                f"radius per step (at most {wd.STEP_TRAVEL:g}): in one step it could cross a wall or a "
                f"neighbour unseen, and a contact at this speed lasts "
                f"{wd.contact_time(self, value) / self.dt:.1f} steps; set simulation.courant <= "
                f"{self.courant_of(wd.STEP_TRAVEL * float(self.P.radius.min()) / value):.3g} "
                "or \"auto\"", step=step, particles=[pid_i])
        raise SimulationError(
            f"velocity runaway at step {step} (t = {self.time:.6g} s): particle {pid_i} moves at "
            f"{value:.3g} m/s (limit watchdog.max_speed = {self.max_speed:.3g} m/s)", step=step,
            particles=[pid_i])

    # ------------------------------------------------------------------ ledger
    def energies(self) -> dict:
        """Every ledger term at the current (sample) step [J], and the closure residual.

        State terms are recomputed from the state (kinetic from velocities, normal elastic
        from overlaps); dissipation and boundary work are cumulative since t = 0.
        """
        K = self.K
        pot_ref = -float(np.dot(self.P.mass.sum() * self.gravity, self.potential_reference))
        # each term from where the term table says the solver keeps it
        sources = {"kin": K.kin.sum(axis=0), "state": K.state.sum(axis=0),
                   "ledger": K.ledger.sum(axis=0), "glob": K.glob}
        e = {}
        for term in TABLE:
            array, col = term.source
            e[term.name] = float(self.W.work.sum()) if array == "wall_work" else float(sources[array][col])
        e[E_P] -= pot_ref
        st = sources["state"]
        # the sphere-wall part of each contact term (the rest is sphere-sphere)
        wall_part = self.W.dissipation.sum(axis=0)
        for k, t in enumerate(WALL_DISSIPATION):
            e[f"wall_{t}"] = float(wall_part[k])
        e["max_approach_speed"] = self.max_approach_speed
        e["steps_per_contact"] = self.steps_per_contact
        e["contacts"] = int(st[S_CONTACTS])
        e["wall_contacts"] = int(st[S_WALL_CONTACTS])
        e["sliding_contacts"] = int(st[S_SLIDING])
        e["max_overlap_ratio"] = float(st[S_MAX_OVERLAP])
        return e

    def closure(self, e=None, e0=None) -> tuple:
        """Residual R = W_b - dE_state - D [J] and |R| relative to max(|W_b|, D, E_state(0))."""
        from .ledger import closure
        return closure(self.energies() if e is None else e, self.initial if e0 is None else e0)

    # ------------------------------------------------------------------ views
    def state_by_id(self) -> dict:
        """Particle arrays in original id order (positions, v(n), spins, radii, materials)."""
        order = np.argsort(self.P.pid)
        P = self.P
        diss = self.K.dissipation.sum(axis=0)[order]
        return {"position": P.position[order], "velocity": P.velocity[order],
                "spin": P.spin[order], "radius": P.radius[order], "mass": P.mass[order],
                "material": P.material[order], "force": P.force[order],
                "dissipation": diss}

    def contacts(self) -> dict:
        """Active contacts at the last recorded step (``advance(..., record=True)``).

        Returns arrays: i, j (original ids; a wall w is ``n_particle + w``), overlap [m],
        normal (unit, j to i), force_normal (3) [N], force_tangential (3) [N] (force on i),
        contact point [m], sliding flag.
        """
        if not self._record_valid:
            raise RuntimeError("contacts() needs the last advance() to have record=True")
        P, C, WP, W = self.P, self.C, self.WP, self.W
        n = P.position.shape[0]
        m = int(C.row_start[-1])
        rows = np.repeat(np.arange(n), np.diff(C.row_start))
        sel = np.flatnonzero(C.rec[:m, R_OVERLAP] > 0)
        i = rows[sel]
        j = C.pair_j[sel].astype(np.int64)
        d = P.position[i] - P.position[j]
        normal = d / np.linalg.norm(d, axis=1)[:, None]
        ov = C.rec[sel, R_OVERLAP]
        point = P.position[j] + (P.radius[j] - 0.5 * ov)[:, None] * normal
        fn = C.rec[sel, R_FN][:, None] * normal
        ft = C.rec[sel, R_FT:R_FT + 3]
        slide = C.rec[sel, R_SLIDING] > 0
        mw = int(WP.count[0])
        wsel = np.flatnonzero(WP.rec[:mw, R_OVERLAP] > 0)
        wi = WP.wpair_i[wsel].astype(np.int64)
        ww = WP.wpair_w[wsel].astype(np.int64)
        wov = WP.rec[wsel, R_OVERLAP]
        # the wall-contact normal: from the nearest point of the rectangle to the centre
        wn = np.empty((wsel.size, 3))
        wpoint = np.empty((wsel.size, 3))
        for k in range(wsel.size):
            a, w = wi[k], ww[k]
            _ov, ux, uy, uz, _h = wall_overlap(P.position[a, 0], P.position[a, 1], P.position[a, 2],
                                               W.center[w], W.axis1[w], W.axis2[w], W.normal[w],
                                               W.half[w, 0], W.half[w, 1], P.radius[a])
            wn[k] = (ux, uy, uz)
            wpoint[k] = P.position[a] - (P.radius[a] - 0.5 * wov[k]) * wn[k]
        wfn = WP.rec[wsel, R_FN][:, None] * wn
        r_eff = P.radius[i] * P.radius[j] / (P.radius[i] + P.radius[j])
        en = 8.0 / 15.0 * self.table[P.material[i], P.material[j], P_E] * np.sqrt(r_eff * ov) * ov ** 2
        wen = (8.0 / 15.0 * self.table[P.material[wi], W.material[ww], P_E]
               * np.sqrt(P.radius[wi] * wov) * wov ** 2)
        col = self.spec.layout().get("tangential_spring_energy", (None,))[0]
        et = C.hist[sel, col] if (col is not None and has_spring(self.spec.tangential)) else np.zeros(sel.size)
        wet = (WP.hist[wsel, col] if (col is not None and has_spring(self.spec.wall_tangential))
               else np.zeros(wsel.size))
        return {
            E_N: np.concatenate([en, wen]),
            E_T: np.concatenate([et, wet]),
            "i": np.concatenate([P.pid[i], P.pid[wi]]),
            "j": np.concatenate([P.pid[j], n + ww]),
            "overlap": np.concatenate([ov, wov]),
            "normal": np.concatenate([normal, wn]),
            "force_normal": np.concatenate([fn, wfn]),
            "force_tangential": np.concatenate([ft, WP.rec[wsel, R_FT:R_FT + 3]]),
            "contact_point": np.concatenate([point, wpoint]),
            "sliding": np.concatenate([slide, WP.rec[wsel, R_SLIDING] > 0]),
        }

    # ------------------------------------------------------------------ walls
    def set_wall_velocity(self, name: str, velocity) -> None:
        """Make a wall move at a prescribed velocity [m/s] from the next step on."""
        w = self._wall(name)
        self.W.mode[w] = MOTION_MODES["velocity"]
        self.W.velocity[w] = _c(velocity)

    def fix_wall(self, name: str) -> None:
        w = self._wall(name)
        self.W.mode[w] = MOTION_MODES["fixed"]
        self.W.velocity[w] = 0.0

    def set_wall_servo(self, name: str, target_force: float, relax=None, max_speed=None,
                       in_plane_velocity=None) -> None:
        """Servo a wall along its normal to hold ``target_force`` [N] (compressive load).

        ``in_plane_velocity`` [m/s] is a prescribed velocity added to the servo motion (its
        component along the normal is removed).
        """
        w = self._wall(name)
        self.W.mode[w] = MOTION_MODES["servo"]
        v = np.zeros(3) if in_plane_velocity is None else _c(in_plane_velocity)
        self.W.base_velocity[w] = v - np.dot(v, self.W.normal[w]) * self.W.normal[w]
        self.W.target[w] = float(target_force)
        if relax is not None:
            self.W.relax[w] = float(relax)
        if max_speed is not None:
            self.W.max_speed[w] = float(max_speed)

    def _wall(self, name):
        try:
            return self.wall_index[name]
        except KeyError:
            raise SceneError(f"no wall named {name!r}; walls: {list(self.wall_index)}") from None


# ---------------------------------------------------------------------- checkpoints
def checkpoint(sim) -> dict:
    """The full state of a run as plain arrays (original ids), enough to continue it.

    Particles (position, velocity v(n), spin), walls (centre, velocity, mode, servo target and
    load), and the history of every touching contact keyed by (id_i, id_j) with slot names, so
    it can be restored into a run of the same scene even if the contact model differs (shared
    slots carry over, the rest start at zero).
    """
    P, C, WP, W = sim.P, sim.C, sim.WP, sim.W
    order = np.argsort(P.pid)
    n = P.position.shape[0]
    m = int(C.row_start[-1])
    rows = np.repeat(np.arange(n), np.diff(C.row_start))
    live = np.flatnonzero(C.touch[:m] > 0) if C.hist.shape[1] else np.zeros(0, np.int64)
    mw = int(WP.count[0])
    wlive = np.flatnonzero(WP.touch[:mw] > 0) if WP.hist.shape[1] else np.zeros(0, np.int64)
    a, b = P.pid[rows[live]], P.pid[C.pair_j[live]]
    flip = a > b
    hist = C.hist[live].copy()
    sign = sim.spec.history_swap_sign
    hist[flip] *= sign
    return {
        "position": P.position[order].copy(), "velocity": P.velocity[order].copy(),
        "spin": P.spin[order].copy(), "radius": P.radius[order].copy(),
        "wall_center": W.center.copy(), "wall_velocity": W.velocity.copy(),
        "wall_base_velocity": W.base_velocity.copy(), "wall_mode": W.mode.copy(),
        "wall_target": W.target.copy(), "wall_force": W.force.copy(),
        "wall_elastic_load": W.elastic_load.copy(), "wall_stiffness": W.stiffness.copy(),
        "wall_servo_bias": W.servo_bias.copy(),
        "pair_key": np.stack([np.minimum(a, b), np.maximum(a, b)], axis=1).astype(np.int64).reshape(-1, 2),
        "pair_history": hist.reshape(live.size, C.hist.shape[1]),
        "wall_pair_key": np.stack([P.pid[WP.wpair_i[wlive]], WP.wpair_w[wlive]], axis=1).astype(np.int64).reshape(-1, 2),
        "wall_pair_history": WP.hist[wlive].copy().reshape(wlive.size, WP.hist.shape[1]),
        "history_slots": json.dumps(list(sim.spec.layout().items())),
        "time": sim.time, "step": sim.step,
        # the cumulative ledger, so a continued run books from where this one stopped
        "ledger": sim.K.ledger.sum(axis=0), "ledger_global": sim.K.glob.copy(),
        "wall_work": W.work.copy(), "wall_impulse": W.impulse.copy(),
        "wall_dissipation": W.dissipation.copy(),
        "particle_dissipation": sim.K.dissipation.sum(axis=0)[order],
        "roll_torque": P.roll_torque[order].copy(),
        "initial_energies": json.dumps(sim.initial),
        "contact_model": sim.spec.canonical(),
    }


def restore(sim, ck: dict) -> None:
    """Put a checkpoint's state into ``sim`` (a run of the same particles and walls)."""
    P, W = sim.P, sim.W
    n = P.position.shape[0]
    if ck["position"].shape != (n, 3):
        raise SceneError(f"checkpoint holds {ck['position'].shape[0]} particles, the scene {n}")
    order = np.argsort(P.pid)
    if not np.allclose(P.radius[order], ck["radius"], rtol=1e-12):
        raise SceneError("checkpoint radii differ from the scene's: it was written for another sample")
    if ck["wall_center"].shape != W.center.shape:
        raise SceneError("checkpoint walls differ from the scene's")
    P.position[order] = ck["position"]
    P.velocity[order] = ck["velocity"]
    P.velocity_pred[order] = ck["velocity"]
    P.spin[order] = ck["spin"]
    P.spin_pred[order] = ck["spin"]
    P.roll_torque[order] = ck["roll_torque"] if "roll_torque" in ck else 0.0
    for name in ("center", "velocity", "base_velocity", "mode", "target", "force", "elastic_load",
                 "stiffness", "servo_bias"):
        getattr(W, name)[...] = ck[f"wall_{name}"]
    sim.C = sim.C._replace(touch=np.zeros_like(sim.C.touch))
    sim.WP = sim.WP._replace(touch=np.zeros_like(sim.WP.touch))
    sim._rebuild()
    old_slots = dict((k, tuple(v)) for k, v in json.loads(ck["history_slots"]))
    new_slots = sim.spec.layout()
    shared = [(old_slots[k][0], new_slots[k][0], new_slots[k][1]) for k in new_slots
              if k in old_slots and old_slots[k][1] == new_slots[k][1]]
    P, C, WP = sim.P, sim.C, sim.WP
    inv = np.empty(n, np.int64)
    inv[P.pid] = np.arange(n)
    if shared and len(ck["pair_key"]):
        m = int(C.row_start[-1])
        rows = np.repeat(np.arange(n), np.diff(C.row_start))
        a, b = P.pid[rows], P.pid[C.pair_j[:m]]
        key_new = np.minimum(a, b) * n + np.maximum(a, b)
        key_old = ck["pair_key"][:, 0] * n + ck["pair_key"][:, 1]
        srt = np.argsort(key_old)
        pos = np.searchsorted(key_old[srt], key_new)
        pos = np.minimum(pos, len(key_old) - 1)
        hit = key_old[srt][pos] == key_new
        idx = np.flatnonzero(hit)
        src = srt[pos[idx]]
        flip = a[idx] > b[idx]
        sign = sim.spec.history_swap_sign
        for o0, n0, size in shared:
            vals = ck["pair_history"][src, o0:o0 + size].copy()
            vals[flip] *= sign[n0:n0 + size]
            C.hist[idx, n0:n0 + size] = vals
        C.touch[idx] = 1
    if shared and len(ck["wall_pair_key"]):
        mw = int(WP.count[0])
        nwall = W.center.shape[0]
        key_new = P.pid[WP.wpair_i[:mw]] * nwall + WP.wpair_w[:mw]
        key_old = ck["wall_pair_key"][:, 0] * nwall + ck["wall_pair_key"][:, 1]
        srt = np.argsort(key_old)
        pos = np.minimum(np.searchsorted(key_old[srt], key_new), len(key_old) - 1)
        idx = np.flatnonzero(key_old[srt][pos] == key_new)
        src = srt[pos[idx]]
        for o0, n0, size in shared:
            WP.hist[idx, n0:n0 + size] = ck["wall_pair_history"][src, o0:o0 + size]
        WP.touch[idx] = 1
    K = sim.K
    K.ledger[...] = 0.0
    K.ledger[0] = ck["ledger"]
    if "tangential_spring_energy" in old_slots and "tangential_spring_energy" not in new_slots:
        # a switch to a model without spring energy (Mindlin -> Coulomb): the energy the springs
        # held leaves the state; book it as spring work released, like a separating contact
        col = old_slots["tangential_spring_energy"][0]
        K.ledger[0, L_SEPARATION] += sum(float(np.sum(ck[k][:, col])) for k in ("pair_history", "wall_pair_history")
                                         if len(ck[k]))
        switched_wall_energy = np.zeros(W.dissipation.shape[0])
        if len(ck["wall_pair_history"]):
            np.add.at(switched_wall_energy, ck["wall_pair_key"][:, 1], ck["wall_pair_history"][:, col])
    else:
        switched_wall_energy = 0.0
    K.glob[...] = ck["ledger_global"]
    W.work[...] = ck["wall_work"]
    W.impulse[...] = ck["wall_impulse"]
    # checkpoints older than the per-wall split restart it at zero
    W.dissipation[...] = ck["wall_dissipation"] if "wall_dissipation" in ck else 0.0
    W.dissipation[:, WALL_DISSIPATION.index(X_T)] += switched_wall_energy
    K.dissipation[...] = 0.0
    K.dissipation[0][inv] = ck["particle_dissipation"]
    sim._initial_forces()
    sim.initial = json.loads(ck["initial_energies"]) if "initial_energies" in ck else sim.energies()


