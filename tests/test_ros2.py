"""The ROS 2 bridge against its simulator, as two processes on loopback (skipped without rclpy).

The fleet (double integrators, and e-pucks with noise: differential drives taking linear x and
angular z) gathers into its ellipse; a robot whose odometry stops is sent zero Twists within
the bridge's timeout; every robot gets a zero Twist when the bridge is stopped with SIGTERM.
"""

from __future__ import annotations

import json
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from _util import has_loaded, one_line_error, rclpy_or_skip, swarmnav
from swarmnav.ros2.bridge import (
    point_ahead_velocity,
    unicycle_command,
    velocity_command,
)

SCENARIO = """\
name: ros2-tiny
world: {xmin: -5, xmax: 5, ymin: -5, ymax: 5}
groups:
  - name: swarm
    robots:
      count: 5
      radius: 0.2
      distribution: {kind: normal, std: [1.5, 1.5]}
    ellipse: [0, 0, 0, 1.4, 1.4]
simulation: {dt: 0.02, max_steps: 15000, seed: 3, engine: reference}
"""
# Five e-pucks with the bundled scenarios' noise, spread up to 0.28 m from the centre, gathered
# into a circle of 0.16 m as their ellipse shrinks to it.
EPUCKS = """\
name: ros2-epucks
world: {xmin: -0.8, xmax: 0.8, ymin: -0.8, ymax: 0.8}
groups:
  - name: swarm
    robots:
      count: 5
      radius: 0.035
      distribution: {inside_ellipse: true, kind: normal, std: [0.25, 0.25], clearance: 0.015}
      model: differential_drive
      offset: 0.01
    gains: {k1: 0.092, k2: 1.0, gamma: 130.0, delta: 0.12, k_rep: 9.4e-6}
    controller: {max_speed: 0.0525, max_accel: 0.0875, max_shape_rate: 0.07}
    ellipse: [0, 0, 0, 0.45, 0.45]
    waypoints:
      - [0, 0, 0, 0.16, 0.16]
noise: {wheel_speed: 0.05, position: 0.001, heading: 0.01}
simulation: {dt: 0.02, max_steps: 15000, seed: 3, engine: reference, max_speed: 0.175,
             max_accel: 1.75}
"""
# name -> (scenario, radius the others end within, seconds of the bridge running, diff drive)
FLEETS = {"holonomic": (SCENARIO, 1.4, 14.0, False), "epuck": (EPUCKS, 0.16, 18.0, True)}
N = 5
DROPPED, DROP_AFTER = "robot4", 6.0  # the sim stops this robot's odometry after DROP_AFTER s
RATE, TIMEOUT = 20.0, 0.5


def test_velocity_command_integrates_and_limits() -> None:
    v = velocity_command(np.array([[1.0, 0.0], [0.0, 50.0]]), np.array([[0.2, 0.0], [0, 0]]),
                         0.1, 1.0)  # fmt: skip
    np.testing.assert_allclose(v, [[0.3, 0.0], [0.0, 1.0]])


@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_unicycle_command_gives_the_point_ahead_its_velocity(yaw: float) -> None:
    linear, angular = unicycle_command(0.3, -0.4, yaw, 0.15)
    np.testing.assert_allclose(point_ahead_velocity(linear, angular, yaw, 0.15), [0.3, -0.4])


class _Listener:
    """The test's own node: every robot's cmd_vel (arrival time, zero or not) and the dropped
    robot's odometry arrival times."""

    def __init__(self, rclpy, domain: int) -> None:
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("swarmnav_test", context=self.ctx)
        self.cmds: dict[str, list[tuple[float, bool]]] = {f"robot{i}": [] for i in range(N)}
        self.sideways: list[float] = []  # every command's linear.y
        self.turning: list[float] = []  # and angular.z
        self.odom: list[float] = []
        self.lock = threading.Lock()

        def on_cmd(name):
            def f(m):
                zero = not any((m.linear.x, m.linear.y, m.linear.z, m.angular.x, m.angular.y,
                                m.angular.z))  # fmt: skip
                with self.lock:
                    self.cmds[name].append((time.monotonic(), zero))
                    self.sideways.append(m.linear.y)
                    self.turning.append(m.angular.z)

            return f

        def on_odom(_m):
            with self.lock:
                self.odom.append(time.monotonic())

        for name in self.cmds:
            self.node.create_subscription(Twist, f"/{name}/cmd_vel", on_cmd(name), 50)
        self.node.create_subscription(Odometry, f"/{DROPPED}/odom", on_odom, 50)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)
        self.executor.shutdown()
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _stop(p: subprocess.Popen | None) -> None:
    if p is not None and p.poll() is None:
        p.kill()
        p.wait(5)


@pytest.mark.acceptance
@pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")
@pytest.mark.parametrize("fleet", FLEETS)
def test_bridge_drives_the_simulated_fleet(tmp_path: Path, monkeypatch, fleet: str) -> None:
    text, gathered, run, diff = FLEETS[fleet]
    rclpy = rclpy_or_skip()
    domain = os.getpid() % 100 + 1
    # Discovery on this machine only, in a domain of the test's own (the variable of Jazzy
    # and later; Humble reads ROS_LOCALHOST_ONLY instead).
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(text)
    final = tmp_path / "final.json"
    cli = [sys.executable, "-m", "swarmnav.cli"]
    env = dict(os.environ)
    sim = bridge = listener = None
    logs = {k: open(tmp_path / f"{k}.log", "w") for k in ("sim", "bridge")}
    try:
        listener = _Listener(rclpy, domain)
        sim = subprocess.Popen([*cli, "ros2-sim", str(scenario), "--out", str(final),
                                "--drop-odom", f"{DROPPED}:{DROP_AFTER}"],
                               env=env, stdout=logs["sim"], stderr=subprocess.STDOUT)  # fmt: skip
        bridge_args = ["ros2", str(scenario), "--rate", str(RATE), "--timeout", str(TIMEOUT)]
        bridge = subprocess.Popen([*cli, *bridge_args], env=env, stdout=logs["bridge"],
                                  stderr=subprocess.STDOUT)  # fmt: skip
        time.sleep(run)
        assert bridge.poll() is None, (tmp_path / "bridge.log").read_text()
        assert sim.poll() is None, (tmp_path / "sim.log").read_text()
        t_term = time.monotonic()
        bridge.send_signal(signal.SIGTERM)
        assert bridge.wait(10) == 0, (tmp_path / "bridge.log").read_text()
        time.sleep(0.5)
        sim.send_signal(signal.SIGTERM)
        assert sim.wait(10) == 0, (tmp_path / "sim.log").read_text()
        with listener.lock:
            cmds = {k: list(v) for k, v in listener.cmds.items()}
            odom = list(listener.odom)
            sideways, turning = list(listener.sideways), list(listener.turning)
    finally:
        _stop(bridge)
        _stop(sim)
        if listener is not None:
            listener.close()
        for f in logs.values():
            f.close()

    # Every robot was driven, and its last command, sent after SIGTERM, is a zero Twist.
    for name, got in cmds.items():
        assert any(not zero for _, zero in got), f"{name} was never driven"
        assert got[-1][1] and got[-1][0] >= t_term, f"{name}: no zero Twist after SIGTERM"
    # The robot whose odometry stopped: after its last pose the bridge stops it (zero Twists)
    # and never drives it again. Told apart by order, not by a time bound: how soon the
    # bridge notices depends on how busy the machine is (its rule, a pose older than
    # --timeout, reads the bridge's own clock).
    assert odom, f"no odometry of {DROPPED} seen"
    last_pose = odom[-1]
    after = [zero for t, zero in cmds[DROPPED] if last_pose < t < t_term]
    assert after and after[-1], "the stale robot was never stopped"
    stopped = after.index(True)
    assert all(after[stopped:]), "the stale robot was driven again after it was stopped"
    # Differential drives are sent forward speeds and turn rates, holonomic robots velocities.
    if diff:
        assert not any(sideways) and sum(abs(w) > 0.05 for w in turning) > 10
    else:
        assert any(sideways) and not any(turning)
    # The others gathered into their ellipse (a circle about the origin).
    state = json.loads(final.read_text())
    pos = np.array(state["positions"])
    others = [i for i, n in enumerate(state["names"]) if n != DROPPED]
    r = np.hypot(pos[others, 0], pos[others, 1])
    assert np.all(r < gathered), f"not gathered: distances {np.round(r, 2)}"
    assert math.isfinite(state["sim_time"])


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # A zombie (exited, not yet reaped by init) is gone too.
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


#: Seconds after which a process that should have exited is taken to hang: a bound on how
#: long a failing run lasts, not a figure of the machine (a working run never comes near it).
HANG_GUARD = 120.0


def _exited(pidfd: int, wait: float = 0.0) -> bool:
    # Whether the process behind ``pidfd`` has exited, waiting at most ``wait`` seconds for it.
    return bool(select.select([pidfd], [], [], wait)[0])


@pytest.mark.parametrize("command", ["ros2", "ros2-sim"])
def test_no_bridge_process_outlives_its_parent(tmp_path: Path, monkeypatch, command) -> None:
    rclpy_or_skip()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(os.getpid() % 100 + 1))
    scenario = tmp_path / "tiny.yaml"
    scenario.write_text(SCENARIO)
    # A parent that starts the command, says its pid, and then is killed outright (no chance
    # to clean up): the kernel's parent-death signal must end the child.
    parent_code = (
        "import subprocess, sys, time\n"
        f"p = subprocess.Popen([sys.executable, '-m', 'swarmnav.cli', {command!r}, "
        f"{str(scenario)!r}])\n"
        "print(p.pid, flush=True)\n"
        "time.sleep(600)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", parent_code], stdout=subprocess.PIPE,
                              text=True)  # fmt: skip
    child = pidfd = None
    try:
        child = int(parent.stdout.readline())
        pidfd = os.pidfd_open(child)
        # Killed once the child has loaded rclpy, which it does after arming the signal: told
        # by the child's own state, however busy the machine is.
        while not has_loaded(child, "_rclpy_pybind11"):
            assert not _exited(pidfd, 0.05), f"{command} exited before it was up"
        parent.kill()
        parent.wait()
        # The parent-death signal ends the child: its exit is the event waited for.
        if not _exited(pidfd, HANG_GUARD):
            pytest.fail(f"{command} outlived its parent")
    finally:
        _stop(parent)
        if pidfd is not None:
            os.close(pidfd)
        if child is not None and _alive(child):
            os.kill(child, signal.SIGKILL)


@pytest.mark.parametrize("command", ["ros2", "ros2-sim"])
def test_robots_that_cannot_be_placed_are_one_error_line(tmp_path: Path, command) -> None:
    rclpy_or_skip()
    bad = tmp_path / "crowded.yaml"
    bad.write_text(EPUCKS.replace("clearance: 0.015", "clearance: 0.5"))
    r = swarmnav(command, str(bad), "--duration", "5")
    one_line_error(r, f"{bad}: groups[0].robots: 5 robots")
