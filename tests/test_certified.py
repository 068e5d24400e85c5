"""Certified motions: the margin holds at every state along a path, not only at checked ones.

The bound behind the certificate is checked against shapely's Hausdorff distance; motions and
whole planned paths (generated maps of each kind, real map_server maps, the waypoints a group
follows) are checked against an independent dense test (``_dense``: states 2 mm and 0.002 rad
apart, each ellipse an inscribed 256-gon, shapely distances).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from _dense import margin_violations
from _util import ellipse_polygons
from swarmnav.planning.group_paths import densify
from swarmnav.planning.map_bench import MapBenchSetup, _planner, load_bench_map
from swarmnav.planning.maps import PolygonMap, load_occupancy_grid
from swarmnav.planning.motion import check_motions, motion_rates, path_is_valid
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import make_checker

MAPS = Path(__file__).parent / "data" / "maps"
REAL_MAPS = ("depot", "tb3_world", "small_house")

config = st.tuples(
    st.floats(-5, 5), st.floats(-5, 5), st.floats(-3.2, 3.2), st.floats(0.1, 3), st.floats(0.1, 3)
)


@settings(max_examples=80, deadline=None)
@given(config, config, st.floats(0, 1), st.floats(0, 1))
def test_no_point_of_the_ellipse_moves_faster_than_the_bound(a, b, f1, f2):
    space = EllipseStateSpace((-10, -10, 10, 10), (0.1, 3), (0.1, 3))
    a, b = np.array(a), np.array(b)
    d = space.difference(a, b)
    rate = motion_rates(a[None], d[None])[0]
    s1, s2 = a + f1 * d, a + f2 * d
    p1, p2 = ellipse_polygons(np.stack((s1, s2)), 256)
    # Hausdorff distance of the filled ellipses (their 256-gons): within the bound.
    assert shapely.hausdorff_distance(p1, p2, densify=0.05) <= rate * abs(f2 - f1) + 1e-6
    # And point by point, the same parameter on both boundaries.
    phi = np.linspace(0, 2 * math.pi, 64)

    def points(c):
        co, si = math.cos(c[2]), math.sin(c[2])
        ex, ey = c[3] * np.cos(phi), c[4] * np.sin(phi)
        return np.stack((c[0] + co * ex - si * ey, c[1] + si * ex + co * ey), axis=1)

    moved = np.hypot(*(points(s2) - points(s1)).T).max()
    assert moved <= rate * abs(f2 - f1) * (1 + 1e-9) + 1e-12


BOX = PolygonMap((0, 0, 10, 10), [np.array([[4.0, 4.0], [6.0, 4.0], [6.0, 6.0], [4.0, 6.0]])])
SPACE = EllipseStateSpace((0, 0, 10, 10), (0.2, 2.5), (0.2, 2.5))


def test_a_motion_that_dips_between_checked_states_is_refused():
    # A coarse resolution checks one state between the ends, clear of the box: the sampled
    # test lets the motion through, the certificate halves until it finds the breach.
    world = PolygonMap((0, 0, 10, 10), [np.array([[6.5, 4.0], [7.5, 4.0], [7.5, 6.0], [6.5, 6.0]])])
    ck = make_checker(SPACE, world, 0.2)
    a = np.array([[1.0, 6.6, 0.0, 0.5, 0.5]])
    b = np.array([[9.0, 6.6, 0.0, 0.5, 0.5]])
    assert ck.is_valid(np.vstack((a, b))).all()
    assert margin_violations(world, np.vstack((a, b)), 0.2)[0] > 0
    assert check_motions(SPACE, ck, a, b, 4.1, sampled=True)[0]
    assert not check_motions(SPACE, ck, a, b, 4.1)[0]
    # A long thin ellipse turning through the vertical above the box: its ends keep the
    # margin, its lowest point dips into it on the way.
    tall = PolygonMap((0, 0, 10, 12), BOX.obstacles)
    space = EllipseStateSpace(tall.bounds, (0.2, 2.5), (0.2, 2.5))
    ck = make_checker(space, tall, 0.2)
    c = np.array([[5.0, 8.4, -1.2, 2.3, 0.3]])
    e = np.array([[5.0, 8.4, -1.94, 2.3, 0.3]])
    assert ck.is_valid(np.vstack((c, e))).all()
    assert margin_violations(tall, np.vstack((c, e)), 0.2)[0] > 0
    assert check_motions(space, ck, c, e, 10.0, sampled=True)[0]
    assert not check_motions(space, ck, c, e, 10.0)[0]


def _moved(c: np.ndarray, dx: float, dy: float = 0.0) -> np.ndarray:
    return c + np.array([[dx, dy, 0.0, 0.0, 0.0]])


def test_the_certificate_covers_the_ends_and_leaves_the_margins_edge():
    ck = make_checker(SPACE, BOX, 0.2)
    # Exactly on the margin's edge (0.2 from the box's left side): leaving it is certified,
    # going towards the box is refused, whatever the resolution.
    edge = np.array([[3.3, 5.0, 0.0, 0.5, 0.5]])
    assert ck.is_valid(edge)[0]
    away, towards = _moved(edge, -2.0), _moved(edge, 0.05)
    for res in (0.05, 1.0):
        assert check_motions(SPACE, ck, edge, away, res)[0]
        assert check_motions(SPACE, ck, away, edge, res)[0]
        assert not check_motions(SPACE, ck, edge, towards, res)[0]
    # An end inside the margin is not assumed valid any more.
    inside = _moved(edge, 0.1)
    assert not ck.is_valid(inside)[0]
    assert not check_motions(SPACE, ck, away, inside, 0.05)[0]
    # A motion grazing the margin along its length (1 mm off) is refused, not crawled along.
    graze = np.array([[1.0, 6.701, 0.0, 0.5, 0.5]]), np.array([[9.0, 6.701, 0.0, 0.5, 0.5]])
    assert not check_motions(SPACE, ck, *graze, 0.05)[0]
    assert check_motions(SPACE, ck, _moved(graze[0], 0.0, 0.05), _moved(graze[1], 0.0, 0.05),
                         0.05)[0]  # fmt: skip


def test_certified_random_motions_pass_the_dense_check():
    world = load_bench_map("office", 0)
    setup = MapBenchSetup(world, 8, 0.1)
    rng = np.random.default_rng(3)
    a = setup.space.sample(rng, 20_000)
    b = a + rng.normal(0.0, [0.6, 0.6, 0.6, 0.1, 0.1], a.shape)
    b[:, 3:] = np.clip(b[:, 3:], *setup.space.s_bounds)
    ends = setup.checker.is_valid(a) & setup.checker.is_valid(b)
    a, b = a[ends], b[ends]
    ok = check_motions(setup.space, setup.checker, a, b, 0.05)
    assert 50 < ok.sum() < len(ok)
    for i in np.flatnonzero(ok)[:60]:
        assert margin_violations(world, np.vstack((a[i], b[i])), setup.margin)[0] == 0


def _paths(world, pairs: int, seed: int = 0):
    setup = MapBenchSetup(world, 12, 0.037)
    out = []
    for i, problem in enumerate(setup.pairs(pairs, seed)):
        # (A clock generous enough for a cold cache on a busy machine: compiling counts.)
        res = _planner("prm", setup, 120.0, seed + i).plan(problem)
        assert res.found, res.message
        out.append(np.asarray(res.configurations))
    return setup, out


def assert_on_motions(space, path: np.ndarray, wps: np.ndarray) -> None:
    """Every waypoint is a state of the path's straight motions, in order (theta modulo pi)."""
    seg = 0
    for w in wps:
        while True:
            a, d = path[seg], space.difference(path[seg], path[seg + 1])
            j = int(np.argmax(np.abs(d)))
            f = (w[j] - a[j]) / d[j] if d[j] else 0.0
            e = w - (a + f * d)
            e[2] = math.remainder(e[2], math.pi)
            if -1e-9 <= f <= 1 + 1e-9 and np.abs(e).max() < 1e-9:
                break
            seg += 1
            assert seg < len(path) - 1, f"waypoint {w} is on no motion of the path"


def _assert_dense_clean(world, setup, paths) -> int:
    checked = 0
    for c in paths:
        assert path_is_valid(setup.space, setup.checker, c, setup.planning.resolution)
        bad, n, worst = margin_violations(world, c, setup.margin)
        assert bad == 0, f"{bad} of {n} states inside the margin, {worst * 1e3:.3f} mm deep"
        # The waypoints the group follows are states of the same certified motions (so the
        # motions between them are parts of those: the same states), and keep the margin.
        wps = densify(c, setup.planning.waypoint_spacing)
        assert_on_motions(setup.space, c, wps)
        assert margin_violations(world, wps, setup.margin, step=0.01)[0] == 0
        checked += n
    return checked


@pytest.mark.parametrize("kind", ["office", "warehouse", "pillars"])
def test_planned_paths_keep_the_margin_at_every_state(kind):
    world = load_bench_map(kind, 2)
    setup, paths = _paths(world, 2)
    assert _assert_dense_clean(world, setup, paths) > 10_000


@pytest.mark.parametrize("name", REAL_MAPS)
def test_paths_on_real_maps_keep_the_margin_at_every_state(name):
    world = load_occupancy_grid(MAPS / f"{name}.yaml")
    setup, paths = _paths(world, 2)
    assert _assert_dense_clean(world, setup, paths) > 1_000


@pytest.mark.acceptance
@pytest.mark.parametrize("map_seed", [0, 1, 2])
@pytest.mark.parametrize("kind", ["office", "warehouse", "pillars"])
def test_twenty_paths_a_map_keep_the_margin(kind, map_seed):
    world = load_bench_map(kind, map_seed)
    setup, paths = _paths(world, 20)
    _assert_dense_clean(world, setup, paths)


@pytest.mark.acceptance
@pytest.mark.parametrize("name", REAL_MAPS)
def test_ten_paths_a_real_map_keep_the_margin(name):
    world = load_occupancy_grid(MAPS / f"{name}.yaml")
    setup, paths = _paths(world, 10)
    _assert_dense_clean(world, setup, paths)
