"""Controllers of the abstraction's parameters (paper §3.1: "simple, e.g. linear, controllers").

Each group's five parameters ``(x, y, theta, s, t)`` are a second-order system driven towards a
target by a PD law, ``a = kp * e - kd * rate``, with the error in theta taken the shortest way
modulo pi (an ellipse is unchanged by a half turn), then limited: the centre's acceleration and
speed by norm, theta's and the shape's rates per component. Integration is semi-implicit Euler.
All functions are vectorised over groups: arrays ``(G, 5)`` in and out. This is the readable
form; ``swarmnav.control.abstraction_kernels.advance_groups`` is the compiled step the controller
runs (eq. 7's congestion term, these laws and the waypoint rule in one call), tested equal.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarmnav.geometry.ellipse import wrap_angle_pi

FloatArray = NDArray[np.float64]

#: Smallest semi-axis the controller lets a shape reach.
MIN_SEMI_AXIS = 1e-3


def config_error(params: FloatArray, targets: FloatArray) -> FloatArray:
    """``targets - params``, with the theta component wrapped to [-pi/2, pi/2)."""
    e = np.asarray(targets, dtype=float) - np.asarray(params, dtype=float)
    e[..., 2] = wrap_angle_pi(e[..., 2])
    return e


def pd_accel(
    params: FloatArray, rates: FloatArray, targets: FloatArray, kp: FloatArray, kd: FloatArray
) -> FloatArray:
    """The unlimited PD acceleration ``kp e - kd rate`` per group (``kp``, ``kd``: ``(G,)``)."""
    e = config_error(params, targets)
    return kp[:, None] * e - kd[:, None] * rates


def clip_norm(v: FloatArray, limit: FloatArray) -> FloatArray:
    """Rows of ``v (G, 2)`` scaled down to norm at most ``limit (G,)``."""
    n = np.hypot(v[:, 0], v[:, 1])
    scale = np.where(n > limit, limit / np.where(n > 0, n, 1.0), 1.0)
    return v * scale[:, None]


def integrate_abstraction(
    params: FloatArray,
    rates: FloatArray,
    accel: FloatArray,
    dt: float,
    max_speed: FloatArray,
    max_accel: FloatArray,
    max_angular_speed: FloatArray,
    max_shape_rate: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """One semi-implicit Euler step of the abstraction with its limits; returns new arrays."""
    a = np.array(accel, dtype=float)
    a[:, :2] = clip_norm(a[:, :2], max_accel)
    v = rates + a * dt
    v[:, :2] = clip_norm(v[:, :2], max_speed)
    v[:, 2] = np.clip(v[:, 2], -max_angular_speed, max_angular_speed)
    v[:, 3:] = np.clip(v[:, 3:], -max_shape_rate[:, None], max_shape_rate[:, None])
    p = params + v * dt
    # A semi-axis cannot go through zero: stop the rate where it would.
    low = p[:, 3:] < MIN_SEMI_AXIS
    p[:, 3:] = np.where(low, MIN_SEMI_AXIS, p[:, 3:])
    v[:, 3:] = np.where(low, 0.0, v[:, 3:])
    return p, v


def within_tolerance(
    params: FloatArray,
    rates: FloatArray,
    targets: FloatArray,
    position_tol: float,
    angle_tol: float,
    shape_tol: float,
    speed_tol: float | None = None,
) -> NDArray[np.bool_]:
    """True for groups whose configuration is within the tolerances of their target.

    With ``speed_tol`` the centre must also have slowed below it (a group has *arrived*).
    """
    e = config_error(params, targets)
    ok = (
        (np.hypot(e[:, 0], e[:, 1]) <= position_tol)
        & (np.abs(e[:, 2]) <= angle_tol)
        & (np.abs(e[:, 3:]).max(axis=1) <= shape_tol)
    )
    if speed_tol is not None:
        ok &= np.hypot(rates[:, 0], rates[:, 1]) <= speed_tol
    return ok


def advance_waypoints(
    params: FloatArray,
    rates: FloatArray,
    targets: FloatArray,
    last: NDArray[np.bool_],
    waypoint_index: NDArray[np.int64],
    hold_left: FloatArray,
    arrived: NDArray[np.bool_],
    hold: FloatArray,
    position_tol: FloatArray,
    angle_tol: FloatArray,
    shape_tol: FloatArray,
    pass_factor: FloatArray,
    speed_tol: FloatArray,
    dt: float,
) -> None:
    """The waypoint rule, in place, vectorised over groups.

    A group within tolerance of its current waypoint ``targets`` (``pass_factor`` times the
    tolerances for an intermediate one; slowed below ``speed_tol`` at the last one, or where it
    must ``hold``) first spends its hold time there, then moves on to the next waypoint, or has
    arrived (``last``: its current waypoint is its last).
    """
    f = np.where(last, 1.0, pass_factor)
    e = config_error(params, targets)
    ok = (
        (np.hypot(e[:, 0], e[:, 1]) <= position_tol * f)
        & (np.abs(e[:, 2]) <= angle_tol * f)
        & (np.abs(e[:, 3:]).max(axis=1, initial=0.0) <= shape_tol * f)
    )
    slow = np.hypot(rates[:, 0], rates[:, 1]) <= speed_tol
    ok &= slow | ~(last | (hold > 0))
    holding = ok & (hold_left > 0)
    hold_left[holding] -= dt
    go = ok & ~holding
    arrived |= go & last
    step = go & ~last
    waypoint_index[step] += 1
    hold_left[step] = hold[step]
