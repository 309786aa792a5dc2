"""The closed list of energy-ledger terms (docs/model.md section 7).

Two kinds of term: ``state`` terms are recomputed from the state at each sample (kinetic from
velocities, normal elastic from overlaps as 2/5 Kn delta^(5/2), potential from heights;
tangential elastic is the stored spring work of the current contacts, since the incremental
Mindlin spring has no state function), ``dissipation`` and ``work`` terms are cumulative and
only ever incremented. Closure:

    W_b = d(E_kt + E_kr + E_p + E_n + E_t) + D_n + D_t + D_f + D_r + X_t + R

A third kind, ``model``: ``tangential_spring_residue`` X_t is the tangential spring work a
Mindlin contact still holds when it separates. The incremental Mindlin spring, whose stiffness
Kt = 8 G* sqrt(R* delta) changes with the overlap, is not conservative (a spring loaded at a
small overlap and unloaded at a large one returns less work than it took, and the other way
round), so this residue has either sign and is no dissipation; it is kept apart so that nothing
is hidden, and it is small (the spring force is capped by mu F_n, which vanishes at
separation). The paper's rotation energy E_M is a transfer inside the tangential work and is
not a term of the ledger.
"""
STATE = ("kinetic_translational", "kinetic_rotational", "potential_gravity",
         "elastic_normal", "elastic_tangential")
DISSIPATION = ("dissipated_normal_damping", "dissipated_tangential_damping",
               "dissipated_sliding_friction", "dissipated_rolling_friction")
MODEL = ("tangential_spring_residue",)
WORK = ("work_boundary",)
TERMS = STATE + DISSIPATION + MODEL + WORK
KIND = {**{t: "state" for t in STATE}, **{t: "dissipation" for t in DISSIPATION},
        **{t: "model" for t in MODEL}, **{t: "work" for t in WORK}}

LONG_NAME = {
    "kinetic_translational": "translational kinetic energy of the particles, sum 1/2 m v^2",
    "kinetic_rotational": "rotational kinetic energy of the particles, sum 1/2 I w^2",
    "potential_gravity": "gravitational potential energy, -sum m g.(x - x_ref)",
    "elastic_normal": "normal elastic energy of the contacts, sum 2/5 Kn delta^(5/2)",
    "elastic_tangential": "tangential elastic energy stored in the contact springs",
    "dissipated_normal_damping": "energy dissipated by normal viscous damping (cumulative)",
    "dissipated_tangential_damping": ("energy dissipated by the tangential dashpot (cumulative); with the "
                                      "regularised Coulomb law (model.tangential = coulomb) its work below "
                                      "the cap, i.e. sub-cap friction"),
    "dissipated_sliding_friction": "energy dissipated by Coulomb sliding friction (cumulative)",
    "tangential_spring_residue": ("tangential spring work still stored in contacts when they separated "
                                  "(cumulative, either sign: the incremental Mindlin spring is not conservative)"),
    "dissipated_rolling_friction": "energy dissipated by rolling friction (cumulative)",
    "work_boundary": "work done by all walls on the particles (cumulative)",
}

# the cumulative terms booked per wall too (solver order: the kernel's per-wall columns), so
# that each splits into sphere-sphere and sphere-wall parts; rolling friction is applied per
# particle, not per contact, and has no wall part
WALL_DISSIPATION = ("dissipated_normal_damping", "dissipated_tangential_damping",
                    "dissipated_sliding_friction", "tangential_spring_residue")

# per-particle dissipation columns (solver order) -> term
PARTICLE_DISSIPATION = ("dissipated_normal_damping", "dissipated_tangential_damping",
                        "dissipated_sliding_friction", "dissipated_rolling_friction",
                        "tangential_spring_residue")


def energy_scale(values: dict, initial: dict) -> float:
    """The energy a run has exchanged so far [J], the measure of its closure residual: the
    largest of |W_b|, the dissipation D, the initial kinetic and elastic energy and |dE_p|,
    and never below the round-off of the state's energies (``round_off``), so that a run at rest
    never reports a relative residual of 1e+279."""
    return max(abs(values["work_boundary"] - initial["work_boundary"]),
               sum(values[k] - initial[k] for k in DISSIPATION),
               sum(abs(initial[k]) for k in STATE if k != "potential_gravity"),
               abs(values["potential_gravity"] - initial["potential_gravity"]),
               round_off(values))


def round_off(values: dict) -> float:
    """The energy round-off of a state [J]: 1e-12 of the magnitudes its terms hold (the
    potential energy is absolute, so its rounding scales with m g h, not with its change)."""
    return 1e-12 * sum(abs(values[k]) for k in STATE + DISSIPATION + WORK) + 1e-300


def closure(values: dict, initial: dict) -> tuple:
    """(R, |R| / energy_scale) for dicts of term values.

    R = W_b - dE_state - D - X (X: model terms).
    """
    d_state = sum(values[k] - initial[k] for k in STATE)
    d_diss = sum(values[k] - initial[k] for k in DISSIPATION)
    d_model = sum(values[k] - initial[k] for k in MODEL)
    work = values["work_boundary"] - initial["work_boundary"]
    residual = work - d_state - d_diss - d_model
    return residual, abs(residual) / energy_scale(values, initial)
