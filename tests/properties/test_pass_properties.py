"""Structural properties of the whole contact pass, on random small states: what must hold for
any state whatever the laws compute.

- Newton's third law: without gravity and walls the contact forces on all spheres sum to zero
  to round-off; with walls, the spheres' total equals the walls' loads. Their moments about the
  origin (x_i x F_i + T_i) sum to -sum over the contacts of delta n x F_t: the tangential torques
  act with the lever arms R_i and R_j (the paper's), which reach delta / 2 past the contact
  point each, so the model does not conserve angular momentum exactly, by that amount.
- The labels do not matter: permuting the spheres' input order gives every sphere the same
  force and torque.
- Space is homogeneous and isotropic: a rigid translation leaves every force unchanged, a
  rigid rotation of positions, velocities and spins rotates every force and torque with it.

Each holds at first touch and after a few steps, when Mindlin springs carry history. A sign
error in any force or torque term breaks one of them (the note of the issue that added this
file shows it by mutation).
"""
import math

import numpy as np
import pytest

from dem_core import Interaction, Simulation, Wall
from dem_core.scenes.impacts import material
from small_runs import jittered_lattice
from tolerances import FLOOR, PERMUTATION, ROTATION, ROUND_OFF, TRANSLATION

N = 27
RADIUS = 1e-3
STEPS = 6


def random_state(seed):
    """The jittered 27-sphere lattice (``small_runs.jittered_lattice``) with random velocities
    (0.05 m/s) and spins (50 rad/s)."""
    rng = np.random.default_rng(seed)
    pos, radius = jittered_lattice(rng, RADIUS)
    return pos, radius, rng.normal(0, 0.05, (N, 3)), rng.normal(0, 50.0, (N, 3))


def build(pos, radius, vel, spin, tangential="mindlin", walls=(), rolling=0.0):
    glass = material("glass")
    mats = [glass] + ([material("cast_iron")] if walls else [])
    return Simulation(position=pos, radius=radius, particle_material=glass.name, materials=mats,
                      walls=list(walls), velocity=vel, spin=spin, tangential=tangential,
                      interactions=[Interaction(friction=0.4, restitution=0.5, rolling_friction=rolling,
                                                tangential_damping=0.3)],
                      courant=0.1, gravity=(0.0, 0.0, 0.0), threads=1, max_initial_overlap=0.05)


def loads(sim):
    """Force and torque of every sphere by input id [N, N m]."""
    order = np.argsort(sim.P.pid)
    return sim.P.force[order].copy(), sim.P.torque[order].copy(), sim.P.position[order].copy()


def scale(f):
    return float(np.abs(f).sum()) + FLOOR


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb", "coulomb_paper"])
def test_contact_forces_and_moments_balance(tangential):
    sim = build(*random_state(1), tangential=tangential)
    for _ in range(2):
        f, t, x = loads(sim)
        c = sim.contacts()
        assert c["i"].size > 10 and np.abs(c["force_tangential"]).max() > 0
        assert np.abs(f.sum(axis=0)).max() <= ROUND_OFF * scale(f)
        moment = (np.cross(x, f) + t).sum(axis=0)
        lever_excess = -np.cross(c["overlap"][:, None] * c["normal"], c["force_tangential"]).sum(axis=0)
        assert np.abs(lever_excess).max() > 0
        assert np.allclose(moment, lever_excess, rtol=0, atol=ROUND_OFF * (scale(np.cross(x, f)) + scale(t)))
        sim.advance(STEPS, record=True)


def test_sphere_loads_equal_wall_loads():
    pos, radius, vel, spin = random_state(2)
    # a floor just under the lowest spheres, pressed into them
    floor = Wall("floor", center=(0.0, 0.0, pos[:, 2].min() - 0.99 * RADIUS), normal=(0, 0, 1), axis=(1, 0, 0),
                 half_extents=(0.1, 0.1), material="cast_iron")
    sim = build(pos, radius, vel, spin, walls=[floor])
    sim.advance(STEPS)
    f, _t, _x = loads(sim)
    assert sim.energies()["wall_contacts"] > 0
    wall = sim.W.force_normal.sum(axis=0) + sim.W.force_tangential.sum(axis=0)
    assert np.allclose(f.sum(axis=0), wall, rtol=0, atol=ROUND_OFF * scale(f))


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb"])
def test_the_input_order_of_the_spheres_does_not_matter(tangential):
    pos, radius, vel, spin = random_state(3)
    a = build(pos, radius, vel, spin, tangential=tangential)
    perm = np.random.default_rng(4).permutation(N)
    b = build(pos[perm], radius[perm], vel[perm], spin[perm], tangential=tangential)
    for _ in range(2):
        fa, ta, _ = loads(a)
        fb, tb, _ = loads(b)
        # sphere k of the permuted run is sphere perm[k] of the first
        assert np.allclose(fb, fa[perm], rtol=0, atol=PERMUTATION * scale(fa))
        assert np.allclose(tb, ta[perm], rtol=0, atol=PERMUTATION * scale(ta))
        a.advance(STEPS)
        b.advance(STEPS)


def rotation(seed):
    q = np.random.default_rng(seed).normal(size=4)
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@pytest.mark.parametrize("tangential", ["mindlin", "coulomb_paper"])
def test_rigid_motions_of_the_whole_state_move_the_forces_with_it(tangential):
    pos, radius, vel, spin = random_state(5)
    # (the laws of the balance test: their kernels are compiled once for the file)
    ref = build(pos, radius, vel, spin, tangential=tangential)
    shift = np.array([0.37, -0.21, 0.05])
    moved = build(pos + shift, radius, vel, spin, tangential=tangential)
    R = rotation(6)
    turned = build(pos @ R.T, radius, vel @ R.T, spin @ R.T, tangential=tangential)
    assert abs(np.linalg.det(R) - 1.0) < ROUND_OFF
    for _ in range(2):
        f0, t0, _ = loads(ref)
        f1, t1, _ = loads(moved)
        f2, t2, _ = loads(turned)
        # a shift of 0.4 m on spheres of 1 mm costs the overlaps about 1e-13 m of rounding
        assert np.allclose(f1, f0, rtol=0, atol=TRANSLATION * scale(f0) / N)
        assert np.allclose(t1, t0, rtol=0, atol=TRANSLATION * scale(t0) / N)
        assert np.allclose(f2, f0 @ R.T, rtol=0, atol=ROTATION * scale(f0) / N)
        assert np.allclose(t2, t0 @ R.T, rtol=0, atol=ROTATION * scale(t0) / N)
        for s in (ref, moved, turned):
            s.advance(STEPS)


def test_a_pair_swapped_feels_the_opposite_forces():
    # two spheres overlapping obliquely, sliding and spinning
    gap = 0.985 * 1.9 * RADIUS                          # an overlap of 1.5 % of the sum of the radii
    pos = np.array([[0.0, 0.0, 0.0], [gap * math.cos(0.3), gap * math.sin(0.3), 0.0]])
    radius = np.array([RADIUS, 0.9 * RADIUS])
    vel = np.array([[0.02, -0.03, 0.01], [-0.01, 0.02, 0.0]])
    spin = np.array([[10.0, -5.0, 30.0], [0.0, 20.0, -10.0]])
    a = build(pos, radius, vel, spin)
    b = build(pos[::-1].copy(), radius[::-1].copy(), vel[::-1].copy(), spin[::-1].copy())
    for _ in range(3):
        fa, ta, _ = loads(a)
        fb, tb, _ = loads(b)
        assert np.abs(fa).max() > 0 and np.abs(ta).max() > 0
        assert np.allclose(fb[::-1], fa, rtol=0, atol=ROUND_OFF * scale(fa))
        assert np.allclose(tb[::-1], ta, rtol=0, atol=ROUND_OFF * scale(ta))
        assert np.allclose(fa[0], -fa[1], rtol=0, atol=ROUND_OFF * scale(fa))
        a.advance(STEPS)
        b.advance(STEPS)
