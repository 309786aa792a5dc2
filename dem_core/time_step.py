"""The time step of a ``Simulation``: its two rules (Rayleigh, dt = C min T_R; the paper's
Formula 4, dt = C min sqrt(m/Kn)), the conversions between a rule's Courant number and the
Rayleigh one the solver uses, the change of dt between phases, and the speed watchdog's bound
that follows from dt (see ``integrate`` for the reference times and the one Courant check).
"""
from __future__ import annotations

import math

from . import watchdog as wd
from .errors import SceneError


class TimeStepping:
    """The time-step part of ``Simulation`` (a mixin: it reads and sets the run's ``dt``,
    ``courant``, ``step`` and time base)."""

    def _init_time_step(self, courant, dt, max_courant, min_steps_per_contact, time_step_rule,
                        radius, particle_materials) -> None:
        """The reference times, the rule, the watchdog's bounds and the first time step."""
        from .integrate import check_courant, check_time_step_rule, reference_times
        from .inputs import positive

        self.rayleigh_time, self.paper_time = reference_times(radius, particle_materials)
        self.time_step_rule = check_time_step_rule(time_step_rule)
        self.min_steps_per_contact = positive("simulation.min_steps_per_contact", min_steps_per_contact,
                                              wd.MIN_STEPS_PER_CONTACT)
        # the auto rule's cap is a Rayleigh Courant number whatever the scene's rule
        self.max_courant = positive("simulation.max_courant", max_courant, wd.AUTO_MAX_COURANT)
        check_courant(self.max_courant, key="simulation.max_courant")
        self.auto_courant = dt is None and courant == "auto"
        if self.auto_courant:
            self.dt = self.max_courant * self.rayleigh_time      # set from the speeds once built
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
