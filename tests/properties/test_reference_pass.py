"""The compiled contact pass against the plain reference of ``reference_pass.py``, on random
small states with history: every sphere's force, torque and rolling-friction strength, every
wall's loads, each contact's new history and the step's ledger increments (in all and per
wall).

The state is taken from a short run (so Mindlin springs, previous forces and stored spring
work are real history), then jittered and given random velocities, predicted velocities and
spins, and passed with a time step large enough that the pass meets every branch at once:
contacts that stick and contacts that slide, contacts on their first step and contacts that
have just ended, normal forces clamped at zero, face and rim contacts on the walls. The test
asserts that each branch occurred, so that a state which misses one fails rather than
passing vacuously.
"""
import numpy as np
import pytest

from dem_core import Interaction, Simulation, Wall
from dem_core.scenes.impacts import material
from reference_pass import reference_pass
from small_runs import jittered_lattice
from tolerances import FLOOR, ROUND_OFF, STEP_MEANS

N = 27
RADIUS = 1e-3
PASS_DT = 5e-6          # [s], ~50 Rayleigh steps: tangential steps of ~5 um, first touches within a step


def lattice(seed):
    """The jittered 27-sphere lattice (overlaps up to ~2.5 % of R) and the generator it came from."""
    rng = np.random.default_rng(seed)
    pos, radius = jittered_lattice(rng, RADIUS)
    return pos, radius, rng


def walls(pos):
    """A floor under the whole bottom layer (face contacts) and a ceiling whose edge runs just
    beside the top layer's middle column (rim contacts for its spheres)."""
    floor = Wall("floor", center=(0.0, 0.0, pos[:, 2].min() - 0.99 * RADIUS), normal=(0, 0, 1),
                 axis=(1, 0, 0), half_extents=(0.1, 0.1), material="cast_iron")
    edge = 1.975 * RADIUS - 0.1 * RADIUS
    ceiling = Wall("ceiling", center=(edge - 0.05, 0.0, pos[:, 2].max() + 0.985 * RADIUS),
                   normal=(0, 0, -1), axis=(1, 0, 0), half_extents=(0.05, 0.1), material="cast_iron")
    return [floor, ceiling]


CASES = {
    # law, coulomb limit, (mu, mu_r, Dn, Dt) between spheres and on the walls
    "mindlin, dashpot inside the cap": ("mindlin", "total", (0.4, 2e-5, 0.3, 0.2), (0.2, 1e-5, 0.4, 0.3)),
    "mindlin, dashpot outside the cap": ("mindlin", "spring", (0.4, 0.0, 0.3, 0.2), (0.3, 0.0, 0.2, 0.1)),
    "regularised coulomb": ("coulomb", "total", (0.5, 1e-5, 0.2, 0.6), (0.2, 0.0, 0.3, 0.5)),
    "paper's coulomb, dashpot outside the cap": ("coulomb_paper", "spring", (0.3, 0.0, 0.3, 0.2),
                                                  (0.2, 2e-5, 0.3, 0.2)),
}


def build(case, seed):
    law, limit, pp, pw = CASES[case]
    pos, radius, rng = lattice(seed)
    glass, iron = material("glass"), material("cast_iron")
    inter = [Interaction(pair=("glass", "glass"), friction=pp[0], rolling_friction=pp[1],
                         normal_damping=pp[2], tangential_damping=pp[3]),
             Interaction(pair=("glass", "cast_iron"), friction=pw[0], rolling_friction=pw[1],
                         normal_damping=pw[2], tangential_damping=pw[3])]
    sim = Simulation(position=pos, radius=radius, particle_material="glass", materials=[glass, iron],
                     walls=walls(pos), velocity=rng.normal(0, 0.05, (N, 3)),
                     spin=rng.normal(0, 50.0, (N, 3)), tangential=law, coulomb_limit=limit,
                     interactions=inter, courant=0.1, gravity=(0.0, 0.0, 0.0), threads=1,
                     max_initial_overlap=0.05)
    sim.advance(8)
    pair = {("glass", "glass"): pp, ("glass", "cast_iron"): pw}
    mats = {m.name: (m.young_modulus, m.poisson_ratio) for m in (glass, iron)}
    return sim, pair, mats, rng


def shake(sim, rng):
    """Jitter the positions (far inside the Verlet skin) and draw new mid-step and predicted
    velocities and spins, and wall velocities (the pass's inputs; they need not be consistent)."""
    P, W = sim.P, sim.W
    P.position[:] += rng.uniform(-1, 1, P.position.shape) * 1e-3 * RADIUS
    # two corner spheres moved out of their contacts (0.03 R, inside the skin of 0.2 R)
    for corner in (0, 26):
        k = int(np.flatnonzero(P.pid == corner)[0])
        P.position[k] += (1.0 if corner else -1.0) * 0.03 * RADIUS / np.sqrt(3.0)
    P.velocity[:] = rng.normal(0, 1.0, P.velocity.shape)
    # predicted velocities far from the mid-step ones: fast separations clamp Hertz + dashpot at 0
    P.velocity_pred[:] = P.velocity + rng.normal(0, 3.0, P.velocity.shape)
    P.spin[:] = rng.normal(0, 1000.0, P.spin.shape)
    P.spin_pred[:] = P.spin + rng.normal(0, 300.0, P.spin.shape)
    W.velocity[:] = rng.normal(0, 0.2, W.velocity.shape)


def _row(hist, p, lay):
    def get(name, size):
        if name not in lay:
            return np.zeros(size) if size > 1 else 0.0
        c = lay[name][0]
        return hist[p, c:c + size].copy() if size > 1 else float(hist[p, c])
    return {"spring": get("tangential_spring_force", 3), "energy": get("tangential_spring_energy", 1),
            "normal": get("previous_normal", 3), "fdn": get("previous_normal_damping", 1),
            "fd": get("previous_tangential", 3), "share": get("previous_sliding", 1)}


def kernel_history(sim):
    """The history rows of the contacts that touch, keyed like the reference's (input ids)."""
    P, C, WP = sim.P, sim.C, sim.WP
    lay = sim.spec.layout()
    out = {}
    rows = np.repeat(np.arange(P.position.shape[0]), np.diff(C.row_start))
    for p in np.flatnonzero(C.touch[:int(C.row_start[-1])]):
        out[("pp", int(P.pid[rows[p]]), int(P.pid[C.pair_j[p]]))] = _row(C.hist, p, lay)
    for q in np.flatnonzero(WP.touch[:int(WP.count[0])]):
        out[("pw", int(P.pid[WP.wpair_i[q]]), int(WP.wpair_w[q]))] = _row(WP.hist, q, lay)
    return out


def snapshot(sim, pair, mats, law, limit):
    """The pass's inputs in input-id order, as the reference reads them."""
    P, W = sim.P, sim.W
    order = np.argsort(P.pid)
    names = [m.name for m in sim.materials]
    wall_list = [{"center": W.center[w].copy(), "axis1": W.axis1[w].copy(), "axis2": W.axis2[w].copy(),
                  "normal": W.normal[w].copy(), "half": W.half[w].copy(),
                  "velocity": W.velocity[w].copy(), "material": names[W.material[w]]}
                 for w in range(W.center.shape[0])]
    return {"position": P.position[order].copy(), "velocity": P.velocity[order].copy(),
            "velocity_pred": P.velocity_pred[order].copy(), "spin": P.spin[order].copy(),
            "spin_pred": P.spin_pred[order].copy(), "radius": P.radius[order].copy(),
            "density": np.full(P.radius.size, sim.materials[0].density),
            "material": [names[m] for m in P.material[order]], "materials": mats,
            "pair": {**pair, **{(b, a): v for (a, b), v in pair.items()}}, "walls": wall_list,
            "law": law, "wall_law": law, "limit": limit, "history": kernel_history(sim)}


def run_kernel_pass(sim, dt):
    P, C, WP, W, K = sim.P, sim.C, sim.WP, sim.W, sim.K
    assert K.chunk_lo.shape[0] == 1           # one chunk: its accumulators are the totals
    before = K.ledger[0].copy()
    sim._contact_pass(P, C, WP, W, K, sim.table, dt, True, True)
    order = np.argsort(P.pid)
    return {"force": K.acc_force[0][order].copy(), "torque": K.acc_torque[0][order].copy(),
            "roll": K.acc_roll[0][order].copy(), "walls": K.acc_wall[0].copy(),
            "ledger": K.ledger[0] - before, "history": kernel_history(sim)}


def canonical(history):
    """History keyed by the unordered pair: a pair booked the other way round has its normal,
    spring and tangential force reversed (the same contact seen from the other sphere)."""
    out = {}
    for key, h in history.items():
        if key[0] == "pp" and key[1] > key[2]:
            key = ("pp", key[2], key[1])
            h = {**h, "spring": -h["spring"], "normal": -h["normal"], "fd": -h["fd"]}
        out[key] = h
    return out


def close(a, b, scale, rel):
    return np.allclose(a, b, rtol=0, atol=rel * scale)


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_pass_matches_the_reference(case):
    law, limit, _pp, _pw = CASES[case]
    sim, pair, mats, rng = build(case, seed=11)
    shake(sim, rng)
    state = snapshot(sim, pair, mats, law, limit)
    ref = reference_pass(state, PASS_DT)
    got = run_kernel_pass(sim, PASS_DT)

    # every branch occurred
    seen = ref["contacts"]
    assert seen["touching"] > 40 and seen["first"] > 0 and seen["ended"] > 0 and seen["rim"] > 0
    # (the paper's law has no sticking state: all its contacts slide)
    assert 0 < seen["sliding"] and (seen["sliding"] < seen["touching"] or law == "coulomb_paper")
    assert seen["clamped"] > 0
    # the step means are series in the kernel, quadratures here: they agree to STEP_MEANS
    f_scale = float(np.abs(ref["force"]).max())
    assert close(got["force"], ref["force"], f_scale, STEP_MEANS)
    t_scale = float(np.abs(ref["torque"]).max())
    assert t_scale > 0 and close(got["torque"], ref["torque"], t_scale, STEP_MEANS)
    r_scale = float(np.abs(ref["roll"]).max())
    assert close(got["roll"], ref["roll"], max(r_scale, FLOOR), STEP_MEANS)
    for w, load in enumerate(ref["walls"]):
        row = got["walls"][w]
        assert load["count"] > 0 and row[7] == load["count"]
        assert close(row[0:3], load["fn"], f_scale, STEP_MEANS)
        assert close(row[3:6], load["ft"], f_scale, STEP_MEANS)
        assert close(row[8], load["elastic"], f_scale, STEP_MEANS)
        assert close(row[9:13], load["ledger"], float(np.abs(ref["ledger"]).max()), STEP_MEANS)

    e_scale = float(np.abs(ref["ledger"]).max())
    assert e_scale > 0 and close(got["ledger"], ref["ledger"], e_scale, STEP_MEANS)
    # the new history: the same contacts, the same rows
    h_ref, h_got = canonical(ref["history"]), canonical(got["history"])
    assert set(h_got) == set(h_ref)
    for key, h in h_ref.items():
        g = h_got[key]
        assert close(g["spring"], h["spring"], f_scale, STEP_MEANS), key
        assert close(g["fd"], h["fd"], f_scale, STEP_MEANS), key
        assert close(g["fdn"], h["fdn"], f_scale, STEP_MEANS), key
        assert close(g["normal"], h["normal"], 1.0, ROUND_OFF), key
        assert close(g["share"], h["share"], 1.0, STEP_MEANS), key
        assert close(g["energy"], h["energy"], e_scale, STEP_MEANS), key
