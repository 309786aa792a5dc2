"""The direct shear test's phases, driving a ``Simulation`` on a ``ShearBox``
(docs/model.md sections 8-9, paper section 4).

Protocol: the spheres placed at random in a column fall under gravity (deposition, optionally
with a preparation friction, which sets the density) until their kinetic energy is a small
fraction of what lifting each by a diameter would cost; the cap is lowered onto the sample and
servo-controlled to the target normal stress until the load holds and the kinetic energy is a
small fraction of the elastic energy (consolidation); the run then switches to the shear
phase's tangential model and time step and the upper half moves at constant speed while the cap
holds sigma_n (shear). Every sample records the force each wall receives, Formula 5 with its ten
terms, tau, gamma, epsilon_v, sigma_n, the inertial number, and the escape count (which must
stay 0: a particle leaving the box stops the run).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import SceneError, SimulationError
from ..ledger import E_KT, E_N
from ..runner import run_phase
from ..scenes.shear_box import LOWER_WALLS, UPPER_WALLS, ShearBox
from ..scenes.shear_names import FORMULA5_LOWER, FORMULA5_UPPER, PAPER_SNAPSHOT_DISPLACEMENT


class ShearTest:
    """The shear test of one ``ShearBox``: its ``Simulation`` (built with the preparation's
    tangential model and time step), the box's gauges and the phases. ``results`` collects the
    sample's measured numbers (H0, porosity, coordination, the shear speed...)."""

    #: what the test keeps from one sample to the next (with ``_prev``): ``protocol_state``
    STATE = ("H0", "shear_speed", "u", "phase", "results", "cap0", "x0", "shear_start", "shear_run", "shear_loop",
             "prep_loop", "consolidation_ok")
    #: the values of the keys a protocol state written before they existed lacks
    STATE_DEFAULTS = {"prep_loop": {}, "consolidation_ok": 0}

    def __init__(self, box: ShearBox, threads=None, log=print, build=True):
        from ..solver import Simulation

        self.box = box
        self.log = log
        self.protocol = box.protocol
        self._simulation_args = dict(box.simulation_args, threads=box.threads if threads is None else threads)
        self.sim = (Simulation(position=box.position, tangential=box.prep_tangential, **self._simulation_args)
                    if build else None)
        self.H0 = None
        self.shear_speed = None
        self.u = 0.0
        self.phase = "deposition"
        self.results = {}
        self._prev = None
        self.cap0 = self.x0 = self.shear_start = self.shear_run = None
        self.shear_loop = {}
        self.prep_loop = {}          # the schedule of the preparation phase that runs
        self.consolidation_ok = 0    # consecutive consolidation samples within tolerance

    @classmethod
    def from_scene(cls, scene, threads=None, log=print, build=True) -> "ShearTest":
        """Read and check the box of ``scene``, then build its solver (unless not ``build``)."""
        return cls(ShearBox(scene), threads=threads, log=log, build=build)

    def protocol_state(self) -> dict:
        """The protocol's state between two samples, as plain JSON values: the sample height H0,
        the shear speed, the displacement u and its reference x0, the cap's height at shear start,
        the energies at shear start, the results so far, the last (time, x-momentum) of the
        momentum rate, the shear phase's arguments and its schedule (steps done, frames due), the
        running preparation phase's schedule and the consolidation's count of good samples."""
        out = {k: getattr(self, k) for k in self.STATE}
        out["prev"] = None if self._prev is None else list(self._prev)
        return out

    def load_protocol_state(self, state: dict) -> None:
        for k in self.STATE:
            setattr(self, k, state[k] if k in state else self.STATE_DEFAULTS[k])
        self._prev = None if state["prev"] is None else tuple(state["prev"])

    # ---------------------------------------------------------------- measurements
    def wall_x(self, name):
        """x-component of the force wall ``name`` exerts on the particles [N]."""
        W = self.sim.W
        k = self.sim.wall_index[name]
        return float(W.force_normal[k, 0] + W.force_tangential[k, 0])

    def formula5(self):
        """Formula 5: F_st, F_sb and the ten named terms [N] (see shear_names)."""
        terms = {}
        for name, (walls, sign) in FORMULA5_UPPER.items():
            terms[name] = sign * sum(self.wall_x(w) for w in walls)
        for name, (walls, sign) in FORMULA5_LOWER.items():
            terms[name] = -sign * sum(self.wall_x(w) for w in walls)
        f_st = sum(self.wall_x(w) for w in UPPER_WALLS) + self.wall_x("top")
        f_sb = -sum(self.wall_x(w) for w in LOWER_WALLS)
        return f_st, f_sb, terms

    def cap_height(self):
        return float(self.sim.W.center[self.sim.wall_index["top"], 2])

    def cap_load(self):
        """Compressive normal force the particles exert on the cap [N]."""
        W = self.sim.W
        k = self.sim.wall_index["top"]
        return float((W.force_normal[k] + W.force_tangential[k]) @ W.normal[k])

    def escaped(self):
        """Number of particles whose centre left the box by more than half a radius."""
        P = self.sim.P
        x, y, z = P.position[:, 0], P.position[:, 1], P.position[:, 2]
        tol = 0.5 * P.radius
        zp, u = self.box.lower_height, self.u
        inside_y = (y > -tol) & (y < self.box.width + tol)
        lower = (z <= zp) & (x > -tol) & (x < self.box.length + tol)
        upper = (z > zp) & (x > u - tol) & (x < self.box.length + u + tol) & (z < self.cap_height() + tol)
        return int(np.count_nonzero(~(inside_y & (lower | upper) & (z > -tol))))

    def extra(self, sim):
        """The shear time series for the writer (NaN where a quantity is not yet defined)."""
        f_st, f_sb, terms = self.formula5()
        load = self.cap_load()
        sigma = load / self.box.area
        out = {f"formula5_{k}": v for k, v in terms.items()}
        out.update(shear_force_upper=f_st, shear_force_lower=f_sb, normal_force=load,
                   normal_stress=sigma, shear_stress=f_sb / self.box.area, shear_stress_upper=f_st / self.box.area,
                   sample_height=self.cap_height(), escaped_particles=self.escaped())
        out["stress_ratio"] = f_sb / load if load > 0 else math.nan
        px = float((sim.P.mass * sim.P.velocity[:, 0]).sum())
        if self._prev is not None and sim.time > self._prev[0]:
            out["momentum_rate_x"] = (px - self._prev[1]) / (sim.time - self._prev[0])
        else:
            out["momentum_rate_x"] = math.nan
        self._prev = (sim.time, px)
        if self.phase == "shear":
            out["shear_displacement"] = self.u
            out["shear_strain"] = self.u / self.H0
            dh = self.cap_height() - self.cap0
            out["cap_displacement"] = dh
            out["vertical_strain"] = dh / self.H0
            gdot = self.shear_speed / self.H0
            out["inertial_number"] = gdot * self.box.mean_diameter * math.sqrt(self.box.density / max(sigma, 1e-30)) if sigma > 0 else math.nan
        else:
            for k in ("shear_displacement", "shear_strain", "cap_displacement", "vertical_strain", "inertial_number"):
                out[k] = math.nan
        if out["escaped_particles"]:
            raise SimulationError(f"{out['escaped_particles']} particle(s) escaped from the shear box at "
                                  f"t = {sim.time:.6g} s (step {sim.step}, phase {self.phase})", step=sim.step)
        return out

    # ---------------------------------------------------------------- phases
    def deposit(self, writer=None, progress=True, on_sample=None, resume=False):
        """The deposition phase; ``on_sample(sim, extra)`` after every sample. ``resume``: carry
        on a deposition whose state was restored (``load_protocol_state`` and the simulation's,
        whose contact table holds the preparation friction)."""
        sim, pr = self.sim, self.protocol
        self.phase = "deposition"
        if not resume:
            self.prep_loop = {}
            if self.box.prep_friction is not None:
                sim.set_friction(self.box.particle_material, self.box.particle_material, float(self.box.prep_friction))
        g = float(np.linalg.norm(sim.gravity)) or 9.81
        t_fall = math.sqrt(2.0 * self.box.top / g)
        t_max = float(pr.get("max_deposition_time", 6.0 * t_fall + 0.1))
        ratio = float(pr["deposition_kinetic_ratio"])
        # settled: the kinetic energy is a small fraction of what lifting every sphere by one
        # diameter would cost (the elastic energy under gravity alone is too small a yardstick)
        lift = float(np.sum(sim.P.mass)) * g * self.box.mean_diameter

        # the column starts at rest, below the kinetic-energy bound, so the bound counts only
        # once the column is falling: from half the free-fall time of the box's height on. Its
        # upper part is then still in the air (from the placement's largest solid fraction,
        # 0.35, to the densest random packing, 0.64, the column's top falls 45 % of the
        # column's height: 0.67 of the column's free-fall time), so the kinetic energy is far
        # above the bound until the sample has landed. (The rule before, a floor of 1.5 t_fall,
        # held a settled sample for another quarter of the phase: the demo's kinetic energy
        # fell below the bound at 1.1 t_fall.)
        t_floor = 0.5 * t_fall

        def settled(s):
            # translational kinetic energy only: a frictionless sphere keeps a free spin that
            # never decays and does not move the packing
            ek = s.energies()[E_KT]
            return s.time > t_floor and ek < ratio * lift

        steps = max(1, int(t_max / sim.dt))
        run_phase(sim, writer, steps=steps, sample_every=max(1, steps // pr["samples"]), frames=1,
                  phase="deposition", stop=settled, extra=self.extra, progress=progress,
                  desc="deposition", on_sample=on_sample, loop=self.prep_loop)
        self.results["deposition_time"] = sim.time

    def consolidate(self, writer=None, progress=True, on_sample=None, resume=False):
        """The consolidation phase (cap lowered onto the sample, servo to sigma_n, until load and
        kinetic energy hold); ``on_sample`` and ``resume`` as for ``deposit`` (the cap's place
        and servo are part of the restored state)."""
        sim, pr = self.sim, self.protocol
        self.phase = "consolidation"
        P = sim.P
        target = self.box.normal_stress * self.box.area
        if not resume:
            self.prep_loop = {}
            self.consolidation_ok = 0
            zmax = float(np.max(P.position[:, 2] + P.radius))
            cap = sim.wall_index["top"]
            center = sim.W.center[cap].copy()
            center[2] = zmax + 0.25 * float(P.radius.max())
            sim.move_wall("top", center)
            sim.set_wall_servo("top", target, relax=pr["servo_relax"], max_speed=self._approach_speed())
        tol = float(pr["consolidation_tolerance"])
        ratio = float(pr["kinetic_ratio"])

        def done(s):
            self._end_approach(target)
            e = s.energies()
            ek = e[E_KT]     # free spins of frictionless spheres never decay
            load = self.cap_load()
            good = abs(load - target) <= tol * target and ek < ratio * max(e[E_N], 1e-300)
            self.consolidation_ok = self.consolidation_ok + 1 if good else 0
            return self.consolidation_ok >= 5
        # an upper bound from the settling of a column: many wave transits
        t_max = float(pr.get("max_consolidation_time", 0.5))
        steps = max(1, int(t_max / sim.dt))
        run_phase(sim, writer, steps=steps, sample_every=max(1, min(steps // pr["samples"], int(2e-4 / sim.dt) + 1)),
                  frames=1, phase="consolidation", stop=done, extra=self.extra, progress=progress,
                  desc="consolidation", on_sample=on_sample, loop=self.prep_loop)
        if self.consolidation_ok < 5:
            raise SimulationError(f"consolidation did not converge within {t_max} s: cap load "
                                  f"{self.cap_load():.4g} N vs target {target:.4g} N; raise "
                                  "protocol.max_consolidation_time or check the servo", step=sim.step)
        self._measure_sample()

    def _approach_speed(self):
        """The cap's speed limit while it approaches the sample [m/s]: the larger of
        ``protocol.servo_approach_speed`` and ``protocol.servo_max_speed``."""
        pr = self.protocol
        return max(float(pr["servo_approach_speed"]), float(pr["servo_max_speed"]))

    def _end_approach(self, target):
        """At a consolidation sample: once the cap's load has reached
        ``protocol.servo_approach_load`` of the target, the servo's speed limit drops from the
        approach speed to ``protocol.servo_max_speed`` for the rest of the test. Until then
        the cap meets only the loose spheres of the surface, and its speed limit is what sets
        its speed (the servo's gain would allow more). The switch is checked at every sample, so
        the cap goes on at the approach speed for at most one sample interval (2e-4 s or less)
        past the threshold. The speed limit is part of the solver's state, so a resumed run
        switches where the uninterrupted one did."""
        pr = self.protocol
        cap = self.sim.wall_index["top"]
        vmax = float(pr["servo_max_speed"])
        if self.sim.W.max_speed[cap] != vmax and self.cap_load() >= float(pr["servo_approach_load"]) * target:
            self.sim.set_wall_servo("top", target, max_speed=vmax)
            self.results["approach_end_time"] = self.sim.time
            self.log(f"cap at {self.cap_load():.4g} N of {target:.4g} N at t = {self.sim.time:.6g} s: "
                     f"the approach ends, the servo's speed limit is {vmax:.3g} m/s from now on")

    def _measure_sample(self):
        sim = self.sim
        self.H0 = self.cap_height() - 0.0
        porosity = 1.0 - self.box.solid_volume / (self.box.area * self.H0)
        e = sim.energies()
        n = sim.P.position.shape[0]
        z = 2.0 * e["contacts"] / n
        z_mech = (2.0 * e["contacts"] + e["wall_contacts"]) / n
        self.results.update(sample_height_H0=self.H0, porosity=porosity, coordination_number=z,
                            coordination_number_with_walls=z_mech,
                            consolidation_time=sim.time - self.results.get("deposition_time", 0.0),
                            normal_stress_measured=self.cap_load() / self.box.area)
        self.log(f"consolidated: H0 = {self.H0 * 1e3:.3f} mm, porosity {porosity:.4f}, coordination "
                 f"number {z:.3f} ({z_mech:.3f} with walls), sigma_n = {self.cap_load() / self.box.area / 1e3:.2f} kPa")

    def switch_model(self, tangential, writer=None):
        """Continue the run with another tangential model (checkpoint, rebuild, restore).

        The state, the contact history shared by both models and the cumulative ledger carry
        over, so the time series stay continuous across the switch.
        """
        from ..checkpoint import checkpoint, restore
        from ..solver import Simulation

        old = self.sim
        if old.requested_tangential == tangential:
            return
        ck = checkpoint(old)
        new = Simulation(position=ck["position"], tangential=tangential, check_state=False, **self._simulation_args)
        restore(new, ck)
        new._time_base, new._step_base, new.step = old.time, old.step, old.step
        new.set_time_step(dt=old.dt)
        new.wall_seconds, new.compile_seconds = old.wall_seconds, old.compile_seconds + new.compile_seconds
        self.sim = new
        if writer is not None:
            writer.sim = new
            writer.set_attrs(preparation_contact_model=old.spec.canonical(),
                             contact_model=new.spec.canonical(), tangential_model=tangential)
        self.log(f"tangential model for shearing: {tangential} (prepared with {old.requested_tangential})")

    def shear(self, writer=None, progress=True, on_sample=None, resume=False):
        """The shear phase; ``on_sample(sim, extra)`` after every sample. ``resume``: carry on a
        shear phase whose state was restored (``load_protocol_state`` and the simulation's)."""
        if not resume:
            self._start_shear(writer)
        sim, box, run = self.sim, self, self.shear_run
        old_extra = self.extra

        def extra(s):
            box.u = float(s.W.center[s.wall_index["upper_left"], 0]) - box.x0
            return old_extra(s)

        run_phase(sim, writer, steps=None if sim.auto_courant else run["steps"], duration=run["duration"],
                  sample_every=run["sample_every"], frames=run["frames"],
                  frame_fractions=run.get("frame_fractions", ()), phase="shear",
                  extra=extra, progress=progress, desc="shear", on_sample=on_sample, loop=self.shear_loop)
        for name in UPPER_WALLS:
            sim.fix_wall(name)

    def _start_shear(self, writer):
        if self.H0 is None:
            raise RuntimeError("shear() needs a consolidated sample")
        self.switch_model(self.box.shear_tangential, writer)
        sim, pr = self.sim, self.protocol
        sim.min_steps_per_contact = self.box.shear_min_steps
        sim.set_time_step(courant=self.box.shear_courant, rule=self.box.time_step_rule)
        imax = float(pr["max_inertial_number"])
        rate_max = imax / (self.box.mean_diameter * math.sqrt(self.box.density / self.box.normal_stress))
        v_default = rate_max * self.H0
        v = float(pr.get("shear_speed", v_default))
        if not v > 0:
            raise SceneError(f"protocol.shear_speed = {v!r}: must be positive [m/s]")
        self.shear_speed = v
        inertial = v / self.H0 * self.box.mean_diameter * math.sqrt(self.box.density / self.box.normal_stress)
        self.results.update(shear_speed=v, inertial_number=inertial)
        if inertial > imax * 1.0000001:
            self.log(f"warning: shear speed {v:.3g} m/s gives inertial number {inertial:.2e} > {imax:.0e}")
        if self.box.prep_friction is not None:
            sim.set_friction(self.box.particle_material, self.box.particle_material, self.box.shear_friction)
        if writer is not None:
            prep_dt = float(self.protocol["preparation_courant"]) * sim.rayleigh_time
            writer.set_attrs(preparation_dt=prep_dt,
                             preparation_courant=prep_dt / sim.rayleigh_time,
                             preparation_courant_paper=prep_dt / sim.paper_time,
                             shear_dt=sim.dt, shear_courant=sim.courant,
                             shear_courant_paper=sim.courant_paper, dt=sim.dt, courant=sim.courant,
                             courant_paper=sim.courant_paper)
        self.phase = "shear"
        self.cap0 = self.cap_height()
        self.x0 = float(sim.W.center[sim.wall_index["upper_left"], 0])
        self.shear_start = {"time": sim.time, "energies": sim.energies()}
        for name in UPPER_WALLS:
            sim.set_wall_velocity(name, (v, 0.0, 0.0))
        sim.set_wall_servo("top", self.box.normal_stress * self.box.area, relax=pr["servo_relax"],
                           max_speed=pr["servo_max_speed"], in_plane_velocity=(v, 0.0, 0.0))
        duration = self.box.target_displacement / v
        # enough steps to reach the target (rounding down would stop one step short of it)
        steps = max(1, int(np.ceil(duration / sim.dt * (1.0 - 1e-12))))
        # a frame at the paper's snapshot (u = 2.5 mm) too, when the shear passes it
        snapshot = PAPER_SNAPSHOT_DISPLACEMENT / self.box.target_displacement
        self.shear_run = {"steps": steps, "duration": duration, "sample_every": max(1, steps // int(pr["shear_samples"])),
                          "frames": int(pr["frames"]),
                          "frame_fractions": [snapshot] if int(pr["frames"]) and snapshot < 1.0 else []}
        self.shear_loop = {}
        self.log(f"shearing at {v * 1e3:.4g} mm/s (inertial number {inertial:.2e}) to u = "
                 f"{self.box.target_displacement * 1e3:.3g} mm: {steps} steps of {sim.time_step_text()}")
