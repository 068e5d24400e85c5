"""Planning on generated occupancy maps: the anytime PRM, its defaults and the map benchmark.

Every path is checked again independently with shapely: each state along it (at the planning
resolution) as a polygon CONTAINING the ellipse must stay ``margin`` (less 0.1 mm) away from
every occupied cell and inside the map.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.strtree import STRtree

from _util import ellipse_polygons, one_line_error, swarmnav, swarmnav_here
from swarmnav.planning.map_bench import MapBenchSetup, bench_map
from swarmnav.planning.mapgen import generate_map
from swarmnav.planning.maps import OccupancyGrid, load_occupancy_grid
from swarmnav.planning.motion import motion_states
from swarmnav.planning.planner import make_planner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.sampling import FreeSpaceSampler

TOL = 1e-4
RADIUS = 0.037  # an e-puck's
RESOLUTION = 0.05


def outer_ellipses(configs: np.ndarray, n: int = 256) -> np.ndarray:
    """Polygons that contain the ellipses."""
    return ellipse_polygons(configs, n, outer=True)


class ShapelyGrid:
    """Occupied cells as shapely boxes, for independent distance checks."""

    def __init__(self, grid: OccupancyGrid) -> None:
        r = grid.resolution
        ox, oy = grid.origin
        ii, jj = np.nonzero(grid.occupied)
        self.boxes = shapely.box(ox + jj * r, oy + ii * r, ox + (jj + 1) * r, oy + (ii + 1) * r)
        self.tree = STRtree(self.boxes)
        self.bounds = grid.bounds

    def violations(self, configs: np.ndarray, margin: float) -> int:
        """How many of the configurations come within ``margin - TOL`` of an obstacle or of the
        map's edge."""
        polys = outer_ellipses(configs)
        hits = self.tree.query(polys, predicate="dwithin", distance=max(margin - TOL, 0.0))
        bad = np.zeros(len(configs), dtype=bool)
        bad[hits[0]] = True
        xmin, ymin, xmax, ymax = self.bounds
        b = shapely.bounds(polys)
        m = margin - TOL
        bad |= (b[:, 0] < xmin + m) | (b[:, 1] < ymin + m) | (b[:, 2] > xmax - m)
        bad |= b[:, 3] > ymax - m
        return int(bad.sum())


def path_states(setup: MapBenchSetup, configs: np.ndarray) -> np.ndarray:
    inner, _ = motion_states(setup.space, configs[:-1], configs[1:], RESOLUTION)
    return np.concatenate((configs, inner))


@pytest.mark.slow
@pytest.mark.parametrize(
    "kind",
    # (The two longest kinds run in make acceptance; make test plans on the pillars.)
    [pytest.param("office", marks=pytest.mark.acceptance),
     pytest.param("warehouse", marks=pytest.mark.acceptance), "pillars"],
)  # fmt: skip
def test_generated_maps_twenty_pairs_all_found_and_valid(kind):
    grid = generate_map(kind, seed=0).grid()
    ref = ShapelyGrid(grid)
    failures = []
    for robots in (6, 12, 20):
        setup = MapBenchSetup(grid, robots, RADIUS)
        n = 7 if robots != 20 else 6  # 20 pairs in all
        for i, problem in enumerate(setup.pairs(n, seed=robots)):
            planner = make_planner("prm", setup.space, setup.checker, seed=i, world=grid)
            res = planner.plan(problem)
            if not res.found:
                failures.append((robots, i, res.message))
                continue
            c = res.configurations
            assert np.array_equal(c[0], problem.start)
            assert setup.space.distance(c[-1], problem.goal) < 1e-9
            assert ref.violations(path_states(setup, c), setup.margin) == 0, (robots, i)
            assert res.extra["centre_length_after"] <= res.extra["centre_length_before"] + 1e-9
    assert not failures


@pytest.fixture(scope="module")
def office() -> OccupancyGrid:
    return generate_map("office", seed=1).grid()


def test_free_space_sampler_never_draws_where_no_centre_can_be(office):
    setup = MapBenchSetup(office, 12, RADIUS)
    sampler = FreeSpaceSampler(setup.space, office, setup.margin)
    rng = np.random.default_rng(0)
    drawn = sampler.sample(rng, 20_000)
    r = office.resolution
    ox, oy = office.origin
    i = np.floor((drawn[:, 1] - oy) / r).astype(int)
    j = np.floor((drawn[:, 0] - ox) / r).astype(int)
    assert not office.occupied[i, j].any()  # never inside unknown or occupied cells
    # Conservative: every valid configuration drawn uniformly over the whole map has its centre
    # where the sampler can draw.
    uniform = setup.space.sample(rng, 400_000)
    valid = uniform[setup.checker.is_valid(uniform)]
    assert len(valid) > 100
    assert sampler.can_hold(valid[:, :2]).all()
    assert sampler.can_hold(drawn[:, :2]).all()
    # ...and most of the image is not sampled at all (the surround is unknown).
    assert sampler.free_fraction < 0.4


def test_anytime_prm_is_reproducible_and_stops_when_connected(office):
    setup = MapBenchSetup(office, 12, RADIUS)
    problem = setup.pairs(1, seed=3)[0]
    runs = [
        make_planner("prm", setup.space, setup.checker, seed=7, world=office).plan(problem)
        for _ in range(2)
    ]
    assert runs[0].found and np.array_equal(runs[0].configurations, runs[1].configurations)
    assert runs[0].roadmap_vertices == runs[1].roadmap_vertices < 100_000
    assert 0 < runs[0].first_solution_s <= runs[0].planning_time_s
    assert runs[0].extra["batches"] >= 1
    other = make_planner("prm", setup.space, setup.checker, seed=8, world=office).plan(problem)
    assert not np.array_equal(other.configurations, runs[0].configurations)


def test_unsimplified_paths_are_longer(office):
    setup = MapBenchSetup(office, 12, RADIUS)
    problem = setup.pairs(1, seed=4)[0]
    kw = dict(seed=2, world=office)
    raw = make_planner("prm", setup.space, setup.checker, simplify=False, **kw).plan(problem)
    done = make_planner("prm", setup.space, setup.checker, **kw).plan(problem)
    assert raw.found and done.found
    # The same roadmap (same seed), then simplification.
    assert done.extra["centre_length_before"] == pytest.approx(raw.extra["centre_length_after"])
    assert done.extra["centre_length_after"] < 0.97 * raw.extra["centre_length_after"]


def test_ompl_rrtconnect_paths_are_simplified_too(office):
    pytest.importorskip("ompl")
    setup = MapBenchSetup(office, 6, RADIUS)
    problem = setup.pairs(1, seed=5)[0]
    ref = ShapelyGrid(office)
    for simplify in ("swarmnav", "ompl"):
        planner = make_planner("ompl:RRTConnect", setup.space, setup.checker, seed=1,
                               world=office, time_limit=20.0)  # fmt: skip
        planner.simplify = simplify
        res = planner.plan(problem)
        assert res.found, res.message
        assert res.first_solution_s is not None and res.first_solution_s <= res.planning_time_s
        assert res.extra["centre_length_after"] < res.extra["centre_length_before"]
        assert ref.violations(path_states(setup, res.configurations), setup.margin) == 0


def test_bench_map_rows_and_summary():
    rows = list(bench_map("pillars", 6, RADIUS, pairs=2, planners=["prm"], time_limit=10.0))
    per_pair = [r for r in rows if not r.get("summary")]
    summary = [r for r in rows if r.get("summary")]
    assert len(per_pair) == 2 and len(summary) == 1
    for r in per_pair:
        assert r["found"] and r["valid"]
        # The bound is a lower bound: no valid path is shorter.
        assert r["centre_length"] >= r["lower_bound"] - 1e-9
        assert r["length_over_bound"] == pytest.approx(r["centre_length"] / r["lower_bound"],
                                                       abs=1e-4)  # fmt: skip
    s = summary[0]
    assert s["found"] == 2 and s["found_rate"] == 1.0
    assert s["length_over_bound_max"] >= s["length_over_bound_median"] >= 1.0
    assert s["margin"] == pytest.approx(RADIUS + 0.2)


def test_plan_on_a_map_derives_the_group_defaults(tmp_path: Path):
    made = swarmnav("make-map", "pillars", "--seed", "2", "--out", "maps/arena.yaml", cwd=tmp_path)
    assert made.returncode == 0 and "written to maps/arena.yaml" in made.stdout, made.stderr
    yaml_path = tmp_path / "maps" / "arena.yaml"
    grid = load_occupancy_grid(yaml_path)
    assert np.array_equal(grid.occupied, generate_map("pillars", seed=2).grid().occupied)
    setup = MapBenchSetup(grid, 20, RADIUS)
    problem = setup.pairs(1, seed=0)[0]
    start = ",".join(f"{v:.6f}" for v in problem.start[:2])
    goal = ",".join(f"{v:.6f}" for v in problem.goal[:2])
    out = swarmnav("plan", str(yaml_path), "--robots", "20", "--radius", str(RADIUS),
                    "--start", start, "--goal", goal, "--out", "res", cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stderr
    assert "margin 0.237 m" in out.stdout
    data = json.loads((tmp_path / "res" / "path.json").read_text())
    assert data["found"] and data["robots"] == 20 and data["radius"] == RADIUS
    # The same area bound and margin as a scenario's group of 20 robots of that radius.
    assert data["min_area"] == pytest.approx(20 * math.pi * RADIUS**2 / 0.35)
    assert data["margin"] == pytest.approx(setup.margin)
    assert data["shape_bounds"] == pytest.approx(list(setup.space.s_bounds))
    # Start and goal got the least circle of that area.
    assert data["start"][3] == data["start"][4] == pytest.approx(setup.circle)
    assert data["first_solution_s"] <= data["planning_time_s"]
    assert data["centre_length_after"] <= data["centre_length_before"]
    assert data["time_limit"] == 10.0
    ref = ShapelyGrid(grid)
    c = np.asarray(data["configurations"])
    assert ref.violations(path_states(setup, c), data["margin"]) == 0


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--time-limit", "0"], "--time-limit"),
        (["--radius", "-1"], "--radius"),
        (["--start", "1,2,3"], "--start"),
        (["--robots", "0"], "--robots"),
        (["--planner", "nope"], "--planner"),
    ],
)
def test_plan_bad_options_one_line(tmp_path: Path, monkeypatch, args, needle):
    yaml_path = generate_map("pillars", seed=2).write(tmp_path / "arena.yaml")
    base = ["plan", str(yaml_path), "--start", "2,2", "--goal", "10,10"]
    monkeypatch.chdir(tmp_path)
    one_line_error(swarmnav_here(*base, *args), needle)


def test_make_map_bad_options_one_line(tmp_path: Path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    one_line_error(swarmnav_here("make-map", "kitchen"), "KIND")
    one_line_error(swarmnav_here("make-map", "office", "--out", "m.txt"), "--out")
    one_line_error(swarmnav_here("make-map", "office", "--resolution", "1"), "--resolution")
    assert not list(tmp_path.iterdir())


def test_an_invalid_start_or_goal_says_why(office):
    setup = MapBenchSetup(office, 12, RADIUS)
    good = setup.pairs(1, seed=0)[0]
    c = setup.circle
    planner = make_planner("prm", setup.space, setup.checker, world=office)
    cases = [
        ([*office.origin, 0.0, c, c], "start", "map's edge"),
        ([good.start[0], good.start[1], 0.0, 0.01, 0.01], "start", "shape bounds"),
        ([good.start[0], good.start[1], 0.0, 0.08, 0.08], "start", "area"),
    ]
    # A goal in the unknown surround, far enough from the map's edge.
    xmin, ymin = office.bounds[:2]
    cases.append(([xmin + 2.0, ymin + 2.0, 0.0, c, c], "goal", "of an obstacle or unknown space"))
    for config, which, needle in cases:
        start, goal = (config, good.goal) if which == "start" else (good.start, config)
        res = planner.plan(PlanningProblem(start, goal))
        assert not res.found and res.message.startswith(f"{which} configuration is invalid: ")
        assert needle in res.message, res.message
