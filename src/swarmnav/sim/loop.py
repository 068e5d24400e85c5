"""A controller driving any robot model: the general form of a step.

``ControlLoop`` measures the robots, asks the controller for their commands, has the robots
apply them, then advances the controller: ``swarmnav.sim.engine.Simulator`` does the same for
double integrators, fused and compiled. With ``DoubleIntegrator(engine="reference")`` and a
reference controller it is the straightforward engine the compiled one is tested against.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarmnav.control.controller import Controller
from swarmnav.control.obstacles import WallTerms
from swarmnav.scenario import Implementation, RobotKind, Scenario, Simulation
from swarmnav.sim.differential import robots_for_scenario
from swarmnav.sim.engine import Simulator, cohesion, min_pair_distance
from swarmnav.sim.robots import DoubleIntegrator, RobotModel
from swarmnav.sim.sensing import Sensing
from swarmnav.sim.state import StateView, SwarmState

FloatArray = NDArray[np.float64]


class ControlLoop:
    """``controller`` driving ``robots`` (a ``RobotModel``) at time step ``dt``.

    ``group[i]`` is the group robot ``i`` follows. ``robot_hook(loop) -> (N, 2)`` adds to every
    robot's command (after the controller's own terms). ``sensing`` (a
    ``swarmnav.sim.sensing.Sensing``) adds localisation noise to the positions the controller
    is fed and limits which neighbours repel each robot. The interface is the engine's: ``step``,
    ``state`` (the robots' arrays and the controller's ellipses), ``step_count``, ``contacts``,
    ``min_pair_distance`` and the rest.
    """

    #: A ``swarmnav.sim.protocol.Engine``, not a fused one (every step from Python).
    fused = False

    def __init__(
        self,
        controller: Controller,
        robots: RobotModel,
        group: ArrayLike,
        dt: float,
        robot_hook: Callable[[ControlLoop], FloatArray] | None = None,
        sensing: Sensing | None = None,
    ) -> None:
        self.controller = controller
        self.sensing = sensing
        self.robots = robots
        self.group = np.ascontiguousarray(group, dtype=np.int64)
        if self.group.shape != (len(robots.positions),):
            raise ValueError("group needs one value per robot")
        self.dt = float(dt)
        self.robot_hook = robot_hook
        self.step_count = 0
        #: See ``Simulator``: the safety layer's changes and unmet constraints (robot-steps).
        self.safety_changes = 0
        self.safety_unmet = 0
        self._corrections = 0
        self._contacts_seen = 0
        self.min_pair_distance = math.inf
        self.min_intergroup_gap = math.inf
        self.phase_times: dict[str, float] | None = None
        self._view = StateView(self)

    @property
    def n_robots(self) -> int:
        return len(self.robots.positions)

    @property
    def state(self) -> SwarmState:
        """The robots' arrays (the model's own) and the controller's ellipses."""
        return self._view

    def _view_get(self, name: str) -> np.ndarray:
        if name == "group":
            return self.group
        if name in ("params", "rates"):
            return getattr(self.controller, name)
        return getattr(self.robots, name)

    def _view_set(self, name: str, value: np.ndarray) -> None:
        if name == "group":
            self.group = np.ascontiguousarray(value, dtype=np.int64)
        elif name in ("params", "rates"):
            setattr(self.controller, name, np.asarray(value, dtype=float))
        else:
            setattr(self.robots, name, value)

    @property
    def contacts(self) -> int:
        return int(getattr(self.robots, "contacts", 0))

    @property
    def contact_corrections(self) -> int:
        """Steps in which the robots' contact pass had to push bodies apart."""
        return self._corrections

    @property
    def unresolved_overlaps(self) -> int:
        return int(getattr(self.robots, "unresolved_overlaps", 0))

    @property
    def arrived(self) -> NDArray[np.bool_]:
        return self.controller.paths.arrived

    def step(self) -> None:
        """Measure, command, apply for ``dt``, advance the controller."""
        r = self.robots
        extra = None if self.robot_hook is None else self.robot_hook(self)
        # A model may steer other points than its bodies' centres (a differential drive: the
        # points ahead of its axles, which feedback linearisation makes double integrators).
        pos = getattr(r, "control_positions", None)
        pos = r.positions if pos is None else pos
        vel = getattr(r, "control_velocities", None)
        vel = r.velocities if vel is None else vel
        if self.sensing is None:
            u = self.controller.commands(pos, vel, self.group, r.radius, extra)
        else:
            s = self.sensing
            u = self.controller.commands(s.measure(pos), vel, self.group, r.radius, extra,
                                         sensed=s.sensed)  # fmt: skip
        self.min_pair_distance = min(self.min_pair_distance,
                                     self.controller.last_min_pair_distance)  # fmt: skip
        self.min_intergroup_gap = min(self.min_intergroup_gap,
                                      self.controller.last_min_intergroup_gap)  # fmt: skip
        u = self._safe_commands(pos, vel, u)
        r.apply(u, self.dt)
        self.controller.advance(self.dt)
        self.step_count += 1
        if self.contacts > self._contacts_seen:
            self._corrections += 1
            self._contacts_seen = self.contacts

    def _safe_commands(self, pos: FloatArray, vel: FloatArray, u: FloatArray) -> FloatArray:
        """The commands ``u`` through the controller's safety layer (``control.safety``), for
        the robots' limits: the acceleration that takes each steered point to its safe
        velocity. A differential drive's point is kept ``r + offset`` from the others (the
        body lies within ``offset`` of it)."""
        ctl = self.controller
        if not np.any(ctl.robot_gains.safety_rate > 0):
            return u
        r = self.robots
        dt = self.dt
        radius = np.asarray(r.radius, dtype=float)
        offset = getattr(r, "offset", None)
        holonomic = getattr(r, "holonomic", None)
        if offset is not None and holonomic is not None:
            # Unicycles: the point's reachable speed is about a wheel's; its acceleration is
            # bounded by the wheels' (not a disc): no acceleration disc.
            radius = radius + np.where(holonomic, 0.0, offset)
            max_speed = float(np.max(np.where(holonomic, r.max_speed, r.max_wheel_speed)))
            max_accel = 0.0
        else:
            max_speed, max_accel = float(r.max_speed), float(r.max_accel)
        want = vel + u * dt
        if max_accel > 0:
            change = u * dt
            norm = np.hypot(change[:, 0], change[:, 1])
            big = norm > max_accel * dt
            want[big] = vel[big] + change[big] * (max_accel * dt / norm[big])[:, None]
        if max_speed > 0:
            speed = np.hypot(want[:, 0], want[:, 1])
            fast = speed > max_speed
            want[fast] *= (max_speed / speed[fast])[:, None]
        safe, unmet, changed = ctl.safe_velocities(
            pos, vel, self.group, radius, want, dt, max_speed=max_speed, max_accel=max_accel
        )
        self.safety_changes += changed
        self.safety_unmet += int(unmet.sum())
        moved = np.any(safe != want, axis=1)
        out = np.array(u, dtype=float)
        out[moved] = (safe[moved] - vel[moved]) / dt
        return out

    def cohesion(self) -> float:
        """Fraction of robots inside their own group's ellipse now."""
        return cohesion(self.state)

    def final_min_pair_distance(self) -> float:
        """Exact smallest distance between any two robots now (cKDTree, any range)."""
        return min_pair_distance(self.robots.positions)


def make_engine(
    state: SwarmState,
    controller: Controller,
    simulation: Simulation | None = None,
    robot_hook: Callable | None = None,
    walls: WallTerms | None = None,
) -> Simulator | ControlLoop:
    """The engine ``simulation.engine`` names for ``state`` and ``controller``: the fused
    ``Simulator`` (``"numba"``), or ``ControlLoop`` over a reference ``DoubleIntegrator``.
    ``walls``: the map's obstacles, for the fused engine only (give the others a
    ``robot_hook``)."""
    sim = simulation or Simulation()
    if sim.engine == Implementation.numba:
        return Simulator(state, controller, sim, robot_hook=robot_hook, walls=walls)
    controller.params = np.array(state.params, dtype=float)
    controller.rates = np.array(state.rates, dtype=float)
    robots = DoubleIntegrator(state.positions, state.velocities, state.radius, sim.max_speed,
                              sim.max_accel, engine="reference")  # fmt: skip
    return ControlLoop(controller, robots, state.group, sim.dt, robot_hook=robot_hook)


def robot_model_loop(
    scenario: Scenario,
    state: SwarmState,
    controller: Controller,
    robot_hook: Callable | None = None,
) -> ControlLoop:
    """``ControlLoop`` for a scenario with robot models, noise or sensing: its robots as
    ``swarmnav.sim.differential.DifferentialDrive`` (double-integrator groups mixed in) if a
    group is a differential drive, else ``DoubleIntegrator``, and its ``Sensing``."""
    controller.params = np.array(state.params, dtype=float)
    controller.rates = np.array(state.rates, dtype=float)
    return ControlLoop(controller, robot_model(scenario, state), state.group,
                       scenario.simulation.dt, robot_hook=robot_hook,
                       sensing=Sensing.from_scenario(scenario))  # fmt: skip


def robot_model(scenario: Scenario, state: SwarmState) -> RobotModel:
    """The scenario's robots at ``state``: ``swarmnav.sim.differential.DifferentialDrive``
    (double-integrator groups mixed in) if a group is a differential drive, else
    ``DoubleIntegrator``."""
    if any(g.robots.model == RobotKind.differential_drive for g in scenario.groups):
        return robots_for_scenario(scenario, state.positions, state.group)
    sim = scenario.simulation
    return DoubleIntegrator(state.positions, state.velocities, state.radius, sim.max_speed,
                            sim.max_accel, engine=sim.engine)  # fmt: skip
