"""The configuration space R^4 x S^1 of a group's ellipse ``(x, y, theta, s, t)``.

An ellipse is unchanged by ``theta -> theta + pi``, so theta lives on a circle of length pi: the
metric and the interpolation use the angle difference wrapped to ``[-pi/2, pi/2)``. The other
symmetry (swap s and t, theta + pi/2) is NOT identified: s and t have separate bounds, and a
rotation by pi/2 is a real motion for the robots inside.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.geometry.ellipse import wrap_angle_pi

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, init=False)
class EllipseStateSpace:
    """Bounds, shape constraints and the weighted metric of the ellipse's configuration space.

    ``bounds = (xmin, ymin, xmax, ymax)`` bounds the centre (sampling range; whether the whole
    ellipse fits is the validity checker's job). ``s_bounds`` / ``t_bounds`` are closed ranges of
    the semi-axes; ``min_area`` a lower bound on ``pi s t``. ``weights = (position, angle, shape)``
    of the metric ``sqrt(wp^2 |dxy|^2 + wa^2 dtheta^2 + ws^2 |dst|^2)``; the default angle weight
    is the largest semi-axis allowed, so that each term bounds how far the ellipse's boundary
    points move (a rotation by dtheta moves a tip by up to ``max(s, t) dtheta``).
    """

    bounds: tuple[float, float, float, float]
    s_bounds: tuple[float, float]
    t_bounds: tuple[float, float]
    min_area: float
    weights: tuple[float, float, float]

    def __init__(
        self,
        bounds: Sequence[float],
        s_bounds: Sequence[float],
        t_bounds: Sequence[float],
        min_area: float = 0.0,
        weights: Sequence[float] | None = None,
    ) -> None:
        b = tuple(float(v) for v in bounds)
        if len(b) != 4 or not (b[0] < b[2] and b[1] < b[3]):
            raise ValueError(f"bounds must be (xmin, ymin, xmax, ymax) with min < max, got {b}")
        sb = (float(s_bounds[0]), float(s_bounds[1]))
        tb = (float(t_bounds[0]), float(t_bounds[1]))
        for name, (lo, hi) in (("s_bounds", sb), ("t_bounds", tb)):
            if not (0.0 < lo <= hi and math.isfinite(hi)):
                raise ValueError(f"{name} must satisfy 0 < min <= max, got {(lo, hi)}")
        if not (math.isfinite(min_area) and min_area >= 0.0):
            raise ValueError(f"min_area must be >= 0, got {min_area}")
        if min_area > math.pi * sb[1] * tb[1]:
            raise ValueError(f"min_area {min_area:g} exceeds the largest ellipse the shape bounds "
                             f"allow (pi x {sb[1]:g} x {tb[1]:g} = "
                             f"{math.pi * sb[1] * tb[1]:.4g})")  # fmt: skip
        if weights is None:
            weights = (1.0, max(sb[1], tb[1]), 1.0)
        w = tuple(float(v) for v in weights)
        if len(w) != 3 or not all(v > 0 and math.isfinite(v) for v in w):
            raise ValueError(f"weights must be 3 positive numbers, got {weights}")
        object.__setattr__(self, "bounds", b)
        object.__setattr__(self, "s_bounds", sb)
        object.__setattr__(self, "t_bounds", tb)
        object.__setattr__(self, "min_area", float(min_area))
        object.__setattr__(self, "weights", w)

    # -- sampling and constraints -------------------------------------------------------------
    def sample(self, rng: np.random.Generator, n: int) -> FloatArray:
        """``n`` uniform configurations, ``(n, 5)``, theta in ``[-pi/2, pi/2)``.

        Uniform in the box of centres, angles and semi-axes; the area bound is not enforced here
        (see ``satisfies_shape``).
        """
        xmin, ymin, xmax, ymax = self.bounds
        lo = np.array([xmin, ymin, -math.pi / 2, self.s_bounds[0], self.t_bounds[0]])
        hi = np.array([xmax, ymax, math.pi / 2, self.s_bounds[1], self.t_bounds[1]])
        return lo + (hi - lo) * rng.random((int(n), 5))

    def satisfies_shape(self, configs: ArrayLike) -> NDArray[np.bool_]:
        """True where s, t are within bounds and ``pi s t >= min_area`` (and all is finite)."""
        c = np.asarray(configs, dtype=float)
        s, t = c[..., 3], c[..., 4]
        return (
            np.isfinite(c).all(axis=-1)
            & (s >= self.s_bounds[0])
            & (s <= self.s_bounds[1])
            & (t >= self.t_bounds[0])
            & (t <= self.t_bounds[1])
            & (math.pi * s * t >= self.min_area)
        )

    def satisfies_bounds(self, configs: ArrayLike) -> NDArray[np.bool_]:
        """True where the centre is within ``bounds`` (the whole ellipse is not checked)."""
        c = np.asarray(configs, dtype=float)
        xmin, ymin, xmax, ymax = self.bounds
        return (c[..., 0] >= xmin) & (c[..., 0] <= xmax) & (c[..., 1] >= ymin) & (c[..., 1] <= ymax)

    # -- metric -------------------------------------------------------------------------------
    def difference(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """``b - a`` with the angle difference wrapped to ``[-pi/2, pi/2)``; broadcasts."""
        d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
        d[..., 2] = wrap_angle_pi(d[..., 2])
        return d

    def distance(self, a: ArrayLike, b: ArrayLike) -> FloatArray:
        """Weighted metric between configurations; broadcasts over leading axes."""
        d = self.difference(a, b)
        wp, wa, ws = self.weights
        return np.sqrt(
            wp * wp * (d[..., 0] ** 2 + d[..., 1] ** 2)
            + wa * wa * d[..., 2] ** 2
            + ws * ws * (d[..., 3] ** 2 + d[..., 4] ** 2)
        )

    def interpolate(self, a: ArrayLike, b: ArrayLike, fractions: ArrayLike) -> FloatArray:
        """States at ``fractions`` along the straight segment from ``a`` to ``b``.

        Linear in x, y, s, t; theta turns the shortest way modulo pi (so at fraction 1 the theta
        equals b's modulo pi). ``a``, ``b``: ``(..., 5)``; ``fractions``: ``(F,)``;
        result ``(..., F, 5)``.
        """
        a = np.asarray(a, dtype=float)
        d = self.difference(a, b)
        f = np.asarray(fractions, dtype=float)
        return a[..., None, :] + f[:, None] * d[..., None, :]

    def embed(self, configs: ArrayLike) -> FloatArray:
        """A Euclidean embedding for nearest-neighbour search, ``(M, 6)``.

        ``[wp x, wp y, wa cos(2 theta) / 2, wa sin(2 theta) / 2, ws s, ws t]``: the angle is put
        on a circle of circumference ``wa pi``, so its chord ``wa |sin(dtheta)|`` underestimates
        the metric's ``wa |dtheta|`` by at most a factor ``2 / pi``. The k nearest in this
        embedding are thus near-but-not-exactly the k nearest in the metric; edges are then
        weighted and checked with the true metric.
        """
        c = np.asarray(configs, dtype=float)
        wp, wa, ws = self.weights
        two = 2.0 * c[..., 2]
        return np.stack(
            (
                wp * c[..., 0],
                wp * c[..., 1],
                0.5 * wa * np.cos(two),
                0.5 * wa * np.sin(two),
                ws * c[..., 3],
                ws * c[..., 4],
            ),
            axis=-1,
        )

    def to_dict(self) -> dict[str, list[float] | float]:
        return {
            "bounds": list(self.bounds),
            "s_bounds": list(self.s_bounds),
            "t_bounds": list(self.t_bounds),
            "min_area": self.min_area,
            "weights": list(self.weights),
        }


def unwrap_thetas(configs: ArrayLike) -> FloatArray:
    """A copy of a path whose consecutive thetas differ by the shortest turn modulo pi.

    The first theta is kept; every later one is shifted by a multiple of pi (the same ellipse)
    so the path's theta is continuous, as a follower interpolating waypoints linearly needs.
    """
    c = np.array(configs, dtype=float, copy=True)
    if len(c) > 1:
        steps = wrap_angle_pi(np.diff(c[:, 2]))
        c[1:, 2] = c[0, 2] + np.cumsum(steps)
    return c
