"""Congestion control between groups (eqs. 5-7).

For groups ``m`` and ``n``, ``p`` is the centroid of the ``z`` points where their boundaries meet.
The repulsive force on ``m`` (eq. 5) has magnitude ``|phi(p, a_m)|`` (the penetration depth of
``p`` in ``m``) and points from ``p`` towards ``m``'s centre; the rotational force (eq. 6) is
``Rg = (-Fy, Fx)``, perpendicular to it, so that two groups meeting head on both turn to their
right and pass each other; ``D = Fg + Rg``. Eq. 7 adds ``k3 * sum_n D(m, n)`` to the PD law
(goal attraction ``F_goal`` and damping ``-k4 dg/dt``) of the abstraction's centre.

The cases eq. 5 leaves open, decided here:

* ``z = 0``, disjoint: ``Fg = 0``.
* ``z = 0`` but one ellipse inside the other (nested): ``p`` is the inner ellipse's centre.
* ``z = inf`` (the same curve): ``p`` is the common centre.
* ``p`` at (or within 1e-9 of) ``m``'s centre, so that "from p towards m" has no direction: the
  direction is from ``n``'s centre to ``m``'s; if the centres coincide too, a fixed direction by
  group order (``+x`` for the lower index, ``-x`` for the higher), so the pair still separates.
  The magnitude is then ``|phi(centre)| = min(s, t)``, the deepest possible.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.geometry.cells import overlapping_circle_pairs, overlapping_circles
from swarmnav.geometry.ellipse import Ellipse, phi
from swarmnav.geometry.intersection import ellipse_intersection_into, intersection_centroid

FloatArray = NDArray[np.float64]

#: Below this distance (relative to the ellipse's size) p counts as being at the centre.
CENTRE_TOL = 1e-9


def _nested_inner(a: Ellipse, b: Ellipse) -> Ellipse | None:
    """With no boundary crossing, the ellipse lying inside the other, or None if disjoint."""
    if a.contains(b.boundary(1))[0] and a.contains(b.centre[None])[0]:
        return b
    if b.contains(a.boundary(1))[0] and b.contains(a.centre[None])[0]:
        return a
    return None


def overlap_point(a: Ellipse, b: Ellipse) -> tuple[float, FloatArray | None]:
    """``(z, p)``: the number of boundary crossings and the point eq. 5 evaluates.

    ``p`` is None when the ellipses do not overlap at all.
    """
    z, p = intersection_centroid(a, b)
    if math.isinf(z):
        return z, a.centre
    if z == 0:
        inner = _nested_inner(a, b)
        return 0, None if inner is None else inner.centre
    return z, p


def repulsive_force(m: Ellipse, n: Ellipse, m_first: bool = True) -> FloatArray:
    """Eq. 5: ``Fg(m, n)``, the force on group ``m`` from its overlap with ``n``.

    ``m_first`` says whether ``m`` comes before ``n`` in the group order (for the tie-break).
    """
    _, p = overlap_point(m, n)
    if p is None:
        return np.zeros(2)
    direction = m.centre - p
    size = max(m.s, m.t)
    if np.hypot(*direction) <= CENTRE_TOL * size:
        # p is (to rounding) m's centre, where phi's ray has no direction: use phi(centre).
        depth = min(m.s, m.t)
        direction = m.centre - n.centre
        if np.hypot(*direction) <= CENTRE_TOL * size:
            direction = np.array([1.0, 0.0]) if m_first else np.array([-1.0, 0.0])
    else:
        depth = abs(float(phi(p[None], m.x, m.y, m.theta, m.s, m.t)[0]))
    return depth * direction / np.hypot(*direction)


def rotational_force(fg: FloatArray) -> FloatArray:
    """Eq. 6's ``Rg``: ``Fg`` turned by +90 degrees, ``(-Fy, Fx)``."""
    return np.array([-fg[1], fg[0]])


def deviation_force(m: Ellipse, n: Ellipse, m_first: bool = True) -> FloatArray:
    """Eq. 6: ``D(m, n) = Fg(m, n) + Rg(m, n)``."""
    fg = repulsive_force(m, n, m_first)
    return fg + rotational_force(fg)


def candidate_pairs(params: FloatArray) -> NDArray[np.int64]:
    """Pairs of groups whose bounding circles overlap: the only ones that can interact."""
    params = np.asarray(params, dtype=float).reshape(-1, 5)
    return overlapping_circles(params[:, :2], np.maximum(params[:, 3], params[:, 4]))


@numba.njit(cache=True, error_model="numpy", inline="always")
def _local(px, py, e):  # pragma: no cover - compiled
    # ellipse.to_local for one point, the same arithmetic.
    dx = px - e[0]
    dy = py - e[1]
    c = math.cos(e[2])
    sn = math.sin(e[2])
    return c * dx + sn * dy, -sn * dx + c * dy


@numba.njit(cache=True, error_model="numpy", inline="always")
def _inside(px, py, e):  # pragma: no cover - compiled
    # ellipse.contains for one point.
    qx, qy = _local(px, py, e)
    return (qx / e[3]) ** 2 + (qy / e[4]) ** 2 < 1.0


@numba.njit(cache=True, error_model="numpy", inline="always")
def _holds(outer, inner):  # pragma: no cover - compiled
    # _nested_inner's test: inner's boundary point at parameter 0 and its centre inside outer.
    c = math.cos(inner[2])
    sn = math.sin(inner[2])
    lx = inner[3] * 1.0
    ly = inner[4] * 0.0
    bx = inner[0] + c * lx - sn * ly
    by = inner[1] + sn * lx + c * ly
    return _inside(bx, by, outer) and _inside(inner[0], inner[1], outer)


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
        qx, qy = _local(px, py, m)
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
    pairs = overlapping_circle_pairs(params[:, :2], radius)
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
    k3 = np.ascontiguousarray(np.broadcast_to(np.asarray(k3, dtype=float), len(params)))
    out = np.empty((len(params), 2))
    if not deviation_forces_into(params, k3, out):
        raise ValueError("ellipse parameters must be finite with positive semi-axes")
    return out
