"""The ledger's split of each contact term into sphere-sphere and sphere-wall (per wall) parts.

Closed form: a sphere launched sliding at v0 (no spin) on a rough floor rolls from v* = 5/7 v0
on; Coulomb friction has then dissipated the kinetic energy lost, 1/2 m v0^2 (1 - 5/7) =
m v0^2 / 7 (translation 1/2 m (v0^2 - v*^2) minus the rotation it gained, 1/5 m v*^2). Two
such spheres on two separate floor plates, launched at v0 and 2 v0, put m v0^2 / 7 on the
first plate and four times that on the second, and nothing on any sphere-sphere contact;
spheres that touch only each other put everything there.
"""
import math

import numpy as np
import pytest

from dem_core import Interaction, Simulation, Wall
from dem_core.ledger import WALL_DISSIPATION
from dem_core.materials import effective_modulus
from dem_core.scenes.impacts import RIGID_WALL, material
from tolerances import CLOSURE_PLATES, FLOOR, MONOTONE_SLACK, ROUND_OFF, WALL_FRICTION_MINDLIN, WALL_FRICTION_PAPER
from paths import SCENES

RADIUS = 1e-3
V0 = 0.05
MU = 0.5
G = 9.81
PLATE = 0.02            # half-extent of each floor plate [m]
FRICTION = "dissipated_sliding_friction"


def two_plates(tangential, courant=0.1):
    """Two spheres at rest on two floor plates (x < 0 and x > 0), launched at v0 and 2 v0."""
    mat = material("glass")
    mass = mat.density * 4.0 / 3.0 * math.pi * RADIUS ** 3
    kn = 4.0 / 3.0 * effective_modulus(mat, RIGID_WALL) * math.sqrt(RADIUS)
    z = RADIUS - (mass * G / kn) ** (2.0 / 3.0)
    plates = [Wall(name, center=(cx, 0.0, 0.0), normal=(0.0, 0.0, 1.0), axis=(1.0, 0.0, 0.0),
                   half_extents=(PLATE, PLATE), material=RIGID_WALL.name)
              for name, cx in (("plate_a", -PLATE), ("plate_b", PLATE))]
    sim = Simulation(position=[[-1.5 * PLATE, 0.0, z], [0.5 * PLATE, 0.0, z]], radius=RADIUS,
                     particle_material=mat.name, materials=[mat, RIGID_WALL], walls=plates,
                     interactions=[Interaction(friction=MU, restitution=0.5)],
                     velocity=[[V0, 0.0, 0.0], [2.0 * V0, 0.0, 0.0]], tangential=tangential,
                     courant=courant, gravity=(0.0, 0.0, -G), threads=1)
    return sim, mass


@pytest.mark.parametrize("tangential", ["coulomb_paper", "mindlin"])
def test_each_plate_books_the_friction_of_its_own_sphere(tangential):
    sim, mass = two_plates(tangential)
    t_roll = 2.0 * (2.0 * V0) / (7.0 * MU * G)        # the faster sphere rolls last
    sim.advance(int(round(1.3 * t_roll / sim.dt)))
    e = sim.energies()
    per_wall = sim.W.dissipation[:, WALL_DISSIPATION.index(FRICTION)]
    expected = mass * V0 ** 2 / 7.0 * np.array([1.0, 4.0])
    # the paper's law is Coulomb's kinetic friction exactly; Mindlin's spring stores and
    # returns a little of it (the elastic slip before sliding, a relative 1e-3 here)
    within = WALL_FRICTION_MINDLIN if tangential == "mindlin" else WALL_FRICTION_PAPER
    assert per_wall == pytest.approx(expected, rel=within)
    # no sphere-sphere contact: the walls hold all of every contact term
    for t in WALL_DISSIPATION:
        assert e[f"wall_{t}"] == pytest.approx(e[t], rel=ROUND_OFF, abs=FLOOR)
    residual, rel = sim.closure(e)
    assert rel < CLOSURE_PLATES


def test_spheres_touching_only_each_other_book_nothing_on_walls():
    from dem_core.scenes.impacts import two_sphere_impact

    sim = two_sphere_impact(material("glass"), RADIUS, 0.3, tangential="mindlin",
                            interactions=[Interaction(friction=0.3, restitution=0.6)])
    sim.P.velocity[:, 1] = [0.2, -0.2]                 # oblique: friction works
    sim.refresh()
    sim.initial = sim.energies()                       # the ledger starts from the launched state
    sim.advance(400)
    e = sim.energies()
    assert e["dissipated_normal_damping"] > 0 and e[FRICTION] + e["dissipated_tangential_damping"] > 0
    for t in WALL_DISSIPATION:
        assert e[f"wall_{t}"] == 0.0


def test_the_split_reaches_the_dataset_the_balance_and_a_restart(tmp_path):
    import energy
    from dem_core import Scene, run
    from dem_core.checkpoint import checkpoint, restore

    scene = Scene.from_toml(_pour_toml(), overrides=["simulation.duration=0.03", "particles.generate.count=300",
                                                     "output.frames=2", "output.samples=40"])
    path = tmp_path / "pour.nc"
    run(scene, str(path), progress=False, log=lambda *a: None)
    # the pair table reaches the dataset as values, by material name
    import xarray as xr

    with xr.open_dataset(path) as ds:
        names = [n.decode() if isinstance(n, bytes) else str(n) for n in ds["material_name"].values]
        g, st = names.index("glass"), names.index("steel")
        mu = ds["pair_friction"].values
        assert mu[g, g] == 0.3 and mu[g, st] == mu[st, g] == 0.2
        assert ds["pair_rolling_friction"].values[g, st] == 2.0e-5
        assert ds["pair_damping_normal"].values[g, g] > 0 and ds["pair_friction"].attrs["units"] == "1"
    split = energy.contact_split(path)
    assert split is not None and FRICTION in split.attrs["terms"]
    tr = energy.terms(path)
    for t in split.attrs["terms"].split(", "):
        total = tr[t].values
        assert np.allclose(split[f"{t}_spheres"].values + split[f"{t}_walls"].values, total,
                           rtol=0, atol=ROUND_OFF * max(FLOOR, np.abs(total).max()))
    # friction and damping only ever dissipate, on every wall
    for t in ("dissipated_normal_damping", FRICTION):
        w = split[f"{t}_wall"].values
        assert (w >= 0).all() and (np.diff(w, axis=0) >= -MONOTONE_SLACK).all()
    assert split[f"{FRICTION}_walls"].values[-1] > 0 and split[f"{FRICTION}_spheres"].values[-1] > 0
    b = energy.balance(path)
    rows = b.table.set_index("name")
    assert rows.loc[f"{FRICTION}:spheres", "change [J]"] + rows.loc[f"{FRICTION}:walls", "change [J]"] == \
        pytest.approx(rows.loc[FRICTION, "change [J]"], rel=ROUND_OFF)
    walls = [n for n in rows.index if n.startswith(f"{FRICTION}:wall:")]
    assert sum(rows.loc[n, "change [J]"] for n in walls) == pytest.approx(rows.loc[f"{FRICTION}:walls", "change [J]"],
                                                                         rel=ROUND_OFF)
    # a checkpoint carries the per-wall ledger
    sim = scene.build()
    friction = WALL_DISSIPATION.index(FRICTION)
    for _ in range(50):                                # until the first spheres rub on the floor
        sim.advance(2000)
        if sim.W.dissipation[:, friction].sum() > 0:
            break
    assert sim.W.dissipation[:, friction].sum() > 0
    ck = checkpoint(sim)
    again = scene.build()
    restore(again, ck)
    assert np.array_equal(again.W.dissipation, sim.W.dissipation)


def _pour_toml():
    import os

    return str(SCENES / "pour.toml")
