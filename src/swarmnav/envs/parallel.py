"""A PettingZoo ``ParallelEnv`` of a scenario: every group an agent.

    import swarmnav.envs

    env = swarmnav.envs.make_parallel("deviation-2groups")
    obs, infos = env.reset(seed=0)
    while env.agents:
        actions = {a: env.action_space(a).sample() for a in env.agents}
        obs, rewards, terminations, truncations, infos = env.step(actions)

Actions, observations and rewards are ``swarmnav.envs.core``'s. All agents end together: the
episode terminates when the run completes (``completion``) and is truncated at the scenario's
``max_steps``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from swarmnav.envs.core import GroupTask, RewardWeights
from swarmnav.envs.single import WorldEpisodes, controlled_groups, load
from swarmnav.scenario import Scenario


class SwarmParallelEnv(ParallelEnv):
    """Every group of ``scenario`` an agent (named by the group), its world stepped
    ``frame_skip`` engine steps per environment step.

    ``action``: ``"target"`` or ``"velocity"`` (``swarmnav.envs.core``); ``neighbours``,
    ``sense_range``, ``clearance_range``: what an observation holds; ``weights``: the
    reward's; ``render_mode``: None or ``"rgb_array"``; ``overrides``: the scenario's method
    and ``simulation`` fields (``seed``, ``max_steps``, ``dt``, ...), as ``swarmnav.make``.
    An agent whose action is missing from a step keeps its last target (``"target"``; at
    the start, its scenario's current waypoint) or is given a zero rate (``"velocity"``).
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "swarmnav_groups_v0",
        "render_modes": ["rgb_array"],
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | Path | Scenario,
        *,
        action: str = "target",
        frame_skip: int = 10,
        neighbours: int = 3,
        sense_range: float = 10.0,
        clearance_range: float = 5.0,
        weights: RewardWeights | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode: {render_mode!r} (None or 'rgb_array')")
        sc, source = load(scenario, overrides)
        task = GroupTask(sc, controlled_groups(sc, None), action, frame_skip, neighbours,
                         sense_range, clearance_range, weights)  # fmt: skip
        self.task = task
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": 1.0 / task.duration}
        self.episodes = WorldEpisodes(sc, source, task)
        self.possible_agents = [g.name for g in sc.groups]
        self.agents: list[str] = []
        self._index = {a: k for k, a in enumerate(self.possible_agents)}
        self._obs_space = {a: spaces.Box(-np.inf, np.inf, (task.observation_size,), np.float32)
                           for a in self.possible_agents}  # fmt: skip
        self._act_space = {a: spaces.Box(task.low, task.high, (5,), np.float64)
                           for a in self.possible_agents}  # fmt: skip
        self._actions = np.zeros((len(self.possible_agents), 5))

    @property
    def world(self) -> Any:
        """The current episode's ``swarmnav.World`` (None before the first ``reset``)."""
        return self.episodes.world

    def observation_space(self, agent: str) -> spaces.Box:
        """The agent's observation space (the same object every call)."""
        return self._obs_space[agent]

    def action_space(self, agent: str) -> spaces.Box:
        """The agent's action space (the same object every call)."""
        return self._act_space[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        """A new episode (seeded by ``seed``; without one, by a seed drawn from the env's
        Generator); returns every agent's observation and info."""
        if seed is not None:
            for k, a in enumerate(self.possible_agents):
                self._obs_space[a].seed(seed + k)
                self._act_space[a].seed(seed + k)
        self.episodes.start(seed)
        self.agents = list(self.possible_agents)
        ctl = self.episodes.world.controller
        # Until an agent acts, its group goes on to its scenario's current waypoint.
        self._actions = self._held_actions(ctl.paths.current_targets())
        return self._observations(), self._infos()

    def _held_actions(self, targets: np.ndarray) -> np.ndarray:
        if self.task.action == "target":
            return np.clip(targets, self.task.low, self.task.high)
        return np.zeros_like(targets)

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Every live agent's action (``swarmnav.envs.core``) for one environment step."""
        if not self.agents:
            raise RuntimeError("the episode is over: call reset()")
        for agent, a in actions.items():
            if agent not in self._index:
                raise ValueError(f"unknown agent {agent!r} (the agents: "
                                 f"{', '.join(self.possible_agents)})")  # fmt: skip
            if agent not in self.agents:
                raise ValueError(f"agent {agent!r} is not live")
            arr = np.asarray(a, dtype=np.float64)
            if arr.shape != (5,):
                raise ValueError(f"action of {agent!r}: expected shape (5,), got {arr.shape}")
            self._actions[self._index[agent]] = arr
        checked = self.task.check_actions(self._actions)
        ep = self.episodes
        ep.act(checked)
        rewards, completed, cut = ep.step()
        agents = self.agents
        obs = self._observations()
        infos = self._infos()
        out = (obs, {a: float(rewards[self._index[a]]) for a in agents},
               {a: completed for a in agents}, {a: cut for a in agents}, infos)  # fmt: skip
        if completed or cut:
            self.agents = []
        if self.task.action == "velocity":
            self._actions[:] = 0.0
        return out

    def _observations(self) -> dict[str, np.ndarray]:
        obs = self.episodes.observe()
        return {a: obs[self._index[a]] for a in self.agents}

    def _infos(self) -> dict[str, dict[str, Any]]:
        base = self.episodes.info()
        return {a: dict(base) for a in self.agents}

    def state(self) -> np.ndarray:
        """Every group's ellipse and rates, ``(G * 10,)`` float32."""
        ctl = self.episodes.world.controller
        return np.concatenate([ctl.params, ctl.rates], axis=1).ravel().astype(np.float32)

    def render(self) -> np.ndarray | None:
        """The world's frame (``World.render``) as RGB pixels, with ``render_mode="rgb_array"``
        (None otherwise)."""
        if self.render_mode is None or self.episodes.world is None:
            return None
        return self.episodes.frame()

    def close(self) -> None:
        """Nothing to release."""


def make_parallel(scenario: str | Path | Scenario, **kwargs: Any) -> SwarmParallelEnv:
    """``SwarmParallelEnv(scenario, **kwargs)``: every group of a scenario (a bundled name, a
    YAML path or a ``Scenario``) an agent."""
    return SwarmParallelEnv(scenario, **kwargs)
