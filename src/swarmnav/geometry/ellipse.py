"""The group abstraction: an ellipse ``(x, y, theta, s, t)`` and its potential field (eqs. 1-3).

All functions take points as an ``(N, 2)`` array and ellipse parameters as scalars or arrays that
broadcast against ``N`` (one ellipse per point is how the simulator evaluates every robot against
its own group at once). They are pure: arrays in, arrays out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]

#: Inside this fraction of min(s, t) around the centre, ``potential_grad`` is scaled down linearly
#: to zero: the tangential part of grad phi grows like 1/||q|| there (docs/method.md, section
#: 4), and eq. 3 sets U = 0 at the exact centre anyway.
CENTRE_CUTOFF = 1e-2


def wrap_angle_pi(theta: ArrayLike) -> FloatArray:
    """Map angles to [-pi/2, pi/2): an ellipse is unchanged by theta -> theta + pi."""
    return (np.asarray(theta, dtype=float) + math.pi / 2) % math.pi - math.pi / 2


def to_local(points: ArrayLike, x: ArrayLike, y: ArrayLike, theta: ArrayLike) -> FloatArray:
    """Points in the ellipse's frame: centre at the origin, local x along the semi-axis s."""
    p = np.asarray(points, dtype=float)
    dx = p[..., 0] - x
    dy = p[..., 1] - y
    c, sn = np.cos(theta), np.sin(theta)
    return np.stack((c * dx + sn * dy, -sn * dx + c * dy), axis=-1)


def phi(
    points: ArrayLike, x: ArrayLike, y: ArrayLike, theta: ArrayLike, s: ArrayLike, t: ArrayLike
) -> FloatArray:
    """Eq. 2: the signed radial distance from each point to the ellipse's boundary.

    Negative inside, zero on the boundary, positive outside, measured along the ray from the
    centre. Eq. 2 is undefined at the centre; there this returns ``-min(s, t)``, the depth of the
    centre below the nearest boundary point.
    """
    q = to_local(points, x, y, theta)
    s = np.asarray(s, dtype=float)
    t = np.asarray(t, dtype=float)
    lx, ly = q[..., 0], q[..., 1]
    rho = np.hypot(lx, ly)
    d = np.hypot(lx * t, ly * s)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = rho - s * t * rho / d
    return np.where(rho > 0, out, -np.minimum(s, t) + 0 * rho)


def potential(
    points: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    theta: ArrayLike,
    s: ArrayLike,
    t: ArrayLike,
    gamma: ArrayLike,
) -> FloatArray:
    """Eq. 3: U = exp(-gamma * phi^2), a ridge of height 1 on the boundary; 0 at the centre."""
    q = to_local(points, x, y, theta)
    ph = phi(points, x, y, theta, s, t)
    u = np.exp(-np.asarray(gamma, dtype=float) * ph * ph)
    return np.where(np.hypot(q[..., 0], q[..., 1]) > 0, u, 0.0)


def potential_grad(
    points: ArrayLike,
    x: ArrayLike,
    y: ArrayLike,
    theta: ArrayLike,
    s: ArrayLike,
    t: ArrayLike,
    gamma: ArrayLike,
) -> FloatArray:
    """Analytic gradient of eq. 3, ``grad U = -2 gamma phi U grad phi``, in world coordinates.

    With ``rho = ||q||`` and ``D = sqrt((x t)^2 + (y s)^2)`` in the ellipse's frame,
    ``phi = rho - s t rho / D`` and
    ``grad phi = q / rho - s t (q / (rho D) - rho (x t^2, y s^2) / D^3)``; the second term is
    tangential and grows like ``1 / rho`` near the centre.
    Finite everywhere: within ``CENTRE_CUTOFF * min(s, t)`` of the centre the gradient is scaled
    by ``rho / cutoff``, so it is exactly 0 at the centre.
    """
    q = to_local(points, x, y, theta)
    s = np.asarray(s, dtype=float)
    t = np.asarray(t, dtype=float)
    gamma = np.asarray(gamma, dtype=float)
    lx, ly = q[..., 0], q[..., 1]
    rho = np.hypot(lx, ly)
    # Work with the unit direction (ux, uy) and D/rho, which are bounded: the 1/rho of the
    # tangential term is then explicit and never overflows.
    safe_rho = np.where(rho > 0, rho, 1.0)
    ux = np.where(rho > 0, lx / safe_rho, 1.0)
    uy = np.where(rho > 0, ly / safe_rho, 0.0)
    dh = np.hypot(ux * t, uy * s)  # D / rho
    st = s * t
    ph = rho - st / dh
    u = np.exp(-gamma * ph * ph)
    ax = ux / dh - ux * t * t / dh**3
    ay = uy / dh - uy * s * s / dh**3
    cutoff = CENTRE_CUTOFF * np.minimum(s, t)
    f = np.clip(rho / cutoff, 0.0, 1.0)  # the linear scale-down near the centre
    inv = 1.0 / np.maximum(rho, cutoff)  # 1 / rho, frozen inside the cutoff
    scale = -2.0 * gamma * ph * u
    gx = scale * f * (ux - st * ax * inv)
    gy = scale * f * (uy - st * ay * inv)
    c, sn = np.cos(theta), np.sin(theta)
    return np.stack((c * gx - sn * gy, sn * gx + c * gy), axis=-1)


def contains(
    points: ArrayLike, x: ArrayLike, y: ArrayLike, theta: ArrayLike, s: ArrayLike, t: ArrayLike
) -> NDArray[np.bool_]:
    """True for points strictly inside the ellipse (the implicit ``c(q) < 0`` of eq. 1)."""
    q = to_local(points, x, y, theta)
    return (q[..., 0] / s) ** 2 + (q[..., 1] / t) ** 2 < 1.0


@dataclass(frozen=True, slots=True)
class Ellipse:
    """A group's abstraction ``a = (g, p)``: pose ``g = (x, y, theta)``, shape ``p = (s, t)``.

    ``s`` is the semi-axis along the ellipse's local x (at angle ``theta``), ``t`` along its
    local y. Immutable; ``s`` and ``t`` must be finite and positive.
    """

    x: float
    y: float
    theta: float
    s: float
    t: float

    def __post_init__(self) -> None:
        for name in ("x", "y", "theta", "s", "t"):
            value = getattr(self, name)
            if not math.isfinite(float(value)):
                raise ValueError(f"Ellipse.{name} must be finite, got {value!r}")
            object.__setattr__(self, name, float(value))
        if self.s <= 0 or self.t <= 0:
            raise ValueError(f"Ellipse semi-axes must be positive, got s={self.s}, t={self.t}")

    # -- conversions -------------------------------------------------------------------------
    @classmethod
    def from_array(cls, values: ArrayLike) -> Ellipse:
        """Build from a 5-vector ``[x, y, theta, s, t]``."""
        v = np.asarray(values, dtype=float).reshape(-1)
        if v.shape != (5,):
            raise ValueError(f"an ellipse needs 5 parameters [x, y, theta, s, t], got {v.size}")
        return cls(*(float(a) for a in v))

    def to_array(self) -> FloatArray:
        """The 5-vector ``[x, y, theta, s, t]``."""
        return np.array([self.x, self.y, self.theta, self.s, self.t])

    @property
    def centre(self) -> FloatArray:
        """``(x, y)``."""
        return np.array([self.x, self.y])

    @property
    def area(self) -> float:
        """``pi s t``."""
        return math.pi * self.s * self.t

    @property
    def bounding_radius(self) -> float:
        """Radius of the smallest circle about the centre that holds the ellipse."""
        return max(self.s, self.t)

    def canonical(self) -> Ellipse:
        """The same curve with theta in [-pi/2, pi/2)."""
        return Ellipse(self.x, self.y, float(wrap_angle_pi(self.theta)), self.s, self.t)

    # -- the field ----------------------------------------------------------------------------
    def phi(self, points: ArrayLike) -> FloatArray:
        """Eq. 2 at each point of an ``(N, 2)`` array."""
        return phi(points, self.x, self.y, self.theta, self.s, self.t)

    def potential(self, points: ArrayLike, gamma: float) -> FloatArray:
        """Eq. 3 at each point."""
        return potential(points, self.x, self.y, self.theta, self.s, self.t, gamma)

    def potential_grad(self, points: ArrayLike, gamma: float) -> FloatArray:
        """Analytic gradient of eq. 3 at each point, ``(N, 2)``."""
        return potential_grad(points, self.x, self.y, self.theta, self.s, self.t, gamma)

    def contains(self, points: ArrayLike) -> NDArray[np.bool_]:
        """True where a point is strictly inside."""
        return contains(points, self.x, self.y, self.theta, self.s, self.t)

    def to_local(self, points: ArrayLike) -> FloatArray:
        """Points in this ellipse's frame."""
        return to_local(points, self.x, self.y, self.theta)

    def boundary(self, n: int = 128) -> FloatArray:
        """``n`` points on the boundary, counter-clockwise, in world coordinates."""
        a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
        lx, ly = self.s * np.cos(a), self.t * np.sin(a)
        c, sn = math.cos(self.theta), math.sin(self.theta)
        return np.stack((self.x + c * lx - sn * ly, self.y + sn * lx + c * ly), axis=-1)
