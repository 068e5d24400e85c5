"""The safety layer (control.safety): its linear program against shapely, its barrier over a
step, and the engines: no contact without the contact pass, the fused engine equal to the
straightforward loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from swarmnav.control.controller import Controller
from swarmnav.control.safety import (
    MAX_CONSTRAINTS,
    RELAX_STEPS,
    _solve,
    add_constraint,
    pair_bound,
    safe_velocities,
    safe_velocity,
)
from swarmnav.scenario import Scenario, load_scenario
from swarmnav.sim.engine import Simulator
from swarmnav.sim.loop import ControlLoop
from swarmnav.sim.placement import initial_state
from swarmnav.sim.robots import DoubleIntegrator

#: The disc as a polygon of this many vertices: the nearest point on it is within a chord's
#: length of the disc's (the tolerance below).
DISC_VERTICES = 16384


def _feasible_region(cons: np.ndarray, m: int, cx: float, cy: float, radius: float):
    """The disc and the half-planes ``cons[0, :m]`` as one shapely polygon (maybe empty)."""
    region = shapely.Point(cx, cy).buffer(radius, quad_segs=DISC_VERTICES // 4)
    big = 10.0 * (radius + math.hypot(cx, cy) + 10.0)
    for nx, ny, b in cons[0, :m].astype(float):
        n = np.array([nx, ny])
        t = np.array([-ny, nx])
        c = n * b
        corners = [c + big * t, c + big * t + big * n, c - big * t + big * n, c - big * t]
        region = region.intersection(shapely.Polygon(corners))
    return region


def test_the_linear_program_finds_the_nearest_safe_velocity_as_shapely_does():
    rng = np.random.default_rng(7)
    worst = 0.0
    infeasible = feasible = 0
    for _ in range(400):
        m = int(rng.integers(1, MAX_CONSTRAINTS + 1))
        cons = np.zeros((1, MAX_CONSTRAINTS, 3), dtype=np.float32)
        angle = rng.uniform(0, 2 * np.pi, m)
        cons[0, :m, 0] = np.cos(angle)
        cons[0, :m, 1] = np.sin(angle)
        cons[0, :m, 2] = rng.uniform(-1.0, 0.6, m)
        cx, cy = rng.uniform(-0.5, 0.5, 2)
        radius = float(rng.uniform(0.3, 1.5))
        px, py = rng.uniform(-2, 2, 2)
        x, y, met = safe_velocity(cons, 0, m, cx, cy, radius, px, py)
        region = _feasible_region(cons, m, cx, cy, radius)
        # Within the disc (to rounding) whatever the case.
        assert math.hypot(x - cx, y - cy) <= radius * (1 + 1e-9)
        if region.is_empty or region.area < 1e-9:
            infeasible += 1
            continue
        feasible += 1
        assert met
        c = cons[0, :m].astype(float)
        assert np.all(c[:, 0] * x + c[:, 1] * y >= c[:, 2] - 1e-9)
        p = shapely.Point(px, py)
        near = p if region.covers(p) else region.exterior.interpolate(region.exterior.project(p))
        worst = max(worst, math.hypot(near.x - x, near.y - y))
    chord = 2 * np.pi * 1.5 / DISC_VERTICES
    assert worst <= 2 * chord, worst
    assert infeasible > 20 and feasible > 100  # both cases were met


def test_infeasible_constraints_are_relaxed_by_the_least_common_amount():
    # Two opposite half-planes that exclude each other: v_x >= 0.5 and v_x <= -0.5. The least
    # common relaxation is 0.5 (v_x = 0), and the point is the one nearest the preference.
    cons = np.zeros((1, MAX_CONSTRAINTS, 3), dtype=np.float32)
    cons[0, 0] = (1.0, 0.0, 0.5)
    cons[0, 1] = (-1.0, 0.0, 0.5)
    x, y, met = safe_velocity(cons, 0, 2, 0.0, 0.0, 2.0, 0.3, 0.4)
    assert not met
    assert x == pytest.approx(0.0, abs=1e-9) and y == pytest.approx(0.4, abs=1e-9)


def test_the_relaxation_bisects_as_the_solver_decides():
    # The bisection tests feasibility on half-planes prepared once: the same decisions, bit
    # for bit, as the solver's own (_solve), so the same velocity.
    rng = np.random.default_rng(5)
    relaxed = 0
    for _ in range(300):
        m = int(rng.integers(2, MAX_CONSTRAINTS + 1))
        cons = np.zeros((1, MAX_CONSTRAINTS, 3), dtype=np.float32)
        angle = rng.uniform(0, 2 * np.pi, m)
        cons[0, :m, 0] = np.cos(angle)
        cons[0, :m, 1] = np.sin(angle)
        cons[0, :m, 2] = rng.uniform(-0.2, 0.6, m)
        cx, cy = rng.normal(0, 0.3, 2)
        radius = float(rng.uniform(0.05, 0.5))
        px, py = rng.normal(0, 0.5, 2)
        x, y, met = safe_velocity(cons, 0, m, cx, cy, radius, px, py)
        if met:
            continue
        relaxed += 1
        hi = max(0.0, max(float(np.float64(cons[0, k, 2]) - (np.float64(cons[0, k, 0]) * cx
                                                             + np.float64(cons[0, k, 1]) * cy))
                          for k in range(m)))  # fmt: skip
        lo = 0.0
        for _ in range(RELAX_STEPS):
            mid = 0.5 * (lo + hi)
            if _solve(cons, 0, m, mid, cx, cy, radius, px, py)[0]:
                hi = mid
            else:
                lo = mid
        ok, ex, ey = _solve(cons, 0, m, hi, cx, cy, radius, px, py)
        if not ok:
            ex, ey = cx, cy
        assert (x, y) == (ex, ey)
    assert relaxed > 50


def test_a_full_list_keeps_the_most_binding_constraints():
    cons = np.zeros((1, 3, 3), dtype=np.float32)
    count = np.zeros(1, dtype=np.uint8)
    for b in (0.1, -0.5, 0.3, -0.2, 0.7):
        add_constraint(cons, count, 0, 1.0, 0.0, b, 3)
    assert count[0] == 5  # all counted: more than the list keeps
    assert sorted(np.round(cons[0, :, 2].astype(float), 6)) == [0.1, 0.3, 0.7]


@settings(max_examples=200, deadline=None)
@given(
    d=st.floats(0.41, 0.9),
    angle=st.floats(0, 2 * np.pi),
    vel=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    pref=st.lists(st.floats(-1, 1), min_size=4, max_size=4),
    rate=st.floats(0.05, 1.0),
)
def test_two_robots_that_meet_their_halves_keep_their_gap(d, angle, vel, pref, rate):
    # (S1) over a step: h' >= (1 - rate) h, checked on the exact distance after the step.
    dt, safe = 0.02, 0.4
    qi = np.array([d * math.cos(angle), d * math.sin(angle)])
    qj = np.zeros(2)
    vi, vj = np.array(vel[:2]), np.array(vel[2:])
    cons = np.zeros((2, MAX_CONSTRAINTS, 3), dtype=np.float32)
    count = np.zeros(2, dtype=np.uint8)
    dx, dy = qi - qj
    nx, ny, bi = pair_bound(dx, dy, d, *vi, *vj, safe, rate, 0.0, dt, 0.0)
    _, _, bj = pair_bound(-dx, -dy, d, *vj, *vi, safe, rate, 0.0, dt, 0.0)
    add_constraint(cons, count, 0, nx, ny, bi, MAX_CONSTRAINTS)
    add_constraint(cons, count, 1, -nx, -ny, bj, MAX_CONSTRAINTS)
    # Domains large enough that both halves can be met.
    xi, yi, ok_i = safe_velocity(cons, 0, 1, 0.0, 0.0, 50.0, pref[0], pref[1])
    xj, yj, ok_j = safe_velocity(cons, 1, 1, 0.0, 0.0, 50.0, pref[2], pref[3])
    assert ok_i and ok_j
    after = np.hypot(*(qi + np.array([xi, yi]) * dt - qj - np.array([xj, yj]) * dt))
    # float32 constraints: a few 1e-7 m/s of rounding, times dt.
    assert after - safe >= (1 - rate) * (d - safe) - 1e-8


def _crowd(safety: bool, seed: int = 4, method: str = "coordinated") -> Scenario:
    # deviation-4groups' meeting point, where a crowd presses robots into their neighbours.
    sc, _ = load_scenario("deviation-4groups")
    data = sc.model_dump(mode="json")
    data["safety"] = {"enabled": safety}
    data["method"] = method
    data["simulation"]["seed"] = seed
    data["simulation"]["max_steps"] = 3000
    return Scenario.model_validate(data)


@pytest.mark.parametrize("method", ["coordinated", "abstraction-only"])
def test_the_fused_engine_needs_no_contact_pass_with_the_layer_on(method):
    # Without the layer the contact pass has to act (so the test can fail); with it, never.
    counts = {}
    for safety in (False, True):
        sc = _crowd(safety, method=method)
        state, _ = initial_state(sc)
        sim = Simulator(state, Controller.from_scenario(sc), sc.simulation)
        for _ in range(sc.simulation.max_steps):
            sim.step()
        counts[safety] = (sim.contacts, sim.contact_corrections, sim.safety_changes)
        assert sim.unresolved_overlaps == 0
    assert counts[False][0] > 0 and counts[False][1] > 0, counts
    assert counts[True][0] == 0 and counts[True][1] == 0, counts
    assert counts[True][2] > 0  # the layer did change velocities


def test_the_fused_engine_with_the_layer_equals_the_straightforward_loop():
    sc = _crowd(True, seed=1)
    sc = sc.with_overrides(max_steps=600)
    state, _ = initial_state(sc)
    sim = Simulator(state, Controller.from_scenario(sc), sc.simulation)
    ref_ctl = Controller(sc.groups, sc.method, engine="reference", safety=sc.safety,
                         max_accel=sc.simulation.max_accel)  # fmt: skip
    ref_ctl.params, ref_ctl.rates = state.params.copy(), state.rates.copy()
    s = sc.simulation
    robots = DoubleIntegrator(state.positions, state.velocities, state.radius, s.max_speed,
                              s.max_accel, engine="reference")  # fmt: skip
    loop = ControlLoop(ref_ctl, robots, state.group, s.dt)
    for _ in range(600):
        sim.step()
        loop.step()
    assert sim.safety_changes > 0 and loop.safety_changes > 0
    np.testing.assert_allclose(sim.state.positions, loop.state.positions, atol=1e-6)
    np.testing.assert_allclose(sim.controller.params, ref_ctl.params, atol=1e-6)
    assert loop.contacts == sim.contacts == 0


def test_a_pair_closes_below_two_radii_only_where_a_robot_could_not_meet_its_constraints():
    # The Controller's filter on its own, driving points straight at each other's places
    # through a crowd: nothing but the filter keeps them apart. A robot sandwiched between
    # neighbours that press on it from both sides can have constraints no velocity meets;
    # every pair of robots that both met theirs keeps (S1).
    rng = np.random.default_rng(3)
    n, r, dt = 60, 0.1, 0.05
    side = math.ceil(math.sqrt(n))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    pos = grid * 0.35 + rng.uniform(-0.05, 0.05, (n, 2))
    vel = np.zeros((n, 2))
    target = pos[rng.permutation(n)]
    met_steps = overlaps = 0
    for _ in range(300):
        want = target - pos
        speed = np.hypot(want[:, 0], want[:, 1])[:, None]
        want = want / np.maximum(speed, 1e-9) * np.minimum(speed / dt, 0.5)
        new, unmet, _ = safe_velocities(pos, vel, np.full(n, r), want, dt, reach=0.4,
                                        max_speed=0.5, brake=2.0)  # fmt: skip
        before = _gaps(pos, r)
        pos = pos + new * dt
        vel = new
        after = _gaps(pos, r)
        # (S1) for every pair within reach whose robots both met their constraints: the gap
        # shrinks by at most `rate` of itself (an overlap, a negative gap, shrinks).
        near = before < 0.4 - 2 * r
        both = ~(unmet[:, None] | unmet[None])
        ok = after >= (1 - 0.2) * before - 1e-7
        assert np.all(ok[near & both])
        met_steps += int(np.count_nonzero(~unmet))
        overlaps += int(np.count_nonzero(after < 0)) // 2
    # Crowded enough that many robot-steps cannot be met (here about a fifth), so the
    # assertion above was put to the test on both kinds of pairs.
    assert 0.5 * 300 * n < met_steps < 300 * n and overlaps > 0


def _gaps(pos: np.ndarray, r: float) -> np.ndarray:
    diff = pos[:, None] - pos[None]
    return np.hypot(diff[..., 0], diff[..., 1]) - 2 * r + np.eye(len(pos)) * 9


def test_loose_pairs_are_met_although_they_are_not_stored():
    # With an acceleration limit most pairs are loose (their slack is at least LOOSE_FRACTION of
    # max_accel dt): not stored, but summed up by the smallest slack. Every robot the filter
    # says met its constraints meets the half-plane (S2) of every pair, checked here pair by
    # pair from pair_bound, stored or not.
    rng = np.random.default_rng(11)
    n, r, dt, max_accel, reach = 80, 0.1, 0.05, 4.0, 0.6
    side = math.ceil(math.sqrt(n))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), -1).reshape(-1, 2)[:n]
    n_loose = n_tight = 0
    for _ in range(20):
        pos = grid * 0.3 + rng.uniform(-0.04, 0.04, (n, 2))
        vel = rng.uniform(-0.4, 0.4, (n, 2))
        # Preferred velocities anywhere a step can reach, so that some change by more than
        # their loose slack.
        ang = rng.uniform(0, 2 * np.pi, n)
        dv = max_accel * dt * np.sqrt(rng.uniform(0, 1, n))
        want = vel + np.stack([np.cos(ang), np.sin(ang)], 1) * dv[:, None]
        new, unmet, _ = safe_velocities(pos, vel, np.full(n, r), want, dt, reach=reach,
                                        brake=max_accel, max_accel=max_accel)  # fmt: skip
        for i in range(n):
            for j in range(i + 1, n):
                dx, dy = pos[i] - pos[j]
                d = math.hypot(dx, dy)
                if d >= reach:
                    continue
                nx, ny, bi = pair_bound(dx, dy, d, *vel[i], *vel[j], 2 * r, 0.2, max_accel,
                                        dt, 0.0)  # fmt: skip
                _, _, bj = pair_bound(-dx, -dy, d, *vel[j], *vel[i], 2 * r, 0.2, max_accel,
                                      dt, 0.0)  # fmt: skip
                slack = nx * vel[i, 0] + ny * vel[i, 1] - bi
                loose = 0.25 * max_accel * dt <= slack < max_accel * dt
                n_loose += loose
                n_tight += slack < 0.25 * max_accel * dt
                if not unmet[i]:
                    assert nx * new[i, 0] + ny * new[i, 1] >= bi - 1e-6
                if not unmet[j]:
                    assert -nx * new[j, 0] - ny * new[j, 1] >= bj - 1e-6
        # Never further than a step can reach.
        assert np.all(np.hypot(*(new - vel).T) <= max_accel * dt + 1e-9)
    assert n_loose > 100 and n_tight > 100, (n_loose, n_tight)
