"""Non-overlapping initial placements, reproducible from a seed."""
from __future__ import annotations

import numpy as np

from ..errors import SceneError


def lattice_pack(count: int, radius, lower, upper, seed: int = 0, gap: float = 0.05):
    """``count`` spheres on a jittered cubic lattice inside the box lower..upper.

    radius : scalar or (count,) array [m]; the lattice spacing is (1 + gap) times the largest
    diameter and each sphere is jittered randomly by up to half the spare gap, so no two
    overlap. Raises ``SceneError`` if the box cannot hold them.
    """
    rng = np.random.default_rng(seed)
    r = np.broadcast_to(np.asarray(radius, dtype=np.float64), (count,)).copy()
    lo = np.asarray(lower, dtype=np.float64)
    hi = np.asarray(upper, dtype=np.float64)
    spacing = 2.0 * r.max() * (1.0 + gap)
    dims = np.floor((hi - lo) / spacing).astype(int)
    if np.any(dims < 1) or int(np.prod(dims)) < count:
        raise SceneError(f"particles: a box {lo.tolist()}..{hi.tolist()} holds at most "
                         f"{int(np.prod(np.maximum(dims, 0)))} spheres of radius {r.max():.3g} m "
                         f"on a lattice, {count} asked")
    ix = np.arange(int(np.prod(dims)))
    grid = np.stack(np.unravel_index(ix, (dims[2], dims[1], dims[0]))[::-1], axis=1)[:count]
    # lattice sites sit half a spacing from the walls; each sphere is jittered by at most a
    # quarter of its own spare room, so it clears its neighbours and the walls
    centers = lo + 0.5 * spacing + grid * spacing
    slack = 0.25 * (spacing - 2.0 * r)[:, None]
    centers = centers + rng.uniform(-1.0, 1.0, (count, 3)) * slack
    return centers, r
