"""Cohesion that recovers from anywhere: the return term (robots outside their ellipse are
drawn back), the group's wait for robots it is losing, and the stranded metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import swarmnav
from swarmnav.control.abstraction_kernels import wait_factor
from swarmnav.control.controller import Controller
from swarmnav.control.robot import robot_control_reference
from swarmnav.control.robot_kernels import robot_control
from swarmnav.geometry.ellipse import Ellipse, contains, phi
from swarmnav.planning.mapgen import clearance_map, generate_map
from swarmnav.scenario import Scenario, load_scenario
from swarmnav.sim.placement import initial_state


def _outside_ring(rng, n, ellipse, lo, hi):
    # n points at lo .. hi metres beyond the boundary of ellipse (x, y, theta, s, t).
    x, y, th, s, t = ellipse
    out = []
    while len(out) < n:
        a = rng.uniform(0, 2 * np.pi)
        d = rng.uniform(lo, hi)
        r = s * t / math.hypot(t * math.cos(a), s * math.sin(a))  # boundary along the ray
        out.append((x + (r + d) * math.cos(a + th), y + (r + d) * math.sin(a + th)))
    return np.array(out)


def test_the_return_term_is_the_reference_compiled_and_points_back_from_anywhere():
    rng = np.random.default_rng(5)
    ellipses = np.array([[0.0, 0.0, 0.4, 3.0, 1.5], [10.0, -2.0, -1.0, 1.0, 2.5]])
    pos = np.concatenate([_outside_ring(rng, 40, ellipses[0], 0.0, 60.0),
                          _outside_ring(rng, 40, ellipses[1], 0.0, 3.0),
                          rng.uniform(-1, 1, (20, 2))])  # fmt: skip
    group = np.array([0] * 40 + [1] * 40 + [0] * 20)
    vel = np.zeros_like(pos)
    rad = np.full(len(pos), 0.001)  # and far apart: no repulsion to speak of
    gains = [np.array(v, dtype=float) for v in ([3.0, 2.0], [1.0, 1.0], [4.0, 9.0],
                                                  [0.002, 0.002], [0.0, 0.0])]  # fmt: skip
    k_ret = np.array([0.6, 0.4])
    ref, _, _ = robot_control_reference(pos, vel, group, rad, ellipses, *gains, k_return=k_ret)
    fast, _, _ = robot_control(pos, vel, group, rad, ellipses, *gains, k_return=k_ret)
    np.testing.assert_allclose(fast, ref, rtol=1e-9, atol=1e-12)
    e = ellipses[group]
    outside = phi(pos, *e.T) > 0
    to_centre = e[:, :2] - pos
    # Every robot outside is pulled towards its ellipse (towards its side of the boundary),
    # bounded by the wall's peak force plus k_return.
    assert np.all(np.sum(ref[outside] * to_centre[outside], axis=1) > 0)
    peak = gains[0] * np.sqrt(2 * gains[2] / np.e) + k_ret
    assert np.all(np.hypot(*ref.T) <= peak[group] * (1 + 1e-9))
    # Far out it is k_return exactly; inside, eq. 3 as the paper has it (k_return changes
    # nothing there).
    far = np.hypot(*to_centre.T) > 20
    np.testing.assert_allclose(np.hypot(*ref[far].T), k_ret[group[far]], rtol=1e-12)
    paper, _, _ = robot_control_reference(pos, vel, group, rad, ellipses, *gains)
    np.testing.assert_array_equal(ref[~outside], paper[~outside])


@pytest.mark.parametrize("beyond", [1.0, 5.0, 50.0])
def test_robots_far_outside_their_ellipse_rejoin(beyond):
    # The aggregation scenario (one group, semi-axes 5.5 m) driven by the Controller over a
    # plain double integrator of this test's own, four robots placed beyond the boundary.
    sc, _ = load_scenario("aggregation")
    sc = sc.with_overrides(seed=3)
    state, _ = initial_state(sc)
    ctl = Controller.from_scenario(sc)
    pos, vel = state.positions.copy(), state.velocities.copy()
    e = ctl.params[0]
    for k, a in enumerate((0.3, 2.0, 3.6, 5.0)):
        pos[k] = [(e[3] + beyond) * math.cos(a), (e[3] + beyond) * math.sin(a)]
    dt, top = sc.simulation.dt, sc.simulation.max_speed
    # 50 m at the default return speed (0.6 m/s), and a margin.
    steps = int((beyond / 0.6 + 30) / dt)
    back = None
    for step in range(steps):
        u = ctl.commands(pos, vel, state.group, state.radius)
        want = vel + u * dt
        speed = np.hypot(*want.T)[:, None]
        want = np.where(speed > top, want * top / np.maximum(speed, 1e-12), want)
        vel, _, _ = ctl.safe_velocities(pos, vel, state.group, state.radius, want, dt,
                                        max_speed=top)  # fmt: skip
        pos = pos + vel * dt
        ctl.advance(dt)
        if step % 50 == 0:
            p = ctl.params[0]
            if contains(pos[:4], *np.repeat(p[None], 4, axis=0).T).all():
                back = step
                break
    assert back is not None, f"not back after {steps} steps: {np.round(pos[:4], 2)}"
    # And as in the paper (no return term) they are lost for good.
    paper = sc.as_in_the_paper()
    ctl = Controller.from_scenario(paper)
    pos, vel = state.positions.copy(), state.velocities.copy()
    for k, a in enumerate((0.3, 2.0, 3.6, 5.0)):
        pos[k] = [(e[3] + beyond) * math.cos(a), (e[3] + beyond) * math.sin(a)]
    for _ in range(min(steps, 3000)):
        vel = vel + ctl.commands(pos, vel, state.group, state.radius) * dt
        pos = pos + vel * dt
        ctl.advance(dt)
    p = ctl.params[0]
    assert not contains(pos[:4], *np.repeat(p[None], 4, axis=0).T).any()


def test_the_wait_factor_slows_then_stops_a_group_losing_robots():
    assert wait_factor(1.0, 0.9) == 1.0 and wait_factor(0.9, 0.9) == 1.0
    assert wait_factor(0.85, 0.9) == pytest.approx(0.5)
    assert wait_factor(0.8, 0.9) == 0.0 and wait_factor(0.1, 0.9) == 0.0
    assert wait_factor(0.0, 0.0) == 1.0  # off: the paper's abstraction never waits


@pytest.mark.parametrize("engine", ["numba", "reference"])
def test_a_group_whose_robots_are_outside_waits_for_them(engine):
    sc, _ = load_scenario("deviation-2groups")
    sc = sc.with_overrides(engine=engine)
    ctl = Controller.from_scenario(sc)
    start = ctl.params.copy()
    ctl.coherence = np.array([0.5, 1.0])  # group 0 has lost half its robots
    for _ in range(200):
        ctl.advance(sc.simulation.dt)
    moved = np.hypot(*(ctl.params[:, :2] - start[:, :2]).T)
    assert moved[0] == 0.0 and moved[1] > 0.5
    ctl.group_gains.cohesion_wait[:] = 0.0  # off: it goes
    for _ in range(200):
        ctl.advance(sc.simulation.dt)
    assert np.hypot(*(ctl.params[0, :2] - start[0, :2])) > 0.5


def test_the_engine_measures_each_groups_coherence():
    sc, _ = load_scenario("deviation-2groups")
    w = swarmnav.make(sc, max_steps=5)
    st = w.engine.state
    pos = st.positions.copy()
    idx = np.flatnonzero(st.group == 0)[:6]
    pos[idx] = [30.0, 30.0]  # six of group 0's 24 robots far away
    pos[idx, 0] += np.arange(6)
    w.engine.state.positions = pos
    w.step(1)
    np.testing.assert_allclose(w.controller.coherence, [18 / 24, 1.0])


def test_stranded_robots_are_counted():
    # Ellipses passing through each other (no congestion control) squeeze their robots out:
    # as in the paper most stay out for good; with the return term most come back (a few stay
    # caught between the two crowds, whose ellipses wait for them); with the hierarchy none
    # leaves.
    sc, _ = load_scenario("deviation-2groups")
    paper = swarmnav.World(sc.as_in_the_paper().with_overrides(method="abstraction-only"))
    lost = paper.run().metrics
    assert lost["stranded_robots"] > 0 and lost["max_time_outside_s"] > 10.0
    assert lost["max_time_outside_s"] == pytest.approx(lost["steps"] * sc.simulation.dt,
                                                       rel=0.2)  # fmt: skip
    back = swarmnav.make(sc, method="abstraction-only").run().metrics
    assert back["stranded_robots"] < 0.5 * lost["stranded_robots"]
    assert back["cohesion"] > lost["cohesion"] + 0.5
    kept = swarmnav.make(sc).run().metrics
    assert kept["stranded_robots"] == 0 and kept["max_time_outside_s"] < 1.0, kept


def _building(seed: int, folder) -> Scenario:
    # A generated office: rooms off a corridor through 0.8-1.0 m doorways. One planned group
    # of 8 robots (radius 0.07 m, ellipse 0.5 m, margin 0.1 m, every other value the default)
    # from the room farthest left to the room farthest right.
    m = generate_map("office", seed)
    path = m.write(folder / "office.yaml")
    grid = m.grid()
    clear = clearance_map(grid)
    rooms = sorted(m.features["rooms"], key=lambda r: 0.5 * (r[0] + r[2]))

    def roomiest(rect) -> list[float]:
        # The room's point farthest from any obstacle (rooms have speckle and ragged walls).
        res, (ox, oy) = grid.resolution, grid.origin
        i0, i1 = int((rect[1] - oy) / res), int((rect[3] - oy) / res)
        j0, j1 = int((rect[0] - ox) / res), int((rect[2] - ox) / res)
        i, j = np.unravel_index(np.argmax(clear[i0:i1, j0:j1]), (i1 - i0, j1 - j0))
        return [ox + (j0 + j + 0.5) * res, oy + (i0 + i + 0.5) * res, 0.0, 0.5, 0.5]

    start, goal = roomiest(rooms[0]), roomiest(rooms[-1])
    x0, y0, x1, y1 = m.features["building"]
    return Scenario.model_validate({
        "name": f"office-{seed}",
        "world": {"xmin": x0, "xmax": x1, "ymin": y0, "ymax": y1},
        "map": {"grid": str(path)},
        "groups": [{
            "name": "g", "plan": True, "ellipse": start, "target": goal,
            "robots": {"count": 8, "radius": 0.07,
                       "distribution": {"kind": "normal", "std": [0.2, 0.2]}},
        }],
        "planning": {"margin": 0.1},
        "simulation": {"max_steps": 40000, "seed": seed},
    })  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize(
    "seed", [3, pytest.param(11, marks=pytest.mark.acceptance),
             pytest.param(17, marks=pytest.mark.acceptance)],
)  # fmt: skip
def test_one_group_keeps_its_robots_through_the_doors_of_a_generated_building(seed, tmp_path):
    sc = _building(seed, tmp_path)
    world = swarmnav.World(sc, str(tmp_path / "office-scenario.yaml"))
    assert world.path_found
    metrics = world.run().metrics
    assert metrics["completed"], metrics
    assert metrics["cohesion"] == 1.0 and metrics["stranded_robots"] == 0, metrics
    assert metrics["contacts"] == 0 and metrics["contact_corrections"] == 0, metrics
    ellipse = Ellipse(*world.controller.params[0])
    assert ellipse.contains(world.state.positions).all()
