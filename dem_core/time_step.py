"""The time step of a ``Simulation``: its two rules (Rayleigh, dt = C min T_R; the paper's
Formula 4, dt = C min sqrt(m/Kn)), the conversions between a rule's Courant number and the
Rayleigh one the solver uses, the change of dt between phases, and the speed watchdog's bound
that follows from dt, the reference times and the one Courant check.

Time step, two rules (``simulation.time_step_rule``), each with its own Courant number C:

- ``"rayleigh"`` (the default): dt = C * min_i T_R,i with the Rayleigh time
  T_R = pi R sqrt(rho/G)/(0.1631 nu + 0.8766) (``materials.rayleigh_time``). The usual
  dimensionally sound choice for Hertz contacts (Thornton; Li, Xu & Thornton 2005; EDEM and PFC
  use it): it depends on the material and size only and bounds the period of the stiffest
  contact mode in dense packings at moderate loads. C = 1 is the accepted upper limit of
  stability; grainlab refuses a time step above one Rayleigh time.
- ``"paper"``: the paper's Formula 4 as written, dt = C * min_i sqrt(m_i / Kn_i), with m_i the
  mass of particle i and Kn_i = 4/3 E* sqrt(R*) of Formula 1 for a contact of i with a particle
  like itself (E* of its material with itself, R* = R_i / 2). Kn has units N/m^1.5, so the
  square root is not a time; it is evaluated literally, the SI number of Kn taken as if it were
  N/m. For chrome-steel spheres of R = 0.992 mm it is 9.9e-8 s = 0.093 T_R: the paper's C = 1.0
  is a Rayleigh C of 0.093 and its C = 0.1 one of 0.0093.

Every Courant number a scene gives (``simulation.courant``, ``simulation.max_courant``, the
shear box's ``protocol.preparation_courant``) is read in the scene's rule; the solver keeps the
Rayleigh C internally and every dataset and report states C in both definitions.
"""
from __future__ import annotations

import math

import numpy as np

from . import watchdog as wd
from .errors import SceneError

COURANT_LIMIT = 1.0
# the Courant number of a scene that gives none (simulation.courant), in the scene's rule
DEFAULT_COURANT = 0.2


class TimeStepping:
    """The time-step part of ``Simulation`` (a mixin: it reads and sets the run's ``dt``,
    ``courant``, ``step`` and time base)."""

    def _init_time_step(self, courant, dt, max_courant, min_steps_per_contact, time_step_rule,
                        radius, particle_materials) -> None:
        """The reference times, the rule, the watchdog's bounds and the first time step."""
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
        read (``check_courant``).

        Safe at any step boundary: velocity Verlet carries only v(n) and F(n) from one step
        to the next, and the ledger's trapezoid of [n, n+1] uses the dt of that step.
        """
        if rule is not None:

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
        "rayleigh", min sqrt(m/Kn) / min T_R for "paper" (0.093 for steel spheres; ``reference_times``)."""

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


TIME_STEP_RULES = ("rayleigh", "paper")


def check_time_step_rule(rule) -> str:
    """The name of a time-step rule (``TIME_STEP_RULES``)."""
    from .errors import SceneError

    if rule not in TIME_STEP_RULES:
        raise SceneError(f"simulation.time_step_rule = {rule!r}: expected one of {TIME_STEP_RULES} "
                         "(rayleigh: dt = C min T_R; paper: the paper's Formula 4, dt = C min sqrt(m/Kn))")
    return rule


def check_courant(courant, scale=1.0, rule="rayleigh", key="simulation.courant") -> None:
    """A positive Courant number whose time step is at most one Rayleigh time, or "auto" (the
    time-step rule of ``dem_core.watchdog``).

    ``scale`` is the rule's reference time in Rayleigh times (1 for the Rayleigh rule, about
    0.093 for the paper's Formula 4 on steel spheres), so the limit is ``courant * scale <= 1``;
    ``scale=None`` checks the sign only (the rule's time is not known yet).
    """
    from .errors import SceneError

    if courant == "auto":
        return
    if not (isinstance(courant, (int, float)) and not isinstance(courant, bool)
            and math.isfinite(courant) and courant > 0):
        raise SceneError(f"{key} = {courant!r}: must be a positive number")
    if scale is not None and courant * scale > COURANT_LIMIT * (1.0 + 1e-12):
        if rule == "rayleigh":
            raise SceneError(
                f"{key} = {courant!r} exceeds the stability limit {COURANT_LIMIT}: "
                "the time step may not exceed the Rayleigh time of the smallest particle")
        raise SceneError(
            f"{key} = {courant!r} (time_step_rule = {rule!r}) exceeds the stability limit: its "
            f"time step is {courant * scale:.3g} Rayleigh times of the smallest particle (at most "
            f"{COURANT_LIMIT:g}, i.e. C <= {COURANT_LIMIT / scale:.3g} in this rule)")


def paper_times(radius: np.ndarray, density: np.ndarray, e_self: np.ndarray) -> np.ndarray:
    """sqrt(m_i / Kn_i) of the paper's Formula 4, evaluated literally in SI [s as if N/m].

    m_i = 4/3 pi R_i^3 rho_i; Kn_i = 4/3 E*_ii sqrt(R_i / 2), the Formula-1 coefficient of a
    contact of particle i with a particle like itself (``e_self``: E* of its material with
    itself [Pa]).
    """
    mass = density * 4.0 / 3.0 * math.pi * radius ** 3
    kn = 4.0 / 3.0 * e_self * np.sqrt(0.5 * radius)
    return np.sqrt(mass / kn)


def reference_times(radius, materials) -> tuple:
    """(min Rayleigh time, min sqrt(m/Kn) of Formula 4) [s] of spheres of ``radius`` made of
    ``materials`` (one ``Material`` per sphere, or one for all): the reference times of the two
    time-step rules, shared by the solver and the scene checks that run before it is built."""
    from .materials import effective_modulus

    radius = np.asarray(radius, dtype=np.float64)
    mats = list(materials) if isinstance(materials, (list, tuple)) else [materials] * radius.size
    density = np.array([m.density for m in mats])
    shear = np.array([m.shear_modulus for m in mats])
    nu = np.array([m.poisson_ratio for m in mats])
    e_self = np.array([effective_modulus(m, m) for m in mats])
    return (float(np.min(rayleigh_times(radius, density, shear, nu))),
            float(np.min(paper_times(radius, density, e_self))))


def rayleigh_times(radius: np.ndarray, density: np.ndarray, shear_modulus: np.ndarray,
                   poisson: np.ndarray) -> np.ndarray:
    return math.pi * radius * np.sqrt(density / shear_modulus) / (0.1631 * poisson + 0.8766)
