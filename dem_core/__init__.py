"""grainlab's DEM solver for spheres, with a complete work-energy ledger."""
__version__ = "0.1.0"

from .contact.params import Interaction  # noqa: E402
from .errors import GrainlabError, SceneError, SimulationError  # noqa: E402
from .materials import Material  # noqa: E402
from .solver import Simulation  # noqa: E402
from .walls import Wall, box_walls  # noqa: E402
from .scene import Scene  # noqa: E402
from .api import run  # noqa: E402
from .output import open_run, frame_contacts  # noqa: E402

__all__ = ["Interaction", "GrainlabError", "SceneError", "SimulationError", "Material",
           "Simulation", "Wall", "box_walls", "Scene", "run", "open_run", "frame_contacts",
           "__version__"]
