"""``swarmnav plan``: a group's path in the 5-D space of its ellipse."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
import yaml

from swarmnav.cli.app import app, check_out_dir, check_out_file, fail, say
from swarmnav.scenario import (
    MAX_EXTENT,
    MAX_VERTICES,
    ScenarioError,
    bundled_names,
    check_planner_name,
    load_scenario,
)


def _config(text: str | None, option: str) -> list[float] | None:
    """``x,y`` (the shape comes from the group) or ``x,y,theta,s,t``."""
    if text is None:
        return None
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        fail(f"{option}: expected x,y or x,y,theta,s,t, got {text!r}")
    if len(values) not in (2, 5) or not np.all(np.isfinite(values)):
        fail(f"{option}: expected two (x,y) or five (x,y,theta,s,t) finite numbers, got {text!r}")
    if len(values) == 5 and (values[3] <= 0 or values[4] <= 0):
        fail(f"{option}: semi-axes s and t must be > 0, got {text!r}")
    if max(abs(v) for v in values[:2] + values[3:]) > MAX_EXTENT:
        fail(f"{option}: coordinates and semi-axes must be at most {MAX_EXTENT:g} m, got {text!r}")
    return values


def _is_ros_map(spec: str) -> Path | None:
    """The map file ``spec`` names: a ROS map YAML file, ``map:NAME`` (a bundled map), or a
    bundled map's bare name unless a bundled scenario has that name too (the scenario wins:
    it carries the map and more); None for a scenario."""
    from swarmnav.planning.maps import bundled_map_path

    path = Path(spec)
    if not path.exists():
        explicit = spec.startswith("map:")
        name = spec[4:] if explicit else spec
        if not explicit and name in bundled_names():
            return None
        try:
            bundled = bundled_map_path(name)
        except Exception:
            return None
        if explicit and not bundled.exists():
            fail(f"{spec}: no bundled map of that name")
        return bundled if bundled.exists() else None
    if path.suffix.lower() not in (".yaml", ".yml"):
        return None
    try:
        data = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, yaml.YAMLError):
        return None
    return path if isinstance(data, dict) and "image" in data else None


def _both_bundled(spec: str) -> bool:
    # A bare name that is a bundled scenario and a bundled map.
    from swarmnav.planning.maps import bundled_map_path

    if Path(spec).exists() or spec not in bundled_names():
        return False
    try:
        return bundled_map_path(spec).exists()
    except Exception:
        return False


#: The largest saved roadmap read back (a million vertices with their edges is about 400 MB).
MAX_ROADMAP_BYTES = 2**30


#: Without a group, the semi-axes may shrink to this share of the smallest one of the start
#: and goal (a floor that keeps the ellipse a shape, not a constraint anyone would rely on).
UNNAMED_SHRINK = 0.01


def _unnamed_group(settings: Any, start: list[float], goal: list[float]) -> Any:
    """The planning settings on a bare map when neither ``--robots`` nor ``--radius`` is given:
    margin 0, no least area, semi-axes from 1% of the smallest start or goal one to twice the
    largest (each overridden by its own option). A start or goal given as a centre alone has
    no size to take: that is the user's error."""
    for cfg, option in ((start, "--start"), (goal, "--goal")):
        if len(cfg) != 5:
            fail(f"{option}: x,y gives the ellipse no size without a group: give x,y,theta,s,t, "
                 "or the group's --robots and --radius")  # fmt: skip
    semi = (*start[3:], *goal[3:])
    bounds = (UNNAMED_SHRINK * min(semi), 2.0 * max(semi))
    return settings.model_copy(update={"margin": 0.0, "min_area": 0.0, "shape_bounds": bounds})


@app.command()
def plan(
    scenario_or_map: Annotated[
        str, typer.Argument(help="A scenario with a map, a ROS map YAML file, or a bundled name.")
    ],
    out_dir: Annotated[str, typer.Option("--out", help="Output folder.")] = "results/plan",
    start: Annotated[str | None, typer.Option(help="x,y or x,y,theta,s,t")] = None,
    goal: Annotated[str | None, typer.Option(help="x,y or x,y,theta,s,t")] = None,
    robots: Annotated[
        int | None,
        typer.Option(
            help="Robots in the group (default: the scenario's, or 1).", min=1, max=10_000_000
        ),
    ] = None,
    radius: Annotated[
        float | None, typer.Option(help="Robots' radius in m (default: the scenario's, or 0.2).")
    ] = None,
    min_area: Annotated[float | None, typer.Option(help="Smallest ellipse area allowed.")] = None,
    shape_bounds: Annotated[str | None, typer.Option(help="MIN,MAX for both semi-axes.")] = None,
    planner: Annotated[str | None, typer.Option(help="prm or ompl:NAME.")] = None,
    time_limit: Annotated[
        float | None, typer.Option(help="Seconds the planner may take (default 10).")
    ] = None,
    vertices: Annotated[
        int | None, typer.Option(help="Largest PRM roadmap.", min=10, max=MAX_VERTICES)
    ] = None,
    simplify: Annotated[
        bool | None, typer.Option("--simplify/--no-simplify", help="Shortcut and smooth the path.")
    ] = None,
    seed: Annotated[int, typer.Option(help="Random seed.", min=0)] = 0,
    margin: Annotated[float | None, typer.Option(help="Clearance from obstacles.")] = None,
    roadmap: Annotated[
        Path | None,
        typer.Option(help="PRM roadmap file (.npz): reused if it exists, else built and saved."),
    ] = None,
) -> None:
    """Plan a group's path among obstacles; write path.json and plan.png."""
    out = check_out_dir(out_dir)
    if roadmap is not None and not roadmap.exists():
        check_out_file(roadmap, "--roadmap")
    if margin is not None and not 0 <= margin <= MAX_EXTENT:
        fail(f"--margin: must be in [0, {MAX_EXTENT:g}], got {margin}")
    if radius is not None and not 1e-4 <= radius <= 1e3:
        fail(f"--radius: must be in [0.0001, 1000] m, got {radius}")
    if time_limit is not None and not 0 < time_limit <= 86400:
        fail(f"--time-limit: must be in (0, 86400] seconds, got {time_limit}")
    s_cfg, g_cfg = _config(start, "--start"), _config(goal, "--goal")
    bounds = None
    if shape_bounds is not None:
        try:
            lo, hi = (float(v) for v in shape_bounds.split(","))
        except ValueError:
            fail(f"--shape-bounds: expected MIN,MAX, got {shape_bounds!r}")
        if not 0 < lo <= hi <= MAX_EXTENT:
            fail(f"--shape-bounds: need 0 < MIN <= MAX <= {MAX_EXTENT:g}, got {shape_bounds!r}")
        bounds = (lo, hi)
    if planner is not None:
        try:
            check_planner_name(planner)
        except ValueError as exc:
            fail(f"--planner: {exc}")
    if min_area is not None and not 0 <= min_area <= MAX_EXTENT**2:
        fail(f"--min-area: must be in [0, {MAX_EXTENT**2:g}], got {min_area}")
    # (The planning stack is imported once the options hold: a bad one is said at once.)
    from swarmnav.planning.group_paths import (
        least_circle,
        margin_for,
        scenario_map,
        shape_limits,
    )
    from swarmnav.planning.maps import MapError, load_occupancy_grid
    from swarmnav.planning.planner import make_planner
    from swarmnav.planning.prm import PRMPlanner, Roadmap
    from swarmnav.planning.problem import PlanningProblem
    from swarmnav.planning.space import EllipseStateSpace
    from swarmnav.planning.validity import make_checker
    from swarmnav.scenario import Planning, Robots
    from swarmnav.viz.plan_plot import plot_plan

    ros = _is_ros_map(scenario_or_map)
    if ros is None and _both_bundled(scenario_or_map):
        say(f"{scenario_or_map}: the bundled scenario (map:{scenario_or_map} is the bundled map)")
    if ros is not None:
        try:
            world = load_occupancy_grid(ros)
        except MapError as exc:
            fail(str(exc))
        if s_cfg is None or g_cfg is None:
            fail(f"{scenario_or_map}: --start, --goal: a map needs both")
        settings = Planning()
        count = robots or 1
        r = Robots.model_fields["radius"].default if radius is None else radius
        delta = None  # no gains named: the robots' diameter alone bounds the ellipse
        if robots is None and radius is None:
            # No group named: nothing but the user's own options constrains the ellipse.
            settings = _unnamed_group(settings, s_cfg, g_cfg)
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
        settings = scenario.planning
        count = robots or group.robots.count
        r = group.robots.radius if radius is None else radius
        delta = group.gains.delta
    updates: dict[str, Any] = {"min_area": min_area, "shape_bounds": bounds, "margin": margin}
    settings = settings.model_copy(update={k: v for k, v in updates.items() if v is not None})
    if planner is not None:
        settings = settings.model_copy(update={"planner": planner})
    circle = least_circle(settings, count, r, delta)
    s_cfg = s_cfg if len(s_cfg) == 5 else [*s_cfg, 0.0, circle, circle]
    g_cfg = g_cfg if len(g_cfg) == 5 else [*g_cfg, 0.0, circle, circle]
    lo, hi, space_min_area = shape_limits(settings, count, r, (*s_cfg[3:], *g_cfg[3:]), delta)
    use_margin = margin_for(settings, r)
    try:
        space = EllipseStateSpace(world.bounds, (lo, hi), (lo, hi), min_area=space_min_area)
        problem = PlanningProblem(s_cfg, g_cfg)
    except ValueError as exc:
        fail(f"{scenario_or_map}: planning: {exc}")
    checker = make_checker(space, world, use_margin)
    limit = settings.time_limit if time_limit is None else time_limit
    try:
        chosen = make_planner(
            settings.planner, space, checker,
            vertices=settings.vertices if vertices is None else vertices, k=settings.k,
            resolution=settings.resolution, time_limit=limit, seed=seed, world=world,
            simplify=settings.simplify if simplify is None else simplify,
            prefer_clearance=settings.prefer_clearance,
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
    from swarmnav.planning.motion import warm_up

    warm_up(space, checker, problem.start)  # compiling is not the plan's time
    result = chosen.plan(problem)
    if isinstance(chosen, PRMPlanner):
        rm = chosen.roadmap
        if roadmap is not None and not roadmap.exists() and rm is not None:
            roadmap.parent.mkdir(parents=True, exist_ok=True)
            rm.save(roadmap)
    from swarmnav.io import atomic_write_json

    out.mkdir(parents=True, exist_ok=True)
    data = result.to_json_dict()
    data.update(start=s_cfg, goal=g_cfg, robots=count, radius=r, min_area=space_min_area,
                shape_bounds=[lo, hi], margin=use_margin, time_limit=limit, seed=seed)  # fmt: skip
    atomic_write_json(out / "path.json", data)
    plot_plan(world, rm, result, out / "plan.png")
    echo = (
        f"margin {use_margin:g} m, min area {space_min_area:.3g} m^2, semi-axes {lo:.3g}-{hi:.3g} m"
    )
    if result.found:
        before = result.extra.get("centre_length_before")
        after = result.extra.get("centre_length_after")
        lengths = f"centre length {before:.2f} -> {after:.2f} m" if before and after else ""
        print(f"path found in {result.planning_time_s:.3f} s (first solution "
              f"{result.first_solution_s:.3f} s), {lengths}, {result.roadmap_vertices} vertices; "
              f"{echo}; results in {out}/")  # fmt: skip
    else:
        print(f"path not found: {result.message}; {echo}; results in {out}/")


class MapKind(StrEnum):
    office = "office"
    warehouse = "warehouse"
    pillars = "pillars"


@app.command("make-map")
def make_map(
    kind: Annotated[MapKind, typer.Argument(help="office, warehouse or pillars.")],
    out_file: Annotated[
        str, typer.Option("--out", help="The map's YAML file (its PGM is written beside it).")
    ] = "maps/map.yaml",
    seed: Annotated[int, typer.Option(help="Random seed.", min=0)] = 0,
    resolution: Annotated[float, typer.Option(help="Metres per cell.", min=0.02, max=0.2)] = 0.05,
) -> None:
    """Write a generated occupancy map in the ROS map_server format (YAML + PGM)."""
    from swarmnav.planning.mapgen import FREE, UNKNOWN, generate_map

    path = check_out_file(out_file, "--out")
    if path.suffix.lower() not in (".yaml", ".yml"):
        fail(f"--out: {path}: a map's file ends in .yaml or .yml")
    check_out_file(path.with_suffix(".pgm"), "--out")
    gen = generate_map(kind.value, seed, resolution)
    gen.write(path)
    h, w = gen.cells.shape
    free = float((gen.cells == FREE).mean())
    unknown = float((gen.cells == UNKNOWN).mean())
    print(f"{kind.value} map, seed {seed}: {w} x {h} cells of {resolution:g} m, {free:.0%} free, "
          f"{unknown:.0%} unknown; written to {path} and {path.with_suffix('.pgm')}")  # fmt: skip
