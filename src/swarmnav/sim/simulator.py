"""The simulator: robots as structure-of-arrays, one step function, a recorder off the hot path.

A step, at fixed ``dt``:
1. every robot's control (eq. 4) against its own group's current ellipse;
2. optional extra accelerations (e.g. a method's own terms), from a hook;
3. the robots' double-integrator physics (semi-implicit Euler) and rigid-body contacts;
4. every group's abstraction controller (towards its current waypoint), plus optional
   group-level accelerations (the congestion forces of eq. 7), from a hook;
5. waypoint bookkeeping: a group moves to its next waypoint once within tolerance and after
   the hold time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from swarmnav.control.abstraction import (
    AbstractionGains,
    clip_norm,
    integrate_abstraction,
    pd_accel,
    within_tolerance,
)
from swarmnav.control.robot import robot_control, robot_control_reference
from swarmnav.geometry.cells import build_cell_list
from swarmnav.geometry.ellipse import contains
from swarmnav.sim import physics

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RobotGains:
    """Gains of eq. 4 for the robots of one group."""

    k1: float = 3.0
    k2: float = 1.0
    gamma: float = 4.0
    delta: float = 0.6
    k_rep: float = 0.01


@dataclass(slots=True)
class GroupSpec:
    """One group at run time: its initial ellipse, its waypoints and its gains."""

    name: str
    ellipse: FloatArray
    waypoints: FloatArray  # (W, 5); the last is the group's final target
    robot_gains: RobotGains = field(default_factory=RobotGains)
    abstraction_gains: AbstractionGains = field(default_factory=AbstractionGains)
    hold: float = 0.0  # seconds to dwell at each waypoint before moving on
    position_tol: float = 0.1
    angle_tol: float = 0.05
    shape_tol: float = 0.05
    pass_factor: float = 5.0  # intermediate waypoints are passed within pass_factor x tolerance


@dataclass(frozen=True, slots=True)
class SimConfig:
    dt: float = 0.02
    max_speed: float = 1.0  # robots' speed limit (<= 0: none)
    max_accel: float = 10.0  # robots' acceleration limit (<= 0: none)
    contact_sweeps: int = 16
    engine: str = "numba"  # "numba" (cell lists, parallel) or "reference" (NumPy + cKDTree)


@dataclass(slots=True)
class SwarmState:
    """All robots, structure-of-arrays, and all groups' abstractions."""

    positions: FloatArray  # (N, 2)
    velocities: FloatArray  # (N, 2)
    group: NDArray[np.int64]  # (N,)
    radius: FloatArray  # (N,)
    params: FloatArray  # (G, 5) ellipses
    rates: FloatArray  # (G, 5) their time derivatives

    @property
    def n_robots(self) -> int:
        return len(self.positions)

    @property
    def n_groups(self) -> int:
        return len(self.params)


def assign_groups(positions: FloatArray, ellipses: FloatArray) -> tuple[NDArray[np.int64], int]:
    """Each robot's group: the first ellipse that contains it (METHOD.md §3).

    A robot inside no ellipse joins the one whose boundary is nearest in normalised distance;
    the number of such robots is returned so that it can be reported.
    """
    inside = np.stack([contains(positions, *e) for e in ellipses], axis=1)  # (N, G)
    group = np.argmax(inside, axis=1).astype(np.int64)
    outside = ~inside.any(axis=1)
    if outside.any():
        # Normalised radius r = sqrt((x/s)^2 + (y/t)^2): the ellipse whose r is smallest.
        norm = []
        for e in ellipses:
            c, sn = math.cos(e[2]), math.sin(e[2])
            dx, dy = positions[:, 0] - e[0], positions[:, 1] - e[1]
            lx, ly = c * dx + sn * dy, -sn * dx + c * dy
            norm.append(np.hypot(lx / e[3], ly / e[4]))
        group[outside] = np.argmin(np.stack(norm, axis=1)[outside], axis=1)
    return group, int(outside.sum())


class Simulator:
    """Steps a swarm. Hooks let higher layers add terms without touching the step itself.

    ``robot_hook(sim) -> (N, 2)`` adds to every robot's control before integration;
    ``group_hook(sim) -> (G, 2)`` adds to every group centre's acceleration (eq. 7's forces).
    """

    def __init__(
        self,
        state: SwarmState,
        groups: list[GroupSpec],
        config: SimConfig | None = None,
        robot_hook: Callable[[Simulator], FloatArray] | None = None,
        group_hook: Callable[[Simulator], FloatArray] | None = None,
    ) -> None:
        if len(groups) != state.n_groups:
            raise ValueError("one GroupSpec per group is needed")
        self.state = state
        self.groups = groups
        self.config = config or SimConfig()
        if self.config.engine not in ("numba", "reference"):
            raise ValueError(f"unknown engine {self.config.engine!r}")
        self.robot_hook = robot_hook
        self.group_hook = group_hook
        self.step_count = 0
        g = groups
        self._k1 = np.array([x.robot_gains.k1 for x in g])
        self._k2 = np.array([x.robot_gains.k2 for x in g])
        self._gamma = np.array([x.robot_gains.gamma for x in g])
        self._delta = np.array([x.robot_gains.delta for x in g])
        self._k_rep = np.array([x.robot_gains.k_rep for x in g])
        ag = [x.abstraction_gains for x in g]
        self._kp = np.array([a.kp for a in ag])
        self._kd = np.array([a.kd for a in ag])
        self._max_speed = np.array([a.max_speed for a in ag])
        self._max_accel = np.array([a.max_accel for a in ag])
        self._max_group_accel = np.array([a.max_group_accel for a in ag])
        self._max_ang = np.array([a.max_angular_speed for a in ag])
        self._max_shape = np.array([a.max_shape_rate for a in ag])
        self.waypoint_index = np.zeros(len(g), dtype=np.int64)
        self.hold_left = np.array([x.hold for x in g], dtype=float)
        self.arrived = np.zeros(len(g), dtype=bool)
        # Accumulated measurements.
        self.contacts = 0
        self.unresolved_overlaps = 0
        self.min_pair_distance = math.inf
        self.min_intergroup_gap = math.inf  # between robots of different groups, within delta
        self._cell_cutoff = max(float(self._delta.max()), 2.0 * float(state.radius.max(initial=0)))

    # -- targets -----------------------------------------------------------------------------
    def current_targets(self) -> FloatArray:
        """Each group's current waypoint, ``(G, 5)``."""
        return np.stack(
            [
                spec.waypoints[min(int(k), len(spec.waypoints) - 1)]
                for spec, k in zip(self.groups, self.waypoint_index, strict=True)
            ]
        )

    def group_accel(self) -> FloatArray:
        """Every abstraction's acceleration, ``(G, 5)``.

        The PD law's centre acceleration is limited to ``max_accel`` first, so that the group
        forces of the hook (limited to ``max_group_accel``) are not swamped by a far goal.
        """
        s = self.state
        a = pd_accel(s.params, s.rates, self.current_targets(), self._kp, self._kd)
        a[:, :2] = clip_norm(a[:, :2], self._max_accel)
        if self.group_hook is not None:
            a[:, :2] += clip_norm(self.group_hook(self), self._max_group_accel)
        return a

    # -- the step ----------------------------------------------------------------------------
    def step(self) -> None:
        s = self.state
        cfg = self.config
        args = (
            s.positions, s.velocities, s.group, s.radius, s.params,
            self._k1, self._k2, self._gamma, self._delta, self._k_rep,
        )  # fmt: skip
        if cfg.engine == "numba":
            u, min_d, gap_other = robot_control(*args)
        else:
            u, min_d, gap_other = robot_control_reference(*args)
        self.min_pair_distance = min(self.min_pair_distance, min_d)
        self.min_intergroup_gap = min(self.min_intergroup_gap, gap_other)
        if self.robot_hook is not None:
            u += self.robot_hook(self)
        if cfg.engine == "numba":
            physics.integrate(s.positions, s.velocities, u, cfg.dt, cfg.max_speed, cfg.max_accel)
            cells = build_cell_list(s.positions, self._cell_cutoff)
            c, left = physics.resolve_contacts(
                s.positions, s.velocities, s.radius, cells, cfg.contact_sweeps
            )
        else:
            physics.integrate_reference(
                s.positions, s.velocities, u, cfg.dt, cfg.max_speed, cfg.max_accel
            )
            c, left = physics.resolve_contacts_reference(
                s.positions, s.velocities, s.radius, cfg.contact_sweeps
            )
        self.contacts += c
        self.unresolved_overlaps += left
        a = self.group_accel()
        s.params, s.rates = integrate_abstraction(
            s.params, s.rates, a, cfg.dt,
            self._max_speed, self._max_accel + self._max_group_accel, self._max_ang,
            self._max_shape,
        )  # fmt: skip
        self._advance_waypoints()
        self.step_count += 1

    def _advance_waypoints(self) -> None:
        s = self.state
        targets = self.current_targets()
        for gi, spec in enumerate(self.groups):
            last = self.waypoint_index[gi] >= len(spec.waypoints) - 1
            f = 1.0 if last else spec.pass_factor
            ok = within_tolerance(
                s.params[gi : gi + 1],
                s.rates[gi : gi + 1],
                targets[gi : gi + 1],
                spec.position_tol * f,
                spec.angle_tol * f,
                spec.shape_tol * f,
                spec.abstraction_gains.max_speed * 0.1 if last or spec.hold > 0 else None,
            )[0]
            if not ok:
                continue
            if self.hold_left[gi] > 0:
                self.hold_left[gi] -= self.config.dt
                continue
            if last:
                self.arrived[gi] = True
            else:
                self.waypoint_index[gi] += 1
                self.hold_left[gi] = spec.hold

    # -- measurements ------------------------------------------------------------------------
    def cohesion(self) -> float:
        """Fraction of robots inside their own group's ellipse now."""
        s = self.state
        e = s.params[s.group]
        inside = contains(s.positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
        return float(inside.mean()) if len(inside) else 1.0

    def final_min_pair_distance(self) -> float:
        """Exact smallest distance between any two robots now (cKDTree, any range)."""
        from scipy.spatial import cKDTree

        if self.state.n_robots < 2:
            return math.inf
        d, _ = cKDTree(self.state.positions).query(self.state.positions, k=2)
        return float(d[:, 1].min())


class Recorder:
    """Keeps every ``stride``-th state: a copy, taken between steps (never inside one)."""

    def __init__(self, stride: int = 10) -> None:
        if stride < 1:
            raise ValueError("stride must be >= 1")
        self.stride = stride
        self.steps: list[int] = []
        self.positions: list[FloatArray] = []
        self.velocities: list[FloatArray] = []
        self.params: list[FloatArray] = []

    def maybe_record(self, sim: Simulator, force: bool = False) -> None:
        if force or sim.step_count % self.stride == 0:
            if self.steps and self.steps[-1] == sim.step_count:
                return
            self.steps.append(sim.step_count)
            self.positions.append(sim.state.positions.copy())
            self.velocities.append(sim.state.velocities.copy())
            self.params.append(sim.state.params.copy())

    def arrays(self, sim: Simulator) -> dict[str, np.ndarray]:
        """The recording as arrays, ready for ``numpy.savez``."""
        return {
            "steps": np.asarray(self.steps, dtype=np.int64),
            "time": np.asarray(self.steps, dtype=float) * sim.config.dt,
            "positions": np.asarray(self.positions),
            "velocities": np.asarray(self.velocities),
            "params": np.asarray(self.params),
            "group": sim.state.group.copy(),
            "radius": sim.state.radius.copy(),
        }
