"""Sphere-wall contact geometry (walls are finite one-sided rectangles, ``dem_core.walls``).

A sphere over the face of a wall (its centre projects inside the rectangle) touches the face:
the overlap is R - h with h the signed distance of the centre from the plane (positive on the
sample side) and the normal is the wall's. Walls are one-sided: a contact starts only with the
centre in front of the plane (h > 0), so a sphere behind a shelf or a baffle passes under it;
but a contact that is driven across the plane goes on (``contact.model`` keeps the touch flag),
with an overlap past the radius that stops the run (the watchdog), so a sphere never passes
through a wall unnoticed. A sphere beside the face touches the nearest point of the rim, from
the sample side only: the rims close the openings of a shear box.
"""
import math

from numba import njit

from .._config import LEAF


@njit(**LEAF)
def _local(px, py, pz, center, axis1, axis2, normal):
    """The centre relative to the wall: offset r (3), height h above the plane, and the
    coordinates s1, s2 of its projection along the wall's axes [m]."""
    rx = px - center[0]
    ry = py - center[1]
    rz = pz - center[2]
    h = rx * normal[0] + ry * normal[1] + rz * normal[2]
    s1 = rx * axis1[0] + ry * axis1[1] + rz * axis1[2]
    s2 = rx * axis2[0] + ry * axis2[1] + rz * axis2[2]
    return rx, ry, rz, h, s1, s2


@njit(**LEAF)
def _from_rim(rx, ry, rz, s1, s2, axis1, axis2, half1, half2):
    """The vector from the nearest point of the rectangle (the projection clamped to it)."""
    s1 = min(max(s1, -half1), half1)
    s2 = min(max(s2, -half2), half2)
    return (rx - s1 * axis1[0] - s2 * axis2[0], ry - s1 * axis1[1] - s2 * axis2[1],
            rz - s1 * axis1[2] - s2 * axis2[2])


@njit(**LEAF)
def wall_overlap(px, py, pz, center, axis1, axis2, normal, half1, half2, radius):
    """Overlap [m] of a sphere (centre p, ``radius``) with a wall, and the unit contact normal
    (from the wall to the centre). A negative overlap is the gap; returns (overlap, nx, ny, nz, h)
    with h the signed height of the centre above the wall's plane [m]."""
    rx, ry, rz, h, s1, s2 = _local(px, py, pz, center, axis1, axis2, normal)
    if abs(s1) <= half1 and abs(s2) <= half2:
        return radius - h, normal[0], normal[1], normal[2], h
    if h <= 0.0:
        return -math.inf, normal[0], normal[1], normal[2], h
    dx, dy, dz = _from_rim(rx, ry, rz, s1, s2, axis1, axis2, half1, half2)
    d = math.sqrt(dx * dx + dy * dy + dz * dz)
    # d >= h > 0 here (the centre lies beside the face, in front of the plane)
    return radius - d, dx / d, dy / d, dz / d, h


@njit(**LEAF)
def wall_candidate(px, py, pz, center, axis1, axis2, normal, half1, half2, radius, skin):
    """Whether a sphere may touch a wall before it has moved ``skin`` / 2 (with the wall's own
    motion inside the skin, see ``neighbors``): over the face within a radius and the skin of
    its plane on either side (a contact driven across the plane goes on; a deeper one has
    stopped the run), or beside it within ``skin`` of the rim from in front of the plane or from
    up to ``skin`` behind it (such a sphere may come round in front)."""
    rx, ry, rz, h, s1, s2 = _local(px, py, pz, center, axis1, axis2, normal)
    if abs(s1) <= half1 and abs(s2) <= half2:
        return abs(h) < radius + skin
    if h <= -skin:
        return False
    dx, dy, dz = _from_rim(rx, ry, rz, s1, s2, axis1, axis2, half1, half2)
    return dx * dx + dy * dy + dz * dz < (radius + skin) * (radius + skin)
