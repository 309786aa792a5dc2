"""``ContactSpec``: what the contact pass computes (the laws, damping, rolling, ledger and
threading choices of a scene); hashable, the key of the kernel cache, with the history slots
it needs laid out by name.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .columns import HISTORY_SLOTS
from .tangential import (TANGENTIAL_LAWS, has_spring, history_free, tangential_law)


@dataclass(frozen=True)
class ContactSpec:
    """What the contact pass computes; hashable, the key of the kernel cache.

    tangential : law between spheres, a key of ``tangential.TANGENTIAL_LAWS`` ("none" |
        "coulomb" | "mindlin")
    wall_tangential : model between spheres and walls ("none" when no wall has friction)
    damping : any viscous damping (normal or tangential) in the scene
    tangential_damping : any pair with friction has a tangential dashpot (Dt > 0)
    dashpot_in_cap : the Coulomb limit bounds spring + dashpot (|F_ct + F_dt| <= mu F_cn, the
        default); False is the paper's form, the dashpot added outside the capped spring
    rolling : rolling friction present
    ledger : accumulate the per-step work increments
    particle_energy : accumulate per-particle dissipation shares (spatial energy maps)
    parallel : compile the chunk loop with ``prange``
    """

    tangential: str = "mindlin"
    wall_tangential: str = "mindlin"
    damping: bool = True
    tangential_damping: bool = True
    dashpot_in_cap: bool = True
    rolling: bool = False
    ledger: bool = True
    particle_energy: bool = True
    parallel: bool = False

    def __post_init__(self):
        for field, value in (("tangential", self.tangential), ("wall_tangential", self.wall_tangential)):
            if value not in TANGENTIAL_LAWS:
                raise ValueError(f"ContactSpec.{field} = {value!r}: expected one of {tuple(TANGENTIAL_LAWS)}")
        if self.particle_energy and not self.ledger:
            raise ValueError("ContactSpec.particle_energy needs ledger=True")

    @property
    def spring(self) -> bool:
        """Some contact keeps a tangential spring in its history (a spring law)."""
        return has_spring(self.tangential) or has_spring(self.wall_tangential)

    @property
    def viscous(self) -> bool:
        """Some contact's tangential force is the capped dashpot (a viscous law)."""
        return tangential_law(self.tangential).viscous or tangential_law(self.wall_tangential).viscous

    @property
    def history_free(self) -> bool:
        """Some contact's tangential force is a history-free Coulomb law (regularised or the
        paper's)."""
        return history_free(self.tangential) or history_free(self.wall_tangential)

    def layout(self) -> dict:
        """History slots this spec needs: name -> (first column, size)."""
        names = []
        if self.spring:
            names.append("tangential_spring_force")
            if self.ledger:
                names.append("tangential_spring_energy")
        coulomb = self.history_free
        tangential = self.tangential != "none" or self.wall_tangential != "none"
        if self.ledger and (self.damping or tangential):
            names.append("previous_normal")
        if self.ledger and self.damping:
            names.append("previous_normal_damping")
        if self.ledger and (coulomb or (self.spring and self.damping and self.tangential_damping)):
            names.append("previous_tangential")
        if self.ledger and coulomb:
            names.append("previous_sliding")
        out, col = {}, 0
        for name in names:
            size = HISTORY_SLOTS[name][0]
            out[name] = (col, size)
            col += size
        return out

    @property
    def history_width(self) -> int:
        return sum(size for _c, size in self.layout().values())

    @property
    def history_swap_sign(self) -> np.ndarray:
        signs = []
        for name, (_c, size) in self.layout().items():
            signs += [HISTORY_SLOTS[name][1]] * size
        return np.array(signs, dtype=np.float64)

    def canonical(self) -> str:
        parts = ["normal=hertz",
                 f"damping={'viscous' if self.damping else 'none'}"
                 + ("" if self.tangential_damping or not self.damping else "(normal only)")
                 + ("" if self.dashpot_in_cap or not self.tangential_damping else "(outside the cap)"),
                 f"tangential={self.tangential}",
                 f"wall_tangential={self.wall_tangential}",
                 f"rolling={'constant_torque' if self.rolling else 'none'}",
                 f"ledger={'on' if self.ledger else 'off'}",
                 f"particle_energy={'on' if self.particle_energy else 'off'}"]
        return " ".join(parts)
