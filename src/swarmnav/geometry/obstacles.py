"""Exact ellipse-versus-obstacle tests, vectorised over many configurations.

A configuration is a row ``[x, y, theta, s, t]`` of an ``(M, 5)`` array; every test returns a
bool ``(M,)`` mask that is True where the configuration COLLIDES. Ellipses, polygons and cells
are all closed sets: touching counts as a collision.

The kernels are compiled with numba (``cache=True``): the first call in a fresh environment pays
a few seconds of compilation, later processes load the cache.

Clearance: ``margin = m > 0`` asks for MORE than ``m`` between the ellipse and every obstacle:
a configuration collides iff the closed, filled ellipse's Euclidean distance to some obstacle is
``<= m``, i.e. the obstacle meets the ellipse's offset region O (Minkowski sum with a closed disc
of radius m; not an ellipse). The test is exact, built from two cheap bounds and one exact
primitive, all in the ellipse's frame:

* outer bound: the ellipse with semi-axes ``grown_axes(s, t, m) = (s + rho m, t + rho m)``,
  ``rho = (s + t) / (2 sqrt(s t)) >= 1``, CONTAINS O. Proof, with support functions
  ``h(u) = sqrt(s^2 u1^2 + t^2 u2^2)`` and ``w(u) = s u1^2 + t u2^2``: the grown ellipse has
  ``h'^2 = h^2 + 2 d w + d^2`` for growth ``d``, the offset has ``(h + m)^2``, and ``h <= rho w``
  (equality at one direction), so ``d = rho m`` suffices. What it misses is free.
* inner bound: the ellipse ``(s + m, t + m)`` lies INSIDE O (its support function
  ``sqrt((s+m)^2 u1^2 + (t+m)^2 u2^2) <= h(u) + m``). What it meets collides.
* exact: only what lies between the two is measured. A point is within m iff it is inside the
  ellipse or its distance to the boundary is ``<= m``; with semi-axes ``a = s``, ``b = t`` that
  distance comes from the root of ``F(u) = (a x / (u + a^2))^2 + (b y / (u + b^2))^2 - 1``
  (Eberly, "Distance from a Point to an Ellipse"), found by bisection that stops as soon as the
  bracket decides ``<= m`` (the distance along the normal is increasing in ``u``). A segment
  that misses the ellipse is within m iff an endpoint is, or the foot of the support point in
  the direction of the line's normal falls inside the segment and the line's gap ``c - h(n)``
  is ``<= m`` (the distance along a segment is convex: its minimum is at an endpoint or there).

Polygons: a polygon is within m iff the centre is inside it or one of its edges is within m.
Grids: in each row the set O intersected with the row's strip is convex, so a cell of the row
meets O iff its x-range meets that set's x-projection ``[L, R]``. Cells meeting the inner
ellipse's interval (or, in rows the inner ellipse does not reach, a point of the segment from
the centre to O's topmost or bottommost point) collide; cells outside the outer ellipse's
interval are free; of the cells in between only the nearest occupied one on each side needs the
exact test (its edge facing that part, a segment, against the ellipse), since ``x <= R`` is
monotone in x. World bounds and the grid's extent use the exact offset: the half-extents grow by
exactly ``m``. With ``m = 0`` all tests reduce to the exact ellipse tests.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)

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


# -- exact distance primitives (ellipse frame: centre at the origin, axes along x and y) -----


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
def point_within(px: float, py: float, a: float, b: float, m: float) -> bool:
    """Whether the point ``(px, py)`` is within distance ``m >= 0`` of the closed, filled ellipse
    ``(x / a)^2 + (y / b)^2 <= 1`` (exact to rounding; inside counts as distance 0)."""
    x = abs(px)
    y = abs(py)
    ua = x / a
    ub = y / b
    if ua * ua + ub * ub <= 1.0:
        return True
    if m <= 0.0:
        return False
    ua = x / (a + m)
    ub = y / (b + m)
    if ua * ua + ub * ub <= 1.0:  # inside the inner ellipse (a + m, b + m), which is inside O
        return True
    d = m * (a + b) / (2.0 * math.sqrt(a * b))
    ua = x / (a + d)
    ub = y / (b + d)
    if ua * ua + ub * ub > 1.0:  # outside the grown ellipse, which contains O
        return False
    # The closest boundary point is (a^2 x / (u + a^2), b^2 y / (u + b^2)) for the root u > 0
    # of the decreasing F; the distance there is u |(x / (u + a^2), y / (u + b^2))|, increasing
    # in u. F(lo) >= 0 >= F(hi) (bounds with one term dropped, or both denominators shrunk).
    a2 = a * a
    b2 = b * b
    m2 = m * m
    lo = max(0.0, a * x - a2, b * y - b2)
    hi = math.sqrt(a2 * x * x + b2 * y * y) - min(a2, b2)
    for _ in range(1100):
        u = 0.5 * (lo + hi)
        if not (lo < u < hi):
            break
        ex = x / (u + a2)
        ey = y / (u + b2)
        d2 = u * u * (ex * ex + ey * ey)
        if a2 * ex * ex + b2 * ey * ey > 1.0:  # u below the root: the distance is above d2
            if d2 > m2:
                return False
            lo = u
        else:  # u at or above the root: the distance is at most d2
            if d2 <= m2:
                return True
            hi = u
    ex = x / (lo + a2)
    ey = y / (lo + b2)
    return lo * lo * (ex * ex + ey * ey) <= m2


@nb.njit(cache=True)
def segment_within(
    px: float, py: float, qx: float, qy: float, a: float, b: float, m: float
) -> bool:
    """Whether the closed segment p-q is within distance ``m >= 0`` of the closed, filled
    ellipse ``(x / a)^2 + (y / b)^2 <= 1`` (exact to rounding)."""
    ia = 1.0 / a
    ib = 1.0 / b
    if _segment_hits_unit_disk(px * ia, py * ib, qx * ia, qy * ib):
        return True
    if m <= 0.0:
        return False
    dx = qx - px
    dy = qy - py
    den = dx * dx + dy * dy
    if den > 0.0:
        inv = 1.0 / math.sqrt(den)
        n1 = -dy * inv
        n2 = dx * inv
        c = n1 * px + n2 * py  # signed distance of the line from the centre
        if c < 0.0:
            n1 = -n1
            n2 = -n2
            c = -c
        h = math.sqrt(a * a * n1 * n1 + b * b * n2 * n2)  # support function along n
        gap = c - h
        if gap > m:  # the whole line is farther than m
            return False
        if gap > 0.0:
            # The line misses the ellipse; its closest point to it is the foot of the support
            # point (a^2 n1, b^2 n2) / h, which is nearest within the segment if it lies on it.
            f = ((a * a * n1 / h - px) * dx + (b * b * n2 / h - py) * dy) / den
            if 0.0 <= f <= 1.0:
                return True
    # Otherwise (convex distance along the segment) the minimum is at an endpoint.
    return point_within(px, py, a, b, m) or point_within(qx, qy, a, b, m)


# -- polygons ---------------------------------------------------------------------------------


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
    margin: float = 0.0,
) -> bool:
    """One ellipse (semi-axes ``a``, ``b``) against polygons: True iff some polygon is within
    distance ``margin`` of it (exact; ``margin = 0``: the polygon meets the ellipse).

    ``verts``: all polygons' vertices concatenated, polygon p is ``verts[starts[p]:starts[p+1]]``
    (implicitly closed); ``boxes[p]`` its bounding box, used to skip far polygons.
    """
    co = math.cos(th)
    si = math.sin(th)
    m = max(margin, 0.0)
    hx = math.sqrt(a * a * co * co + b * b * si * si) + m
    hy = math.sqrt(a * a * si * si + b * b * co * co) + m
    # Edges that miss the grown ellipse (which contains the offset region) are free; edges that
    # meet the inner ellipse (a + m, b + m) (inside the offset region) collide; the rest get
    # the exact segment test. With m = 0 the three ellipses coincide.
    ag, bg = grown_axes(a, b, m)
    iga = 1.0 / ag
    igb = 1.0 / bg
    iia = 1.0 / (a + m)
    iib = 1.0 / (b + m)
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
        # (a) an edge comes within m of the ellipse (this also covers a vertex inside it);
        # (b) the centre is inside the polygon (crossing number, on the same pass over edges).
        inside = False
        qx = verts[k1 - 1, 0] - cx
        qy = verts[k1 - 1, 1] - cy
        fx = co * qx + si * qy  # ellipse frame
        fy = -si * qx + co * qy
        for e in range(k1 - k0):
            rx = verts[k0 + e, 0] - cx
            ry = verts[k0 + e, 1] - cy
            gx = co * rx + si * ry
            gy = -si * rx + co * ry
            if _segment_hits_unit_disk(fx * iga, fy * igb, gx * iga, gy * igb):
                if m <= 0.0:
                    return True
                if _segment_hits_unit_disk(fx * iia, fy * iib, gx * iia, gy * iib):
                    return True
                if segment_within(fx, fy, gx, gy, a, b, m):
                    return True
            if (ry > 0.0) != (qy > 0.0):
                if qx + (0.0 - qy) * (rx - qx) / (ry - qy) > 0.0:
                    inside = not inside
            qx = rx
            qy = ry
            fx = gx
            fy = gy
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
        out[i] = polygon_collides_one(
            configs[i, 0], configs[i, 1], configs[i, 2], configs[i, 3], configs[i, 4],
            verts, starts, boxes, margin,
        )  # fmt: skip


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

    With ``margin > 0``: where some polygon is within distance ``margin`` of it (exact).
    """
    c = _as_configs(configs)
    ps = polygons if isinstance(polygons, PolygonSet) else PolygonSet(polygons)
    out = np.zeros(c.shape[0], dtype=np.bool_)
    if len(ps) and c.shape[0]:
        _polygon_kernel(c, ps.verts, ps.starts, ps.boxes, float(margin), out)
    return out


# -- occupancy grids --------------------------------------------------------------------------


@nb.njit(cache=True)
def _grid_hits_ellipse(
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
    """The ellipse itself (no margin) against a grid: see ``grid_collides_one``."""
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


@nb.njit(cache=True, inline="always")
def _strip_interval(
    yb: float, yt: float, hy: float, ystar: float, qa: float, qb: float, qc: float
) -> tuple[float, float]:
    """x-range (relative to the centre) of an ellipse's part at heights ``[yb, yt]`` (relative),
    for an ellipse ``qa x^2 + qb x y + qc y^2 <= 1`` of vertical half-extent ``hy`` whose
    rightmost point is at height ``ystar`` (the leftmost at ``-ystar``); empty: ``lo > hi``."""
    ylo = max(yb, -hy)
    yhi = min(yt, hy)
    if ylo > yhi:
        return 1.0, -1.0
    yr = min(max(ystar, ylo), yhi)
    yl = min(max(-ystar, ylo), yhi)
    disc = qb * qb * yr * yr - 4.0 * qa * (qc * yr * yr - 1.0)
    hi = (-qb * yr + math.sqrt(max(disc, 0.0))) / (2.0 * qa)
    disc = qb * qb * yl * yl - 4.0 * qa * (qc * yl * yl - 1.0)
    lo = (-qb * yl - math.sqrt(max(disc, 0.0))) / (2.0 * qa)
    return lo, hi


@nb.njit(cache=True, inline="always")
def _ellipse_form(
    a: float, b: float, co: float, si: float
) -> tuple[float, float, float, float, float]:
    """``(qa, qb, qc, hy, ystar)`` of the ellipse ``(a, b)`` rotated by ``(co, si)``."""
    hx = math.sqrt(a * a * co * co + b * b * si * si)
    hy = math.sqrt(a * a * si * si + b * b * co * co)
    ia2 = 1.0 / (a * a)
    ib2 = 1.0 / (b * b)
    qa = co * co * ia2 + si * si * ib2
    qb = 2.0 * co * si * (ia2 - ib2)
    qc = si * si * ia2 + co * co * ib2
    return qa, qb, qc, hy, co * si * (a * a - b * b) / hx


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
    margin: float = 0.0,
) -> bool:
    """One ellipse (semi-axes ``a``, ``b``) against a grid: True iff an occupied cell is within
    distance ``margin`` of it (exact; ``margin = 0``: a cell meets the ellipse), or the
    ellipse's ``margin``-offset region leaves the grid.

    ``prefix[i, j]`` = number of occupied cells among columns < j of row i (row 0 = lowest y).
    """
    if margin <= 0.0:
        return _grid_hits_ellipse(cx, cy, th, a, b, prefix, ox, oy, res)
    m = margin
    nrows = prefix.shape[0]
    ncols = prefix.shape[1] - 1
    co = math.cos(th)
    si = math.sin(th)
    hx0 = math.sqrt(a * a * co * co + b * b * si * si)
    hy0 = math.sqrt(a * a * si * si + b * b * co * co)
    ex = hx0 + m  # exact half-extents of the offset region O
    ey = hy0 + m
    r0 = math.floor((cy - ey - oy) / res)
    r1 = math.floor((cy + ey - oy) / res)
    if r0 < 0 or r1 >= nrows:
        return True
    if math.floor((cx - ex - ox) / res) < 0 or math.floor((cx + ex - ox) / res) >= ncols:
        return True
    ag, bg = grown_axes(a, b, m)
    ga, gb, gc, ghy, gys = _ellipse_form(ag, bg, co, si)  # contains O
    na, nb_, nc, nhy, nys = _ellipse_form(a + m, b + m, co, si)  # inside O
    # O's topmost point is the ellipse's plus (0, m): relative (xtop, ey); the bottommost is
    # its mirror. The segment between them through the centre lies in O (convexity).
    xtop = co * si * (a * a - b * b) / hy0
    for r in range(r0, r1 + 1):
        yb = oy + r * res - cy
        yt = yb + res
        olo, ohi = _strip_interval(yb, yt, ghy, gys, ga, gb, gc)
        c0 = max(math.floor((cx + max(olo, -ex) - ox) / res), 0)
        c1 = min(math.floor((cx + min(ohi, ex) - ox) / res), ncols - 1)
        if c0 > c1 or prefix[r, c1 + 1] - prefix[r, c0] == 0:
            continue
        # A part [ilo, ihi] of the x-projection of O within the strip, never empty: the inner
        # ellipse's, or where it does not reach, one point of the segment through the centre.
        ilo, ihi = _strip_interval(yb, yt, nhy, nys, na, nb_, nc)
        if ilo > ihi:
            yref = yb if yb > 0.0 else yt
            ilo = xtop * yref / ey
            ihi = ilo
        i0 = max(math.floor((cx + ilo - ox) / res), c0)
        i1 = min(math.floor((cx + ihi - ox) / res), c1)
        if i0 <= i1 and prefix[r, i1 + 1] - prefix[r, i0] > 0:
            return True
        # Right of it: O's strip part reaches x iff the vertical line x meets it in the strip,
        # monotone in x, so only the leftmost occupied cell (its left edge) needs the exact test.
        j0 = max(i1 + 1, c0)
        if j0 <= c1 and prefix[r, c1 + 1] - prefix[r, j0] > 0:
            base = prefix[r, j0]
            lo = j0
            hi = c1
            while lo < hi:  # leftmost j in [j0, c1] with an occupied cell among j0..j
                mid = (lo + hi) // 2
                if prefix[r, mid + 1] > base:
                    hi = mid
                else:
                    lo = mid + 1
            x = ox + lo * res - cx
            if segment_within(
                co * x + si * yb, -si * x + co * yb, co * x + si * yt, -si * x + co * yt, a, b, m
            ):
                return True
        # Left of it: the rightmost occupied cell (its right edge).
        j1 = min(i0 - 1, c1)
        if c0 <= j1 and prefix[r, j1 + 1] - prefix[r, c0] > 0:
            top = prefix[r, j1 + 1]
            lo = c0
            hi = j1
            while lo < hi:  # rightmost j in [c0, j1] with an occupied cell among j..j1
                mid = (lo + hi + 1) // 2
                if top - prefix[r, mid] > 0:
                    lo = mid
                else:
                    hi = mid - 1
            x = ox + (lo + 1) * res - cx
            if segment_within(
                co * x + si * yb, -si * x + co * yb, co * x + si * yt, -si * x + co * yt, a, b, m
            ):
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
        out[i] = grid_collides_one(
            configs[i, 0], configs[i, 1], configs[i, 2], configs[i, 3], configs[i, 4],
            prefix, ox, oy, res, margin,
        )  # fmt: skip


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


@nb.njit(cache=True, inline="always")
def config_fits(c: np.ndarray, i: int, p: np.ndarray) -> bool:  # pragma: no cover - compiled
    """The cheap part of a configuration's validity: row ``i`` of ``c`` ``(M, 5)`` finite,
    within the shape bounds and area, and its ``margin``-offset inside the world bounds; ``p``
    = ``[s_lo, s_hi, t_lo, t_hi, min_area, xmin, ymin, xmax, ymax, margin]``."""
    x, y, th, s, t = c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4]
    finite = math.isfinite(x) and math.isfinite(y) and math.isfinite(th)
    if not (finite and math.isfinite(s) and math.isfinite(t)):
        return False
    if not (p[0] <= s <= p[1] and p[2] <= t <= p[3] and math.pi * s * t >= p[4]):
        return False
    co = math.cos(th)
    si = math.sin(th)
    hx = math.hypot(s * co, t * si) + p[9]
    hy = math.hypot(s * si, t * co) + p[9]
    return x - hx >= p[5] and x + hx <= p[7] and y - hy >= p[6] and y + hy <= p[8]


@nb.njit(cache=True, inline="always")
def config_clear_of_polygons(c, i, p, verts, starts, boxes):  # pragma: no cover - compiled
    """Whether row ``i`` of ``c`` is valid (``config_fits``) and more than ``p[9]`` from every
    polygon of a ``PolygonSet``'s arrays."""
    if not config_fits(c, i, p):
        return False
    return not polygon_collides_one(c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4], verts, starts,
                                    boxes, p[9])  # fmt: skip


@nb.njit(cache=True, inline="always")
def config_clear_of_grid(c, i, p, prefix, clear, ox, oy, res):  # pragma: no cover - compiled
    """Whether row ``i`` of ``c`` is valid (``config_fits``) and more than ``p[9]`` from every
    occupied cell of a grid (``occupancy_prefix``; ``clear``: a lower bound on each cell's
    clearance, which spares the exact test far from every obstacle)."""
    if not config_fits(c, i, p):
        return False
    rows, cols = clear.shape
    r = math.floor((c[i, 1] - oy) / res)
    k = math.floor((c[i, 0] - ox) / res)
    # Far from every obstacle: the disc of radius max(s, t) + margin around the centre is free,
    # so is the ellipse's offset; no need for the exact test.
    if 0 <= r < rows and 0 <= k < cols and clear[r, k] > max(c[i, 3], c[i, 4]) + p[9]:
        return True
    return not grid_collides_one(c[i, 0], c[i, 1], c[i, 2], c[i, 3], c[i, 4], prefix, ox, oy,
                                 res, p[9])  # fmt: skip
