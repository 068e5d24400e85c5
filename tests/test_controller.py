"""The controller alone: it drives robots it does not integrate, and its two forms agree."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from swarmnav import Controller
from swarmnav.control.robot import robot_control_reference
from swarmnav.geometry.ellipse import contains
from swarmnav.scenario import goal_regions, load_scenario
from swarmnav.sim.placement import initial_state


def _my_double_integrator(pos, vel, u, dt, max_speed, max_accel):
    """Semi-implicit Euler with an acceleration and a speed limit, written here, not swarmnav's
    (and with no contact pass: nothing but the control law keeps the robots apart)."""
    a = np.linalg.norm(u, axis=1, keepdims=True)
    u = np.where(a > max_accel, u * max_accel / np.maximum(a, 1e-300), u)
    vel = vel + u * dt
    v = np.linalg.norm(vel, axis=1, keepdims=True)
    vel = np.where(v > max_speed, vel * max_speed / np.maximum(v, 1e-300), vel)
    return pos + vel * dt, vel


def _contacts(pos, radius):
    pairs = cKDTree(pos).query_pairs(2 * radius.max(), output_type="ndarray")
    if not len(pairs):
        return 0
    d = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    return int((d < radius[pairs[:, 0]] + radius[pairs[:, 1]]).sum())


@pytest.mark.parametrize("name", ["aggregation", "deviation-2groups"])
def test_the_controller_drives_an_integrator_of_the_test_to_completion(name):
    sc, _ = load_scenario(name)
    sim, c = sc.simulation, sc.completion
    state, _ = initial_state(sc)
    pos, vel, group, radius = state.positions, state.velocities, state.group, state.radius
    controller = Controller.from_scenario(sc)
    goals = goal_regions(sc)[group]
    contacts, done_at = 0, None
    for step in range(1, sim.max_steps + 1):
        u = controller.commands(pos, vel, group, radius)
        pos, vel = _my_double_integrator(pos, vel, u, sim.dt, sim.max_speed, sim.max_accel)
        controller.advance(sim.dt)
        contacts += _contacts(pos, radius)
        if c.kind == "goal_region":
            done = contains(pos, *goals.T).all()
        else:
            e = controller.params[group]
            inside = contains(pos, *e.T).mean()
            speed = np.linalg.norm(vel, axis=1).mean()
            done = controller.arrived.all() and speed < c.speed and inside >= c.cohesion
        if done:
            done_at = step
            break
    assert done_at is not None, f"{name} did not complete in {sim.max_steps} steps"
    assert contacts == 0
    # It went where the scenario says: every group at (or nearly at) its last waypoint.
    np.testing.assert_allclose(controller.params[:, :2], [g.path()[-1][:2] for g in sc.groups],
                               atol=1.0)  # fmt: skip


def test_commands_are_eq_4_for_the_measured_robots(rng):
    sc, _ = load_scenario("deviation-2groups")
    state, _ = initial_state(sc)
    controller = Controller.from_scenario(sc)
    pos = state.positions + rng.normal(scale=0.05, size=state.positions.shape)
    vel = rng.normal(scale=0.2, size=pos.shape)
    u = controller.commands(pos, vel, state.group, state.radius)
    rg = controller.robot_gains
    ref, min_d, _ = robot_control_reference(
        pos, vel, state.group, state.radius, controller.params, rg.k1, rg.k2, rg.gamma, rg.delta,
        rg.k_rep,
    )  # fmt: skip
    np.testing.assert_allclose(u, ref, rtol=1e-9, atol=1e-12)
    assert controller.last_min_pair_distance == pytest.approx(min_d, rel=1e-12)
    # The reference controller gives the reference's numbers exactly.
    slow = Controller.from_scenario(sc.with_overrides(engine="reference"))
    np.testing.assert_array_equal(slow.commands(pos, vel, state.group, state.radius), ref)
    with pytest.raises(ValueError, match="group must be in"):
        controller.commands(pos, vel, state.group + 5, state.radius)
    with pytest.raises(ValueError, match="same shape"):
        controller.commands(pos, vel[:3], state.group, state.radius)


def test_uncoordinated_commands_add_each_robots_own_attraction(rng):
    sc, _ = load_scenario("deviation-2groups")
    sc = sc.with_overrides(method="uncoordinated")
    state, _ = initial_state(sc)
    controller = Controller.from_scenario(sc)
    assert not controller.robot_gains.k1.any() and controller.congestion_gain is None
    vel = np.zeros_like(state.positions)
    u = controller.commands(state.positions, vel, state.group, state.radius)
    rg = controller.robot_gains
    ref, _, _ = robot_control_reference(
        state.positions, vel, state.group, state.radius, controller.params, rg.k1, rg.k2,
        rg.gamma, rg.delta, rg.k_rep,
    )  # fmt: skip
    # At rest and far from the goal, each robot is pushed towards it at k2 * max_speed.
    pull = u - ref
    to_goal = controller.goals[state.group, :2] - state.positions
    cos = (
        np.einsum("ij,ij->i", pull, to_goal)
        / np.linalg.norm(pull, axis=1)
        / np.linalg.norm(to_goal, axis=1)
    )
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(pull, axis=1), 1.0 * 0.3, rtol=1e-9)
    # Without the abstraction the ellipses stay where they start.
    start = controller.params.copy()
    for _ in range(50):
        controller.advance(0.02)
    np.testing.assert_array_equal(controller.params, start)


def test_a_group_hook_pushes_the_groups():
    sc, _ = load_scenario("deviation-2groups")
    a, b = Controller.from_scenario(sc), Controller.from_scenario(sc)
    b.group_hook = lambda c: np.tile([0.0, 0.2], (c.n_groups, 1))  # a wind towards +y
    for _ in range(200):
        a.advance(0.02)
        b.advance(0.02)
    lift = b.params[:, 1] - a.params[:, 1]
    assert (lift > 0.1).all()
    np.testing.assert_allclose(b.params[:, 0], a.params[:, 0], atol=0.2)  # the speed limit


def test_the_compiled_step_reads_each_gain_by_its_name():
    from swarmnav.control.abstraction_kernels import GroupGains
    from swarmnav.scenario import load_scenario

    sc, _ = load_scenario("deviation-2groups")
    ctl = Controller.from_scenario(sc)
    assert ctl.implementation != "reference"  # the compiled advance_groups
    # The compiled loop reads the controller's own gains, not copies.
    assert ctl.group_arrays(ctl.params, ctl.rates, None).gains is ctl.group_gains
    assert isinstance(ctl.group_gains, GroupGains)
    # A centre speed limit of 0 for group 1 alone: it keeps its centre, group 0 moves.
    ctl.group_gains.max_speed[1] = 0.0
    before = ctl.params.copy()
    for _ in range(20):
        ctl.advance(0.05)
    assert np.array_equal(ctl.params[1, :2], before[1, :2])
    assert not np.array_equal(ctl.params[0, :2], before[0, :2])
