"""``swarmnav ros2-sim``: a scenario's fleet simulated behind the bridge's topics.

The simulator subscribes to each robot's ``geometry_msgs/Twist`` on ``/<robot>/cmd_vel``,
moves the robots with the scenario's robot model (``make_robot_model``, the seam: by default
``scenario_robots``, the model ``swarmnav run`` simulates, with the scenario's actuation noise)
and publishes each robot's ``nav_msgs/Odometry`` on ``/<robot>/odom`` at a fixed rate. A
differential drive takes a Twist as a real one does: ``linear.x`` and ``angular.z`` set its
wheel speeds, within its wheel-speed and wheel-acceleration limits
(``DifferentialDrive.apply_unicycle``; ``linear.y`` is ignored). For a double integrator a
Twist is a velocity command, which ``track_velocity`` follows (an acceleration towards it,
within the model's limits). A robot whose last command is older than ``cmd_timeout`` is driven
to rest, as a real robot's watchdog would. The odometry carries the scenario's localisation
noise (``noise.position`` on x and y, ``noise.heading`` on the yaw; the true state is what
moves), drawn from the seed's own stream.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarmnav.io import atomic_write_json
from swarmnav.ros2.bridge import CMD_PATTERN, ODOM_PATTERN, run_node
from swarmnav.scenario import Scenario
from swarmnav.sim.differential import STREAM_POSITION, stream_rng
from swarmnav.sim.loop import robot_model
from swarmnav.sim.placement import initial_state
from swarmnav.sim.robots import RobotModel
from swarmnav.sim.state import SwarmState

FloatArray = np.ndarray


def scenario_robots(scenario: Scenario, state: SwarmState) -> RobotModel:
    """The default robot model: the scenario's (``swarmnav.sim.loop.robot_model``: differential
    drives if a group is one, else double integrators), in the reference engine (nothing to
    compile before the first odometry)."""
    sim = scenario.simulation.model_copy(update={"engine": "reference"})
    return robot_model(scenario.model_copy(update={"simulation": sim}), state)


def track_velocity(model: RobotModel, wanted: FloatArray, dt: float) -> FloatArray:
    """Commands (accelerations) that bring each robot's velocity to ``wanted`` (``(N, 2)``,
    world frame) within a step, as far as the model's acceleration limit allows."""
    return (np.asarray(wanted, dtype=float) - model.velocities) / dt


#: The seam: scenario and initial state -> the robot model the simulator moves.
RobotModelFactory = Callable[[Scenario, SwarmState], RobotModel]
#: Robot model, the commanded world-frame velocities and dt -> the model's commands.
TwistTracker = Callable[[RobotModel, FloatArray, float], FloatArray]


@dataclass
class SimOptions:
    rate: float = 20.0  # odometry messages per second
    cmd_timeout: float = 0.5  # seconds without a command: the robot is brought to rest
    frame_id: str = "odom"
    odom_pattern: str = ODOM_PATTERN
    cmd_pattern: str = CMD_PATTERN
    drop_odom: dict[str, float] = field(default_factory=dict)  # robot -> stop after T s
    out: Path | None = None  # final state as JSON, on exit


class FleetSim:
    """The robots of ``scenario`` (named ``names``) moved by their model under ROS commands."""

    def __init__(self, rclpy: Any, scenario: Scenario, names: list[str], options: SimOptions,
                 make_robot_model: RobotModelFactory = scenario_robots,
                 tracker: TwistTracker = track_velocity) -> None:  # fmt: skip
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry

        self._Odometry = Odometry
        state, _ = initial_state(scenario)
        if len(state.group) != len(names):
            raise ValueError(f"the scenario has {len(state.group)} robots, got {len(names)} names")
        unknown = set(options.drop_odom) - set(names)
        if unknown:
            raise ValueError(f"--drop-odom: no robot {sorted(unknown)[0]!r}")
        self.names, self.options = names, options
        self.model = make_robot_model(scenario, state)
        self.tracker = tracker
        self.dt = float(scenario.simulation.dt)
        n = len(names)
        self.linear = np.zeros((n, 2))  # the last Twist's linear x, y (body frame)
        self.angular = np.zeros(n)  # and its angular z
        self.cmd_stamp = np.full(n, -math.inf)
        self.noise = scenario.noise
        self.odom_rng = stream_rng(scenario.simulation.seed, STREAM_POSITION)
        self.t0 = time.monotonic()
        self.sim_time = 0.0
        self.node = rclpy.create_node("swarmnav_sim")
        self.odom = [self.node.create_publisher(Odometry, options.odom_pattern.format(robot=r),
                                                10) for r in names]  # fmt: skip
        self._subs = [self.node.create_subscription(Twist, options.cmd_pattern.format(robot=r),
                                                    self._on_cmd(i), 10)
                      for i, r in enumerate(names)]  # fmt: skip
        self.step_timer = self.node.create_timer(self.dt, self.step)
        self.odom_timer = self.node.create_timer(1.0 / options.rate, self.publish_odom)

    def headings(self) -> FloatArray:
        """Each robot's yaw: the model's ``headings`` if it has them, else 0 (holonomic)."""
        h = getattr(self.model, "headings", None)
        return np.zeros(len(self.names)) if h is None else np.asarray(h, dtype=float)

    def _on_cmd(self, i: int) -> Callable[[Any], None]:
        def receive(msg: Any) -> None:
            self.linear[i] = (msg.linear.x, msg.linear.y)
            self.angular[i] = msg.angular.z
            self.cmd_stamp[i] = time.monotonic()

        return receive

    def step(self) -> None:
        fresh = time.monotonic() - self.cmd_stamp <= self.options.cmd_timeout
        linear = np.where(fresh[:, None], self.linear, 0.0)
        # A Twist is in the robot's body frame.
        yaw = self.headings()
        c, s = np.cos(yaw), np.sin(yaw)
        wanted = np.stack((c * linear[:, 0] - s * linear[:, 1],
                           s * linear[:, 0] + c * linear[:, 1]), axis=1)  # fmt: skip
        commands = self.tracker(self.model, wanted, self.dt)
        unicycle = getattr(self.model, "apply_unicycle", None)
        if unicycle is not None:
            unicycle(linear[:, 0], np.where(fresh, self.angular, 0.0), self.dt, commands)
        else:
            self.model.apply(commands, self.dt)
        self.sim_time += self.dt

    def publish_odom(self) -> None:
        elapsed = time.monotonic() - self.t0
        stamp = self.node.get_clock().now().to_msg()
        pos, vel, yaw = self.model.positions, self.model.velocities, self.headings()
        n = len(self.names)
        if self.noise.position > 0:
            pos = pos + self.noise.position * self.odom_rng.standard_normal((n, 2))
        if self.noise.heading > 0:
            yaw = yaw + self.noise.heading * self.odom_rng.standard_normal(n)
        turn = getattr(self.model, "turn_rates", None)
        turn = np.zeros(n) if turn is None else np.asarray(turn, dtype=float)
        for i, (name, pub) in enumerate(zip(self.names, self.odom, strict=True)):
            if elapsed >= self.options.drop_odom.get(name, math.inf):
                continue
            m = self._Odometry()
            m.header.stamp, m.header.frame_id = stamp, self.options.frame_id
            m.child_frame_id = f"{name}/base_link"
            m.pose.pose.position.x, m.pose.pose.position.y = float(pos[i, 0]), float(pos[i, 1])
            m.pose.pose.orientation.z = math.sin(yaw[i] / 2.0)
            m.pose.pose.orientation.w = math.cos(yaw[i] / 2.0)
            c, s = math.cos(yaw[i]), math.sin(yaw[i])
            m.twist.twist.linear.x = float(c * vel[i, 0] + s * vel[i, 1])
            m.twist.twist.linear.y = float(-s * vel[i, 0] + c * vel[i, 1])
            m.twist.twist.angular.z = float(turn[i])
            pub.publish(m)

    def final_state(self) -> dict[str, Any]:
        return {
            "names": self.names,
            "positions": self.model.positions.tolist(),
            "velocities": self.model.velocities.tolist(),
            "headings": self.headings().tolist(),
            "sim_time": self.sim_time,
        }

    def write_out(self) -> None:
        if self.options.out is not None:
            atomic_write_json(self.options.out, self.final_state())


def run_sim(scenario: Scenario, names: list[str], options: SimOptions,
            duration: float | None = None,
            make_robot_model: RobotModelFactory = scenario_robots) -> int:  # fmt: skip
    """Simulate until a signal (or ``duration``); the final state is written on the way out."""
    return run_node(lambda rclpy: FleetSim(rclpy, scenario, names, options, make_robot_model),
                    lambda sim: sim.write_out, duration)  # fmt: skip
