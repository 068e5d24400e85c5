"""Throughput of the learning environments (``swarmnav bench --env``): agent-steps and
robot-steps per second of ``SwarmVectorEnv`` for 1, 64 and 1,024 worlds, beside the batch of
``run_worlds`` (what a batched sweep runs in each of its workers) measured in the same run,
over the same stretch of the runs.

Workload: ``deviation-2groups`` (48 robots in two groups, head on). The policy is the paper's
controller (every group's target its goal, set once), so the worlds make the steps a sweep's
runs make; ``frame_skip`` engine steps per environment step. An environment step is timed
whole: the actions checked and written, the compiled call for every world, the observations
and rewards. The environments are built, reset and stepped once (numba's cache, the lists)
before the timing. The batch's figure: as many worlds as the largest env's, run by
``run_worlds`` for as many steps as the env's worlds make (the untimed first step and the timed
ones), timed end to end (worlds built beforehand). Both run in this process, on one thread.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterator
from typing import Any

import numpy as np

SCENARIO = "deviation-2groups"
WORLDS = (1, 64, 1024)


def _machine() -> dict[str, Any]:
    return {"cpus": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2)}


def bench_vector_env(
    spec: str, n_worlds: int, env_steps: int, frame_skip: int, seed: int = 0
) -> dict[str, Any]:
    """One figure of ``SwarmVectorEnv``: ``env_steps`` timed steps of ``n_worlds`` worlds."""
    from swarmnav.envs.gym import SwarmVectorEnv

    t0 = time.perf_counter()
    env = SwarmVectorEnv(spec, n_worlds, frame_skip=frame_skip)
    env.reset(seed=seed)
    build = time.perf_counter() - t0
    c = env.task.controlled
    goals = env.batch.goals.reshape(n_worlds, -1, 5)[:, c]
    actions = np.clip(goals, env.task.low, env.task.high)
    env.step(actions)  # untimed: the targets are set, the lists made once
    b = env.batch
    robots = np.diff(b.robot_offsets)
    before = b.steps.copy()
    made = np.zeros(n_worlds, dtype=np.int64)
    t0 = time.perf_counter()
    for _ in range(env_steps):
        env.step(actions)
        # Steps made (a world reset by the autoreset starts again from 0).
        made += np.where(b.steps >= before, b.steps - before, b.steps)
        before = b.steps.copy()
    wall = time.perf_counter() - t0
    agents = len(c) * n_worlds * env_steps
    work = int((made * robots).sum())
    return {
        "benchmark": "vector_env", "scenario": spec, "worlds": n_worlds,
        "agents_per_world": len(c), "robots_per_world": int(robots[0]),
        "frame_skip": frame_skip, "env_steps": env_steps, "wall_s": round(wall, 6),
        "build_and_reset_s": round(build, 3),
        "env_steps_per_s": round(n_worlds * env_steps / wall, 1),
        "agent_steps_per_s": round(agents / wall, 1),
        "robot_steps": work, "robot_steps_per_s": round(work / wall, 1), **_machine(),
    }  # fmt: skip


def bench_batched_worlds(spec: str, n_worlds: int, steps: int, seed: int = 0) -> dict[str, Any]:
    """The batch's figure: ``n_worlds`` worlds of ``spec`` (seeds ``seed + i``), ``steps`` steps
    each, by ``run_worlds`` in one compiled call."""
    import swarmnav

    worlds = [swarmnav.make(spec, seed=seed + i, max_steps=steps) for i in range(n_worlds)]
    t0 = time.perf_counter()
    results = swarmnav.run_worlds(worlds)
    wall = time.perf_counter() - t0
    work = sum(r.metrics["n_robots"] * r.metrics["steps"] for r in results)
    return {
        "benchmark": "batched_worlds", "scenario": spec, "worlds": n_worlds, "steps": steps,
        "wall_s": round(wall, 6), "robot_steps": work, "robot_steps_per_s": round(work / wall, 1),
        **_machine(),
    }  # fmt: skip


def run_env_bench(
    worlds: tuple[int, ...] = WORLDS,
    env_steps: int = 100,
    frame_skip: int = 10,
    batched_worlds: int | None = None,
    spec: str = SCENARIO,
) -> Iterator[dict[str, Any]]:
    """Yield the batch's line, then one line per number of worlds, each with its ratio to the
    batch's robot-steps per second (``fraction_of_batched``), then the batch's again (the
    machine may have changed meanwhile: both batch lines bracket the env's). The batch's
    worlds make the steps the env's make (the untimed first step and the timed ones), so that
    both cover the same stretch of the runs; ``batched_worlds``: by default as many as the
    largest env."""
    batched_steps = (env_steps + 1) * frame_skip
    batched_worlds = batched_worlds or max(worlds)
    bench_batched_worlds(spec, 2, 50)  # untimed: numba's cache
    bench_vector_env(spec, 1, 1, frame_skip)
    first = bench_batched_worlds(spec, batched_worlds, batched_steps)
    yield first
    for n in worlds:
        line = bench_vector_env(spec, n, env_steps, frame_skip)
        line["batched_robot_steps_per_s"] = first["robot_steps_per_s"]
        line["fraction_of_batched"] = round(line["robot_steps_per_s"]
                                            / first["robot_steps_per_s"], 3)  # fmt: skip
        yield line
    last = bench_batched_worlds(spec, batched_worlds, batched_steps)
    last["repeat"] = True
    yield last
