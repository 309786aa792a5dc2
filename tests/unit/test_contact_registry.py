"""The contact pass by slot: one pair function for sphere-sphere and sphere-wall contacts, and
tangential laws composed from a registry row (``contact.tangential.TANGENTIAL_LAWS``).

A law registered under a new name must run through the same pass as the built-in ones: a row
that reuses the Mindlin stiffness gives bit-identical runs, with friction at both kinds of slot,
and its ledger closes.
"""
import math

import numpy as np
import pytest

from dem_core import Interaction, Simulation
from dem_core.contact import tangential as tg
from dem_core.contact.spec import ContactSpec
from dem_core.scenes.impacts import RIGID_WALL, floor_wall, material
from tolerances import CLOSURE_IMPACTS


@pytest.fixture
def twin_law():
    """A registry row that reuses the Mindlin stiffness under another name (removed afterwards;
    its compiled kernels stay in the factories' caches, keyed by its name)."""
    row = tg.TangentialLaw("mindlin_twin", tg.mindlin_stiffness, False, "a copy of mindlin")
    tg.TANGENTIAL_LAWS[row.name] = row
    try:
        yield row
    finally:
        tg.TANGENTIAL_LAWS.pop(row.name, None)


def _oblique_pair_and_wall(tangential):
    """Two spheres meeting off-centre and a third striking the floor at 40 degrees."""
    mat = material("glass")
    r = 1e-3
    speed = 0.5
    walls_mat = [mat, RIGID_WALL]
    th = math.radians(40.0)
    return Simulation(
        position=[[-0.9545 * r, 0.0, 5 * r], [0.9545 * r, 0.6 * r, 5 * r], [8 * r, 0.0, 1.001 * r]],
        radius=r, particle_material=mat.name, materials=walls_mat, walls=[floor_wall()],
        interactions=[Interaction(friction=0.3, restitution=0.7)],
        velocity=[[speed, 0.0, 0.0], [-speed, 0.0, 0.0], [speed * math.sin(th), 0.0, -speed * math.cos(th)]],
        tangential=tangential, courant=0.05, gravity=(0.0, 0.0, 0.0), threads=1)


def _run(sim, steps=1200, every=400):
    out = []
    for _ in range(steps // every):
        sim.advance(every)
        d = sim.state_by_id()
        out.append((d["velocity"].copy(), d["spin"].copy(), sim.energies()))
    return out


def test_registry_lists_the_builtin_laws():
    assert set(tg.TANGENTIAL_LAWS) >= {"none", "coulomb", "mindlin"}
    assert tg.has_spring("mindlin") and not tg.has_spring("coulomb") and not tg.has_spring("none")
    assert tg.tangential_law("coulomb").viscous
    with pytest.raises(ValueError, match="tangential law 'hooke'"):
        tg.tangential_law("hooke")
    with pytest.raises(ValueError, match="ContactSpec.tangential = 'hooke'"):
        ContactSpec(tangential="hooke")


def test_a_registered_law_runs_through_the_same_pass(twin_law):
    ref = _run(_oblique_pair_and_wall("mindlin"))
    twin_sim = _oblique_pair_and_wall("mindlin_twin")
    assert twin_sim.spec.tangential == "mindlin_twin"
    assert twin_sim.spec.layout() == _oblique_pair_and_wall("mindlin").spec.layout()
    twin = _run(twin_sim)
    for (v0, w0, e0), (v1, w1, e1) in zip(ref, twin):
        assert np.array_equal(v0, v1) and np.array_equal(w0, w1)
        assert e0 == e1
    # the impacts did happen, with friction at both kinds of slot
    spin = ref[-1][1]
    assert np.all(np.linalg.norm(spin, axis=1) > 1.0)
    assert ref[-1][2]["dissipated_sliding_friction"] > 0.0
    assert ref[-1][2]["contacts"] == 0 and ref[-1][2]["wall_contacts"] == 0   # all rebounded
    _residual, relative = twin_sim.closure()
    assert relative < CLOSURE_IMPACTS
