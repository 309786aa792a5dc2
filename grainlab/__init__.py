"""grainlab: the command-line face of dem_core, energy and postprocess."""
from dem_core import __version__  # noqa: F401
