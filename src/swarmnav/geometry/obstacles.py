"""Exact ellipse-versus-obstacle tests, vectorised over many configurations.

A configuration is a row ``[x, y, theta, s, t]`` of an ``(M, 5)`` array; every test returns a
bool ``(M,)`` mask that is True where the configuration COLLIDES. Ellipses, polygons and cells
are all closed sets: touching counts as a collision.

The kernels are compiled with numba (``cache=True``): the first call in a fresh environment pays
a few seconds of compilation, later processes load the cache.

Clearance: ``margin = m > 0`` asks for at least ``m`` between the ellipse and every obstacle,
i.e. the ellipse's offset region (Minkowski sum with a disc of radius m, not an ellipse) must be
free. Obstacles are tested against the ellipse with semi-axes ``(s + rho m, t + rho m)``,
``rho = (s + t) / (2 sqrt(s t)) >= 1``, which CONTAINS that offset region, so the test is
conservative. (The ellipse ``(s + m, t + m)`` would not be: it lies inside the offset region and
misses obstacles near the tips of an elongated ellipse.) Proof, with support functions
``h(u) = sqrt(s^2 u1^2 + t^2 u2^2)`` and ``w(u) = s u1^2 + t u2^2``: the grown ellipse has
``h'^2 = h^2 + 2 d w + d^2`` for growth ``d``, the offset has ``(h + m)^2``, and ``h <= rho w``
(equality at one direction), so ``d = rho m`` suffices. It over-asks by at most ``(rho - 1) m``
(rho = 1 for a circle, 1.22 for s/t = 3.7, 1.46 for s/t = 6.4). World bounds use the exact
offset: the half-extents grow by exactly ``m``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

BoolArray = NDArray[np.bool_]
FloatArray = NDArray[np.float64]


def _as_configs(configs: ArrayLike) -> FloatArray:
    c = np.ascontiguousarray(configs, dtype=np.float64)
    if c.ndim == 1:
        c = c.reshape(1, -1)
    if c.ndim != 2 or c.shape[1] != 5:
        raise ValueError(f"configurations must be an (M, 5) array, got shape {c.shape}")
    return c


def half_extents(configs: ArrayLike, margin: float = 0.0) -> FloatArray:
    """Axis-aligned half-extents ``(hx, hy)`` of each ellipse grown by ``margin``, ``(M, 2)``.

    ``hx = sqrt(s^2 cos^2 theta + t^2 sin^2 theta) + margin``, ``hy = sqrt(s^2 sin^2 theta +
    t^2 cos^2 theta) + margin``: exact, the (offset) ellipse touches its bounding box.
    """
    c = _as_configs(configs)
    s = c[:, 3]
    t = c[:, 4]
    co, si = np.cos(c[:, 2]), np.sin(c[:, 2])
    return np.stack((np.hypot(s * co, t * si), np.hypot(s * si, t * co)), axis=-1) + margin


def inflation_factor(s: ArrayLike, t: ArrayLike) -> FloatArray:
    """``rho = (s + t) / (2 sqrt(s t))``: semi-axes ``+ rho m`` contain the m-offset region."""
    s = np.asarray(s, dtype=float)
    t = np.asarray(t, dtype=float)
    return (s + t) / (2.0 * np.sqrt(s * t))


@nb.njit(cache=True, inline="always")
def grown_axes(s: float, t: float, margin: float) -> tuple[float, float]:
    """Semi-axes of the ellipse that contains the ``margin``-offset of ellipse ``(s, t)``."""
    if margin <= 0.0:
        return s, t
    d = margin * (s + t) / (2.0 * math.sqrt(s * t))
    return s + d, t + d


def inside_bounds(configs: ArrayLike, bounds: Sequence[float], margin: float = 0.0) -> BoolArray:
    """True where the whole (closed) ellipse lies inside ``bounds = (xmin, ymin, xmax, ymax)``."""
    c = _as_configs(configs)
    h = half_extents(c, margin)
    xmin, ymin, xmax, ymax = (float(b) for b in bounds)
    return (
        (c[:, 0] - h[:, 0] >= xmin)
        & (c[:, 0] + h[:, 0] <= xmax)
        & (c[:, 1] - h[:, 1] >= ymin)
        & (c[:, 1] + h[:, 1] <= ymax)
    )


# -- polygons ---------------------------------------------------------------------------------


@nb.njit(cache=True, inline="always")
def _segment_hits_unit_disk(ax: float, ay: float, bx: float, by: float) -> bool:
    """Whether the closed segment a-b comes within distance 1 of the origin."""
    dx = bx - ax
    dy = by - ay
    den = dx * dx + dy * dy
    f = 0.0
    if den > 0.0:
        f = -(ax * dx + ay * dy) / den
        if f < 0.0:
            f = 0.0
        elif f > 1.0:
            f = 1.0
    px = ax + f * dx
    py = ay + f * dy
    return px * px + py * py <= 1.0


@nb.njit(cache=True)
def polygon_collides_one(
    cx: float,
    cy: float,
    th: float,
    a: float,
    b: float,
    verts: np.ndarray,
    starts: np.ndarray,
    boxes: np.ndarray,
) -> bool:
    """One ellipse (semi-axes ``a``, ``b``, already grown for a margin) against polygons.

    ``verts``: all polygons' vertices concatenated, polygon p is ``verts[starts[p]:starts[p+1]]``
    (implicitly closed); ``boxes[p]`` its bounding box, used to skip far polygons.
    """
    co = math.cos(th)
    si = math.sin(th)
    hx = math.sqrt(a * a * co * co + b * b * si * si)
    hy = math.sqrt(a * a * si * si + b * b * co * co)
    ia = 1.0 / a
    ib = 1.0 / b
    for p in range(starts.shape[0] - 1):
        if (
            cx + hx < boxes[p, 0]
            or cx - hx > boxes[p, 2]
            or cy + hy < boxes[p, 1]
            or cy - hy > boxes[p, 3]
        ):
            continue
        k0 = starts[p]
        k1 = starts[p + 1]
        # (a) an edge meets the ellipse: in the ellipse's unit-disk frame the edge comes within
        # distance 1 of the origin; this also covers a vertex inside the ellipse. (b) the
        # centre is inside the polygon (crossing number, on the same pass over the edges).
        inside = False
        qx = verts[k1 - 1, 0] - cx
        qy = verts[k1 - 1, 1] - cy
        ux = (co * qx + si * qy) * ia
        uy = (-si * qx + co * qy) * ib
        for e in range(k1 - k0):
            rx = verts[k0 + e, 0] - cx
            ry = verts[k0 + e, 1] - cy
            vx = (co * rx + si * ry) * ia
            vy = (-si * rx + co * ry) * ib
            if _segment_hits_unit_disk(ux, uy, vx, vy):
                return True
            if (ry > 0.0) != (qy > 0.0):
                if qx + (0.0 - qy) * (rx - qx) / (ry - qy) > 0.0:
                    inside = not inside
            qx = rx
            qy = ry
            ux = vx
            uy = vy
        if inside:
            return True
    return False


@nb.njit(cache=True)
def _polygon_kernel(
    configs: np.ndarray,
    verts: np.ndarray,
    starts: np.ndarray,
    boxes: np.ndarray,
    margin: float,
    out: np.ndarray,
) -> None:
    for i in range(configs.shape[0]):
        a, b = grown_axes(configs[i, 3], configs[i, 4], margin)
        out[i] = polygon_collides_one(
            configs[i, 0], configs[i, 1], configs[i, 2], a, b, verts, starts, boxes
        )


class PolygonSet:
    """Obstacle polygons packed for the collision kernel.

    ``polygons`` is a sequence of ``(n_i, 2)`` vertex arrays (either orientation, implicitly
    closed, simple). Validation of the polygons is the map's job (``planning.maps``).
    """

    def __init__(self, polygons: Sequence[ArrayLike]) -> None:
        arrays = [np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in polygons]
        if arrays:
            self.verts = np.ascontiguousarray(np.concatenate(arrays, axis=0))
        else:
            self.verts = np.zeros((0, 2))
        self.starts = np.concatenate(([0], np.cumsum([len(a) for a in arrays]))).astype(np.int64)
        self.boxes = np.array(
            [[a[:, 0].min(), a[:, 1].min(), a[:, 0].max(), a[:, 1].max()] for a in arrays],
            dtype=np.float64,
        ).reshape(-1, 4)

    def __len__(self) -> int:
        return len(self.starts) - 1


def ellipse_polygons_collide(
    configs: ArrayLike, polygons: PolygonSet | Sequence[ArrayLike], margin: float = 0.0
) -> BoolArray:
    """True where the closed ellipse meets some closed polygon (exact, no approximation).

    With ``margin > 0``: where the grown ellipse of ``grown_axes`` does (conservative).
    """
    c = _as_configs(configs)
    ps = polygons if isinstance(polygons, PolygonSet) else PolygonSet(polygons)
    out = np.zeros(c.shape[0], dtype=np.bool_)
    if len(ps) and c.shape[0]:
        _polygon_kernel(c, ps.verts, ps.starts, ps.boxes, float(margin), out)
    return out


# -- occupancy grids --------------------------------------------------------------------------


@nb.njit(cache=True)
def grid_collides_one(
    cx: float,
    cy: float,
    th: float,
    a: float,
    b: float,
    prefix: np.ndarray,
    ox: float,
    oy: float,
    res: float,
) -> bool:
    """One ellipse (semi-axes ``a``, ``b``, already grown for a margin) against a grid.

    ``prefix[i, j]`` = number of occupied cells among columns < j of row i (row 0 = lowest y);
    leaving the grid counts as a collision.
    """
    # For each grid row the ellipse overlaps, the ellipse's intersection with the row's strip
    # is convex, so an occupied cell of that row meets the ellipse iff the cell's x-range meets
    # the x-projection [lo, hi] of that intersection: exact for closed cells, no per-cell test.
    # The rightmost x of the ellipse at height y is concave in y (the leftmost convex), so over
    # the strip it is reached at the clamp of the overall rightmost point's height.
    nrows = prefix.shape[0]
    ncols = prefix.shape[1] - 1
    co = math.cos(th)
    si = math.sin(th)
    hx = math.sqrt(a * a * co * co + b * b * si * si)
    hy = math.sqrt(a * a * si * si + b * b * co * co)
    # Implicit form A dx^2 + B dx dy + C dy^2 = 1 about the centre.
    ia2 = 1.0 / (a * a)
    ib2 = 1.0 / (b * b)
    qa = co * co * ia2 + si * si * ib2
    qb = 2.0 * co * si * (ia2 - ib2)
    qc = si * si * ia2 + co * co * ib2
    # Height (relative to the centre) of the rightmost point; the leftmost is its mirror.
    ystar = co * si * (a * a - b * b) / hx
    r0 = math.floor((cy - hy - oy) / res)
    r1 = math.floor((cy + hy - oy) / res)
    if r0 < 0 or r1 >= nrows:
        return True
    for r in range(r0, r1 + 1):
        ylo = max(oy + r * res - cy, -hy)
        yhi = min(oy + (r + 1) * res - cy, hy)
        if ylo > yhi:
            continue
        yr = min(max(ystar, ylo), yhi)
        yl = min(max(-ystar, ylo), yhi)
        disc = qb * qb * yr * yr - 4.0 * qa * (qc * yr * yr - 1.0)
        hi = (-qb * yr + math.sqrt(max(disc, 0.0))) / (2.0 * qa)
        disc = qb * qb * yl * yl - 4.0 * qa * (qc * yl * yl - 1.0)
        lo = (-qb * yl - math.sqrt(max(disc, 0.0))) / (2.0 * qa)
        c0 = math.floor((cx + lo - ox) / res)
        c1 = math.floor((cx + hi - ox) / res)
        if c0 < 0 or c1 >= ncols:
            return True
        if prefix[r, c1 + 1] - prefix[r, c0] > 0:
            return True
    return False


@nb.njit(cache=True)
def _grid_kernel(
    configs: np.ndarray,
    prefix: np.ndarray,
    ox: float,
    oy: float,
    res: float,
    margin: float,
    out: np.ndarray,
) -> None:
    for i in range(configs.shape[0]):
        a, b = grown_axes(configs[i, 3], configs[i, 4], margin)
        out[i] = grid_collides_one(
            configs[i, 0], configs[i, 1], configs[i, 2], a, b, prefix, ox, oy, res
        )


def occupancy_prefix(occupied: ArrayLike) -> NDArray[np.int32]:
    """Row-wise prefix counts of an ``(H, W)`` occupancy array (row 0 = lowest y)."""
    occ = np.asarray(occupied, dtype=bool)
    prefix = np.zeros((occ.shape[0], occ.shape[1] + 1), dtype=np.int32)
    np.cumsum(occ, axis=1, out=prefix[:, 1:])
    return prefix


def ellipse_grid_collide(
    configs: ArrayLike,
    occupied: ArrayLike | None,
    origin: Sequence[float],
    resolution: float,
    margin: float = 0.0,
    prefix: NDArray[np.int32] | None = None,
) -> BoolArray:
    """True where the closed ellipse meets an occupied closed cell, or leaves the grid.

    ``occupied`` is ``(H, W)`` with row 0 the LOWEST y; cell ``(i, j)`` is the square
    ``[ox + j r, ox + (j+1) r] x [oy + i r, oy + (i+1) r]``. Pass a precomputed ``prefix``
    (``occupancy_prefix``) to skip recomputing it on every call.
    """
    c = _as_configs(configs)
    if prefix is None:
        if occupied is None:
            raise ValueError("either occupied or prefix is needed")
        prefix = occupancy_prefix(occupied)
    out = np.zeros(c.shape[0], dtype=np.bool_)
    if c.shape[0]:
        _grid_kernel(
            c, prefix, float(origin[0]), float(origin[1]), float(resolution), float(margin), out
        )
    return out
