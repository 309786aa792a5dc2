"""The direct shear box (ASTM D3080 style; docs/model.md sections 8-9, paper section 4).

Geometry (x along the shear, y across, z up; the shear plane at z = z_p):

    lower half (fixed):  bottom (z = 0), lower_left (x = 0), lower_right (x = L),
                         lower_front (y = 0), lower_rear (y = W), all for 0 < z < z_p
    upper half (moves in +x at the shear speed): upper_left, upper_right, upper_front,
                         upper_rear for z_p < z < z_top, and the top cap (servo on sigma_n)
    rims: as the upper half moves by u it uncovers two openings at the shear plane. The frames'
        rims close them: ``rim_upper`` is the flange under the upper frame's left wall
        (z = z_p, facing down, x in [u - w_rim, u]) and ``rim_lower`` the flange on top of the
        lower frame's right wall (z = z_p, facing up, x in [L, L + w_rim]); w_rim exceeds the
        target displacement, so no opening is ever left.

Protocol: random placement in a column (the upper frame is tall enough to hold it), gravity
deposition (optionally with a preparation friction, which sets the density), the cap lowered
onto the sample and servo-controlled to the target normal stress until the kinetic energy is a
small fraction of the elastic energy, then shearing at constant speed while the cap holds
sigma_n. Every sample records the force each wall receives, Formula 5 with its ten terms,
tau, gamma, epsilon_v, sigma_n, the inertial number, and the escape count (which must stay 0:
a particle leaving the box stops the run).
"""
from __future__ import annotations

import json
import math
import time as _time

import numpy as np

from ..errors import SceneError, SimulationError
from ..ledger import E_KT, E_N
from ..output import RunWriter, portable_path
from ..runner import run_phase
from ..walls import Wall
from .sample import mass_grading, random_placement, sample_diameters, validate_grading
from .shear_names import FORMULA5_LOWER, FORMULA5_UPPER, PHASES, SHEAR_TIME

UPPER_WALLS = ("upper_left", "upper_right", "upper_front", "upper_rear", "rim_upper")
LOWER_WALLS = ("bottom", "lower_left", "lower_right", "lower_front", "lower_rear", "rim_lower")

PROTOCOL_DEFAULTS = {
    "max_inertial_number": 1e-3,
    "consolidation_tolerance": 0.02,
    "kinetic_ratio": 1e-3,
    "deposition_kinetic_ratio": 1e-3,
    "preparation_courant": 0.4,
    # deposition and consolidation only shape the packing: their impacts are resolved more
    # coarsely than the shear phase's (simulation.min_steps_per_contact) before a warning
    "preparation_min_steps_per_contact": 10.0,
    "servo_relax": 0.5,
    "servo_max_speed": 0.05,
    "samples": 300,
    "shear_samples": 1000,
    "frames": 12,
}


def box_walls(length, width, lower_height, top, rim, material):
    """The twelve walls of the box at zero displacement (see the module docstring)."""
    L, W, zp, zt = float(length), float(width), float(lower_height), float(top)
    hl, hu = 0.5 * zp, 0.5 * (zt - zp)
    zu = zp + hu

    def wall(name, center, normal, axis, half, group):
        return Wall(name=name, center=center, normal=normal, axis=axis, half_extents=half,
                    material=material, group=group)

    return [
        wall("bottom", (L / 2, W / 2, 0.0), (0, 0, 1), (1, 0, 0), (L / 2, W / 2), "lower"),
        wall("lower_left", (0.0, W / 2, hl), (1, 0, 0), (0, 1, 0), (W / 2, hl), "lower"),
        wall("lower_right", (L, W / 2, hl), (-1, 0, 0), (0, 1, 0), (W / 2, hl), "lower"),
        wall("lower_front", (L / 2, 0.0, hl), (0, 1, 0), (1, 0, 0), (L / 2, hl), "lower"),
        wall("lower_rear", (L / 2, W, hl), (0, -1, 0), (1, 0, 0), (L / 2, hl), "lower"),
        wall("rim_lower", (L + rim / 2, W / 2, zp), (0, 0, 1), (1, 0, 0), (rim / 2, W / 2), "lower"),
        wall("upper_left", (0.0, W / 2, zu), (1, 0, 0), (0, 1, 0), (W / 2, hu), "upper"),
        wall("upper_right", (L, W / 2, zu), (-1, 0, 0), (0, 1, 0), (W / 2, hu), "upper"),
        wall("upper_front", (L / 2, 0.0, zu), (0, 1, 0), (1, 0, 0), (L / 2, hu), "upper"),
        wall("upper_rear", (L / 2, W, zu), (0, -1, 0), (1, 0, 0), (L / 2, hu), "upper"),
        wall("rim_upper", (-rim / 2, W / 2, zp), (0, 0, -1), (1, 0, 0), (rim / 2, W / 2), "upper"),
        wall("top", (L / 2, W / 2, zt), (0, 0, -1), (1, 0, 0), (L / 2, W / 2), "cap"),
    ]


class ShearBox:
    """A shear-box experiment built from a ``Scene`` of kind ``shear_box``."""

    def __init__(self, scene, threads=None, log=print):
        from ..solver import Simulation

        self.scene = scene
        self.log = log
        d = scene.data
        box, smp = d["shear_box"], d["sample"]
        self.protocol = dict(PROTOCOL_DEFAULTS, **d["protocol"])
        pr = self.protocol
        for key in ("length", "width"):
            if not (box.get(key, 0) > 0):
                raise SceneError(f"shear_box.{key} = {box.get(key)!r}: required, a positive length [m]")
        self.length = float(box["length"])
        self.width = float(box["width"])
        mats = scene.materials()
        names = [m.name for m in mats]
        self.particle_material = box.get("particle_material", names[0])
        self.wall_material = box.get("wall_material", names[-1])
        for key, val in (("particle_material", self.particle_material), ("wall_material", self.wall_material)):
            if val not in names:
                raise SceneError(f"shear_box.{key} = {val!r}: unknown material; known: {names}")
        pmat = mats[names.index(self.particle_material)]
        # ------------------------------------------------------------ sizes
        if "count" not in smp or smp["count"] < 1:
            raise SceneError("sample.count: required, the number of spheres (>= 1)")
        n = int(smp["count"])
        from ..checks import check_memory

        check_memory(n, "sample.count")
        # shear-phase settings are checked now, not after the preparation they would waste
        from ..integrate import check_courant, check_time_step_rule

        # simulation.courant is read in the scene's time-step rule (its limit, for the paper's
        # rule, is checked as soon as the solver knows the spheres); the preparation's Courant
        # number is grainlab's own setting, always on the Rayleigh rule
        self.time_step_rule = check_time_step_rule(d["simulation"].get("time_step_rule", "rayleigh"))
        rayleigh = self.time_step_rule == "rayleigh"
        check_courant(d["simulation"].get("courant", 0.2), 1.0 if rayleigh else None, self.time_step_rule)
        if "shear_speed" in pr and not (isinstance(pr["shear_speed"], (int, float)) and pr["shear_speed"] > 0):
            raise SceneError(f"protocol.shear_speed = {pr['shear_speed']!r}: must be a positive speed [m/s]")
        for key in ("max_inertial_number", "consolidation_tolerance", "kinetic_ratio", "deposition_kinetic_ratio",
                    "servo_relax", "servo_max_speed", "preparation_min_steps_per_contact",
                    "max_deposition_time", "max_consolidation_time"):
            if key in pr and not pr[key] > 0:
                raise SceneError(f"protocol.{key} = {pr[key]!r}: must be positive")
        check_courant(pr["preparation_courant"], key="protocol.preparation_courant")
        for key in ("samples", "shear_samples", "frames"):
            if not pr[key] >= (0 if key == "frames" else 1):
                raise SceneError(f"protocol.{key} = {pr[key]!r}: must be >= {0 if key == 'frames' else 1}")
        seed = int(smp.get("seed", d["simulation"].get("seed", 0)))
        if ("radius" in smp) == ("grading" in smp):
            raise SceneError("sample: give exactly one of radius (mono-disperse) or grading (poly-disperse)")
        if "radius" in smp:
            if not smp["radius"] > 0:
                raise SceneError(f"sample.radius = {smp['radius']!r}: must be positive [m]")
            radius = np.full(n, float(smp["radius"]))
            self.grading = None
        else:
            self.grading = validate_grading(smp["grading"])
            radius = 0.5 * sample_diameters(smp["grading"], n, seed=seed)
        self.radius = radius
        self.density = pmat.density
        v_solid = float(np.sum(4.0 / 3.0 * np.pi * radius ** 3))
        self.solid_volume = v_solid
        area = self.length * self.width
        self.area = area
        fill = float(smp.get("column_fill", 0.3))
        if not (0.05 <= fill <= 0.35):
            raise SceneError(f"sample.column_fill = {fill!r}: the solid fraction of the placement column must lie in [0.05, 0.35]")
        rmax = float(radius.max())
        for key, size in (("length", self.length), ("width", self.width)):
            if size <= 2.0 * rmax:
                raise SceneError(f"shear_box.{key} = {size:.4g} m: narrower than the largest sphere "
                                 f"({2 * rmax:.4g} m across); the box must hold the sample")
        # the centres of the column's spheres keep a radius from every wall: fill that volume
        column = v_solid / (fill * (self.length - 2 * rmax) * (self.width - 2 * rmax)) + 2 * rmax
        est_h0 = v_solid / (0.62 * area)
        self.lower_height = float(box.get("lower_height", 0.5 * est_h0))
        target = float(pr.get("target_displacement", 0.1 * self.length))
        if not (0 < target < 0.5 * self.length):
            raise SceneError(f"protocol.target_displacement = {target!r}: must lie in (0, L/2)")
        self.target_displacement = target
        self.rim_width = float(box.get("rim_width", target + 4 * rmax))
        if self.rim_width <= target:
            raise SceneError(f"shear_box.rim_width = {self.rim_width!r} must exceed the target displacement {target!r}")
        top = max(float(box.get("upper_height", 0.0)), column + 1.01 * rmax, self.lower_height + 4 * rmax)
        self.top = top
        if not (0 < self.lower_height < top):
            raise SceneError(f"shear_box.lower_height = {self.lower_height!r}: must lie between 0 and the box top {top:.4g} m")
        if "normal_stress" not in pr or not pr["normal_stress"] > 0:
            raise SceneError("protocol.normal_stress: required, a positive stress [Pa]")
        self.normal_stress = float(pr["normal_stress"])
        # ------------------------------------------------------------ placement
        margin = 1.001 * rmax
        pos = random_placement(radius, [0.0, 0.0, 0.0], [self.length, self.width, top - margin], seed=seed)
        walls = box_walls(self.length, self.width, self.lower_height, top, self.rim_width, self.wall_material)
        self.interactions = scene.interactions()
        self.prep_friction = smp.get("preparation_friction")
        its = list(self.interactions)
        if self.prep_friction is not None:
            from ..contact.params import Interaction, resolve

            base = resolve(its, self.particle_material, self.particle_material)
            its.append(Interaction(pair=(self.particle_material, self.particle_material),
                                   friction=max(base.friction, float(self.prep_friction)),
                                   rolling_friction=base.rolling_friction, restitution=base.restitution,
                                   normal_damping=base.normal_damping,
                                   tangential_damping=base.tangential_damping))
        sim_t = d["simulation"]
        lo = [-self.rim_width - 2 * rmax, -2 * rmax, -2 * rmax]
        hi = [self.length + self.rim_width + 2 * rmax, self.width + 2 * rmax, top + 2 * rmax]
        self.shear_tangential = d["model"]["tangential"]
        self.prep_tangential = smp.get("preparation_tangential", "mindlin")
        self._sim_args = dict(radius=radius, particle_material=self.particle_material,
                              materials=mats, walls=walls, interactions=its,
                              ledger=d["model"]["ledger"], particle_energy=d["model"]["particle_energy"],
                              coulomb_limit=d["model"]["coulomb_limit"],
                              courant=pr["preparation_courant"], gravity=sim_t["gravity"],
                              skin=sim_t.get("skin"),
                              threads=threads if threads is not None else sim_t["threads"],
                              max_overlap_ratio=d["watchdog"]["max_overlap_ratio"],
                              max_speed=d["watchdog"].get("max_speed"),
                              max_energy_growth=d["watchdog"].get("max_energy_growth"),
                              energy_warning=d["watchdog"].get("energy_warning"),
                              max_courant=sim_t.get("max_courant"),
                              min_steps_per_contact=pr["preparation_min_steps_per_contact"],
                              domain=(lo, hi))
        if self.time_step_rule == "paper" and sim_t.get("courant", 0.2) != "auto":
            # the paper rule's limit needs the spheres: checked here, before the solver compiles
            from ..integrate import check_courant, reference_times

            pm = next(m for m in mats if m.name == self.particle_material)
            t_rayleigh, t_paper = reference_times(radius, pm)
            check_courant(sim_t.get("courant", 0.2), t_paper / t_rayleigh, "paper")
        self.sim = Simulation(position=pos, tangential=self.prep_tangential, **self._sim_args)
        from ..contact.params import resolve

        self.shear_friction = resolve(self.interactions, self.particle_material, self.particle_material).friction
        from ..watchdog import MIN_STEPS_PER_CONTACT

        self.shear_min_steps = float(sim_t.get("min_steps_per_contact", MIN_STEPS_PER_CONTACT))
        self.shear_courant = sim_t.get("courant", 0.2)
        if self.shear_courant != "auto":
            self.shear_courant = float(self.shear_courant)
            # the shear phase's time step, checked against the stability limit before preparing
            self.sim.rayleigh_courant(self.shear_courant, rule=self.time_step_rule)
        self.mean_diameter = float(2 * radius.mean())
        self.H0 = None
        self.shear_speed = None
        self.u = 0.0
        self.phase = "deposition"
        self.results = {}
        self._prev = None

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
        zp, u = self.lower_height, self.u
        inside_y = (y > -tol) & (y < self.width + tol)
        lower = (z <= zp) & (x > -tol) & (x < self.length + tol)
        upper = (z > zp) & (x > u - tol) & (x < self.length + u + tol) & (z < self.cap_height() + tol)
        return int(np.count_nonzero(~(inside_y & (lower | upper) & (z > -tol))))

    def extra(self, sim):
        """The shear time series for the writer (NaN where a quantity is not yet defined)."""
        f_st, f_sb, terms = self.formula5()
        load = self.cap_load()
        sigma = load / self.area
        out = {f"formula5_{k}": v for k, v in terms.items()}
        out.update(shear_force_upper=f_st, shear_force_lower=f_sb, normal_force=load,
                   normal_stress=sigma, shear_stress=f_sb / self.area, shear_stress_upper=f_st / self.area,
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
            out["inertial_number"] = gdot * self.mean_diameter * math.sqrt(self.density / max(sigma, 1e-30)) if sigma > 0 else math.nan
        else:
            for k in ("shear_displacement", "shear_strain", "cap_displacement", "vertical_strain", "inertial_number"):
                out[k] = math.nan
        if out["escaped_particles"]:
            raise SimulationError(f"{out['escaped_particles']} particle(s) escaped from the shear box at "
                                  f"t = {sim.time:.6g} s (step {sim.step}, phase {self.phase})", step=sim.step)
        return out

    # ---------------------------------------------------------------- phases
    def deposit(self, writer=None, progress=True):
        sim, pr = self.sim, self.protocol
        self.phase = "deposition"
        if self.prep_friction is not None:
            sim.set_friction(self.particle_material, self.particle_material, float(self.prep_friction))
        g = float(np.linalg.norm(sim.gravity)) or 9.81
        t_fall = math.sqrt(2.0 * self.top / g)
        t_max = float(pr.get("max_deposition_time", 6.0 * t_fall + 0.1))
        ratio = float(pr["deposition_kinetic_ratio"])
        # settled: the kinetic energy is a small fraction of what lifting every sphere by one
        # diameter would cost (the elastic energy under gravity alone is too small a yardstick)
        lift = float(np.sum(sim.P.mass)) * g * self.mean_diameter

        def settled(s):
            # translational kinetic energy only: a frictionless sphere keeps a free spin that
            # never decays and does not move the packing
            ek = s.energies()[E_KT]
            return s.time > 1.5 * t_fall and ek < ratio * lift

        steps = max(1, int(t_max / sim.dt))
        run_phase(sim, writer, steps=steps, sample_every=max(1, steps // pr["samples"]), frames=1,
                  phase="deposition", stop=settled, extra=self.extra, progress=progress,
                  desc="deposition")
        self.results["deposition_time"] = sim.time

    def consolidate(self, writer=None, progress=True):
        sim, pr = self.sim, self.protocol
        self.phase = "consolidation"
        P = sim.P
        zmax = float(np.max(P.position[:, 2] + P.radius))
        cap = sim.wall_index["top"]
        center = sim.W.center[cap].copy()
        center[2] = zmax + 0.25 * float(P.radius.max())
        sim.move_wall("top", center)
        target = self.normal_stress * self.area
        sim.set_wall_servo("top", target, relax=pr["servo_relax"], max_speed=pr["servo_max_speed"])
        tol = float(pr["consolidation_tolerance"])
        ratio = float(pr["kinetic_ratio"])
        state = {"ok": 0}

        def done(s):
            e = s.energies()
            ek = e[E_KT]     # free spins of frictionless spheres never decay
            load = self.cap_load()
            good = abs(load - target) <= tol * target and ek < ratio * max(e[E_N], 1e-300)
            state["ok"] = state["ok"] + 1 if good else 0
            return state["ok"] >= 5
        # an upper bound from the settling of a column: many wave transits
        t_max = float(pr.get("max_consolidation_time", 0.5))
        steps = max(1, int(t_max / sim.dt))
        run_phase(sim, writer, steps=steps, sample_every=max(1, min(steps // pr["samples"], int(2e-4 / sim.dt) + 1)),
                  frames=1, phase="consolidation", stop=done, extra=self.extra, progress=progress,
                  desc="consolidation")
        if state["ok"] < 5:
            raise SimulationError(f"consolidation did not converge within {t_max} s: cap load "
                                  f"{self.cap_load():.4g} N vs target {target:.4g} N; raise "
                                  "protocol.max_consolidation_time or check the servo", step=sim.step)
        self._measure_sample()

    def _measure_sample(self):
        sim = self.sim
        self.H0 = self.cap_height() - 0.0
        porosity = 1.0 - self.solid_volume / (self.area * self.H0)
        e = sim.energies()
        n = sim.P.position.shape[0]
        z = 2.0 * e["contacts"] / n
        z_mech = (2.0 * e["contacts"] + e["wall_contacts"]) / n
        self.results.update(sample_height_H0=self.H0, porosity=porosity, coordination_number=z,
                            coordination_number_with_walls=z_mech,
                            consolidation_time=sim.time - self.results.get("deposition_time", 0.0),
                            normal_stress_measured=self.cap_load() / self.area)
        self.log(f"consolidated: H0 = {self.H0 * 1e3:.3f} mm, porosity {porosity:.4f}, coordination "
                 f"number {z:.3f} ({z_mech:.3f} with walls), sigma_n = {self.cap_load() / self.area / 1e3:.2f} kPa")

    def switch_model(self, tangential, writer=None):
        """Continue the run with another tangential model (checkpoint, rebuild, restore).

        The state, the contact history shared by both models and the cumulative ledger carry
        over, so the time series stay continuous across the switch.
        """
        from ..solver import Simulation, checkpoint, restore

        old = self.sim
        if old.requested_tangential == tangential:
            return
        ck = checkpoint(old)
        new = Simulation(position=ck["position"], tangential=tangential, check_state=False, **self._sim_args)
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

    def shear(self, writer=None, progress=True):
        if self.H0 is None:
            raise RuntimeError("shear() needs a consolidated sample")
        self.switch_model(self.shear_tangential, writer)
        sim, pr = self.sim, self.protocol
        sim.min_steps_per_contact = self.shear_min_steps
        sim.set_time_step(courant=self.shear_courant, rule=self.time_step_rule)
        imax = float(pr["max_inertial_number"])
        rate_max = imax / (self.mean_diameter * math.sqrt(self.density / self.normal_stress))
        v_default = rate_max * self.H0
        v = float(pr.get("shear_speed", v_default))
        if not v > 0:
            raise SceneError(f"protocol.shear_speed = {v!r}: must be positive [m/s]")
        self.shear_speed = v
        inertial = v / self.H0 * self.mean_diameter * math.sqrt(self.density / self.normal_stress)
        self.results.update(shear_speed=v, inertial_number=inertial)
        if inertial > imax * 1.0000001:
            self.log(f"warning: shear speed {v:.3g} m/s gives inertial number {inertial:.2e} > {imax:.0e}")
        if self.prep_friction is not None:
            sim.set_friction(self.particle_material, self.particle_material, self.shear_friction)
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
        sim.set_wall_servo("top", self.normal_stress * self.area, relax=pr["servo_relax"],
                           max_speed=pr["servo_max_speed"], in_plane_velocity=(v, 0.0, 0.0))
        duration = self.target_displacement / v
        # enough steps to reach the target (rounding down would stop one step short of it)
        steps = max(1, int(np.ceil(duration / sim.dt * (1.0 - 1e-12))))
        n_samples = int(pr["shear_samples"])
        box = self
        self.log(f"shearing at {v * 1e3:.4g} mm/s (inertial number {inertial:.2e}) to u = "
                 f"{self.target_displacement * 1e3:.3g} mm: {steps} steps of {sim.time_step_text()}")
        old_extra = self.extra

        def extra(s):
            box.u = float(s.W.center[s.wall_index["upper_left"], 0]) - box.x0
            return old_extra(s)

        run_phase(sim, writer, steps=None if sim.auto_courant else steps, duration=duration,
                  sample_every=max(1, steps // n_samples), frames=int(pr["frames"]), phase="shear",
                  extra=extra, progress=progress, desc="shear")
        for name in UPPER_WALLS:
            sim.fix_wall(name)

    # ---------------------------------------------------------------- summary
    def summarize(self, ds_or_rows=None):
        """Peak and residual values, servo accuracy, closure over the shear phase."""
        return self.results


SHEAR_ONLY = {
    "protocol": ("shear_speed", "target_displacement", "shear_samples", "frames", "max_inertial_number"),
    "simulation": ("courant", "time_step_rule", "threads"),
    "scene": ("title", "description"),
    "model": ("tangential",),   # the sample is prepared with sample.preparation_tangential
}


def preparation_key(scene) -> str:
    """A hash of every setting that shapes the prepared (consolidated) sample.

    Shear-only settings (speed, displacement, output, shear-phase Courant number, threads, the
    tangential model used for shearing) are left out. If ``sample.preparation_friction`` is set, preparation does not depend on the
    sphere-sphere friction used for shearing, so that friction is left out too: one prepared
    sample then seeds a whole friction sweep.
    """
    import copy
    import hashlib

    d = copy.deepcopy(scene.data)
    d.pop("output", None)
    for table, keys in SHEAR_ONLY.items():
        for k in keys:
            d.get(table, {}).pop(k, None)
    if d.get("sample", {}).get("preparation_friction") is not None:
        pm = d["shear_box"].get("particle_material", d["materials"][0]["name"])
        for it in d.get("interactions", []):
            if list(it.get("pair", [])) == [pm, pm]:
                it.pop("friction", None)
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def shear_attrs(box: ShearBox) -> dict:
    r = box.results
    attrs = {
        "box_length": box.length, "box_width": box.width, "box_height": box.top,
        "shear_plane_height": box.lower_height, "area_A0": box.area,
        "normal_stress_target": box.normal_stress, "target_displacement": box.target_displacement,
        "mean_diameter": box.mean_diameter, "rim_width": box.rim_width,
        "particle_material": box.particle_material, "wall_material": box.wall_material,
        "scene_kind": "shear_box",
    }
    if box.grading is not None:
        d, p = box.grading
        attrs["grading_diameter"] = d
        attrs["grading_percent_passing"] = p
        attrs["generated_percent_passing"] = mass_grading(2 * box.radius, d)
    for key in ("sample_height_H0", "porosity", "coordination_number", "coordination_number_with_walls",
                "shear_speed", "inertial_number", "normal_stress_measured"):
        if key in r:
            attrs[key] = r[key]
    if "shear_start_time" in r:
        attrs["shear_start_time"] = r["shear_start_time"]
    return attrs


def analyse(path_or_ds, residual_fraction=0.2):
    """Peak/residual stress ratio, dilation at peak, servo accuracy and closure of the shear phase."""
    from ..output import open_run, attr_list

    ds = open_run(path_or_ds)
    names = attr_list(ds, "phase_names")
    shear = ds["phase"].values == names.index("shear")
    if not shear.any():
        return {}
    s = ds.isel(time=np.flatnonzero(shear))
    ratio = s["stress_ratio"].values
    gamma = s["shear_strain"].values
    ev = s["vertical_strain"].values
    k = int(np.nanargmax(ratio))
    u = s["shear_displacement"].values
    tail = u >= (1 - residual_fraction) * np.nanmax(u)
    sigma = s["normal_stress"].values
    target = float(ds.attrs["normal_stress_target"])
    f_st, f_sb = s["shear_force_upper"].values, s["shear_force_lower"].values
    peak_force = np.nanmax(np.abs(f_sb))
    # Formula 5 balance in quasi-static shearing: the start-up (the frame accelerating from
    # rest, the first 2 % of the displacement) is a real momentum change, F_st - F_sb = dPx/dt
    steady = u >= 0.02 * np.nanmax(u)
    # closure over the shear phase (relative to the work done on the particles by the walls)
    from ..ledger import DISSIPATION, TERMS, W_B, closure, variable

    t0 = np.flatnonzero(shear)[0]
    first = ds.isel(time=max(t0 - 1, 0))
    last = ds.isel(time=np.flatnonzero(shear)[-1])
    before = {t: float(first[variable(t)]) for t in TERMS}
    after = {t: float(last[variable(t)]) for t in TERMS}
    residual, _rel = closure(after, before)
    work = after[W_B] - before[W_B]
    d_diss = sum(after[t] - before[t] for t in DISSIPATION)
    return {
        "peak_stress_ratio": float(ratio[k]), "shear_strain_at_peak": float(gamma[k]),
        "vertical_strain_at_peak": float(ev[k]), "displacement_at_peak": float(u[k]),
        "residual_stress_ratio": float(np.nanmean(ratio[tail])),
        "final_vertical_strain": float(ev[-1]),
        "servo_max_deviation": float(np.nanmax(np.abs(sigma - target)) / target),
        "formula5_max_mismatch": (float(np.nanmax(np.abs(f_st - f_sb)[steady])) / peak_force
                                  if peak_force > 0 and steady.any() else math.nan),
        # the same at 95 % of the samples: single rearrangements (a real momentum change of a
        # small box, F_st - F_sb = dPx/dt) set the maxima; these say whether it shears
        # quasi-statically the rest of the time
        "servo_p95_deviation": float(np.nanpercentile(np.abs(sigma - target), 95) / target),
        "formula5_p95_mismatch": (float(np.nanpercentile(np.abs(f_st - f_sb)[steady], 95)) / peak_force
                                  if peak_force > 0 and steady.any() else math.nan),
        "formula5_startup_mismatch": float(np.nanmax(np.abs(f_st - f_sb)) / peak_force) if peak_force > 0 else math.nan,
        "shear_work": work, "shear_dissipation": d_diss,
        "shear_closure_residual": residual,
        "shear_closure_relative_to_work": abs(residual) / abs(work) if work else math.nan,
        "shear_closure_relative_to_dissipation": abs(residual) / d_diss if d_diss else math.nan,
        "max_inertial_number": float(np.nanmax(s["inertial_number"].values)),
    }


def accuracy_warnings(summary, sim, closure=1e-2, servo=0.02, balance=0.02, inertial=1e-3, events=5.0):
    """Plain-language warnings when a finished run's numbers cannot be trusted.

    The servo and the Formula 5 balance are judged at 95 % of the shear samples against
    ``servo`` and ``balance``, and at every sample against ``events`` times those: a single
    rearrangement of a small sample is a real, brief momentum change, not a dynamic test."""
    out = []
    c = summary.get("shear_closure_relative_to_work", 0.0)
    if c == c and c > closure:
        out.append(f"the shear-phase closure residual is {c:.2e} of the boundary work (> {closure:.0e}): "
                   f"the time step {sim.dt:.3e} s (C = {sim.courant_in_rule:.3g}) is too coarse for this load; "
                   "reduce simulation.courant")
    d95, d = summary.get("servo_p95_deviation", 0.0), summary.get("servo_max_deviation", 0.0)
    if (d95 == d95 and d95 > servo) or (d == d and d > events * servo):
        out.append(f"the cap held sigma_n within {d95:.1%} at 95 % of the samples and {d:.1%} at worst "
                   f"(> {servo:.0%} / {events * servo:.0%}): the sample response is too dynamic for the servo; "
                   "reduce the shear speed or the Courant number")
    f95, f = summary.get("formula5_p95_mismatch", 0.0), summary.get("formula5_max_mismatch", 0.0)
    if (f95 == f95 and f95 > balance) or (f == f and f > events * balance):
        out.append(f"F_st and F_sb differ by {f95:.1%} of the peak shear force at 95 % of the samples and by "
                   f"{f:.1%} at worst (> {balance:.0%} / {events * balance:.0%}): the test is not "
                   "quasi-static; reduce the shear speed or the Courant number")
    i = summary.get("max_inertial_number", 0.0)
    if i == i and i > 1.2 * inertial:
        out.append(f"the inertial number reached {i:.2e} (> {inertial:.0e}): not quasi-static")
    return out


def run_shear_test(scene, output, *, progress=True, threads=None, log=print, from_checkpoint=None):
    """Prepare, consolidate and shear; write ``output``; return the summary dict.

    The consolidated state is stored in the dataset (group ``checkpoint``, with the
    preparation key). ``from_checkpoint`` names a dataset holding one: preparation is then
    skipped and the run starts at shearing from that sample (its key must match this scene's).
    """
    from ..api import describe
    from ..output import read_checkpoint
    from ..solver import checkpoint, restore

    from ..checks import output_file

    t_start = _time.perf_counter()
    output_file(output, inputs=[scene.source, from_checkpoint])     # before the compile
    ck = read_checkpoint(from_checkpoint) if from_checkpoint is not None else None
    box = ShearBox(scene, threads=threads, log=log)
    sim = box.sim
    key = preparation_key(scene)
    log(describe(sim))
    log(f"shear box {box.length * 1e3:.4g} x {box.width * 1e3:.4g} mm, shear plane at "
        f"{box.lower_height * 1e3:.4g} mm, {sim.P.position.shape[0]} spheres (mean d = "
        f"{box.mean_diameter * 1e3:.4g} mm), sigma_n = {box.normal_stress / 1e3:.4g} kPa")
    if ck is not None:
        if ck.get("preparation_key") != key:
            raise SceneError(f"{from_checkpoint}: its sample was prepared with other settings "
                             f"(key {ck.get('preparation_key')} vs this scene's {key}); a checkpoint "
                             "seeds only runs that differ in shear-phase settings")
    writer = RunWriter(output, sim, scene_toml=scene.text_with_overrides(), title=scene.title,
                       extra_time=SHEAR_TIME, phase_names=PHASES, contacts=scene.data["output"]["contacts"])
    status = "complete"
    try:
        writer.set_attrs(**shear_attrs(box), preparation_key=key)
        if ck is None:
            writer.sample("deposition", box.extra(sim))
            writer.frame("deposition")
            box.deposit(writer, progress)
            box.consolidate(writer, progress)
            box.results["shear_start_time"] = sim.time
            writer.write_checkpoint(checkpoint(sim), preparation_key=key,
                                    **{k: v for k, v in box.results.items() if isinstance(v, float)})
        else:
            restore(sim, ck)
            box.phase = "consolidation"
            for k in ("sample_height_H0", "porosity", "coordination_number", "coordination_number_with_walls",
                      "deposition_time", "consolidation_time", "normal_stress_measured", "shear_start_time"):
                if k in ck:
                    box.results[k] = float(ck[k])
            box.H0 = box.results["sample_height_H0"]
            sim._time_base = float(ck["time"])
            sim._step_base = sim.step
            writer.set_attrs(seeded_from=portable_path(from_checkpoint))
            log(f"sample from checkpoint {from_checkpoint}: H0 = {box.H0 * 1e3:.3f} mm, porosity "
                f"{box.results['porosity']:.4f}")
            writer.sample("consolidation", box.extra(sim))
            writer.frame("consolidation")
        writer.set_attrs(**shear_attrs(box))
        t_shear = _time.perf_counter()
        box.shear(writer, progress)
        box.results["shear_seconds"] = _time.perf_counter() - t_shear
        # the summary goes into the dataset before it is closed (one consolidation, no rewrite)
        summary = dict(box.results)
        writer.set_attrs(**shear_attrs(box))
        summary.update(analyse(writer.time_series()))
        summary["wall_seconds"] = _time.perf_counter() - t_start
        sim = box.sim
        summary["solver_seconds"] = sim.wall_seconds
        summary["compile_seconds"] = sim.compile_seconds
        summary["steps"] = sim.step
        summary["tangential_model"] = sim.requested_tangential
        summary["warnings"] = accuracy_warnings(summary, sim) + list(sim.warnings)
        writer.set_attrs(summary=json.dumps(summary))
    except KeyboardInterrupt as exc:
        status = f"{getattr(exc, 'verb', 'interrupted')} at step {box.sim.step} (phase {box.phase})"
        raise
    except Exception as exc:
        status = f"failed in phase {box.phase}: {type(exc).__name__}: {exc}"
        exc.during_run = True            # an error of the run, not of its input (exit status 3)
        raise
    finally:
        writer.set_attrs(**shear_attrs(box))
        writer.close(status)
    for w in summary["warnings"]:
        if w not in sim.warnings:
            log(f"warning: {w}")
    log("summary: peak stress ratio {peak_stress_ratio:.4f} at gamma = {shear_strain_at_peak:.4f} "
        "(vertical strain {vertical_strain_at_peak:+.4f}); residual {residual_stress_ratio:.4f}; "
        "dilation at end {final_vertical_strain:+.4f}; servo within {servo_p95_deviation:.2%} "
        "(95 % of samples; {servo_max_deviation:.2%} at worst); F_st vs F_sb within "
        "{formula5_p95_mismatch:.2%} of peak (95 %; {formula5_max_mismatch:.2%} at worst); shear-phase closure residual "
        "{shear_closure_relative_to_work:.2e} of the boundary work; wall time {wall_seconds:.1f} s".format(**summary))
    return summary
