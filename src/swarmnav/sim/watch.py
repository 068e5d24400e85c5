"""The traffic rules' quiet steps, in compiled code.

``planning.traffic.Traffic`` runs after every step of several groups on a map: the free-space
filter, then the deadlock watch. On most steps neither does anything but keep count: every
ellipse is clear of the map and of the others, every group is on its way and gaining ground or
within its patience. ``quiet_step`` tells such a step apart and does its counting (each group's
best remaining path length, and the step it last gained ground) exactly as ``Traffic`` would, so
that the fused engine can run whole stretches of steps between two that need the rules in
Python. Any other step is left to ``Traffic``, untouched.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.geometry.obstacles import config_clear_of_grid, config_clear_of_polygons

FloatArray = NDArray[np.float64]

#: ``TrafficWatch.kind``: the map's kind.
POLYGON_MAP, GRID_MAP = 0, 1
#: ``TrafficWatch.mode`` of a group on its way (``Traffic``'s ``GO``).
GOING = 0


class TrafficWatch(NamedTuple):
    """What ``quiet_step`` reads of ``Traffic`` (its arrays, shared: it updates ``best`` and
    ``since`` in place) and of the map.

    ``checks[g]``: group ``g``'s validity parameters (``geometry.obstacles.config_fits``'s
    ``p``, its margin last); the map's polygons (``verts``, ``starts``, ``boxes``) or grid
    (``prefix``, ``clear``, ``origin``, ``resolution``), by ``kind``. ``tails[g, w]``: the centre
    path length from waypoint ``w`` of ``g`` to its last. ``before``: the ellipses before the
    step (the loop keeps it, for the filter in Python). ``wake[g]``: the waypoint index at which
    group ``g`` lets a group held by the schedule go on (``planning.schedule``).
    """

    on: bool
    keep_free: bool
    kind: int
    checks: FloatArray
    verts: FloatArray
    starts: NDArray[np.int64]
    boxes: FloatArray
    prefix: NDArray[np.int32]
    clear: FloatArray
    origin: FloatArray
    resolution: float
    tails: FloatArray
    best: FloatArray
    since: NDArray[np.int64]
    mode: NDArray[np.int64]
    stuck: NDArray[np.bool_]
    progress: float
    window: int
    before: FloatArray
    wake: NDArray[np.int64]


def no_watch(n_groups: int) -> TrafficWatch:
    """A ``TrafficWatch`` that is off (no map), of the compiled loop's types."""
    g = n_groups
    return TrafficWatch(False, False, POLYGON_MAP, np.zeros((g, 10)), np.zeros((0, 2)),
                        np.zeros(1, dtype=np.int64), np.zeros((0, 4)),
                        np.zeros((1, 1), dtype=np.int32), np.zeros((1, 1)), np.zeros(2), 1.0,
                        np.zeros((g, 1)), np.zeros(g), np.zeros(g, dtype=np.int64),
                        np.zeros(g, dtype=np.int64), np.zeros(g, dtype=np.bool_), 0.0, 1,
                        np.zeros((g, 5)), np.zeros(g, dtype=np.int64))  # fmt: skip


@numba.njit(cache=True, error_model="numpy")
def quiet_step(
    watch, params, waypoints, n_waypoints, waypoint_index, arrived, step
):  # pragma: no cover
    """Whether step ``step`` (just made: ``params`` are the new ellipses) needs nothing of the
    traffic rules but their counting; if so, the counting is done (``watch.best`` and
    ``watch.since``), else nothing is changed. Always True when the watch is off."""
    if not watch.on:
        return True
    g_n = params.shape[0]
    for g in range(g_n):
        if watch.mode[g] != GOING or watch.stuck[g]:
            return False
        if waypoint_index[g] >= watch.wake[g]:  # a held group may go on
            return False
    if watch.keep_free:
        for g in range(g_n):
            # The filter looks at a group that is not clear of the map with its margin...
            if not _clear_of_map(watch, params, g):
                return False
            # ... or whose bounding circle meets another's (Traffic._needs_filter).
            r = max(params[g, 3], params[g, 4])
            for h in range(g_n):
                if h == g:
                    continue
                rh = max(params[h, 3], params[h, 4])
                d = math.hypot(params[g, 0] - params[h, 0], params[g, 1] - params[h, 1])
                if d < (r + rh) * (1 + 1e-9) + 1e-12:
                    return False
    # The deadlock watch: a group that neither arrived nor gained ground for a window acts.
    for g in range(g_n):
        if arrived[g]:
            continue
        gained = _remaining(watch, params, waypoints, n_waypoints, waypoint_index, g) <= (
            watch.best[g] - watch.progress
        )
        if not gained and step - watch.since[g] >= watch.window:
            return False
    for g in range(g_n):
        rem = _remaining(watch, params, waypoints, n_waypoints, waypoint_index, g)
        if rem <= watch.best[g] - watch.progress:
            watch.best[g] = rem
            watch.since[g] = step
    return True


@numba.njit(cache=True, error_model="numpy", inline="always")
def _remaining(watch, params, waypoints, n_waypoints, waypoint_index, g):  # pragma: no cover
    # Traffic.remaining for group g: to its current waypoint, then along its path.
    i = min(waypoint_index[g], n_waypoints[g] - 1)
    d = math.hypot(params[g, 0] - waypoints[g, i, 0], params[g, 1] - waypoints[g, i, 1])
    return d + watch.tails[g, i]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _clear_of_map(watch, params, g):  # pragma: no cover - compiled
    # Group g's checker's batch test (planning.validity), on the map's kind.
    p = watch.checks[g]
    if watch.kind == GRID_MAP:
        ox, oy = watch.origin[0], watch.origin[1]
        return config_clear_of_grid(params, g, p, watch.prefix, watch.clear, ox, oy,
                                    watch.resolution)  # fmt: skip
    return config_clear_of_polygons(params, g, p, watch.verts, watch.starts, watch.boxes)
