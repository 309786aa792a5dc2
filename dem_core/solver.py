"""The step loop and the ``Simulation`` object that owns the state of a run.

Data flow per step (kick-drift-kick, see ``integrate``):

    servo walls pick their velocity from the wall loads at t(n)
    opening kick + drift of particles and walls          -> x(n+1), v(n+1/2), v_pred(n+1)
    Verlet-list test; a rebuild (renumbering, history carry-over) when needed
    contact pass at x(n+1)                                -> F(n+1), work increments of [n, n+1]
    chunk reduction, wall loads, boundary work of [n, n+1]
    closing kick                                          -> v(n+1), rolling friction, energies

Between two steps of one ``advance`` call the closing kick of step n and the opening kick of
step n+1 run as one pass over the particles (``integrate.closing_opening_kick``: the same
arithmetic bit for bit, one parallel region and one sweep of the arrays fewer); the call's last
step, a sample step, closes on its own.

Everything in the loop is compiled; Python sees the run only between samples (and at rebuilds,
which allocate). Specialisation: ``build_stepper(spec)`` composes the contact pass of the scene's
``ContactSpec`` with the generic passes, once per process and spec.
"""
from __future__ import annotations

import math
import time as _time
import warnings

import numba
import numpy as np

from . import inputs
from . import neighbors as nb
from . import watchdog as wd
from .checkpoint import checkpoint, restore  # noqa: F401 - the solver's checkpoint API
from .contact.columns import S_CONTACTS, S_MAX_OVERLAP, S_SLIDING, S_WALL_CONTACTS
from .contact.model import build_contact_pass
from .errors import GrainlabWarning, SceneError
from .inputs import positive
from .chunks import reduce_chunks
from .integrate import integrators
from .time_step import DEFAULT_COURANT
from .ledger import E_P, TABLE, WALL_DISSIPATION
from .state import contiguous as _c, empty_pairs, new_particles, new_walls, new_work
from .stepper import STATUS_OK, STATUS_REBUILD, _wall_loads, build_stepper
from .threads import available_cores, choose_threads  # noqa: F401 - available_cores is API
from .time_step import TimeStepping
from .views import contact_list
from .wall_controls import WallControls


class Simulation(TimeStepping, WallControls):
    """The state of one DEM run: particles, walls, contacts and the energy ledger.

    Build one from a ``Scene`` (``Scene.build()``) or directly:

    position (N, 3) [m], radius (N,) [m], particle_material (N,) names or indices into
    ``materials``; ``materials`` lists every material (particles' and walls'), ``walls`` a list
    of ``Wall``, ``interactions`` a list of ``Interaction``. ``tangential`` is "mindlin",
    "coulomb" (regularised), "coulomb_paper" (the paper's) or "none" (``contact.tangential``). Time step: ``dt`` [s] or ``courant`` C (dt = C min T_R).
    ``device``: "cpu" (the Numba step loop) or "cuda" (``dem_core.cuda``: the same step on a GPU,
    or on Numba's CUDA simulator with NUMBA_ENABLE_CUDASIM=1); None takes $GRAINLAB_DEVICE, else
    "cpu".
    """

    def __init__(self, *, position, radius, particle_material, materials, walls=(),
                 interactions=(), velocity=None, spin=None, tangential="mindlin", ledger=True,
                 particle_energy=True, courant=DEFAULT_COURANT, dt=None, gravity=(0.0, 0.0, -9.81),
                 skin=None, threads=1, max_overlap_ratio=0.25, max_speed=None,
                 max_energy_growth=None, potential_reference=(0.0, 0.0, 0.0), domain=None,
                 coulomb_limit="total", min_steps_per_contact=None, max_courant=None,
                 energy_warning=None, max_initial_overlap=None, check_state=True,
                 time_step_rule="rayleigh", device=None):
        from .contact.params import build_table
        from .cuda import check_device

        position, radius, vel, spn = inputs.read_particles(position, radius, velocity, spin, check_state,
                                                           max_initial_overlap)
        n = position.shape[0]
        self.materials = list(materials)
        index, mat = inputs.particle_materials(self.materials, particle_material, n)
        self.walls = list(walls)
        self.interactions = list(interactions)
        inputs.check_walls_and_interactions(self.walls, self.interactions, self.materials, index,
                                            float(radius.max()))
        self.table = build_table(self.materials, self.interactions)
        self.device = check_device(device)
        # on a GPU the host only launches kernels and converts lists: one thread
        choice = choose_threads(1 if self.device == "cuda" else threads, n)
        threads = choice.threads
        self.threads_requested = choice.requested
        self.threads_reason = choice.reason
        self._capped_threads = choice.requested != "auto" and int(choice.requested) > threads
        numba.set_num_threads(threads)
        self.threads = threads
        self.spec = inputs.choose_spec(self.table, self.materials, mat.tolist(),
                                       [index[w.material] for w in self.walls], tangential, coulomb_limit,
                                       ledger, particle_energy, parallel=threads > 1)
        self.requested_tangential = tangential
        self.warnings = []
        self._warned = {}
        if self._capped_threads:
            self.warn("threads", self.threads_reason)
        self._init_time_step(courant, dt, max_courant, min_steps_per_contact, time_step_rule, radius,
                             [self.materials[k] for k in mat])
        self._init_limits(gravity, skin, radius, max_overlap_ratio, max_speed, max_energy_growth,
                          energy_warning, potential_reference, domain)
        self._init_state(position, radius, vel, spn, mat, index)
        self._compile()
        self._init_watchdog()

    # ------------------------------------------------------------------ set-up
    def _init_limits(self, gravity, skin, radius, max_overlap_ratio, max_speed, max_energy_growth,
                     energy_warning, potential_reference, domain) -> None:
        """Gravity, the Verlet skin and the watchdog's limits, checked."""
        self.gravity = _c(gravity)
        if self.gravity.shape != (3,) or not np.all(np.isfinite(self.gravity)):
            raise SceneError(f"simulation.gravity = {gravity!r}: expected three finite numbers [m/s^2]")
        self.skin = float(skin) if skin is not None else 0.2 * float(radius.min())
        if not (self.skin > 0):
            raise SceneError(f"simulation.skin = {skin!r}: must be > 0 [m]")
        if not (isinstance(max_overlap_ratio, (int, float)) and 0.0 < max_overlap_ratio <= 1.0):
            raise SceneError(f"watchdog.max_overlap_ratio = {max_overlap_ratio!r}: must lie in (0, 1] "
                             "(an overlap of the whole radius puts a centre on a wall's plane)")
        self.max_speed = np.inf if max_speed is None else positive("watchdog.max_speed", max_speed, None)
        self.limits = _c([max_overlap_ratio, self.max_speed])
        self.max_energy_growth = positive("watchdog.max_energy_growth", max_energy_growth, wd.ENERGY_STOP,
                                          allow_inf=True)
        self.energy_warning = positive("watchdog.energy_warning", energy_warning, wd.ENERGY_WARNING)
        self.potential_reference = _c(potential_reference)
        self.domain = None if domain is None else (_c(domain[0]), _c(domain[1]))

    def _init_state(self, position, radius, velocity, spin, mat, index) -> None:
        """The particle, wall, pair and work arrays of the run (``state``)."""
        n = position.shape[0]
        density = np.array([self.materials[k].density for k in mat])
        mass = density * 4.0 / 3.0 * np.pi * radius ** 3
        inertia = 0.4 * mass * radius ** 2
        n_chunks = self.threads
        acc_force = np.zeros((n_chunks, n, 3))
        acc_torque = np.zeros((n_chunks, n, 3))
        acc_roll = np.zeros((n_chunks, n))
        self.P = new_particles(position, velocity, spin, radius, mass, inertia, mat, acc_force, acc_torque,
                               acc_roll)
        self.W = new_walls(self.walls, index)
        self.wall_index = {w.name: k for k, w in enumerate(self.walls)}
        wd.check_inside(self, during_run=False)
        self.C, self.WP = empty_pairs(n, self.spec.history_width)
        self.K = new_work(n_chunks, n, len(self.walls), acc_force, acc_torque, acc_roll)
        self.step = 0
        self._time_base = 0.0
        self._step_base = 0
        self.rebuilds = 0
        self.compile_seconds = 0.0
        self.wall_seconds = 0.0
        self._record_valid = False

    def _compile(self) -> None:
        """Build (or fetch) the compiled passes, the first lists and forces, and compile the step
        loop with a zero-step call, so its cost is counted in ``compile_seconds``."""
        t0 = _time.perf_counter()
        self._advance = build_stepper(self.spec)
        self._contact_pass = build_contact_pass(self.spec)
        self._rebuild()
        self._initial_forces()
        self._check_initial_overlaps()
        self._advance(0, False, True, False, self.dt, self.gravity, self.skin, self.limits,
                      self.table, self.P, self.C, self.WP, self.W, self.K)
        if self.device == "cuda":
            from .cuda.backend import CudaBackend

            self._cuda = CudaBackend(self)
        self.compile_seconds = _time.perf_counter() - t0

    def _init_watchdog(self) -> None:
        """The threading layer's warning, the contact-time bounds and the initial energies."""
        from ._config import SLOW_LAYERS, threading_layer
        from .threads import MIN_PARTICLES_PER_THREAD

        threads, n = self.threads, self.P.position.shape[0]
        self.threading_layer = threading_layer() if threads > 1 else "none (1 thread)"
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
        """Rebuild the Verlet lists (``neighbors.rebuild_lists``)."""
        self.sync_host()
        self.C, self.WP = nb.rebuild_lists(self.P, self.C, self.WP, self.W, self.K, self.skin, self.spec)
        self.rebuilds += 1
        self._record_valid = False
        if self._cuda is not None:
            self._cuda.host_changed()

    _cuda = None          # the CudaBackend of a run on device "cuda"

    def sync_host(self) -> None:
        """Bring the contact lists (``C``, ``WP``) from the device when a GPU run holds them
        there (particles, walls and the ledger are on the host after every ``advance``)."""
        if self._cuda is not None:
            self._cuda.pairs_to_host()

    def refresh(self) -> None:
        """Recompute forces, energies and the contact record of the current state without a step
        (dt = 0: no ledger increment): after a watchdog stop, so the last sample and frame
        written describe the state the run stopped in."""
        self._initial_forces()

    def _initial_forces(self):
        self.sync_host()
        if self._cuda is not None:
            self._cuda.host_changed()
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
        from .contact.columns import P_MU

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
        if self._cuda is not None:
            from .cuda.loop import advance as device_advance

            status, done = device_advance(self._cuda, remaining, record)
            self.step += done
            remaining = 0 if status == STATUS_OK else remaining - done
            if status != STATUS_OK:
                self.wall_seconds += _time.perf_counter() - t0
                self.sync_host()
                wd.raise_stop(self, status)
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
                wd.raise_stop(self, status)
            resume = False
        self.wall_seconds += _time.perf_counter() - t0
        self._record_valid = record
        wd.check_energy(self)
        wd.check_inside(self)
        wd.check_time_step(self)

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
        """Active contacts at the last recorded step (``advance(..., record=True)``): arrays i, j
        (original ids; a wall w is ``n_particle + w``), overlap [m], normal (unit, j to i),
        force_normal and force_tangential (3) [N] (force on i), contact point [m], the sliding
        flag and the contact's elastic energies (``views.contact_list``)."""
        return contact_list(self)
