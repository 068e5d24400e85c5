"""Build a simulation from a scenario, run it to completion, write its results.

Outputs of ``run_to_dir`` in the output folder: ``metrics.json``, ``trajectory.npz``,
``scenario.yaml`` (fully resolved: running it again gives the same run), ``snapshots.png`` and
``animation.gif`` (each written atomically).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from swarmnav.control.abstraction import AbstractionGains
from swarmnav.control.obstacles import (
    ObstacleField,
    obstacle_repulsion,
    resolve_obstacle_contacts,
)
from swarmnav.control.robot import goal_seeking
from swarmnav.experiments.scenario import Scenario
from swarmnav.geometry.ellipse import contains
from swarmnav.io import atomic_save, atomic_write_json, atomic_write_text
from swarmnav.sim.placement import place_robots
from swarmnav.sim.simulator import (
    GroupSpec,
    Recorder,
    RobotGains,
    SimConfig,
    Simulator,
    SwarmState,
    assign_groups,
)


@dataclass
class RunResult:
    """What a run produced: its metrics, its recording and the simulator at the end."""

    metrics: dict[str, Any]
    recording: dict[str, np.ndarray]
    sim: Simulator
    scenario: Scenario
    series: dict[str, list[float]] = field(default_factory=dict)
    obstacles: Any = None  # shapely geometry of the map's obstacles, for figures


def goal_regions(scenario: Scenario) -> np.ndarray:
    """Each group's goal region: its last waypoint, scaled by ``completion.goal_scale``."""
    goals = np.array([g.path()[-1] for g in scenario.groups], dtype=float)
    goals[:, 3:] *= scenario.completion.goal_scale
    return goals


def group_specs(scenario: Scenario) -> list[GroupSpec]:
    """Run-time groups. Without an abstraction (``uncoordinated``) the ellipses stay where they
    start and exert nothing (``k1 = 0``): only the robots' own attraction moves them."""
    specs = []
    uncoordinated = scenario.method == "uncoordinated"
    for g in scenario.groups:
        c = g.controller
        gains = g.gains.model_dump()
        if uncoordinated:
            gains["k1"] = 0.0
        specs.append(
            GroupSpec(
                name=g.name,
                ellipse=np.asarray(g.ellipse, dtype=float),
                waypoints=np.asarray([g.ellipse] if uncoordinated else g.path(), dtype=float),
                robot_gains=RobotGains(**gains),
                abstraction_gains=AbstractionGains(
                    **{f.name: getattr(c, f.name) for f in dataclasses.fields(AbstractionGains)}
                ),
                hold=c.hold,
                position_tol=c.position_tol,
                angle_tol=c.angle_tol,
                shape_tol=c.shape_tol,
                pass_factor=c.pass_factor,
            )
        )
    return specs


def initial_state(scenario: Scenario) -> tuple[SwarmState, int]:
    """Place every group's robots (seeded), then assign groups by containment (METHOD.md §3).

    Returns the state and the number of robots that started inside no ellipse.
    """
    rng = np.random.default_rng(scenario.simulation.seed)
    placed: list[np.ndarray] = []
    radii: list[np.ndarray] = []
    for g in scenario.groups:
        d = g.robots.distribution
        e = np.asarray(g.ellipse, dtype=float)
        pts = place_robots(
            rng,
            g.robots.count,
            g.robots.radius,
            d.kind,
            centre=d.centre if d.centre is not None else (e[0], e[1]),
            std=d.std,
            region=d.region,
            inside=e if d.inside_ellipse else None,
            clearance=d.clearance,
            existing=np.vstack(placed) if placed else None,
        )
        placed.append(pts)
        radii.append(np.full(len(pts), g.robots.radius))
    positions = np.vstack(placed)
    ellipses = np.array([g.ellipse for g in scenario.groups], dtype=float)
    group, outside = assign_groups(positions, ellipses)
    state = SwarmState(
        positions=positions,
        velocities=np.zeros_like(positions),
        group=group,
        radius=np.concatenate(radii),
        params=ellipses.copy(),
        rates=np.zeros_like(ellipses),
    )
    return state, outside


def build_simulator(
    scenario: Scenario, field: ObstacleField | None = None
) -> tuple[Simulator, int]:
    """The simulator for a scenario, its method's hooks installed (see README, "Methods").

    With an obstacle ``field``, every robot also feels the obstacles' repulsion (the safety net
    of planned paths); the runner resolves robot-obstacle contacts after each step.
    """
    state, outside = initial_state(scenario)
    s = scenario.simulation
    config = SimConfig(dt=s.dt, max_speed=s.max_speed, max_accel=s.max_accel, engine=s.engine)
    sim = Simulator(state, group_specs(scenario), config)
    terms = []
    if scenario.method == "coordinated":
        sim.congestion_gain = np.array([g.controller.k3 for g in scenario.groups])
    elif scenario.method == "uncoordinated":
        goals = goal_regions(scenario)
        speed = np.array([g.controller.max_speed for g in scenario.groups])
        k2 = np.array([g.gains.k2 for g in scenario.groups])
        terms.append(lambda sm: goal_seeking(sm.state.positions, sm.state.group, goals,
                                             speed, k2))  # fmt: skip
    if field is not None and not field.empty:
        p = scenario.planning
        n = state.n_robots
        delta, k_rep = np.full(n, p.obstacle_delta), np.full(n, p.obstacle_k_rep)
        terms.append(lambda sm: obstacle_repulsion(field, sm.state.positions, sm.state.radius,
                                                   delta, k_rep))  # fmt: skip
    if terms:
        sim.robot_hook = lambda sm: sum(term(sm) for term in terms)
    return sim, outside


def in_goal(positions: np.ndarray, robot_goals: np.ndarray) -> np.ndarray:
    """Which robots are inside their goal region (``robot_goals``: ``(N, 5)``, one per robot)."""
    e = robot_goals
    return contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])


def coherence(positions: np.ndarray, group: np.ndarray) -> float:
    """Fraction of robots whose nearest neighbour belongs to their own group."""
    if len(positions) < 2:
        return 1.0
    _, idx = cKDTree(positions).query(positions, k=2)
    return float((group[idx[:, 1]] == group).mean())


def is_complete(sim: Simulator, scenario: Scenario, at_goal: np.ndarray) -> bool:
    c = scenario.completion
    if c.kind == "goal_region":
        return bool(at_goal.all())
    if not sim.arrived.all():
        return False
    v = sim.state.velocities
    mean_speed = float(np.hypot(v[:, 0], v[:, 1]).mean()) if len(v) else 0.0
    return mean_speed < c.speed and sim.cohesion() >= c.cohesion


def run_scenario(
    scenario: Scenario,
    progress: Callable[[int, int], None] | None = None,
    source: str = "<scenario>",
) -> RunResult:
    """Run until completion (if ``stop_on_completion``) or ``max_steps``.

    Groups with ``plan: true`` are planned first (their paths become waypoints); if a path is
    not found the run is not simulated and reports ``completed: false``.
    """
    plans: dict[str, dict] = {}
    field = None
    if scenario.map is not None:
        from swarmnav.experiments.planned import obstacle_polygons, plan_scenario, scenario_map

        scenario, plans = plan_scenario(scenario, source)
        field = ObstacleField(obstacle_polygons(scenario_map(scenario, source)))
    if any(not p["found"] for p in plans.values()):
        scenario = scenario.with_overrides(max_steps=1)
    sim, outside = build_simulator(scenario, field)
    obstacle_contacts = 0
    cfg = scenario.simulation
    rec = Recorder(cfg.record_stride)
    rec.maybe_record(sim, force=True)
    keys = ("time", "cohesion", "coherence", "mean_speed", "at_goal", "congested")
    series: dict[str, list[float]] = {k: [] for k in keys}
    completion_step: int | None = None
    group = sim.state.group.copy()  # fixed for the whole run (METHOD.md §3)
    robot_goals = goal_regions(scenario)[group]
    n_groups = sim.state.n_groups
    group_done: list[int | None] = [None] * n_groups
    congestion = 0
    slow = scenario.completion.congestion_speed
    t0 = time.perf_counter()
    no_path = any(not p["found"] for p in plans.values())
    for _ in range(0 if no_path else cfg.max_steps):
        sim.step()
        if field is not None:
            st = sim.state
            obstacle_contacts += resolve_obstacle_contacts(field, st.positions, st.velocities,
                                                           st.radius)  # fmt: skip
        rec.maybe_record(sim)
        positions = sim.state.positions
        at_goal = in_goal(positions, robot_goals)
        v = sim.state.velocities
        speed = np.hypot(v[:, 0], v[:, 1])
        congested = (speed < slow) & ~at_goal
        congestion += int(congested.sum())
        # A group is done at the first step none of its robots is outside its goal region.
        missing = np.bincount(group, weights=~at_goal, minlength=n_groups)
        for gi in np.flatnonzero(missing == 0):
            if group_done[gi] is None:
                group_done[gi] = sim.step_count
        if sim.step_count % cfg.record_stride == 0:
            series["time"].append(sim.step_count * cfg.dt)
            series["cohesion"].append(sim.cohesion())
            series["coherence"].append(coherence(positions, group))
            series["mean_speed"].append(float(speed.mean()) if len(speed) else 0.0)
            series["at_goal"].append(float(at_goal.mean()) if len(at_goal) else 1.0)
            series["congested"].append(float(congested.mean()) if len(congested) else 0.0)
        if completion_step is None and is_complete(sim, scenario, at_goal):
            completion_step = sim.step_count
            if cfg.stop_on_completion:
                break
        if progress is not None and sim.step_count % 20 == 0:
            progress(sim.step_count, cfg.max_steps)
    wall = time.perf_counter() - t0
    rec.maybe_record(sim, force=True)
    radii = np.unique(sim.state.radius)
    min_d = min(sim.min_pair_distance, sim.final_min_pair_distance())
    gap = sim.min_intergroup_gap
    names = [g.name for g in scenario.groups]
    metrics: dict[str, Any] = {
        "scenario": scenario.name,
        "scenario_hash": scenario.content_hash(),
        "method": scenario.method,
        "n_robots": sim.state.n_robots,
        "n_groups": sim.state.n_groups,
        "steps": sim.step_count,
        "completed": completion_step is not None,
        "completion_step": completion_step,
        "min_pair_distance": None if math.isinf(min_d) else min_d,
        "robot_radius": float(radii[0]) if len(radii) == 1 else [float(r) for r in radii],
        "contacts": sim.contacts,
        "unresolved_overlaps": sim.unresolved_overlaps,
        # Inside the own group's ellipse; undefined without an abstraction.
        "cohesion": None if scenario.method == "uncoordinated" else sim.cohesion(),
        "coherence": coherence(sim.state.positions, sim.state.group),
        "min_coherence": min(series["coherence"], default=1.0),
        "min_cohesion": None
        if scenario.method == "uncoordinated"
        else min(series["cohesion"], default=sim.cohesion()),
        "group_completion_steps": dict(zip(names, group_done, strict=True)),
        "congestion": congestion,
        "min_intergroup_gap": None if math.isinf(gap) else gap,
        "robot_obstacle_contacts": obstacle_contacts,
        "plans": plans,
        "robots_outside_initial_ellipses": outside,
        "wall_time_s": wall,
        "robot_steps_per_s": sim.state.n_robots * sim.step_count / wall if wall > 0 else None,
        "seed": cfg.seed,
        "dt": cfg.dt,
        "engine": cfg.engine,
    }
    if progress is not None:
        progress(sim.step_count, sim.step_count)
    result = RunResult(metrics, rec.arrays(sim), sim, scenario, series)
    result.obstacles = None if field is None or field.empty else field.geometry
    return result


def write_results(result: RunResult, out: Path, render: bool = True) -> list[Path]:
    """Write a run's files into ``out``; returns the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    written = [out / "metrics.json", out / "trajectory.npz", out / "scenario.yaml"]
    atomic_write_json(written[0], result.metrics)
    rec = dict(result.recording)
    for k, v in result.series.items():
        rec[f"series_{k}"] = np.asarray(v)
    atomic_save(written[1], lambda p: np.savez_compressed(p, **rec))
    atomic_write_text(written[2], result.scenario.to_yaml())
    from swarmnav.viz.figures import save_animation, save_snapshots

    title = result.scenario.name
    obs = result.obstacles
    written.append(
        save_snapshots(result.recording, result.scenario, out / "snapshots.png", title, obs)
    )
    if render:
        written.append(
            save_animation(result.recording, result.scenario, out / "animation.gif", obstacles=obs)
        )
    return written
