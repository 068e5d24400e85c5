"""Planning on occupancy maps, measured: found rate, time, and path length against a lower bound.

``bench_map`` plans the same start/goal pairs with each planner, side by side (pair by pair,
planners in turn), for a group of ``robots`` robots of ``radius`` with the project's defaults
(shape bounds, area bound and margin derived from the group, as a scenario's group gets them).
Each path is checked again with the exact validity test, and its centre's length is compared
with a lower bound on any valid path's: the 8-connected grid geodesic through the free space
eroded by the margin plus the smallest semi-axis allowed, divided by 1.0824 (the most an
8-connected path can exceed the Euclidean one), and never below the straight line.
"""

from __future__ import annotations

import contextlib
import math
import os
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator, Sequence
from typing import Any

import numpy as np

from swarmnav.planning.facade import group_setup
from swarmnav.planning.mapgen import MAP_KINDS, generate_map, geodesic_lower_bound, sample_pairs
from swarmnav.planning.maps import OccupancyGrid, load_occupancy_grid
from swarmnav.planning.motion import path_is_valid
from swarmnav.planning.planner import make_planner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.sampling import smallest_semi_axis
from swarmnav.scenario import Planning

#: The planners compared by default: this project's PRM, and OMPL's RRT-Connect with OMPL's
#: own PathSimplifier.
DEFAULT_PLANNERS = ("prm", "ompl:RRTConnect+ompl-simplifier")


@contextlib.contextmanager
def busy_cpu(enabled: bool = True) -> Iterator[None]:
    """Run a CPU-bound process beside the block (a user's laptop is rarely idle)."""
    if not enabled:
        yield
        return
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield
    finally:
        hog.kill()
        hog.wait()


def load_bench_map(spec: str, map_seed: int = 0) -> OccupancyGrid:
    """A generated map (``office``, ``warehouse``, ``pillars``) or a ROS map YAML file."""
    if spec in MAP_KINDS:
        return generate_map(spec, map_seed).grid()
    return load_occupancy_grid(spec)


class MapBenchSetup:
    """The group's space, checker and lower-bound erosion on one map (project defaults)."""

    def __init__(
        self, grid: OccupancyGrid, robots: int, radius: float, planning: Planning | None = None
    ) -> None:
        self.grid = grid
        self.planning = planning or Planning()
        self.robots = robots
        self.radius = radius
        self.circle, self.space, self.margin, self.checker = group_setup(
            grid, robots, radius, self.planning
        )
        #: The centre of any valid ellipse is at least this far from every obstacle.
        self.erosion = self.margin + smallest_semi_axis(self.space)

    def pairs(self, n: int, seed: int) -> list[PlanningProblem]:
        """``n`` start/goal problems whose least circle fits at both ends."""
        xy = sample_pairs(self.grid, n, self.circle + self.margin, seed=seed, erosion=self.erosion)
        c = self.circle
        return [PlanningProblem([*a, 0.0, c, c], [*b, 0.0, c, c]) for a, b in np.asarray(xy)]


def _planner(name: str, setup: MapBenchSetup, time_limit: float, seed: int):
    base, _, simplifier = name.partition("+")
    p = setup.planning
    planner = make_planner(
        base, setup.space, setup.checker, vertices=p.vertices, k=p.k, resolution=p.resolution,
        time_limit=time_limit, seed=seed, world=setup.grid, simplify=p.simplify,
        prefer_clearance=p.prefer_clearance,
    )  # fmt: skip
    if simplifier == "ompl-simplifier":
        planner.simplify = "ompl"
    elif simplifier == "none":
        planner.simplify = None if base != "prm" else False
    return planner


def bench_map(
    spec: str,
    robots: int,
    radius: float,
    pairs: int = 20,
    planners: Sequence[str] = DEFAULT_PLANNERS,
    time_limit: float = 10.0,
    seed: int = 0,
    map_seed: int = 0,
) -> Iterator[dict[str, Any]]:
    """One row per (pair, planner), then one summary row per planner (``"summary": true``).

    A planner name is ``prm`` or ``ompl:NAME``, optionally ``+ompl-simplifier`` (OMPL's
    PathSimplifier instead of this project's) or ``+none`` (no simplification).
    """
    grid = load_bench_map(spec, map_seed)
    setup = MapBenchSetup(grid, robots, radius)
    problems = setup.pairs(pairs, seed)
    # The first validity call compiles or loads the kernels: keep it out of the timings.
    setup.checker.is_valid(np.stack([problems[0].start, problems[0].goal]))
    rows: dict[str, list[dict[str, Any]]] = {name: [] for name in planners}
    for i, problem in enumerate(problems):
        bound = geodesic_lower_bound(grid, problem.start[:2], problem.goal[:2], setup.erosion)
        for name in planners:
            planner = _planner(name, setup, time_limit, seed + i)
            t0 = time.perf_counter()
            res = planner.plan(problem)
            wall = time.perf_counter() - t0
            c = np.asarray(res.configurations)
            valid = bool(res.found) and path_is_valid(
                setup.space, setup.checker, c, setup.planning.resolution
            )
            centre = float(np.hypot(*np.diff(c[:, :2], axis=0).T).sum()) if res.found else None
            row = {
                "benchmark": "plan-map", "map": spec, "pair": i, "planner": name,
                "found": bool(res.found), "valid": valid, "time_s": round(wall, 4),
                "first_solution_s": None if res.first_solution_s is None
                else round(res.first_solution_s, 4),
                "centre_length_before": res.extra.get("centre_length_before"),
                "centre_length": centre, "lower_bound": bound,
                "length_over_bound": None if centre is None or not math.isfinite(bound)
                else round(centre / bound, 4),
                "roadmap_vertices": res.roadmap_vertices, "message": res.message,
            }  # fmt: skip
            rows[name].append(row)
            yield row
    for name in planners:
        yield summarise(name, spec, rows[name], robots, radius, setup)


def summarise(
    name: str,
    spec: str,
    rows: list[dict[str, Any]],
    robots: int,
    radius: float,
    setup: MapBenchSetup,
) -> dict[str, Any]:
    """Found rate, medians and maxima of the times and of the length over the bound."""

    def stat(key: str, fn) -> float | None:
        vals = [r[key] for r in rows if r["found"] and r[key] is not None]
        return round(fn(vals), 4) if vals else None

    found = sum(r["found"] and r["valid"] for r in rows)
    return {
        "benchmark": "plan-map", "summary": True, "map": spec, "planner": name,
        "robots": robots, "radius": radius, "margin": setup.margin,
        "min_area": setup.space.min_area, "shape_bounds": list(setup.space.s_bounds),
        "pairs": len(rows), "found": found, "found_rate": round(found / max(len(rows), 1), 3),
        "time_s_median": stat("time_s", statistics.median), "time_s_max": stat("time_s", max),
        "first_solution_s_median": stat("first_solution_s", statistics.median),
        "first_solution_s_max": stat("first_solution_s", max),
        "length_over_bound_median": stat("length_over_bound", statistics.median),
        "length_over_bound_max": stat("length_over_bound", max),
        "cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2),
    }  # fmt: skip
