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

This module says it pair by pair (``deviation_force``) and sums it the straightforward way
(``deviation_forces_reference``); ``swarmnav.control.group_kernels.deviation_forces`` is the
compiled sum the controller runs, tested equal to it.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.geometry.cells import overlapping_circles
from swarmnav.geometry.ellipse import Ellipse, phi
from swarmnav.geometry.intersection import intersection_centroid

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


def deviation_forces_reference(params: FloatArray, k3: ArrayLike) -> FloatArray:
    """Eq. 7's congestion term ``k3_m * sum_n D(m, n)`` for every group, ``(G, 2)``, pair by
    pair over the candidate pairs: ``D(i, j)`` then ``D(j, i)``, in the order of the pairs."""
    params = np.asarray(params, dtype=float).reshape(-1, 5)
    out = np.zeros((len(params), 2))
    es = [Ellipse.from_array(p) for p in params]
    for i, j in candidate_pairs(params):
        out[i] += deviation_force(es[i], es[j], m_first=True)
        out[j] += deviation_force(es[j], es[i], m_first=False)
    return out * np.broadcast_to(np.asarray(k3, dtype=float), len(params))[:, None]
