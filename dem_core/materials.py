"""Materials and the effective (pair) properties of docs/model.md section 2.

Every quantity is SI: Young's modulus and shear modulus [Pa], density [kg/m^3], Poisson's ratio
[1], radii [m], masses [kg]. A wall may be ``rigid`` (infinite stiffness): its compliance term
(1 - nu^2)/E vanishes and the contact stiffness is set by the sphere alone.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from .errors import SceneError


@dataclass(frozen=True)
class Material:
    """An isotropic elastic material.

    Give ``young_modulus`` or ``shear_modulus`` (the other follows from G = E / (2 (1 + nu))).
    ``rigid=True`` marks a wall material of infinite stiffness (density and moduli unused).
    """

    name: str
    density: float = 0.0
    young_modulus: float = 0.0
    poisson_ratio: float = 0.25
    rigid: bool = False

    @classmethod
    def from_shear_modulus(cls, name, density, shear_modulus, poisson_ratio):
        return cls(name, density, 2.0 * shear_modulus * (1.0 + poisson_ratio), poisson_ratio)

    @property
    def shear_modulus(self) -> float:
        if self.rigid:
            return math.inf
        return self.young_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def compliance_normal(self) -> float:
        """(1 - nu^2) / E [1/Pa]; zero for a rigid material."""
        if self.rigid:
            return 0.0
        return (1.0 - self.poisson_ratio ** 2) / self.young_modulus

    @property
    def compliance_tangential(self) -> float:
        """(2 - nu) / G [1/Pa]; zero for a rigid material."""
        if self.rigid:
            return 0.0
        return (2.0 - self.poisson_ratio) / self.shear_modulus

    def validate(self, where: str = "material", for_particles: bool = True) -> None:
        name = f"{where} '{self.name}'"
        if not self.rigid or for_particles:
            if self.rigid:
                raise SceneError(f"{name}: rigid=true is allowed for wall materials only")
            if not (math.isfinite(self.young_modulus) and self.young_modulus > 0):
                raise SceneError(f"{name}.young_modulus = {self.young_modulus!r}: must be a positive finite number [Pa]")
            if not (math.isfinite(self.poisson_ratio) and -1.0 < self.poisson_ratio < 0.5):
                raise SceneError(f"{name}.poisson_ratio = {self.poisson_ratio!r}: must lie in (-1, 0.5)")
        if for_particles and not (math.isfinite(self.density) and self.density > 0):
            raise SceneError(f"{name}.density = {self.density!r}: must be a positive finite number [kg/m^3]")


def effective_modulus(a: Material, b: Material) -> float:
    """E* [Pa] with 1/E* = (1 - nu_a^2)/E_a + (1 - nu_b^2)/E_b."""
    c = a.compliance_normal + b.compliance_normal
    return math.inf if c == 0.0 else 1.0 / c


def effective_shear_modulus(a: Material, b: Material) -> float:
    """G* [Pa] with 1/G* = (2 - nu_a)/G_a + (2 - nu_b)/G_b (Mindlin; docs/model.md section 4)."""
    c = a.compliance_tangential + b.compliance_tangential
    return math.inf if c == 0.0 else 1.0 / c


def effective_radius(r_a: float, r_b: float | None) -> float:
    """R* [m]; a wall (``r_b=None``) gives R* = R_a."""
    return r_a if r_b is None else r_a * r_b / (r_a + r_b)


def effective_mass(m_a: float, m_b: float | None) -> float:
    """m* [kg]; a wall (``m_b=None``) gives m* = m_a."""
    return m_a if m_b is None else m_a * m_b / (m_a + m_b)


def sphere_mass(radius: float, density: float) -> float:
    return density * 4.0 / 3.0 * math.pi * radius ** 3


def hertz_stiffness(e_eff: float, r_eff: float) -> float:
    """Kn = 4/3 E* sqrt(R*) [N/m^1.5]."""
    return 4.0 / 3.0 * e_eff * math.sqrt(r_eff)


def rayleigh_time(radius: float, material: Material) -> float:
    """Rayleigh-wave time T_R = pi R sqrt(rho/G) / (0.1631 nu + 0.8766) [s].

    The time a Rayleigh surface wave takes to cross a sphere (Li, Xu & Thornton 2005); the time
    step of grainlab is dt = C * min over particles of T_R (see ``dem_core.integrate``).
    """
    nu = material.poisson_ratio
    return math.pi * radius * math.sqrt(material.density / material.shear_modulus) / (0.1631 * nu + 0.8766)


@dataclass(frozen=True)
class HertzImpact:
    """Closed-form undamped Hertz impact (docs/model.md section 10).

    max_overlap [m], max_force [N], contact_time [s] for relative normal speed v [m/s].
    """

    max_overlap: float
    max_force: float
    contact_time: float


def hertz_impact(m_eff: float, r_eff: float, e_eff: float, speed: float) -> HertzImpact:
    kn = hertz_stiffness(e_eff, r_eff)
    delta_max = (15.0 * m_eff * speed ** 2 / (16.0 * e_eff * math.sqrt(r_eff))) ** 0.4
    # t_c = 2 * 1.4716 * delta_max / v: the exact Hertz constant (2.94 delta/v), equal to
    # 2.868 (m*^2/(R* E*^2 v))^(1/5).
    t_c = 2.0 * _HERTZ_DURATION_INTEGRAL * delta_max / speed
    return HertzImpact(delta_max, kn * delta_max ** 1.5, t_c)


# integral_0^1 dx / sqrt(1 - x^(5/2)) = sqrt(pi) Gamma(7/5) / Gamma(9/10)
_HERTZ_DURATION_INTEGRAL = math.sqrt(math.pi) * math.gamma(1.4) / math.gamma(0.9)
