"""``import swarmnav``: its names load on first use, each the object of the module that holds
it, and importing it loads none of them (so it changes nothing of the caller's)."""

import subprocess
import sys

import swarmnav


def test_every_exported_name_is_its_modules_object():
    import importlib

    assert swarmnav.__all__ == sorted(swarmnav._EXPORTS)
    for name, module in swarmnav._EXPORTS.items():
        assert getattr(swarmnav, name) is getattr(importlib.import_module(module), name), name
        assert getattr(swarmnav, name).__doc__, f"{name} has no docstring"


def test_importing_swarmnav_loads_nothing_heavy():
    code = ("import sys, swarmnav; print(sorted(m for m in ('numba', 'matplotlib', "
            "'swarmnav.world', 'swarmnav.sim.engine') if m in sys.modules))")  # fmt: skip
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       check=True)  # fmt: skip
    assert r.stdout.strip() == "[]"


def test_both_engines_are_engines_and_say_which_is_fused():
    from swarmnav.sim.loop import ControlLoop
    from swarmnav.sim.protocol import Engine, FusedEngine, is_fused

    fused = swarmnav.make("deviation-2groups").engine
    loop = swarmnav.make("epuck-aggregation").engine  # differential drives: a ControlLoop
    assert isinstance(loop, ControlLoop)
    for engine, expected in ((fused, True), (loop, False)):
        assert isinstance(engine, Engine)
        assert isinstance(engine, FusedEngine) == expected == is_fused(engine)
        engine.step()
        assert engine.step_count == 1


def test_in_goal_is_each_robot_against_its_own_groups_goal_ellipse():
    import numpy as np

    from swarmnav.scenario import goal_regions

    scenario, _ = swarmnav.load_scenario("deviation-4groups")
    controller = swarmnav.Controller.from_scenario(scenario)
    rng = np.random.default_rng(2)
    goals = goal_regions(scenario)
    group = rng.integers(0, len(goals), 400)
    pos = goals[group, :2] + rng.normal(0, 1.5, (400, 2))  # about half inside
    brute = [
        swarmnav.Ellipse(*goals[g]).contains(p[None])[0] for p, g in zip(pos, group, strict=True)
    ]
    got = controller.in_goal(pos, group)
    assert got.tolist() == brute
    assert 50 < got.sum() < 350


def test_a_bundled_map_scenario_hashes_alike_wherever_swarmnav_is():
    scenario, _ = swarmnav.load_scenario("rooms")
    here = scenario.map.grid
    data = scenario.model_dump(mode="json")
    data["map"]["grid"] = "/elsewhere/site-packages/swarmnav/data/maps/rooms.yaml"
    elsewhere = swarmnav.Scenario.model_validate(data)
    assert here != elsewhere.map.grid
    assert elsewhere.content_hash() == scenario.content_hash()
    # A map of one's own counts by its path; another bundled map is another scenario.
    data["map"]["grid"] = "/my/maps/rooms.yaml"
    assert swarmnav.Scenario.model_validate(data).content_hash() != scenario.content_hash()
    data["map"]["grid"] = here.replace("rooms.yaml", "warehouse.yaml")
    assert swarmnav.Scenario.model_validate(data).content_hash() != scenario.content_hash()
