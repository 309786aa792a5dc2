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
from typing import NamedTuple


class Term(NamedTuple):
    """One row of the term table: the only place a ledger term's name is written.

    name : the key of ``Simulation.energies()`` and of the dataset variable ``energy_<name>``
    kind : ``state`` (recomputed from the state), ``dissipation`` (cumulative, never
        decreasing), ``model`` (cumulative, either sign) or ``work`` (cumulative)
    symbol : the symbol of docs/model.md section 7 (its upper-case form is this module's
        constant for the name: ``ledger.D_F == "dissipated_sliding_friction"``)
    unit : always J
    source : where the solver keeps it, (array of ``state.Work`` or ``WallState``, column):
        ``kin`` the kinetic/potential sums of the closing kick, ``state`` the contact pass's
        sample sums, ``ledger`` its cumulative contact increments (these are also booked per
        wall and per particle), ``glob`` the rolling-friction sum, ``wall_work`` the walls' work
    long_name : the dataset's long_name
    """

    name: str
    kind: str
    symbol: str
    unit: str
    source: tuple
    long_name: str


TABLE = (
    Term("kinetic_translational", "state", "E_kt", "J", ("kin", 0),
         "translational kinetic energy of the particles, sum 1/2 m v^2"),
    Term("kinetic_rotational", "state", "E_kr", "J", ("kin", 1),
         "rotational kinetic energy of the particles, sum 1/2 I w^2"),
    Term("potential_gravity", "state", "E_p", "J", ("kin", 2),
         "gravitational potential energy, -sum m g.(x - x_ref)"),
    Term("elastic_normal", "state", "E_n", "J", ("state", 0),
         "normal elastic energy of the contacts, sum 2/5 Kn delta^(5/2)"),
    Term("elastic_tangential", "state", "E_t", "J", ("state", 1),
         "tangential elastic energy stored in the contact springs"),
    Term("dissipated_normal_damping", "dissipation", "D_n", "J", ("ledger", 0),
         "energy dissipated by normal viscous damping (cumulative)"),
    Term("dissipated_tangential_damping", "dissipation", "D_t", "J", ("ledger", 1),
         "energy dissipated by the tangential dashpot (cumulative); with the regularised Coulomb "
         "law (model.tangential = coulomb) its work below the cap, i.e. sub-cap friction"),
    Term("dissipated_sliding_friction", "dissipation", "D_f", "J", ("ledger", 2),
         "energy dissipated by Coulomb sliding friction (cumulative)"),
    Term("dissipated_rolling_friction", "dissipation", "D_r", "J", ("glob", 0),
         "energy dissipated by rolling friction (cumulative)"),
    Term("tangential_spring_residue", "model", "X_t", "J", ("ledger", 3),
         "tangential spring work still stored in contacts when they separated (cumulative, either "
         "sign: the incremental Mindlin spring is not conservative)"),
    Term("work_boundary", "work", "W_b", "J", ("wall_work", None),
         "work done by all walls on the particles (cumulative)"),
)

# the names by symbol, for code that needs one term (never the string itself)
E_KT, E_KR, E_P, E_N, E_T, D_N, D_T, D_F, D_R, X_T, W_B = (t.name for t in TABLE)

TERMS = tuple(t.name for t in TABLE)
BY_NAME = {t.name: t for t in TABLE}
STATE, DISSIPATION, MODEL, WORK = (tuple(t.name for t in TABLE if t.kind == k)
                                   for k in ("state", "dissipation", "model", "work"))
KIND = {t.name: t.kind for t in TABLE}
SYMBOL = {t.name: t.symbol for t in TABLE}
LONG_NAME = {t.name: t.long_name for t in TABLE}

# the contact pass's cumulative columns (state.Work.ledger), in column order; each is booked
# per wall too (WallState.dissipation, the kernel's per-wall columns in this order), so that it
# splits into sphere-sphere and sphere-wall parts; rolling friction is applied per particle,
# not per contact, and has no wall part
CONTACT_LEDGER = tuple(t.name for t in sorted((t for t in TABLE if t.source[0] == "ledger"),
                                              key=lambda t: t.source[1]))
WALL_DISSIPATION = CONTACT_LEDGER

# per-particle dissipation columns (solver order: the contact columns, then rolling friction)
PARTICLE_DISSIPATION = CONTACT_LEDGER[:3] + (D_R,) + CONTACT_LEDGER[3:]


def column(name: str) -> int:
    """The column of a contact term in the solver's ledger arrays."""
    return CONTACT_LEDGER.index(name)


def variable(name: str, prefix: str = "energy") -> str:
    """The dataset variable of a term: ``energy_<name>`` (or ``wall_<name>``, ``particle_<name>``)."""
    if name not in BY_NAME:
        raise KeyError(f"{name!r} is not a ledger term; terms: {TERMS}")
    return f"{prefix}_{name}"


def energy_scale(values: dict, initial: dict):
    """The energy a run has exchanged so far [J], the measure of its closure residual: the
    largest of |W_b|, the dissipation D, the initial kinetic and elastic energy and |dE_p|,
    and never below the round-off of the state's energies (``round_off``), so that a run at rest
    never reports a relative residual of 1e+279. The one scale of every closure grainlab
    reports (the solver's, the shear summary's, ``energy.balance``): ``values`` may hold numbers
    or arrays of samples, which give the scale of each sample."""
    import numpy as np

    parts = np.broadcast_arrays(np.abs(values[W_B] - initial[W_B]),
                                sum(values[k] - initial[k] for k in DISSIPATION),
                                sum(abs(initial[k]) for k in STATE if k != E_P),
                                np.abs(values[E_P] - initial[E_P]),
                                round_off(values))
    scale = np.maximum.reduce(parts)
    return float(scale) if scale.ndim == 0 else scale


def round_off(values: dict):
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
    work = sum(values[k] - initial[k] for k in WORK)
    residual = work - d_state - d_diss - d_model
    return residual, abs(residual) / energy_scale(values, initial)
