"""The command line: outputs of a run, and one-line errors with exit status 2 on bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
import yaml

from _util import GOOD
from _util import swarmnav_here as in_process


def swarmnav(*args: str, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "swarmnav.cli", *args],
        capture_output=True, text=True, cwd=cwd, check=False,
    )  # fmt: skip


def test_run_writes_every_output(tmp_path):
    scen = tmp_path / "tiny.yaml"
    scen.write_text(GOOD)
    out = tmp_path / "out"
    r = swarmnav("run", str(scen), "--out", str(out), "--seed", "3", "--steps", "40")
    assert r.returncode == 0, r.stderr
    m = json.loads((out / "metrics.json").read_text())
    for key in ("n_robots", "steps", "completed", "completion_step", "min_pair_distance",
                "robot_radius", "contacts", "cohesion", "wall_time_s", "seed"):  # fmt: skip
        assert key in m
    assert m["n_robots"] == 8 and m["steps"] == 40 and m["seed"] == 3
    resolved = yaml.safe_load((out / "scenario.yaml").read_text())
    assert resolved["simulation"]["seed"] == 3 and resolved["simulation"]["max_steps"] == 40
    assert resolved["groups"][0]["gains"]["k1"] > 0  # defaults written out
    traj = np.load(out / "trajectory.npz")
    assert traj["positions"].shape[1:] == (8, 2)
    assert traj["params"].shape[1:] == (1, 5)
    for name in ("snapshots.png", "animation.gif"):
        assert (out / name).read_bytes()[:4] in (b"\x89PNG", b"GIF8")
    # Running the resolved scenario again gives the same trajectory.
    out2 = tmp_path / "again"
    r = swarmnav("run", str(out / "scenario.yaml"), "--out", str(out2), "--no-render")
    assert r.returncode == 0, r.stderr
    np.testing.assert_array_equal(np.load(out2 / "trajectory.npz")["positions"],
                                  traj["positions"])  # fmt: skip
    assert not (out2 / "animation.gif").exists()


def test_scenarios_lists_the_bundled_ones():
    r = swarmnav("scenarios")
    assert r.returncode == 0
    names = [line.split()[0] for line in r.stdout.splitlines()]
    assert {"aggregation", "arc"} <= set(names)


BAD = {
    "syntax": ("name: x\ngroups: [\n  - {name: a\n", "line "),
    "type": (GOOD.replace("count: 8", "count: many"), "groups[0].robots.count"),
    "range": (GOOD.replace("radius: 0.2", "radius: -1"), "groups[0].robots.radius"),
    "unknown": (GOOD.replace("name: tiny", "name: tiny\ncolour: red"), "colour"),
    "semiaxis": (GOOD.replace("[1, 0, 0, 1.5, 1.2]", "[1, 0, 0, 0, 1.2]"), "groups[0].target"),
    "short": (GOOD.replace("[1, 0, 0, 1.5, 1.2]", "[1, 0, 0]"), "groups[0].target"),
    "empty": ("", "(root)"),
    "missing_groups": ("name: x\n", "groups"),
    "not_mapping": ("- 1\n- 2\n", "(root)"),
    "dt": (GOOD.replace("max_steps: 60", "max_steps: 60, dt: 0"), "simulation.dt"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_scenarios_give_one_line_and_exit_2(tmp_path, case):
    text, field = BAD[case]
    f = tmp_path / f"{case}.yaml"
    f.write_text(text)
    r = in_process("run", str(f), "--out", str(tmp_path / "o"))  # (the command's own code)
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {f}: {field}"), lines[0]
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_bench_rejects_an_unknown_comparison():
    r = in_process("bench", "--robots", "100", "--compare", "gazebo")
    assert r.returncode == 2 and r.stderr.startswith("error: --compare")
    r = in_process("bench", "--robots", "100", "--groups", "1,many")
    assert r.returncode == 2 and r.stderr.startswith("error: --groups")
    r = in_process("bench", "--robots", "100,0")
    assert r.returncode == 2 and r.stderr.startswith("error: --robots: give at least one value")


def test_missing_file_and_bad_options(tmp_path):
    r = swarmnav("run", str(tmp_path / "nope.yaml"))
    assert r.returncode == 2 and r.stderr.startswith(f"error: {tmp_path / 'nope.yaml'}: (file)")
    r = swarmnav("run", "aggregation", "--steps", "0")
    assert r.returncode == 2 and "--steps" in r.stderr


def test_a_folder_named_like_a_bundled_scenario_does_not_hide_it(tmp_path, monkeypatch):
    from swarmnav.scenario import ScenarioError, bundled_path, load_scenario

    monkeypatch.chdir(tmp_path)
    (tmp_path / "arc").mkdir()  # e.g. the results of an earlier `swarmnav run arc --out arc`
    scenario, path = load_scenario("arc")
    assert path == bundled_path("arc") and scenario.name == "arc"
    (tmp_path / "mine").mkdir()  # a folder that is no bundled name is still an error
    with pytest.raises(ScenarioError, match="is a directory"):
        load_scenario("mine")
    (tmp_path / "aggregation").write_text("name: [unclosed\n")  # a file of that name wins
    with pytest.raises(ScenarioError, match="aggregation"):
        load_scenario("aggregation")
