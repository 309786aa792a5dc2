"""grainlab's DEM solver for spheres, with a complete work-energy ledger.

Attributes load lazily (PEP 562), so ``import dem_core.output`` or ``dem_core.ledger`` does not
compile or even import the solver: the analysis packages read datasets without Numba.
"""
__version__ = "0.1.0"

_EXPORTS = {
    "Interaction": ".contact.params", "GrainlabError": ".errors", "SceneError": ".errors",
    "GrainlabWarning": ".errors",
    "SimulationError": ".errors", "Material": ".materials", "Simulation": ".solver",
    "Wall": ".walls", "box_walls": ".walls", "Scene": ".scene", "run": ".api",
    "open_run": ".output", "frame_contacts": ".output",
}
__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name):
    if name in _EXPORTS:
        import importlib

        value = getattr(importlib.import_module(_EXPORTS[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'dem_core' has no attribute {name!r}")
