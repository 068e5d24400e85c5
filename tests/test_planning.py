"""State space, validity, PRM + A*, roadmap persistence, the corridor, OMPL, plots, bench."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from swarmnav.geometry.obstacles import (
    ellipse_grid_collide,
    ellipse_polygons_collide,
    inside_bounds,
)
from swarmnav.planning.graph import astar, csr_from_edges
from swarmnav.planning.maps import PolygonMap, bundled_map_path, load_occupancy_grid
from swarmnav.planning.motion import check_motions, motion_states, path_is_valid
from swarmnav.planning.prm import PRMPlanner, Roadmap
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.problems import corridor_problem
from swarmnav.planning.sampling import PassageSampler
from swarmnav.planning.space import EllipseStateSpace, unwrap_thetas
from swarmnav.planning.validity import (
    GridValidityChecker,
    PolygonValidityChecker,
    ValidityChecker,
    make_checker,
)

SPACE = EllipseStateSpace((0, 0, 10, 8), (0.3, 2.0), (0.2, 1.5), min_area=0.5, weights=(1, 2, 0.5))


def random_pairs(rng, n):
    a = SPACE.sample(rng, n)
    b = SPACE.sample(rng, n)
    a[:, 2] = rng.uniform(-10, 10, n)  # thetas outside the canonical range too
    return a, b


# -- the state space ------------------------------------------------------------------------


def test_metric_matches_brute_force_over_pi_shifts():
    rng = np.random.default_rng(0)
    a, b = random_pairs(rng, 2000)
    wp, wa, ws = SPACE.weights
    best = np.full(len(a), np.inf)
    for k in range(-6, 7):  # the angle difference modulo pi, by brute force
        dth = b[:, 2] + k * math.pi - a[:, 2]
        d = np.sqrt(
            wp**2 * ((b[:, 0] - a[:, 0]) ** 2 + (b[:, 1] - a[:, 1]) ** 2)
            + wa**2 * dth**2
            + ws**2 * ((b[:, 3] - a[:, 3]) ** 2 + (b[:, 4] - a[:, 4]) ** 2)
        )
        best = np.minimum(best, d)
    assert np.allclose(SPACE.distance(a, b), best, rtol=1e-12, atol=1e-12)
    assert np.allclose(SPACE.distance(a, b), SPACE.distance(b, a))
    shifted = a.copy()
    shifted[:, 2] += math.pi
    assert np.allclose(SPACE.distance(a, shifted), 0.0, atol=1e-12)


def test_interpolation_endpoints_and_shortest_turn():
    rng = np.random.default_rng(1)
    a, b = random_pairs(rng, 500)
    f = np.array([0.0, 0.25, 0.5, 1.0])
    path = SPACE.interpolate(a, b, f)
    assert path.shape == (500, 4, 5)
    assert np.array_equal(path[:, 0], a)
    assert np.allclose(path[:, -1][:, [0, 1, 3, 4]], b[:, [0, 1, 3, 4]])
    assert np.allclose(SPACE.distance(path[:, -1], b), 0.0, atol=1e-12)  # theta equal mod pi
    assert np.all(np.abs(path[:, -1, 2] - a[:, 2]) <= math.pi / 2 + 1e-12)
    # Along the straight motion, the distance from a grows linearly.
    d_ab = SPACE.distance(a, b)
    for i, fi in enumerate(f):
        assert np.allclose(SPACE.distance(a, path[:, i]), fi * d_ab, atol=1e-9)
    # Theta goes the short way across +-pi/2: 1.5 -> -1.5 turns by +0.14, not by -3.
    mid = SPACE.interpolate([1, 1, 1.5, 1, 1], [1, 1, -1.5, 1, 1], [0.5])[0]
    assert mid[2] == pytest.approx(1.5 + 0.5 * (math.pi - 3.0))


def test_embedding_bounds_the_metric():
    rng = np.random.default_rng(2)
    a, b = random_pairs(rng, 2000)
    chord = np.linalg.norm(SPACE.embed(a) - SPACE.embed(b), axis=1)
    d = SPACE.distance(a, b)
    assert np.all(chord <= d + 1e-9)
    assert np.all(chord >= 2 / math.pi * d - 1e-9)


def test_shape_constraint_and_sampling():
    rng = np.random.default_rng(3)
    c = SPACE.sample(rng, 5000)
    assert np.all((c[:, 0] >= 0) & (c[:, 0] <= 10) & (c[:, 1] >= 0) & (c[:, 1] <= 8))
    assert np.all((c[:, 2] >= -math.pi / 2) & (c[:, 2] < math.pi / 2))
    ok = SPACE.satisfies_shape(c)
    expect = (math.pi * c[:, 3] * c[:, 4] >= 0.5) & (c[:, 3] <= 2.0) & (c[:, 4] >= 0.2)
    assert np.array_equal(ok, expect)
    assert not SPACE.satisfies_shape([[1, 1, 0, 2.5, 1.0], [1, 1, 0, 1, np.nan]]).any()
    again = SPACE.sample(np.random.default_rng(9), 7)
    assert np.array_equal(SPACE.sample(np.random.default_rng(9), 7), again)
    with pytest.raises(ValueError):
        EllipseStateSpace((0, 0, 1, 1), (0.5, 1), (0.5, 1), min_area=10.0)


def test_unwrap_thetas_keeps_the_ellipses():
    c = np.array([[0, 0, 1.5, 1, 1], [1, 0, -1.5, 1, 1], [2, 0, 1.4, 1, 1]], dtype=float)
    u = unwrap_thetas(c)
    assert u[0, 2] == 1.5 and np.all(np.abs(np.diff(u[:, 2])) <= math.pi / 2)
    assert np.allclose(SPACE.distance(u, c), 0.0, atol=1e-12)


# -- validity -------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def corridor():
    setup = corridor_problem()
    setup.checker.is_valid(setup.space.sample(np.random.default_rng(0), 4))  # numba warm-up
    return setup


def test_checkers_scalar_and_batch_agree(corridor):
    grid = load_occupancy_grid(bundled_map_path())
    space = EllipseStateSpace(grid.bounds, (0.3, 2.0), (0.3, 2.0), min_area=1.0)
    rng = np.random.default_rng(4)
    for checker in (
        corridor.checker,
        PolygonValidityChecker(corridor.space, corridor.map, margin=0.2),
        GridValidityChecker(space, grid),
        GridValidityChecker(space, grid, margin=0.1),
    ):
        assert isinstance(checker, ValidityChecker)
        sp = checker.space
        c = sp.sample(rng, 3000)
        batch = checker.is_valid(c)
        assert batch.any() and (~batch).any()
        one = np.array([checker.is_valid_one(*row) for row in c.tolist()])
        assert np.array_equal(batch, one)
        # ... and the composition of the public geometry tests.
        m = checker.margin
        if isinstance(checker, PolygonValidityChecker):
            hit = ellipse_polygons_collide(c, checker.map.obstacles, margin=m)
        else:
            g = checker.map
            hit = ellipse_grid_collide(c, g.occupied, g.origin, g.resolution, margin=m)
        ref = sp.satisfies_shape(c) & inside_bounds(c, checker.map.bounds, m) & ~hit
        assert np.array_equal(batch, ref)
        # Every valid configuration satisfies the shape bound and stays inside the world.
        assert sp.satisfies_shape(c[batch]).all()


def test_checker_rejects_obstacle_area_and_bounds(corridor):
    ck = corridor.checker
    cases = {
        "start circle": ([3, 8, 0, 1.6, 1.6], True),
        "circle in the gap": ([15, 8, 0, 1.6, 1.6], False),
        "stretched in the gap": ([15, 8, 0, 2.8, 0.75], True),
        "stretched across the gap": ([15, 8, math.pi / 2, 2.8, 0.75], False),
        "too small": ([15, 8, 0, 2.0, 0.75], False),  # area 4.7 < 6.43
        "outside the world": ([1.0, 8, 0, 1.6, 1.6], False),
    }
    got = ck.is_valid(np.array([c for c, _ in cases.values()], dtype=float))
    assert dict(zip(cases, got.tolist(), strict=True)) == {k: v for k, (_, v) in cases.items()}


def test_motion_checks(corridor):
    sp, ck = corridor.space, corridor.checker
    a = np.array([[5, 8, 0, 1.6, 1.6], [5, 3, 0, 1.6, 1.6], [12, 8, 0, 2.8, 0.75]])
    b = np.array([[25, 8, 0, 1.6, 1.6], [10, 3, 0, 1.6, 1.6], [18, 8, 0, 2.8, 0.75]])
    ok = check_motions(sp, ck, a, b, 0.05)
    assert ok.tolist() == [False, True, True]
    states, owner = motion_states(sp, a, b, 0.05)
    n = np.ceil(sp.distance(a, b) / 0.05).astype(int)
    assert np.array_equal(np.bincount(owner), n - 1)
    steps = sp.distance(states[owner == 0][1:], states[owner == 0][:-1])
    assert np.all(steps <= 0.05 + 1e-12)
    # Chunking does not change the answer.
    assert np.array_equal(check_motions(sp, ck, a, b, 0.05, chunk_states=7), ok)


# -- graph search ---------------------------------------------------------------------------


def test_astar_small_graph():
    edges = np.array([[0, 1], [1, 2], [0, 2], [2, 3], [4, 5]])
    w = np.array([1.0, 1.0, 3.0, 1.0, 1.0])
    indptr, idx, ww = csr_from_edges(6, edges, w)
    path, cost = astar(indptr, idx, ww, np.zeros(6), 0, 3)
    assert path == [0, 1, 2, 3] and cost == 3.0
    assert astar(indptr, idx, ww, np.zeros(6), 0, 5) == ([], math.inf)
    assert astar(indptr, idx, ww, np.zeros(6), 2, 2) == ([2], 0.0)


def test_astar_matches_dijkstra_on_a_roadmap(corridor):
    planner = PRMPlanner(corridor.space, corridor.checker, n_vertices=800, k=8, seed=5)
    rm = planner.build()
    indptr, idx, w = rm.csr()
    graph = csr_matrix((w, idx, indptr), shape=(rm.n_vertices, rm.n_vertices))
    rng = np.random.default_rng(6)
    sources = rng.integers(0, rm.n_vertices, 15)
    dist = dijkstra(graph, directed=True, indices=sources)
    reached = 0
    for row, s in enumerate(sources):
        for t in rng.integers(0, rm.n_vertices, 6):
            h = corridor.space.distance(rm.vertices, rm.vertices[t])
            path, cost = astar(indptr, idx, w, h, int(s), int(t))
            assert cost == pytest.approx(dist[row, t], rel=1e-9) or (
                math.isinf(cost) and math.isinf(dist[row, t])
            )
            if path:
                reached += 1
                assert path[0] == s and path[-1] == t
                lengths = corridor.space.distance(rm.vertices[path[:-1]], rm.vertices[path[1:]])
                assert lengths.sum() == pytest.approx(cost, rel=1e-9)
    assert reached > 20


# -- PRM ------------------------------------------------------------------------------------


def test_prm_is_reproducible_and_roadmap_round_trips(corridor, tmp_path: Path):
    kw = dict(n_vertices=1500, k=10, resolution=corridor.resolution)
    p1 = PRMPlanner(corridor.space, corridor.checker, seed=11, **kw)
    p2 = PRMPlanner(corridor.space, corridor.checker, seed=11, **kw)
    rm1, rm2 = p1.build(), p2.build()
    assert np.array_equal(rm1.vertices, rm2.vertices) and np.array_equal(rm1.edges, rm2.edges)
    other = PRMPlanner(corridor.space, corridor.checker, seed=12, **kw).build()
    assert not np.array_equal(other.vertices, rm1.vertices)
    # Edges are unique, i < j, valid lengths.
    assert np.all(rm1.edges[:, 0] < rm1.edges[:, 1])
    assert len(np.unique(rm1.edges, axis=0)) == rm1.n_edges
    ends = rm1.vertices[rm1.edges]
    assert np.allclose(rm1.lengths, corridor.space.distance(ends[:, 0], ends[:, 1]))
    res1 = p1.query(corridor.problem)
    path = tmp_path / "roadmap.npz"
    rm1.save(path)
    loaded = Roadmap.load(path)
    assert np.array_equal(loaded.vertices, rm1.vertices)
    assert np.array_equal(loaded.edges, rm1.edges)
    assert loaded.k == 10 and loaded.seed == 11 and loaded.space == corridor.space.to_dict()
    fresh = PRMPlanner(corridor.space, corridor.checker, seed=99, **kw)
    res2 = fresh.query(corridor.problem, loaded)
    assert res1.found and res2.found
    assert np.array_equal(res1.configurations, res2.configurations)
    assert res1.length == res2.length
    # Many queries on one roadmap.
    q = PlanningProblem([5, 3, 0.3, 1.5, 1.5], [25, 12, -1.0, 1.5, 1.5])
    assert fresh.query(q, loaded).found


def test_plan_result_shape_and_json(corridor):
    planner = PRMPlanner(corridor.space, corridor.checker, n_vertices=1500, seed=1)
    res = planner.plan(corridor.problem)
    assert res.found
    c = res.configurations
    assert np.array_equal(c[0], corridor.problem.start)
    assert np.allclose(c[-1][[0, 1, 3, 4]], corridor.problem.goal[[0, 1, 3, 4]])
    assert corridor.space.distance(c[-1], corridor.problem.goal) == pytest.approx(0, abs=1e-12)
    assert res.length == pytest.approx(corridor.space.distance(c[:-1], c[1:]).sum())
    d = json.loads(json.dumps(res.to_json_dict()))
    # The roadmap grew in batches (2 + 500 + ...) only until start and goal connected.
    assert d["found"] and 2 < d["roadmap_vertices"] <= 1502
    assert d["roadmap_vertices"] == planner.roadmap.n_vertices
    assert len(d["configurations"]) == len(c)
    assert 0 < d["first_solution_s"] <= d["planning_time_s"]
    assert d["centre_length_after"] <= d["centre_length_before"]


def test_no_path_and_invalid_queries_do_not_hang():
    # The goal is boxed in by a closed ring of walls.
    walls = [
        [(20, 2), (30, 2), (30, 3), (20, 3)],
        [(20, 13), (30, 13), (30, 14), (20, 14)],
        [(20, 3), (21, 3), (21, 13), (20, 13)],
    ]
    world = PolygonMap((0, 0, 30, 16), walls)
    space = EllipseStateSpace(world.bounds, (0.5, 2), (0.5, 2), min_area=1.0)
    ck = make_checker(space, world)
    planner = PRMPlanner(space, ck, n_vertices=600, k=8, seed=0)
    res = planner.plan(PlanningProblem([5, 8, 0, 1, 1], [26, 8, 0, 1, 1]))
    assert not res.found and res.configurations.shape == (0, 5)
    assert math.isinf(res.length) and res.first_solution_s is None
    # The roadmap grew to its bound; the message says so and where the goal stands.
    assert res.roadmap_vertices == 602 and "largest roadmap allowed (600" in res.message
    assert "different components" in res.message
    # With a time limit instead, the reason is the time.
    timed = PRMPlanner(space, ck, n_vertices=10**6, k=8, seed=0, time_limit=0.3)
    out = timed.plan(PlanningProblem([5, 8, 0, 1, 1], [26, 8, 0, 1, 1]))
    assert not out.found and "time limit of 0.3 s" in out.message
    bad = planner.query(PlanningProblem([20.5, 8, 0, 1, 1], [26, 8, 0, 1, 1]))
    assert not bad.found and "start" in bad.message
    # A world with no free configuration at all: bounded sampling, empty roadmap.
    full = PolygonMap((0, 0, 10, 10), [[(0, 0), (10, 0), (10, 10), (0, 10)]])
    sp2 = EllipseStateSpace(full.bounds, (0.5, 1), (0.5, 1))
    p = PRMPlanner(sp2, make_checker(sp2, full), n_vertices=100, seed=0, max_samples=20_000)
    rm = p.build()
    # The free-space sampler knows that no centre can be valid: nothing is even drawn.
    assert rm.n_vertices == 0 and rm.samples_drawn == 0
    assert not p.query(PlanningProblem([5, 5, 0, 1, 1], [6, 6, 0, 1, 1])).found
    # Only the world's edge is free: uniform draws, bounded by max_samples.
    sp3 = EllipseStateSpace((0, 0, 10, 10), (0.5, 1), (0.5, 1))
    p = PRMPlanner(sp3, make_checker(sp3, full), n_vertices=100, seed=0, max_samples=20_000)
    p.world = None
    rm = p.build()
    assert rm.n_vertices == 0 and rm.samples_drawn == 20_000


def test_passage_sampler_finds_the_gap(corridor):
    ps = PassageSampler(corridor.space, corridor.map)
    assert len(ps) > 0
    assert np.all(np.abs(ps.points[:, 0] - 15.0) < 1.5)
    assert np.all(np.abs(ps.points[:, 1] - 8.0) < 0.3)
    cand = ps.sample(np.random.default_rng(0), 2000)
    ok = corridor.checker.is_valid(cand)
    # A good share of its proposals is valid, and they straddle the wall.
    assert ok.mean() > 0.1
    v = cand[ok]
    assert np.mean(np.abs(v[:, 0] - 15.0) < v[:, 3]) > 0.5


def test_corridor_ten_seeds(corridor):
    sp, ck, res_ = corridor.space, corridor.checker, corridor.resolution
    for seed in range(10):
        planner = PRMPlanner(sp, ck, n_vertices=3000, k=10, resolution=res_, seed=seed)
        res = planner.plan(corridor.problem)
        assert res.found, (seed, res.message)
        c = res.configurations
        assert path_is_valid(sp, ck, c, res_), seed
        # Every state along the path at the planner's resolution: collision-free and area-ok.
        states, _ = motion_states(sp, c[:-1], c[1:], res_)
        every = np.concatenate((c, states))
        assert ck.is_valid(every).all()
        assert np.all(math.pi * every[:, 3] * every[:, 4] >= sp.min_area)
        # It really had to squeeze: somewhere along the path the ellipse is thinner than the gap.
        assert np.min(np.minimum(every[:, 3], every[:, 4])) < 0.9


def test_rooms_grid_plan():
    grid = load_occupancy_grid(bundled_map_path())
    space = EllipseStateSpace(grid.bounds, (0.4, 2.0), (0.4, 2.0), min_area=math.pi * 0.72**2)
    ck = make_checker(space, grid, margin=0.1)
    planner = PRMPlanner(space, ck, n_vertices=3000, k=10, seed=0)
    res = planner.plan(PlanningProblem([2.5, 2.5, 0, 1, 1], [17, 10, 0, 1, 1]))
    assert res.found
    assert path_is_valid(space, ck, res.configurations, planner.resolution)


# -- OMPL -----------------------------------------------------------------------------------


def test_ompl_rrtconnect_path_is_valid(corridor):
    pytest.importorskip("ompl")
    from swarmnav.planning.ompl_backend import plan_with_ompl

    # The corridor with a wide gap: easy for RRTConnect.
    setup = corridor_problem(gap=6.0)
    res = plan_with_ompl(
        setup.space, setup.checker, setup.problem, "RRTConnect", time_limit=10.0, seed=0
    )
    assert res.found, res.message
    assert res.extra["ompl_exact"] and res.planner == "ompl-RRTConnect"
    c = res.configurations
    assert np.array_equal(c[0], setup.problem.start)
    assert setup.space.distance(c[-1], setup.problem.goal) < 1e-6
    # Every state of the path, interpolated at the resolution, passes the project's checker.
    states, _ = motion_states(setup.space, c[:-1], c[1:], setup.resolution)
    assert setup.checker.is_valid(np.concatenate((c, states))).all()
    assert np.all(np.abs(np.diff(c[:, 2])) < math.pi / 2)


def test_ompl_unknown_planner(corridor):
    pytest.importorskip("ompl")
    from swarmnav.planning.ompl_backend import plan_with_ompl

    with pytest.raises(ValueError, match="unknown OMPL planner"):
        plan_with_ompl(corridor.space, corridor.checker, corridor.problem, "Nope")


# -- plot and bench -------------------------------------------------------------------------


def test_plot_plan_writes_png(corridor, tmp_path: Path):
    from swarmnav.viz.plan_plot import plot_plan

    planner = PRMPlanner(corridor.space, corridor.checker, n_vertices=1000, seed=2)
    res = planner.plan(corridor.problem)
    out = plot_plan(corridor.map, planner.roadmap, res, tmp_path / "plan.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    grid = load_occupancy_grid(bundled_map_path())
    plot_plan(grid, None, None, tmp_path / "grid.png")
    assert (tmp_path / "grid.png").stat().st_size > 1000


def test_bench_rows():
    from swarmnav.planning.bench import bench_plan

    # OMPL's roadmap is grown until it holds 50 vertices, however long that takes here: what
    # is checked does not depend on the machine's speed.
    rows = bench_plan(vertices=(400,), k=8, ompl_seconds=0.05, ompl_min_vertices=50)
    assert rows[0]["planner"] == "swarmnav-PRM" and rows[0]["vertices"] == 400
    assert rows[0]["edges"] > 0 and "vertices_per_s" in rows[0]
    if len(rows) > 1 and "skipped" not in rows[1]:
        assert rows[1]["vertices"] >= 50 and "vertices_per_s_ratio" in rows[2]


def test_ompl_seed_repeats_rrtconnect():
    pytest.importorskip("ompl")
    from swarmnav.planning.ompl_backend import plan_with_ompl

    grid = load_occupancy_grid(bundled_map_path())
    space = EllipseStateSpace(grid.bounds, (0.4, 2.0), (0.4, 2.0), min_area=math.pi * 0.72**2)
    ck = make_checker(space, grid)
    problem = PlanningProblem([2.5, 2.5, 0, 1, 1], [17, 10, 0, 1, 1])
    runs = [plan_with_ompl(space, ck, problem, "RRTConnect", 10.0, seed=s) for s in (3, 3, 4)]
    assert all(r.found for r in runs)
    assert np.array_equal(runs[0].configurations, runs[1].configurations)
    assert not np.array_equal(runs[0].configurations, runs[2].configurations)


class _Clock:
    """A stand-in for ``time``: ``perf_counter`` reads 0 for its first ``stop`` readings, then
    ``1e6`` (counting them all)."""

    def __init__(self, stop: float = math.inf) -> None:
        self.stop, self.readings = stop, 0

    def perf_counter(self) -> float:
        self.readings += 1
        return 0.0 if self.readings <= self.stop else 1e6


def test_a_path_found_in_time_is_the_same_however_late_the_rest_runs(monkeypatch):
    # The limit bounds the search for a first path; the batch more and the simplification
    # after it run to their own bounds, so a busy machine cannot change the path found.
    import swarmnav.planning.motion as motion
    import swarmnav.planning.prm as prm
    import swarmnav.planning.simplify as simplify

    setup = corridor_problem()
    connected: list[int] = []  # the clock readings made when A* first returned
    real_astar = prm.astar

    def astar(*args, **kwargs):
        connected.append(clock.readings)
        return real_astar(*args, **kwargs)

    def plan(c: _Clock):
        for module in (prm, motion, simplify):
            monkeypatch.setattr(module, "time", c)
        planner = PRMPlanner(setup.space, setup.checker, seed=3, time_limit=5.0)
        return planner.plan(setup.problem)

    monkeypatch.setattr(prm, "astar", astar)
    clock = _Clock()
    ref = plan(clock)
    assert ref.found and ref.extra["improve_batches"] == 1
    # Again, with the clock past the limit from the reading that times the first path on.
    clock = _Clock(stop=connected[0])
    out = plan(clock)
    assert clock.readings > clock.stop  # the rest of the search did read the late clock
    assert out.found and np.array_equal(out.configurations, ref.configurations)
