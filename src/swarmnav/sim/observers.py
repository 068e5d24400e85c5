"""What is measured after every step, compiled: no Python over robots between steps.

``observe_step`` counts, for the robots as they are after a step, those in their group's goal
region, the congested ones (slower than ``congestion_speed`` and not yet in their goal region),
the groups whose every robot is in its goal region (the step is kept as the group's completion
step), and tests completion:

* ``goal_region``: every robot is inside its group's goal region;
* ``settled``: every group has arrived at its last waypoint, the robots' mean speed is below
  ``speed`` and at least ``cohesion`` of them are inside their own ellipse.

The mean speed is summed in slot order, where NumPy sums pairwise in robot order: the two
agree to about ``N`` ulps, so a mean within ``SPEED_MARGIN`` of the threshold is left to the
caller to decide exactly (``UNDECIDED``). Every other test is exact: the same arithmetic as
``swarmnav.geometry.ellipse.contains`` and ``numpy.hypot``.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from swarmnav import _jit  # noqa: F401  (numba's cache keyed by the kernels' sources)
from swarmnav.geometry.ellipse_kernels import contains_one, goal_frames, in_frame

#: Completion kinds, as the compiled observer takes them.
GOAL_REGION, SETTLED = 0, 1
#: What ``observe_step`` found: not complete, complete, or too close to tell in slot order.
NOT_COMPLETE, COMPLETE, UNDECIDED = 0, 1, 2
#: A mean speed within this relative distance of the threshold is decided by the caller.
SPEED_MARGIN = 1e-9


class Observed(NamedTuple):
    """What a run observes after each step, and with which settings, kept in place from step
    to step (``World``'s, a batch's run's): ``observe_step``'s arguments, by name."""

    goals: np.ndarray  # (G, 5): the groups' goal regions
    slow: float  # the congestion speed: slower (and not in its goal region) is congested
    missing: np.ndarray  # (G,) int64 scratch
    group_done: np.ndarray  # (G,) int64: each group's completion step, -1 until it has one
    congestion: np.ndarray  # (1,) int64: the congested robot-steps so far
    kind: int  # GOAL_REGION or SETTLED
    speed: float  # a settled completion's mean speed threshold
    cohesion: float  # and its fraction of robots inside their ellipse
    outside: np.ndarray  # (N,) int64: steps each robot has been outside, without a break
    longest: np.ndarray  # (N,) int64: each robot's longest such spell


@numba.njit(cache=True, error_model="numpy")
def observe_step(
    pos, vel, grp, observer, step, check, arrived, params, ids,
):  # fmt: skip  # pragma: no cover - compiled
    """Count the step's observations in place and test completion (see the module).

    ``observer``: an ``Observed``, the settings and the counters kept from step to step
    (``missing`` is scratch; ``group_done[q]`` is set to ``step`` when group ``q`` is first
    complete; ``congestion[0]`` accumulates the congested robots). With ``check``, returns
    ``COMPLETE``, ``NOT_COMPLETE`` or ``UNDECIDED``; without, ``NOT_COMPLETE``.
    ``outside[ids[k]]`` counts the steps robot ``ids[k]`` has been outside its own ellipse
    ``params[grp[k]]`` without a break, ``longest[ids[k]]`` the longest such spell (the
    stranded robots are those whose spell grew past the scenario's time).
    """
    goals, slow, missing = observer.goals, observer.slow, observer.missing
    group_done, congestion, kind = observer.group_done, observer.congestion, observer.kind
    speed, cohesion = observer.speed, observer.cohesion
    outside, longest = observer.outside, observer.longest
    n = pos.shape[0]
    g = goals.shape[0]
    for q in range(g):
        missing[q] = 0
    # The mean speed is needed only for a settled completion, once every group has arrived.
    need_mean = check and kind != GOAL_REGION
    for q in range(g):
        need_mean = need_mean and arrived[q]
    frames = goal_frames(goals)
    own = goal_frames(params)
    slow2 = slow * slow
    slow_count = 0
    away = 0
    total_speed = 0.0
    for k in range(n):
        q = grp[k]
        at_goal = in_frame(pos[k, 0], pos[k, 1], frames, q)
        i = ids[k]
        if in_frame(pos[k, 0], pos[k, 1], own, q):
            outside[i] = 0
        else:
            outside[i] += 1
            longest[i] = max(longest[i], outside[i])
        vx = vel[k, 0]
        vy = vel[k, 1]
        if need_mean:
            total_speed += math.hypot(vx, vy)
        if not at_goal:
            missing[q] += 1
            away += 1
            # v < slow, with numpy.hypot's v: decided on the squares away from the threshold
            # (their rounding is far below the margins), exactly near it.
            v2 = vx * vx + vy * vy
            if v2 < slow2 * (1.0 - 1e-9):
                slow_count += 1
            elif not v2 > slow2 * (1.0 + 1e-9) and math.hypot(vx, vy) < slow:
                slow_count += 1
    congestion[0] += slow_count
    for q in range(g):
        if missing[q] == 0 and group_done[q] < 0:
            group_done[q] = step
    if not check:
        return NOT_COMPLETE
    if kind == GOAL_REGION:
        return COMPLETE if away == 0 else NOT_COMPLETE
    for q in range(g):
        if not arrived[q]:
            return NOT_COMPLETE
    mean = total_speed / n if n else 0.0
    if abs(mean - speed) <= SPEED_MARGIN * speed:
        return UNDECIDED
    if not mean < speed:
        return NOT_COMPLETE
    inside = 0
    for k in range(n):
        inside += contains_one(pos[k, 0], pos[k, 1], params[grp[k]])
    share = inside / n if n else 1.0
    return COMPLETE if share >= cohesion else NOT_COMPLETE


@numba.njit(cache=True, error_model="numpy")
def series_counts(pos, vel, grp, ids, goals, slow, params, speed):  # pragma: no cover - compiled
    """What a sample of the series counts: the robots inside their own ellipse, in their goal
    region, and congested; ``speed[ids[k]]`` gets robot ``ids[k]``'s speed (robot order, for
    the caller's mean, summed as NumPy sums)."""
    inside = 0
    at_goal = 0
    congested = 0
    for k in range(pos.shape[0]):
        q = grp[k]
        v = math.hypot(vel[k, 0], vel[k, 1])
        speed[ids[k]] = v
        inside += contains_one(pos[k, 0], pos[k, 1], params[q])
        there = contains_one(pos[k, 0], pos[k, 1], goals[q])
        at_goal += there
        congested += (v < slow) and not there
    return inside, at_goal, congested


@numba.njit(cache=True, error_model="numpy")
def nearest_in_own_group(pos, grp):  # pragma: no cover - compiled
    """How many robots have their nearest neighbour (brute force; the first of equals) in their
    own group: ``coherence`` times the number of robots."""
    n = pos.shape[0]
    same = 0
    for i in range(n):
        best = np.inf
        who = -1
        for j in range(n):
            if j == i:
                continue
            dx = pos[i, 0] - pos[j, 0]
            dy = pos[i, 1] - pos[j, 1]
            d2 = dx * dx + dy * dy
            if d2 < best:
                best = d2
                who = j
        same += who >= 0 and grp[who] == grp[i]
    return same
