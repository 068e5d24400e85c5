"""Signed distances from points to a map's obstacles, in compiled code.

The obstacles' boundary (any shapely geometry: the union of a polygon map's obstacles, or of an
occupancy grid's occupied cells) is cut into segments, each oriented with the obstacle on its
left, and the segments are binned in a grid of square cells: a cell lists every segment within
``reach`` of it. So the nearest boundary point of any point within ``reach`` of the boundary is
among the segments of the point's cell, and a point is tested against a handful of segments
instead of the whole map. Cells that meet an obstacle list every segment that can be nearest to
one of their points, so that a point inside an obstacle, however deep, always gets its way out.

The sign (inside an obstacle or not) comes from the nearest segment's outward normal, or, where
the nearest point is a vertex, from the vertex's *pseudo-normal* (the sum of its two edges'
outward normals): for the nearest point of a closed polygonal boundary this sign is exact
(Baerentzen and Aanaes, "Signed distance computation using the angle weighted pseudonormal",
2005, in its two-dimensional form). Distances equal shapely's ``distance`` to the boundary to
rounding (tested).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)

FloatArray = NDArray[np.float64]

#: Most cells a wall grid may have; a larger map gets larger cells.
MAX_WALL_CELLS = 1 << 22


class WallGrid(NamedTuple):
    """The oriented boundary segments of a map's obstacles, binned in square cells (the
    compiled kernels' argument; build it with ``wall_grid``).

    ``segments[q] = (x0, y0, x1, y1)`` with the obstacle on the left of ``(x0, y0) -> (x1,
    y1)``; ``outward[q]`` its unit outward normal; ``start_normal[q]`` and ``end_normal[q]``
    its end points' pseudo-normals. Cell ``(i, j)`` (``i`` along x) of side ``cell`` from
    ``origin`` lists ``members[first[j * nx + i] : first[j * nx + i + 1]]``.
    """

    segments: FloatArray
    outward: FloatArray
    start_normal: FloatArray
    end_normal: FloatArray
    origin: FloatArray
    cell: float
    nx: int
    ny: int
    first: NDArray[np.int64]
    members: NDArray[np.int32]
    reach: float


def _rings(geom: BaseGeometry) -> list[np.ndarray]:
    # Every ring of every polygon, oriented with the polygon's interior on its left (exterior
    # counter-clockwise, holes clockwise), closed (last vertex = first), without repeated
    # vertices.
    rings = []
    for poly in shapely.get_parts(shapely.orient_polygons(geom, exterior_cw=False)):
        if poly.geom_type != "Polygon" or poly.is_empty:
            continue
        for ring in (poly.exterior, *poly.interiors):
            xy = np.asarray(ring.coords, dtype=np.float64)
            keep = np.ones(len(xy), dtype=bool)
            keep[1:] = np.any(xy[1:] != xy[:-1], axis=1)
            xy = xy[keep]
            if len(xy) >= 4:
                rings.append(xy)
    return rings


def wall_grid(geom: BaseGeometry, reach: float) -> WallGrid:
    """The ``WallGrid`` of the obstacles ``geom`` (polygons whose interiors do not overlap: a
    union) for points within ``reach`` (> 0) of their boundary."""
    if not reach > 0:
        raise ValueError(f"reach must be > 0, got {reach}")
    segs, outward, start_n, end_n = [], [], [], []
    for xy in _rings(geom):
        a, b = xy[:-1], xy[1:]
        d = b - a
        length = np.hypot(d[:, 0], d[:, 1])
        # Interior on the left: the outward normal is the direction turned clockwise.
        n = np.column_stack((d[:, 1], -d[:, 0])) / length[:, None]
        prev = np.roll(n, 1, axis=0)  # the edge ending at each segment's start vertex
        vs = n + prev
        vs /= np.maximum(np.hypot(vs[:, 0], vs[:, 1]), 1e-300)[:, None]
        segs.append(np.column_stack((a, b)))
        outward.append(n)
        start_n.append(vs)
        end_n.append(np.roll(vs, -1, axis=0))
    if segs:
        seg = np.ascontiguousarray(np.vstack(segs))
        out_n, s_n, e_n = (np.ascontiguousarray(np.vstack(v)) for v in (outward, start_n, end_n))
        lo = np.minimum(seg[:, :2], seg[:, 2:]).min(axis=0) - reach
        hi = np.maximum(seg[:, :2], seg[:, 2:]).max(axis=0) + reach
    else:
        seg, out_n, s_n, e_n = (np.zeros((0, k)) for k in (4, 2, 2, 2))
        lo, hi = np.zeros(2), np.ones(2)
    span = hi - lo
    cell = float(reach)
    while math.ceil(span[0] / cell) * math.ceil(span[1] / cell) > MAX_WALL_CELLS:
        cell *= 2.0
    nx, ny = int(max(1, math.ceil(span[0] / cell))), int(max(1, math.ceil(span[1] / cell)))
    members = _bin(seg, geom, lo, cell, nx, ny, reach)
    first = np.zeros(nx * ny + 1, dtype=np.int64)
    counts = np.bincount(members[0], minlength=nx * ny) if members.size else np.zeros(nx * ny)
    first[1:] = np.cumsum(counts)
    cells = np.ascontiguousarray(members[1], dtype=np.int32)
    origin = np.asarray(lo, dtype=np.float64)
    return WallGrid(seg, out_n, s_n, e_n, origin, cell, nx, ny, first, cells, float(reach))


def _bin(seg: FloatArray, geom: BaseGeometry, lo: FloatArray, cell: float, nx: int, ny: int,
         reach: float) -> NDArray[np.int64]:  # fmt: skip
    # (2, K) pairs (cell, segment), sorted by cell: the segments within reach of each cell, and
    # for a cell that meets an obstacle, every one that can be nearest to a point of it.
    if not len(seg):
        return np.zeros((2, 0), dtype=np.int64)
    lines = shapely.linestrings(seg.reshape(-1, 2, 2))
    tree = shapely.STRtree(lines)
    i, j = np.meshgrid(np.arange(nx), np.arange(ny))
    i, j = i.ravel(), j.ravel()
    x0, y0 = lo[0] + i * cell, lo[1] + j * cell
    boxes = shapely.box(x0, y0, x0 + cell, y0 + cell)
    # A point of a cell within an obstacle may be farther than reach from the boundary: its
    # nearest segment is within (the centre's distance + half the diagonal) of the cell.
    far = np.full(nx * ny, float(reach))
    solid = np.flatnonzero(shapely.intersects(boxes, geom))
    if len(solid):
        centre = shapely.points(x0[solid] + 0.5 * cell, y0[solid] + 0.5 * cell)
        to_edge = shapely.distance(centre, shapely.boundary(geom))
        far[solid] = np.maximum(reach, to_edge + cell * math.sqrt(0.5) * (1 + 1e-9) + 1e-12)
    pairs = tree.query(boxes, predicate="dwithin", distance=far)
    order = np.lexsort((pairs[1], pairs[0]))
    return pairs[:, order].astype(np.int64)


@numba.njit(cache=True, error_model="numpy", inline="always")
def nearest_wall(px, py, walls):  # pragma: no cover - compiled
    """The nearest point of the boundary to ``(px, py)`` among its cell's segments:
    ``(found, distance, nx, ny, inside)``, the unit normal ``(nx, ny)`` pointing from the
    boundary to the point out of the obstacle (into it when ``inside``; zero at distance 0).
    ``found`` is False beyond ``walls.reach`` of every obstacle (outside the obstacles)."""
    ci = math.floor((px - walls.origin[0]) / walls.cell)
    cj = math.floor((py - walls.origin[1]) / walls.cell)
    if ci < 0 or cj < 0 or ci >= walls.nx or cj >= walls.ny:
        return False, np.inf, 0.0, 0.0, False
    c = cj * walls.nx + ci
    best = np.inf
    bq = -1
    bt = 0.0
    seg = walls.segments
    for m in range(walls.first[c], walls.first[c + 1]):
        q = walls.members[m]
        ax = seg[q, 0]
        ay = seg[q, 1]
        dx = seg[q, 2] - ax
        dy = seg[q, 3] - ay
        t = ((px - ax) * dx + (py - ay) * dy) / (dx * dx + dy * dy)
        t = min(max(t, 0.0), 1.0)
        ex = px - (ax + t * dx)
        ey = py - (ay + t * dy)
        d2 = ex * ex + ey * ey
        if d2 < best:
            best = d2
            bq = q
            bt = t
    if bq < 0:
        return False, np.inf, 0.0, 0.0, False
    ax = seg[bq, 0]
    ay = seg[bq, 1]
    ex = px - (ax + bt * (seg[bq, 2] - ax))
    ey = py - (ay + bt * (seg[bq, 3] - ay))
    if bt <= 0.0:
        sx = walls.start_normal[bq, 0]
        sy = walls.start_normal[bq, 1]
    elif bt >= 1.0:
        sx = walls.end_normal[bq, 0]
        sy = walls.end_normal[bq, 1]
    else:
        sx = walls.outward[bq, 0]
        sy = walls.outward[bq, 1]
    inside = ex * sx + ey * sy < 0.0
    d = math.sqrt(best)
    if d > walls.reach and not inside:
        return False, np.inf, 0.0, 0.0, False
    if d > 0.0:
        f = -1.0 / d if inside else 1.0 / d
        return True, d, ex * f, ey * f, inside
    return True, 0.0, 0.0, 0.0, inside


@numba.njit(cache=True, error_model="numpy")
def nearest_walls(points, walls, dist, normal, inside):  # pragma: no cover - compiled
    """``nearest_wall`` for every row of ``points`` ``(N, 2)``, into ``dist`` (inf where not
    found), ``normal`` ``(N, 2)`` and ``inside``."""
    for k in range(points.shape[0]):
        _, d, nx, ny, ins = nearest_wall(points[k, 0], points[k, 1], walls)
        dist[k] = d
        normal[k, 0] = nx
        normal[k, 1] = ny
        inside[k] = ins
