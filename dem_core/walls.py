"""Finite planar rectangular walls: fixed, prescribed velocity, or servo-controlled.

A wall is a rectangle with a centre, a unit normal pointing into the sample, a first in-plane
axis and half-extents along that axis and along normal x axis. Spheres touch the nearest point
of the rectangle, edges included, and only from the sample side. A wall has its own material
(``rigid`` for infinite stiffness) and meets each particle material through the interaction
table (friction, damping). A servo wall moves along its normal to hold a target normal force
(or a stress times its loaded area).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SceneError

MOTION_MODES = {"fixed": 0, "velocity": 1, "servo": 2}


@dataclass
class Wall:
    name: str
    center: tuple
    normal: tuple
    axis: tuple
    half_extents: tuple
    material: str = "rigid"
    motion: str = "fixed"
    velocity: tuple = (0.0, 0.0, 0.0)
    target_force: float | None = None
    target_stress: float | None = None
    area: float | None = None
    servo_relax: float = 0.02
    servo_max_speed: float = 0.1
    group: str = ""

    def axes(self):
        """Unit normal, first and second in-plane axes (float64 arrays), validated."""
        where = f"walls.{self.name}"
        n = _unit(self.normal, f"{where}.normal")
        a1 = np.asarray(self.axis, dtype=np.float64)
        if a1.shape != (3,) or not np.all(np.isfinite(a1)):
            raise SceneError(f"{where}.axis = {self.axis!r}: expected three finite numbers")
        a1 = a1 - np.dot(a1, n) * n
        if np.linalg.norm(a1) < 1e-12:
            raise SceneError(f"{where}.axis = {self.axis!r}: must not be parallel to the normal")
        a1 = a1 / np.linalg.norm(a1)
        a2 = np.cross(n, a1)
        return n, a1, a2

    @property
    def loaded_area(self) -> float:
        """Area [m^2] for a target stress: ``area`` if given, else the rectangle's."""
        if self.area is not None:
            return float(self.area)
        return 4.0 * float(self.half_extents[0]) * float(self.half_extents[1])

    def validate(self) -> None:
        where = f"walls.{self.name}"
        for key in ("center", "normal", "axis", "velocity", "half_extents"):
            value = getattr(self, key)
            size = 2 if key == "half_extents" else 3
            try:
                arr = np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                arr = None
            if arr is None or arr.shape != (size,):
                raise SceneError(f"{where}.{key} = {value!r}: expected {size} finite numbers")
        self.axes()
        c = np.asarray(self.center, dtype=np.float64)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise SceneError(f"{where}.center = {self.center!r}: expected three finite numbers [m]")
        h = np.asarray(self.half_extents, dtype=np.float64)
        if h.shape != (2,) or not np.all(np.isfinite(h)) or np.any(h <= 0):
            raise SceneError(f"{where}.half_extents = {self.half_extents!r}: expected two positive numbers [m]")
        if self.motion not in MOTION_MODES:
            raise SceneError(f"{where}.motion = {self.motion!r}: expected one of {sorted(MOTION_MODES)}")
        v = np.asarray(self.velocity, dtype=np.float64)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise SceneError(f"{where}.velocity = {self.velocity!r}: expected three finite numbers [m/s]")
        if self.motion == "servo":
            if (self.target_force is None) == (self.target_stress is None):
                raise SceneError(f"{where}: a servo wall needs exactly one of target_force [N] or target_stress [Pa]")
            target = self.target_force if self.target_force is not None else self.target_stress
            if not (math.isfinite(target) and target >= 0):
                raise SceneError(f"{where}: servo target {target!r} must be finite and >= 0")
            if not (0 < self.servo_relax <= 1):
                raise SceneError(f"{where}.servo_relax = {self.servo_relax!r}: must lie in (0, 1]")
            if not (self.servo_max_speed > 0):
                raise SceneError(f"{where}.servo_max_speed = {self.servo_max_speed!r}: must be > 0 [m/s]")

    def target(self) -> float:
        if self.target_force is not None:
            return float(self.target_force)
        if self.target_stress is not None:
            return float(self.target_stress) * self.loaded_area
        return 0.0


def _unit(v, where):
    a = np.asarray(v, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) == 0:
        raise SceneError(f"{where} = {v!r}: expected a non-zero 3-vector")
    return a / np.linalg.norm(a)


def box_walls(lower, upper, material="rigid", prefix="", group=""):
    """Six walls closing the box lower < x < upper, normals pointing inward."""
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    c = 0.5 * (lo + hi)
    h = 0.5 * (hi - lo)
    walls = []
    spec = [("x-", 0, +1), ("x+", 0, -1), ("y-", 1, +1), ("y+", 1, -1), ("z-", 2, +1), ("z+", 2, -1)]
    for name, axis, sign in spec:
        normal = np.zeros(3)
        normal[axis] = sign
        center = c.copy()
        center[axis] = lo[axis] if sign > 0 else hi[axis]
        others = [k for k in range(3) if k != axis]
        a1 = np.zeros(3)
        a1[others[0]] = 1.0
        a2 = np.cross(normal, a1)
        k2 = int(np.argmax(np.abs(a2)))
        walls.append(Wall(name=prefix + name, center=tuple(center), normal=tuple(normal),
                          axis=tuple(a1), half_extents=(h[others[0]], h[k2]),
                          material=material, group=group))
    return walls
