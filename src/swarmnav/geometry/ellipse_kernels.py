"""``swarmnav.geometry.ellipse``'s frame change and membership test for one point, compiled
(numba) for the kernels that need them point by point: the same arithmetic as the NumPy
functions, so the same bits."""

from __future__ import annotations

import math

import numba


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
