"""Throughput benchmark of the simulator: robot-steps per second, peak memory, bytes per robot.

Workload: aggregation. ``N`` robots (radius 0.2 m, repulsion range 0.6 m) on a jittered hexagonal
lattice at the packing density the scenarios use (0.35), split into ``G`` groups laid out on a
square grid, each held by its own circular ellipse; time step 0.05 s, speed limit 1 m/s. With
``G > 1`` the groups' congestion forces (eq. 7, ``Simulator.congestion_gain``) are on, so that
their cost is part of the figure. Every size runs in a fresh process so that ``peak_rss_mb`` is
that run's own; the first steps (numba compilation, caches) are not timed.

``--compare rvo2`` runs the same workload through RVO2 (the ``pyrvo`` bindings of the C++
library): the agents at the same positions, ``neighborDist = delta``, ``maxNeighbors = 10``,
time horizons 0.5 s, radius 0.2 m, max speed 1 m/s, the same time step, and each agent held by
its group's circle as the ellipse holds the robots: preferred velocity 0 inside, towards the
centre (at most the max speed) outside, so the density stays that of the start, as in the
swarmnav run. (Sending every agent towards the centre instead packs them ever tighter, and RVO2
slows down step after step: not the same workload.) Only ``doStep()`` is timed; the per-agent
Python loop that sets the preferred velocities (part of any RVO2 user's cost, as the bindings
have no batch call) is reported apart, as ``python_loop_s``. ``run_bench`` adds
``swarmnav_over_rvo2``, the ratio of the two throughputs, to RVO2's line.
"""

from __future__ import annotations

import json
import math
import os
import resource
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from swarmnav.control.controller import Controller
from swarmnav.scenario import Group, Implementation, RobotGains, Robots, Safety, Simulation
from swarmnav.sim.loop import make_engine
from swarmnav.sim.state import SwarmState

RADIUS = 0.2
DENSITY = 0.35
DT = 0.05
MAX_SPEED = 1.0
ENGINES = ("numba", "reference", "rvo2")


def bench_state(n: int, groups: int, seed: int = 0) -> tuple[SwarmState, list[Group]]:
    """The benchmark's swarm: ``n`` robots in ``groups`` equal round groups (each staying
    where it is, with the default gains)."""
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
        specs.append(Group(name=f"g{g}", robots=Robots(count=m, radius=RADIUS), ellipse=e.tolist()))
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


def _common(n: int, groups: int, steps: int) -> dict[str, Any]:
    import numba

    return {
        "robots": n,
        "groups": groups,
        "steps": steps,
        "dt": DT,
        "density": DENSITY,
        "threads": numba.get_num_threads(),
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _peak_rss_mb() -> float:
    return round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)


def _rebuilds(engine: Any) -> int:
    # The fused engine's neighbour-list rebuilds so far (the others keep no lists).
    return engine.counts.rebuilds if engine.fused else 0


def bench_once(
    n: int, groups: int, steps: int, engine: str = "numba", group_forces: bool = True
) -> dict[str, Any]:
    """One run of the swarmnav simulator on the benchmark workload, in this process."""

    state, specs = bench_state(n, groups)
    g = state.n_groups
    simulation = Simulation(dt=DT, max_speed=MAX_SPEED, engine=engine)
    # The defaults a scenario has: the safety layer on, braking at the robots' max_accel.
    controller = Controller(specs, engine=engine, safety=Safety(),
                            max_accel=simulation.max_accel)  # fmt: skip
    controller.congestion_gain = np.ones(g) if group_forces and g > 1 else None
    sim = make_engine(state, controller, simulation)
    for _ in range(3):  # compile and warm up
        sim.step()
    times = []
    sim.phase_times = {}
    rebuilds = _rebuilds(sim)
    t0 = time.perf_counter()
    for _ in range(steps):
        t = time.perf_counter()
        sim.step()
        times.append(time.perf_counter() - t)
    wall = time.perf_counter() - t0
    mem = sim.memory_bytes() if hasattr(sim, "memory_bytes") else {"bytes_per_robot": math.nan}
    out = {
        "engine": "swarmnav" if engine == Implementation.numba else f"swarmnav-{engine}",
        **_common(state.n_robots, g, steps),
        "wall_s": round(wall, 4),
        "robot_steps_per_s": round(state.n_robots * steps / wall, 1),
        "step_ms_median": round(1e3 * statistics.median(times), 3),
        "step_ms_min": round(1e3 * min(times), 3),
        "phase_ms_per_step": {k: round(1e3 * v / steps, 3) for k, v in sim.phase_times.items()},
        "peak_rss_mb": _peak_rss_mb(),
        "bytes_per_robot": round(float(mem["bytes_per_robot"]), 1),
        "contacts": sim.contacts,
        "safety_changes": getattr(sim, "safety_changes", 0),
        "list_rebuilds": _rebuilds(sim) - rebuilds,
        "group_forces": bool(group_forces and g > 1),
    }
    return out


def rvo2_workload(n: int, groups: int) -> tuple[Any, Callable[[], None], SwarmState]:
    """The benchmark's workload in RVO2: ``(simulator, set_preferred, initial state)``.

    ``set_preferred()`` sets every agent's preferred velocity (see the module docstring).
    """
    import pyrvo

    state, _ = bench_state(n, groups)
    sim = pyrvo.RVOSimulator(DT, RobotGains().delta, 10, 0.5, 0.5, RADIUS, MAX_SPEED)
    for p in state.positions:
        sim.add_agent((float(p[0]), float(p[1])))
    centres = state.params[state.group, :2]
    holds = state.params[state.group, 3]  # the groups' circles' radii
    m = state.n_robots

    def set_preferred() -> None:
        for i in range(m):
            p = sim.get_agent_position(i)
            dx, dy = centres[i, 0] - p.x, centres[i, 1] - p.y
            d = math.hypot(dx, dy)
            s = min(MAX_SPEED, d - holds[i]) / d if d > holds[i] else 0.0
            sim.set_agent_pref_velocity(i, (dx * s, dy * s))

    return sim, set_preferred, state


def bench_rvo2(n: int, groups: int, steps: int) -> dict[str, Any]:
    """The same workload through RVO2 (``pyrvo``): see the module docstring."""
    delta = RobotGains().delta
    t0 = time.perf_counter()
    sim, set_preferred, state = rvo2_workload(n, groups)
    setup = time.perf_counter() - t0
    m = state.n_robots
    for _ in range(3):
        set_preferred()
        sim.do_step()
    loop = 0.0
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        set_preferred()
        loop += time.perf_counter() - t
        t = time.perf_counter()
        sim.do_step()
        times.append(time.perf_counter() - t)
    wall = sum(times)
    return {
        "engine": "rvo2",
        **_common(m, state.n_groups, steps),
        "threads": 1,  # this build of RVO2 has no OpenMP
        "wall_s": round(wall, 4),
        "robot_steps_per_s": round(m * steps / wall, 1),
        "step_ms_median": round(1e3 * statistics.median(times), 3),
        "step_ms_min": round(1e3 * min(times), 3),
        "python_loop_s": round(loop, 4),
        "setup_s": round(setup, 4),
        "peak_rss_mb": _peak_rss_mb(),
        "preferred_velocity": "held by the group's circle",
        "neighbor_dist": delta,
        "max_neighbors": 10,
        "time_horizon": 0.5,
    }


def _run_child(n: int, groups: int, steps: int, engine: str) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "swarmnav.experiments.bench", str(n), str(groups), str(steps),
           engine]  # fmt: skip
    # OpenBLAS's threads spin after any BLAS call and would compete with the kernels' threads;
    # the simulator makes no BLAS call. NUMBA_NUM_THREADS passes through.
    env = {**os.environ}
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    if out.returncode != 0:
        raise RuntimeError(f"benchmark of {n} robots ({engine}) failed: {out.stderr[-800:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def speedup(ours: dict[str, Any], theirs: dict[str, Any]) -> float:
    """How many times ``ours``'s throughput is ``theirs``'s (two result lines), to 2 decimals."""
    return round(ours["robot_steps_per_s"] / theirs["robot_steps_per_s"], 2)


#: The fields of a result line that describe the workload, not one run's measurement.
_SAME_IN_EVERY_RUN = ("engine", "robots", "groups", "steps", "dt", "density", "threads", "cpus",
                      "bytes_per_robot", "group_forces", "baseline_groups")  # fmt: skip


def summarise(lines: list[dict[str, Any]], paired: list[float], key: str) -> dict[str, Any]:
    """The median line of repeated runs of one engine on one workload.

    ``lines`` are the runs' result lines; ``paired`` a ratio measured run by run (each run
    against its partner run, timed next to it), stored under ``key`` as its median, or nothing
    if empty. The figures of every run are kept, as ``*_runs``.
    """
    rates = [x["robot_steps_per_s"] for x in lines]
    out = {
        **{k: lines[-1][k] for k in _SAME_IN_EVERY_RUN if k in lines[-1]},
        "statistic": "median",
        "runs": len(lines),
        "robot_steps_per_s": round(statistics.median(rates), 1),
        "robot_steps_per_s_runs": rates,
        "peak_rss_mb": max(x["peak_rss_mb"] for x in lines),
        "wall_s": round(sum(x["wall_s"] for x in lines), 4),
    }
    if paired:
        out[key] = round(statistics.median(paired), 2)
        out[f"{key}_runs"] = paired
    return out


def run_bench(
    robots: list[int],
    groups: int | list[int],
    steps: int,
    engine: str = "numba",
    compare: str | None = None,
    repeat: int = 1,
) -> Iterator[dict[str, Any]]:
    """Yield one result dict per run, each from a fresh process.

    For every size, ``repeat`` rounds; a round runs every group count in turn (and, with
    ``compare="rvo2"``, RVO2 right after each: see the module docstring). So the figures that
    are compared were timed next to each other, under the same load:
    ``swarmnav_over_rvo2`` on RVO2's line is against the swarmnav run just before it, and
    ``slowdown`` on the swarmnav line of a later group count is the first group count's
    throughput over this one's, in the same round (``baseline_groups`` names it). With
    ``repeat > 1``, after a size's rounds, one median line per engine and group count
    (:func:`summarise`, ``"statistic": "median"``).
    """
    if engine not in tuple(Implementation):
        raise ValueError(f"unknown engine {engine!r}")
    if compare not in (None, "rvo2"):
        raise ValueError(f"unknown comparison {compare!r} (rvo2)")
    counts = [groups] if isinstance(groups, int) else list(groups)
    if not counts or repeat < 1:
        raise ValueError("give at least one group count and one repeat")
    for n in robots:
        ours_runs: dict[int, list[dict[str, Any]]] = {g: [] for g in counts}
        theirs_runs: dict[int, list[dict[str, Any]]] = {g: [] for g in counts}
        for r in range(repeat):
            for g in counts:
                ours = _run_child(n, g, steps, engine)
                if repeat > 1:
                    ours["run"] = r + 1
                if g != counts[0]:
                    ours["baseline_groups"] = counts[0]
                    ours["slowdown"] = speedup(ours_runs[counts[0]][r], ours)
                ours_runs[g].append(ours)
                yield ours
                if compare is not None:
                    theirs = _run_child(n, g, steps, compare)
                    if repeat > 1:
                        theirs["run"] = r + 1
                    theirs["swarmnav_over_rvo2"] = speedup(ours, theirs)
                    theirs_runs[g].append(theirs)
                    yield theirs
        if repeat == 1:
            continue
        for g in counts:
            runs = ours_runs[g]
            slow = [x["slowdown"] for x in runs if "slowdown" in x]
            yield summarise(runs, slow, "slowdown")
            if theirs_runs[g]:
                ratios = [x["swarmnav_over_rvo2"] for x in theirs_runs[g]]
                yield summarise(theirs_runs[g], ratios, "swarmnav_over_rvo2")


# -- whole runs of a scenario -------------------------------------------------------------------


def bench_scenario_once(spec: str, method: str | None) -> dict[str, Any]:
    """One whole run of scenario ``spec`` through ``World.run``, in this process, timed from
    its first step to its last (planning and the loading of compiled kernels excluded: a short
    run of the same scenario comes first)."""
    import numba

    from swarmnav.world import make

    make(spec, method=method, max_steps=40).run()  # loads (or compiles) every kernel used
    world = make(spec, method=method)
    t0 = time.perf_counter()
    world.run()
    wall = time.perf_counter() - t0
    m = world.metrics()
    eng = world.engine
    threaded = bool(getattr(eng, "parallel", False))
    return {
        "benchmark": "scenario",
        "scenario": m["scenario"],
        "method": m["method"],
        "robots": m["n_robots"],
        "groups": m["n_groups"],
        "steps": m["steps"],
        "completed": m["completed"],
        "us_per_step": round(1e6 * wall / max(m["steps"], 1), 2),
        "wall_s": round(wall, 4),
        "threads": numba.get_num_threads() if threaded else 1,
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "peak_rss_mb": _peak_rss_mb(),
    }


def _scenario_child(spec: str, method: str | None, busy: bool) -> dict[str, Any]:
    """``bench_scenario_once`` in a fresh process; with ``busy``, beside a CPU-bound one."""
    cmd = [sys.executable, "-m", "swarmnav.experiments.bench", "--scenario", spec,
           method or "-"]  # fmt: skip
    env = {**os.environ}
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    hog = None
    if busy:
        hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False, env=env)
    finally:
        if hog is not None:
            hog.kill()
            hog.wait()
    if out.returncode != 0:
        raise RuntimeError(f"benchmark of {spec} ({method}) failed: {out.stderr[-800:]}")
    line = json.loads(out.stdout.strip().splitlines()[-1])
    line["busy"] = busy
    return line


def scenario_methods(spec: str) -> list[str]:
    """The methods a scenario is timed with by default: coordinated and uncoordinated when it
    has several groups (the paper's comparison), else its own."""
    from swarmnav.scenario import load_scenario

    sc, _ = load_scenario(spec)
    if len(sc.groups) > 1:
        return ["coordinated", "uncoordinated"]
    return [sc.method]


def run_scenario_bench(
    spec: str, methods: list[str] | None = None, repeat: int = 1, busy: bool = False
) -> Iterator[dict[str, Any]]:
    """Yield one line per whole run of scenario ``spec``, each from a fresh process.

    A round runs every method in turn, quiet, and with ``busy`` again right after beside a
    CPU-bound process (its line carries ``busy_over_quiet``, its time per step over the quiet
    run's just before). With ``repeat > 1``, after the rounds, one median line per method and
    condition (``"statistic": "median"``).
    """
    methods = methods or scenario_methods(spec)
    runs: dict[tuple[str, bool], list[dict[str, Any]]] = {}
    ratios: dict[str, list[float]] = {m: [] for m in methods}
    for r in range(repeat):
        for m in methods:
            quiet = _scenario_child(spec, m, False)
            if repeat > 1:
                quiet["run"] = r + 1
            runs.setdefault((m, False), []).append(quiet)
            yield quiet
            if busy:
                loaded = _scenario_child(spec, m, True)
                if repeat > 1:
                    loaded["run"] = r + 1
                ratio = round(loaded["us_per_step"] / quiet["us_per_step"], 2)
                loaded["busy_over_quiet"] = ratio
                ratios[m].append(ratio)
                runs.setdefault((m, True), []).append(loaded)
                yield loaded
    if repeat == 1:
        return
    for (m, loaded), lines in runs.items():
        us = [x["us_per_step"] for x in lines]
        same = ("benchmark", "scenario", "method", "robots", "groups", "steps", "threads", "cpus",
                "busy")  # fmt: skip
        out = {
            **{k: lines[-1][k] for k in same},
            "statistic": "median",
            "runs": len(lines),
            "us_per_step": round(statistics.median(us), 2),
            "us_per_step_runs": us,
        }
        if loaded:
            out["busy_over_quiet"] = round(statistics.median(ratios[m]), 2)
            out["busy_over_quiet_runs"] = ratios[m]
        yield out


# -- whole sweeps --------------------------------------------------------------------------------

#: The paper's Fig. 8 sweep: ``swarmnav sweep deviation-2groups`` with its defaults.
FIG8 = {"scenario": "deviation-2groups", "robots": "10:110:10", "seeds": 10}
#: The swarm whose throughput a sweep's is compared with (one group, on the engine's threads),
#: and its timed steps: enough for the engine's choice of threads to probe one thread once
#: (``engine.ThreadChooser``), as a run of a user's does on a busy machine.
REFERENCE_ROBOTS = 10_000
REFERENCE_STEPS = 400


def sweep_once(spec: str, robots: str, seeds: int, batched: bool, workers: int | None,
               busy: bool) -> dict[str, Any]:  # fmt: skip
    """One whole sweep (``experiments.sweep.run_sweep``, both methods) into a new store, timed
    end to end (workers started, runs made and stored); with ``busy``, beside a CPU-bound
    process. Its robot-steps are counted from the stored rows."""
    import tempfile

    from swarmnav.experiments.store import ResultStore
    from swarmnav.experiments.sweep import parse_robots, run_sweep
    from swarmnav.planning.map_bench import busy_cpu
    from swarmnav.scenario import load_scenario

    scenario, _ = load_scenario(spec)
    counts = parse_robots(robots)
    with tempfile.TemporaryDirectory(prefix="swarmnav-bench-") as tmp:
        db = os.path.join(tmp, "sweep.sqlite")
        with busy_cpu(busy):
            cpu0 = _cpu_s()
            t0 = time.perf_counter()
            out = run_sweep(scenario, counts, seeds, ["coordinated", "uncoordinated"], db,
                            workers=workers, batched=batched)  # fmt: skip
            wall = time.perf_counter() - t0
            cpu = _cpu_s() - cpu0
        with ResultStore(db) as store:
            rows = store.rows()
    work = sum(r["robots"] * r["steps"] for r in rows)
    return {
        "benchmark": "sweep",
        "scenario": spec,
        "robots": robots,
        "seeds": seeds,
        "runs": out.total,
        "failures": len(out.failures),
        "batched": batched,
        "busy": busy,
        "workers": workers or os.cpu_count(),
        "wall_s": round(wall, 6),  # (a tiny sweep takes milliseconds)
        "robot_steps": work,
        "steps": sum(r["steps"] for r in rows),
        "robot_steps_per_s": round(work / wall, 1),
        "cpu_s": round(cpu, 3),
        "cpus": os.cpu_count(),
        "load_avg_1min": round(os.getloadavg()[0], 2),
    }


def _cpu_s() -> float:
    """CPU seconds (user and system) of this process and of its children that have ended
    (a sweep's workers, once its pool is shut down): the CPU a sweep needs, less sensitive to
    what else the machine runs than its wall time."""
    me, kids = (
        resource.getrusage(resource.RUSAGE_SELF),
        resource.getrusage(resource.RUSAGE_CHILDREN),
    )
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def run_sweep_bench(
    spec: str = FIG8["scenario"],
    robots: str = FIG8["robots"],
    seeds: int = FIG8["seeds"],
    busy: bool = False,
    compare: bool = True,
    workers: int | None = None,
    steps: int = REFERENCE_STEPS,
    repeat: int = 1,
) -> Iterator[dict[str, Any]]:
    """Yield the figures of whole sweeps, one JSON-able line each. A round: first the
    throughput of ``REFERENCE_ROBOTS`` robots over ``steps`` steps (``bench_once`` in a fresh
    process, the engine's threads), then the sweep with batched runs (``cpu_s``: the CPU
    seconds of the sweep and its workers; ``fraction_of_reference``: its robot-steps per second
    over the reference's; ``fraction_of_reference_median``: over the reference's rate at its
    median step) and, with ``compare``, the same sweep one run at a time (``batched_speedup``
    on the batched line: the unbatched wall time over its own), quiet, then with ``busy`` both
    again beside a CPU-bound process. With ``repeat > 1``, that many rounds, then one median
    line per kind of sweep (``"statistic": "median"``, every round's figures as ``*_runs``).
    A small sweep first loads (or compiles) the workers' kernels, untimed."""
    modes = [True, False] if compare else [True]
    for batched in modes:  # warm-up: numba's cache, for both paths
        sweep_once(spec, "10", 1, batched, workers, False)
    rounds: dict[tuple[bool, bool], list[dict[str, Any]]] = {}
    for r in range(repeat):
        ref = _run_child(REFERENCE_ROBOTS, 1, steps, "numba")
        ref["benchmark"] = "reference"
        if repeat > 1:
            ref["run"] = r + 1
        yield ref
        # The reference's rate over its median step too: on a busy machine a step on threads
        # now and then waits for a thread that is not scheduled, which the mean carries.
        median = ref["robots"] / (1e-3 * ref["step_ms_median"])
        for loaded in [False, True] if busy else [False]:
            lines = {b: sweep_once(spec, robots, seeds, b, workers, loaded) for b in modes}
            for b, line in lines.items():
                line["reference_robot_steps_per_s"] = ref["robot_steps_per_s"]
                line["fraction_of_reference"] = round(
                    line["robot_steps_per_s"] / ref["robot_steps_per_s"], 3
                )
                line["reference_median_robot_steps_per_s"] = round(median, 1)
                line["fraction_of_reference_median"] = round(line["robot_steps_per_s"] / median, 3)
                if repeat > 1:
                    line["run"] = r + 1
                rounds.setdefault((b, loaded), []).append(line)
            if compare:
                lines[True]["batched_speedup"] = round(
                    lines[False]["wall_s"] / lines[True]["wall_s"], 2
                )
            yield from lines.values()
    if repeat == 1:
        return
    for lines in rounds.values():
        out = {k: lines[-1][k] for k in ("benchmark", "scenario", "robots", "seeds", "runs",
                                         "batched", "busy", "workers", "robot_steps")}  # fmt: skip
        out.update({"statistic": "median", "rounds": len(lines)})
        for key in ("wall_s", "cpu_s", "robot_steps_per_s", "fraction_of_reference",
                    "fraction_of_reference_median", "batched_speedup"):  # fmt: skip
            vals = [x[key] for x in lines if key in x]
            if vals:
                out[key] = round(statistics.median(vals), 3)
                out[f"{key}_runs"] = vals
        yield out


if __name__ == "__main__":
    if sys.argv[1] == "--scenario":
        spec_, method_ = sys.argv[2], sys.argv[3]
        print(json.dumps(bench_scenario_once(spec_, None if method_ == "-" else method_)))
        sys.exit(0)
    n_, g_, s_, e_ = sys.argv[1:5]
    if e_ == "rvo2":
        result = bench_rvo2(int(n_), int(g_), int(s_))
    else:
        result = bench_once(int(n_), int(g_), int(s_), e_)
    print(json.dumps(result))
