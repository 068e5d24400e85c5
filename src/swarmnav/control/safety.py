"""The safety layer: a decentralised filter on the robots' velocity commands that keeps every
pair of robots apart without a contact pass (a real fleet has none).

Eq. 4's repulsion makes collisions unlikely but does not forbid them: it is a force, and a
crowd pushed by the ellipse's wall, a robot thrown by its neighbours or a command that arrives
late can still bring two bodies together. This layer is a *discrete-time barrier* on each
pair, the idea of the safety barrier certificates of Wang, Ames and Egerstedt (the Robotarium's)
in the reciprocal, per-robot form of ORCA: each robot keeps the new velocity it was going to
take if it is safe, and otherwise the closest velocity that is.

For robots ``i`` and ``j`` at distance ``d``, with ``n = (q_i - q_j) / d`` and the safe distance
``D = r_i + r_j + m_i + m_j`` (radii and margins), the gap is ``h = d - D``. Over one step of
length ``dt`` with new velocities ``v_i'``, ``v_j'`` the distance becomes
``|q_i - q_j + (v_i' - v_j') dt| >= d + n . (v_i' - v_j') dt`` (Cauchy-Schwarz), so the pair
stays safe (``h' >= (1 - rate) h``) whenever

    n . (v_i' - v_j') >= -w(h),     w(h) = min(rate h / dt, sqrt(2 brake h))        (S1)

``rate`` in ``(0, 1]`` is the fraction of the gap a step may close; ``sqrt(2 brake h)`` is the
closing speed from which the pair can still stop within the gap under a deceleration
``brake`` (the robots' acceleration limit), so the constraint stays feasible at the next step.
A gap already below zero gives ``w < 0``: the pair must separate. With a latency ``L`` (a fleet
whose commands take effect late, whose poses are old), ``h`` is first reduced by the distance
the pair closes in that time at its measured closing speed.

Each robot takes half of (S1), so that the pair satisfies it when both do, whatever the other
robot's own constraints (reciprocity: both compute the same numbers from the same state):

    n . v_i' >= n . (v_i + v_j) / 2 - w(h) / 2                                    (S2)

Robot ``i``'s new velocity is the point of its *domain* (the velocities it can reach this step:
the disc of radius ``max_accel dt`` about its velocity, or of radius ``max_speed`` about 0)
nearest to its preferred velocity that satisfies every (S2) of its neighbours: a linear program
in the plane, solved exactly by adding one half-plane at a time (the optimum, when the last
one is violated, lies on its line: a one-dimensional problem). When the half-planes and the
domain have no common point, the constraints are relaxed together by the smallest amount that
makes them feasible (bisection), and the contact pass of the simulator catches what is left
(counted as ``contact_corrections``).

Most pairs never come near their bound. A pair's *slack* ``s = n . v_i - b_i`` (the same for
``j``) says how much robot ``i``'s velocity must change, at least, to violate its half: a robot
whose velocity changes by less than ``s`` meets it (Cauchy-Schwarz). A pair with
``s >= max_accel dt`` cannot be violated by a reachable velocity and is dropped; a *loose* pair,
``s >= LOOSE_FRACTION max_accel dt``, is not stored but summed up by its slack. A robot whose
velocity would change by more than its smallest loose slack, or that has to solve its linear
program, takes its new velocity within that distance of its old one (a smaller disc, which
meets every loose half-plane); its *tight* pairs are the only half-planes it stores. This
changes nothing for a robot that meets its constraints, and holds back, a little, one that
speeds up near a neighbour; it spares the storing of most constraints. Without an acceleration
limit every pair is stored.

It is decentralised (each robot needs its neighbours' positions and velocities within
``delta``) and costs nothing for a robot whose preferred velocity already satisfies its
constraints; the engine gathers the constraints in its pair pass and solves them in its
integration pass. This module holds the formulas and the solver in plain Python (compiled as
they are for the kernels) and ``safe_velocities``, the filter for a controller driving robots
it does not integrate (``Controller.commands``, the ROS 2 bridge).
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)

FloatArray = NDArray[np.float64]

#: Most constraints a robot keeps in one step (the most binding ones when it has more). Discs
#: of one radius packed around another touch at most six; eight leave room for mixed radii.
#: Stored as float32 (``nx, ny, b``): 96 bytes a robot while the layer is on.
MAX_CONSTRAINTS = 8
#: A half-plane counts as violated only by more than this (m/s): rounding is not a violation.
VIOLATION_TOL = 1e-12
#: Bisection steps of the relaxation when the constraints are infeasible.
RELAX_STEPS = 48
#: A pair whose slack is at least this fraction of ``max_accel dt`` is loose: not stored, but
#: summed up by its slack (see the module's text).
LOOSE_FRACTION = 0.25


@numba.njit(cache=True, error_model="numpy", inline="always")
def stored_slack(slack):  # pragma: no cover - compiled
    """A loose pair's slack (> 0) as it is stored: float32, rounded down (a robot held within
    it meets the pair's half-plane), 4 bytes a robot."""
    return np.float32(slack * (1.0 - 2.0**-23))


@numba.njit(cache=True, error_model="numpy", inline="always")
def slack_bounds(dt, max_accel):  # pragma: no cover - compiled
    """``(never, loose_from)``: a pair whose slack is at least ``never`` cannot bind a
    reachable velocity, one with at least ``loose_from`` is loose (both ``inf`` without an
    acceleration limit: then every pair is tight)."""
    if max_accel > 0.0:
        reach = max_accel * dt
        return reach, LOOSE_FRACTION * reach
    return np.inf, np.inf


@numba.njit(cache=True, error_model="numpy", inline="always")
def allowed_closing_speed(gap, rate, brake, dt):  # pragma: no cover - compiled
    """``w(h)`` of (S1): the closing speed a pair with gap ``gap`` may have over the next step
    (negative when the gap is: the pair must then separate). ``brake <= 0``: no braking bound."""
    w = rate * gap / dt
    # (The square root only where it is the smaller: far gaps.)
    if brake > 0.0 and gap > 0.0 and w * w > 2.0 * brake * gap:
        w = math.sqrt(2.0 * brake * gap)
    return w


@numba.njit(cache=True, error_model="numpy")
def pair_bound(dx, dy, d, vix, viy, vjx, vjy, safe, rate, brake, dt, latency):  # pragma: no cover
    """Robot ``i``'s half of the pair's constraint, (S2): returns ``(nx, ny, b)`` for the
    half-plane ``nx vx + ny vy >= b`` of its new velocity, ``(dx, dy) = q_i - q_j`` at distance
    ``d > 0`` and ``safe`` the pair's safe distance. Robot ``j``'s half is ``(-nx, -ny, b')``
    with ``b'`` from the same call with ``i`` and ``j`` swapped."""
    inv = 1.0 / d
    nx = dx * inv
    ny = dy * inv
    gap = d - safe
    if latency > 0.0:
        closing = -(nx * (vix - vjx) + ny * (viy - vjy))
        gap -= latency * max(closing, 0.0)
    w = allowed_closing_speed(gap, rate, brake, dt)
    b = 0.5 * (nx * (vix + vjx) + ny * (viy + vjy)) - 0.5 * w
    return nx, ny, b


@numba.njit(cache=True, error_model="numpy", inline="always")
def add_constraint(cons, count, row, nx, ny, b, cap):  # pragma: no cover - compiled
    """Add the half-plane ``(nx, ny, b)`` to ``cons[row, :count[row]]`` (``cap`` rows at most:
    when full, it replaces the least binding one, of smallest ``b``, if it binds more).
    ``count[row]`` goes on counting past ``cap`` (to 255): a robot with more constraints than
    it keeps is not guaranteed to meet them all (``safe_velocity``'s caller says so)."""
    c = count[row]
    if c < 255:
        count[row] = c + 1
    if c < cap:
        cons[row, c, 0] = nx
        cons[row, c, 1] = ny
        cons[row, c, 2] = b
        return
    low = 0
    for q in range(1, cap):
        if cons[row, q, 2] < cons[row, low, 2]:
            low = q
    if b > cons[row, low, 2]:
        cons[row, low, 0] = nx
        cons[row, low, 1] = ny
        cons[row, low, 2] = b


@numba.njit(cache=True, error_model="numpy", inline="always")
def _on_line(cons, row, k, relax, cx, cy, radius, px, py):  # pragma: no cover - compiled
    # The point of half-plane k's line nearest to (px, py) within the disc (cx, cy, radius)
    # and half-planes 0 .. k-1 (each relaxed by relax): (found, x, y).
    # Normalised here: the stored normals are float32, a few 1e-8 off unit length.
    # (Read as float64: float32 arithmetic would round to 1e-8.)
    nx = np.float64(cons[row, k, 0])
    ny = np.float64(cons[row, k, 1])
    inv = 1.0 / math.sqrt(nx * nx + ny * ny)
    nx *= inv
    ny *= inv
    bk = (np.float64(cons[row, k, 2]) - relax) * inv
    off = bk - (nx * cx + ny * cy)  # signed distance of the line from the disc's centre
    if off * off > radius * radius:
        return False, 0.0, 0.0
    half = math.sqrt(radius * radius - off * off)
    x0 = cx + off * nx
    y0 = cy + off * ny
    tx = -ny  # the line's direction
    ty = nx
    lo = -half
    hi = half
    for j in range(k):
        mx = np.float64(cons[row, j, 0])
        my = np.float64(cons[row, j, 1])
        denom = mx * tx + my * ty
        num = (np.float64(cons[row, j, 2]) - relax) - (mx * x0 + my * y0)  # tau denom >= num
        if abs(denom) <= 1e-12:
            if num > VIOLATION_TOL:
                return False, 0.0, 0.0  # parallel, and this line lies outside j
            continue
        tau = num / denom
        if denom > 0.0:
            lo = max(lo, tau)
        else:
            hi = min(hi, tau)
        if lo > hi:
            return False, 0.0, 0.0
    tau = min(max(tx * (px - x0) + ty * (py - y0), lo), hi)
    return True, x0 + tau * tx, y0 + tau * ty


@numba.njit(cache=True, error_model="numpy", inline="always")
def _solve(cons, row, m, relax, cx, cy, radius, px, py):  # pragma: no cover - compiled
    # The point of the disc and the m half-planes (relaxed) nearest to (px, py):
    # (feasible, x, y), the half-planes added one at a time.
    x = px
    y = py
    ex = x - cx
    ey = y - cy
    e2 = ex * ex + ey * ey
    if e2 > radius * radius:
        s = radius / math.sqrt(e2)
        x = cx + ex * s
        y = cy + ey * s
    for k in range(m):
        nx = np.float64(cons[row, k, 0])
        ny = np.float64(cons[row, k, 1])
        if nx * x + ny * y >= np.float64(cons[row, k, 2]) - relax - VIOLATION_TOL:
            continue
        ok, x, y = _on_line(cons, row, k, relax, cx, cy, radius, px, py)
        if not ok:
            return False, px, py
    return True, x, y


@numba.njit(cache=True, error_model="numpy", inline="always")
def _on_line_pre(pre, k, relax, cx, cy, radius, px, py):  # pragma: no cover - compiled
    # _on_line on _prepared half-planes: the same arithmetic, the normals' lengths read.
    nx = pre[4, k]
    ny = pre[5, k]
    bk = (pre[2, k] - relax) * pre[3, k]
    off = bk - (nx * cx + ny * cy)  # signed distance of the line from the disc's centre
    if off * off > radius * radius:
        return False, 0.0, 0.0
    half = math.sqrt(radius * radius - off * off)
    x0 = cx + off * nx
    y0 = cy + off * ny
    tx = -ny  # the line's direction
    ty = nx
    lo = -half
    hi = half
    for j in range(k):
        mx = pre[0, j]
        my = pre[1, j]
        denom = mx * tx + my * ty
        num = (pre[2, j] - relax) - (mx * x0 + my * y0)  # tau denom >= num
        if abs(denom) <= 1e-12:
            if num > VIOLATION_TOL:
                return False, 0.0, 0.0  # parallel, and this line lies outside j
            continue
        tau = num / denom
        if denom > 0.0:
            lo = max(lo, tau)
        else:
            hi = min(hi, tau)
        if lo > hi:
            return False, 0.0, 0.0
    tau = min(max(tx * (px - x0) + ty * (py - y0), lo), hi)
    return True, x0 + tau * tx, y0 + tau * ty


@numba.njit(cache=True, error_model="numpy", inline="always")
def _solve_pre(pre, m, relax, cx, cy, radius, px, py, sx, sy):  # pragma: no cover - compiled
    # _solve on _prepared half-planes, from (sx, sy): (px, py) in the disc (which does not
    # depend on relax).
    x = sx
    y = sy
    for k in range(m):
        if pre[0, k] * x + pre[1, k] * y >= pre[2, k] - relax - VIOLATION_TOL:
            continue
        ok, x, y = _on_line_pre(pre, k, relax, cx, cy, radius, px, py)
        if not ok:
            return False
    return True


@numba.njit(cache=True, error_model="numpy", inline="always")
def _prepared(cons, row, m):  # pragma: no cover - compiled
    # The m half-planes of cons[row] as float64 rows nx, ny, b, then 1 / |n| and the unit
    # normal (what _on_line computes from them each time: the bisection needs them ~50 times).
    pre = np.empty((6, max(m, 1)))
    for k in range(m):
        nx = np.float64(cons[row, k, 0])
        ny = np.float64(cons[row, k, 1])
        inv = 1.0 / math.sqrt(nx * nx + ny * ny)
        pre[0, k] = nx
        pre[1, k] = ny
        pre[2, k] = np.float64(cons[row, k, 2])
        pre[3, k] = inv
        pre[4, k] = nx * inv
        pre[5, k] = ny * inv
    return pre


@numba.njit(cache=True, error_model="numpy")
def safe_velocity(cons, row, m, cx, cy, radius, px, py):  # pragma: no cover - compiled
    """The velocity nearest to the preferred ``(px, py)`` within the disc ``(cx, cy, radius)``
    that satisfies the ``m`` half-planes ``cons[row, :m]`` (rows ``nx, ny, b``:
    ``nx vx + ny vy >= b``). Returns ``(vx, vy, feasible)``; when no velocity satisfies them
    all, the one for the smallest common relaxation of their bounds (bisection), and False."""
    ok, x, y = _solve(cons, row, m, 0.0, cx, cy, radius, px, py)
    if ok:
        return x, y, True
    # At relax = hi the disc's centre satisfies every half-plane: feasible.
    hi = 0.0
    for k in range(m):
        nx = np.float64(cons[row, k, 0])
        ny = np.float64(cons[row, k, 1])
        hi = max(hi, np.float64(cons[row, k, 2]) - (nx * cx + ny * cy))
    lo = 0.0
    # Only feasibility is asked at each bisection step: _solve's arithmetic on the prepared
    # half-planes, from the preferred velocity's point in the disc, computed once.
    pre = _prepared(cons, row, m)
    sx = px
    sy = py
    ex = sx - cx
    ey = sy - cy
    e2 = ex * ex + ey * ey
    if e2 > radius * radius:
        f = radius / math.sqrt(e2)
        sx = cx + ex * f
        sy = cy + ey * f
    for _ in range(RELAX_STEPS):
        mid = 0.5 * (lo + hi)
        if _solve_pre(pre, m, mid, cx, cy, radius, px, py, sx, sy):
            hi = mid
        else:
            lo = mid
    ok, x, y = _solve(cons, row, m, hi, cx, cy, radius, px, py)
    if not ok:  # rounding at the last bisection step: the centre is feasible at hi
        x = cx
        y = cy
    return x, y, False


@numba.njit(cache=True, error_model="numpy", inline="always")
def velocity_domain(vx, vy, px, py, dt, max_speed, max_accel):  # pragma: no cover - compiled
    """The disc of velocities a robot at velocity ``(vx, vy)`` may take after a step,
    ``(cx, cy, radius)``: ``max_accel dt`` about its velocity, else ``max_speed`` about 0, else
    (no limit) a disc about the preferred ``(px, py)`` large enough for any constraint."""
    if max_accel > 0.0:
        return vx, vy, max_accel * dt
    if max_speed > 0.0:
        return 0.0, 0.0, max_speed
    return px, py, 1e6


@numba.njit(cache=True, error_model="numpy", inline="always")
def loosely_bound(vx, vy, cx, cy, radius, loose):  # pragma: no cover - compiled
    """The velocity domain ``(cx, cy, radius)`` narrowed to the disc of radius ``loose`` about
    the robot's velocity ``(vx, vy)`` when that is the smaller (its loose pairs' bound; it is
    inside the domain of ``velocity_domain`` when there is an acceleration limit)."""
    if loose < radius:
        return vx, vy, loose
    return cx, cy, radius


@numba.njit(cache=True, error_model="numpy")
def _filter_listed(pairs, pos, vel, rad, margin, rate, brake, pref, dt, latency, max_speed,
                   max_accel, out, infeasible):  # fmt: skip  # pragma: no cover - compiled
    # safe_velocities over a list of pairs (each once): the constraints of both robots, then
    # each robot's linear program. Returns the number of robots constrained.
    n = pos.shape[0]
    # The engine's types (one compiled signature of the solver: see swarmnav._jit).
    cons = np.empty((n, MAX_CONSTRAINTS, 3), dtype=np.float32)
    count = np.zeros(n, dtype=np.uint8)
    loose = np.full(n, np.inf, dtype=np.float32)
    never, loose_from = slack_bounds(dt, max_accel)
    for q in range(pairs.shape[0]):
        i = pairs[q, 0]
        j = pairs[q, 1]
        dx = pos[i, 0] - pos[j, 0]
        dy = pos[i, 1] - pos[j, 1]
        d = math.sqrt(dx * dx + dy * dy)
        if d <= 0.0:
            continue
        safe = rad[i] + rad[j] + margin[i] + margin[j]
        r = min(rate[i], rate[j])
        a = min(brake[i], brake[j])
        nx, ny, bi = pair_bound(dx, dy, d, vel[i, 0], vel[i, 1], vel[j, 0], vel[j, 1], safe, r,
                                a, dt, latency)  # fmt: skip
        _, _, bj = pair_bound(-dx, -dy, d, vel[j, 0], vel[j, 1], vel[i, 0], vel[i, 1], safe, r,
                              a, dt, latency)  # fmt: skip
        # The pair's slack, the same for both robots (up to rounding: the smaller is taken).
        slack = min(nx * vel[i, 0] + ny * vel[i, 1] - bi, -nx * vel[j, 0] - ny * vel[j, 1] - bj)
        if slack >= never:
            continue
        if slack >= loose_from:
            kept = stored_slack(slack)
            loose[i] = min(loose[i], kept)
            loose[j] = min(loose[j], kept)
            continue
        # A half-plane that no velocity of at most max_speed violates is left out.
        if max_speed <= 0.0 or bi > -max_speed:
            add_constraint(cons, count, i, nx, ny, bi, MAX_CONSTRAINTS)
        if max_speed <= 0.0 or bj > -max_speed:
            add_constraint(cons, count, j, -nx, -ny, bj, MAX_CONSTRAINTS)
    constrained = 0
    for i in range(n):
        px = pref[i, 0]
        py = pref[i, 1]
        out[i, 0] = px
        out[i, 1] = py
        infeasible[i] = False
        m = count[i]
        ex = px - vel[i, 0]
        ey = py - vel[i, 1]
        lo = np.float64(loose[i])
        within = ex * ex + ey * ey <= lo * lo
        if m == 0 and within:
            continue
        cx, cy, radius = velocity_domain(vel[i, 0], vel[i, 1], px, py, dt, max_speed, max_accel)
        # (The solution too must stay within the loose pairs' bound.)
        cx, cy, radius = loosely_bound(vel[i, 0], vel[i, 1], cx, cy, radius, lo)
        x, y, ok = safe_velocity(cons, i, min(m, MAX_CONSTRAINTS), cx, cy, radius, px, py)
        if x != px or y != py:
            constrained += 1
        out[i, 0] = x
        out[i, 1] = y
        infeasible[i] = not ok or m > MAX_CONSTRAINTS
    return constrained


def safe_velocities(
    positions: FloatArray,
    velocities: FloatArray,
    radius: FloatArray,
    preferred: FloatArray,
    dt: float,
    *,
    reach: float | FloatArray,
    rate: float | FloatArray = 0.2,
    brake: float | FloatArray = 0.0,
    margin: float | FloatArray = 0.0,
    latency: float = 0.0,
    max_speed: float = 0.0,
    max_accel: float = 0.0,
) -> tuple[FloatArray, NDArray[np.bool_], int]:
    """The safety layer for robots at ``positions`` moving at ``velocities`` ``(N, 2)`` that
    want the new velocities ``preferred`` ``(N, 2)`` for the next ``dt`` seconds.

    Pairs closer than ``reach`` (centre to centre; per robot, the larger of a pair's counts)
    are constrained by (S2); ``rate``, ``brake`` and ``margin`` are per robot or shared;
    ``latency`` (s) shortens the gaps by the distance the pairs close in that time;
    ``max_speed`` and ``max_accel`` (``<= 0``: none) bound the velocities reachable in a step.
    Returns ``(velocities (N, 2), infeasible (N,), robots whose velocity was changed)``;
    ``infeasible`` marks the robots whose constraints could not all be met (or that had more
    than ``MAX_CONSTRAINTS``, of which the most binding were kept).
    """
    pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
    n = len(pos)

    def per(x: float | FloatArray) -> FloatArray:
        # A writable copy: a read-only array would be another compiled signature.
        return np.array(np.broadcast_to(np.asarray(x, dtype=np.float64), n), dtype=np.float64)

    vel = np.ascontiguousarray(velocities, dtype=np.float64).reshape(n, 2)
    pref = np.ascontiguousarray(preferred, dtype=np.float64).reshape(n, 2)
    out = np.empty_like(pref)
    infeasible = np.zeros(n, dtype=bool)
    if n == 0:
        return out, infeasible, 0
    reach_all = per(reach)
    pairs = cKDTree(pos).query_pairs(float(reach_all.max()), output_type="ndarray")
    if len(pairs):
        d = np.hypot(*(pos[pairs[:, 0]] - pos[pairs[:, 1]]).T)
        pairs = pairs[d < np.maximum(reach_all[pairs[:, 0]], reach_all[pairs[:, 1]])]
    pairs = np.ascontiguousarray(pairs.reshape(-1, 2), dtype=np.int64)
    changed = _filter_listed(pairs, pos, vel, per(radius), per(margin), per(rate), per(brake),
                             pref, float(dt), float(latency), float(max_speed),
                             float(max_accel), out, infeasible)  # fmt: skip
    return out, infeasible, int(changed)
