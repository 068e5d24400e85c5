"""``swarmnav ros2`` and ``swarmnav ros2-sim``: the bridge to ROS 2 robots and its simulator."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any, NoReturn

import typer

from swarmnav.cli.app import app, check_out_file, fail
from swarmnav.scenario import ScenarioError, load_scenario

RobotsOpt = Annotated[
    str | None,
    typer.Option(
        "--robots", help="Comma-separated robot names, one per scenario robot (in order)."
    ),
]
PatternOpt = Annotated[
    str,
    typer.Option("--name-pattern", help="Robot names when --robots is not given: {i} is 0..N-1."),
]
OdomOpt = Annotated[str, typer.Option("--odom-topic", help="Odometry topic: {robot} is the name.")]
CmdOpt = Annotated[str, typer.Option("--cmd-topic", help="Command topic: {robot} is the name.")]
FrameOpt = Annotated[str, typer.Option("--frame-id", help="Frame of the poses and the markers.")]
DurationOpt = Annotated[
    float | None,
    typer.Option(
        "--duration", min=0.0, help="Stop after this many seconds (default: at SIGINT/SIGTERM)."
    ),
]


def _no_extra(message: str) -> NoReturn:
    print(" ".join(message.split()), file=sys.stderr)
    raise typer.Exit(2)


def _prepare(spec: str, robots: str | None, pattern: str) -> tuple[Any, list[str]]:
    """rclpy importable (re-executing once with the wheels' library path if needed), this
    process tied to its parent, the scenario loaded and the robots named."""
    import importlib.util
    import warnings

    from swarmnav.ros2.bridge import die_with_parent, robot_names
    from swarmnav.ros2.env import (
        MISSING_EXTRA,
        RosUnavailable,
        load_rclpy,
        reexec_with_ros_libraries,
    )

    # Tied to the parent first: loading the ROS 2 libraries takes seconds on a busy machine, and
    # a parent killed meanwhile would leave this process running (the tie survives the exec).
    die_with_parent()
    if importlib.util.find_spec("rclpy") is None:
        _no_extra(MISSING_EXTRA)
    # The wheels' code generators import the deprecated sre_parse and sre_constants.
    warnings.filterwarnings("ignore", message="module 'sre_", category=DeprecationWarning)
    reexec_with_ros_libraries()
    try:
        load_rclpy()
    except RosUnavailable as exc:
        _no_extra(str(exc))
    from swarmnav.sim.placement import PlacementError, initial_state

    try:
        scenario, _ = load_scenario(spec)
        initial_state(scenario)  # robots that cannot be placed: said now, not in the node
    except ScenarioError as exc:
        fail(str(exc))
    except PlacementError as exc:
        fail(f"{spec}: {exc}")
    n = sum(g.robots.count for g in scenario.groups)
    try:
        names = robot_names(n, robots, pattern)
    except ValueError as exc:
        fail(f"--robots: {exc}")
    return scenario, names


@app.command("ros2")
def ros2(
    scenario: Annotated[str, typer.Argument(help="A bundled scenario name or a YAML file.")],
    rate: Annotated[float, typer.Option(min=0.1, help="Commands per second (Hz).")] = 20.0,
    timeout: Annotated[
        float,
        typer.Option(
            min=0.01, help="Seconds: a robot whose last pose is older is sent a zero Twist."
        ),
    ] = 0.5,
    max_speed: Annotated[
        float | None,
        typer.Option("--max-speed", help="Speed limit of the commands (default: the scenario's)."),
    ] = None,
    drive: Annotated[
        str,
        typer.Option(
            help="auto (each robot as its group's model), holonomic (Twist linear x, y) or "
            "diff (linear x, angular z about a point ahead of the axle)."
        ),
    ] = "auto",
    lookahead: Annotated[
        float | None,
        typer.Option(
            min=0.001,
            help="Differential drives: the controlled point's distance ahead of the axle (m; "
            "default: the group's robots.offset).",
        ),
    ] = None,
    actuation_lag: Annotated[
        float | None,
        typer.Option(
            "--actuation-lag",
            min=0.0,
            max=10.0,
            help="Seconds before a command takes effect on the robots, for the safety layer "
            "(default: the scenario's safety.latency, or 0.1 where that is 0).",
        ),
    ] = None,
    robots: RobotsOpt = None,
    name_pattern: PatternOpt = "robot{i}",
    odom_topic: OdomOpt = "/{robot}/odom",
    cmd_topic: CmdOpt = "/{robot}/cmd_vel",
    frame_id: FrameOpt = "odom",
    duration: DurationOpt = None,
    record: Annotated[
        str | None,
        typer.Option(
            help="Record the run in this MCAP file (robots, ellipses, paths, map; the mcap "
            "extra), put in place when the bridge stops."
        ),
    ] = None,
) -> None:
    """Drive a ROS 2 fleet with the scenario's controller (odom in, cmd_vel out, ellipses as
    markers on /swarmnav/ellipses); every robot gets a zero Twist on SIGINT/SIGTERM."""
    if drive not in ("auto", "holonomic", "diff"):
        fail(f"--drive: {drive!r}: auto, holonomic or diff")
    if record is not None:
        check_out_file(record, "--record")
        try:
            import mcap.writer  # noqa: F401
        except ImportError:
            fail("--record: needs the mcap package (pip install 'swarmnav[mcap]')")
    sc, names = _prepare(scenario, robots, name_pattern)
    grid = None
    if record is not None and sc.map is not None and sc.map.grid is not None:
        from swarmnav.planning.group_paths import scenario_map

        try:
            grid = scenario_map(sc, scenario)
        except ScenarioError as exc:
            fail(str(exc))
    from swarmnav.ros2.bridge import BridgeOptions, run_bridge

    opts = BridgeOptions(rate=rate, timeout=timeout, max_speed=max_speed, drive=drive,
                         lookahead=lookahead, frame_id=frame_id, odom_pattern=odom_topic,
                         cmd_pattern=cmd_topic, actuation_lag=actuation_lag, record=record,
                         record_grid=grid)  # fmt: skip
    run_bridge(sc, names, opts, duration)


@app.command("ros2-sim")
def ros2_sim(
    scenario: Annotated[str, typer.Argument(help="A bundled scenario name or a YAML file.")],
    rate: Annotated[float, typer.Option(min=0.1, help="Odometry messages per second (Hz).")] = 20.0,
    cmd_timeout: Annotated[
        float,
        typer.Option("--cmd-timeout", min=0.01, help="Seconds without a command: the robot stops."),
    ] = 0.5,
    drop_odom: Annotated[
        list[str] | None,
        typer.Option(
            "--drop-odom",
            help="ROBOT:SECONDS: stop publishing ROBOT's odometry after SECONDS "
            "(to test the bridge's timeout); repeatable.",
        ),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Write the final poses (JSON) here on exit.")
    ] = None,
    robots: RobotsOpt = None,
    name_pattern: PatternOpt = "robot{i}",
    odom_topic: OdomOpt = "/{robot}/odom",
    cmd_topic: CmdOpt = "/{robot}/cmd_vel",
    frame_id: FrameOpt = "odom",
    duration: DurationOpt = None,
) -> None:
    """Simulate the scenario's fleet behind ROS 2 topics (cmd_vel in, odom out)."""
    drops: dict[str, float] = {}
    for item in drop_odom or []:
        name, _, t = item.rpartition(":")
        try:
            drops[name] = float(t)
        except ValueError:
            fail(f"--drop-odom: {item!r}: expected ROBOT:SECONDS")
        if not name:
            fail(f"--drop-odom: {item!r}: expected ROBOT:SECONDS")
    if out is not None:
        check_out_file(out, "--out")
    sc, names = _prepare(scenario, robots, name_pattern)
    from swarmnav.ros2.sim import SimOptions, run_sim

    opts = SimOptions(
        rate=rate,
        cmd_timeout=cmd_timeout,
        frame_id=frame_id,
        odom_pattern=odom_topic,
        cmd_pattern=cmd_topic,
        drop_odom=drops,
        out=out,
    )
    try:
        run_sim(sc, names, opts, duration)
    except ValueError as exc:
        fail(str(exc))
