"""Path simplification (planning.simplify), checked against shapely, not against the checker."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon, box

from _util import ellipse_polygons
from swarmnav.planning.maps import PolygonMap
from swarmnav.planning.motion import path_is_valid
from swarmnav.planning.prm import PRMPlanner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.problems import corridor_problem
from swarmnav.planning.simplify import PathSimplifier, centre_length, path_length, simplify_path
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import make_checker

N_GON = 256
#: Inscribed 256-gons are inside the ellipse by at most s (1 - cos(pi / 256)) < 3e-4 here.
TOL = 1e-3


def dense_states(space: EllipseStateSpace, path: np.ndarray, resolution: float) -> np.ndarray:
    """Every state along the path at ``resolution`` (vertices included), written out here."""
    out = [path[:1]]
    for a, b in itertools.pairwise(path):
        d = b - a
        d[2] = (d[2] + math.pi / 2) % math.pi - math.pi / 2
        n = max(1, math.ceil(float(space.distance(a, b)) / resolution))
        f = np.arange(1, n + 1) / n
        out.append(a + f[:, None] * d)
    return np.concatenate(out)


def ellipse_polys(c: np.ndarray) -> np.ndarray:
    return ellipse_polygons(c, N_GON)


def shapely_clearance(world: PolygonMap, space, path, resolution) -> tuple[float, bool]:
    """(min distance of the ellipses along the path to the obstacles, all inside bounds)."""
    polys = ellipse_polys(dense_states(space, path, resolution))
    frame = box(*world.bounds).buffer(TOL, join_style="mitre")
    inside = bool(shapely.within(polys, frame).all())
    if not world.obstacles:
        return math.inf, inside
    union = shapely.union_all([Polygon(v) for v in world.obstacles])
    return float(shapely.distance(polys, union).min()), inside


def assert_valid_by_shapely(world, space, path, resolution, margin=0.0):
    dist, inside = shapely_clearance(world, space, path, resolution)
    assert inside, "an ellipse leaves the world"
    assert dist >= margin - TOL, f"clearance {dist} below margin {margin}"


def assert_same_ends(a: np.ndarray, b: np.ndarray) -> None:
    assert np.array_equal(a[0], b[0])
    assert np.array_equal(a[-1, [0, 1, 3, 4]], b[-1, [0, 1, 3, 4]])
    assert abs(math.remainder(a[-1, 2] - b[-1, 2], math.pi)) < 1e-9


def assert_unwrapped(path: np.ndarray) -> None:
    assert np.all(np.abs(np.diff(path[:, 2])) <= math.pi / 2 + 1e-12)


def turning_angles(path: np.ndarray) -> np.ndarray:
    d = np.diff(path[:, :2], axis=0)
    d = d[np.hypot(*d.T) > 1e-9]
    ang = np.arctan2(d[:, 1], d[:, 0])
    return np.abs((np.diff(ang) + math.pi) % (2 * math.pi) - math.pi)


# -- setups -----------------------------------------------------------------------------------

OPEN = PolygonMap((0.0, 0.0, 20.0, 20.0), [])
BOXES = PolygonMap(
    (0.0, 0.0, 20.0, 12.0),
    [
        [(5, 0), (7, 0), (7, 7), (5, 7)],
        [(10, 5), (12, 5), (12, 12), (10, 12)],
        [(14.5, 1), (16, 1), (16, 5), (14.5, 5)],
    ],
)


def space_for(world: PolygonMap) -> EllipseStateSpace:
    return EllipseStateSpace(world.bounds, (0.4, 2.0), (0.4, 2.0), min_area=1.0)


@pytest.fixture(scope="module")
def corridor():
    return corridor_problem()


@pytest.fixture(scope="module")
def corridor_paths(corridor):
    paths = []
    for seed in (0, 1, 2):
        planner = PRMPlanner(
            corridor.space, corridor.checker, n_vertices=1500, seed=seed, time_limit=None,
            simplify=False,
        )  # fmt: skip
        res = planner.plan(corridor.problem)
        assert res.found
        paths.append(res.configurations)
    return paths


def zigzag(n: int = 9) -> np.ndarray:
    x = np.linspace(2.0, 18.0, n)
    y = np.where(np.arange(n) % 2 == 0, 8.0, 12.0)
    y[0] = y[-1] = 10.0
    th = np.linspace(0.0, 1.0, n) + np.where(np.arange(n) % 2 == 0, 0.0, 0.6)
    th[-1] = 1.0
    s = np.full(n, 1.2)
    t = np.full(n, 0.9)
    return np.column_stack((x, y, th, s, t))


# -- tests ------------------------------------------------------------------------------------


def test_open_space_zigzag_becomes_the_straight_line():
    space = space_for(OPEN)
    ck = make_checker(space, OPEN)
    path = zigzag()
    assert path_is_valid(space, ck, path, 0.05)
    res = simplify_path(space, ck, path, 0.05, seed=3)
    out = res.configurations
    assert_same_ends(out, path)
    assert_valid_by_shapely(OPEN, space, out, 0.05)
    straight = float(space.distance(path[0], path[-1]))
    assert res.length_before > 1.2 * straight
    assert res.length_after <= straight * 1.01
    assert res.centre_length_after <= 1.01 * float(np.hypot(*(path[-1, :2] - path[0, :2])))
    assert res.length_after == pytest.approx(path_length(space, out))
    assert res.centre_length_before == pytest.approx(centre_length(path))
    # The random reduce pass alone already drops vertices; the greedy pass joins the ends.
    sim = PathSimplifier(space, ck, 0.05, 0)
    assert len(sim.reduce_vertices(path)) == 2


def test_corridor_prm_paths_get_shorter_and_stay_valid(corridor, corridor_paths):
    c = corridor
    for k, path in enumerate(corridor_paths):
        res = simplify_path(c.space, c.checker, path, c.resolution, seed=k)
        out = res.configurations
        assert not res.fell_back
        assert_same_ends(out, path)
        assert out[-1, 2] == path[-1, 2] or abs(out[-1, 2] - path[-1, 2]) > 3.0  # exact or k pi
        assert_unwrapped(out)
        assert_valid_by_shapely(c.map, c.space, out, c.resolution)
        assert path_is_valid(c.space, c.checker, out, c.resolution)
        assert res.length_after <= res.length_before
        assert res.length_after == pytest.approx(path_length(c.space, out))
        # PRM paths wander: the centre must come close to the straight 24 m.
        assert res.centre_length_before > res.centre_length_after + 0.2
        assert res.centre_length_after < 24.3


def test_box_map_with_margin(rng):
    space = space_for(BOXES)
    margin = 0.15
    ck = make_checker(space, BOXES, margin)
    problem = PlanningProblem([2.0, 6.0, 0.3, 1.0, 1.0], [18.5, 8.0, 1.2, 1.0, 1.0])
    planner = PRMPlanner(space, ck, n_vertices=800, seed=4, time_limit=None, simplify=False)
    res0 = planner.plan(problem)
    assert res0.found
    path = res0.configurations
    res = simplify_path(space, ck, path, 0.05, seed=1)
    out = res.configurations
    assert_same_ends(out, path)
    assert_unwrapped(out)
    assert_valid_by_shapely(BOXES, space, out, 0.05, margin)
    assert res.length_after < 0.95 * res.length_before
    # Each of the three operations on its own keeps validity and never lengthens.
    sim = PathSimplifier(space, ck, 0.05, 7)
    for op in (sim.reduce_vertices, sim.shortcut, sim.smooth):
        o = op(path)
        assert_same_ends(o, path)
        assert path_length(space, o) <= path_length(space, path) + 1e-9
        assert_valid_by_shapely(BOXES, space, o, 0.05, margin)


CORNER = PolygonMap((0.0, 0.0, 14.0, 14.0), [[(4, 0), (8, 0), (8, 8), (4, 8)]])
CORNER_PATH = np.array(
    [[2.0, 2.0, 0.0, 1.2, 0.8], [2.0, 11.0, 0.0, 1.2, 0.8], [10.0, 11.0, 0.0, 1.2, 0.8],
     [10.0, 2.0, 0.0, 1.2, 0.8]]
)  # fmt: skip


def test_smoothing_rounds_corners_and_stays_valid():
    space = space_for(CORNER)
    ck = make_checker(space, CORNER)
    sim = PathSimplifier(space, ck, 0.05, 0)
    assert turning_angles(CORNER_PATH).max() == pytest.approx(math.pi / 2)
    out = sim.smooth(CORNER_PATH, iterations=4)
    assert len(out) > len(CORNER_PATH)
    assert_same_ends(out, CORNER_PATH)
    assert_valid_by_shapely(CORNER, space, out, 0.05)
    assert turning_angles(out).max() < 0.6 * (math.pi / 2)
    assert path_length(space, out) < path_length(space, CORNER_PATH)
    # The whole pipeline also ends smooth and valid.
    res = sim.simplify(CORNER_PATH)
    assert turning_angles(res.configurations).max() < math.pi / 2
    assert_valid_by_shapely(CORNER, space, res.configurations, 0.05)


def test_deterministic_for_a_seed(corridor, corridor_paths):
    c = corridor
    path = corridor_paths[1]
    a = simplify_path(c.space, c.checker, path, c.resolution, seed=5)
    b = simplify_path(c.space, c.checker, path, c.resolution, seed=5)
    assert np.array_equal(a.configurations, b.configurations)
    assert a.rounds == b.rounds and a.length_after == b.length_after
    rng = np.random.default_rng(5)
    d = PathSimplifier(c.space, c.checker, c.resolution, rng).simplify(path)
    assert np.array_equal(a.configurations, d.configurations)


# A wide world with a low box: the straight line passes 0.5 above it, the zig-zag far above.
WIDE = PolygonMap((0.0, 0.0, 20.0, 10.0), [[(8, 0), (12, 0), (12, 3), (8, 3)]])
WIDE_PATH = np.array(
    [[3.0, 4.5, 0.0, 1.0, 1.0], [6.0, 7.5, 0.0, 1.0, 1.0], [10.0, 7.0, 0.0, 1.0, 1.0],
     [14.0, 7.5, 0.0, 1.0, 1.0], [17.0, 4.5, 0.0, 1.0, 1.0]]
)  # fmt: skip


def test_prefer_keeps_clearance_where_space_allows():
    space = space_for(WIDE)
    ck = make_checker(space, WIDE)
    prefer = make_checker(space, WIDE, 1.2)
    assert shapely_clearance(WIDE, space, WIDE_PATH, 0.05)[0] > 2.0
    assert path_is_valid(space, prefer, WIDE_PATH, 0.05)  # it has the preferred clearance
    plain = simplify_path(space, ck, WIDE_PATH, 0.05, seed=0)
    kept = simplify_path(space, ck, WIDE_PATH, 0.05, seed=0, prefer=prefer)
    d_plain = shapely_clearance(WIDE, space, plain.configurations, 0.05)[0]
    d_kept = shapely_clearance(WIDE, space, kept.configurations, 0.05)[0]
    assert d_plain < 0.8  # the exact checker lets the straight line pass close
    assert d_kept >= 1.2 - TOL
    assert kept.length_after < 0.97 * kept.length_before  # still shortened
    assert plain.length_after < kept.length_after
    assert_valid_by_shapely(WIDE, space, kept.configurations, 0.05)


def test_prefer_in_a_narrow_place_defers_to_the_checker(corridor, corridor_paths):
    # The corridor's gap never has a 0.6 clearance: there the exact checker decides, so the
    # path still gets much shorter and stays valid.
    c = corridor
    prefer = make_checker(c.space, c.map, 0.6)
    path = corridor_paths[0]
    assert not path_is_valid(c.space, prefer, path, c.resolution)
    res = simplify_path(c.space, c.checker, path, c.resolution, seed=0, prefer=prefer)
    assert_valid_by_shapely(c.map, c.space, res.configurations, c.resolution)
    assert res.centre_length_after < res.centre_length_before - 1.0


def test_straight_two_vertex_path_is_unchanged():
    space = space_for(OPEN)
    ck = make_checker(space, OPEN)
    path = np.array([[3.0, 3.0, 0.2, 1.0, 1.5], [15.0, 12.0, -1.0, 1.5, 1.0]])
    res = simplify_path(space, ck, path, 0.05)
    assert np.array_equal(res.configurations, path)
    assert res.length_after == res.length_before
    sim = PathSimplifier(space, ck, 0.05, 0)
    for op in (sim.reduce_vertices, sim.shortcut, sim.smooth):
        assert np.array_equal(op(path), path)


def test_invalid_input_raises(corridor):
    c = corridor
    straight = np.stack((c.problem.start, c.problem.goal))  # through the wall
    with pytest.raises(ValueError, match="motion from vertex 0 to 1"):
        simplify_path(c.space, c.checker, straight, c.resolution)
    bad_vertex = np.stack((c.problem.start, [15.0, 3.0, 0.0, 1.6, 1.6], c.problem.goal))
    with pytest.raises(ValueError, match="vertex 1 is not a valid"):
        PathSimplifier(c.space, c.checker, c.resolution).shortcut(bad_vertex)


def test_time_limit_zero_returns_the_input(corridor, corridor_paths):
    c = corridor
    path = corridor_paths[2]
    res = simplify_path(c.space, c.checker, path, c.resolution, time_limit=0.0)
    assert res.timed_out and res.rounds == 0
    assert np.array_equal(res.configurations, path)
