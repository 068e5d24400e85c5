"""A world to drive from your own code: a controller, robots, a map and observers.

    import swarmnav

    world = swarmnav.make("deviation-2groups", seed=3)
    while not world.done():
        world.step()
    print(world.metrics()["completion_step"])

``make`` takes a bundled scenario's name, a scenario file or a ``Scenario``, and overrides of
its method and ``simulation`` fields. The world plans the path of every ``plan: true`` group on
the map before its first step, keeps the robots out of the obstacles, tests completion after
every step and records every ``record_stride``-th state. ``run()`` steps it to the end;
``metrics()`` gives what ``swarmnav run`` writes to ``metrics.json``.

A world is a ``Controller`` (``world.controller``) driving robots: by default swarmnav's double
integrators, fused with the controller in the compiled engine, or any ``RobotModel`` given as
``robots=`` (then the world measures them, sends the commands and lets them move).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from swarmnav.control.controller import Controller
from swarmnav.control.obstacles import (
    ObstacleField,
    WallTerms,
    obstacle_repulsion,
    resolve_obstacle_contacts,
)
from swarmnav.geometry.ellipse import contains
from swarmnav.planning.group_paths import (
    obstacle_polygons,
    obstacle_union,
    plan_scenario,
    scenario_map,
)
from swarmnav.planning.traffic import Traffic
from swarmnav.scenario import (
    CompletionKind,
    Implementation,
    Method,
    OverrideError,
    Scenario,
    ScenarioError,
    load_scenario,
    uses_robot_models,
)
from swarmnav.sim import batch
from swarmnav.sim.kernels import TRAFFIC, UNDECIDED_COMPLETION
from swarmnav.sim.loop import ControlLoop, make_engine, robot_model_loop
from swarmnav.sim.observers import (
    COMPLETE,
    GOAL_REGION,
    SETTLED,
    UNDECIDED,
    Observed,
    nearest_in_own_group,
    observe_step,
    series_counts,
)
from swarmnav.sim.placement import assign_groups, initial_state
from swarmnav.sim.protocol import Engine
from swarmnav.sim.recorder import Recorder, headings_of
from swarmnav.sim.robots import RobotModel
from swarmnav.sim.state import SwarmState

Progress = Callable[[int, int], None]

#: The time series a world samples every ``record_stride`` steps (``series_*`` in
#: trajectory.npz).
SERIES = ("time", "cohesion", "coherence", "mean_speed", "at_goal", "congested")
#: Below this many robots the compiled sampler finds nearest neighbours by brute force.
NEAREST_BRUTE_FORCE = 2048


@dataclass
class RunResult:
    """What a run produced: its metrics, its recording and the world at the end."""

    metrics: dict[str, Any]
    recording: dict[str, np.ndarray]
    world: World
    scenario: Scenario
    series: dict[str, list[float]] = field(default_factory=dict)
    obstacles: Any = None  # shapely geometry of the map's obstacles, for figures

    @property
    def sim(self) -> Engine:
        """The world's engine at the end of the run."""
        return self.world.engine


def coherence(positions: np.ndarray, group: np.ndarray) -> float:
    """Fraction of robots whose nearest neighbour belongs to their own group."""
    if len(positions) < 2:
        return 1.0
    _, idx = cKDTree(positions).query(positions, k=2)
    return float((group[idx[:, 1]] == group).mean())


def in_goal(positions: np.ndarray, robot_goals: np.ndarray) -> np.ndarray:
    """Which robots are inside their goal region (``robot_goals``: ``(N, 5)``, one per robot)."""
    e = robot_goals
    return contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])


class World:
    """A scenario's world: its map, its controller, its robots and what is measured of them.

    Build it with ``swarmnav.make``. ``source`` names the scenario in error messages.
    """

    def __init__(
        self, scenario: Scenario, source: str = "<scenario>", robots: RobotModel | None = None
    ) -> None:
        self.source = source
        self.plans: dict[str, dict] = {}
        self.map = scenario_map(scenario, source)
        self.obstacles: ObstacleField | None = None
        if self.map is not None:
            scenario, self.plans = plan_scenario(scenario, source, self.map)
            polygons = obstacle_polygons(self.map)
            # Exact distances wherever the walls repel a robot or one may touch them.
            reach = max(scenario.planning.obstacle_delta,
                        max((g.robots.radius for g in scenario.groups), default=0.0))  # fmt: skip
            found = ObstacleField(obstacle_union(self.map), reach)
            self.obstacles = None if found.empty else found
        self.path_found = all(p["found"] for p in self.plans.values())
        if not self.path_found:
            # Nothing to run: a group has no path.
            scenario = scenario.with_overrides(max_steps=1)
        self.scenario = scenario
        self.controller = Controller.from_scenario(scenario)
        hook = self._obstacle_term() if self.obstacles is not None else None
        #: Whether the engine keeps the robots off the obstacles itself (compiled).
        self._walls_in_engine = False
        if robots is None:
            state, self.robots_outside = initial_state(scenario)
            self.engine: Engine
            if uses_robot_models(scenario):
                self.engine = robot_model_loop(scenario, state, self.controller, hook)
            elif hook is not None and scenario.simulation.engine == Implementation.numba:
                p = scenario.planning
                walls = WallTerms(self.obstacles.walls, p.obstacle_delta, p.obstacle_k_rep)
                self.engine = make_engine(state, self.controller, scenario.simulation,
                                          walls=walls)  # fmt: skip
                self._walls_in_engine = True
            else:
                self.engine = make_engine(state, self.controller, scenario.simulation,
                                          robot_hook=hook)  # fmt: skip
            self._own_robots = True
        else:
            group, self.robots_outside = assign_groups(robots.positions, self.controller.params)
            self.engine = ControlLoop(self.controller, robots, group, scenario.simulation.dt,
                                      robot_hook=hook)  # fmt: skip
            self._own_robots = False
        self.recorder = Recorder(scenario.simulation.record_stride)
        self.recorder.maybe_record(self.engine, force=True)
        self.series: dict[str, list[float]] = {k: [] for k in SERIES}
        # What is measured after every step.
        self._group = self.engine.state.group.copy()  # fixed for the whole run (eq. 1)
        goals = self.controller.goals  # the goal regions (goal_regions(scenario))
        self._robot_goals = goals[self._group]
        self.completion_step: int | None = None
        g = self.controller.n_groups
        self._group_done = np.full(g, -1, dtype=np.int64)  # -1: not yet
        self._congestion = np.zeros(1, dtype=np.int64)
        c = scenario.completion
        kind = GOAL_REGION if c.kind == CompletionKind.goal_region else SETTLED
        #: observe_step's arguments: what is measured after a step, kept in place.
        n = self.engine.n_robots
        #: Per robot: the steps outside its ellipse without a break, and the longest spell.
        self._outside = np.zeros(n, dtype=np.int64)
        self._longest_outside = np.zeros(n, dtype=np.int64)
        self._observer = Observed(
            goals=goals,
            slow=float(c.congestion_speed),
            missing=np.zeros(g, dtype=np.int64),
            group_done=self._group_done,
            congestion=self._congestion,
            kind=kind,
            speed=float(c.speed),
            cohesion=float(c.cohesion),
            outside=self._outside,
            longest=self._longest_outside,
        )
        self.obstacle_contacts = 0
        #: Several groups on a map: free space and deadlocks (planning.traffic).
        self.traffic: Traffic | None = None
        if self.map is not None and self.path_found:
            self.traffic = Traffic(scenario, self.map, self.controller, polygons)
        self.wall_time_s = 0.0
        #: Run whole stretches of steps in compiled code where the engine allows it (the
        #: same results as stepping one by one; off: every step from Python).
        self.compiled = True

    def _obstacle_term(self) -> Callable[[Any], np.ndarray]:
        p = self.scenario.planning
        field = self.obstacles

        def term(engine: Any) -> np.ndarray:
            st = engine.state
            n = len(st.radius)
            delta, k_rep = np.full(n, p.obstacle_delta), np.full(n, p.obstacle_k_rep)
            return obstacle_repulsion(field, st.positions, st.radius, delta, k_rep)

        return term

    # -- reading -------------------------------------------------------------------------------
    @property
    def state(self) -> SwarmState:
        """Positions, velocities, group and radius of every robot, and the groups' ellipses
        (``params``, also ``ellipses``), as the engine has them now."""
        return self.engine.state

    @property
    def step_count(self) -> int:
        """Steps made so far."""
        return self.engine.step_count

    @property
    def dt(self) -> float:
        """The time step (seconds)."""
        return self.scenario.simulation.dt

    def done(self) -> bool:
        """True once the run is over: completed (when the scenario stops on completion), at
        ``max_steps``, or not runnable because a group's path was not found."""
        sim = self.scenario.simulation
        if not self.path_found or self.engine.step_count >= sim.max_steps:
            return True
        return self.completion_step is not None and sim.stop_on_completion

    # -- stepping ------------------------------------------------------------------------------
    @property
    def congestion(self) -> int:
        """Robot-steps spent slower than ``completion.congestion_speed`` outside the goal."""
        return int(self._congestion[0])

    @property
    def group_done(self) -> list[int | None]:
        """Each group's completion step (None until every robot of it is in its goal region)."""
        return [None if k < 0 else int(k) for k in self._group_done]

    def step(self, n: int = 1) -> int:
        """Advance by up to ``n`` steps (fewer if the run ends first); returns the steps made."""
        t0 = time.perf_counter()
        made = 0
        sim = self.scenario.simulation
        while made < n and not self.done():
            eng = self.engine
            fast = self.compiled and eng.fused and eng.wants_compiled()
            watch = None
            if fast and self.traffic is not None:
                # The traffic rules' quiet steps are compiled too (sim.watch).
                watch = self.traffic.quiet_watch()
                fast = watch is not None
            if not fast:
                self._step_once()
                made += 1
                continue
            todo = min(n - made, sim.max_steps - eng.step_count)
            got, why, self.completion_step = eng.run_compiled(
                todo, self._observer, sim.record_stride, sim.stop_on_completion,
                self.completion_step, watch,
            )  # fmt: skip
            made += got
            if why == TRAFFIC:
                # The step made needs the rules: as _step_once goes on after the engine's step.
                self.traffic._prev = watch.before.copy()
                self.traffic.after_step(eng.step_count)
                self.recorder.maybe_record(eng)
                self._observe_compiled()
                continue
            if why == UNDECIDED_COMPLETION:
                self._decide_completion()
            if got and eng.step_count % sim.record_stride == 0:
                self.recorder.maybe_record(eng)
                self._sample_compiled()
                if self.traffic is not None:
                    self.traffic.measure(self.controller.params)
        self.wall_time_s += time.perf_counter() - t0
        return made

    def run(self, progress: Progress | None = None) -> RunResult:
        """Step to the end of the run; ``progress(step, max_steps)`` is called now and then."""
        total = self.scenario.simulation.max_steps
        while not self.done():
            self.step(20 - self.engine.step_count % 20)
            if progress is not None:
                progress(self.engine.step_count, total)
        if progress is not None:
            progress(self.engine.step_count, self.engine.step_count)
        return self.result()

    def _step_once(self) -> None:
        eng = self.engine
        if self.traffic is not None:
            self.traffic.before_step()
        eng.step()
        if self.traffic is not None:
            self.traffic.after_step(eng.step_count)
        if self.obstacles is not None and self._own_robots and not self._walls_in_engine:
            st = eng.state
            self.obstacle_contacts += resolve_obstacle_contacts(
                self.obstacles, st.positions, st.velocities, st.radius
            )
        self.recorder.maybe_record(eng)
        if self.compiled and eng.fused:
            self._observe_compiled()
        else:
            self._observe()

    def _observe_compiled(self) -> None:
        """This step's observations by ``observe_step``, on the fused engine's own arrays."""
        eng = self.engine
        eng.sync()  # the obstacles' contact pass may have moved robots through eng.state
        pos, vel, grp, ids = eng.slots()
        step = eng.step_count
        found = observe_step(
            pos, vel, grp, self._observer, step, self.completion_step is None,
            self.controller.paths.arrived, self.controller.params, ids,
        )  # fmt: skip
        if step % self.scenario.simulation.record_stride == 0:
            self._sample_compiled()
        if found == COMPLETE:
            self.completion_step = step
        elif found == UNDECIDED:
            self._decide_completion()

    def _observe(self) -> None:
        """This step's observations, in NumPy (the readable form of ``observe_step``)."""
        eng = self.engine
        c = self.scenario.completion
        step = eng.step_count
        positions = eng.state.positions
        at_goal = in_goal(positions, self._robot_goals)
        e = self.controller.params[self._group]
        out = ~contains(positions, e[:, 0], e[:, 1], e[:, 2], e[:, 3], e[:, 4])
        self._outside[:] = np.where(out, self._outside + 1, 0)
        np.maximum(self._longest_outside, self._outside, out=self._longest_outside)
        v = eng.state.velocities
        speed = np.hypot(v[:, 0], v[:, 1])
        congested = (speed < c.congestion_speed) & ~at_goal
        self._congestion[0] += int(congested.sum())
        # A group is done at the first step none of its robots is outside its goal region.
        missing = np.bincount(self._group, weights=~at_goal, minlength=self.controller.n_groups)
        done = self._group_done
        done[(missing == 0) & (done < 0)] = step
        if step % self.scenario.simulation.record_stride == 0:
            n = len(speed)
            self._sample(
                eng.cohesion(), coherence(positions, self._group),
                float(speed.mean()) if n else 0.0, float(at_goal.mean()) if n else 1.0,
                float(congested.mean()) if n else 0.0,
            )  # fmt: skip
        if self.completion_step is None and self._complete(at_goal, speed):
            self.completion_step = step

    def _sample(self, cohesion: float, coherence: float, mean_speed: float, at_goal: float,
                congested: float) -> None:  # fmt: skip
        s = self.series
        s["time"].append(self.engine.step_count * self.dt)
        s["cohesion"].append(cohesion)
        s["coherence"].append(coherence)
        s["mean_speed"].append(mean_speed)
        s["at_goal"].append(at_goal)
        s["congested"].append(congested)

    def _sample_compiled(self) -> None:
        """The series' sample of this step from the fused engine's own arrays (compiled)."""
        eng = self.engine
        pos, vel, grp, ids = eng.slots()
        n = len(pos)
        if not n:
            self._sample(1.0, 1.0, 0.0, 1.0, 0.0)
            return
        speed = np.empty(n)
        goals, slow = self._observer.goals, self._observer.slow
        inside, at_goal, congested = series_counts(pos, vel, grp, ids, goals, slow,
                                                   self.controller.params, speed)  # fmt: skip
        if n < NEAREST_BRUTE_FORCE:
            near = nearest_in_own_group(pos, grp) / n if n > 1 else 1.0
        else:
            near = coherence(eng.state.positions, self._group)
        self._sample(inside / n, near, float(speed.mean()), at_goal / n, congested / n)

    # -- batched runs ----------------------------------------------------------------------------
    def batchable(self) -> bool:
        """Whether this world can run in a batch (``run_worlds``): the fused engine on one
        thread (``sim.batch.Batch.accepts``), no obstacles and no Python hook."""
        eng = self.engine
        return (self.compiled and self.path_found and self.obstacles is None
                and self._own_robots and eng.fused
                and batch.Batch.accepts(eng))  # fmt: skip

    def _add_to(self, runs: batch.Batch) -> int:
        sim = self.scenario.simulation
        return runs.add(self.engine, self._observer, sim.record_stride, sim.stop_on_completion,
                        sim.max_steps)  # fmt: skip

    def _take_batch(self, runs: batch.Batch, k: int, wall_time_s: float) -> None:
        """This world's run made in a batch (run ``k`` of ``runs``): the engine takes back its
        robots, the world its completion and its series' samples."""
        self.completion_step, samples = runs.outcome(k)
        n = self.engine.n_robots
        stride = self.scenario.simulation.record_stride
        for q, (inside, near, at_goal, congested, speed) in enumerate(samples.tolist()):
            self.series["time"].append((q + 1) * stride * self.dt)
            self.series["cohesion"].append(int(inside) / n)
            self.series["coherence"].append(int(near) / n if n > 1 else 1.0)
            self.series["mean_speed"].append(speed)
            self.series["at_goal"].append(int(at_goal) / n)
            self.series["congested"].append(int(congested) / n)
        self.wall_time_s += wall_time_s

    def _decide_completion(self) -> None:
        """The completion test of this step, in NumPy (when the compiled one could not tell)."""
        st = self.engine.state
        v = st.velocities
        at_goal = in_goal(st.positions, self._robot_goals)
        if self.completion_step is None and self._complete(at_goal, np.hypot(v[:, 0], v[:, 1])):
            self.completion_step = self.engine.step_count

    def _complete(self, at_goal: np.ndarray, speed: np.ndarray) -> bool:
        c = self.scenario.completion
        if c.kind == CompletionKind.goal_region:
            return bool(at_goal.all())
        if not self.controller.paths.arrived.all():
            return False
        mean_speed = float(speed.mean()) if len(speed) else 0.0
        return mean_speed < c.speed and self.engine.cohesion() >= c.cohesion

    # -- results -------------------------------------------------------------------------------
    def metrics(self) -> dict[str, Any]:
        """The run's measurements so far: the keys of ``metrics.json`` (docs/cli.md, "Metrics")."""
        eng = self.engine
        sc = self.scenario
        st = eng.state
        radii = np.unique(st.radius)
        min_d = min(eng.min_pair_distance, eng.final_min_pair_distance())
        gap = eng.min_intergroup_gap
        names = [g.name for g in sc.groups]
        uncoordinated = sc.method == Method.uncoordinated
        steps = eng.step_count
        return {
            "scenario": sc.name,
            "scenario_hash": sc.content_hash(),
            "method": sc.method,
            "n_robots": st.n_robots,
            "n_groups": st.n_groups,
            "steps": steps,
            "completed": self.completion_step is not None,
            "completion_step": self.completion_step,
            "min_pair_distance": None if math.isinf(min_d) else min_d,
            "robot_radius": float(radii[0]) if len(radii) == 1 else [float(r) for r in radii],
            "contacts": eng.contacts,
            "contact_corrections": eng.contact_corrections,
            "unresolved_overlaps": eng.unresolved_overlaps,
            "safety_changes": eng.safety_changes,
            "safety_unmet": eng.safety_unmet,
            **self.stranded_metrics(),
            # Inside the own group's ellipse; undefined without an abstraction.
            "cohesion": None if uncoordinated else eng.cohesion(),
            "coherence": coherence(st.positions, st.group),
            "min_coherence": min(self.series["coherence"], default=1.0),
            "min_cohesion": None
            if uncoordinated
            else min(self.series["cohesion"], default=eng.cohesion()),
            "group_completion_steps": dict(zip(names, self.group_done, strict=True)),
            "congestion": self.congestion,
            "min_intergroup_gap": None if math.isinf(gap) else gap,
            "robot_obstacle_contacts": self.obstacle_contacts
            + (self.engine.counts.obstacle_contacts if self._walls_in_engine else 0),
            **(
                {}
                if self.traffic is None
                else self.traffic.metrics([k is not None for k in self.group_done])
            ),
            "plans": self.plans,
            "robots_outside_initial_ellipses": self.robots_outside,
            **self.metrics_of_time(),
            "seed": sc.simulation.seed,
            "dt": sc.simulation.dt,
            "engine": sc.simulation.engine,
        }

    def stranded_metrics(self) -> dict[str, Any]:
        """``stranded_robots``: the robots that have been outside their own ellipse for longer
        than ``completion.stranded_time`` without a break, at any time of the run;
        ``max_time_outside_s``: the longest such spell of any robot (None without an
        abstraction, where the ellipses do not move)."""
        if self.scenario.method == Method.uncoordinated:
            return {"stranded_robots": None, "max_time_outside_s": None}
        limit = self.scenario.completion.stranded_time
        spell = self._longest_outside * self.dt
        return {"stranded_robots": int(np.count_nonzero(spell > limit)),
                "max_time_outside_s": float(spell.max(initial=0))}  # fmt: skip

    def metrics_of_time(self) -> dict[str, Any]:
        """The metrics that measure time: ``wall_time_s`` (the time spent stepping) and
        ``robot_steps_per_s``."""
        wall = self.wall_time_s
        work = self.engine.n_robots * self.engine.step_count
        return {"wall_time_s": wall, "robot_steps_per_s": work / wall if wall > 0 else None}

    def recording(self) -> dict[str, np.ndarray]:
        """Every ``record_stride``-th state and the current one, as arrays (trajectory.npz's
        ``steps``, ``time``, ``positions``, ``velocities``, ``headings``, ``params``, ``group``,
        ``radius``)."""
        self.recorder.maybe_record(self.engine, force=True)
        return self.recorder.arrays(self.engine)

    def result(self) -> RunResult:
        """The metrics, the recording and the series now."""
        metrics = self.metrics()
        rec = self.recording()
        obstacles = None if self.obstacles is None else self.obstacles.geometry
        series = {k: list(v) for k, v in self.series.items()}
        return RunResult(metrics, rec, self, self.scenario, series, obstacles)

    def render(self, ax: Any = None) -> Any:
        """Draw the current state on ``ax`` (a matplotlib Axes; by default a new figure's, on
        the Agg canvas: no pyplot, no window, the caller's backend untouched); returns ``ax``."""
        from swarmnav.viz.figures import draw_frame, new_figure

        if ax is None:
            ax = new_figure((6.0, 6.0)).add_subplot()
        st = self.state
        obstacles = None if self.obstacles is None else self.obstacles.geometry
        draw_frame(ax, st.positions, st.params, st.group, st.radius, obstacles,
                   headings=headings_of(self.engine))  # fmt: skip
        ax.set_title(f"{self.scenario.name}: t = {self.step_count * self.dt:.1f} s")
        ax.autoscale_view()
        return ax


class Cancelled(Exception):
    """``run_worlds`` was told to stop (its ``cancel`` was set): no result."""


def run_worlds(worlds: list[World], cancel: np.ndarray | None = None) -> list[RunResult]:
    """Run every world to its end; the results in order, each what ``world.run()`` gives.

    The batchable worlds (``World.batchable``) run together, in one compiled call
    (``swarmnav.sim.batch``), and give the same results as alone; the others, and a batched
    run the compiled loop could not finish (``sim.batch.UNDECIDED_COMPLETION``, ``BROKEN``),
    run alone.
    A batched run keeps no trajectory frames but its first and last (``recording()``); its
    series are whole; its ``wall_time_s`` is its share of the batch's time, by robot-steps.
    ``cancel`` (``Batch.run``'s: an int64 array of one element another thread may set):
    raises ``Cancelled`` once it is set, within a stretch of steps of the batched runs.
    """
    runs = batch.Batch()
    index = {id(w): w._add_to(runs) for w in worlds if w.batchable()}
    t0 = time.perf_counter()
    status = runs.run(cancel)
    wall = time.perf_counter() - t0
    if batch.CANCELLED in status:
        raise Cancelled("the runs were cancelled")
    out: dict[int, RunResult] = {}
    for w in worlds:
        k = index.get(id(w))
        if k is not None and status[k] == batch.DONE:
            w._take_batch(runs, k, 0.0)
            out[id(w)] = w.result()
    work = sum(r.world.engine.n_robots * r.world.step_count for r in out.values())
    for r in out.values():
        w = r.world
        w.wall_time_s = wall * w.engine.n_robots * w.step_count / max(work, 1)
        r.metrics.update(w.metrics_of_time())
    results = []
    for w in worlds:
        if cancel is not None and cancel[0]:
            raise Cancelled("the runs were cancelled")
        if id(w) in out:
            results.append(out[id(w)])
        elif id(w) in index:  # left for Python: run it again, alone
            results.append(World(w.scenario, w.source).run())
        else:
            results.append(w.run())
    return results


def make(
    scenario: str | Path | Scenario, robots: RobotModel | None = None, **overrides: Any
) -> World:
    """The world of ``scenario`` (a bundled name, a YAML path or a ``Scenario``).

    ``overrides``: ``method`` and any ``simulation`` field (``seed``, ``max_steps``, ``dt``,
    ``engine``, ...). ``robots``: a ``RobotModel`` to drive instead of swarmnav's double
    integrators (its robots' groups are the ellipses they start in). Bad input raises
    ``ScenarioError`` (``FILE: FIELD: PROBLEM``).
    """
    if isinstance(scenario, Scenario):
        sc, source = scenario, "<scenario>"
    else:
        sc, _ = load_scenario(scenario)
        source = str(scenario)
    method = overrides.pop("method", None)
    try:
        sc = sc.with_overrides(method=method, **overrides)
    except OverrideError as exc:
        raise ScenarioError(source, exc.field, exc.problem) from None
    return World(sc, source, robots)


def run_scenario(
    scenario: Scenario, progress: Progress | None = None, source: str = "<scenario>"
) -> RunResult:
    """Run a scenario to its end: ``World(scenario, source).run(progress)``."""
    return World(scenario, source).run(progress)
