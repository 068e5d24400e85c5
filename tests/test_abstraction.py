"""The abstraction's controllers: shortest way modulo pi, limits, convergence, waypoints."""

import math

import numpy as np

from swarmnav.control.abstraction import config_error, integrate_abstraction, pd_accel
from swarmnav.control.controller import Controller
from swarmnav.scenario import AbstractionGains, Group, Robots
from swarmnav.sim.engine import Simulator
from swarmnav.sim.state import SwarmState


def _run(params, target, steps, max_speed=0.3, max_ang=0.3, max_shape=0.3, dt=0.05):
    p = np.array([params], dtype=float)
    v = np.zeros_like(p)
    tgt = np.array([target], dtype=float)
    one = np.ones(1)
    history = []
    for _ in range(steps):
        a = pd_accel(p, v, tgt, one, 2 * one)
        p, v = integrate_abstraction(p, v, a, dt, max_speed * one, 0.5 * one, max_ang * one,
                                     max_shape * one)  # fmt: skip
        history.append((p.copy(), v.copy()))
    return p[0], v[0], history


def test_theta_error_is_taken_the_shortest_way_modulo_pi():
    e = config_error(np.array([[0, 0, 0.1, 1, 1]]), np.array([[0, 0, math.pi - 0.1, 1, 1]]))
    assert math.isclose(e[0, 2], -0.2, abs_tol=1e-12)
    e = config_error(np.array([[0, 0, -1.5, 1, 1]]), np.array([[0, 0, 1.5, 1, 1]]))
    assert math.isclose(e[0, 2], 3.0 - math.pi, abs_tol=1e-12)


def test_controller_converges_and_turns_the_short_way():
    p, _v, hist = _run([0, 0, 0.1, 2, 1], [3, -2, math.pi - 0.2, 1, 2.5], 2000)
    assert np.allclose(p[[0, 1, 3, 4]], [3, -2, 1, 2.5], atol=1e-3)
    # 0.1 -> pi - 0.2 the short way is -0.3 rad: theta never goes above its start.
    thetas = np.array([h[0][0, 2] for h in hist])
    assert thetas.max() <= 0.1 + 1e-12
    assert math.isclose(p[2], -0.2, abs_tol=1e-3)


def test_speed_limits_hold_at_every_step():
    _, _, hist = _run([0, 0, 0, 1, 1], [50, 40, 3, 6, 0.5], 600, 0.25, 0.1, 0.2)
    rates = np.array([h[1][0] for h in hist])
    assert np.hypot(rates[:, 0], rates[:, 1]).max() <= 0.25 + 1e-12
    assert np.abs(rates[:, 2]).max() <= 0.1 + 1e-12
    assert np.abs(rates[:, 3:]).max() <= 0.2 + 1e-12
    assert np.hypot(rates[-1, 0], rates[-1, 1]) > 0.24  # saturated while far away


def test_semi_axes_never_reach_zero():
    _p, _, hist = _run([0, 0, 0, 1, 1], [0, 0, 0, -5, 0.0001], 400, max_shape=2.0)
    assert min(h[0][0, 3:].min() for h in hist) > 0


def test_waypoints_are_followed_in_order():
    wps = [[2.0, 0, 0, 1, 1], [2.0, 2.0, 0, 1, 1], [0, 2.0, 0, 1, 1]]
    group = Group(name="g", robots=Robots(count=1), ellipse=[0.0, 0, 0, 1, 1], waypoints=wps,
                  controller=AbstractionGains(position_tol=0.05))  # fmt: skip
    for engine in ("numba", "reference"):
        controller = Controller([group], engine=engine)  # no robot needed: it moves on its own
        seen = []
        for _ in range(3000):
            controller.advance(0.02)
            seen.append(int(controller.waypoint_index[0]))
            if controller.arrived[0]:
                break
        assert controller.arrived[0]
        assert seen == sorted(seen) and set(seen) == {0, 1, 2}
        np.testing.assert_allclose(controller.params[0, :2], [0, 2.0], atol=0.05)


def test_an_empty_swarm_still_moves_its_abstraction():
    group = Group(name="g", robots=Robots(count=1), ellipse=[0.0, 0, 0, 1, 1],
                  target=[2.0, 0, 0, 1, 1])  # fmt: skip
    state = SwarmState(np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0, np.int64),
                       np.zeros(0), np.array([[0.0, 0, 0, 1, 1]]), np.zeros((1, 5)))  # fmt: skip
    sim = Simulator(state, Controller([group]))
    for _ in range(600):
        sim.step()
    assert sim.arrived[0] and sim.step_count == 600
    np.testing.assert_allclose(sim.state.params[0, :2], [2.0, 0], atol=0.1)
