"""The wall controls of a ``Simulation`` (a mixin): prescribed velocity, fixed, servo, by name."""
from __future__ import annotations

import numpy as np

from .errors import SceneError
from .state import contiguous as _c
from .walls import MOTION_MODES


class WallControls:
    """Set a wall's motion between ``advance`` calls (``Simulation`` inherits these)."""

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
