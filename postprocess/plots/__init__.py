"""Figures of a run (matplotlib through ``Figure`` objects; no pyplot state).

Every builder returns a ``matplotlib.figure.Figure`` with constrained layout; every axis is
labelled with its units; values are shown with an SI prefix chosen from the data (mJ, uJ, kPa...)
so no axis needs an offset text. The figures follow the paper (Roubtsova & Chekired):

=====================================  ===========================================
builder                                paper
=====================================  ===========================================
``shear_response_figure``              Fig. 3 and 12: tau and epsilon_v against gamma
``wall_forces_figure``                 Fig. 5: every wall force against time / displacement
``formula5_figure``                    Fig. 5: the ten Formula-5 terms
``shear_forces_figure``                Fig. 6: F_st, F_sb and the normal force
``work_energy_balance_figure``         Fig. 7: work against energy change + dissipation
``energy_terms_figure``                Fig. 8 and 13: each term (log overview + own panels)
``energy_maps_figure``                 Fig. 9 and 14: energies among the particles (x-z)
``energy_distribution_figure``         distribution of the per-particle energies
``force_network_figure``               Fig. 10 and 16: force network at chosen displacements
``fabric_figure``                      contact-normal rose
``external_work_figure``               Fig. 15: work of the external forces
``overlay_figure``                     several runs: one quantity, one curve per run
=====================================  ===========================================

``text_overlaps(fig)`` lists overlapping texts (labels, titles, tick labels, legends); the tests
require it to be empty for every figure.

The builders live in submodules by what they show; this package gathers them:

- ``style``: the shared helpers (``Figure`` factory, ``si_scale``, colours, ``save``,
  ``text_overlaps``).
- ``shear_curves``: the shear test (Fig. 3, 5, 6, 12).
- ``energy_plots``: the energy ledger (Fig. 7, 8, 13, 15) and the contact split.
- ``maps``: the energies among the particles (Fig. 9, 14).
- ``sample``: grain sizes (Fig. 11), force networks (Fig. 10, 16) and fabric.
- ``overlay``: several runs, one quantity.
"""
from .energy_plots import contact_split_figure, energy_terms_figure, external_work_figure, work_energy_balance_figure
from .maps import energy_distribution_figure, energy_maps_figure
from .overlay import overlay_figure
from .sample import fabric_figure, force_network_figure, grain_size_figure, network_slab
from .shear_curves import compare_figure, formula5_figure, shear_forces_figure, shear_response_figure, wall_forces_figure
from .style import distinct_colors, positive_log_limits, run_label, save, si_scale, text_overlaps
# what other modules of postprocess use besides the builders: the helpers the sweep report's
# figures draw with, and the quantities of overlay_figure (the report picks its overlays by them)
from .overlay import _OVERLAY_UNITS
from .style import _figure, _legend, _plain


__all__ = ["shear_response_figure", "compare_figure", "wall_forces_figure", "formula5_figure", "shear_forces_figure",
           "work_energy_balance_figure", "energy_terms_figure", "external_work_figure", "energy_maps_figure",
           "energy_distribution_figure", "contact_split_figure", "grain_size_figure", "force_network_figure", "network_slab", "fabric_figure", "overlay_figure",
           "text_overlaps", "save", "si_scale", "run_label", "distinct_colors", "positive_log_limits"]
