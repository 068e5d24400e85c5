"""The ROS 2 bridge against a fleet that is not its own model (skipped without rclpy).

The fleet is written here, not taken from ``swarmnav.sim``: differential-drive robots
(unicycles) whose wheels follow their commanded speeds with a first-order lag of 0.1 s, each
wheel limited to 0.13 m/s, integrated from wall-clock time, publishing ``nav_msgs/Odometry`` at
25 Hz and stopping on a command older than half a second. There is no contact handling at all:
bodies may pass through each other, and the fleet records the true distance between every pair
of body centres at the physics rate. Its node is spun by an executor of its own in a thread, so
every command is handled as it arrives.

``swarmnav ros2`` drives it through the bundled e-puck scenarios (acceptance runs, under a
minute each) and, in the fast suite, through epuck-aggregation's first waypoint only (the
ellipse shrinking round the fleet, some 20 s). The bridge is stopped a few seconds after its
ellipses (the outlines it publishes on ``/swarmnav/ellipses``) have reached their goals; the
robots must never have come closer than two radii, and must end inside their group's ellipse.
Each run leaves ``bridge.log`` and ``timeline.csv`` (the run every 0.2 s) in its tmp_path.

To run the same checks against another bridge, change ``BRIDGE_COMMAND`` / ``BRIDGE_ARGS`` or
add arguments with the environment variable ``SWARMNAV_FLEET_BRIDGE_ARGS``.
"""

from __future__ import annotations

import math
import os
import shlex
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import shapely
import yaml

from _util import rclpy_or_skip
from swarmnav.scenario import bundled_path, load_scenario
from swarmnav.sim.placement import initial_state

#: The bridge under test, and its arguments after the scenario's name.
BRIDGE_COMMAND = (sys.executable, "-m", "swarmnav.cli", "ros2")
BRIDGE_ARGS = (
    "--rate",
    "20",
    "--timeout",
    "0.5",
    *shlex.split(os.environ.get("SWARMNAV_FLEET_BRIDGE_ARGS", "")),
)

# The fleet's robots.
WHEEL_DISTANCE = 0.053  # m, between the wheels
MAX_WHEEL_SPEED = 0.13  # m/s, each wheel
WHEEL_LAG = 0.1  # s, the time constant of each wheel's speed
ODOM_RATE = 25.0  # Hz
PHYSICS_RATE = 100.0  # Hz, the timer; each tick integrates in substeps of at most MAX_SUBSTEP
MAX_SUBSTEP = 0.005  # s
CMD_TIMEOUT = 0.5  # s: an older command stops the robot
AT_REST = 1e-6  # m/s: a wheel this slow covers at most WHEEL_LAG * AT_REST (0.1 um) more
SEED = 7  # the headings

#: How close the last outline must be to the group's goal (Hausdorff distance, m).
GOAL_TOL = 0.02
#: Seconds the bridge may take to start (imports, compiled kernels) before its ``--duration``.
STARTUP = 60.0


@dataclass(frozen=True)
class Case:
    scenario: str
    limit: float  # the bridge's --duration: at most this many seconds
    settle: float  # stopped this many seconds after its ellipses reached their goals


CASES = {
    "aggregation": Case("epuck-aggregation", 120.0, 8.0),
    "2groups": Case("epuck-2groups", 180.0, 8.0),
}
#: The fast check: epuck-aggregation's first waypoint only (``_first_waypoint``).
GATHER = Case("epuck-gather", 60.0, 8.0)


# -- the fleet's physics, without ROS -----------------------------------------------------------
class Unicycles:
    """Differential drives: wheel speeds lagging their commands, integrated in substeps; the
    smallest distance between every pair of centres, and when, over every substep."""

    def __init__(self, xy: np.ndarray, yaw: np.ndarray, t0: float) -> None:
        n = len(xy)
        self.xy = np.array(xy, dtype=float)
        self.yaw = np.array(yaw, dtype=float)
        self.wheels = np.zeros((n, 2))  # left, right (m/s)
        self.cmd = np.zeros((n, 2))  # commanded forward speed and turn rate
        self.cmd_stamp = np.full(n, -math.inf)
        self.t = t0
        self.pairs = np.triu_indices(n, 1)
        self.min_dist = self._distances()
        self.min_time = np.full(len(self.min_dist), t0)

    def _distances(self) -> np.ndarray:
        i, j = self.pairs
        return np.hypot(*(self.xy[i] - self.xy[j]).T)

    def command(self, k: int, v: float, omega: float, now: float) -> None:
        self.cmd[k] = v, omega
        self.cmd_stamp[k] = now

    @property
    def speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward speed and turn rate of each robot."""
        left, right = self.wheels.T
        return (left + right) / 2.0, (right - left) / WHEEL_DISTANCE

    def advance(self, now: float) -> None:
        """Integrate from the last call to ``now`` (wall-clock seconds)."""
        span = now - self.t
        if span <= 0:
            return
        steps = max(1, math.ceil(span / MAX_SUBSTEP))
        h = span / steps
        keep = 1.0 - math.exp(-h / WHEEL_LAG)
        half = WHEEL_DISTANCE / 2.0
        for _ in range(steps):
            self.t += h
            live = (self.t - self.cmd_stamp <= CMD_TIMEOUT)[:, None]
            v, omega = self.cmd.T
            wanted = np.column_stack([v - omega * half, v + omega * half])
            wanted = np.where(live, np.clip(wanted, -MAX_WHEEL_SPEED, MAX_WHEEL_SPEED), 0.0)
            self.wheels += (wanted - self.wheels) * keep
            fwd, turn = self.speeds
            mid = self.yaw + 0.5 * h * turn
            self.xy += h * fwd[:, None] * np.column_stack([np.cos(mid), np.sin(mid)])
            self.yaw = np.arctan2(np.sin(self.yaw + h * turn), np.cos(self.yaw + h * turn))
            d = self._distances()
            closer = d < self.min_dist
            self.min_dist[closer] = d[closer]
            self.min_time[closer] = self.t


def test_unicycles_lag_limit_and_stop_on_stale_commands() -> None:
    robots = Unicycles(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([0.0, math.pi / 2]), 0.0)
    robots.command(0, 0.1, 0.0, 0.0)
    robots.command(1, 1.0, 0.0, 0.0)  # beyond the wheels' limit
    robots.advance(WHEEL_LAG)
    fwd, _ = robots.speeds
    np.testing.assert_allclose(fwd, np.array([0.1, 0.13]) * (1 - math.exp(-1)), rtol=1e-9)
    robots.advance(0.45)
    fwd, _ = robots.speeds
    np.testing.assert_allclose(fwd, [0.1, 0.13], rtol=0.02)
    assert robots.xy[1, 0] == pytest.approx(1.0) and robots.xy[1, 1] > 0.04  # heading +y
    robots.advance(CMD_TIMEOUT + 1.0)  # the commands are stale: both robots stop
    fwd, _ = robots.speeds
    np.testing.assert_allclose(fwd, 0.0, atol=1e-4)
    # Turning on the spot: wheels at -+ omega * L / 2, the turn rate their difference over L.
    robots.command(0, 0.0, 2.0, 2.0)
    robots.advance(2.45)
    _, turn = robots.speeds
    assert turn[0] == pytest.approx(2.0, rel=0.02) and turn[1] == pytest.approx(0.0, abs=1e-4)


def test_unicycles_record_the_closest_approach_between_ticks() -> None:
    # Head on at 0.13 m/s each, passing through each other in one long tick: the substeps see
    # the centres within a substep's travel of each other.
    robots = Unicycles(np.array([[-0.05, 0.0], [0.05, 0.0]]), np.array([0.0, math.pi]), 0.0)
    robots.wheels[:] = MAX_WHEEL_SPEED
    for k in (0, 1):
        robots.command(k, MAX_WHEEL_SPEED, 0.0, 0.0)
    robots.advance(0.45)
    assert robots.xy[0, 0] > 0.0 > robots.xy[1, 0]
    assert robots.min_dist[0] < 2 * MAX_WHEEL_SPEED * MAX_SUBSTEP
    assert robots.min_time[0] == pytest.approx(0.05 / MAX_WHEEL_SPEED, abs=MAX_SUBSTEP)


# -- the fleet's ROS node -----------------------------------------------------------------------
class Fleet:
    """The robots ``names`` behind ``/<name>/cmd_vel`` and ``/<name>/odom``, and a listener of
    the bridge's ellipses, in one node spun by its own executor in a thread."""

    def __init__(self, rclpy, domain: int, names: list[str], xy, yaw) -> None:
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from visualization_msgs.msg import MarkerArray

        self._Odometry = Odometry
        self.names = names
        self.lock = threading.Lock()
        self.robots = Unicycles(xy, yaw, time.monotonic())
        self.t0 = self.robots.t
        self.cmd_count = np.zeros(len(names), dtype=int)
        self.first_drive = math.inf  # the first non-zero command
        self.cmd_times: list[float] = []  # the first robot's commands' arrivals
        self.driven = np.zeros(len(names), dtype=bool)  # a non-zero command received
        self.sideways = 0  # commands with a linear.y (a differential drive cannot follow)
        self.ticks: list[float] = []  # the physics timer's calls
        self.odom_sent = 0
        self.outlines: dict[int, np.ndarray] = {}  # marker id -> the last outline
        self.marker_count = 0

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx, domain_id=domain)
        self.node = rclpy.create_node("fleet_under_test", context=self.ctx)
        self.odom = [self.node.create_publisher(Odometry, f"/{n}/odom", 10) for n in names]
        for k, n in enumerate(names):
            self.node.create_subscription(Twist, f"/{n}/cmd_vel", self._on_cmd(k), 10)
        self.node.create_subscription(MarkerArray, "/swarmnav/ellipses", self._on_markers, 10)
        self.node.create_timer(1.0 / PHYSICS_RATE, self._physics)
        self.node.create_timer(1.0 / ODOM_RATE, self._publish_odom)
        self.executor = SingleThreadedExecutor(context=self.ctx)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_cmd(self, k: int):
        def receive(msg) -> None:
            now = time.monotonic()
            with self.lock:
                self.robots.advance(now)  # the old command up to now, the new one from now
                self.robots.command(k, msg.linear.x, msg.angular.z, now)
                self.cmd_count[k] += 1
                if msg.linear.x or msg.angular.z:
                    self.driven[k] = True
                    self.first_drive = min(self.first_drive, now)
                if k == 0:
                    self.cmd_times.append(now)
                self.sideways += bool(msg.linear.y)

        return receive

    def _on_markers(self, msg) -> None:
        with self.lock:
            self.marker_count += 1
            for m in msg.markers:
                self.outlines[m.id] = np.array([(p.x, p.y) for p in m.points])

    def _physics(self) -> None:
        now = time.monotonic()
        with self.lock:
            self.robots.advance(now)
            self.ticks.append(now)

    def _publish_odom(self) -> None:
        stamp = self.node.get_clock().now().to_msg()
        with self.lock:
            self.robots.advance(time.monotonic())
            xy, yaw = self.robots.xy.copy(), self.robots.yaw.copy()
            fwd, turn = self.robots.speeds
            self.odom_sent += 1
        for k, pub in enumerate(self.odom):
            m = self._Odometry()
            m.header.stamp = stamp
            m.header.frame_id = "odom"
            m.child_frame_id = f"{self.names[k]}/base_link"
            m.pose.pose.position.x, m.pose.pose.position.y = float(xy[k, 0]), float(xy[k, 1])
            m.pose.pose.orientation.z = math.sin(yaw[k] / 2.0)
            m.pose.pose.orientation.w = math.cos(yaw[k] / 2.0)
            # The twist in the child (body) frame, as nav_msgs/Odometry has it.
            m.twist.twist.linear.x, m.twist.twist.angular.z = float(fwd[k]), float(turn[k])
            pub.publish(m)

    def close(self) -> None:
        self.executor.shutdown(timeout_sec=5)
        self.thread.join(5)
        self.node.destroy_node()
        self.ctx.try_shutdown()


def _stop(p: subprocess.Popen | None) -> None:
    if p is not None and p.poll() is None:
        p.kill()
        p.wait(5)


def _ellipse(params, n: int = 96) -> shapely.Polygon:
    x, y, theta, s, t = (float(v) for v in params)
    a = np.linspace(0.0, 2.0 * math.pi, n, endpoint=False)
    c, si = math.cos(theta), math.sin(theta)
    ex, ey = s * np.cos(a), t * np.sin(a)
    return shapely.Polygon(np.column_stack([x + c * ex - si * ey, y + si * ex + c * ey]))


def _goal_errors(outlines: dict[int, np.ndarray], goals: list[shapely.Polygon]) -> list[float]:
    """Each group's last outline's distance (Hausdorff) from its goal; inf if none yet."""
    return [shapely.hausdorff_distance(shapely.Polygon(outlines[g]), goal)
            if len(outlines.get(g, ())) >= 4 else math.inf
            for g, goal in enumerate(goals)]  # fmt: skip


def _domain() -> int:
    return 101 + os.getpid() % 100  # clear of test_ros2's 1..100


def _run(case: Case, spec: str, tmp_path: Path, monkeypatch, extra: tuple = ()) -> dict:
    """The fleet of the scenario ``spec`` driven by the bridge until its ellipses have been at
    their goals for ``case.settle`` seconds (at most ``case.limit`` s); the figures."""
    rclpy = rclpy_or_skip()
    scenario, _ = load_scenario(spec)
    state, _ = initial_state(scenario)
    n = len(state.group)
    names = [f"robot{i}" for i in range(n)]
    goals = [_ellipse(g.path()[-1]) for g in scenario.groups]
    yaw = np.random.default_rng(SEED).uniform(-math.pi, math.pi, n)
    domain = _domain()
    # Discovery on this machine only, in a domain of the test's own.
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    log_path = tmp_path / "bridge.log"
    # From the first non-zero command: the closest approach so far, robots inside, ellipses'
    # distance from their goals, mean forward speed and turn rate, every robot's x and y.
    head = "".join(f",x{i},y{i}" for i in range(n))
    timeline = [f"t,closest,inside,goal_error,speed,turn{head}"]
    fleet = bridge = None
    t_start = time.monotonic()
    with open(log_path, "w") as log:
        try:
            fleet = Fleet(rclpy, domain, names, state.positions, yaw)
            cmd = [*BRIDGE_COMMAND, spec, *BRIDGE_ARGS, "--duration", str(case.limit), *extra]
            bridge = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT,
                                      env=dict(os.environ))  # fmt: skip
            deadline = t_start + STARTUP + case.limit + 5.0
            at_goal = math.inf
            stopped = False
            while bridge.poll() is None and time.monotonic() < deadline:
                time.sleep(0.2)
                now = time.monotonic()
                with fleet.lock:
                    outlines = dict(fleet.outlines)
                    xy, closest = fleet.robots.xy.copy(), float(fleet.robots.min_dist.min())
                    fwd, turn = fleet.robots.speeds
                    driving = fleet.first_drive
                # (The first drive command may come before an ellipse's first outline.)
                if not math.isfinite(driving) or len(outlines) < len(goals):
                    continue
                err = max(_goal_errors(outlines, goals))
                inside = sum(bool(shapely.contains_xy(shapely.Polygon(outlines[int(g)]), *p))
                             for g, p in zip(state.group, xy, strict=True))  # fmt: skip
                row = f"{now - driving:.2f},{closest:.4f},{inside},{err:.4f}"
                row += f",{np.mean(np.abs(fwd)):.4f},{np.mean(np.abs(turn)):.3f},"
                timeline.append(row + ",".join(f"{v:.3f}" for v in xy.ravel()))
                if err <= GOAL_TOL:
                    at_goal = min(at_goal, now)
                if now - at_goal >= case.settle:
                    bridge.send_signal(signal.SIGTERM)
                    stopped = True
                    break
            try:
                code = bridge.wait(10)
            except subprocess.TimeoutExpired:
                code = None
            # Until the wheels are at rest (the zero Twists received, or the last commands
            # gone stale): told by the fleet's own state, not by a wait guessed for the machine.
            while True:
                with fleet.lock:
                    fleet.robots.advance(time.monotonic())
                    if np.abs(fleet.robots.wheels).max() < AT_REST:
                        break
                time.sleep(0.05)
            with fleet.lock:
                robots = fleet.robots
                t0 = fleet.first_drive
                figures = {
                    "xy": robots.xy.copy(),
                    "min_dist": robots.min_dist.copy(),
                    "min_time": robots.min_time - t0,
                    "pairs": robots.pairs,
                    "outlines": dict(fleet.outlines),
                    "driven": fleet.driven.copy(),
                    "sideways": fleet.sideways,
                    "ticks": np.array(fleet.ticks),
                    "odom_rate": fleet.odom_sent / (time.monotonic() - fleet.t0),
                    "cmd_times": np.array(fleet.cmd_times),
                    "cmd_count": fleet.cmd_count.copy(),
                    "marker_count": fleet.marker_count,
                    "startup": t0 - t_start,
                    "at_goal": at_goal - t0,
                    "stopped": stopped,
                }
        finally:
            _stop(bridge)
            if fleet is not None:
                fleet.close()
            (tmp_path / "timeline.csv").write_text("\n".join(timeline) + "\n")
    figures.update(code=code, log=log_path.read_text(), wall=time.monotonic() - t_start)
    figures.update(scenario=scenario, group=state.group, radius=state.radius, names=names,
                   goals=goals)  # fmt: skip
    return figures


def _check(spec: str, f: dict) -> None:
    radius = float(np.max(f["radius"]))  # the e-puck's, 0.035 m
    names, group, scenario = f["names"], f["group"], f["scenario"]
    assert f["code"] == 0, f"bridge: exit status {f['code']}\n{f['log'][-3000:]}"
    assert math.isfinite(f["startup"]), f"the bridge never drove a robot\n{f['log'][-3000:]}"
    # The fleet kept up: its timers ran, every robot was driven and heard at the bridge's rate.
    gaps, cmd_gaps = np.diff(f["ticks"]), np.diff(f["cmd_times"])
    health = (
        f"fleet: physics {1 / np.median(gaps):.0f} Hz (longest gap {gaps.max() * 1e3:.0f} ms), "
        f"odometry {f['odom_rate']:.1f} Hz; bridge: driving from {f['startup']:.1f} s, "
        f"commands to {names[0]} at {1 / np.median(cmd_gaps):.1f} Hz (longest gap "
        f"{cmd_gaps.max():.2f} s), {f['cmd_count'].min()}-{f['cmd_count'].max()} commands "
        f"a robot, {f['marker_count']} ellipse messages"
    )
    # (The fleet's own rates are reported, not asserted: they measure the machine.)
    assert f["driven"].all(), f"robots never driven: {np.flatnonzero(~f['driven'])}; {health}"
    assert f["sideways"] == 0, f"{f['sideways']} commands with a linear.y; {health}"
    assert sorted(f["outlines"]) == list(range(len(scenario.groups))), health
    # The run: the closest pair, who ended inside, how far the ellipses are from their goals.
    k = int(np.argmin(f["min_dist"]))
    i, j = (int(f["pairs"][0][k]), int(f["pairs"][1][k]))
    closest = float(f["min_dist"][k])
    too_close = int(np.sum(f["min_dist"] < 2 * radius))
    polys = {g: shapely.Polygon(p) for g, p in f["outlines"].items()}
    inside = np.array([shapely.contains_xy(polys[int(g)], *xy)
                       for g, xy in zip(group, f["xy"], strict=True)])  # fmt: skip
    goal_err = _goal_errors(f["outlines"], f["goals"])
    summary = (
        f"{spec}: closest {closest:.4f} m ({names[i]}-{names[j]} at {f['min_time'][k]:.1f} s; "
        f"{too_close} pairs under {2 * radius:.3f} m); {int(inside.sum())}/{len(inside)} inside "
        f"their ellipse at the end (outside: {[names[r] for r in np.flatnonzero(~inside)]}); "
        f"ellipses at their goals from {f['at_goal']:.1f} s, last ones "
        f"{np.round(goal_err, 3).tolist()} m from them; wall {f['wall']:.0f} s; {health}"
    )
    print(summary)
    assert f["stopped"] and max(goal_err) <= GOAL_TOL, f"ellipses not at their goals: {summary}"
    assert closest >= 2 * radius, f"robots closer than two radii: {summary}"
    assert inside.all(), f"robots outside their ellipse at the end: {summary}"


def _first_waypoint(tmp_path: Path) -> str:
    """epuck-aggregation up to its first waypoint: the ellipse shrinks round the fleet."""
    data = yaml.safe_load(bundled_path("epuck-aggregation").read_text())
    data["name"] = "epuck-gather"
    data["groups"][0]["waypoints"] = data["groups"][0]["waypoints"][:1]
    path = tmp_path / "epuck-gather.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")
def test_bridge_gathers_a_fleet_of_its_own_into_a_circle(tmp_path: Path, monkeypatch) -> None:
    spec = _first_waypoint(tmp_path)
    bag = tmp_path / "fleet.mcap"
    f = _run(GATHER, spec, tmp_path, monkeypatch, ("--record", str(bag)))
    _check(spec, f)
    _check_recording(bag, f)


def _check_recording(bag: Path, f: dict) -> None:
    """The bridge's --record: every tick's poses as heard and ellipses as commanded, the last
    ones where the fleet and its ellipse markers ended."""
    pytest.importorskip("mcap_ros2.decoder")
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(bag, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs = [(c.topic, s.name, m.log_time, msg)
                for s, c, m, msg in reader.iter_decoded_messages()]  # fmt: skip
    kinds = {t: k for t, k, _, _ in msgs}
    assert kinds == {"/robots": "geometry_msgs/msg/PoseArray",
                     "/ellipses": "visualization_msgs/msg/MarkerArray",
                     "/plan": "visualization_msgs/msg/MarkerArray"}  # fmt: skip
    robots = [(t, m) for topic, _, t, m in msgs if topic == "/robots"]
    ellipses = [m for topic, _, _, m in msgs if topic == "/ellipses"]
    times = np.array([t for t, _ in robots])
    assert len(robots) == len(ellipses) > 20 and times[0] == 0 and np.all(np.diff(times) > 0)
    # One frame a tick, once driving: never more frames than the commands a robot got.
    assert len(robots) <= f["cmd_count"].max()
    last = np.array([(p.position.x, p.position.y) for p in robots[-1][1].poses])
    assert len(last) == len(f["names"])
    # The robots stopped after the last tick: where it heard them is where they are.
    assert np.abs(last - f["xy"]).max() < 0.05
    for g, outline in f["outlines"].items():
        m = ellipses[-1].markers[g]
        assert abs(m.pose.position.x - outline[:, 0].mean()) < 1e-2
        assert abs(m.pose.position.y - outline[:, 1].mean()) < 1e-2


@pytest.mark.acceptance
@pytest.mark.filterwarnings("ignore:module 'sre_:DeprecationWarning")
@pytest.mark.parametrize("case", CASES)
def test_bridge_drives_a_fleet_of_its_own_without_contact(
    tmp_path: Path, monkeypatch, case: str
) -> None:
    c = CASES[case]
    _check(c.scenario, _run(c, c.scenario, tmp_path, monkeypatch))
