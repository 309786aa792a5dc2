"""Particle-level benchmark scenes: two-sphere and sphere-on-wall impacts, a sphere at rest.

The scenes of Chung & Ooi (2011), "Benchmark tests for verifying discrete element modelling
codes at particle impact level", Granular Matter 13, 643-656, built directly as
``Simulation`` objects (SI units throughout):

* ``two_sphere_impact`` : two identical spheres approaching each other head on along x
  (Test 1),
* ``sphere_wall_impact`` : one sphere hitting the rigid plane z = 0 (normal +z) at a given
  speed and angle of incidence measured from the wall normal (Tests 2, 3 and 4),
* ``sphere_on_wall`` : a sphere resting on that plane under gravity at its static Hertz overlap,
  with a prescribed initial velocity and spin (the sliding and rolling-friction checks).

Every builder places the bodies so that the first touch happens ``gap_steps`` time steps after
t = 0 (never at t = 0, so the moment of first contact can be interpolated between two steps).
The time step is dt = C * T_R with T_R the Rayleigh time of the sphere
(``dem_core.integrate``); ``dt`` may be given instead of ``courant``.
"""
from __future__ import annotations

import math


from ..contact.params import Interaction
from ..materials import Material, effective_modulus, hertz_stiffness, rayleigh_time, sphere_mass
from ..solver import Simulation
from ..walls import Wall

# The materials of Chung & Ooi (2011), Table 1 (E [Pa], nu [1], rho [kg/m^3]).
GLASS = Material("glass", density=2800.0, young_modulus=48.0e9, poisson_ratio=0.20)
LIMESTONE = Material("limestone", density=2500.0, young_modulus=20.0e9, poisson_ratio=0.25)
AL_ALLOY = Material("al_alloy", density=2699.0, young_modulus=70.0e9, poisson_ratio=0.30)
MG_ALLOY = Material("mg_alloy", density=1800.0, young_modulus=40.0e9, poisson_ratio=0.35)
AL_OXIDE = Material("al_oxide", density=4000.0, young_modulus=380.0e9, poisson_ratio=0.23)
CAST_IRON = Material("cast_iron", density=7000.0, young_modulus=100.0e9, poisson_ratio=0.25)
RIGID_WALL = Material("rigid_wall", rigid=True)

MATERIALS = {m.name: m for m in (GLASS, LIMESTONE, AL_ALLOY, MG_ALLOY, AL_OXIDE, CAST_IRON)}

WALL_NAME = "floor"
WALL_HALF_EXTENT = 10.0   # [m]: the plane is a 20 m x 20 m rectangle, effectively unbounded


def material(name_or_material) -> Material:
    if isinstance(name_or_material, Material):
        return name_or_material
    return MATERIALS[name_or_material]


def time_step(mat: Material, radius: float, courant: float | None = None, dt: float | None = None) -> float:
    """The dt the solver will use: ``dt`` if given, else C * T_R of the sphere [s]."""
    if dt is not None:
        return float(dt)
    return float(courant) * rayleigh_time(radius, mat)


def floor_wall(mat_name: str = RIGID_WALL.name) -> Wall:
    """The plane z = 0 with normal +z (into the sample)."""
    h = WALL_HALF_EXTENT
    return Wall(WALL_NAME, center=(0.0, 0.0, 0.0), normal=(0.0, 0.0, 1.0), axis=(1.0, 0.0, 0.0),
                half_extents=(h, h), material=mat_name)


def two_sphere_impact(mat, radius: float, speed: float, *, courant: float = 0.05,
                      dt: float | None = None, interactions=(), gap_steps: float = 2.5,
                      tangential: str = "none", ledger: bool = True) -> Simulation:
    """Two identical spheres at x = -/+ (R + gap/2) moving at +/-``speed`` along x [m/s].

    The relative normal speed is 2 ``speed``; with no interaction given the contact is
    undamped and frictionless (Chung & Ooi Test 1). Particle 0 is the left sphere.
    """
    mat = material(mat)
    step = time_step(mat, radius, courant, dt)
    gap = gap_steps * 2.0 * speed * step
    x = radius + 0.5 * gap
    return Simulation(position=[[-x, 0.0, 0.0], [x, 0.0, 0.0]], radius=radius,
                      particle_material=mat.name, materials=[mat], interactions=list(interactions),
                      velocity=[[speed, 0.0, 0.0], [-speed, 0.0, 0.0]], tangential=tangential,
                      courant=courant if dt is None else None, dt=dt, gravity=(0.0, 0.0, 0.0),
                      ledger=ledger)


def sphere_wall_impact(mat, radius: float, speed: float, *, angle_deg: float = 0.0,
                       courant: float = 0.05, dt: float | None = None, interactions=(),
                       gap_steps: float = 2.5, tangential: str = "none", spin=(0.0, 0.0, 0.0),
                       gravity=(0.0, 0.0, 0.0), ledger: bool = True) -> Simulation:
    """A sphere hitting the rigid plane z = 0 at ``speed`` [m/s], ``angle_deg`` from the normal.

    The incident velocity is speed (sin theta, 0, -cos theta): the tangential motion is along +x,
    so a friction force spins the sphere about +y. ``interactions`` are those between the
    sphere's material and the wall material ``rigid_wall`` (and any other pair).
    """
    mat = material(mat)
    step = time_step(mat, radius, courant, dt)
    th = math.radians(angle_deg)
    vn = speed * math.cos(th)
    gap = gap_steps * vn * step
    return Simulation(position=[[0.0, 0.0, radius + gap]], radius=radius,
                      particle_material=mat.name, materials=[mat, RIGID_WALL],
                      walls=[floor_wall()], interactions=list(interactions),
                      velocity=[[speed * math.sin(th), 0.0, -vn]], spin=[list(spin)],
                      tangential=tangential, courant=courant if dt is None else None, dt=dt,
                      gravity=gravity, ledger=ledger)


def static_overlap(mat, radius: float, g: float = 9.81) -> float:
    """Overlap [m] at which the Hertz force of a sphere on the rigid plane carries its weight."""
    mat = material(mat)
    kn = hertz_stiffness(effective_modulus(mat, RIGID_WALL), radius)
    return (sphere_mass(radius, mat.density) * g / kn) ** (2.0 / 3.0)


def sphere_on_wall(mat, radius: float, *, velocity=(0.0, 0.0, 0.0), spin=(0.0, 0.0, 0.0),
                   courant: float = 0.05, dt: float | None = None, interactions=(),
                   tangential: str = "mindlin", g: float = 9.81, ledger: bool = True) -> Simulation:
    """A sphere resting on the plane z = 0 at its static overlap under gravity (0, 0, -g).

    The Hertz force balances the weight at t = 0, so the normal motion stays at rest (to
    round-off) and the normal contact force is m g throughout.
    """
    mat = material(mat)
    z = radius - static_overlap(mat, radius, g)
    return Simulation(position=[[0.0, 0.0, z]], radius=radius, particle_material=mat.name,
                      materials=[mat, RIGID_WALL], walls=[floor_wall()],
                      interactions=list(interactions), velocity=[list(velocity)], spin=[list(spin)],
                      tangential=tangential, courant=courant if dt is None else None, dt=dt,
                      gravity=(0.0, 0.0, -g), ledger=ledger)


def wall_interaction(mat, **kw) -> Interaction:
    """The interaction between a sphere material and the rigid wall."""
    return Interaction(pair=(material(mat).name, RIGID_WALL.name), **kw)
