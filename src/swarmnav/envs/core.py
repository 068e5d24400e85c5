"""What the environments share, without Gymnasium or PettingZoo: the task of a group.

A group is an agent. Its **action** is a ``(5,)`` array, one of two kinds (``ACTIONS``):

* ``"target"`` (the default): the ellipse ``(x, y, theta, s, t)`` the group is to reach; it
  becomes the group's only waypoint (``Controller.set_path``, made only when the target
  changes), which the paper's PD law with its limits and eq. 7's congestion forces then
  follow. Bounds: ``x`` and ``y`` in the scenario's ``world`` bounds, ``theta`` in
  ``[-pi, pi]``, ``s`` and ``t`` in ``[MIN_SEMI_AXIS, half the world's larger side]``.
* ``"velocity"``: the ellipse's rates, each in ``[-1, 1]`` as a fraction of its limit
  (``max_speed`` for ``x`` and ``y``, ``max_angular_speed`` for ``theta``,
  ``max_shape_rate`` for ``s`` and ``t``). It is given to the PD law as the target the law
  holds that rate at (``params + kd / kp * rate``: no acceleration at that rate), so the
  limits, the congestion forces and the robots below are the same as for a target.

Actions outside their bounds are clipped; a wrong shape or a value that is not finite raises
``ValueError``.

Its **observation** is a float32 vector (``observation_size``): its ellipse (5), the ellipse's
rates (5), its goal region (5), the fraction of its robots inside its ellipse (1), the local
clearance (1: the distance from its centre to the nearest obstacle, at most
``clearance_range``; ``clearance_range`` without a map), then for each of the ``neighbours``
nearest other groups (by centre) within ``sense_range``: their centre relative to its own
(2), their ``theta``, ``s``, ``t`` (3) and 1.0 (present); zeros where there is none.

Its **reward** per environment step, with the weights of ``RewardWeights``: ``progress`` per
metre its centre came closer to its goal's, ``arrival`` once, at the step its robots are all in
its goal region for the first time, minus ``congestion`` per second times the fraction of its
robots congested (slower than ``completion.congestion_speed`` outside their goal region) at
the end of the step, minus ``lost`` per second times the fraction of its robots outside its
ellipse then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarmnav.geometry.ellipse import contains
from swarmnav.scenario import Scenario

FloatArray = NDArray[np.float64]

#: The kinds of action (see the module).
ACTIONS = ("target", "velocity")
#: The smallest semi-axis a target may ask for (metres).
MIN_SEMI_AXIS = 0.1
#: Observation columns before the neighbours', and per neighbour.
OWN_COLUMNS = 17
NEIGHBOUR_COLUMNS = 6


@dataclass(frozen=True)
class RewardWeights:
    """The reward's weights (see ``swarmnav.envs.core``): per metre of progress, per arrival,
    per second of the whole group congested, per second of the whole group lost."""

    progress: float = 1.0
    arrival: float = 10.0
    congestion: float = 0.1
    lost: float = 1.0

    def __post_init__(self) -> None:
        for name in ("progress", "arrival", "congestion", "lost"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"reward weight {name} must be finite")


class GroupTask:
    """The spaces' bounds, the actions' targets, the observations and the rewards of a
    scenario's groups (see the module), on arrays batched over worlds: ``(B, G, ...)``.

    ``controlled``: the groups (indices) that are agents; the others follow their scenario's
    path. ``frame_skip``: engine steps per environment step.
    """

    def __init__(
        self,
        scenario: Scenario,
        controlled: list[int],
        action: str = "target",
        frame_skip: int = 10,
        neighbours: int = 3,
        sense_range: float = 10.0,
        clearance_range: float = 5.0,
        weights: RewardWeights | None = None,
    ) -> None:
        if action not in ACTIONS:
            raise ValueError(f"unknown action kind {action!r} (one of {', '.join(ACTIONS)})")
        if not isinstance(frame_skip, int | np.integer) or frame_skip < 1:
            raise ValueError(f"frame_skip must be an integer >= 1, got {frame_skip!r}")
        if neighbours < 0:
            raise ValueError(f"neighbours must be >= 0, got {neighbours}")
        if not (sense_range > 0 and clearance_range > 0):
            raise ValueError("sense_range and clearance_range must be > 0")
        n = len(scenario.groups)
        if not controlled or any(not 0 <= g < n for g in controlled):
            raise ValueError(f"controlled groups must be some of 0 .. {n - 1}")
        self.scenario = scenario
        self.controlled = np.array(controlled, dtype=np.int64)
        self.action = action
        self.frame_skip = int(frame_skip)
        self.neighbours = min(int(neighbours), n - 1)
        self.sense_range = float(sense_range)
        self.clearance_range = float(clearance_range)
        self.weights = weights or RewardWeights()
        self.duration = self.frame_skip * scenario.simulation.dt
        w = scenario.world
        big = 0.5 * max(w.xmax - w.xmin, w.ymax - w.ymin)
        if action == "target":
            self.low = np.array([w.xmin, w.ymin, -math.pi, MIN_SEMI_AXIS, MIN_SEMI_AXIS])
            self.high = np.array([w.xmax, w.ymax, math.pi, big, big])
        else:
            self.low, self.high = -np.ones(5), np.ones(5)
        self.observation_size = OWN_COLUMNS + NEIGHBOUR_COLUMNS * self.neighbours

    # -- actions -------------------------------------------------------------------------------
    def check_actions(self, actions: Any, n_worlds: int | None = None) -> FloatArray:
        """``actions`` as a float array, ``(C, 5)`` (or ``(B, C, 5)`` with ``n_worlds``), clipped
        to the bounds; ``ValueError`` for a wrong shape or a value that is not finite."""
        a = np.asarray(actions, dtype=np.float64)
        c = len(self.controlled)
        shape = (c, 5) if n_worlds is None else (n_worlds, c, 5)
        if a.shape != shape:
            raise ValueError(f"actions: expected shape {shape} (one (5,) action per controlled "
                             f"group), got {a.shape}")  # fmt: skip
        if not np.all(np.isfinite(a)):
            raise ValueError("actions must be finite")
        return np.clip(a, self.low, self.high)

    def targets(self, actions: FloatArray, params: FloatArray, gains: FloatArray) -> FloatArray:
        """The target ellipses ``(..., 5)`` of ``actions`` (checked, ``(..., 5)``) for groups at
        ``params`` (same shape), ``gains`` ``(..., 5)``: each group's ``(max_speed,
        max_angular_speed, max_shape_rate, kp, kd)``."""
        if self.action == "target":
            return actions
        scale = np.stack([gains[..., 0], gains[..., 0], gains[..., 1], gains[..., 2],
                          gains[..., 2]], axis=-1)  # fmt: skip
        kp, kd = gains[..., 3], gains[..., 4]
        lead = np.where(kp > 0, kd / np.where(kp > 0, kp, 1.0), 0.0)
        out = params + lead[..., None] * actions * scale
        out[..., 3:] = np.maximum(out[..., 3:], MIN_SEMI_AXIS)
        return out

    # -- observations and rewards --------------------------------------------------------------
    def observe(
        self, params: FloatArray, rates: FloatArray, goals: FloatArray, inside: FloatArray,
        clearance: FloatArray,
    ) -> NDArray[np.float32]:  # fmt: skip
        """Every controlled group's observation, ``(B, C, observation_size)``, from every
        group's ``params``, ``rates``, ``goals`` ``(B, G, 5)``, fraction ``inside`` its ellipse
        and ``clearance`` ``(B, G)``."""
        c = self.controlled
        b = params.shape[0]
        out = np.zeros((b, len(c), self.observation_size), dtype=np.float32)
        out[:, :, 0:5] = params[:, c]
        out[:, :, 5:10] = rates[:, c]
        out[:, :, 10:15] = goals[:, c]
        out[:, :, 15] = inside[:, c]
        out[:, :, 16] = np.minimum(clearance[:, c], self.clearance_range)
        k = self.neighbours
        if k:
            centre = params[:, :, :2]
            rel = centre[:, None, :, :] - centre[:, c, None, :]  # (B, C, G, 2)
            dist = np.hypot(rel[..., 0], rel[..., 1])
            dist[:, np.arange(len(c)), c] = np.inf  # not itself
            near = np.argsort(dist, axis=-1, kind="stable")[..., :k]  # (B, C, k)
            d = np.take_along_axis(dist, near, axis=-1)
            seen = d <= self.sense_range
            r = np.take_along_axis(rel, near[..., None], axis=2)
            other = np.take_along_axis(params[:, None, :, 2:5], near[..., None], axis=2)
            cols = np.concatenate([r, other, np.ones_like(d)[..., None]], axis=-1)
            cols[~seen] = 0.0
            out[:, :, OWN_COLUMNS:] = cols.reshape(b, len(c), -1)
        return out

    def goal_distance(self, params: FloatArray, goals: FloatArray) -> FloatArray:
        """Each controlled group's centre's distance to its goal's centre, ``(B, C)``."""
        c = self.controlled
        d = params[:, c, :2] - goals[:, c, :2]
        return np.hypot(d[..., 0], d[..., 1])

    def rewards(
        self, before: FloatArray, after: FloatArray, arrived: NDArray[np.bool_],
        congested: FloatArray, lost: FloatArray,
    ) -> FloatArray:  # fmt: skip
        """The controlled groups' rewards ``(B, C)``: goal distances ``before`` and ``after``
        the step, which groups ``arrived`` in it, every group's fraction ``congested`` and
        ``lost`` ``(B, G)`` at its end."""
        w, c, t = self.weights, self.controlled, self.duration
        return (w.progress * (before - after) + w.arrival * arrived
                - t * (w.congestion * congested[:, c] + w.lost * lost[:, c]))  # fmt: skip


def group_fractions(
    positions: FloatArray, velocities: FloatArray, group_row: NDArray[np.int64],
    params: FloatArray, goals: FloatArray, slow: FloatArray, n_rows: int,
) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Each group's fraction of robots inside its ellipse, and congested (slower than ``slow``
    of its world, outside its goal region), ``(n_rows,)`` each. ``group_row``: each robot's
    group as a row of ``params`` and ``goals`` (``(n_rows, 5)``); ``slow``: per row."""
    e = params[group_row]
    inside = contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
    g = goals[group_row]
    at_goal = contains(positions, g[:, 0], g[:, 1], g[:, 2], g[:, 3], g[:, 4])
    speed = np.hypot(velocities[:, 0], velocities[:, 1])
    congested = (speed < slow[group_row]) & ~at_goal
    size = np.maximum(np.bincount(group_row, minlength=n_rows), 1)
    return (np.bincount(group_row, weights=inside, minlength=n_rows) / size,
            np.bincount(group_row, weights=congested, minlength=n_rows) / size)  # fmt: skip


def controller_gains(ctl: Any) -> FloatArray:
    """A controller's ``(max_speed, max_angular_speed, max_shape_rate, kp, kd)`` per group,
    ``(G, 5)``: what a velocity action is scaled and led by."""
    gg = ctl.group_gains
    return np.stack([gg.max_speed, gg.max_angular_speed, gg.max_shape_rate, gg.kp, gg.kd],
                    axis=-1)  # fmt: skip


def frame_of(ax: Any) -> NDArray[np.uint8]:
    """The RGB pixels ``(H, W, 3)`` of the figure ``ax`` is drawn on (its Agg canvas)."""
    fig = ax.figure
    fig.canvas.draw()
    return np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
