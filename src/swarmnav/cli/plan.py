"""``swarmnav plan``: a group's path in the 5-D space of its ellipse."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
import yaml

from swarmnav.cli.app import app, check_out_dir, check_out_file, fail
from swarmnav.scenario import (
    MAX_EXTENT,
    MAX_VERTICES,
    ScenarioError,
    check_planner_name,
    load_scenario,
)


def _config(text: str | None, option: str) -> list[float] | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        fail(f"{option}: expected five numbers x,y,theta,s,t, got {text!r}")
    if len(values) != 5 or not np.all(np.isfinite(values)):
        fail(f"{option}: expected five finite numbers x,y,theta,s,t, got {text!r}")
    if values[3] <= 0 or values[4] <= 0:
        fail(f"{option}: semi-axes s and t must be > 0, got {text!r}")
    if max(abs(values[0]), abs(values[1]), values[3], values[4]) > MAX_EXTENT:
        fail(f"{option}: coordinates and semi-axes must be at most {MAX_EXTENT:g} m, got {text!r}")
    return values


def _is_ros_map(spec: str) -> Path | None:
    from swarmnav.planning.maps import bundled_map_path

    path = Path(spec)
    if not path.exists():
        try:
            bundled = bundled_map_path(spec)
        except Exception:
            return None
        return bundled if bundled.exists() else None
    if path.suffix.lower() not in (".yaml", ".yml"):
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return path if isinstance(data, dict) and "image" in data else None


#: The largest saved roadmap read back (a million vertices with their edges is about 400 MB).
MAX_ROADMAP_BYTES = 2**30


@app.command()
def plan(
    scenario_or_map: Annotated[
        str, typer.Argument(help="A scenario with a map, a ROS map YAML file, or a bundled name.")
    ],
    out_dir: Annotated[str, typer.Option("--out", help="Output folder.")] = "results/plan",
    start: Annotated[str | None, typer.Option(help="x,y,theta,s,t")] = None,
    goal: Annotated[str | None, typer.Option(help="x,y,theta,s,t")] = None,
    min_area: Annotated[float | None, typer.Option(help="Smallest ellipse area allowed.")] = None,
    shape_bounds: Annotated[str | None, typer.Option(help="MIN,MAX for both semi-axes.")] = None,
    planner: Annotated[str | None, typer.Option(help="prm or ompl:NAME.")] = None,
    vertices: Annotated[
        int | None, typer.Option(help="PRM roadmap vertices.", min=10, max=MAX_VERTICES)
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed.", min=0)] = 0,
    margin: Annotated[float | None, typer.Option(help="Clearance from obstacles.")] = None,
    roadmap: Annotated[
        Path | None,
        typer.Option(help="PRM roadmap file (.npz): reused if it exists, else built and saved."),
    ] = None,
) -> None:
    """Plan a group's path among obstacles; write path.json and plan.png."""
    from swarmnav.planning.group_paths import group_space, plan_margin, scenario_map
    from swarmnav.planning.maps import MapError, load_occupancy_grid
    from swarmnav.planning.planner import make_planner
    from swarmnav.planning.prm import PRMPlanner, Roadmap
    from swarmnav.planning.problem import PlanningProblem
    from swarmnav.planning.space import EllipseStateSpace
    from swarmnav.planning.validity import make_checker
    from swarmnav.viz.plan_plot import plot_plan

    out = check_out_dir(out_dir)
    if roadmap is not None and not roadmap.exists():
        check_out_file(roadmap, "--roadmap")
    if margin is not None and not margin >= 0:
        fail(f"--margin: must be >= 0, got {margin}")
    s_cfg, g_cfg = _config(start, "--start"), _config(goal, "--goal")
    bounds = None
    if shape_bounds is not None:
        try:
            lo, hi = (float(v) for v in shape_bounds.split(","))
        except ValueError:
            fail(f"--shape-bounds: expected MIN,MAX, got {shape_bounds!r}")
        if not 0 < lo <= hi:
            fail(f"--shape-bounds: need 0 < MIN <= MAX, got {shape_bounds!r}")
        bounds = (lo, hi)
    if planner is not None:
        try:
            check_planner_name(planner)
        except ValueError as exc:
            fail(f"--planner: {exc}")
    if min_area is not None and min_area < 0:
        fail("--min-area: must be >= 0")

    ros = _is_ros_map(scenario_or_map)
    settings: dict[str, Any] = {"planner": "prm", "vertices": 2000, "k": 10, "resolution": 0.05,
                                "time_limit": 10.0}  # fmt: skip
    if ros is not None:
        try:
            world = load_occupancy_grid(ros)
        except MapError as exc:
            fail(str(exc))
        if s_cfg is None or g_cfg is None:
            fail(f"{scenario_or_map}: --start, --goal: a map needs both")
        lo, hi = bounds or (0.1, max(s_cfg[3], s_cfg[4], g_cfg[3], g_cfg[4]) * 2)
        space_min_area = 0.0 if min_area is None else min_area
        use_margin = 0.0 if margin is None else margin
    else:
        try:
            scenario, _ = load_scenario(scenario_or_map)
            world = scenario_map(scenario, scenario_or_map)
        except ScenarioError as exc:
            fail(str(exc))
        if world is None:
            fail(f"{scenario_or_map}: map: the scenario has no map to plan in")
        group = next((g for g in scenario.groups if g.plan), scenario.groups[0])
        s_cfg = s_cfg or list(group.ellipse)
        g_cfg = g_cfg or list(group.target or group.path()[-1])
        settings.update(scenario.planning.model_dump())
        group = group.model_copy(update={"ellipse": s_cfg, "target": g_cfg})
        default_space = group_space(scenario, group, world)
        lo, hi = bounds or default_space.s_bounds
        space_min_area = default_space.min_area if min_area is None else min_area
        use_margin = plan_margin(scenario, group) if margin is None else margin
    if planner is not None:
        settings["planner"] = planner
    if vertices is not None:
        settings["vertices"] = vertices
    try:
        space = EllipseStateSpace(world.bounds, (lo, hi), (lo, hi), min_area=space_min_area)
        problem = PlanningProblem(s_cfg, g_cfg)
    except ValueError as exc:
        fail(f"{scenario_or_map}: planning: {exc}")
    checker = make_checker(space, world, use_margin)
    try:
        chosen = make_planner(
            settings["planner"], space, checker, vertices=settings["vertices"], k=settings["k"],
            resolution=settings["resolution"], time_limit=settings["time_limit"], seed=seed,
            world=world,
        )  # fmt: skip
    except (ValueError, ImportError) as exc:
        fail(f"--planner: {exc}")
    rm = None
    if isinstance(chosen, PRMPlanner) and roadmap is not None and roadmap.exists():
        if not roadmap.is_file() or roadmap.stat().st_size > MAX_ROADMAP_BYTES:
            fail(f"{roadmap}: roadmap: not a file of at most {MAX_ROADMAP_BYTES} bytes")
        try:
            chosen.roadmap = Roadmap.load(roadmap)
        except Exception as exc:
            fail(f"{roadmap}: roadmap: cannot be read: {exc}")
    result = chosen.plan(problem)
    if isinstance(chosen, PRMPlanner):
        rm = chosen.roadmap
        if roadmap is not None and not roadmap.exists():
            roadmap.parent.mkdir(parents=True, exist_ok=True)
            rm.save(roadmap)
    from swarmnav.io import atomic_write_json

    out.mkdir(parents=True, exist_ok=True)
    data = result.to_json_dict()
    data.update(start=s_cfg, goal=g_cfg, min_area=space_min_area, shape_bounds=[lo, hi],
                margin=use_margin, seed=seed)  # fmt: skip
    atomic_write_json(out / "path.json", data)
    plot_plan(world, rm, result, out / "plan.png")
    state = f"found, length {result.length:.2f}" if result.found else "not found"
    print(f"path {state} in {result.planning_time_s:.3f} s with {result.roadmap_vertices} "
          f"vertices; results in {out}/")  # fmt: skip
