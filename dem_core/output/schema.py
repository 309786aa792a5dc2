"""The dataset schema: every variable a run writes, name -> (dimensions, units, long_name,
dtype), the ledger's terms derived from the term table (``ledger.TABLE``).
"""
from __future__ import annotations

from ..ledger import LONG_NAME, PARTICLE_DISSIPATION, TERMS, WALL_DISSIPATION

F8, I4, I1 = "f8", "i4", "i1"

SCHEMA = {
    # ---- time series
    "time": (("time",), "s", "simulated time", F8),
    "step": (("time",), "1", "step number", "i8"),
    "phase": (("time",), "1", "phase index (see attribute phase_names)", I4),
    "time_step": (("time",), "s", "time step dt in use", F8),
    "courant_number": (("time",), "1", "Courant number C = dt / Rayleigh time in use", F8),
    "courant_number_paper": (("time",), "1", "the paper's Courant number dt / min sqrt(m/Kn) (Formula 4, literal SI)", F8),
    "closure_residual": (("time",), "J", "energy closure residual R = W_b - dE_state - D", F8),
    "closure_residual_relative": (("time",), "1",
                                  "|R| / energy exchanged (max of |W_b|, D, E_kinetic+elastic(0), |dE_p|, round-off)", F8),
    "max_approach_speed": (("time",), "m s-1",
                           "largest normal approach speed of any contact since the previous sample", F8),
    "steps_per_contact": (("time",), "1",
                          "time steps within the shortest Hertz contact at max_approach_speed (inf: no impact)", F8),
    "contacts": (("time",), "1", "number of particle-particle contacts", I4),
    "wall_contacts": (("time",), "1", "number of particle-wall contacts", I4),
    "sliding_contacts": (("time",), "1", "number of contacts at the Coulomb limit", I4),
    "max_overlap_ratio": (("time",), "1", "largest overlap divided by the smaller radius", F8),
    "momentum": (("time", "xyz"), "kg m s-1", "total linear momentum of the particles", F8),
    "wall_position": (("time", "wall", "xyz"), "m", "centre of each wall", F8),
    "wall_velocity": (("time", "wall", "xyz"), "m s-1", "velocity of each wall", F8),
    "wall_force": (("time", "wall", "xyz"), "N", "force the particles exert on each wall", F8),
    "wall_force_normal": (("time", "wall", "xyz"), "N",
                          "normal-contact part of the force the particles exert on each wall", F8),
    "wall_force_tangential": (("time", "wall", "xyz"), "N",
                              "tangential (friction) part of the force the particles exert on each wall", F8),
    "wall_work": (("time", "wall"), "J", "cumulative work done by each wall on the particles", F8),
    "wall_impulse": (("time", "wall", "xyz"), "N s", "cumulative impulse of each wall on the particles", F8),
    "wall_contact_count": (("time", "wall"), "1", "number of particles touching each wall", I4),
    # ---- static
    "radius": (("particle",), "m", "particle radius", F8),
    "mass": (("particle",), "kg", "particle mass", F8),
    "material": (("particle",), "1", "particle material index (see attribute material_names)", I4),
    "wall_normal": (("wall", "xyz"), "1", "unit normal of each wall, into the sample", F8),
    "wall_axis1": (("wall", "xyz"), "1", "first in-plane axis of each wall", F8),
    "wall_axis2": (("wall", "xyz"), "1", "second in-plane axis of each wall", F8),
    "wall_half_extents": (("wall", "two"), "m", "half-extents of each wall along its axes", F8),
    # the pair table the contact pass reads, material by material (names: material_name)
    "pair_friction": (("material_a", "material_b"), "1", "sliding friction coefficient mu of the pair", F8),
    "pair_rolling_friction": (("material_a", "material_b"), "m", "rolling friction mu_r of the pair", F8),
    "pair_damping_normal": (("material_a", "material_b"), "1",
                            "normal damping factor Dn of the pair (from its restitution coefficient)", F8),
    "pair_damping_tangential": (("material_a", "material_b"), "1",
                                "tangential damping factor Dt of the pair as the contact pass uses it (the "
                                "regularised Coulomb law borrows Dn where none is given)", F8),
    "pair_effective_modulus": (("material_a", "material_b"), "Pa", "effective Young's modulus E* of the pair", F8),
    "pair_effective_shear_modulus": (("material_a", "material_b"), "Pa",
                                     "effective shear modulus G* of the pair (Mindlin)", F8),
    # ---- frames
    "frame_time": (("frame",), "s", "simulated time of the frame", F8),
    "frame_step": (("frame",), "1", "step number of the frame", "i8"),
    "frame_phase": (("frame",), "1", "phase index of the frame", I4),
    "position": (("frame", "particle", "xyz"), "m", "particle centre", F8),
    "velocity": (("frame", "particle", "xyz"), "m s-1", "particle velocity", F8),
    "spin": (("frame", "particle", "xyz"), "rad s-1", "particle angular velocity", F8),
    "particle_kinetic_energy": (("frame", "particle"), "J", "kinetic energy of each particle", F8),
    "particle_elastic_energy": (("frame", "particle"), "J",
                                "elastic energy share of each particle (half of each contact, all of a wall contact)", F8),
    "frame_wall_position": (("frame", "wall", "xyz"), "m", "centre of each wall at the frame", F8),
    "contact_count": (("frame",), "1", "number of active contacts in frame", I4),
    "contact_i": (("contact",), "1", "first particle of the contact (original id)", I4),
    "contact_j": (("contact",), "1", "second particle, or n_particle + wall index for a wall", I4),
    "contact_overlap": (("contact",), "m", "normal overlap", F8),
    "contact_force_normal": (("contact", "xyz"), "N", "normal force on i (elastic + damping)", F8),
    "contact_force_tangential": (("contact", "xyz"), "N", "tangential force on i (spring + damping)", F8),
    "contact_point": (("contact", "xyz"), "m", "contact point", F8),
    "contact_sliding": (("contact",), "1", "1 if the contact is at the Coulomb limit", I1),
    "contact_elastic_energy": (("contact",), "J", "elastic energy of the contact (normal + tangential)", F8),
}
for _t in TERMS:
    SCHEMA[f"energy_{_t}"] = (("time",), "J", LONG_NAME[_t], F8)
for _t in WALL_DISSIPATION:
    SCHEMA[f"wall_{_t}"] = (("time", "wall"), "J",
                            f"the part of each wall's contacts in {LONG_NAME[_t]}", F8)
for _t in PARTICLE_DISSIPATION:
    SCHEMA[f"particle_{_t}"] = (("frame", "particle"), "J",
                                f"per-particle share of {LONG_NAME[_t]}", F8)

FRAME_VARS = [k for k, v in SCHEMA.items() if v[0][0] == "frame" and k not in ("frame_time", "frame_step", "frame_phase", "contact_count")]
