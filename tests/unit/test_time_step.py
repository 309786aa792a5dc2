"""The two time-step rules: the Rayleigh time (grainlab's default) and the paper's Formula 4.

The paper's dt <= C min sqrt(m/Kn) is evaluated literally in SI (Kn = 4/3 E* sqrt(R*) of
Formula 1, for a contact of a sphere with one like itself, taken as if it were in N/m). Its
value for the paper's chrome-steel spheres is computed here by hand, independently of the
solver's code, and every dataset states C in both definitions.
"""
import math

import pytest

from dem_core import Material, SceneError, Simulation
from dem_core.output import open_run
from grainlab.cli import main
from tolerances import PUBLISHED, ROUND_OFF

# the paper's chrome-steel spheres (section 4.1)
RADIUS = 0.992e-3
DENSITY = 7800.0
SHEAR_MODULUS = 7.9e10
POISSON = 0.28
STEEL = Material("chrome_steel", DENSITY, 2.0 * SHEAR_MODULUS * (1.0 + POISSON), POISSON)


def by_hand():
    """(sqrt(m/Kn), Rayleigh time) of the chrome-steel spheres, from the paper's data alone."""
    young = 2.0 * SHEAR_MODULUS * (1.0 + POISSON)
    e_eff = young / (2.0 * (1.0 - POISSON ** 2))         # two like spheres
    r_eff = RADIUS / 2.0
    kn = 4.0 / 3.0 * e_eff * math.sqrt(r_eff)             # Formula 1 [N/m^1.5]
    mass = DENSITY * 4.0 / 3.0 * math.pi * RADIUS ** 3
    rayleigh = math.pi * RADIUS * math.sqrt(DENSITY / SHEAR_MODULUS) / (0.1631 * POISSON + 0.8766)
    return math.sqrt(mass / kn), rayleigh


def pair(**kw):
    return Simulation(position=[[0.0, 0.0, 0.0], [3 * RADIUS, 0.0, 0.0]], radius=RADIUS,
                      particle_material=STEEL.name, materials=[STEEL], gravity=(0.0, 0.0, 0.0), **kw)


def test_paper_rule_is_formula_4_evaluated_literally():
    paper, rayleigh = by_hand()
    # the figures docs/model.md and the README quote: 9.9e-8 s, 0.093 Rayleigh times
    assert paper == pytest.approx(9.894e-8, rel=PUBLISHED)
    assert paper / rayleigh == pytest.approx(0.0932, rel=PUBLISHED)
    sim = pair(time_step_rule="paper", courant=1.0)
    assert sim.paper_time == pytest.approx(paper, rel=ROUND_OFF)
    assert sim.rayleigh_time == pytest.approx(rayleigh, rel=ROUND_OFF)
    assert sim.dt == pytest.approx(paper, rel=ROUND_OFF)
    assert sim.courant == pytest.approx(paper / rayleigh, rel=ROUND_OFF)      # the Rayleigh C
    assert sim.courant_paper == pytest.approx(1.0, rel=ROUND_OFF)
    # the default rule reads the same number as Rayleigh times
    ray = pair(courant=0.1)
    assert ray.time_step_rule == "rayleigh"
    assert ray.dt == pytest.approx(0.1 * rayleigh, rel=ROUND_OFF)
    assert ray.courant_paper == pytest.approx(0.1 * rayleigh / paper, rel=ROUND_OFF)


def test_a_phase_can_change_the_rule_and_messages_speak_its_courant_number():
    paper, rayleigh = by_hand()
    sim = pair(courant=0.4)                          # e.g. a preparation on the Rayleigh rule
    sim.set_time_step(courant=0.1, rule="paper")     # and a shear phase at the paper's C = 0.1
    assert sim.time_step_rule == "paper"
    assert sim.dt == pytest.approx(0.1 * paper, rel=ROUND_OFF)
    assert sim.courant_in_rule == pytest.approx(0.1, rel=ROUND_OFF)
    assert sim.courant_of(rayleigh) == pytest.approx(rayleigh / paper, rel=ROUND_OFF)
    assert "paper Formula 4" in sim.time_step_text()
    # the stability limit is one Rayleigh time in either rule: C <= 10.7 on the paper's
    limit = rayleigh / paper
    sim.set_time_step(courant=0.999 * limit, rule="paper")
    with pytest.raises(SceneError, match=r"C <= 10\.7 in this rule"):
        sim.set_time_step(courant=1.01 * limit)
    with pytest.raises(SceneError, match="simulation.time_step_rule"):
        pair(time_step_rule="formula4")


SCENE = f"""
[simulation]
duration = 4e-6
courant = 2.0
time_step_rule = "paper"
gravity = [0.0, 0.0, 0.0]
[output]
samples = 3
frames = 1
[[materials]]
name = "chrome_steel"
density = {DENSITY}
shear_modulus = {SHEAR_MODULUS}
poisson_ratio = {POISSON}
[particles]
material = "chrome_steel"
radius = {RADIUS}
position = [[0.003, 0.003, 0.003], [0.0055, 0.003, 0.003]]
velocity = [[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0]]
"""


def test_every_dataset_and_report_give_both_courant_numbers(tmp_path):
    from postprocess.report import _meta_table

    paper, rayleigh = by_hand()
    (tmp_path / "s.toml").write_text(SCENE)
    out = tmp_path / "s.nc"
    assert main(["run", str(tmp_path / "s.toml"), "-o", str(out), "--threads", "1", "-q"]) == 0
    ds = open_run(str(out))
    assert ds.attrs["time_step_rule"] == "paper"
    assert float(ds.attrs["courant_paper"]) == pytest.approx(2.0, rel=ROUND_OFF)
    assert float(ds.attrs["courant"]) == pytest.approx(2.0 * paper / rayleigh, rel=ROUND_OFF)
    assert float(ds.attrs["dt"]) == pytest.approx(2.0 * paper, rel=ROUND_OFF)
    assert ds["courant_number_paper"].attrs["units"] == "1"
    assert ds["courant_number_paper"].values == pytest.approx(2.0, rel=ROUND_OFF)
    assert ds["courant_number"].values == pytest.approx(2.0 * paper / rayleigh, rel=ROUND_OFF)
    table = _meta_table(ds, str(out))
    assert "Rayleigh / paper Formula 4" in table and "0.1864 / 2" in table
