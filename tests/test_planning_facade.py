"""``swarmnav.planning.plan``: one call gives what the steps it stands for give (shape bounds,
margin, space, checker, problem, planner), and its path is valid along the whole motion."""

import numpy as np
import pytest

from swarmnav.planning import GroupPlan, plan
from swarmnav.planning.group_paths import least_circle, margin_for, shape_limits
from swarmnav.planning.mapgen import generate_map, sample_pairs
from swarmnav.planning.motion import path_is_valid
from swarmnav.planning.planner import make_planner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import make_checker
from swarmnav.scenario import Planning


@pytest.fixture(scope="module")
def office():
    grid = generate_map("office", seed=5).grid()
    ((start, goal),) = sample_pairs(grid, 1, 0.5, seed=2)
    return grid, start, goal


def _steps(office):
    # The space, checker and problem plan() builds for 10 robots of 0.05 m, one by one.
    grid, start, goal = office
    s = Planning()
    circle = least_circle(s, 10, 0.05)
    lo, hi, area = shape_limits(s, 10, 0.05, (circle,))
    space = EllipseStateSpace(grid.bounds, (lo, hi), (lo, hi), min_area=area)
    checker = make_checker(space, grid, margin_for(s, 0.05))
    problem = PlanningProblem([*start, 0.0, circle, circle], [*goal, 0.0, circle, circle])
    return space, checker, problem


def test_one_call_equals_the_steps_it_stands_for(office):
    grid, start, goal = office
    got = plan(grid, start, goal, robots=10, radius=0.05, time_limit=None, seed=4)
    assert isinstance(got, GroupPlan) and got.found
    # The same, step by step (as examples/plan_on_a_map.py did).
    space, checker, problem = _steps(office)
    lo, hi = space.s_bounds
    area = space.min_area
    ref = make_planner("prm", space, checker, world=grid, time_limit=None, seed=4).plan(problem)
    np.testing.assert_array_equal(got.path, ref.configurations)
    assert got.length == ref.length
    assert got.centre_length == ref.extra["centre_length_after"] <= got.roadmap_centre_length
    assert got.semi_axes == (lo, hi) and got.min_area == area
    assert got.margin == margin_for(Planning(), 0.05)
    assert path_is_valid(space, checker, got.path, 0.05)
    assert np.allclose(got.path[0, :2], start) and np.allclose(got.path[-1, :2], goal)


def test_a_bad_end_is_refused(office):
    grid, start, _ = office
    with pytest.raises(ValueError, match=r"\[x, y\] or \[x, y, theta, s, t\]"):
        plan(grid, start, [1.0, 2.0, 3.0], robots=4, radius=0.05)


def test_a_repulsion_range_keeps_the_ellipse_at_least_half_as_thick(office):
    grid, _, _ = office
    # A start and goal with room for the thicker bound (0.3 m semi-axes plus the margin).
    ((start, goal),) = sample_pairs(grid, 1, 0.7, seed=2)
    thin = plan(grid, start, goal, robots=10, radius=0.05, time_limit=None, seed=4)
    kept = plan(grid, start, goal, robots=10, radius=0.05, time_limit=None, seed=4, delta=0.6)
    assert thin.found and kept.found
    assert thin.semi_axes[0] == 0.1 and kept.semi_axes[0] == 0.3
    assert kept.path[:, 3:].min() >= 0.3 - 1e-12
    # Without it the office's doors pull the ellipse thinner than that.
    assert thin.path[:, 3:].min() < 0.3


def test_the_reach_bound_yields_to_a_group_s_own_thinner_start_or_goal():
    s = Planning()
    # 8 robots of 0.1 m whose repulsion reaches 0.6 m: no thinner than 0.3 m ...
    assert shape_limits(s, 8, 0.1, (0.62, 0.62), 0.6)[0] == 0.3
    # ... unless the group starts or ends thinner (it must be able to leave and arrive) ...
    assert shape_limits(s, 8, 0.1, (0.62, 0.25, 0.62, 0.62), 0.6)[0] == 0.25
    # ... and never below a diameter, nor with no reach known.
    assert shape_limits(s, 8, 0.1, (0.62, 0.15), 0.6)[0] == 0.2
    assert shape_limits(s, 8, 0.1, (0.62, 0.62))[0] == 0.2
    # The least circle of a group given by its centre alone keeps the bound.
    assert least_circle(s, 2, 0.1, 0.6) == 0.3


def _compiled(kernels) -> set:
    return {(k.py_func.__name__, sig) for k in kernels for sig in k.signatures}


def test_a_plan_compiles_nothing_once_warmed_up_and_nothing_for_read_only_arrays(office):
    # The planner's clock starts after warm_up: a kernel compiled inside it (seconds on a cold
    # cache) eats the time limit, and a plan that fits on an idle machine fails on a busy one.
    from numba.core import types

    from swarmnav.planning import motion, validity

    kernels = [validity._valid_grid, validity._certify, motion._fill_states]
    grid = office[0]
    space, checker, problem = _steps(office)
    frozen = np.array([problem.start, problem.start])
    frozen.setflags(write=False)
    motion.warm_up(space, checker, frozen[0])
    checker.is_valid(frozen)
    motion.check_motions(space, checker, frozen, frozen + 0.01, 0.05)
    warmed = _compiled(kernels)
    assert {name for name, _ in warmed} == {"_valid_grid", "_certify", "_fill_states"}
    # No signature takes a read-only array: one machine code whatever the caller's flags.
    assert all(t.mutable for _, sig in warmed for t in sig if isinstance(t, types.Array))
    ref = make_planner("prm", space, checker, world=grid, time_limit=None, seed=4).plan(problem)
    assert ref.found and _compiled(kernels) == warmed
