"""The direct shear box as a scene (ASTM D3080 style; docs/model.md sections 8-9, paper section 4):
what the box is, read and checked from a ``Scene`` of kind ``shear_box``. The protocol that
drives a solver through the test's phases is ``dem_core.protocols.shear_test``.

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

``ShearBox(scene)`` checks every box, sample and protocol setting (the shear phase's too, so a
bad value stops the run before a preparation it would waste), draws the sphere sizes and the
random placement in a column (the upper frame is tall enough to hold it), and builds the walls
and the solver's arguments. ``preparation_key(scene)`` hashes what shapes the prepared sample.
"""
from __future__ import annotations

import copy
import hashlib
import json

import numpy as np

from ..errors import SceneError
from ..walls import Wall
from .sample import random_placement, sample_diameters, validate_grading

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
    # the cap's speed limit while it comes down onto the sample, until its load reaches
    # servo_approach_load of the target (then servo_max_speed holds)
    "servo_approach_speed": 0.25,
    "servo_approach_load": 0.1,
    "samples": 300,
    "shear_samples": 1000,
    "frames": 12,
}
POSITIVE_PROTOCOL = ("max_inertial_number", "consolidation_tolerance", "kinetic_ratio",
                     "deposition_kinetic_ratio", "servo_relax", "servo_max_speed", "servo_approach_speed",
                     "servo_approach_load",
                     "preparation_min_steps_per_contact", "max_deposition_time", "max_consolidation_time")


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
    """A shear box read from a ``Scene`` of kind ``shear_box``: its geometry, its sample (sizes
    and placement), its walls and interactions, the protocol settings and the solver arguments.
    Nothing here steps a solver (``protocols.shear_test.ShearTest`` does)."""

    def __init__(self, scene):
        self.scene = scene
        d = scene.data
        self.protocol = dict(PROTOCOL_DEFAULTS, **d["protocol"])
        self._read_materials(d["shear_box"])
        self._read_sample(d["sample"], seed=int(d["sample"].get("seed", d["simulation"].get("seed", 0))))
        self._read_protocol_and_time_steps(d["simulation"])
        self._read_geometry(d["shear_box"])
        self._build(d)

    # ---------------------------------------------------------------- reading and checking
    def _read_materials(self, box):
        for key in ("length", "width"):
            if not (box.get(key, 0) > 0):
                raise SceneError(f"shear_box.{key} = {box.get(key)!r}: required, a positive length [m]")
        self.length = float(box["length"])
        self.width = float(box["width"])
        self.area = self.length * self.width
        self.materials = self.scene.materials()
        names = [m.name for m in self.materials]
        self.particle_material = box.get("particle_material", names[0])
        self.wall_material = box.get("wall_material", names[-1])
        for key, val in (("particle_material", self.particle_material), ("wall_material", self.wall_material)):
            if val not in names:
                raise SceneError(f"shear_box.{key} = {val!r}: unknown material; known: {names}")
        self.particle_mat = self.materials[names.index(self.particle_material)]
        self.particle_mat.validate("materials", for_particles=True)    # before its time scales
        self.density = self.particle_mat.density

    def _read_sample(self, smp, seed):
        if "count" not in smp or smp["count"] < 1:
            raise SceneError("sample.count: required, the number of spheres (>= 1)")
        n = int(smp["count"])
        from ..checks import check_memory

        check_memory(n, "sample.count")
        self.seed = seed
        if ("radius" in smp) == ("grading" in smp):
            raise SceneError("sample: give exactly one of radius (mono-disperse) or grading (poly-disperse)")
        if "radius" in smp:
            if not smp["radius"] > 0:
                raise SceneError(f"sample.radius = {smp['radius']!r}: must be positive [m]")
            self.radius = np.full(n, float(smp["radius"]))
            self.grading = None
        else:
            self.grading = validate_grading(smp["grading"])
            self.radius = 0.5 * sample_diameters(smp["grading"], n, seed=seed)
        self.solid_volume = float(np.sum(4.0 / 3.0 * np.pi * self.radius ** 3))
        self.mean_diameter = float(2 * self.radius.mean())
        self.column_fill = float(smp.get("column_fill", 0.3))
        if not (0.05 <= self.column_fill <= 0.35):
            raise SceneError(f"sample.column_fill = {self.column_fill!r}: the solid fraction of the placement "
                             "column must lie in [0.05, 0.35]")
        self.prep_friction = smp.get("preparation_friction")
        self.prep_tangential = smp.get("preparation_tangential", "mindlin")

    def _read_protocol_and_time_steps(self, sim_t):
        """The protocol's numbers and both phases' Courant numbers, each checked once, here,
        against its rule's stability limit (``time_step.check_courant``) before anything runs.
        The preparation's Courant number is grainlab's own setting, always on the Rayleigh rule;
        ``simulation.courant`` is read in the scene's time-step rule."""
        from ..time_step import check_courant, check_time_step_rule, reference_times
        from ..watchdog import MIN_STEPS_PER_CONTACT

        pr = self.protocol
        if "shear_speed" in pr and not (isinstance(pr["shear_speed"], (int, float)) and pr["shear_speed"] > 0):
            raise SceneError(f"protocol.shear_speed = {pr['shear_speed']!r}: must be a positive speed [m/s]")
        for key in POSITIVE_PROTOCOL:
            if key in pr and not pr[key] > 0:
                raise SceneError(f"protocol.{key} = {pr[key]!r}: must be positive")
        if not pr["servo_approach_load"] <= 1:
            raise SceneError(f"protocol.servo_approach_load = {pr['servo_approach_load']!r}: a fraction "
                             "of the target load, in (0, 1]")
        for key in ("samples", "shear_samples", "frames"):
            if not pr[key] >= (0 if key == "frames" else 1):
                raise SceneError(f"protocol.{key} = {pr[key]!r}: must be >= {0 if key == 'frames' else 1}")
        if "normal_stress" not in pr or not pr["normal_stress"] > 0:
            raise SceneError("protocol.normal_stress: required, a positive stress [Pa]")
        self.normal_stress = float(pr["normal_stress"])
        self.time_step_rule = check_time_step_rule(sim_t.get("time_step_rule", "rayleigh"))
        t_rayleigh, t_paper = reference_times(self.radius, self.particle_mat)
        scale = 1.0 if self.time_step_rule == "rayleigh" else t_paper / t_rayleigh
        self.shear_courant = sim_t["courant"]
        check_courant(self.shear_courant, scale, self.time_step_rule)
        if self.shear_courant != "auto":
            self.shear_courant = float(self.shear_courant)
        check_courant(pr["preparation_courant"], key="protocol.preparation_courant")
        self.shear_min_steps = float(sim_t.get("min_steps_per_contact", MIN_STEPS_PER_CONTACT))

    def _read_geometry(self, box):
        rmax = float(self.radius.max())
        for key, size in (("length", self.length), ("width", self.width)):
            if size <= 2.0 * rmax:
                raise SceneError(f"shear_box.{key} = {size:.4g} m: narrower than the largest sphere "
                                 f"({2 * rmax:.4g} m across); the box must hold the sample")
        # the centres of the column's spheres keep a radius from every wall: fill that volume
        column = self.solid_volume / (self.column_fill * (self.length - 2 * rmax) * (self.width - 2 * rmax)) + 2 * rmax
        est_h0 = self.solid_volume / (0.62 * self.area)
        self.lower_height = float(box.get("lower_height", 0.5 * est_h0))
        target = float(self.protocol.get("target_displacement", 0.1 * self.length))
        if not (0 < target < 0.5 * self.length):
            raise SceneError(f"protocol.target_displacement = {target!r}: must lie in (0, L/2)")
        self.target_displacement = target
        self.rim_width = float(box.get("rim_width", target + 4 * rmax))
        if self.rim_width <= target:
            raise SceneError(f"shear_box.rim_width = {self.rim_width!r} must exceed the target displacement {target!r}")
        self.top = max(float(box.get("upper_height", 0.0)), column + 1.01 * rmax, self.lower_height + 4 * rmax)
        if not (0 < self.lower_height < self.top):
            raise SceneError(f"shear_box.lower_height = {self.lower_height!r}: must lie between 0 and the box "
                             f"top {self.top:.4g} m")

    # ---------------------------------------------------------------- what the solver gets
    def _build(self, d):
        from ..contact.params import Interaction, resolve

        rmax = float(self.radius.max())
        margin = 1.001 * rmax
        self.position = random_placement(self.radius, [0.0, 0.0, 0.0],
                                         [self.length, self.width, self.top - margin], seed=self.seed)
        self.walls = box_walls(self.length, self.width, self.lower_height, self.top, self.rim_width,
                               self.wall_material)
        self.interactions = self.scene.interactions()
        base = resolve(self.interactions, self.particle_material, self.particle_material)
        self.shear_friction = base.friction
        its = list(self.interactions)
        if self.prep_friction is not None:
            its.append(Interaction(pair=(self.particle_material, self.particle_material),
                                   friction=max(base.friction, float(self.prep_friction)),
                                   rolling_friction=base.rolling_friction, restitution=base.restitution,
                                   normal_damping=base.normal_damping,
                                   tangential_damping=base.tangential_damping))
        sim_t, model, watch = d["simulation"], d["model"], d["watchdog"]
        self.shear_tangential = model["tangential"]
        lo = [-self.rim_width - 2 * rmax, -2 * rmax, -2 * rmax]
        hi = [self.length + self.rim_width + 2 * rmax, self.width + 2 * rmax, self.top + 2 * rmax]
        self.threads = sim_t["threads"]
        from ..cuda import scene_device

        self.simulation_args = dict(
            radius=self.radius, particle_material=self.particle_material, materials=self.materials,
            walls=self.walls, interactions=its, ledger=model["ledger"],
            particle_energy=model["particle_energy"], coulomb_limit=model["coulomb_limit"],
            courant=self.protocol["preparation_courant"], gravity=sim_t["gravity"], skin=sim_t.get("skin"),
            max_overlap_ratio=watch["max_overlap_ratio"], max_speed=watch.get("max_speed"),
            max_energy_growth=watch.get("max_energy_growth"), energy_warning=watch.get("energy_warning"),
            max_courant=sim_t.get("max_courant"), device=scene_device(sim_t),
            min_steps_per_contact=self.protocol["preparation_min_steps_per_contact"], domain=(lo, hi))


SHEAR_ONLY = {
    "protocol": ("shear_speed", "target_displacement", "shear_samples", "frames", "max_inertial_number"),
    "simulation": ("courant", "time_step_rule", "threads"),
    "scene": ("title", "description"),
    "model": ("tangential",),   # the sample is prepared with sample.preparation_tangential
}


def preparation_key(scene) -> str:
    """A hash of every setting that shapes the prepared (consolidated) sample.

    Shear-only settings (speed, displacement, output, shear-phase Courant number, threads, the
    tangential model used for shearing) are left out. If ``sample.preparation_friction`` is set,
    preparation does not depend on the sphere-sphere friction used for shearing, so that friction
    is left out too: one prepared sample then seeds a whole friction sweep.
    """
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
