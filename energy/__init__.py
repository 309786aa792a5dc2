"""grainlab energy analysis: reads datasets only (never runs physics, never imports Numba).

- ``terms(ds, phase=None)``: every ledger term (docs/model.md section 7) as a time series, found
  by the ``energy_kind`` attribute; per-wall boundary work; the recomputed residual;
  ``contact_split``: each contact term's sphere-sphere and sphere-wall (per wall) parts.
- ``balance(ds, phase=None, tolerance=1e-3)``: the closure table and a verdict.
- ``maps(ds, frame=-1, ...)``: per-particle energies, x-z maps, distributions, shear band.
"""
from ._io import frame_contacts, frame_index, is_shear, open_dataset, phase_names, phase_start, wall_names
from .balance import Balance, balance
from .maps import EnergyMaps, ShearBand, maps, particle_fields, shares_check
from .terms import (NOT_DERIVABLE, boundary_work_split, contact_split, check_wall_work, elastic, kinetic, label, symbol,
                    term_kinds, term_names, terms)

__all__ = ["balance", "Balance", "maps", "EnergyMaps", "ShearBand", "terms", "term_names", "term_kinds",
           "kinetic", "elastic", "boundary_work_split", "contact_split", "check_wall_work", "shares_check", "particle_fields",
           "label", "symbol", "NOT_DERIVABLE", "open_dataset", "frame_contacts", "frame_index", "phase_names",
           "phase_start", "wall_names", "is_shear"]
