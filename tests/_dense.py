"""An independent check of a path's margin, state by state, with shapely.

The path is cut into states no more than 2 mm apart in position and in shape and 0.002 rad in
angle; each state's ellipse is an inscribed 256-gon; a state violates the margin when an
obstacle (an occupied cell's square, a polygon, or the outside of the map) comes within the
margin of it. Nothing here uses the project's validity kernels.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import shapely

from _util import ellipse_polygons
from swarmnav.planning.maps import OccupancyGrid, PolygonMap

STEP = 0.002
SIDES = 256


def dense_states(configs: np.ndarray, step: float = STEP) -> np.ndarray:
    """States along the straight motions between ``configs`` (theta the shortest way modulo
    pi), ends included, at most ``step`` apart in x, y, s, t and in theta."""
    c = np.asarray(configs, dtype=float).reshape(-1, 5)
    out = [c[:1]]
    for a, b in itertools.pairwise(c):
        d = b - a
        d[2] = (d[2] + math.pi / 2) % math.pi - math.pi / 2
        n = max(1, math.ceil(max(math.hypot(d[0], d[1]), *np.abs(d[2:])) / step))
        f = np.arange(1, n + 1) / n
        out.append(a + f[:, None] * d)
    return np.vstack(out)


def _frame(bounds, width: float) -> list:
    xmin, ymin, xmax, ymax = bounds
    w = width
    return [shapely.box(xmin - w, ymin - w, xmax + w, ymin), shapely.box(xmin - w, ymax, xmax + w,
            ymax + w), shapely.box(xmin - w, ymin, xmin, ymax), shapely.box(xmax, ymin,
            xmax + w, ymax)]  # fmt: skip


def obstacles(world: OccupancyGrid | PolygonMap, width: float = 10.0) -> shapely.STRtree:
    """The map's obstacles and its outside, as a tree: a grid's occupied cells that border a
    free one (the nearest point of an obstacle is on such a cell), or a map's polygons."""
    if isinstance(world, PolygonMap):
        geoms = [shapely.Polygon(p) for p in world.obstacles]
    else:
        occ = np.asarray(world.occupied, dtype=bool)
        free = np.pad(~occ, 1, constant_values=False)
        border = occ & (free[:-2, 1:-1] | free[2:, 1:-1] | free[1:-1, :-2] | free[1:-1, 2:])
        rows, cols = np.nonzero(border)
        r, (ox, oy) = world.resolution, world.origin
        geoms = list(shapely.box(ox + cols * r, oy + rows * r, ox + (cols + 1) * r,
                                 oy + (rows + 1) * r))  # fmt: skip
    return shapely.STRtree(geoms + _frame(world.bounds, width))


def margin_violations(
    world: OccupancyGrid | PolygonMap, configs: np.ndarray, margin: float, step: float = STEP
) -> tuple[int, int, float]:
    """``(violating states, states checked, worst depth inside the margin in m)`` of the path
    ``configs`` on ``world``."""
    tree = obstacles(world)
    states = dense_states(configs, step)
    bad: set[int] = set()
    worst = 0.0
    for lo in range(0, len(states), 4096):
        polys = ellipse_polygons(states[lo : lo + 4096], SIDES)  # inscribed
        hit = tree.query(polys, predicate="dwithin", distance=margin)
        if hit.shape[1]:
            d = shapely.distance(polys[hit[0]], tree.geometries[hit[1]])
            inside = d < margin * (1.0 - 1e-9)
            bad.update((lo + hit[0][inside]).tolist())
            if inside.any():
                worst = max(worst, float(margin - d[inside].min()))
    return len(bad), len(states), worst
