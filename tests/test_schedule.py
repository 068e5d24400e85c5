"""Prioritised schedules (planning.schedule), each against a brute-force reference."""

from __future__ import annotations

import itertools
import math
from collections import deque

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmnav.geometry.ellipse import Ellipse
from swarmnav.planning.schedule import (
    allowed_states,
    earliest_schedule,
    prioritised_schedules,
    state_conflicts,
    wake_states,
)


def brute_conflicts(a: np.ndarray, b: np.ndarray, behind: int) -> np.ndarray:
    out = np.zeros((len(a), len(b)), dtype=bool)
    for w, v in itertools.product(range(len(a)), range(len(b))):
        for i in range(max(0, w - behind), w + 1):
            for j in range(max(0, v - behind), v + 1):
                d = math.hypot(a[i, 0] - b[j, 0], a[i, 1] - b[j, 1])
                out[w, v] |= d < a[i, 2] + b[j, 2]
    return out


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 9), st.integers(1, 9), st.integers(0, 3))
def test_state_conflicts_match_a_loop_over_every_pair_of_discs(seed, na, nb, behind):
    rng = np.random.default_rng(seed)
    a = np.column_stack((rng.uniform(0, 5, (na, 2)), rng.uniform(0.1, 1, na)))
    b = np.column_stack((rng.uniform(0, 5, (nb, 2)), rng.uniform(0.1, 1, nb)))
    assert np.array_equal(state_conflicts(a, b, behind), brute_conflicts(a, b, behind))


def bfs_arrival(blocked: np.ndarray) -> int | None:
    """The earliest arrival by breadth-first search over (state, tick)."""
    t_n, n = blocked.shape
    if blocked[0, 0]:
        return None
    seen = {(0, 0)}
    queue = deque([(0, 0)])
    while queue:
        t, w = queue.popleft()
        if w == n - 1 and not blocked[t:, n - 1].any():
            return t
        if t + 1 >= t_n:
            continue
        for nw in (w, w + 1):
            if nw < n and not blocked[t + 1, nw] and (t + 1, nw) not in seen:
                seen.add((t + 1, nw))
                queue.append((t + 1, nw))
    return None


@settings(max_examples=80, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 7), st.integers(2, 14), st.floats(0, 0.5))
def test_earliest_schedule_arrives_when_a_search_over_every_state_and_tick_does(
    seed, n, t_n, density
):
    rng = np.random.default_rng(seed)
    blocked = rng.random((t_n, n)) < density
    got = earliest_schedule(blocked)
    want = bfs_arrival(blocked)
    if want is None:
        assert got is None
        return
    assert got is not None and len(got) - 1 == want
    assert got[0] == 0 and got[-1] == n - 1
    assert set(np.diff(got).tolist()) <= {0, 1}
    assert not blocked[np.arange(len(got)), got].any()


def random_paths(rng: np.random.Generator, groups: int) -> list[np.ndarray]:
    """Straight paths between points drawn on a circle of 5 m (starts and goals apart),
    crossing in the middle, discs of 0.5 m."""
    angles = rng.permutation(2 * groups) * (math.pi / groups) + rng.uniform(0, 0.3)
    ends = 5.0 * np.column_stack((np.cos(angles), np.sin(angles)))
    out = []
    for g in range(groups):
        a, b = ends[2 * g], ends[2 * g + 1]
        n = max(2, int(np.hypot(*(b - a)) / 0.5))
        t = np.linspace(0, 1, n)[:, None]
        out.append(np.column_stack((a + t * (b - a), np.full(n, 0.5))))
    return out


def position(states: np.ndarray, t: int) -> int:
    return int(states[min(t, len(states) - 1)])


def test_most_random_draws_are_scheduled():
    # The two tests below skip a draw that has no schedule; a search that found none at all
    # would make them pass without checking anything. Of their draws, 12 of 12 (4 groups) and
    # 9 of 12 (5 groups) are scheduled today: at least 9 each, or the tests check little.
    found = [[prioritised_schedules(random_paths(np.random.default_rng(seed), n), [2] * n)
              is not None for seed in range(12)] for n in (4, 5)]  # fmt: skip
    assert min(sum(f) for f in found) >= 9


@pytest.mark.parametrize("seed", range(12))
def test_schedules_never_hold_conflicting_states_at_one_tick(seed):
    rng = np.random.default_rng(seed)
    discs = random_paths(rng, 4)
    sch = prioritised_schedules(discs, [2] * 4)
    if sch is None:
        pytest.skip("no schedule for this draw")
    assert_apart(sch.states, discs, brute_conflicts)


def assert_apart(states, footprints, conflicts) -> None:
    """No two groups' ``states`` conflict (``conflicts(a, b, 2)``, the reference) at any tick,
    up to a few ticks after the last arrives."""
    end = max(len(s) for s in states) + 5
    for g, h in itertools.combinations(range(len(states)), 2):
        c = conflicts(footprints[g], footprints[h], 2)
        for t in range(end):
            assert not c[position(states[g], t), position(states[h], t)]


@pytest.mark.parametrize("seed", range(12))
def test_the_order_holds_at_any_speeds_and_everyone_arrives(seed):
    """Executed as an order (allowed_states), with each group moving on at random ticks:
    never two conflicting states at once, and no group waits for good."""
    rng = np.random.default_rng(seed)
    discs = random_paths(rng, 5)
    sch = prioritised_schedules(discs, [2] * 5)
    if sch is None:
        pytest.skip("no schedule for this draw")
    conflicts = {(g, h): brute_conflicts(discs[g], discs[h], 2)
                 for g, h in itertools.permutations(range(5), 2)}  # fmt: skip
    last = np.array([len(d) - 1 for d in discs])
    index = np.zeros(5, dtype=np.int64)
    moved_since = 0
    for _ in range(20_000):
        allowed = allowed_states(sch.needs, index)
        wake = wake_states(sch.needs, allowed, index)
        assert np.all(allowed >= index)
        # A held group is held by someone, and whoever holds it wakes it on passing.
        for g in np.flatnonzero(allowed < last):
            row = sch.needs[g][allowed[g] + 1]
            holders = np.flatnonzero(row >= index)
            assert holders.size and np.all(wake[holders] <= row[holders] + 1)
        # Nobody is woken for a need already met.
        assert np.all(wake > index)
        movers = np.flatnonzero((index < allowed) & (rng.random(5) < 0.3))
        if movers.size:
            g = int(movers[0])  # one at a time: every interleaving is a possible run
            index[g] += 1
            moved_since = 0
        else:
            moved_since += 1
        for g, h in itertools.combinations(range(5), 2):
            assert not conflicts[(g, h)][index[g], index[h]]
        if np.array_equal(index, last):
            break
        assert moved_since < 200, "every group waits: the order deadlocked"
    assert np.array_equal(index, last)


def test_a_goal_on_another_path_puts_that_group_second():
    """A group that comes down a side way to park in the corridor another group runs along:
    first, it would stand in the other's way for good, so it must come second, whatever the
    order asked."""
    x = np.arange(0.0, 10.01, 0.5)
    through = np.column_stack((x, np.zeros_like(x), np.full(len(x), 0.4)))
    y = np.arange(5.0, -0.01, -0.5)
    side = np.column_stack((np.full(len(y), 5.0), y, np.full(len(y), 0.4)))
    sch = prioritised_schedules([side, through], [1, 1], order=[0, 1])
    assert sch is not None and sch.order == [1, 0] and sch.restarts == 1
    # The side group enters the corridor only once the other has gone past it.
    enter = int(np.flatnonzero(state_conflicts(side, through).any(axis=1))[0])
    gone = int(np.flatnonzero(state_conflicts(through, side)[:, -1])[-1])
    assert sch.needs[0][enter, 1] >= gone


def test_a_fixed_order_that_fails_gives_way_to_the_search_over_pairs():
    """With no reordering allowed (``max_restarts=0``), the order asked (the side group
    first) fails; the search over which group gives way to which finds the other."""
    x = np.arange(0.0, 10.01, 0.5)
    through = np.column_stack((x, np.zeros_like(x), np.full(len(x), 0.4)))
    y = np.arange(5.0, -0.01, -0.5)
    side = np.column_stack((np.full(len(y), 5.0), y, np.full(len(y), 0.4)))
    sch = prioritised_schedules([side, through], [1, 1], order=[0, 1], max_restarts=0)
    assert sch is not None and sch.order == [1, 0] and sch.restarts >= 2


@pytest.mark.parametrize("seed", range(24))
def test_the_search_over_pairs_holds_conflicting_states_apart(seed):
    """Six groups on random crossing paths, with one fixed order and no reordering: when
    that order fails, the search over pairs (``restarts`` > 1) must still give schedules that
    never hold two conflicting states at one tick, along footprints that are ellipses."""
    rng = np.random.default_rng(100 + seed)
    shapes = ellipse_paths(rng, 6)
    sch = prioritised_schedules(shapes, [2] * 6, max_restarts=0)
    if sch is None or sch.restarts <= 1:
        pytest.skip("no schedule, or the first order worked")
    assert_apart(sch.states, shapes, brute_ellipse_conflicts)


def test_the_search_over_pairs_is_tried_on_random_draws():
    # The test above skips the draws with no schedule or whose first order works; 9 of its
    # 24 draws go to the search over pairs today: at least 8, or it checks little.
    found = 0
    for seed in range(24):
        rng = np.random.default_rng(100 + seed)
        shapes = ellipse_paths(rng, 6)
        sch = prioritised_schedules(shapes, [2] * 6, max_restarts=0)
        found += sch is not None and sch.restarts > 1
    assert found >= 8


def ellipse_paths(rng: np.random.Generator, groups: int) -> list[np.ndarray]:
    """``random_paths`` with ellipses of 0.8 x 0.4 m at a random angle for footprints."""
    out = []
    for d in random_paths(rng, groups):
        n = len(d)
        theta = np.full(n, rng.uniform(0, math.pi))
        out.append(np.column_stack((d[:, :2], theta, np.full(n, 0.8), np.full(n, 0.4))))
    return out


def brute_ellipse_conflicts(a: np.ndarray, b: np.ndarray, behind: int) -> np.ndarray:
    """``state_conflicts`` for ellipse footprints, pair by pair with shapely's polygons."""

    def poly(e):
        return shapely.Polygon(Ellipse.from_array(e).boundary(256))

    pa, pb = [poly(e) for e in a], [poly(e) for e in b]
    meet = np.array([[p.intersects(q) for q in pb] for p in pa])
    out = np.zeros_like(meet)
    for w, v in itertools.product(range(len(a)), range(len(b))):
        out[w, v] = meet[max(0, w - behind) : w + 1, max(0, v - behind) : v + 1].any()
    return out


def test_a_swap_in_a_corridor_needs_a_detour_and_takes_the_first_that_works():
    """Two groups swapping the ends of a corridor: no order works on their paths. With a
    detour, each asks for other paths when it gives way to the other. The first has none (no
    pocket at its end); the second is given one that is no better, then one by way of a side
    pocket off the corridor, where it waits. It takes the second."""
    x = np.arange(0.0, 10.01, 0.5)
    right = np.column_stack((x, np.zeros_like(x), np.full(len(x), 0.4)))
    left = right[::-1].copy()
    assert prioritised_schedules([right, left], [1, 1]) is None
    # Out of the corridor at x = 6.5 into a pocket up to y = 3, back once the other passed.
    up = np.arange(0.5, 3.01, 0.5)
    out = np.column_stack((np.full(len(up), 6.5), up, np.full(len(up), 0.4)))
    k = int(np.flatnonzero(left[:, 0] == 6.5)[0])
    pocket = np.vstack((left[: k + 1], out, out[::-1][1:], left[k:]))
    asked = []

    def detour(g, before):
        asked.append((g, before))
        return [left.copy(), pocket] if g == 1 else []

    sch = prioritised_schedules([right, left], [1, 1], detour=detour)
    assert sch is not None and sorted(asked) == [(0, [1]), (1, [0])]
    assert sch.detoured == {1: (0, 1)}
    # It is up in the pocket while the other goes by where the pocket leaves the corridor.
    up_there = np.flatnonzero(pocket[sch.states[1], 1] >= 1.0)
    other = sch.states[0]
    mouth = int(np.flatnonzero(x == 6.5)[0])
    passing = [t for t in range(len(other)) if abs(int(other[t]) - mouth) <= 1]
    assert passing and set(passing) <= set(up_there.tolist())
