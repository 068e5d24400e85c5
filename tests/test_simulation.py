"""Whole runs: the bundled scenarios, determinism, and the compiled engine against the reference."""

import numpy as np
import pytest

from swarmnav.experiments.runner import run_scenario
from swarmnav.scenario import Scenario, load_scenario
from swarmnav.sim.placement import PlacementError, assign_groups, place_robots
from swarmnav.sim.recorder import Recorder
from swarmnav.world import World


def _scenario(name: str, **over) -> Scenario:
    sc, _ = load_scenario(name)
    return sc.with_overrides(**over)


def test_aggregation_gathers_the_swarm_without_contacts():
    result = run_scenario(_scenario("aggregation"))
    m = result.metrics
    assert m["completed"] and m["completion_step"] is not None
    assert m["cohesion"] >= 0.95
    assert m["contacts"] == 0
    assert m["min_pair_distance"] >= 2 * m["robot_radius"]
    # It really went through the formations: the final ellipse is the last waypoint.
    np.testing.assert_allclose(result.sim.state.params[0], [0, 0, 1.570796, 5.2, 1.0], atol=0.06)


def test_same_seed_gives_the_same_trajectory_bit_for_bit():
    a = run_scenario(_scenario("aggregation", max_steps=300, seed=5)).recording
    b = run_scenario(_scenario("aggregation", max_steps=300, seed=5)).recording
    c = run_scenario(_scenario("aggregation", max_steps=300, seed=6)).recording
    for key in ("positions", "velocities", "params", "group"):
        np.testing.assert_array_equal(a[key], b[key])
    assert not np.array_equal(a["positions"], c["positions"])


def test_resolved_scenario_reproduces_the_run(tmp_path):
    sc = _scenario("arc", max_steps=200, seed=3)
    again = Scenario.model_validate(__import__("yaml").safe_load(sc.to_yaml()))
    assert again == sc
    a = run_scenario(sc).recording["positions"]
    b = run_scenario(again).recording["positions"]
    np.testing.assert_array_equal(a, b)


def test_compiled_engine_matches_the_reference_engine():
    # Two groups, contacts and repulsion active: the straightforward NumPy/cKDTree step and the
    # numba cell-list step must give the same trajectory.
    sc = _scenario("aggregation", max_steps=150, seed=2, record_stride=1)
    d = sc.model_dump(mode="json")
    d["groups"][0]["robots"]["count"] = 30
    d["groups"].append(
        {**d["groups"][0], "name": "other", "ellipse": [9, 0, 0.5, 3, 2], "waypoints": None,
         "target": [3, 0, 0.5, 3, 2]}
    )  # fmt: skip
    d["groups"][1]["robots"] = {**d["groups"][1]["robots"], "distribution": {"kind": "normal"}}
    d["world"]["xmax"] = 15
    fast = Scenario.model_validate(d)
    d["simulation"]["engine"] = "reference"
    slow = Scenario.model_validate(d)
    a = run_scenario(fast)
    b = run_scenario(slow)
    assert a.sim.state.n_groups == 2
    np.testing.assert_allclose(a.recording["positions"], b.recording["positions"], atol=1e-9)
    np.testing.assert_allclose(a.recording["velocities"], b.recording["velocities"], atol=1e-9)
    assert a.metrics["contacts"] == b.metrics["contacts"]


def test_groups_are_fixed_by_containment_and_outsiders_are_reported():
    ellipses = np.array([[0, 0, 0, 2, 1], [5, 0, 0, 1, 1]], dtype=float)
    pts = np.array([[0.5, 0.2], [5.2, 0.1], [2.6, 0.0], [-10, 0]])
    group, outside = assign_groups(pts, ellipses)
    assert group[:2].tolist() == [0, 1]
    assert group[2] == 0  # nearer, in normalised distance, to the first ellipse's boundary
    assert outside == 2


def test_placement_is_seeded_non_overlapping_and_inside(rng):
    e = np.array([1.0, -1.0, 0.4, 3.0, 2.0])
    a = place_robots(np.random.default_rng(4), 50, 0.2, "normal", centre=(1, -1), inside=e)
    b = place_robots(np.random.default_rng(4), 50, 0.2, "normal", centre=(1, -1), inside=e)
    np.testing.assert_array_equal(a, b)
    from scipy.spatial.distance import pdist

    assert pdist(a).min() >= 0.45 - 1e-12
    from swarmnav import Ellipse

    shrunk = Ellipse(1.0, -1.0, 0.4, 2.8, 1.8)
    assert shrunk.contains(a).all()
    grid = place_robots(rng, 30, 0.2, "grid", region=(0, 0, 4, 4))
    assert len(grid) == 30 and pdist(grid).min() >= 0.45 - 1e-9
    with pytest.raises(PlacementError):
        place_robots(rng, 500, 0.2, "uniform", region=(0, 0, 1, 1))


def test_recorder_keeps_every_stride_th_state():
    sim = World(_scenario("aggregation", max_steps=50)).engine
    rec = Recorder(stride=7)
    rec.maybe_record(sim, force=True)
    for _ in range(30):
        sim.step()
        rec.maybe_record(sim)
    rec.maybe_record(sim, force=True)
    assert rec.steps == [0, 7, 14, 21, 28, 30]
    np.testing.assert_array_equal(rec.positions[-1], sim.state.positions)
    assert rec.positions[-1] is not sim.state.positions
