"""Congestion control between groups (eqs. 5-7) and the deviation experiments (Figs. 6, 7, 12)."""

import math

import numpy as np
import pytest

import swarmnav
from swarmnav import Ellipse
from swarmnav.control.group import (
    candidate_pairs,
    deviation_force,
    overlap_point,
    repulsive_force,
    rotational_force,
)
from swarmnav.control.group_kernels import deviation_forces
from swarmnav.control.robot import goal_seeking
from swarmnav.experiments.runner import run_scenario
from swarmnav.scenario import load_scenario


def test_two_crossing_circles_push_apart_by_the_penetration_depth():
    r, d = 2.0, 3.0
    m, n = Ellipse(-d / 2, 0, 0, r, r), Ellipse(d / 2, 0, 0, r, r)
    z, p = overlap_point(m, n)
    assert z == 2
    np.testing.assert_allclose(p, [0, 0], atol=1e-9)  # centroid of (0, +-h)
    f = repulsive_force(m, n)
    np.testing.assert_allclose(f, [-(r - d / 2), 0.0], atol=1e-9)  # |phi(p)| = r - d/2, towards m
    np.testing.assert_allclose(repulsive_force(n, m), [r - d / 2, 0.0], atol=1e-9)


def test_rotational_force_is_perpendicular_and_the_groups_keep_to_the_same_side():
    fg = np.array([0.3, -1.2])
    rg = rotational_force(fg)
    assert abs(fg @ rg) < 1e-15 and math.isclose(np.hypot(*rg), np.hypot(*fg))
    # Head on: m moves +x, n moves -x. Each one's lateral deviation is to its own right.
    m, n = Ellipse(-1.5, 0.1, 0, 2, 1.5), Ellipse(1.5, 0, 0, 2, 1.5)
    dm, dn = deviation_force(m, n, True), deviation_force(n, m, False)
    heading_m, heading_n = np.array([1.0, 0]), np.array([-1.0, 0])
    right = lambda h: np.array([h[1], -h[0]])  # noqa: E731
    assert dm @ right(heading_m) > 0 and dn @ right(heading_n) > 0
    np.testing.assert_allclose(dm, repulsive_force(m, n) + rotational_force(repulsive_force(m, n)))


def test_open_cases_of_eq5():
    far = repulsive_force(Ellipse(0, 0, 0, 1, 1), Ellipse(5, 0, 0, 1, 1))
    np.testing.assert_array_equal(far, [0, 0])
    # Nested (z = 0 but overlapping): p is the inner centre; the two are pushed apart.
    outer, inner = Ellipse(0, 0, 0, 4, 3), Ellipse(1, 0.5, 0.3, 1, 0.5)
    assert overlap_point(outer, inner)[0] == 0
    f_out, f_in = repulsive_force(outer, inner), repulsive_force(inner, outer)
    away = outer.centre - inner.centre
    assert f_out @ away > 0 and f_in @ -away > 0
    assert math.isclose(np.hypot(*f_in), 0.5)  # |phi(centre)| = min(s, t)
    # Coincident (z = inf): both pushed, in opposite directions, by a fixed rule.
    a, b = Ellipse(1, 1, 0.2, 2, 1), Ellipse(1, 1, 0.2 + math.pi, 2, 1)
    assert math.isinf(overlap_point(a, b)[0])
    fa, fb = repulsive_force(a, b, True), repulsive_force(b, a, False)
    assert np.hypot(*fa) > 0 and np.allclose(fa, -fb)
    # p at m's centre and the centres coincide (a symmetric cross, z = 4): the fixed rule,
    # with the deepest magnitude min(s, t).
    cross_m, cross_n = Ellipse(0, 0, 0, 3, 0.5), Ellipse(0, 0, math.pi / 2, 3, 0.5)
    assert overlap_point(cross_m, cross_n)[0] == 4
    np.testing.assert_allclose(repulsive_force(cross_m, cross_n, True), [0.5, 0], atol=1e-9)
    np.testing.assert_allclose(repulsive_force(cross_n, cross_m, False), [-0.5, 0], atol=1e-9)


def test_pruned_pairs_give_the_same_forces_as_all_pairs(rng):
    params = np.column_stack(
        (rng.uniform(0, 30, 80), rng.uniform(0, 30, 80), rng.uniform(0, 3, 80),
         rng.uniform(0.5, 3, 80), rng.uniform(0.5, 3, 80))
    )  # fmt: skip
    k3 = rng.uniform(0.5, 2, 80)
    brute = np.zeros((80, 2))
    es = [Ellipse.from_array(p) for p in params]
    for i in range(80):
        for j in range(80):
            if i != j:
                brute[i] += deviation_force(es[i], es[j], i < j)
    np.testing.assert_allclose(deviation_forces(params, k3), brute * k3[:, None], atol=1e-12)
    assert len(candidate_pairs(params)) < 80 * 79 / 2


def test_goal_seeking_is_off_inside_the_goal_region():
    goals = np.array([[0, 0, 0, 1, 1], [10, 0, 0, 2, 1]], dtype=float)
    pos = np.array([[0.2, 0.1], [5.0, 0.0], [10.5, 0.2], [4.0, 3.0]])
    group = np.array([0, 0, 1, 1])
    u = goal_seeking(pos, group, goals, np.array([0.3, 0.5]), np.array([2.0, 1.0]))
    np.testing.assert_array_equal(u[[0, 2]], 0.0)
    np.testing.assert_allclose(u[1], [-2.0 * 0.3, 0.0])
    np.testing.assert_allclose(np.hypot(*u[3]), 0.5)
    assert u[3] @ (goals[1, :2] - pos[3]) > 0


def _metrics(name, method, seed):
    sc, _ = load_scenario(name)
    return run_scenario(sc.with_overrides(method=method, seed=seed)).metrics


@pytest.mark.slow
def test_deviation_two_groups_coordination_is_faster_for_every_seed():
    for seed in range(5):
        coord = _metrics("deviation-2groups", "coordinated", seed)
        unc = _metrics("deviation-2groups", "uncoordinated", seed)
        assert coord["completed"] and unc["completed"]
        assert coord["completion_step"] < unc["completion_step"]
        assert coord["contacts"] == 0 and unc["contacts"] == 0
        for m in (coord, unc):
            assert m["min_pair_distance"] >= 0.4 * (1 - 1e-6)
        # Without the hierarchy the crowds really meet and mix; with it they stay apart.
        assert unc["min_coherence"] < 0.8
        assert coord["min_coherence"] >= 0.9
        assert unc["congestion"] > coord["congestion"]


def test_deviation_four_groups_completes_without_deadlock():
    for seed in (0, 1):
        m = _metrics("deviation-4groups", "coordinated", seed)
        assert m["completed"], m
        assert all(v is not None for v in m["group_completion_steps"].values())
        assert m["cohesion"] >= 0.95


def test_abstraction_only_sheds_robots_as_in_the_paper_and_keeps_most_with_the_return_term():
    # The ellipses pass through each other: the crowds are squeezed out of their ellipses.
    # As in the paper (no return term, no waiting, no safety layer) the robots are lost.
    sc = load_scenario("deviation-2groups")[0].as_in_the_paper()
    paper = swarmnav.World(sc.with_overrides(method="abstraction-only")).run().metrics
    assert not paper["completed"] and paper["cohesion"] < 0.9
    assert paper["stranded_robots"] > 0
    # With the return term most of the squeezed-out robots come back.
    m = _metrics("deviation-2groups", "abstraction-only", 0)
    assert m["cohesion"] > paper["cohesion"] + 0.5, m
