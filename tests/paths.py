"""Where the tests find the repository's files (the test folders sit one level below tests/)."""
import pathlib

REPO = pathlib.Path(__file__).resolve().parents[1]
SCENES = REPO / "dem_core" / "scenes"
