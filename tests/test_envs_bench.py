"""swarmnav bench --env: the vector env's figures beside the batch's, as JSON lines."""

import json

import pytest

from _util import one_line_error, swarmnav_here

pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")


def test_bench_env_prints_the_vector_envs_figures_beside_the_batchs():
    r = swarmnav_here("bench", "--env", "--worlds", "1,3", "--env-steps", "2")
    assert r.returncode == 0, r.stderr
    lines = [json.loads(x) for x in r.stdout.splitlines()]
    assert [x["benchmark"] for x in lines] == ["batched_worlds", "vector_env", "vector_env",
                                               "batched_worlds"]  # fmt: skip
    batch, one, three = lines[0], lines[1], lines[2]
    assert batch["worlds"] == 3 and batch["steps"] == 30  # the env's steps, untimed one too
    assert batch["robot_steps"] == 3 * 48 * 30
    assert [one["worlds"], three["worlds"]] == [1, 3]
    # Two env steps of 10 engine steps each, two agents and 48 robots per world.
    assert three["robot_steps"] == 3 * 48 * 20 and three["agents_per_world"] == 2
    for x in (one, three):
        assert x["agent_steps_per_s"] == pytest.approx(x["env_steps_per_s"] * 2, rel=1e-3)
        assert x["fraction_of_batched"] == pytest.approx(
            x["robot_steps_per_s"] / batch["robot_steps_per_s"], abs=1e-3
        )


def test_bench_env_rejects_other_modes_and_bad_sizes():
    one_line_error(swarmnav_here("bench", "--env", "--sweep"), "--env")
    one_line_error(swarmnav_here("bench", "--env", "--worlds", "0"), "--worlds")
