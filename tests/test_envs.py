"""The learning environments (swarmnav.envs): the ecosystem's checkers, seeding, faithfulness to
the world, the vector env's batch and autoreset, bad input."""

import subprocess
import sys
import warnings

import numpy as np
import pytest
import shapely

gymnasium = pytest.importorskip("gymnasium")
pytest.importorskip("pettingzoo")

import swarmnav  # noqa: E402
import swarmnav.envs as envs  # noqa: E402
from swarmnav.scenario import ScenarioError  # noqa: E402

SCENARIO = "deviation-2groups"


def test_importing_swarmnav_and_its_envs_loads_neither_gymnasium_nor_pettingzoo():
    code = ("import sys, swarmnav, swarmnav.envs; swarmnav.make('deviation-2groups'); "
            "print('gymnasium' in sys.modules, 'pettingzoo' in sys.modules)")  # fmt: skip
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout  # fmt: skip
    assert out.split() == ["False", "False"]


def test_pettingzoo_parallel_api_and_seed_tests_pass():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    env = envs.make_parallel(SCENARIO, frame_skip=5)
    assert env.possible_agents == ["east-bound", "west-bound"]
    parallel_api_test(env, num_cycles=15)
    parallel_seed_test(lambda: envs.make_parallel(SCENARIO, frame_skip=5), num_cycles=8)


@pytest.mark.parametrize("action", ["target", "velocity"])
def test_gymnasium_env_checker_passes(action):
    from gymnasium.utils.env_checker import check_env

    env = envs.make_env(SCENARIO, action=action, frame_skip=5, render_mode="rgb_array")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)
    # Only the checker's advice on unbounded observations and on envs made without a spec.
    for w in caught:
        assert "infinity" in str(w.message) or "spec" in str(w.message), w.message


def _episode(env, seed, steps):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        obs, r, _, _, _ = env.step(env.action_space.sample())
        out += [obs, np.array(r)]
    return out


def test_seeding_gives_identical_episodes_bit_for_bit():
    a = _episode(envs.make_env(SCENARIO, frame_skip=5), 7, 6)
    b = _episode(envs.make_env(SCENARIO, frame_skip=5), 7, 6)
    c = _episode(envs.make_env(SCENARIO, frame_skip=5), 8, 6)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    # Another seed: other robots, other actions (the first observation, the ellipses at their
    # start with every robot inside, is the same).
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))
    va = _episode(envs.make_vector(SCENARIO, 3, frame_skip=5), 7, 4)
    vb = _episode(envs.make_vector(SCENARIO, 3, frame_skip=5), 7, 4)
    assert all(np.array_equal(x, y) for x, y in zip(va, vb, strict=True))


def test_the_papers_controller_through_the_env_runs_as_the_world_bit_for_bit():
    # Each group's target held at its scenario's: the parallel env steps the world as
    # swarmnav.make(...).step() does.
    env = envs.make_parallel(SCENARIO, frame_skip=7, max_steps=140)
    env.reset(seed=4)
    goals = {g.name: np.array(g.path()[-1]) for g in env.world.scenario.groups}
    total = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        _, rewards, _, truncations, infos = env.step(goals)
        for a, r in rewards.items():
            total[a] += r
    world = swarmnav.make(SCENARIO, seed=4, max_steps=140)
    world.run()
    assert truncations == {"east-bound": True, "west-bound": True}
    assert infos["east-bound"]["steps"] == world.step_count == 140
    assert np.array_equal(env.world.state.positions, world.state.positions)
    assert np.array_equal(env.world.state.params, world.state.params)
    # Both groups came closer to their goals: the progress term dominates.
    assert all(r > 0 for r in total.values())


@pytest.mark.parametrize("action", ["target", "velocity"])
def test_the_vector_env_runs_each_world_as_the_single_env_with_its_lists_rebuilt_alike(action):
    vec = envs.make_vector(SCENARIO, 3, frame_skip=6, max_steps=60, action=action)
    single = envs.make_env(SCENARIO, frame_skip=6, max_steps=60, action=action)
    vobs, _ = vec.reset(seed=10)
    sobs, _ = single.reset(seed=11)  # world 1 of the vector env
    assert np.array_equal(vobs[1], sobs)
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.uniform(vec.action_space.low, vec.action_space.high)
        vobs, vr, _, _, _ = vec.step(a)
        # The batch makes its lists afresh at each call; so does the world here.
        single.world.engine._lists.valid = False
        sobs, sr, _, _, _ = single.step(a[1])
        assert np.array_equal(vobs[1], sobs) and vr[1] == sr
    assert not np.array_equal(vobs[0], vobs[1])


def test_vector_env_shapes_and_next_step_autoreset():
    vec = envs.make_vector(SCENARIO, 2, frame_skip=10, max_steps=25)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (2, 2, vec.task.observation_size) == vec.observation_space.shape
    assert vec.action_space.shape == (2, 2, 5) and obs.dtype == np.float32
    a = np.broadcast_to(vec.single_action_space.sample(), (2, 2, 5))
    for _ in range(3):  # 10, 20, then 25 steps: cut at max_steps
        obs, r, term, trunc, infos = vec.step(a)
        assert obs.shape == (2, 2, vec.task.observation_size) and r.shape == (2,)
    assert list(infos["steps"]) == [25, 25] and trunc.all() and not term.any()
    first = vec.reset(seed=0)[0]
    # Reset again at the end of the last step to see the next one: a new episode, reward 0.
    for _ in range(3):
        vec.step(a)
    obs, r, term, trunc, infos = vec.step(a)
    assert list(infos["steps"]) == [0, 0] and not (term.any() or trunc.any())
    assert np.array_equal(r, [0.0, 0.0])
    assert np.array_equal(obs, first)  # the ellipses at their start, every robot inside
    obs, r, term, trunc, infos = vec.step(a)
    assert list(infos["steps"]) == [10, 10]


def test_vector_env_same_step_autoreset_keeps_the_final_observation():
    vec = envs.make_vector(SCENARIO, 2, frame_skip=10, max_steps=20, autoreset_mode="SameStep")
    vec.reset(seed=1)
    a = np.broadcast_to(vec.single_action_space.sample(), (2, 2, 5))
    vec.step(a)
    obs, _, _, trunc, infos = vec.step(a)
    assert trunc.all() and infos["_final_obs"].all()
    assert list(infos["steps"]) == [0, 0] and list(infos["final_info"]["steps"]) == [20, 20]
    assert not np.array_equal(infos["final_obs"], obs)


def test_a_target_moves_the_group_and_rewards_follow_their_weights():
    w = envs.RewardWeights(progress=0.0, arrival=0.0, congestion=0.0, lost=1.0)
    env = envs.make_parallel(SCENARIO, frame_skip=10, weights=w)
    env.reset(seed=2)
    up = np.array([-8.0, 5.0, 0.0, 2.0, 2.0])
    for _ in range(5):
        obs, rewards, *_ = env.step({"east-bound": up})
    assert obs["east-bound"][1] > 0.1 and abs(obs["west-bound"][1]) < 0.01
    assert all(r <= 0 for r in rewards.values())
    outside = 1.0 - obs["east-bound"][15]
    assert rewards["east-bound"] == pytest.approx(-0.2 * outside, abs=1e-6)


def test_velocity_actions_move_the_ellipse_at_the_rate_asked():
    env = envs.make_env(SCENARIO, action="velocity", frame_skip=10, groups=["east-bound"])
    obs, _ = env.reset(seed=0)
    x0 = obs[0, 0]
    for _ in range(15):
        obs, *_ = env.step(np.array([[0.5, 0, 0, 0, 0]]))
    assert obs.shape == (1, env.task.observation_size)
    assert obs[0, 5] == pytest.approx(0.5 * env.world.controller.group_gains.max_speed[0], rel=0.05)
    assert obs[0, 0] > x0 + 0.3


def test_render_gives_the_worlds_frame():
    env = envs.make_parallel(SCENARIO, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert (frame < 200).any()  # something drawn on the white
    vec = envs.make_vector(SCENARIO, 2, render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 2 and frames[0].shape == frame.shape
    assert envs.make_parallel(SCENARIO).render() is None


def test_bad_input_raises_clear_errors():
    with pytest.raises(ScenarioError, match="no such file or bundled scenario"):
        envs.make_parallel("no-such-scenario")
    with pytest.raises(ScenarioError, match="max_steps"):
        envs.make_env(SCENARIO, max_steps=0)
    with pytest.raises(ValueError, match="unknown action kind"):
        envs.make_env(SCENARIO, action="force")
    with pytest.raises(ValueError, match="unknown group 'north'"):
        envs.make_env(SCENARIO, groups=["north"])
    with pytest.raises(envs.NotBatchable, match="rooms: its worlds cannot be batched"):
        envs.SwarmVectorEnv("rooms", 2)
    env = envs.make_parallel(SCENARIO)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of 'east-bound': expected shape \(5,\)"):
        env.step({"east-bound": np.zeros(3)})
    with pytest.raises(ValueError, match="unknown agent 'south'"):
        env.step({"south": np.zeros(5)})
    with pytest.raises(ValueError, match="finite"):
        env.step({"east-bound": np.full(5, np.nan)})
    single = envs.make_env(SCENARIO)
    with pytest.raises(RuntimeError, match="reset"):
        single.step(np.zeros((2, 5)))
    single.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2, 5\)"):
        single.step(np.zeros(5))
    vec = envs.make_vector(SCENARIO, 2)
    vec.reset(seed=0)
    with pytest.raises(ValueError, match=r"expected shape \(2, 2, 5\)"):
        vec.step(np.zeros((2, 5)))


def test_on_a_map_make_vector_steps_each_world_as_the_single_env():
    """A map's worlds cannot be batched: ``make_vector`` gives Gymnasium's SyncVectorEnv of
    single envs, seeded as the batched one is (world i by seed + i), with its autoreset mode;
    each world's episode is the single env's, bit for bit, under the same actions."""
    vec = envs.make_vector("rooms", 2, frame_skip=5, autoreset_mode="SameStep")
    assert isinstance(vec, gymnasium.vector.SyncVectorEnv)
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.SAME_STEP
    singles = [envs.make_env("rooms", frame_skip=5) for _ in range(2)]
    assert vec.single_observation_space == singles[0].observation_space
    obs, _ = vec.reset(seed=5)
    for i, env in enumerate(singles):
        first, _ = env.reset(seed=5 + i)
        assert np.array_equal(obs[i], first)
    rng = np.random.default_rng(1)
    for _ in range(4):
        actions = np.stack([env.action_space.sample() for env in singles])
        actions = np.clip(actions + rng.normal(0, 0.1, actions.shape), vec.action_space.low,
                          vec.action_space.high)  # fmt: skip
        obs, rewards, _, _, _ = vec.step(actions)
        for i, env in enumerate(singles):
            o, r, *_ = env.step(actions[i])
            assert np.array_equal(obs[i], o) and rewards[i] == r


def test_on_a_map_the_parallel_env_observes_the_clearance():
    from pettingzoo.test import parallel_api_test

    env = envs.make_parallel("rooms", frame_skip=10, clearance_range=5.0)
    parallel_api_test(env, num_cycles=3)
    obs, _ = env.reset(seed=0)
    ctl = env.world.controller
    (agent,) = env.possible_agents
    # The centre's distance to the nearest wall of the map, below the range.
    wall = env.world.obstacles.geometry.distance(shapely.Point(ctl.params[0, :2]))
    assert 0 < obs[agent][16] < 5.0 and obs[agent][16] == np.float32(wall)
