"""grainlab post-processing: reads datasets only (never runs physics, never imports Numba).

- ``shear_response(ds)``: tau and epsilon_v against gamma, peak / residual, dilation angle.
- ``force_network(ds, frame)``, ``fabric(ds, frame)``: contact force networks and fabric.
- ``grain_size(ds)``: the sample's grain-size curve, D10 / D50 / D60, Cu (paper Fig. 11).
- ``plots``: matplotlib Figure builders (no pyplot state).
- ``export_vtk(ds, outdir)``: ParaView files (.vtp + .pvd), numpy only.
- ``make_report(paths, outdir, command=...)``: Markdown + PNG report.

Matplotlib is imported only when a plot or a report is made.
"""
from .forces import Fabric, contact_normals, fabric, force_network, formula5_from_walls, line_widths, wall_forces
from .grading import GrainSize, grain_size
from .shear import ShearResponse, formula5_terms, shear_response, shear_samples
from .vtk import export_vtk

__all__ = ["shear_response", "ShearResponse", "formula5_terms", "shear_samples", "force_network", "fabric",
           "Fabric", "contact_normals", "line_widths", "wall_forces", "formula5_from_walls", "export_vtk",
           "grain_size", "GrainSize",
           "make_report", "plots"]


def __getattr__(name):
    if name == "make_report":
        from .report import make_report

        return make_report
    if name == "plots":
        import importlib

        return importlib.import_module(".plots", __name__)
    raise AttributeError(f"module 'postprocess' has no attribute {name!r}")
