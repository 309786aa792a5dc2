"""Argument helpers shared by the command modules (no imports of the commands themselves)."""
from __future__ import annotations


def _preset_path(name):
    """A scene file, or the file of a preset shipped with the package; None if neither."""
    from dem_core.errors import SceneError
    from dem_core.scenes import scene_path

    try:
        return scene_path(name)
    except SceneError:
        return None


def positive_int(option, value, allow_none=True):
    """A command-line count: a whole number >= 1 (or None where the option is optional)."""
    from dem_core.errors import UsageError

    if value is None and allow_none:
        return None
    if not isinstance(value, int) or value < 1:
        raise UsageError(f"{option} {value}: must be a whole number >= 1")
    return value


def threads_arg(text):
    """``--threads``: a whole number or "auto" (checked by ``positive_int`` / the scene)."""
    if text == "auto":
        return text
    try:
        return int(text)
    except ValueError:
        return text      # refused with a one-line message by positive_int


def positive_threads(option, value):
    if value == "auto":
        return value
    return positive_int(option, value)
