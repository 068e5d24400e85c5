"""The abstraction's controller compiled (numba): one call advances every group.

``advance_groups`` runs, group by group, what ``swarmnav.control.abstraction`` says with arrays:
eq. 7's congestion term (``control.group_kernels.deviation_forces_into``) and any extra group
force, the PD law and its limits, semi-implicit Euler, and the waypoint rule. The controller's
NumPy form (``Controller.advance`` with the reference engine) is its reference (tested equal).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.control.abstraction import MIN_SEMI_AXIS
from swarmnav.control.group_kernels import deviation_forces_into


class GroupGains(NamedTuple):
    """Each group's gains and limits, ``(G,)`` float arrays, as the compiled loops read them:
    a ``Controller``'s ``group_gains``, built in one place from the scenario, so a new one is
    a field here, a line in ``gains_rows`` and one in ``Controller.__init__``."""

    kp: np.ndarray  # the PD law's gains
    kd: np.ndarray
    max_accel: np.ndarray  # the centre's acceleration and speed limits
    max_group_accel: np.ndarray  # the extra group force's (eq. 7's) acceleration limit
    max_speed: np.ndarray
    max_angular_speed: np.ndarray  # theta's rate limit
    max_shape_rate: np.ndarray  # s's and t's rate limit
    position_tol: np.ndarray  # the waypoint rule's tolerances
    angle_tol: np.ndarray
    shape_tol: np.ndarray
    pass_factor: np.ndarray  # their factor at a waypoint passed through
    speed_tol: np.ndarray  # the speed below which a group holds or arrives
    cohesion_wait: np.ndarray  # the coherence below which the centre slows (0: never)


class GroupArrays(NamedTuple):
    """Every group's state and settings as ``advance_groups`` reads them, ``(G, ...)`` arrays
    but for the two flags (``Controller.group_arrays`` builds it; the arrays are the
    controller's own, updated in place where ``advance_groups`` says)."""

    params: np.ndarray  # (G, 5): the ellipses
    rates: np.ndarray  # (G, 5): their rates
    waypoints: np.ndarray  # (G, W, 5): each group's waypoints, padded
    n_waypoints: np.ndarray  # (G,) int64: how many of them are its own
    waypoint_index: np.ndarray  # (G,) int64: the one it heads for
    hold_left: np.ndarray  # (G,): seconds still to hold at it
    hold: np.ndarray  # (G,): seconds to hold at each waypoint
    arrived: np.ndarray  # (G,) bool
    hook: np.ndarray  # (G, 2): an extra acceleration of the centre (a group hook's)
    has_hook: bool
    k3: np.ndarray  # (G,): eq. 7's gain (zeros when the congestion term is off)
    congestion_on: bool  # eqs. 5-7 on
    dev: np.ndarray  # (G, 2) scratch: the congestion term's forces
    gains: GroupGains
    coherence: np.ndarray  # (G,): each group's fraction of robots inside its ellipse


@numba.njit(cache=True, error_model="numpy")
def gains_rows(g, lo, hi):  # pragma: no cover - compiled
    """The rows ``lo:hi`` of every field of ``g`` (a run's groups within a batch's)."""
    return GroupGains(
        g.kp[lo:hi], g.kd[lo:hi], g.max_accel[lo:hi], g.max_group_accel[lo:hi],
        g.max_speed[lo:hi], g.max_angular_speed[lo:hi], g.max_shape_rate[lo:hi],
        g.position_tol[lo:hi], g.angle_tol[lo:hi], g.shape_tol[lo:hi], g.pass_factor[lo:hi],
        g.speed_tol[lo:hi], g.cohesion_wait[lo:hi],
    )  # fmt: skip


@numba.njit(cache=True, error_model="numpy", inline="always")
def _clip_norm(x, y, limit):  # pragma: no cover - compiled
    # abstraction.clip_norm for one row, the same arithmetic.
    n = math.hypot(x, y)
    scale = limit / (n if n > 0 else 1.0) if n > limit else 1.0
    return x * scale, y * scale


@numba.njit(cache=True, error_model="numpy")
def wait_factor(coherence, cohesion_wait):  # pragma: no cover - compiled
    """The factor on a group's speed limit while its robots fall behind: 1 at a coherence
    (fraction inside) of ``cohesion_wait`` or more, down linearly to 0 at
    ``2 cohesion_wait - 1`` (a deficit as large again as the robots the threshold lets go);
    always 1 when ``cohesion_wait <= 0`` (the paper: the abstraction never waits)."""
    if cohesion_wait <= 0.0 or coherence >= cohesion_wait:
        return 1.0
    return max(0.0, 1.0 - (cohesion_wait - coherence) / (1.0 - cohesion_wait))


@numba.njit(cache=True, error_model="numpy")
def advance_groups(groups, dt, p_out, r_out):  # pragma: no cover - compiled
    """Every group's abstraction step and waypoint bookkeeping, in one compiled loop.

    The arithmetic of ``Controller.group_accel`` (eq. 7's congestion term, ``pd_accel``,
    ``clip_norm``), ``integrate_abstraction`` and ``advance_waypoints``, group by group (tested
    equal to the NumPy form). The new configurations and rates go to ``p_out`` and ``r_out``;
    the waypoint bookkeeping (``idx``, ``hold_left``, ``arrived``) is updated in place. False if
    the congestion term met an invalid ellipse.

    ``groups``: a ``GroupArrays``. A group whose coherence is below its ``cohesion_wait``
    (> 0) has its centre's speed limit scaled by ``wait_factor``.
    """
    params, rates, wp, n_wp = groups.params, groups.rates, groups.waypoints, groups.n_waypoints
    idx, hold_left, hold = groups.waypoint_index, groups.hold_left, groups.hold
    arrived, hook, has_hook, k3 = groups.arrived, groups.hook, groups.has_hook, groups.k3
    congestion, dev, gains = groups.congestion_on, groups.dev, groups.gains
    coherence = groups.coherence
    kp, kd, max_accel, max_group_accel = gains.kp, gains.kd, gains.max_accel, gains.max_group_accel
    max_speed, max_ang, max_shape = gains.max_speed, gains.max_angular_speed, gains.max_shape_rate
    pos_tol, ang_tol, shape_tol = gains.position_tol, gains.angle_tol, gains.shape_tol
    pass_factor, speed_tol, cohesion_wait = gains.pass_factor, gains.speed_tol, gains.cohesion_wait
    if congestion:
        if not deviation_forces_into(params, k3, dev):
            return False
        if has_hook:
            for g in range(params.shape[0]):
                dev[g, 0] += hook[g, 0]
                dev[g, 1] += hook[g, 1]
        hook = dev
        has_hook = True
    half_pi = math.pi / 2
    for g in range(params.shape[0]):
        t = wp[g, min(idx[g], n_wp[g] - 1)]
        e0 = t[0] - params[g, 0]
        e1 = t[1] - params[g, 1]
        e2 = ((t[2] - params[g, 2]) + half_pi) % math.pi - half_pi
        e3 = t[3] - params[g, 3]
        e4 = t[4] - params[g, 4]
        a0 = kp[g] * e0 - kd[g] * rates[g, 0]
        a1 = kp[g] * e1 - kd[g] * rates[g, 1]
        a2 = kp[g] * e2 - kd[g] * rates[g, 2]
        a3 = kp[g] * e3 - kd[g] * rates[g, 3]
        a4 = kp[g] * e4 - kd[g] * rates[g, 4]
        a0, a1 = _clip_norm(a0, a1, max_accel[g])
        if has_hook:
            h0, h1 = _clip_norm(hook[g, 0], hook[g, 1], max_group_accel[g])
            a0 += h0
            a1 += h1
        # integrate_abstraction
        a0, a1 = _clip_norm(a0, a1, max_accel[g] + max_group_accel[g])
        v0 = rates[g, 0] + a0 * dt
        v1 = rates[g, 1] + a1 * dt
        v2 = rates[g, 2] + a2 * dt
        v3 = rates[g, 3] + a3 * dt
        v4 = rates[g, 4] + a4 * dt
        v0, v1 = _clip_norm(v0, v1, max_speed[g] * wait_factor(coherence[g], cohesion_wait[g]))
        v2 = min(max(v2, -max_ang[g]), max_ang[g])
        v3 = min(max(v3, -max_shape[g]), max_shape[g])
        v4 = min(max(v4, -max_shape[g]), max_shape[g])
        p0 = params[g, 0] + v0 * dt
        p1 = params[g, 1] + v1 * dt
        p2 = params[g, 2] + v2 * dt
        p3 = params[g, 3] + v3 * dt
        p4 = params[g, 4] + v4 * dt
        if p3 < MIN_SEMI_AXIS:
            p3 = MIN_SEMI_AXIS
            v3 = 0.0
        if p4 < MIN_SEMI_AXIS:
            p4 = MIN_SEMI_AXIS
            v4 = 0.0
        p_out[g, 0] = p0
        p_out[g, 1] = p1
        p_out[g, 2] = p2
        p_out[g, 3] = p3
        p_out[g, 4] = p4
        r_out[g, 0] = v0
        r_out[g, 1] = v1
        r_out[g, 2] = v2
        r_out[g, 3] = v3
        r_out[g, 4] = v4
        # Waypoints, on the new configuration (abstraction.advance_waypoints).
        last = idx[g] >= n_wp[g] - 1
        f = 1.0 if last else pass_factor[g]
        e0 = t[0] - p0
        e1 = t[1] - p1
        e2 = ((t[2] - p2) + half_pi) % math.pi - half_pi
        ok = (
            math.hypot(e0, e1) <= pos_tol[g] * f
            and abs(e2) <= ang_tol[g] * f
            and max(abs(t[3] - p3), abs(t[4] - p4)) <= shape_tol[g] * f
        )
        if ok and (last or hold[g] > 0):
            ok = math.hypot(v0, v1) <= speed_tol[g]
        if not ok:
            continue
        if hold_left[g] > 0:
            hold_left[g] -= dt
            continue
        if last:
            arrived[g] = True
        else:
            idx[g] += 1
            hold_left[g] = hold[g]
    return True
