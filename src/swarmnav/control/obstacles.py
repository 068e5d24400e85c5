"""Robot-level safety net against obstacles: a repulsion and the bodies' contact with walls.

The group's path is planned so that its ellipse keeps clear of obstacles; robots inside it
should never reach a wall. This module is the safety net: each robot within ``delta`` of an
obstacle is pushed away with the same barrier as the robots' mutual repulsion (eq. 4's ``F_r``,
with the obstacle as a body of zero radius), and a robot whose disc still overlaps an obstacle
after a step is moved out along the normal, its speed into the wall cancelled, and counted as a
robot–obstacle contact.

Distances are exact, to the boundary of the union of the obstacles (``geometry.walls``: its
segments binned in cells, searched in compiled code). ``obstacle_repulsion`` and
``resolve_obstacle_contacts`` are the readable NumPy forms; ``wall_forces`` and
``wall_contacts`` the engine's compiled ones, robot by robot (tested equal).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from swarmnav.control.robot import GAP_FLOOR, repulsion_magnitude
from swarmnav.geometry.walls import WallGrid, nearest_wall, nearest_walls, wall_grid

FloatArray = NDArray[np.float64]


class ObstacleField:
    """The union of a map's obstacles, with exact distances to it for points within ``reach``
    of it (``reach`` > 0: at least the repulsion's range and the robots' radius)."""

    def __init__(self, obstacles: BaseGeometry | list[BaseGeometry], reach: float) -> None:
        geom = obstacles if isinstance(obstacles, BaseGeometry) else shapely.union_all(obstacles)
        self.geometry = geom
        self.empty = bool(geom.is_empty)
        self.reach = float(reach)
        #: The compiled kernels' form (``geometry.walls.WallGrid``).
        self.walls: WallGrid = wall_grid(geom, self.reach)

    def nearest(self, points: FloatArray) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
        """``(distance, unit normal pointing away from the obstacle, inside)`` per point.

        ``distance`` is to the obstacles' boundary, ``inf`` for a point outside them farther
        than ``reach``; ``inside`` marks points within an obstacle (their normal points out of
        it, towards the nearest boundary point).
        """
        pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
        n = len(pts)
        dist, normal, inside = np.empty(n), np.empty((n, 2)), np.empty(n, dtype=np.bool_)
        nearest_walls(pts, self.walls, dist, normal, inside)
        return dist, normal, inside


class WallTerms(NamedTuple):
    """What the engine needs to keep its robots off the obstacles: the field's compiled form
    and the repulsion's range ``delta`` (centre to wall, <= the field's reach) and gain."""

    walls: WallGrid
    delta: float
    k_rep: float


#: No obstacles, in the compiled loop's types (its ``walls`` when there are none).
NO_WALLS = WallTerms(wall_grid(shapely.Polygon(), 1.0), 1.0, 0.0)


def obstacle_repulsion(
    field: ObstacleField,
    positions: FloatArray,
    radius: FloatArray,
    delta: FloatArray,
    k_rep: FloatArray,
) -> FloatArray:
    """``F_r`` from the obstacles on every robot, ``(N, 2)``; ``delta``, ``k_rep`` per robot
    (``delta`` at most the field's ``reach``).

    The gap is the distance from the disc's edge to the obstacle; the force vanishes at gap
    ``delta - r``.
    """
    dist, normal, inside = field.nearest(positions)
    near = np.isfinite(dist)
    gap = np.where(inside, -dist, dist) - radius
    gap0 = delta - radius
    mag = np.where(near, repulsion_magnitude(np.where(near, gap, gap0), gap0, k_rep, radius), 0)
    return normal * mag[:, None]


def resolve_obstacle_contacts(
    field: ObstacleField, positions: FloatArray, velocities: FloatArray, radius: FloatArray
) -> int:
    """Move robots whose disc overlaps an obstacle out of it (in place); return how many."""
    dist, normal, inside = field.nearest(positions)
    signed = np.where(inside, -dist, dist)
    hit = signed < radius * (1 - 1e-9)
    if not hit.any():
        return 0
    k, nrm = hit.nonzero()[0], normal[hit]
    positions[k] += nrm * (radius[hit] * (1 + 1e-6) - signed[hit])[:, None]
    vn = np.einsum("ij,ij->i", velocities[k], nrm)
    velocities[k] -= np.minimum(vn, 0.0)[:, None] * nrm
    return int(hit.sum())


@numba.njit(cache=True, error_model="numpy")
def wall_forces(pos, rad, walls, delta, k_rep, acc):  # pragma: no cover - compiled
    """``obstacle_repulsion`` robot by robot, added to ``acc`` ``(N, 2)`` (the engine's slots);
    ``delta`` and ``k_rep`` shared by every robot."""
    for k in range(pos.shape[0]):
        found, d, nx, ny, inside = nearest_wall(pos[k, 0], pos[k, 1], walls)
        if not found:
            continue
        r = rad[k]
        gap0 = delta - r
        gap = (-d if inside else d) - r
        if gap < gap0:
            g = max(gap, GAP_FLOOR * r)
            mag = k_rep * (1.0 / g - 1.0 / gap0) / (g * g)
            acc[k, 0] += nx * mag
            acc[k, 1] += ny * mag


@numba.njit(cache=True, error_model="numpy")
def wall_contacts(pos, vel, rad, walls):  # pragma: no cover - compiled
    """``resolve_obstacle_contacts`` robot by robot, in place; returns the robots moved."""
    hits = 0
    for k in range(pos.shape[0]):
        found, d, nx, ny, inside = nearest_wall(pos[k, 0], pos[k, 1], walls)
        if not found:
            continue
        r = rad[k]
        signed = -d if inside else d
        if signed < r * (1 - 1e-9):
            hits += 1
            push = r * (1 + 1e-6) - signed
            pos[k, 0] += nx * push
            pos[k, 1] += ny * push
            vn = vel[k, 0] * nx + vel[k, 1] * ny
            if vn < 0.0:
                vel[k, 0] -= vn * nx
                vel[k, 1] -= vn * ny
    return hits
