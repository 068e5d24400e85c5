"""``swarmnav.geometry.ellipse``'s frame change and membership test for one point, compiled
(numba) for the kernels that need them point by point: the same arithmetic as the NumPy
functions, so the same bits."""

from __future__ import annotations

import math

import numba
import numpy as np

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)


@numba.njit(cache=True, error_model="numpy", inline="always")
def to_local_one(px, py, e):  # pragma: no cover - compiled
    """``ellipse.to_local`` of point ``(px, py)`` for the ellipse row ``e = [x, y, theta, s,
    t]``: ``(lx, ly)``."""
    dx = px - e[0]
    dy = py - e[1]
    c = math.cos(e[2])
    sn = math.sin(e[2])
    return c * dx + sn * dy, -sn * dx + c * dy


@numba.njit(cache=True, error_model="numpy", inline="always")
def contains_one(px, py, e):  # pragma: no cover - compiled
    """``ellipse.contains`` of point ``(px, py)`` for the ellipse row ``e``."""
    qx, qy = to_local_one(px, py, e)
    return (qx / e[3]) ** 2 + (qy / e[4]) ** 2 < 1.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def goal_frames(ellipses):  # pragma: no cover - compiled
    """Each ellipse row ``[x, y, theta, s, t]`` of ``ellipses`` ``(G, 5)`` with its angle's
    cosine and sine: ``(G, 7)``, for ``in_frame`` to test many points without a cosine and a
    sine each."""
    out = np.empty((ellipses.shape[0], 7))
    for q in range(ellipses.shape[0]):
        for c in range(5):
            out[q, c] = ellipses[q, c]
        out[q, 5] = math.cos(ellipses[q, 2])
        out[q, 6] = math.sin(ellipses[q, 2])
    return out


@numba.njit(cache=True, error_model="numpy", inline="always")
def in_frame(px, py, frames, q):  # pragma: no cover - compiled
    """``contains_one(px, py, e)`` for ellipse ``q`` of ``goal_frames``' rows: the same
    arithmetic, so the same bits."""
    dx = px - frames[q, 0]
    dy = py - frames[q, 1]
    c = frames[q, 5]
    sn = frames[q, 6]
    qx, qy = c * dx + sn * dy, -sn * dx + c * dy
    return (qx / frames[q, 3]) ** 2 + (qy / frames[q, 4]) ** 2 < 1.0
