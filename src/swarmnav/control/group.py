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

import numpy as np
from numpy.typing import NDArray

from swarmnav.geometry.cells import neighbour_pairs
from swarmnav.geometry.ellipse import Ellipse, contains, phi
from swarmnav.geometry.intersection import ellipse_intersection_many, intersection_centroid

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
    g = len(params)
    if g < 2:
        return np.zeros((0, 2), dtype=np.int64)
    radius = np.maximum(params[:, 3], params[:, 4])
    # Centres closer than twice the largest radius (a little more: the test below decides),
    # over compiled cell lists: O(G), and cheap for a few groups too.
    pairs = neighbour_pairs(params[:, :2], 2.0 * float(radius.max()) * (1.0 + 1e-9))
    if len(pairs) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    d = np.hypot(*(params[pairs[:, 0], :2] - params[pairs[:, 1], :2]).T)
    keep = d <= radius[pairs[:, 0]] + radius[pairs[:, 1]]
    return pairs[keep]


def _directed_deviation(a: FloatArray, b: FloatArray, a_first: NDArray[np.bool_]) -> FloatArray:
    """``deviation_force(m, n, m_first)`` for rows ``m = a[r]``, ``n = b[r]``, vectorised.

    The same steps and arithmetic as the per-pair functions above: the intersection points
    come from the same compiled kernel (``ellipse_intersection_many``), their centroid is
    summed in the same order, and the open cases of eq. 5 are decided row by row with masks.
    """
    rows = len(a)
    counts, points, coincident = ellipse_intersection_many(a, b)
    p = np.full((rows, 2), np.nan)
    has_p = np.zeros(rows, dtype=bool)
    # Crossing boundaries: the centroid of the k points (summed in order, as ndarray.mean).
    cross = counts > 0
    if cross.any():
        k = counts[cross]
        pts = points[cross]
        acc = pts[:, 0].copy()
        for q in range(1, 4):
            more = k > q
            acc[more] += pts[more, q]
        p[cross] = acc / k[:, None]
        has_p |= cross
    # The same curve: p is m's centre.
    p[coincident] = a[coincident, :2]
    has_p |= coincident
    # No crossing: nested (p = the inner centre) or disjoint (no force).
    none = (counts == 0) & ~coincident
    if none.any():
        am, bm = a[none], b[none]

        def first_boundary_point(e: FloatArray) -> FloatArray:
            # Ellipse.boundary(1): the point at parameter 0.
            c, sn = np.cos(e[:, 2]), np.sin(e[:, 2])
            lx, ly = e[:, 3] * 1.0, e[:, 4] * 0.0
            return np.stack((e[:, 0] + c * lx - sn * ly, e[:, 1] + sn * lx + c * ly), axis=-1)

        def inside(e: FloatArray, pts: FloatArray) -> NDArray[np.bool_]:
            return contains(pts, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])

        b_in_a = inside(am, first_boundary_point(bm)) & inside(am, bm[:, :2])
        a_in_b = ~b_in_a & inside(bm, first_boundary_point(am)) & inside(bm, am[:, :2])
        pn = np.full((len(am), 2), np.nan)
        pn[b_in_a] = bm[b_in_a, :2]
        pn[a_in_b] = am[a_in_b, :2]
        p[none] = pn
        has_p[np.flatnonzero(none)[b_in_a | a_in_b]] = True
    # Eq. 5 (repulsive_force), then eq. 6.
    fg = np.zeros((rows, 2))
    if has_p.any():
        m, n, pm = a[has_p], b[has_p], p[has_p]
        direction = m[:, :2] - pm
        size = np.maximum(m[:, 3], m[:, 4])
        at_centre = np.hypot(direction[:, 0], direction[:, 1]) <= CENTRE_TOL * size
        depth = np.empty(len(m))
        if (~at_centre).any():
            mo, po = m[~at_centre], pm[~at_centre]
            depth[~at_centre] = np.abs(phi(po, mo[:, 0], mo[:, 1], mo[:, 2], mo[:, 3], mo[:, 4]))
        if at_centre.any():
            depth[at_centre] = np.minimum(m[at_centre, 3], m[at_centre, 4])
            d2 = m[at_centre, :2] - n[at_centre, :2]
            same = np.hypot(d2[:, 0], d2[:, 1]) <= CENTRE_TOL * size[at_centre]
            fixed = np.where(a_first[has_p][at_centre], 1.0, -1.0)
            d2[same] = np.column_stack((fixed[same], np.zeros(int(same.sum()))))
            direction[at_centre] = d2
        norm = np.hypot(direction[:, 0], direction[:, 1])
        fg[has_p] = depth[:, None] * direction / norm[:, None]
    return np.column_stack((fg[:, 0] - fg[:, 1], fg[:, 1] + fg[:, 0]))


def deviation_forces(params: FloatArray, k3: FloatArray) -> FloatArray:
    """Eq. 7's congestion term for every group: ``k3_m * sum_n D(m, n)``, ``(G, 2)``.

    Vectorised over the candidate pairs (bounding circles overlapping, so the work grows with
    the pairs that can interact, not with all G^2); equal to summing ``deviation_force`` pair
    by pair, in the same order.
    """
    params = np.asarray(params, dtype=float).reshape(-1, 5)
    if not np.all(np.isfinite(params)) or np.any(params[:, 3:] <= 0):
        raise ValueError("ellipse parameters must be finite with positive semi-axes")
    out = np.zeros((len(params), 2))
    pairs = candidate_pairs(params)
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        m = len(pairs)
        d = _directed_deviation(
            params[np.concatenate((i, j))],
            params[np.concatenate((j, i))],
            np.concatenate((np.ones(m, bool), np.zeros(m, bool))),
        )
        # out[i] += D(i, j); out[j] += D(j, i), pair after pair: np.add.at keeps that order.
        idx = np.empty(2 * m, dtype=np.int64)
        idx[0::2], idx[1::2] = i, j
        vals = np.empty((2 * m, 2))
        vals[0::2], vals[1::2] = d[:m], d[m:]
        np.add.at(out, idx, vals)
    return out * np.asarray(k3, dtype=float)[:, None]
