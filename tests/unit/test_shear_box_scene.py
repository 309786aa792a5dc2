"""The shear box as a scene only describes and validates: reading a box builds no solver and
compiles nothing, places every sphere inside the box, and stops a bad shear-phase setting
before any preparation (the protocol, ``dem_core.protocols``, is what drives a solver)."""
import json
import subprocess
import sys

import numpy as np
import pytest

from dem_core import Scene
from dem_core.errors import SceneError
from dem_core.scenes.shear_box import LOWER_WALLS, UPPER_WALLS, ShearBox
from paths import REPO
from small_runs import DEMO, SMALL
from tolerances import POSITION_ROUND_OFF


def test_reading_a_box_builds_no_solver():
    """In a fresh interpreter: ShearBox(scene) leaves the solver and the step loop unimported."""
    code = ("import sys, json; from dem_core import Scene; from dem_core.scenes.shear_box import ShearBox; "
            f"box = ShearBox(Scene.from_toml({DEMO!r})); "
            "print(json.dumps([m for m in ('dem_core.solver', 'dem_core.stepper', 'dem_core.protocols.shear_test') "
            "if m in sys.modules]))")
    out = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True)
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []


def test_the_box_holds_its_sample_and_its_walls():
    box = ShearBox(Scene.from_toml(DEMO, overrides=SMALL))
    n = 400
    assert box.position.shape == (n, 3) and box.radius.shape == (n,)
    inside = ((box.position - box.radius[:, None] >= -POSITION_ROUND_OFF)
              & (box.position + box.radius[:, None] <= np.array([box.length, box.width, box.top]) + POSITION_ROUND_OFF))
    assert inside.all()
    names = [w.name for w in box.walls]
    assert sorted(names) == sorted(UPPER_WALLS + LOWER_WALLS + ("top",))
    assert 0 < box.lower_height < box.top
    assert box.rim_width > box.target_displacement
    # the solver's arguments carry the preparation's Courant number, not the shear phase's
    assert box.simulation_args["courant"] == box.protocol["preparation_courant"]
    assert box.shear_courant == 0.25


@pytest.mark.parametrize("override, field", [
    ('simulation.time_step_rule="paper"', None),                         # C = 0.25 paper: fine
    ("simulation.courant=1.5", "simulation.courant"),                  # Rayleigh C > 1
    ('simulation.time_step_rule="paper"\0simulation.courant=12.0', "simulation.courant"),   # > 1/0.093
    ("protocol.preparation_courant=0", "protocol.preparation_courant"),
    ("protocol.normal_stress=-1", "protocol.normal_stress"),
])
def test_a_bad_courant_or_protocol_number_stops_the_box_before_a_solver_is_built(override, field):
    scene = Scene.from_toml(DEMO, overrides=SMALL + override.split("\0"))
    if field is None:
        ShearBox(scene)
        return
    with pytest.raises(SceneError, match=field.replace(".", r"\.")):
        ShearBox(scene)
