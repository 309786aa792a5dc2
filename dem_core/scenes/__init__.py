"""The scenes grainlab ships: the presets (``*.toml``), their builders (the shear box, the
sample generators, the impact cases) and the names the shear-box datasets use.

``scene_path(name)`` finds a scene: a file, or a preset shipped here by its name.
"""
import os

from ..errors import SceneError


def scene_path(name: str) -> str:
    """A scene file, or the file of a scene preset shipped in ``dem_core/scenes``."""
    if os.path.isfile(name):           # a folder of that name (``demo/``) is not a scene
        return os.path.abspath(name)
    here = os.path.dirname(os.path.abspath(__file__))
    cand = os.path.join(here, name if name.endswith(".toml") else name + ".toml")
    if os.path.exists(cand):
        return cand
    known = sorted(f[:-5] for f in os.listdir(here) if f.endswith(".toml"))
    raise SceneError(f"no scene file or preset named {name!r}; presets: {known}")
