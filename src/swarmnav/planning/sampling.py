"""Workspace-guided sampling of narrow passages for the ellipse.

Uniform sampling alone almost never lands a vertex inside a gap narrower than the group: there
the ellipse must be centred near the gap's axis, aligned with it, and stretched to the right
shape all at once (on the corridor problem about 1 valid sample in 10^4 is inside the passage;
a connected chain through it needs dozens). ``PassageSampler`` finds the gaps in the workspace
and proposes ellipses threaded through them:

1. rasterise free space (the grid itself, or the polygons at ``cell``) and take the Euclidean
   distance transform: clearance ``c`` and nearest obstacle point of every free cell;
2. keep ridge cells (medial axis: a 4-neighbour's nearest obstacle point is more than ``c``
   away from this cell's) with ``c - margin`` between the smallest semi-axis and the largest:
   gaps the group passes only in some orientations and shapes (a doorway), not in every one;
3. drop corners: the passage's axis (perpendicular to the direction to the nearest obstacle)
   must be free for ``2 c`` both ways;
4. propose ellipses with the narrow semi-axis at most ``c - margin``, the long one along the
   axis, the area just above the minimum, centred anywhere along the axis with the gap point
   inside.

Proposals still go through the exact validity checker; the raster only biases where to look.
"""

from __future__ import annotations

import math

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from swarmnav.planning.maps import Map, OccupancyGrid, PolygonMap
from swarmnav.planning.space import EllipseStateSpace

FloatArray = NDArray[np.float64]

#: Standard deviation of the angle around the passage axis (rad).
ANGLE_NOISE = 0.05


def free_raster(
    world: Map, cell: float | None = None, max_cells: int = 1_000_000
) -> tuple[NDArray[np.bool_], tuple[float, float], float]:
    """Free-space raster ``(free (H, W) row 0 = lowest y, origin, cell)`` of a map.

    A grid is its own raster (coarsened by blocks above ``max_cells``). Polygons are sampled at
    cell centres (a polygon thinner than a
    cell may be missed: the raster only guides sampling, it never decides validity).
    """
    if isinstance(world, OccupancyGrid):
        occ = world.occupied
        f = math.ceil(math.sqrt(occ.size / max_cells))
        if f <= 1:
            return ~occ, world.origin, world.resolution
        # Too big for a distance transform: f x f blocks, occupied if any cell is.
        h, w = occ.shape
        padded = np.ones((math.ceil(h / f) * f, math.ceil(w / f) * f), dtype=bool)
        padded[:h, :w] = occ
        blocks = padded.reshape(padded.shape[0] // f, f, padded.shape[1] // f, f).any(axis=(1, 3))
        return ~blocks, world.origin, world.resolution * f
    if not isinstance(world, PolygonMap):
        raise TypeError(f"unsupported map type {type(world).__name__}")
    xmin, ymin, xmax, ymax = world.bounds
    area = (xmax - xmin) * (ymax - ymin)
    cell = float(cell) if cell else 0.05
    cell = max(cell, math.sqrt(area / max_cells))
    w = max(1, math.ceil((xmax - xmin) / cell))
    h = max(1, math.ceil((ymax - ymin) / cell))
    xs = xmin + (np.arange(w) + 0.5) * cell
    ys = ymin + (np.arange(h) + 0.5) * cell
    gx, gy = np.meshgrid(xs, ys)
    occ = np.zeros((h, w), dtype=bool)
    for poly in world.shapely_obstacles():
        occ |= shapely.intersects_xy(poly, gx, gy)
    return ~occ, (xmin, ymin), cell


def smallest_semi_axis(space: EllipseStateSpace) -> float:
    """The smallest semi-axis any valid ellipse of ``space`` can have.

    ``min(s, t)`` is at least the lower shape bound, and the area bound ``pi s t >= min_area``
    with the other semi-axis at its upper bound.
    """
    lo = min(space.s_bounds[0], space.t_bounds[0])
    hi = max(space.s_bounds[1], space.t_bounds[1])
    return max(lo, space.min_area / (math.pi * hi))


class FreeSpaceSampler:
    """Uniform configurations whose centre lies where a valid ellipse's centre can be.

    A valid ellipse's centre is at least ``smallest_semi_axis(space) + margin`` from every
    obstacle and from the map's edge. Cells of the free raster whose centre is closer than that
    (less a cell's diagonal, so that no possible centre is excluded) are never sampled: on a
    map that is mostly unknown or occupied, draws are not wasted there. Within the usable cells
    the centre is uniform; angle and semi-axes are uniform as in ``EllipseStateSpace.sample``.
    ``len(sampler)`` is the number of usable cells (0: no valid configuration exists).
    """

    def __init__(
        self, space: EllipseStateSpace, world: Map, margin: float = 0.0, cell: float | None = None
    ) -> None:
        self.space = space
        free, (ox, oy), h = free_raster(world, cell)
        padded = np.pad(free, 1, constant_values=False)  # outside the map is an obstacle
        dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1] * h
        need = smallest_semi_axis(space) + float(margin)
        # A valid centre p in a cell: the nearest (raster) obstacle cell is at most a cell's
        # diagonal farther from the cell's centre than from p's true nearest obstacle (coarsened
        # grids included); rasterised polygons may reach half a cell beyond their cells. An
        # obstacle cell has distance 0, so it is usable only when the slack covers ``need``.
        slack = h * math.sqrt(2.0) * (1.0 if isinstance(world, OccupancyGrid) else 1.5)
        usable = dist >= need - slack
        self.usable = usable
        self.origin = (ox, oy)
        ii, jj = np.nonzero(usable)
        x0 = ox + jj * h
        y0 = oy + ii * h
        # Clip the cells to the space's centre bounds.
        xmin, ymin, xmax, ymax = space.bounds
        self._lo = np.stack((np.maximum(x0, xmin), np.maximum(y0, ymin)), axis=1)
        self._hi = np.stack((np.minimum(x0 + h, xmax), np.minimum(y0 + h, ymax)), axis=1)
        keep = (self._hi > self._lo).all(axis=1)
        self._lo, self._hi = self._lo[keep], self._hi[keep]
        area = (self._hi - self._lo).prod(axis=1)
        self._cum = np.cumsum(area)
        self.cell = h
        #: Share of the space's centre box that can hold a valid centre.
        self.free_fraction = (
            float(self._cum[-1] / ((xmax - xmin) * (ymax - ymin))) if len(area) else 0.0
        )

    def __len__(self) -> int:
        return len(self._cum)

    def can_hold(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether centres ``(M, 2)`` lie in usable cells (False outside the raster)."""
        p = np.asarray(xy, dtype=float).reshape(-1, 2)
        j = np.floor((p[:, 0] - self.origin[0]) / self.cell).astype(np.int64)
        i = np.floor((p[:, 1] - self.origin[1]) / self.cell).astype(np.int64)
        rows, cols = self.usable.shape
        inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
        out = np.zeros(len(p), dtype=bool)
        out[inside] = self.usable[i[inside], j[inside]]
        return out

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` candidate configurations ``(n, 5)`` (not checked)."""
        out = self.space.sample(rng, n)
        k = np.searchsorted(self._cum, rng.random(n) * self._cum[-1], side="right")
        k = np.minimum(k, len(self._cum) - 1)
        lo, hi = self._lo[k], self._hi[k]
        out[:, :2] = lo + (hi - lo) * rng.random((n, 2))
        return out


class PassageSampler:
    """Proposes ellipse configurations threaded through the workspace's narrow gaps.

    ``len(sampler)`` is the number of gap points found; 0 means the map has no gap of interest
    and ``sample`` must not be called.
    """

    def __init__(
        self, space: EllipseStateSpace, world: Map, cell: float | None = None, margin: float = 0.0
    ) -> None:
        self.space = space
        self.margin = float(margin)
        free, (ox, oy), h = free_raster(world, cell)
        rows, cols = free.shape
        # Outside the map counts as an obstacle: pad with a ring of occupied cells.
        padded = np.pad(free, 1, constant_values=False)
        dist, (ni, nj) = ndimage.distance_transform_edt(padded, return_indices=True)
        dist = dist[1:-1, 1:-1] * h - 0.5 * h  # centre-to-centre -> to the cell's edge
        nx = ox + (nj[1:-1, 1:-1] - 0.5) * h  # padded index -1 + 0.5: obstacle cell centre
        ny = oy + (ni[1:-1, 1:-1] - 0.5) * h

        s_lo, s_hi = space.s_bounds
        t_lo, t_hi = space.t_bounds
        r_area = math.sqrt(space.min_area / math.pi)
        # Gaps measured from the obstacles: the ellipse itself must keep ``margin`` from them.
        c_min = min(s_lo, t_lo) + self.margin
        c_max = max(r_area, max(s_hi, t_hi)) + self.margin
        cand = free & (dist >= c_min) & (dist <= c_max)
        ridge = np.zeros_like(cand)
        for axis in (0, 1):
            for step in (1, -1):
                sx = np.roll(nx, step, axis=axis)
                sy = np.roll(ny, step, axis=axis)
                ridge |= np.hypot(sx - nx, sy - ny) > dist
        cand &= ridge
        ii, jj = np.nonzero(cand)
        px = ox + (jj + 0.5) * h
        py = oy + (ii + 0.5) * h
        c = dist[ii, jj]
        ux = px - nx[ii, jj]
        uy = py - ny[ii, jj]
        norm = np.hypot(ux, uy)
        norm[norm == 0] = 1.0
        ex, ey = -uy / norm, ux / norm  # along the passage

        def is_free(x: FloatArray, y: FloatArray) -> NDArray[np.bool_]:
            j = np.floor((x - ox) / h).astype(np.int64)
            i = np.floor((y - oy) / h).astype(np.int64)
            inside = (i >= 0) & (i < rows) & (j >= 0) & (j < cols)
            out = np.zeros(len(x), dtype=bool)
            out[inside] = free[i[inside], j[inside]]
            return out

        # March along the axis both ways (a thin wall must not be jumped over).
        keep = np.ones(len(px), dtype=bool)
        for k in range(1, math.ceil(2.0 * c_max / h) + 1):
            d = np.minimum(k * h, 2.0 * c)
            keep &= is_free(px + d * ex, py + d * ey) & is_free(px - d * ex, py - d * ey)
        self.points = np.stack((px[keep], py[keep]), axis=1)
        self.clearance = c[keep]
        self.axis_angle = np.arctan2(ey[keep], ex[keep])
        self.cell = h

    def __len__(self) -> int:
        return len(self.points)

    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` candidate configurations ``(n, 5)`` through random gap points (not checked)."""
        sp = self.space
        k = rng.integers(0, len(self.points), n)
        p = self.points[k] + rng.uniform(-0.5 * self.cell, 0.5 * self.cell, (n, 2))
        c = self.clearance[k] - self.margin
        theta = self.axis_angle[k] + rng.normal(0.0, ANGLE_NOISE, n)
        # Half the proposals put s along the passage, half t (their bounds may differ).
        along_t = rng.random(n) < 0.5
        long_lo = np.where(along_t, sp.t_bounds[0], sp.s_bounds[0])
        long_hi = np.where(along_t, sp.t_bounds[1], sp.s_bounds[1])
        narrow_lo = np.where(along_t, sp.s_bounds[0], sp.t_bounds[0])
        narrow_hi = np.where(along_t, sp.s_bounds[1], sp.t_bounds[1])
        # The narrow semi-axis must fit the gap and still allow the area with the long one.
        n_lo = np.maximum(narrow_lo, sp.min_area / (math.pi * long_hi))
        n_hi = np.maximum(np.minimum(narrow_hi, c), n_lo)
        narrow = rng.uniform(n_lo, n_hi)
        # The long semi-axis: just above what the area needs, most of the time.
        l_lo = np.clip(sp.min_area / (math.pi * narrow), long_lo, long_hi)
        longer = l_lo + (long_hi - l_lo) * rng.random(n) ** 3
        # Centre anywhere along the axis with the gap point inside the ellipse.
        nu = rng.uniform(-1.0, 1.0, n) * longer
        cx = p[:, 0] + nu * np.cos(theta)
        cy = p[:, 1] + nu * np.sin(theta)
        s = np.where(along_t, narrow, longer)
        t = np.where(along_t, longer, narrow)
        th = np.where(along_t, theta + 0.5 * math.pi, theta)
        th = (th + 0.5 * math.pi) % math.pi - 0.5 * math.pi
        return np.stack((cx, cy, th, s, t), axis=1)
