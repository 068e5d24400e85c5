"""Throughput benchmark of the simulator: robot-steps per second and peak memory.

Workload: aggregation. ``N`` robots (radius 0.2 m, repulsion range 0.6 m) on a jittered hexagonal
lattice at the packing density the scenarios use (0.35), split into ``G`` groups laid out on a
square grid, each held by its own circular ellipse. Every size runs in a fresh process so that
``peak_rss_mb`` is that run's own; the first steps (numba compilation, caches) are not timed.
"""

from __future__ import annotations

import json
import math
import resource
import subprocess
import sys
import time
from typing import Any

import numpy as np

from swarmnav.sim.simulator import GroupSpec, SimConfig, Simulator, SwarmState

RADIUS = 0.2
DENSITY = 0.35


def bench_state(n: int, groups: int, seed: int = 0) -> tuple[SwarmState, list[GroupSpec]]:
    """The benchmark's swarm: ``n`` robots in ``groups`` equal round groups."""
    rng = np.random.default_rng(seed)
    spacing = RADIUS * math.sqrt(2 * math.pi / (DENSITY * math.sqrt(3)))
    per = math.ceil(n / groups)
    side = math.ceil(math.sqrt(per * 1.3)) + 2
    ix, iy = np.meshgrid(np.arange(side) - side / 2, np.arange(side) - side / 2)
    lattice = np.column_stack(
        ((ix + 0.5 * (iy % 2)).ravel() * spacing, iy.ravel() * spacing * math.sqrt(3) / 2)
    )
    lattice = lattice[np.argsort(np.hypot(lattice[:, 0], lattice[:, 1]), kind="stable")[:per]]
    r_group = float(np.hypot(lattice[:, 0], lattice[:, 1]).max()) + spacing
    gside = math.ceil(math.sqrt(groups))
    pos, grp, params, specs = [], [], [], []
    for g in range(groups):
        cx, cy = (g % gside) * 2.2 * r_group, (g // gside) * 2.2 * r_group
        m = min(per, n - g * per)
        if m <= 0:
            break
        jitter = rng.uniform(-0.12, 0.12, size=(m, 2))
        pos.append(lattice[:m] + jitter + (cx, cy))
        grp.append(np.full(m, g, dtype=np.int64))
        e = np.array([cx, cy, 0.0, r_group, r_group])
        params.append(e)
        specs.append(GroupSpec(f"g{g}", e, e[None].copy()))
    positions = np.ascontiguousarray(np.vstack(pos))
    state = SwarmState(
        positions=positions,
        velocities=np.zeros_like(positions),
        group=np.concatenate(grp),
        radius=np.full(len(positions), RADIUS),
        params=np.array(params),
        rates=np.zeros((len(params), 5)),
    )
    return state, specs


def bench_once(n: int, groups: int, steps: int, engine: str = "numba") -> dict[str, Any]:
    state, specs = bench_state(n, groups)
    sim = Simulator(state, specs, SimConfig(dt=0.05, engine=engine))
    for _ in range(3):  # compile and warm up
        sim.step()
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step()
    wall = time.perf_counter() - t0
    return {
        "engine": "swarmnav" if engine == "numba" else f"swarmnav-{engine}",
        "robots": state.n_robots,
        "groups": state.n_groups,
        "steps": steps,
        "wall_s": round(wall, 4),
        "robot_steps_per_s": round(state.n_robots * steps / wall, 1),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "contacts": sim.contacts,
    }


def run_bench(robots: list[int], groups: int, steps: int, engine: str = "numba"):
    """Yield one result dict per size, each measured in a fresh process."""
    for n in robots:
        cmd = [sys.executable, "-m", "swarmnav.experiments.bench", str(n), str(groups),
               str(steps), engine]  # fmt: skip
        out = subprocess.run(cmd, capture_output=True, text=True, check=False)
        if out.returncode != 0:
            raise RuntimeError(f"benchmark of {n} robots failed: {out.stderr.strip()[-500:]}")
        yield json.loads(out.stdout.strip().splitlines()[-1])


if __name__ == "__main__":
    n_, g_, s_, e_ = sys.argv[1:5]
    print(json.dumps(bench_once(int(n_), int(g_), int(s_), e_)))
