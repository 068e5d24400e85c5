"""Eqs. 5-7 compiled (numba): the congestion term the controller runs.

The steps and the arithmetic of ``swarmnav.control.group``'s per-pair functions, which are its
reference (tested equal): the candidate pairs from bounding circles over a cell list, the
boundaries' intersection once per pair (eq. 5's ``p`` is symmetric), then ``D(i, j)`` and
``D(j, i)``.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.control.group import CENTRE_TOL
from swarmnav.geometry.cells import overlapping_circle_pairs
from swarmnav.geometry.ellipse_kernels import contains_one, to_local_one
from swarmnav.geometry.intersection import ellipse_intersection_into

FloatArray = NDArray[np.float64]


@numba.njit(cache=True, error_model="numpy", inline="always")
def _holds(outer, inner):  # pragma: no cover - compiled
    # _nested_inner's test: inner's boundary point at parameter 0 and its centre inside outer.
    c = math.cos(inner[2])
    sn = math.sin(inner[2])
    lx = inner[3] * 1.0
    ly = inner[4] * 0.0
    bx = inner[0] + c * lx - sn * ly
    by = inner[1] + sn * lx + c * ly
    return contains_one(bx, by, outer) and contains_one(inner[0], inner[1], outer)


@numba.njit(cache=True, error_model="numpy")
def _overlap_point(m, n, pts):  # pragma: no cover - compiled
    """``overlap_point(m, n)`` compiled: ``(kind, px, py)``; kind 0 disjoint, 1 a point p that
    is the same for both groups (crossing: the centroid, nested: the inner centre), 2 the same
    curve (p is then each group's own centre)."""
    k = ellipse_intersection_into(m[0], m[1], m[2], m[3], m[4], n[0], n[1], n[2], n[3], n[4], pts)
    if k < 0:
        return 2, m[0], m[1]
    if k > 0:  # the centroid of the k points, summed in order
        px, py = pts[0, 0], pts[0, 1]
        for q in range(1, k):
            px += pts[q, 0]
            py += pts[q, 1]
        return 1, px / k, py / k
    if _holds(m, n):
        return 1, n[0], n[1]
    if _holds(n, m):
        return 1, m[0], m[1]
    return 0, 0.0, 0.0


@numba.njit(cache=True, error_model="numpy")
def _directed_deviation(m, n, m_first, px, py):  # pragma: no cover - compiled
    """``deviation_force(m, n, m_first)`` (eqs. 5 and 6) given eq. 5's point ``p``, compiled.

    The steps and arithmetic of the per-pair functions above, which are its reference (tested).
    """
    dx = m[0] - px
    dy = m[1] - py
    size = max(m[3], m[4])
    if math.hypot(dx, dy) <= CENTRE_TOL * size:
        depth = min(m[3], m[4])
        dx = m[0] - n[0]
        dy = m[1] - n[1]
        if math.hypot(dx, dy) <= CENTRE_TOL * size:
            dx = 1.0 if m_first else -1.0
            dy = 0.0
    else:  # |phi(p, m)| (ellipse.phi), p is not m's centre here
        qx, qy = to_local_one(px, py, m)
        rho = math.hypot(qx, qy)
        depth = abs(rho - m[3] * m[4] * rho / math.hypot(qx * m[4], qy * m[3]))
    norm = math.hypot(dx, dy)
    fx = depth * dx / norm
    fy = depth * dy / norm
    return fx - fy, fy + fx


@numba.njit(cache=True, error_model="numpy")
def deviation_forces_into(params, k3, out):  # pragma: no cover - compiled
    """:func:`deviation_forces` for compiled callers: written into ``out (G, 2)``; False if a
    row of ``params`` is not a valid ellipse."""
    # The sum over the candidate pairs, pair after pair: out[i] += D(i, j), then
    # out[j] += D(j, i). The boundaries' intersection is computed once per pair: eq. 5's p
    # is symmetric.
    g = params.shape[0]
    radius = np.empty(g)
    for i in range(g):
        for c in range(5):
            if not math.isfinite(params[i, c]):
                return False
        if params[i, 3] <= 0 or params[i, 4] <= 0:
            return False
        radius[i] = max(params[i, 3], params[i, 4])
        out[i, 0] = 0.0
        out[i, 1] = 0.0
    # (A contiguous copy of the centres: the layout the Python callers give, one compilation.)
    pairs = overlapping_circle_pairs(np.ascontiguousarray(params[:, :2]), radius)
    pts = np.empty((4, 2))
    for r in range(pairs.shape[0]):
        i = pairs[r, 0]
        j = pairs[r, 1]
        kind, px, py = _overlap_point(params[i], params[j], pts)
        if kind == 0:
            continue
        dx, dy = _directed_deviation(params[i], params[j], True, px, py)
        out[i, 0] += dx
        out[i, 1] += dy
        if kind == 2:
            px, py = params[j, 0], params[j, 1]
        dx, dy = _directed_deviation(params[j], params[i], False, px, py)
        out[j, 0] += dx
        out[j, 1] += dy
    for i in range(g):
        out[i, 0] *= k3[i]
        out[i, 1] *= k3[i]
    return True


def deviation_forces(params: FloatArray, k3: ArrayLike) -> FloatArray:
    """Eq. 7's congestion term for every group: ``k3_m * sum_n D(m, n)``, ``(G, 2)``.

    One compiled call over the candidate pairs (bounding circles overlapping, so the work grows
    with the pairs that can interact, not with all G^2); equal to summing ``deviation_force``
    pair by pair, in the same order (tested).
    """
    params = np.ascontiguousarray(params, dtype=float).reshape(-1, 5)
    k3 = np.array(np.broadcast_to(np.asarray(k3, dtype=float), len(params)))  # writable
    out = np.empty((len(params), 2))
    if not deviation_forces_into(params, k3, out):
        raise ValueError("ellipse parameters must be finite with positive semi-axes")
    return out
