"""The scripts in examples/ run, and say what they are meant to show."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _run(name: str, *args: str) -> str:
    r = subprocess.run([sys.executable, str(EXAMPLES / name), *args], capture_output=True,
                       text=True, check=False, timeout=300)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return r.stdout


def test_there_are_the_four_examples():
    assert {p.name for p in EXAMPLES.glob("*.py")} >= {
        "world_loop.py", "controller_double_integrator.py", "custom_group_hook.py",
        "plan_on_a_map.py"}  # fmt: skip


def test_world_loop(tmp_path):
    out = _run("world_loop.py", str(tmp_path))
    assert "completed: True" in out and "contacts 0" in out
    assert (tmp_path / "world_loop.png").read_bytes()[:4] == b"\x89PNG"


def test_controller_driving_a_double_integrator_of_its_own():
    out = _run("controller_double_integrator.py")
    assert re.search(r"all 48 robots in their goal regions after \d+ steps", out)
    closest = float(re.search(r"came: ([0-9.]+) m apart", out).group(1))
    assert closest >= 0.4  # never touching: robots of radius 0.2


@pytest.mark.slow
def test_custom_group_hook():
    out = _run("custom_group_hook.py")
    assert out.count("completed True") == 2 and "contacts 0" in out
    drift = float(re.search(r"up to ([0-9.]+) m", out).group(1))
    assert drift > 0.2


def test_plan_on_a_map(tmp_path):
    out = _run("plan_on_a_map.py", str(tmp_path))
    m = re.search(r"the centre travels ([0-9.]+) m \(the roadmap's path: ([0-9.]+) m\)", out)
    assert m and float(m.group(1)) <= float(m.group(2))
    assert "margin 0.237 m" in out
    assert (tmp_path / "plan.png").read_bytes()[:4] == b"\x89PNG"
    assert (tmp_path / "office.yaml").exists() and (tmp_path / "office.pgm").exists()


def test_rl_baseline_reproduces_swarmnav_run_through_the_env():
    pytest.importorskip("gymnasium")
    pytest.importorskip("pettingzoo")
    out = _run("rl_baseline.py")
    env = int(re.search(r"through the env: completed at step (\d+)", out).group(1))
    alone = int(re.search(r"swarmnav run: completed at step (\d+)", out).group(1))
    assert abs(env - alone) <= 1 and "within one step: True" in out
