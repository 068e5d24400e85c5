"""The same planning problem through OMPL's planners (optional dependency ``ompl`` >= 2.0).

The ellipse's space is the compound of ``SE2StateSpace`` (x, y, yaw = theta) and
``RealVectorStateSpace(2)`` (s, t). OMPL knows nothing of the theta -> theta + pi symmetry (a
distance override from Python is ignored), so the goal is given as two states, yaw and yaw + pi
(except for PRM and PRMstar, which deadlock with such a goal: see ``_TWO_THREADED``).
OMPL's compound distance is a weighted SUM of the parts' distances (not the project's Euclidean
combination), with the same weights; it is never smaller than the project's metric, so OMPL's
motion-check step, set to ``resolution`` in its metric, is at most ``resolution`` in ours.
OMPL's own motion checks are samples; a path counts as found only once the project's
certificate (``planning.motion``) holds for every one of its motions.

Facts of the OMPL 2.0.1 (nanobind) bindings this relies on: no
ScopedState (``si.allocState()``), the validity callback must return a Python bool and must not
raise; seeding: see ``seed_ompl``.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarmnav.planning.maps import Map
from swarmnav.planning.motion import path_is_valid
from swarmnav.planning.prm import preferred_checker
from swarmnav.planning.problem import PlanningProblem, PlanResult
from swarmnav.planning.simplify import simplify_path
from swarmnav.planning.space import EllipseStateSpace, unwrap_thetas
from swarmnav.planning.validity import ValidityChecker
from swarmnav.scenario import OMPL_PLANNERS

#: Planners offered (the schema's list, which a scenario file is checked against).
PLANNERS = OMPL_PLANNERS
#: Asymptotically optimal planners: they get an objective and use all of ``time_limit``.
_OPTIMISING = {"PRMstar", "RRTstar", "BITstar"}

#: Planners whose solve() runs two threads: with a GoalStates goal they deadlock in 2.0.1
#: (measured: the goal's Python-side dispatch and the roadmap lock wait on each other), so
#: they get the goal as ONE state and do not use the theta + pi symmetry at the goal.
_TWO_THREADED = {"PRM", "PRMstar"}


def import_ompl() -> tuple[Any, Any, Any]:
    """``(base, geometric, util)`` of OMPL, or an ImportError that says how to install it."""
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(
            "OMPL planners need the optional 'ompl' package (>= 2.0): "
            "pip install 'swarmnav[planning]'"
        ) from exc
    return ob, og, ou


def seed_ompl(seed: int | None) -> None:
    """Seed OMPL's RNG with ``seed + 1`` (OMPL refuses 0); None leaves it alone.

    After the first random number OMPL logs an error ("changing seed now will not lead to
    deterministic sampling") but, measured with 2.0.1, planners created afterwards do repeat
    for a seed (RRTConnect gives the same path), so the message is silenced.
    """
    if seed is None:
        return
    _, _, ou = import_ompl()
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed) + 1)
    finally:
        ou.setLogLevel(level)


def _wrap_2pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class OmplSpace:
    """OMPL ``SpaceInformation`` for an ``EllipseStateSpace`` and a project checker."""

    def __init__(
        self, space: EllipseStateSpace, checker: ValidityChecker, resolution: float
    ) -> None:
        ob, _, _ = import_ompl()
        self.ob = ob
        self.space = space
        self.checker = checker
        wp, wa, ws = space.weights
        se2 = ob.SE2StateSpace()
        b = ob.RealVectorBounds(2)
        xmin, ymin, xmax, ymax = space.bounds
        b.setLow(0, xmin)
        b.setHigh(0, xmax)
        b.setLow(1, ymin)
        b.setHigh(1, ymax)
        se2.setBounds(b)
        se2.setSubspaceWeight(1, wa / wp)  # SE2 distance: |dxy| + (wa / wp) |dyaw|
        shape = ob.RealVectorStateSpace(2)
        sb = ob.RealVectorBounds(2)
        sb.setLow(0, space.s_bounds[0])
        sb.setHigh(0, space.s_bounds[1])
        sb.setLow(1, space.t_bounds[0])
        sb.setHigh(1, space.t_bounds[1])
        shape.setBounds(sb)
        cs = ob.CompoundStateSpace()
        cs.addSubspace(se2, wp)
        cs.addSubspace(shape, ws)
        self.state_space = cs
        self.si = ob.SpaceInformation(cs)
        self.calls = 0
        one = getattr(checker, "is_valid_one", None)
        buf = np.zeros((1, 5))

        def valid(state: Any) -> bool:
            # Never raise into OMPL (it aborts the process) and return a Python bool.
            try:
                self.calls += 1
                pose = state[0]
                sh = state[1]
                if one is not None:
                    return bool(one(pose.getX(), pose.getY(), pose.getYaw(), sh[0], sh[1]))
                buf[0] = (pose.getX(), pose.getY(), pose.getYaw(), sh[0], sh[1])
                return bool(checker.is_valid(buf)[0])
            except Exception:
                return False

        self._valid = valid  # keep a reference for the lifetime of si
        self.si.setStateValidityChecker(valid)
        self.si.setStateValidityCheckingResolution(
            min(1.0, float(resolution) / cs.getMaximumExtent())
        )
        self.si.setup()

    def state(self, config: NDArray[np.float64] | list[float], yaw_offset: float = 0.0) -> Any:
        """A newly allocated OMPL state for ``[x, y, theta, s, t]``."""
        st = self.si.allocState()
        st[0].setX(float(config[0]))
        st[0].setY(float(config[1]))
        st[0].setYaw(_wrap_2pi(float(config[2]) + yaw_offset))
        st[1][0] = float(config[3])
        st[1][1] = float(config[4])
        return st

    @staticmethod
    def config(state: Any) -> list[float]:
        """``[x, y, theta, s, t]`` of an OMPL state (theta = the SE2 yaw)."""
        return [state[0].getX(), state[0].getY(), state[0].getYaw(), state[1][0], state[1][1]]


def _planner(ob: Any, og: Any, si: Any, name: str) -> tuple[Any, Any | None]:
    """The planner and the objective it needs (None: OMPL's default)."""
    ctor: Callable[[Any], Any] = getattr(og, name)
    objective = None
    if name == "BITstar":
        # Its informed sampler rejects a path-length objective on a compound space; a
        # state-cost integral with unit state cost is the path length all the same.
        objective = ob.StateCostIntegralObjective(si, True)
    elif name in _OPTIMISING:
        objective = ob.PathLengthOptimizationObjective(si)
    return ctor(si), objective


def _densify_yaw(rows: list[list[float]]) -> NDArray[np.float64]:
    """Split OMPL motions whose yaw turns by pi/2 or more (OMPL turns modulo 2 pi, the project
    modulo pi: below pi/2 both turn the same way), so both interpolate the same motion."""
    out = [rows[0]]
    for a, b in itertools.pairwise(rows):
        d = _wrap_2pi(b[2] - a[2])
        n = max(1, math.ceil(abs(d) / (0.45 * math.pi)))
        for i in range(1, n + 1):
            f = i / n
            out.append(
                [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * d,
                 a[3] + f * (b[3] - a[3]), a[4] + f * (b[4] - a[4])]
            )  # fmt: skip
    return np.asarray(out, dtype=float)


def plan_with_ompl(
    space: EllipseStateSpace,
    checker: ValidityChecker,
    problem: PlanningProblem,
    planner_name: str = "RRTConnect",
    time_limit: float = 5.0,
    seed: int | None = 0,
    resolution: float = 0.05,
    simplify: str | None = None,
    world: Map | None = None,
    prefer_clearance: float | None = None,
) -> PlanResult:
    """Solve ``problem`` with an OMPL planner (one of ``PLANNERS``) within ``time_limit`` s.

    Only an exact solution counts as found, and only if the path also passes the project's own
    certified check of its motions (``extra["ompl_exact"]`` tells the two apart). ``seed``
    seeds OMPL's RNG before the planner is made; PRM/PRMstar are not repeatable even so (a
    second thread checks for solutions), nor is any planner that runs to its time limit.
    ``simplify``: ``"swarmnav"`` shortcuts and smooths the path with
    ``simplify.simplify_path`` (as the PRM's), ``"ompl"`` with OMPL's own
    ``PathSimplifier.simplify`` in the time left, None not at all.
    """
    if simplify not in (None, "swarmnav", "ompl"):
        raise ValueError(f"simplify must be None, 'swarmnav' or 'ompl', got {simplify!r}")
    ob, og, ou = import_ompl()
    names = {n.lower(): n for n in PLANNERS}
    if planner_name.lower() not in names:
        raise ValueError(f"unknown OMPL planner {planner_name!r}; choose from {PLANNERS}")
    name = names[planner_name.lower()]
    ou.setLogLevel(ou.LOG_WARN)
    seed_ompl(seed)
    t0 = time.perf_counter()
    osp = OmplSpace(space, checker, resolution)
    si = osp.si
    pdef = ob.ProblemDefinition(si)
    pdef.addStartState(osp.state(problem.start))
    if name in _TWO_THREADED:
        pdef.setGoalState(osp.state(problem.goal))
    else:
        goal = ob.GoalStates(si)
        goal.addState(osp.state(problem.goal))
        goal.addState(osp.state(problem.goal, math.pi))
        pdef.setGoal(goal)
    planner, objective = _planner(ob, og, si, name)
    if objective is not None:
        pdef.setOptimizationObjective(objective)
    planner.setProblemDefinition(pdef)
    planner.setup()
    status = planner.solve(ob.timedPlannerTerminationCondition(float(time_limit)))
    first = time.perf_counter() - t0
    exact = bool(pdef.hasExactSolution())
    configs = np.zeros((0, 5))
    length = math.inf
    message = "" if exact else f"no path within the time limit of {time_limit:g} s ({status})"
    verified = False
    extra: dict[str, Any] = {}
    if exact:
        path = pdef.getSolutionPath()
        if simplify == "ompl":
            rows = [OmplSpace.config(s) for s in path.getStates()]
            extra.update(_lengths(space, unwrap_thetas(_densify_yaw(rows)), "before"))
            left = max(float(time_limit) - (time.perf_counter() - t0), 0.0)
            og.PathSimplifier(si).simplify(path, left)
        rows = [OmplSpace.config(s) for s in path.getStates()]
        rows[0] = [float(v) for v in problem.start]  # the same state; OMPL wrapped its yaw
        configs = unwrap_thetas(_densify_yaw(rows))
        verified = path_is_valid(space, checker, configs, resolution)
        if verified:
            if simplify == "swarmnav":
                extra.update(_lengths(space, configs, "before"))
                left = max(float(time_limit) - (time.perf_counter() - t0), 0.5)
                prefer = preferred_checker(space, checker, world, prefer_clearance)
                out = simplify_path(space, checker, configs, resolution, seed=seed or 0,
                                    time_limit=left, prefer=prefer)  # fmt: skip
                configs = out.configurations
                extra["simplify_time_s"] = out.time_s
            length = float(space.distance(configs[:-1], configs[1:]).sum())
            extra.update(_lengths(space, configs, "after"))
        else:
            message = "OMPL's path fails the project's certified check of its motions"
    elapsed = time.perf_counter() - t0
    if name in _TWO_THREADED:
        n_vertices, n_edges = planner.milestoneCount(), planner.edgeCount()
    else:  # a tree: PlannerData's edge count is the tree's
        data = ob.PlannerData(si)
        planner.getPlannerData(data)
        n_vertices, n_edges = data.numVertices(), data.numEdges()
    return PlanResult(
        found=exact and verified,
        configurations=configs if verified else np.zeros((0, 5)),
        length=length,
        planning_time_s=elapsed,
        roadmap_vertices=int(n_vertices),
        roadmap_edges=int(n_edges),
        planner=f"ompl-{name}",
        message=message,
        first_solution_s=first if exact and verified else None,
        extra={
            **extra,
            "ompl_exact": exact,
            "validity_calls": osp.calls,
            "seed": seed,
            "status": status.asString(),
        },
    )


def _lengths(space: EllipseStateSpace, configs: NDArray[np.float64], when: str) -> dict:
    """A path's length in the space's metric and its centre's length, keyed by ``when``."""
    return {
        f"length_{when}": float(space.distance(configs[:-1], configs[1:]).sum()),
        f"centre_length_{when}": float(np.hypot(*np.diff(configs[:, :2], axis=0).T).sum()),
    }


class OmplPlanner:
    """One of OMPL's planners (``PLANNERS``) behind the project's ``Planner`` protocol: the
    same state space and validity test, ``time_limit`` seconds per query (see
    ``plan_with_ompl``). Raises ``ValueError`` for an unknown planner name, ``ImportError`` if
    the optional ``ompl`` package is missing."""

    def __init__(
        self,
        planner: str,
        space: EllipseStateSpace,
        checker: ValidityChecker,
        time_limit: float = 10.0,
        seed: int | None = 0,
        resolution: float = 0.05,
        simplify: str | None = "swarmnav",
        world: Map | None = None,
        prefer_clearance: float | None = None,
    ) -> None:
        import_ompl()
        names = {n.lower(): n for n in PLANNERS}
        if planner.lower() not in names:
            known = ", ".join(PLANNERS)
            raise ValueError(f"unknown OMPL planner {planner!r}; choose from {known}")
        self.planner = names[planner.lower()]
        self.name = f"ompl:{self.planner}"
        self.space = space
        self.checker = checker
        self.time_limit = float(time_limit)
        self.seed = seed
        self.resolution = float(resolution)
        self.simplify = simplify
        self.world = world if world is not None else getattr(checker, "map", None)
        self.prefer_clearance = prefer_clearance

    def plan(self, problem: PlanningProblem) -> PlanResult:
        """Solve ``problem`` (see ``plan_with_ompl``)."""
        return plan_with_ompl(
            self.space, self.checker, problem, self.planner, self.time_limit, self.seed,
            resolution=self.resolution, simplify=self.simplify, world=self.world,
            prefer_clearance=self.prefer_clearance,
        )  # fmt: skip
