"""Robot-level safety net against obstacles: a repulsion and the bodies' contact with walls.

The group's path is planned so that its ellipse keeps clear of obstacles; robots inside it
should never reach a wall. This module is the safety net: each robot within ``delta`` of an
obstacle is pushed away with the same barrier as the robots' mutual repulsion (eq. 4's ``F_r``,
with the obstacle as a body of zero radius), and a robot whose disc still overlaps an obstacle
after a step is moved out along the normal, its speed into the wall cancelled, and counted as a
robot–obstacle contact.

Distances are exact, computed by shapely (GEOS) against the union of the obstacles.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from swarmnav.control.robot import repulsion_magnitude

FloatArray = NDArray[np.float64]


class ObstacleField:
    """The union of a map's obstacles, with vectorised exact distances to it."""

    def __init__(self, obstacles: BaseGeometry | list[BaseGeometry]) -> None:
        geom = obstacles if isinstance(obstacles, BaseGeometry) else shapely.union_all(obstacles)
        self.geometry = geom
        self.boundary = geom.boundary
        shapely.prepare(self.geometry)
        self.empty = bool(geom.is_empty)

    def nearest(self, points: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """``(distance, unit normal pointing away from the obstacle, inside)`` per point.

        ``distance`` is to the obstacles' boundary; ``inside`` marks points within an obstacle
        (their normal points out of it, towards the nearest boundary point).
        """
        n = len(points)
        if self.empty or n == 0:
            return np.full(n, np.inf), np.zeros((n, 2)), np.zeros(n, dtype=bool)
        pts = shapely.points(points)
        inside = shapely.contains_xy(self.geometry, points[:, 0], points[:, 1])
        lines = shapely.shortest_line(pts, self.boundary)
        coords = shapely.get_coordinates(lines).reshape(n, 2, 2)
        near = coords[:, 1]
        diff = points - near
        dist = np.hypot(diff[:, 0], diff[:, 1])
        safe = np.where(dist > 0, dist, 1.0)
        normal = diff / safe[:, None]
        normal[inside] *= -1.0
        return dist, normal, inside

    def candidates(self, points: FloatArray, reach: float) -> NDArray[np.int64]:
        """Indices of points within ``reach`` of an obstacle (cheap pre-filter)."""
        if self.empty or len(points) == 0:
            return np.zeros(0, dtype=np.int64)
        near = shapely.dwithin(self.geometry, shapely.points(points), reach)
        return np.flatnonzero(near)


def obstacle_repulsion(
    field: ObstacleField,
    positions: FloatArray,
    radius: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
) -> FloatArray:
    """``F_r`` from the obstacles on every robot, ``(N, 2)``; ``delta``, ``k_rep`` per robot.

    The gap is the distance from the disc's edge to the obstacle; the force vanishes at gap
    ``delta - r``.
    """
    out = np.zeros_like(positions)
    idx = field.candidates(positions, float(np.max(delta, initial=0.0)))
    if len(idx) == 0:
        return out
    dist, normal, inside = field.nearest(positions[idx])
    gap = np.where(inside, -dist, dist) - radius[idx]
    gap0 = delta[idx] - radius[idx]
    mag = repulsion_magnitude(gap, gap0, k_rep[idx], radius[idx])
    out[idx] = normal * mag[:, None]
    return out


def resolve_obstacle_contacts(
    field: ObstacleField, positions: FloatArray, velocities: FloatArray, radius: FloatArray
) -> int:
    """Move robots whose disc overlaps an obstacle out of it (in place); return how many."""
    idx = field.candidates(positions, float(np.max(radius, initial=0.0)))
    if len(idx) == 0:
        return 0
    dist, normal, inside = field.nearest(positions[idx])
    signed = np.where(inside, -dist, dist)
    r = radius[idx]
    hit = signed < r * (1 - 1e-9)
    if not hit.any():
        return 0
    k, nrm = idx[hit], normal[hit]
    positions[k] += nrm * (r[hit] * (1 + 1e-6) - signed[hit])[:, None]
    vn = np.einsum("ij,ij->i", velocities[k], nrm)
    velocities[k] -= np.minimum(vn, 0.0)[:, None] * nrm
    return int(hit.sum())
