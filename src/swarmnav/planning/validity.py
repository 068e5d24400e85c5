"""Validity of ellipse configurations: shape constraints, world bounds and obstacles.

A configuration is valid when its numbers are finite, ``s`` and ``t`` are within the space's
bounds, ``pi s t >= min_area``, the whole ellipse's ``margin``-offset region (the points within
``margin`` of it) lies inside the map's world bounds and no obstacle is within ``margin`` of the
ellipse (exact tests of ``swarmnav.geometry.obstacles``; ``margin = 0``: no obstacle meets it).
The batch test runs as one fused numba loop (no temporaries: it checks millions of motion
states per roadmap); ``is_valid_one`` is the same test for a single state from Python.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

import numba as nb
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.geometry.obstacles import (
    PolygonSet,
    config_clear_of_grid,
    config_clear_of_polygons,
    grid_collides_one,
    occupancy_prefix,
    polygon_collides_one,
)
from swarmnav.planning.maps import Map, OccupancyGrid, PolygonMap
from swarmnav.planning.space import EllipseStateSpace

BoolArray = NDArray[np.bool_]


@runtime_checkable
class ValidityChecker(Protocol):
    """Anything that says which of many configurations ``(M, 5)`` are valid, bool ``(M,)``."""

    def is_valid(self, configs: ArrayLike) -> BoolArray: ...


def _writable(a: ArrayLike) -> NDArray[np.float64]:
    # Contiguous float64, and writable: numba compiles every kernel apart for read-only arrays
    # (a frozen path, a broadcast), seconds of compiling for the same machine code.
    out = np.ascontiguousarray(a, dtype=np.float64)
    return out if out.flags.writeable else out.copy()


@nb.njit(cache=True)
def _valid_polygons(
    c: np.ndarray, p: np.ndarray, verts: np.ndarray, starts: np.ndarray, boxes: np.ndarray,
    out: np.ndarray,
) -> None:  # fmt: skip
    for i in range(c.shape[0]):
        out[i] = config_clear_of_polygons(c, i, p, verts, starts, boxes)


@nb.njit(cache=True)
def _valid_grid(
    c: np.ndarray, p: np.ndarray, prefix: np.ndarray, clear: np.ndarray, ox: float, oy: float,
    res: float, out: np.ndarray,
) -> None:  # fmt: skip
    for i in range(c.shape[0]):
        out[i] = config_clear_of_grid(c, i, p, prefix, clear, ox, oy, res)


#: Stretches pending in one motion's certificate, at most (each halving adds one).
_STACK = 64


@nb.njit(cache=True, inline="always")
def _clear(c, p, kind, verts, starts, boxes, prefix, clear, ox, oy, res):  # pragma: no cover
    if kind == 0:
        return config_clear_of_polygons(c, 0, p, verts, starts, boxes)
    return config_clear_of_grid(c, 0, p, prefix, clear, ox, oy, res)


@nb.njit(cache=True)
def _certify(
    a, d, n, rate, cap, p, kind, verts, starts, boxes, prefix, clear, ox, oy, res, ok
):  # fmt: skip  # pragma: no cover - compiled
    # planning.motion's certificate, motion by motion: each of the n stretches checked at its
    # middle with the margin grown by rate * half-length, halved depth first while it keeps
    # the plain margin; a motion stops at its first broken state.
    c = np.empty((1, 5))
    q = p.copy()
    fs = np.empty(_STACK)
    hs = np.empty(_STACK)
    for e in range(a.shape[0]):
        spent = 0
        good = True
        for k in range(n[e]):
            fs[0] = (k + 0.5) / n[e]
            hs[0] = 0.5 / n[e]
            top = 1
            while top > 0:
                top -= 1
                f = fs[top]
                h = hs[top]
                for j in range(5):
                    c[0, j] = a[e, j] + f * d[e, j]
                q[9] = p[9] + rate[e] * h
                if _clear(c, q, kind, verts, starts, boxes, prefix, clear, ox, oy, res):
                    continue
                q[9] = p[9]
                if not _clear(c, q, kind, verts, starts, boxes, prefix, clear, ox, oy, res):
                    good = False
                    break
                spent += 2
                if spent > cap[e] or top + 2 > _STACK:
                    good = False
                    break
                h *= 0.5
                fs[top] = f + h
                hs[top] = h
                fs[top + 1] = f - h
                hs[top + 1] = h
                top += 2
            if not good:
                break
        ok[e] = good


_NO_VERTS, _NO_STARTS, _NO_BOXES = np.zeros((0, 2)), np.zeros(1, dtype=np.int64), np.zeros((0, 4))
_NO_PREFIX, _NO_CLEAR = np.zeros((1, 1), dtype=np.int32), np.zeros((1, 1))


class _BaseChecker:
    """Shape bounds, then the whole ellipse inside the world, then the obstacle test.

    The obstacle test runs only on configurations that passed the cheap tests, which also
    keeps non-positive or non-finite semi-axes away from it.
    """

    def __init__(self, space: EllipseStateSpace, world_bounds: tuple, margin: float) -> None:
        if not margin >= 0:
            raise ValueError(f"margin must be >= 0, got {margin}")
        self.space = space
        self.world_bounds = tuple(float(v) for v in world_bounds)
        self.margin = float(margin)
        self._params = np.array(
            [*space.s_bounds, *space.t_bounds, space.min_area, *self.world_bounds, self.margin],
            dtype=np.float64,
        )

    @property
    def params(self) -> NDArray[np.float64]:
        """The compiled test's parameters (``geometry.obstacles.config_fits``'s ``p``)."""
        return self._params

    def _kernel(self, configs: NDArray[np.float64], out: BoolArray) -> None:
        raise NotImplementedError

    def is_valid(self, configs: ArrayLike) -> BoolArray:
        """Valid mask of configurations ``(M, 5)`` (a single ``(5,)`` row is accepted)."""
        c = _writable(configs)
        if c.ndim == 1:
            c = c.reshape(1, -1)
        if c.ndim != 2 or c.shape[1] != 5:
            raise ValueError(f"configurations must be an (M, 5) array, got shape {c.shape}")
        out = np.empty(c.shape[0], dtype=np.bool_)
        if c.shape[0]:
            self._kernel(c, out)
        return out

    def certify_motions(
        self, a: ArrayLike, d: ArrayLike, n: ArrayLike, rate: ArrayLike, cap: ArrayLike
    ) -> BoolArray:
        """Which straight motions ``a[e] -> a[e] + d[e]`` keep the margin all along, by
        ``planning.motion``'s certificate: ``n[e]`` stretches, ``rate[e]`` its bound ``L``,
        ``cap[e]`` the most states its halvings may add."""
        a = _writable(a).reshape(-1, 5)
        d = _writable(d).reshape(-1, 5)
        n = np.ascontiguousarray(n, dtype=np.int64)
        rate = np.ascontiguousarray(rate, dtype=np.float64)
        cap = np.ascontiguousarray(cap, dtype=np.int64)
        ok = np.empty(a.shape[0], dtype=np.bool_)
        if a.shape[0]:
            _certify(a, d, n, rate, cap, self._params, *self._obstacle_arrays(), ok)
        return ok

    def _obstacle_arrays(self) -> tuple:
        # (kind, verts, starts, boxes, prefix, clear, ox, oy, res) for _certify
        raise NotImplementedError

    def is_valid_one(self, x: float, y: float, theta: float, s: float, t: float) -> bool:
        """The same test for one configuration, without arrays (a few microseconds a call).

        For callers that can only test one state at a time, such as OMPL's planners.
        """
        return not self.why_invalid(x, y, theta, s, t)

    def why_invalid(self, x: float, y: float, theta: float, s: float, t: float) -> str:
        """Why one configuration is invalid, for a user ("" when it is valid)."""
        sp = self.space
        if not all(math.isfinite(v) for v in (x, y, theta, s, t)):
            return "its numbers are not all finite"
        if not (sp.s_bounds[0] <= s <= sp.s_bounds[1] and sp.t_bounds[0] <= t <= sp.t_bounds[1]):
            return (f"its semi-axes ({s:g}, {t:g}) are outside the shape bounds "
                    f"[{sp.s_bounds[0]:g}, {sp.s_bounds[1]:g}]")  # fmt: skip
        if not math.pi * s * t >= sp.min_area:
            return f"its area {math.pi * s * t:.4g} is below the group's least {sp.min_area:.4g}"
        co, si = math.cos(theta), math.sin(theta)
        hx = math.hypot(s * co, t * si) + self.margin
        hy = math.hypot(s * si, t * co) + self.margin
        xmin, ymin, xmax, ymax = self.world_bounds
        if x - hx < xmin or x + hx > xmax or y - hy < ymin or y + hy > ymax:
            return f"it is not {self.margin:g} m inside the map's edge"
        if self._collides_one(x, y, theta, s, t):
            return f"it comes within the margin ({self.margin:g} m) of an obstacle or unknown space"
        return ""

    def _collides_one(self, x: float, y: float, theta: float, s: float, t: float) -> bool:
        raise NotImplementedError


class PolygonValidityChecker(_BaseChecker):
    """Exact test against a ``PolygonMap``; ``margin``: exact clearance, see geometry.obstacles."""

    def __init__(self, space: EllipseStateSpace, world: PolygonMap, margin: float = 0.0) -> None:
        super().__init__(space, world.bounds, margin)
        self.map = world
        self._polys = PolygonSet(world.obstacles)

    @property
    def polygons(self) -> PolygonSet:
        """The map's obstacles as the compiled test reads them."""
        return self._polys

    def _kernel(self, configs: NDArray[np.float64], out: BoolArray) -> None:
        p = self._polys
        _valid_polygons(configs, self._params, p.verts, p.starts, p.boxes, out)

    def _obstacle_arrays(self) -> tuple:
        p = self._polys
        return 0, p.verts, p.starts, p.boxes, _NO_PREFIX, _NO_CLEAR, 0.0, 0.0, 1.0

    def _collides_one(self, x: float, y: float, theta: float, s: float, t: float) -> bool:
        p = self._polys
        m = self.margin
        return bool(polygon_collides_one(x, y, theta, s, t, p.verts, p.starts, p.boxes, m))


class GridValidityChecker(_BaseChecker):
    """Test exact to the cell against an ``OccupancyGrid`` (outside the grid is occupied)."""

    def __init__(self, space: EllipseStateSpace, world: OccupancyGrid, margin: float = 0.0) -> None:
        super().__init__(space, world.bounds, margin)
        self.map = world
        self._prefix = occupancy_prefix(world.occupied)
        self._clear = clearance_lower_bound(world)

    @property
    def grid_arrays(self) -> tuple[NDArray[np.int32], NDArray[np.float64]]:
        """``(occupancy_prefix, clearance_lower_bound)`` of the map, as the compiled test
        reads them."""
        return self._prefix, self._clear

    def _kernel(self, configs: NDArray[np.float64], out: BoolArray) -> None:
        g = self.map
        ox, oy = g.origin
        _valid_grid(configs, self._params, self._prefix, self._clear, ox, oy, g.resolution, out)

    def _obstacle_arrays(self) -> tuple:
        g = self.map
        ox, oy = g.origin
        return (1, _NO_VERTS, _NO_STARTS, _NO_BOXES, self._prefix, self._clear, float(ox),
                float(oy), float(g.resolution))  # fmt: skip

    def _collides_one(self, x: float, y: float, theta: float, s: float, t: float) -> bool:
        g = self.map
        ox, oy = g.origin
        pre, res, m = self._prefix, g.resolution, self.margin
        return bool(grid_collides_one(x, y, theta, s, t, pre, ox, oy, res, m))


def clearance_lower_bound(grid: OccupancyGrid) -> NDArray[np.float64]:
    """Per cell, a lower bound on the distance from ANY point of it to the nearest occupied cell
    or to the grid's outside: the distance between cell centres (exact Euclidean distance
    transform) less a cell's diagonal (half of it from the point to its cell's centre, half from
    the occupied cell's centre to its nearest point)."""
    free = np.pad(~grid.occupied, 1, constant_values=False)
    dist = ndimage.distance_transform_edt(free)[1:-1, 1:-1]
    return np.ascontiguousarray((dist - math.sqrt(2.0)) * grid.resolution, dtype=np.float64)


def make_checker(
    space: EllipseStateSpace, world: Map, margin: float = 0.0
) -> PolygonValidityChecker | GridValidityChecker:
    """The checker for a map of either kind."""
    if isinstance(world, PolygonMap):
        return PolygonValidityChecker(space, world, margin)
    if isinstance(world, OccupancyGrid):
        return GridValidityChecker(space, world, margin)
    raise TypeError(f"unsupported map type {type(world).__name__}")
