"""One world as an environment's: episodes of a ``World``, its groups' targets set from
actions, ``frame_skip`` steps at a time, and what the task measures of it (no Gymnasium or
PettingZoo here: ``parallel`` and ``gym`` wrap it).

A world driven with each group's target held at its scenario's (the paper's controller as a
policy) runs as ``swarmnav run`` runs it, bit for bit: a target is set only when it changes.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import shapely

from swarmnav.envs.core import FloatArray, GroupTask, controller_gains, frame_of, group_fractions
from swarmnav.scenario import OverrideError, Scenario, ScenarioError, load_scenario
from swarmnav.world import World

#: Seeds an environment draws for its episodes (from its numpy Generator) are below this.
SEED_RANGE = 2**31


def load(scenario: str | Path | Scenario, overrides: dict[str, Any]) -> tuple[Scenario, str]:
    """A scenario (a bundled name, a YAML path or a ``Scenario``) with ``overrides`` (``method``
    and ``simulation`` fields, as ``swarmnav.make``); bad input raises ``ScenarioError``."""
    if isinstance(scenario, Scenario):
        sc, source = scenario, "<scenario>"
    elif isinstance(scenario, str | Path):
        sc, _ = load_scenario(scenario)
        source = str(scenario)
    else:
        raise TypeError(f"scenario: expected a name, a path or a Scenario, got {scenario!r}")
    over = dict(overrides)
    method = over.pop("method", None)
    try:
        return sc.with_overrides(method=method, **over), source
    except OverrideError as exc:
        raise ScenarioError(source, exc.field, exc.problem) from None


def controlled_groups(scenario: Scenario, groups: Any) -> list[int]:
    """The indices of ``groups`` (names or indices; None: all) among the scenario's groups."""
    names = [g.name for g in scenario.groups]
    if groups is None:
        return list(range(len(names)))
    out = []
    for g in groups:
        if isinstance(g, str):
            if g not in names:
                raise ValueError(f"unknown group {g!r} (the scenario's: {', '.join(names)})")
            out.append(names.index(g))
        elif isinstance(g, int | np.integer) and 0 <= g < len(names):
            out.append(int(g))
        else:
            raise ValueError(f"group {g!r}: expected a name or an index below {len(names)}")
    if len(set(out)) != len(out):
        raise ValueError("each group may be given once")
    return out


class WorldEpisodes:
    """Episodes of one scenario's world for an environment (see the module)."""

    def __init__(self, scenario: Scenario, source: str, task: GroupTask) -> None:
        self.scenario = scenario
        self.source = source
        self.task = task
        self.world: World | None = None
        self._rng = np.random.default_rng(scenario.simulation.seed)

    def start(self, seed: int | None) -> None:
        """A new episode: its world seeded by ``seed``, or by a seed drawn from the episodes'
        Generator (itself seeded by the last ``seed`` given, first by the scenario's)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
            episode_seed = int(seed)
        else:
            episode_seed = int(self._rng.integers(SEED_RANGE))
        sc = self.scenario.with_overrides(seed=episode_seed)
        self.world = World(sc, self.source)
        ctl = self.world.controller
        self._gains = controller_gains(ctl)[None]
        self._slow = np.full(ctl.n_groups, sc.completion.congestion_speed)
        self._obstacles = None if self.world.obstacles is None else self.world.obstacles.geometry
        self.distance = self.task.goal_distance(ctl.params[None], ctl.goals[None])[0]
        self._arrived = self.world._group_done >= 0

    # -- stepping ------------------------------------------------------------------------------
    def act(self, actions: FloatArray) -> None:
        """Set the controlled groups' targets from ``actions`` ``(C, 5)`` (checked)."""
        ctl = self.world.controller
        paths = ctl.paths
        c = self.task.controlled
        targets = self.task.targets(actions[None], ctl.params[None, c], self._gains[:, c])[0]
        for g, target in zip(c, targets, strict=True):
            if paths.n_waypoints[g] == 1 and np.array_equal(paths.waypoints[g, 0], target):
                continue
            paths.set_path(int(g), target)

    def step(self) -> tuple[FloatArray, bool, bool]:
        """``frame_skip`` steps (fewer if the run ends); returns the controlled groups'
        rewards ``(C,)``, whether the run completed and whether it was cut at ``max_steps``."""
        w = self.world
        w.step(self.task.frame_skip)
        ctl = w.controller
        after = self.task.goal_distance(ctl.params[None], ctl.goals[None])[0]
        done_now = w._group_done >= 0
        arrived = (done_now & ~self._arrived)[self.task.controlled]
        self._arrived = done_now
        inside, congested = self._fractions()
        r = self.task.rewards(self.distance[None], after[None], arrived[None], congested[None],
                              1.0 - inside[None])[0]  # fmt: skip
        self.distance = after
        completed = w.completion_step is not None and w.scenario.simulation.stop_on_completion
        return r, completed, w.done() and not completed

    # -- reading -------------------------------------------------------------------------------
    def _fractions(self) -> tuple[FloatArray, FloatArray]:
        st = self.world.state
        ctl = self.world.controller
        return group_fractions(st.positions, st.velocities, st.group, ctl.params, ctl.goals,
                               self._slow, ctl.n_groups)  # fmt: skip

    def clearance(self) -> FloatArray:
        """Each group's centre's distance to the nearest obstacle (inf without a map)."""
        ctl = self.world.controller
        if self._obstacles is None:
            return np.full(ctl.n_groups, np.inf)
        pts = shapely.points(ctl.params[:, :2])
        return np.asarray(shapely.distance(self._obstacles, pts), dtype=float)

    def observe(self) -> np.ndarray:
        """The controlled groups' observations ``(C, observation_size)``."""
        ctl = self.world.controller
        inside, _ = self._fractions()
        return self.task.observe(ctl.params[None], ctl.rates[None], ctl.goals[None],
                                 inside[None], self.clearance()[None])[0]  # fmt: skip

    def info(self) -> dict[str, Any]:
        """What an environment's infos hold of the world: its steps, its completion step (None
        until complete) and each group's."""
        w = self.world
        return {"steps": w.step_count, "completion_step": w.completion_step,
                "group_completion_steps": w.group_done}  # fmt: skip

    def frame(self) -> np.ndarray:
        """The world's frame (``World.render``) as RGB pixels ``(H, W, 3)``."""
        return frame_of(self.world.render())
