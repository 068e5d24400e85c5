"""The world a user drives: make, step, done, state, metrics, render; the same runs as the CLI's."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import swarmnav
from swarmnav.scenario import ScenarioError, bundled_names, load_scenario
from swarmnav.world import World

# Timings and planning times differ from run to run; everything else must not.
UNTIMED = ("wall_time_s", "robot_steps_per_s")


def _untimed(metrics: dict) -> dict:
    out = {k: v for k, v in metrics.items() if k not in UNTIMED}
    out["plans"] = {
        g: {k: v for k, v in p.items() if not k.endswith("_s")}  # timings: *_s
        for g, p in metrics["plans"].items()
    }
    return json.loads(json.dumps(out))  # as metrics.json has them


#: The bundled runs `make test` makes both ways: one of each kind (a settled group, groups that
#: deviate, a map with a planned group, differential drives, several planned groups on a map);
#: `make acceptance` makes every other one.
FAST = ("aggregation", "deviation-2groups", "rooms", "epuck-aggregation", "corridor-swap")
#: Seeds other than the scenario's own: corridor-swap's seed 3 is scheduled at once (seed 0
#: finds no order, after its detours' plans, about 20 s).
SEEDS = {"corridor-swap": 3}


@pytest.mark.parametrize(
    "name",
    [n if n in FAST else pytest.param(n, marks=pytest.mark.acceptance) for n in bundled_names()],
)
def test_the_five_line_world_loop_gives_the_metrics_of_swarmnav_run(name, tmp_path):
    seed = SEEDS.get(name)
    world = swarmnav.make(name) if seed is None else swarmnav.make(name, seed=seed)
    while not world.done():
        world.step()
    mine = world.metrics()
    out = tmp_path / name
    flags = [] if seed is None else ["--seed", str(seed)]
    r = subprocess.run(
        [sys.executable, "-m", "swarmnav.cli", "run", name, "--out", str(out), "--no-render",
         *flags],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    theirs = json.loads((out / "metrics.json").read_text())
    assert _untimed(mine) == _untimed(theirs)
    assert mine["steps"] == world.step_count > 0
    assert mine["completed"] and mine["completion_step"] == mine["steps"]


@pytest.mark.parametrize(
    ("name", "method", "steps"),
    [("deviation-2groups", "coordinated", None), ("deviation-2groups", "uncoordinated", None),
     ("aggregation", None, None), ("circle-6groups", "abstraction-only", 1500),
     # On maps: the walls, and the traffic rules' quiet steps, compiled; in corridor-swap's
     # and crossroads' first steps the rules act too (holds, deadlocks, yields, corrections).
     ("rooms", None, None), ("corridor-swap", "coordinated", 3000),
     ("crossroads", "coordinated", 4000)],
)  # fmt: skip
def test_compiled_stretches_of_steps_equal_steps_from_python(name, method, steps):
    # world.run() makes whole stretches of steps and their observers in compiled code; with
    # compiled off, every step and its observers (NumPy) are made from Python. Same bits.
    over = {"max_steps": steps} if steps else {}
    over.update({"seed": SEEDS[name]} if name in SEEDS else {})
    scenario, _ = load_scenario(name)
    if name == "crossroads":
        # Looking for an order (its detours' plans, about 45 s) is time spent on what this
        # test does not look at: without one its first steps have the rules' deadlocks and
        # corrections. The corridor swap's holds are its schedule's.
        scenario = scenario.model_copy(
            update={"traffic": scenario.traffic.model_copy(update={"schedule": False})}
        )
    runs = []
    for compiled in (True, False):
        world = swarmnav.make(scenario, method=method, **over)
        world.compiled = compiled
        runs.append(world.run())
    a, b = runs
    assert _untimed(a.metrics) == _untimed(b.metrics)
    assert a.series == b.series and len(a.series["time"]) > 10
    if name in ("corridor-swap", "crossroads"):
        m = a.metrics
        assert m["deadlocks_detected"] + m["free_space_corrections"] + m["holds"] > 0
    for key in a.recording:
        np.testing.assert_array_equal(a.recording[key], b.recording[key])


def test_step_counts_state_and_done():
    world = swarmnav.make("deviation-2groups", max_steps=120, seed=2)
    st = world.state
    assert st.positions.shape == (48, 2) and st.velocities.shape == (48, 2)
    assert st.group.shape == (48,) and st.radius.shape == (48,)
    assert st.params.shape == (2, 5) and st.ellipses is st.params
    start = st.positions.copy()
    assert world.step(50) == 50 and world.step_count == 50 and not world.done()
    assert not np.array_equal(world.state.positions, start)
    assert world.step(500) == 70 and world.done()  # never past max_steps
    assert world.step() == 0
    m = world.metrics()
    assert m["steps"] == 120 and m["seed"] == 2 and not m["completed"]
    rec = world.recording()
    assert rec["steps"][0] == 0 and rec["steps"][-1] == 120
    np.testing.assert_array_equal(rec["positions"][0], start)


def test_make_takes_names_files_and_scenarios_and_reports_bad_overrides(tmp_path):
    sc, path = load_scenario("arc")
    for spec in ("arc", path, sc):
        w = swarmnav.make(spec, max_steps=5)
        assert w.scenario.name == "arc" and w.scenario.simulation.max_steps == 5
    with pytest.raises(ScenarioError, match=r"simulation\.dt"):
        swarmnav.make("arc", dt=-1)
    with pytest.raises(ScenarioError, match=r"simulation\.colour: unknown key"):
        swarmnav.make("arc", colour="red")
    with pytest.raises(ScenarioError, match="method"):
        swarmnav.make("arc", method="telepathy")


def test_the_world_owns_the_map_robots_stay_out_of_the_walls():
    # The map is part of the world: the group is planned around the obstacles and its robots
    # never end up inside one.
    from shapely import contains_xy

    world = swarmnav.make("obstacles", max_steps=1500)
    assert world.plans["swarm"]["found"] and world.obstacles is not None
    assert world.controller.paths.waypoints.shape[1] > 10  # the densified path, not the bare target
    geometry = world.obstacles.geometry
    while not world.done():
        world.step(100)
        assert not contains_xy(geometry, *world.state.positions.T).any()
    assert world.metrics()["robot_obstacle_contacts"] == 0


def test_render_draws_on_a_given_axes_or_its_own_figure_without_pyplot():
    code = (
        "import sys, matplotlib\n"
        "raw = lambda: dict.__getitem__(matplotlib.rcParams, 'backend')  # not resolved\n"
        "before = raw()\n"
        "import swarmnav\n"
        "w = swarmnav.make('obstacles', max_steps=3)\n"
        "w.step(3)\n"
        "ax = w.render()\n"
        "assert len(ax.patches) >= 2 and len(ax.collections) >= 1\n"
        "ax.figure.savefig(sys.argv[1])\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
        "assert raw() == before, (before, raw())\n"
    )
    import tempfile

    with tempfile.NamedTemporaryFile(suffix=".png") as f:
        # A backend of the caller's (svg) that swarmnav must leave alone.
        env = {**os.environ, "MPLBACKEND": "svg"}
        r = subprocess.run([sys.executable, "-c", code, f.name], capture_output=True, text=True,
                           check=False, env=env)  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert open(f.name, "rb").read(4) == b"\x89PNG"


def test_importing_swarmnav_is_light():
    code = "import sys, swarmnav; print([m for m in ('numba', 'matplotlib') if m in sys.modules])"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert r.stdout.strip() == "[]"


def test_a_world_drives_a_robot_model_of_its_own():
    # Any RobotModel: here swarmnav's double integrator as a separate object, driven through
    # measure, command, apply; the groups come from where the robots start.
    from swarmnav.sim.placement import initial_state

    sc, _ = load_scenario("deviation-2groups")
    state, _ = initial_state(sc)
    robots = swarmnav.DoubleIntegrator(state.positions, radius=state.radius)
    world = swarmnav.make(sc, robots=robots)
    np.testing.assert_array_equal(world.state.group, state.group)
    world.run()
    m = world.metrics()
    assert m["completed"] and m["contacts"] == 0
    assert world.state.positions is robots.positions


def test_a_path_that_is_not_found_is_reported_and_nothing_runs(tmp_path):
    sc, _ = load_scenario("corridor")
    data = sc.model_dump(mode="json")
    data["planning"]["vertices"] = 10  # far too few to cross the gap
    world = World(type(sc).model_validate(data))
    assert world.done() and not world.path_found
    assert world.step(10) == 0
    m = world.run().metrics
    assert m["steps"] == 0 and not m["completed"] and not m["plans"]["swarm"]["found"]
