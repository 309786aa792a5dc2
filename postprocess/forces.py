"""Force networks and fabric from the frame contacts (paper Fig. 10 and 16), and wall forces.

Contacts come from the CF ragged array (``frame_contacts``); ``contact_j >= n_particle`` is a
wall (index ``contact_j - n_particle``). A force-network segment joins the centres of two
touching particles (or a particle centre and its wall contact point), projected on the x-z
plane; its width is proportional to the magnitude of the normal force.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from energy._io import frame_contacts, frame_index, has_contacts, n_particle, open_dataset, shear_names, wall_names

_AXIS = {"x": 0, "y": 1, "z": 2}


def _plane(plane):
    if len(plane) != 2 or any(c not in _AXIS for c in plane) or plane[0] == plane[1]:
        raise ValueError(f"plane must be two distinct letters of 'xyz', e.g. 'xz'; got {plane!r}")
    return _AXIS[plane[0]], _AXIS[plane[1]]


def _contacts(ds, k):
    if not has_contacts(ds):
        raise ValueError("the dataset has no contacts (it was written with output.contacts = false)")
    c = frame_contacts(ds, k)
    n = n_particle(ds)
    out = {"i": np.asarray(c["contact_i"].values, dtype=np.int64),
           "j": np.asarray(c["contact_j"].values, dtype=np.int64),
           "fn": np.asarray(c["contact_force_normal"].values, dtype=float).reshape(-1, 3),
           "ft": np.asarray(c["contact_force_tangential"].values, dtype=float).reshape(-1, 3),
           "point": np.asarray(c["contact_point"].values, dtype=float).reshape(-1, 3),
           "overlap": np.asarray(c["contact_overlap"].values, dtype=float),
           "sliding": np.asarray(c["contact_sliding"].values).astype(bool) if "contact_sliding" in c
           else np.zeros(c.sizes["contact"], bool)}
    out["wall"] = out["j"] >= n
    return out


def force_network(ds, frame=-1, *, time=None, displacement=None, plane="xz", include_walls=True,
                  slab=None):
    """Contact segments of one frame, projected on ``plane``.

    Parameters
    ----------
    ds : xarray.Dataset or path
    frame / time [s] / displacement [m] : which frame (see ``energy.frame_index``)
    plane : two axes, default "xz"
    include_walls : keep the particle-wall contacts
    slab : (lo, hi) [m] along the third axis: keep contacts whose contact point lies in it

    Returns
    -------
    xarray.Dataset over ``segment``: a0, b0 (first end), a1, b1 (second end) [m] in the plane's
    axes, force_normal and force_tangential magnitudes [N], i, j, is_wall, sliding; attributes
    frame, time, plane.
    """
    import xarray as xr

    ds = open_dataset(ds)
    a, b = _plane(plane)
    k = frame_index(ds, frame, time=time, displacement=displacement)
    c = _contacts(ds, k)
    pos = np.asarray(ds["position"].isel(frame=k).values, dtype=float)
    keep = np.ones(c["i"].size, bool) if include_walls else ~c["wall"]
    if slab is not None:
        third = 3 - a - b
        keep &= (c["point"][:, third] >= slab[0]) & (c["point"][:, third] <= slab[1])
    i, j, wall = c["i"][keep], c["j"][keep], c["wall"][keep]
    p0 = pos[i]
    p1 = np.where(wall[:, None], c["point"][keep], pos[np.where(wall, 0, j)])
    fn = np.linalg.norm(c["fn"][keep], axis=1)
    ft = np.linalg.norm(c["ft"][keep], axis=1)
    names = "xyz"
    return xr.Dataset(
        {"a0": ("segment", p0[:, a], {"units": "m", "long_name": f"{names[a]} of the first end"}),
         "b0": ("segment", p0[:, b], {"units": "m", "long_name": f"{names[b]} of the first end"}),
         "a1": ("segment", p1[:, a], {"units": "m", "long_name": f"{names[a]} of the second end"}),
         "b1": ("segment", p1[:, b], {"units": "m", "long_name": f"{names[b]} of the second end"}),
         "force_normal": ("segment", fn, {"units": "N"}), "force_tangential": ("segment", ft, {"units": "N"}),
         "i": ("segment", i), "j": ("segment", j), "is_wall": ("segment", wall),
         "sliding": ("segment", c["sliding"][keep])},
        attrs={"frame": k, "time": float(ds["frame_time"].values[k]), "plane": plane})


def line_widths(force, max_width=3.0, min_width=0.05):
    """Line widths [points] proportional to the force magnitude (the largest gets ``max_width``)."""
    f = np.asarray(force, dtype=float)
    top = float(f.max()) if f.size else 0.0
    if top <= 0:
        return np.full(f.shape, min_width)
    return np.maximum(max_width * f / top, min_width)


@dataclass
class Fabric:
    """Contact-normal orientation statistics of one frame."""

    angle_edges: np.ndarray   # [rad] bin edges in [0, 2 pi)
    counts: np.ndarray        # contacts per bin (each normal counted at theta and theta + pi)
    weights: np.ndarray       # sum of |F_n| per bin [N]
    tensor: np.ndarray        # (3, 3) fabric tensor <n n> [1]
    anisotropy: float         # in-plane: (l1 - l2) / (l1 + l2) of the 2-D fabric tensor [1]
    principal_angle: float    # [rad] direction of the major in-plane principal axis
    n_contacts: int
    plane: str

    @property
    def angle_centres(self):
        return 0.5 * (self.angle_edges[1:] + self.angle_edges[:-1])


def contact_normals(ds, frame=-1, include_walls=False):
    """Unit contact normals (from j to i; for walls from the contact point to the centre) and
    the normal-force magnitudes [N] of one frame."""
    ds = open_dataset(ds)
    k = frame_index(ds, frame)
    c = _contacts(ds, k)
    pos = np.asarray(ds["position"].isel(frame=k).values, dtype=float)
    keep = np.ones(c["i"].size, bool) if include_walls else ~c["wall"]
    i, j, wall = c["i"][keep], c["j"][keep], c["wall"][keep]
    other = np.where(wall[:, None], c["point"][keep], pos[np.where(wall, 0, j)])
    d = pos[i] - other
    norm = np.linalg.norm(d, axis=1)
    good = norm > 0
    n = d[good] / norm[good, None]
    return n, np.linalg.norm(c["fn"][keep][good], axis=1)


def fabric(ds, frame=-1, *, plane="xz", bins=36, include_walls=False):
    """Polar histogram of the contact-normal orientation in ``plane`` and the fabric tensor.

    The angle is theta = atan2(n_b, n_a) in the plane (a, b); a normal is undirected, so each is
    counted at theta and theta + pi (the rose is centrally symmetric). Normals perpendicular to
    the plane have no angle and are left out of the rose (not of the 3-D ``tensor``).
    """
    a, b = _plane(plane)
    if int(bins) < 4 or int(bins) % 2:
        raise ValueError("bins must be an even number >= 4")
    n, fn = contact_normals(ds, frame, include_walls)
    edges = np.linspace(0.0, 2 * np.pi, int(bins) + 1)
    inplane = np.hypot(n[:, a], n[:, b]) > 1e-9     # normals along the third axis have no angle
    theta = np.mod(np.arctan2(n[inplane, b], n[inplane, a]), 2 * np.pi)
    both = np.concatenate([theta, np.mod(theta + np.pi, 2 * np.pi)])
    counts, _ = np.histogram(both, edges)
    weights, _ = np.histogram(both, edges, weights=np.concatenate([fn[inplane], fn[inplane]]))
    tensor = (n[:, :, None] * n[:, None, :]).mean(axis=0) if n.size else np.zeros((3, 3))
    m = n[:, [a, b]]
    norm = np.linalg.norm(m, axis=1)
    m = m[norm > 0] / norm[norm > 0, None]
    if m.size:
        t2 = (m[:, :, None] * m[:, None, :]).mean(axis=0)
        lam, vec = np.linalg.eigh(t2)
        aniso = float((lam[1] - lam[0]) / (lam[1] + lam[0]))
        ang = float(np.mod(np.arctan2(vec[1, 1], vec[0, 1]), np.pi))
    else:
        aniso, ang = 0.0, 0.0
    return Fabric(angle_edges=edges, counts=counts, weights=weights, tensor=tensor, anisotropy=aniso,
                  principal_angle=ang, n_contacts=int(n.shape[0]), plane=plane)


def wall_forces(ds):
    """Forces the walls exert on the particles, per wall, over time [N] (xarray.Dataset with
    ``total``, ``normal``, ``tangential`` (time, wall, xyz); minus the stored force on the wall)."""
    import xarray as xr

    ds = open_dataset(ds)
    out = xr.Dataset(coords={"time": ds["time"], "wall": ("wall", wall_names(ds)), "xyz": ("xyz", list("xyz"))})
    for key, name in (("total", "wall_force"), ("normal", "wall_force_normal"), ("tangential", "wall_force_tangential")):
        if name in ds:
            out[key] = (("time", "wall", "xyz"), -np.asarray(ds[name].values, dtype=float),
                        {"units": "N", "long_name": f"{key} force of the wall on the particles"})
    return out


def formula5_from_walls(ds, part="total"):
    """F_st and F_sb [N] recomputed from the per-wall forces (a cross-check of the stored
    Formula-5 series): F_st = sum over the upper walls of F^x, F_sb = -sum over the lower
    walls, with F the force of the wall on the particles. Upper / lower walls (pieces: a wall
    and its rim) are those the Formula-5 tables name; None when the dataset has none of them.
    ``part``: "total" (default), or "normal" / "tangential" for the contribution of the walls'
    normal-contact forces or of their friction alone (the two add up to the total)."""
    ds = open_dataset(ds)
    names = wall_names(ds)
    var = {"total": "wall_force", "normal": "wall_force_normal", "tangential": "wall_force_tangential"}
    if part not in var:
        raise ValueError(f"part must be one of {tuple(var)}, got {part!r}")
    if var[part] not in ds:
        return None
    f = -np.asarray(ds[var[part]].values, dtype=float)[:, :, 0]
    from .shear import formula5_entry

    def members(table):
        ws = [w for v in table.values() for w in formula5_entry(v)[0]]
        return [names.index(w) for w in dict.fromkeys(ws) if w in names]

    up, lo = members(shear_names.FORMULA5_UPPER), members(shear_names.FORMULA5_LOWER)
    if not up or not lo:
        return None
    return {"F_st": f[:, up].sum(axis=1), "F_sb": -f[:, lo].sum(axis=1)}
