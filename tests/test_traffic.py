"""Several groups among obstacles: the free-space filter, refuges, blockers and deadlocks."""

import json
import math

import numpy as np
import pytest
import shapely

import swarmnav as sn
from _util import ellipse_polygons, one_line_error, swarmnav, swarmnav_here
from swarmnav.control.controller import Controller
from swarmnav.geometry.ellipse import Ellipse
from swarmnav.planning.group_paths import scenario_map
from swarmnav.planning.maps import OccupancyGrid, PolygonMap
from swarmnav.planning.prm import PRMPlanner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.traffic import (
    GO,
    OVERLAP_CAP,
    TO_REFUGE,
    WAITING,
    Clearance,
    Traffic,
    centres_connected,
    circumscribed,
    inscribed_radius,
    map_with_blockers,
    overlap_depth,
)
from swarmnav.planning.validity import make_checker
from swarmnav.scenario import Scenario


def _scenario(**traffic) -> Scenario:
    """Two groups in a room with a wall along y = 5 (polygon map), planned by hand."""
    g = {"robots": {"count": 4, "radius": 0.2}, "gains": {"gamma": 9.0}}
    return Scenario.model_validate({
        "name": "wall", "world": {"xmin": 0, "xmax": 20, "ymin": 0, "ymax": 10},
        "map": {"obstacles": [[[0, 5], [20, 5], [20, 6], [0, 6]]]},
        "planning": {"margin": 0.3},
        "groups": [
            {**g, "name": "a", "ellipse": [5, 3, 0, 1.4, 0.85], "target": [15, 3, 0, 1.4, 0.85]},
            {**g, "name": "b", "ellipse": [15, 8, 0, 1.4, 0.85], "target": [5, 8, 0, 1.4, 0.85]},
        ],
        "traffic": traffic,
    })  # fmt: skip


def _traffic(**kw) -> tuple[Traffic, Controller]:
    sc = _scenario(**kw)
    c = Controller.from_scenario(sc)
    return Traffic(sc, scenario_map(sc), c), c


def test_the_filter_slides_a_step_into_a_wall_along_it():
    tr, c = _traffic()
    # Group a's top is at 3 + 0.85 = 3.85: 1.15 m below the wall, 0.85 more than its margin.
    c.params[0] = [5, 3.8, 0, 1.4, 0.85]
    tr.before_step()
    c.params = c.params.copy()
    c.params[0, :2] += [0.3, 0.3]  # up and to the right: 0.2 m past the margin
    c.rates[0, :2] = [15.0, 15.0]
    tr.keep_clear()
    x, y = c.params[0, :2]
    assert tr.checkers[0].is_valid_one(*c.params[0])
    assert x > 5.1  # it kept going along the wall
    assert y < 3.8 + 0.3  # but not all the way up
    assert tr.stats.free_space_corrections == 1
    assert np.allclose(c.rates[0, :2], (c.params[0, :2] - [5, 3.8]) / tr.dt)
    assert np.array_equal(c.params[1], tr._prev[1])  # the other group was left alone


def test_the_filter_leaves_free_steps_and_never_ends_inside_the_margin():
    tr, c = _traffic()
    rng = np.random.default_rng(3)
    ok = tr.checkers[0].is_valid_one
    for _ in range(300):
        p0 = np.array([rng.uniform(2, 18), rng.uniform(1, 4), rng.uniform(0, 3), 1.4, 0.85])
        if not ok(*p0):
            continue
        c.params = np.vstack((p0, c.params[1]))
        tr.before_step()
        p1 = p0 + np.concatenate((rng.normal(0, 0.5, 2), rng.normal(0, 0.3, 1), [0, 0]))
        c.params = np.vstack((p1, c.params[1]))
        tr.keep_clear()
        assert ok(*c.params[0])
        if ok(*p1):  # a step that stays clear is not touched
            assert np.array_equal(c.params[0], p1)


def test_overlap_depth_is_the_extents_overlap_along_the_centres_line():
    rng = np.random.default_rng(5)
    for _ in range(50):
        a = np.array([*rng.uniform(-2, 2, 2), rng.uniform(0, 3), *rng.uniform(0.3, 2, 2)])
        b = np.array([*rng.uniform(-2, 2, 2), rng.uniform(0, 3), *rng.uniform(0.3, 2, 2)])
        u = (b[:2] - a[:2]) / np.hypot(*(b[:2] - a[:2]))
        # Brute force: the farthest boundary points along the line, from dense boundaries.
        ha = (Ellipse.from_array(a).boundary(20000) - a[:2]) @ u
        hb = (Ellipse.from_array(b).boundary(20000) - b[:2]) @ -u
        depth, cap = overlap_depth(a, b)
        assert depth == pytest.approx(ha.max() + hb.max() - np.hypot(*(b[:2] - a[:2])), abs=1e-6)
        assert cap == pytest.approx(OVERLAP_CAP * min(ha.max(), hb.max()), abs=1e-6)


def test_the_filter_stops_an_ellipse_ploughing_into_another():
    tr, c = _traffic()
    c.params[0] = [8.0, 3.0, 0, 1.4, 0.85]
    c.params[1] = [9.6, 3.0, 0, 1.4, 0.85]  # overlapping along x by 1.2 m, the cap is 0.7
    tr.before_step()
    c.params = c.params.copy()
    c.params[0, 0] += 0.05  # deeper still
    tr.keep_clear()
    assert c.params[0, 0] == 8.0  # cut (no part of a move along x keeps it shallower)
    tr.before_step()
    c.params = c.params.copy()
    c.params[0, 0] -= 0.05  # backing out is left alone
    tr.keep_clear()
    assert c.params[0, 0] == 7.95


def test_clearance_is_a_lower_bound_within_two_millimetres_of_the_exact_one():
    world = PolygonMap((0, 0, 20, 10), [[[0, 5], [20, 5], [20, 6], [0, 6]]])
    cl = Clearance(world)
    rng = np.random.default_rng(0)
    configs = np.column_stack((rng.uniform(3, 17, 50), rng.uniform(1.5, 3.5, 50),
                               rng.uniform(0, math.pi, 50), np.full(50, 1.4),
                               np.full(50, 0.85)))  # fmt: skip
    got = cl.of(configs)
    wall = shapely.box(0, 5, 20, 6)
    edge = shapely.box(0, 0, 20, 10).exterior
    fine = ellipse_polygons(configs, 4096)
    exact = np.minimum(shapely.distance(fine, wall), shapely.distance(fine, edge))
    exact[shapely.intersects(fine, edge)] = 0.0
    assert np.all(got <= exact + 1e-9)
    assert np.all(got >= exact - 2e-3)


def test_blockers_on_a_grid_are_the_cells_that_meet_them_less_the_planning_group():
    occ = np.zeros((40, 60), dtype=bool)
    occ[:, 0] = True
    grid = OccupancyGrid(occ, 0.1, (0.0, 0.0))
    blocker = np.array([[3.0, 2.0, 0.4, 1.0, 0.5]])
    own = np.array([3.9, 2.0, 0.0, 0.5, 0.5])
    out = map_with_blockers(grid, blocker, own)
    assert isinstance(out, OccupancyGrid)
    assert np.all(out.occupied[occ])  # the map's own obstacles stay
    # Brute force with shapely: an added cell's centre is within half a cell's diagonal of the
    # blocker (it may meet it) and outside the planning group's own ellipse.
    ii, jj = np.nonzero(out.occupied & ~occ)
    near = circumscribed(blocker)[0].buffer(0.1 * math.sqrt(0.5) + 1e-9)
    centres = np.column_stack(((jj + 0.5) * 0.1, (ii + 0.5) * 0.1))
    assert np.all(shapely.contains_xy(near, centres[:, 0], centres[:, 1]))
    centres = np.column_stack(((jj + 0.5) * 0.1, (ii + 0.5) * 0.1))
    own_poly = ellipse_polygons(own[None], 256)[0]
    assert not np.any(shapely.contains_xy(own_poly, centres[:, 0], centres[:, 1]))
    # Every cell whose centre is inside the blocker and outside the own ellipse was added.
    cy, cx = np.mgrid[0:40, 0:60]
    pts = np.column_stack(((cx.ravel() + 0.5) * 0.1, (cy.ravel() + 0.5) * 0.1))
    inside = shapely.contains_xy(ellipse_polygons(blocker, 256)[0], pts[:, 0], pts[:, 1])
    mine = shapely.contains_xy(ellipse_polygons(own[None], 256, outer=True)[0], pts[:, 0],
                               pts[:, 1])  # fmt: skip
    assert np.all(out.occupied.ravel()[inside & ~mine])


def test_blockers_on_a_polygon_map_are_obstacles_but_not_where_the_group_is():
    world = PolygonMap((0, 0, 20, 10), [[[0, 5], [20, 5], [20, 6], [0, 6]]])
    out = map_with_blockers(world, np.array([[10.0, 2.0, 0.0, 1.0, 1.0]]),
                            np.array([11.5, 2.0, 0.0, 1.0, 1.0]))  # fmt: skip
    geoms = shapely.union_all(out.shapely_obstacles())
    assert geoms.contains(shapely.Point(9.5, 2.0))  # inside the blocker
    assert not geoms.contains(shapely.Point(10.9, 2.0))  # the blocker, but inside the group
    assert geoms.contains(shapely.Point(5.0, 5.5))  # the wall stays


def test_a_new_path_grows_the_waypoint_table_and_starts_from_its_first():
    c = Controller.from_scenario(_scenario())
    c.waypoint_index[1] = 0
    c.arrived[1] = True
    path = np.tile([15.0, 8.0, 0.0, 1.4, 0.85], (7, 1))
    path[:, 0] -= np.arange(7)
    c.set_path(1, path)
    assert c.paths.waypoints.shape == (2, 7, 5)
    assert np.array_equal(c.current_targets()[1], path[0])
    assert c.paths.n_waypoints.tolist() == [1, 7] and not c.arrived[1]
    assert np.array_equal(c.paths.waypoints[0, 0], [15, 3, 0, 1.4, 0.85])


def _halfway() -> tuple[Traffic, Controller, np.ndarray]:
    """Group 0 on a straight path from x = 5 to 15 m, at x = 12.5 m."""
    tr, c = _traffic()
    path = np.tile([5.0, 3.0, 0.0, 1.4, 0.85], (41, 1))
    path[:, 0] += np.arange(41) * 0.25
    c.set_path(0, path)
    c.waypoint_index[0] = 30
    c.params[0] = path[30]
    return tr, c, path


def test_a_retreat_goes_back_the_way_the_group_came():
    tr, _, _ = _halfway()
    back = tr.retreat(0)
    assert np.all(np.diff(back[:, 0]) < 0)  # backwards all the way
    assert 12.5 - back[-1, 0] >= 1.5 * 2 * 1.4 - 1e-9  # at least RETREAT bounding diameters
    assert 12.5 - back[-1, 0] < 1.5 * 2 * 1.4 + 0.25


def test_a_retreat_out_of_the_way_stops_at_the_first_place_clear_of_the_others_paths():
    tr, c, path = _halfway()
    other = np.tile([15.0, 3.0, 0.0, 1.4, 0.85], (25, 1))
    other[:, 0] -= np.arange(25) * 0.25  # group 1 heads the other way, to x = 9
    c.set_path(1, other)
    c.params[1] = other[0]
    back = tr.retreat(0, [1])
    # Clear: the bounding circles (1.4 + margin 0.3, and BLOCKER_GROWTH 0.2 for the one that
    # gives way) do not meet, 3.6 m from x = 9; brute force over the way back.
    xs = path[:31, 0][::-1]
    first = xs[np.argmax(9.0 - xs > 1.7 + 1.9)]
    assert back[-1, 0] == first == 5.25
    assert np.all(np.diff(back[:, 0]) < 0)
    assert tr.retreat(0, [1]) is not None
    longer = np.tile([15.0, 3.0, 0.0, 1.4, 0.85], (49, 1))
    longer[:, 0] -= np.arange(49) * 0.25  # to x = 3: over all of group 0's way back
    c.set_path(1, longer)
    assert tr.retreat(0, [1]) is None


def _unscheduled(name: str, **simulation) -> Scenario:
    """A bundled scenario with its paths not ordered in time: the reactive rules alone."""
    data = sn.scenario.load_scenario(name)[0].model_dump(mode="json")
    data["traffic"]["schedule"] = False
    data["simulation"].update(simulation)
    return Scenario.model_validate(data)


def test_the_corridor_swap_deadlock_is_detected_and_resolved():
    m = sn.make(_unscheduled("corridor-swap")).run().metrics
    assert m["completed"]
    assert m["deadlocks_detected"] >= 1
    assert m["deadlocks_resolved"] == m["deadlocks_detected"]
    assert m["yields"] >= 1
    assert m["contacts"] == 0 and m["robot_obstacle_contacts"] == 0
    # No ellipse came closer to a wall than its margin, to within the measure's error (the
    # circumscribed 64-gon of a 1.6 m semi-axis: 2 mm) and a few millimetres.
    assert m["max_margin_shortfall"] < 5e-3


def test_without_resolution_the_corridor_swap_stays_deadlocked():
    data = _unscheduled("corridor-swap", max_steps=8000).model_dump(mode="json")
    data["traffic"]["resolve"] = False
    m = sn.make(Scenario.model_validate(data)).run().metrics
    assert not m["completed"]
    assert m["deadlocks_detected"] >= 1
    assert m["deadlocks_resolved"] == 0 and m["yields"] == 0
    assert m["max_margin_shortfall"] < 5e-3


def test_the_corridor_swap_is_scheduled_by_way_of_a_refuge():
    """No order works for two groups swapping the ends of one corridor: the search over who
    gives way gives one of them a detour (seed 3: by a refuge), where it waits; the run has no
    deadlock to resolve."""
    world = sn.make("corridor-swap", seed=3)
    sch = world.traffic.schedule
    assert sch is not None and len(sch.detoured) == 1 and sch.restarts > 4
    m = world.run().metrics
    assert m["completed"] and m["scheduled"] and m["detours"] == 1
    assert m["deadlocks_detected"] == 0 and m["schedule_dropped"] == 0
    assert m["contacts"] == 0 and m["robot_obstacle_contacts"] == 0
    assert m["max_margin_shortfall"] < 5e-3


@pytest.mark.parametrize(
    ("line", "field"),
    [("traffic: {deadlock_time: -1}", "traffic.deadlock_time"),
     ("traffic: {max_resolutions: 1.5}", "traffic.max_resolutions"),
     ("traffic: {jam: 1}", "traffic.jam")],
)  # fmt: skip
def test_bad_traffic_fields_give_one_line(tmp_path, line, field):
    text = sn.scenario.bundled_path("corridor-swap").read_text() + line + "\n"
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    one_line_error(swarmnav_here("run", str(f), "--out", str(tmp_path / "o"), "--no-render"),
                   f"{f}: {field}:")  # fmt: skip


ACCEPTANCE = [(name, seed) for name in ("crossroads", "corridor-swap", "warehouse")
              for seed in range(5)]  # fmt: skip


@pytest.mark.acceptance
@pytest.mark.parametrize(("name", "seed"), ACCEPTANCE)
def test_the_multi_group_scenarios_complete_without_contacts(name, seed):
    world = sn.make(name, seed=seed)
    m = world.run().metrics
    assert m["completed"], m
    assert m["contacts"] == 0 and m["robot_obstacle_contacts"] == 0
    # A grid: its resolution; polygons: the planner's motion resolution.
    res = getattr(world.map, "resolution", world.scenario.planning.resolution)
    assert m["max_margin_shortfall"] <= res
    assert m["deadlocks_resolved"] == m["deadlocks_detected"]


@pytest.mark.acceptance
def test_four_groups_on_a_map_server_map_run_as_they_are(tmp_path):
    # A user's file: four groups swapping corners of the bundled map_server map (YAML + PGM
    # copied beside it), nothing but the groups and their targets given.
    for ext in ("yaml", "pgm"):
        (tmp_path / f"rooms.{ext}").write_bytes(
            (sn.scenario.DATA_DIR / "maps" / f"rooms.{ext}").read_bytes()
        )
    corners = [(3, 3), (16, 9), (7.5, 9), (16, 3)]
    groups = "".join(
        f"  - {{name: g{k}, robots: {{count: 6}}, ellipse: [{a[0]}, {a[1]}, 0, 1, 1], "
        f"target: [{b[0]}, {b[1]}, 0, 1, 1], plan: true, gains: {{gamma: 9.0}}}}\n"
        for k, (a, b) in enumerate(zip(corners, [corners[i] for i in (1, 0, 3, 2)], strict=True))
    )
    f = tmp_path / "four.yaml"
    f.write_text("name: four\nmap: {grid: rooms.yaml}\nplanning: {margin: 0.3}\n"
                 "simulation: {max_steps: 40000}\n"
                 f"completion: {{kind: goal_region}}\ngroups:\n{groups}")  # fmt: skip
    r = swarmnav("run", str(f), "--out", str(tmp_path / "out"), "--no-render", timeout=600)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert m["completed"] and m["n_groups"] == 4
    assert m["contacts"] == 0 and m["robot_obstacle_contacts"] == 0
    assert m["max_margin_shortfall"] <= 0.1  # the map's resolution
    assert m["deadlocks_resolved"] == m["deadlocks_detected"]


def _wall_with_gap(width: float) -> tuple[OccupancyGrid, PolygonMap]:
    """A 10 x 4 m room (0.1 m cells) cut by a wall at x = 5..5.2 with a gap from y = 1.5."""
    occ = np.zeros((40, 100), dtype=bool)
    occ[:, 50:52] = True
    occ[15 : 15 + round(width / 0.1), 50:52] = False
    wall = [[[5, 0], [5.2, 0], [5.2, 1.5], [5, 1.5]],
            [[5, 1.5 + width], [5.2, 1.5 + width], [5.2, 4], [5, 4]]]  # fmt: skip
    return OccupancyGrid(occ, 0.1), PolygonMap((0, 0, 10, 4), wall)


@pytest.mark.parametrize(("width", "fits"), [(1.0, True), (0.5, False)])
def test_centres_connected_sees_whether_a_disc_fits_through_a_gap(width, fits):
    # A disc of radius 0.4 needs 0.8 m; the grid's test is lenient by half a cell's diagonal.
    grid, polygons = _wall_with_gap(width)
    a, b = np.array([2.0, 2.0]), np.array([8.0, 2.0])
    assert centres_connected(grid, a, b, 0.4) is fits
    assert centres_connected(polygons, a, b, 0.4) is fits
    assert centres_connected(grid, a, np.array([2.0, 3.0]), 0.4)  # same side: always


def test_centres_connected_never_rules_out_a_path_the_prm_finds():
    # Soundness against an independent search: rooms cut by a wall with a gap of random width
    # and a pillar; whenever the PRM finds a path for the ellipse from one side to the other,
    # the disc of its least semi-minor axis plus margin gets through too.
    rng = np.random.default_rng(5)
    found = ruled_out = 0
    for _ in range(10):
        occ = np.zeros((40, 60), dtype=bool)
        j, gap, at = int(rng.integers(25, 35)), int(rng.integers(3, 16)), int(rng.integers(3, 20))
        occ[:, j : j + 2] = True
        occ[at : at + gap, j : j + 2] = False
        i, k = rng.integers(5, 35), rng.integers(5, 55)
        occ[i - 3 : i + 3, k - 1 : k + 1] = True
        grid = OccupancyGrid(occ, 0.1)
        space = EllipseStateSpace(grid.bounds, (0.3, 0.8), (0.3, 0.8), min_area=0.3)
        checker = make_checker(space, grid, 0.1)
        cand = space.sample(rng, 2000)
        cand = cand[checker.is_valid(cand)]
        left = cand[cand[:, 0] < j * 0.1 - 1.0]
        right = cand[cand[:, 0] > j * 0.1 + 1.2]
        res = PRMPlanner(space, checker, n_vertices=2000, seed=1, world=grid,
                         time_limit=None, simplify=False)  # fmt: skip
        res = res.plan(PlanningProblem(left[0], right[0]))
        through = centres_connected(grid, left[0], right[0], inscribed_radius(space) + 0.1)
        found += res.found
        ruled_out += not through
        assert through or not res.found
    assert found >= 3 and ruled_out >= 3  # both cases were met


def test_replanning_does_not_read_the_clock(monkeypatch):
    # The same replan with a clock that jumps 1000 s at every reading: a time limit would
    # stop it at once; bounded by vertices alone, it finds the same path.
    import swarmnav.planning.prm as prm
    import swarmnav.planning.simplify as simplify

    tr, c = _traffic()
    c.params[1] = [10, 3, 0, 1.4, 0.85]  # group b stands in a's way: a plans round it
    start = c.params[0].copy()
    first = tr._plan(0, start, tr.goal_configs[0], [1])
    assert first is not None and len(first) > 2
    ticks = iter(np.arange(1e6) * 1000.0)
    fake = type("Clock", (), {"perf_counter": staticmethod(lambda: float(next(ticks)))})
    monkeypatch.setattr(prm, "time", fake)
    monkeypatch.setattr(simplify, "time", fake)
    tr._plans = 0
    again = tr._plan(0, start, tr.goal_configs[0], [1])
    assert np.array_equal(first, again)


def _arrived_in_the_way() -> tuple[Traffic, Controller]:
    """Group a has arrived at x = 9 (y = 3), having come from x = 2; group b, at x = 12.5,
    heads left through it to x = 6."""
    tr, c = _traffic()
    way = np.tile([2.0, 3.0, 0.0, 1.4, 0.85], (29, 1))
    way[:, 0] += np.arange(29) * 0.25
    tr.set_path(0, way)
    c.paths.waypoint_index[0] = c.paths.n_waypoints[0] - 1
    c.params[0] = way[-1]
    c.arrived[0] = True
    path = np.tile([12.5, 3.0, 0.0, 1.4, 0.85], (27, 1))
    path[:, 0] -= np.arange(27) * 0.25
    tr.set_path(1, path)
    c.params[1] = path[0]
    return tr, c


def test_an_arrived_group_in_the_way_steps_aside_whatever_its_priority():
    tr, c = _arrived_in_the_way()
    tr.resolve(1)
    # Group a, first in the file, would not give way to b in a jam; arrived, it does.
    assert tr.mode[0] == TO_REFUGE and tr.yield_to[0] == [1]
    assert tr.mode[1] == GO and tr.stats.yields == 1
    end = c.paths.waypoints[0, c.paths.n_waypoints[0] - 1]
    assert end[0] < 9.0  # back the way it came
    assert tr.off_paths(0, end[None], [1])[0]  # to where it is out of b's way
    # It returns to its goal once b's remaining path no longer meets it.
    assert np.allclose(tr.saved[0][:, :2], [[9.0, 3.0]])


def _waiting_in_the_way(waits_for: list[int]) -> tuple[Traffic, Controller]:
    """Group a heads right along y = 3 from x = 6 to 10; group b waits at x = 9, in its way,
    having come from x = 17, for the groups ``waits_for``."""
    tr, c = _traffic()
    path = np.tile([6.0, 3.0, 0.0, 1.4, 0.85], (17, 1))
    path[:, 0] += np.arange(17) * 0.25
    tr.set_path(0, path)
    c.params[0] = path[0]
    way = np.tile([17.0, 3.0, 0.0, 1.4, 0.85], (33, 1))
    way[:, 0] -= np.arange(33) * 0.25
    tr.set_path(1, way)
    c.paths.waypoint_index[1] = c.paths.n_waypoints[1] - 1
    c.params[1] = way[-1]
    tr.mode[1], tr.yield_to[1] = WAITING, list(waits_for)
    tr.saved[1] = np.array([[5.0, 3.0, 1.7]])  # where it means to go once a has passed
    return tr, c


def test_a_group_waiting_for_the_stuck_one_in_its_way_gives_way_again():
    # b gave way to a, but a's path now runs through where b waits: waiting there would
    # hold a until b's wait timed out.
    tr, c = _waiting_in_the_way([0])
    tr.resolve(0)
    assert tr.mode[1] == TO_REFUGE and tr.yield_to[1] == [0]
    end = c.paths.waypoints[1, c.paths.n_waypoints[1] - 1]
    assert end[0] > 9.0 and tr.off_paths(1, end[None], [0])[0]
    assert np.array_equal(tr.saved[1], [[5.0, 3.0, 1.7]])  # it still means to go there


def test_a_group_waiting_for_another_is_not_moved_on():
    tr, c = _waiting_in_the_way([])
    before = c.paths.waypoints[1, : c.paths.n_waypoints[1]].copy()
    tr.resolve(0)
    assert tr.mode[1] == WAITING and tr.stats.yields == 0
    assert np.array_equal(c.paths.waypoints[1, : c.paths.n_waypoints[1]], before)


def test_a_run_no_order_is_found_for_runs_as_with_the_schedule_off():
    """Corridor swap, seed 1: no order of its paths, even with detours. Looking for one
    draws refuges and plans, but the rules' own random streams are put back: the run is the
    run without the schedule, bit for bit."""
    runs = []
    for schedule in (True, False):
        data = _unscheduled("corridor-swap", max_steps=3000, seed=1).model_dump(mode="json")
        data["traffic"]["schedule"] = schedule
        world = sn.make(Scenario.model_validate(data))
        if schedule:
            assert world.traffic.schedule is None and world.traffic._plans == 0
        runs.append(world.run())
    a, b = runs
    assert a.metrics["scheduled"] is False
    for key in a.recording:
        np.testing.assert_array_equal(a.recording[key], b.recording[key])
    assert a.metrics["deadlocks_detected"] == b.metrics["deadlocks_detected"]
