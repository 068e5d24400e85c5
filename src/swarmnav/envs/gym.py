"""Gymnasium environments of a scenario: one world (``SwarmEnv``) and many (``SwarmVectorEnv``).

Both control a fixed set of groups (``groups``: names or indices, by default all; the others
follow their scenario's path). An action is ``(C, 5)``, one ``swarmnav.envs.core`` action per
controlled group; an observation ``(C, observation_size)``; the reward the sum of the
controlled groups'. An episode terminates when the run completes and is truncated at the
scenario's ``max_steps``.

``SwarmVectorEnv`` steps its ``num_envs`` worlds in one compiled call
(``swarmnav.sim.stepped``), with Gymnasium's autoreset (``"NextStep"``, the default: the step
after an episode's end resets that world and returns its first observation, reward 0;
``"SameStep"``: the step that ends it resets it, the last observation in
``infos["final_obs"]``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, SyncVectorEnv, VectorEnv
from gymnasium.vector.utils import batch_space

from swarmnav.envs.core import (
    FloatArray,
    GroupTask,
    RewardWeights,
    controller_gains,
    frame_of,
    group_fractions,
)
from swarmnav.envs.single import SEED_RANGE, WorldEpisodes, controlled_groups, load
from swarmnav.scenario import Scenario
from swarmnav.sim.stepped import COMPLETED, RUNNING, SteppedBatch
from swarmnav.world import World


class NotBatchable(ValueError):
    """A scenario whose worlds ``SwarmVectorEnv`` cannot step in one compiled call."""


def _task(scenario: Scenario, groups: Any, kw: dict[str, Any]) -> GroupTask:
    return GroupTask(scenario, controlled_groups(scenario, groups), **kw)


def _spaces(task: GroupTask) -> tuple[spaces.Box, spaces.Box]:
    c = len(task.controlled)
    obs = spaces.Box(-np.inf, np.inf, (c, task.observation_size), np.float32)
    act = spaces.Box(np.tile(task.low, (c, 1)), np.tile(task.high, (c, 1)), (c, 5), np.float64)
    return obs, act


class SwarmEnv(gymnasium.Env):
    """One world of ``scenario``, the groups ``groups`` controlled (see the module).

    ``action``, ``frame_skip``, ``neighbours``, ``sense_range``, ``clearance_range``,
    ``weights``: as ``SwarmParallelEnv``'s; ``overrides``: the scenario's method and
    ``simulation`` fields.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        scenario: str | Path | Scenario,
        *,
        groups: list[str | int] | None = None,
        action: str = "target",
        frame_skip: int = 10,
        neighbours: int = 3,
        sense_range: float = 10.0,
        clearance_range: float = 5.0,
        weights: RewardWeights | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} (None or 'rgb_array')")
        sc, source = load(scenario, overrides)
        self.task = _task(sc, groups, dict(action=action, frame_skip=frame_skip,
                                           neighbours=neighbours, sense_range=sense_range,
                                           clearance_range=clearance_range,
                                           weights=weights))  # fmt: skip
        self.observation_space, self.action_space = _spaces(self.task)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / self.task.duration}
        self.episodes = WorldEpisodes(sc, source, self.task)

    @property
    def world(self) -> World | None:
        """The current episode's ``swarmnav.World`` (None before the first ``reset``)."""
        return self.episodes.world

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """A new episode, its world seeded by ``seed`` (or by a seed drawn from the env's
        Generator, ``np_random``)."""
        super().reset(seed=seed)
        if seed is not None:
            self.action_space.seed(seed)
            self.observation_space.seed(seed)
        episode_seed = seed if seed is not None else int(self.np_random.integers(SEED_RANGE))
        self.episodes.start(episode_seed)
        return self.episodes.observe(), self.episodes.info()

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One environment step: ``frame_skip`` engine steps with the groups' new targets."""
        if self.episodes.world is None:
            raise RuntimeError("call reset() before step()")
        self.episodes.act(self.task.check_actions(action))
        rewards, completed, cut = self.episodes.step()
        return (self.episodes.observe(), float(rewards.sum()), completed, cut,
                self.episodes.info())  # fmt: skip

    def render(self) -> np.ndarray | None:
        """The world's frame (``World.render``) as RGB pixels (``render_mode="rgb_array"``)."""
        if self.render_mode is None or self.episodes.world is None:
            return None
        return self.episodes.frame()


class SwarmVectorEnv(VectorEnv):
    """``num_envs`` worlds of ``scenario`` stepped in one compiled call (see the module).

    The worlds must be batchable (``World.batchable``: no map, below 1024 robots, the fused
    engine); other scenarios run one world at a time in ``SwarmEnv`` (e.g. under Gymnasium's
    ``SyncVectorEnv``). Arguments as ``SwarmEnv``'s, and ``autoreset_mode``: ``"NextStep"``
    or ``"SameStep"``. ``reset(seed=s)`` seeds world ``i`` by ``s + i`` (or ``seed[i]`` for a
    list); later episodes by seeds drawn from the env's Generator.
    """

    def __init__(
        self,
        scenario: str | Path | Scenario,
        num_envs: int,
        *,
        groups: list[str | int] | None = None,
        action: str = "target",
        frame_skip: int = 10,
        neighbours: int = 3,
        sense_range: float = 10.0,
        clearance_range: float = 5.0,
        weights: RewardWeights | None = None,
        render_mode: str | None = None,
        autoreset_mode: str | AutoresetMode = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ) -> None:
        if not isinstance(num_envs, int | np.integer) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode: {mode.value!r} (NextStep or SameStep)")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: {render_mode!r} (None or 'rgb_array')")
        sc, source = load(scenario, overrides)
        self.scenario, self.source = sc, source
        self.task = _task(sc, groups, dict(action=action, frame_skip=frame_skip,
                                           neighbours=neighbours, sense_range=sense_range,
                                           clearance_range=clearance_range,
                                           weights=weights))  # fmt: skip
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = _spaces(self.task)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": ["rgb_array"],
                         "render_fps": 1.0 / self.task.duration}  # fmt: skip
        self.render_mode = render_mode
        self.batch: SteppedBatch | None = None
        probe = World(sc, source)
        if not probe.batchable():
            raise NotBatchable(f"{source}: its worlds cannot be batched (a map, 1024 robots "
                               "or more, or an engine other than the fused one): use "
                               "make_vector, or SwarmEnv in a SyncVectorEnv")  # fmt: skip
        ctl = probe.controller
        self._gains = np.broadcast_to(controller_gains(ctl), (self.num_envs, ctl.n_groups, 5))
        self._slow = np.full(self.num_envs * ctl.n_groups, sc.completion.congestion_speed)
        self._n_groups = ctl.n_groups
        self._ended = np.zeros(self.num_envs, dtype=bool)
        #: Each world's controlled groups' goal distances, and every group's arrival, now.
        self._distance = np.zeros((self.num_envs, len(self.task.controlled)))
        self._arrived = np.zeros((self.num_envs, ctl.n_groups), dtype=bool)
        self._world_rng = np.random.default_rng(sc.simulation.seed)

    # -- episodes ------------------------------------------------------------------------------
    def _world(self, seed: int) -> tuple[Any, ...]:
        w = World(self.scenario.with_overrides(seed=int(seed)), self.source)
        s = w.scenario.simulation
        return w.engine, w._observer, s.stop_on_completion, s.max_steps

    def _seeds(self, seed: int | list[int] | None) -> list[int]:
        if seed is None:
            return [int(x) for x in self._world_rng.integers(SEED_RANGE, size=self.num_envs)]
        if isinstance(seed, int | np.integer):
            return [int(seed) + i for i in range(self.num_envs)]
        seeds = [int(s) for s in seed]
        if len(seeds) != self.num_envs:
            raise ValueError(f"seed: expected {self.num_envs} seeds, got {len(seeds)}")
        return seeds

    def reset(
        self, *, seed: int | list[int] | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Every world's new episode (seeded as the class says); returns the observations
        ``(num_envs, C, observation_size)`` and the infos."""
        if seed is not None:
            first = seed if isinstance(seed, int | np.integer) else next(iter(seed))
            self._np_random, self._np_random_seed = gymnasium.utils.seeding.np_random(int(first))
            self._world_rng = np.random.default_rng(self._np_random.integers(SEED_RANGE))
            self.action_space.seed(int(first))
            self.observation_space.seed(int(first))
        seeds = self._seeds(seed)
        engines = [self._world(s) for s in seeds]
        if self.batch is None:
            self.batch = SteppedBatch(engines)
        else:
            for r, e in enumerate(engines):
                self.batch.restart(r, *e)
        self._ended[:] = False
        self._start_rows(np.arange(self.num_envs))
        return self._observe(), self._infos()

    def _start_rows(self, worlds: np.ndarray) -> None:
        # The worlds' goal distances and arrivals at the start of their episodes.
        p, goals = self._arrays("params"), self._arrays("goals")
        self._distance[worlds] = self.task.goal_distance(p[worlds], goals[worlds])
        self._arrived[worlds] = self._arrays("group_done")[worlds] >= 0

    def _restart(self, worlds: np.ndarray) -> None:
        seeds = self._world_rng.integers(SEED_RANGE, size=len(worlds))
        for r, s in zip(worlds, seeds, strict=True):
            self.batch.restart(int(r), *self._world(int(s)))
        self._start_rows(worlds)

    # -- stepping ------------------------------------------------------------------------------
    def step(self, actions: Any) -> tuple[np.ndarray, FloatArray, np.ndarray, np.ndarray, dict]:
        """One environment step of every world: ``frame_skip`` engine steps, in one compiled
        call, with the controlled groups' new targets (actions ``(num_envs, C, 5)``)."""
        if self.batch is None:
            raise RuntimeError("call reset() before step()")
        a = self.task.check_actions(actions, self.num_envs)
        b = self.batch
        mode = self.metadata["autoreset_mode"]
        fresh = np.flatnonzero(self._ended) if mode == AutoresetMode.NEXT_STEP else []
        if len(fresh):
            self._restart(fresh)
        stepping = ~np.isin(np.arange(self.num_envs), fresh)
        self._act(a, stepping)
        b.advance(self.task.frame_skip, stepping)
        params, goals = self._arrays("params"), self._arrays("goals")
        after = self.task.goal_distance(params, goals)
        done_now = self._arrays("group_done") >= 0
        arrived = (done_now & ~self._arrived)[:, self.task.controlled]
        inside, congested = self._fractions()
        rewards = self.task.rewards(self._distance, after, arrived, congested, 1.0 - inside)
        rewards = rewards.sum(axis=1)
        self._distance, self._arrived = after, done_now
        status = b.world_status()
        terminated = status == COMPLETED
        truncated = (status != RUNNING) & ~terminated
        rewards[~stepping] = 0.0
        terminated[~stepping] = False
        truncated[~stepping] = False
        ended = terminated | truncated
        infos = self._infos()
        if mode == AutoresetMode.SAME_STEP and ended.any():
            obs = self._observe()
            infos["final_obs"] = np.where(ended[:, None, None], obs, 0.0).astype(np.float32)
            infos["_final_obs"] = ended.copy()
            infos["final_info"] = self._infos()
            infos["_final_info"] = ended.copy()
            self._restart(np.flatnonzero(ended))
            infos.update(self._infos())
        self._ended = ended
        return self._observe(), rewards, terminated, truncated, infos

    def _act(self, actions: FloatArray, worlds: np.ndarray) -> None:
        c = self.task.controlled
        params = self._arrays("params")[:, c]
        targets = self.task.targets(actions, params, self._gains[:, c])
        rows = self.batch.group_offsets[:-1, None] + c[None, :]  # (B, C)
        wp = self.batch.waypoints
        n_wp = self.batch.n_wp
        same = (n_wp[rows] == 1) & np.all(wp[rows, 0] == targets, axis=-1)
        change = ~same & worlds[:, None]
        if change.any():
            self.batch.set_target(rows[change], targets[change])

    # -- reading -------------------------------------------------------------------------------
    def _arrays(self, name: str) -> np.ndarray:
        a = getattr(self.batch, name)
        return a.reshape(self.num_envs, self._n_groups, *a.shape[1:])

    def _fractions(self) -> tuple[FloatArray, FloatArray]:
        b = self.batch
        n = self.num_envs * self._n_groups
        inside, congested = group_fractions(b.pos, b.vel, b.global_group(), b.params, b.goals,
                                            self._slow, n)  # fmt: skip
        shape = (self.num_envs, self._n_groups)
        return inside.reshape(shape), congested.reshape(shape)

    def _observe(self) -> np.ndarray:
        inside, _ = self._fractions()
        clearance = np.full(inside.shape, np.inf)  # batched worlds have no map
        return self.task.observe(self._arrays("params"), self._arrays("rates"),
                                 self._arrays("goals"), inside, clearance)  # fmt: skip

    def _infos(self) -> dict[str, Any]:
        b = self.batch
        every = np.ones(self.num_envs, dtype=bool)
        return {"steps": b.steps.copy(), "_steps": every,
                "completion_step": b.completion_steps.copy(),
                "_completion_step": every.copy()}  # fmt: skip

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Every world's frame as RGB pixels (``render_mode="rgb_array"``), as Gymnasium's
        vector envs give them: a tuple, one ``(H, W, 3)`` array per world."""
        if self.render_mode is None or self.batch is None:
            return None
        return tuple(self.render_world(i) for i in range(self.num_envs))

    def render_world(self, i: int) -> np.ndarray:
        """World ``i``'s frame, drawn as ``World.render`` draws one."""
        from swarmnav.viz.figures import draw_frame, new_figure

        b = self.batch
        a, z = b.robot_offsets[i], b.robot_offsets[i + 1]
        g0, g1 = b.group_offsets[i], b.group_offsets[i + 1]
        ax = new_figure((6.0, 6.0)).add_subplot()
        draw_frame(ax, b.pos[a:z], b.params[g0:g1], b.grp[a:z], b.rad[a:z], None)
        t = int(b.steps[i]) * self.scenario.simulation.dt
        ax.set_title(f"{self.scenario.name}: t = {t:.1f} s")
        ax.autoscale_view()
        return frame_of(ax)

    def close_extras(self, **kwargs: Any) -> None:
        """Nothing to release."""


def make_env(scenario: str | Path | Scenario, **kwargs: Any) -> SwarmEnv:
    """``SwarmEnv(scenario, **kwargs)``: one world, the groups ``groups`` controlled."""
    return SwarmEnv(scenario, **kwargs)


def make_vector(scenario: str | Path | Scenario, num_envs: int, **kwargs: Any) -> VectorEnv:
    """``num_envs`` worlds of ``scenario``: ``SwarmVectorEnv(scenario, num_envs, **kwargs)``,
    in one compiled call per step, where its worlds can be batched (``World.batchable``);
    otherwise (a map, whose traffic rules run in Python, for one) Gymnasium's
    ``SyncVectorEnv`` of ``num_envs`` ``SwarmEnv``, stepped one after the other, with the same
    spaces, seeding (``reset(seed=s)`` seeds world ``i`` by ``s + i``) and autoreset."""
    try:
        return SwarmVectorEnv(scenario, num_envs, **kwargs)
    except NotBatchable:
        pass
    mode = kwargs.pop("autoreset_mode", AutoresetMode.NEXT_STEP)
    sc, _ = load(scenario, {})
    return SyncVectorEnv([lambda: SwarmEnv(sc, **kwargs) for _ in range(num_envs)],
                         autoreset_mode=mode)  # fmt: skip
