"""Pair parameters: the (n_mat, n_mat, N_PARAM) table the kernels read.

Each pair of materials (particle-particle or particle-wall) has an ``Interaction``: sliding
friction mu [1], rolling friction mu_r [m], normal damping given as a restitution coefficient e
or as Dn [1], and tangential damping Dt [1]. Entries may name "*" to match any material; the
most specific entry wins.

Tangential damping is off unless given (Dt = 0): the paper gives no value, the Mindlin spring
dissipates through slip on its own, and a tangential dashpot is a second, rate-dependent
friction. Given, it acts inside the Coulomb limit (|F_spring + F_dashpot| <= mu F_cn) unless the
scene asks for the paper's form (``model.coulomb_limit = "spring"``: only the spring is
capped). The Coulomb-only model, which is a dashpot below its cap, borrows Dt = Dn when none
is given.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import SceneError
from ..materials import Material, effective_modulus, effective_shear_modulus
from .damping import damping_from_restitution
from .columns import N_PARAM, P_DN, P_DT, P_E, P_G, P_MU, P_MUR


@dataclass(frozen=True)
class Interaction:
    pair: tuple = ("*", "*")
    friction: float = 0.0
    rolling_friction: float = 0.0
    restitution: float | None = None
    normal_damping: float | None = None
    tangential_damping: float | None = None

    def validate(self, where: str) -> None:
        if not (math.isfinite(self.friction) and self.friction >= 0):
            raise SceneError(f"{where}.friction = {self.friction!r}: must be finite and >= 0")
        if not (math.isfinite(self.rolling_friction) and self.rolling_friction >= 0):
            raise SceneError(f"{where}.rolling_friction = {self.rolling_friction!r}: must be finite and >= 0 [m]")
        if self.restitution is not None and self.normal_damping is not None:
            raise SceneError(f"{where}: give restitution or normal_damping, not both")
        if self.restitution is not None and not (0 < self.restitution <= 1):
            raise SceneError(f"{where}.restitution = {self.restitution!r}: must lie in (0, 1]")
        for name in ("normal_damping", "tangential_damping"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v >= 0):
                raise SceneError(f"{where}.{name} = {v!r}: must be finite and >= 0")

    @property
    def dn(self) -> float:
        if self.normal_damping is not None:
            return float(self.normal_damping)
        if self.restitution is not None:
            return damping_from_restitution(float(self.restitution))
        return 0.0

    @property
    def dt(self) -> float:
        return 0.0 if self.tangential_damping is None else float(self.tangential_damping)


def resolve(interactions, a: str, b: str) -> Interaction:
    """The most specific interaction for materials a and b (exact pair > one wildcard > "*")."""
    best, score = None, -1
    for it in interactions:
        p, q = it.pair
        for x, y in ((p, q), (q, p)):
            if x in (a, "*") and y in (b, "*"):
                s = (x == a) + (y == b)
                if s > score:
                    best, score = it, s
    return best if best is not None else Interaction()


def build_table(materials: list[Material], interactions) -> np.ndarray:
    n = len(materials)
    table = np.zeros((n, n, N_PARAM))
    for a in range(n):
        for b in range(n):
            ma, mb = materials[a], materials[b]
            it = resolve(interactions, ma.name, mb.name)
            if ma.rigid and mb.rigid:
                continue  # two walls never meet
            table[a, b, P_E] = effective_modulus(ma, mb)
            table[a, b, P_G] = effective_shear_modulus(ma, mb)
            table[a, b, P_MU] = it.friction
            table[a, b, P_MUR] = it.rolling_friction
            table[a, b, P_DN] = it.dn
            table[a, b, P_DT] = it.dt
    return table
