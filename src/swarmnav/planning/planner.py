"""The planner seam, in the spirit of OMPL: a state space, a validity checker, a problem and a
planner that answers it, so that a planner can be swapped without touching the rest.

``make_planner(name, space, checker, ...)`` is the one place planner names are read: ``"prm"``
(this project's batched PRM with A*) or ``"ompl:NAME"`` (one of OMPL's planners, on the same
space and validity test; needs the optional ``ompl`` package).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from swarmnav.planning.maps import Map
from swarmnav.planning.problem import PlanningProblem, PlanResult
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import ValidityChecker
from swarmnav.scenario import check_planner_name


@runtime_checkable
class Planner(Protocol):
    """Anything that plans a group's path: ``plan(problem) -> PlanResult``."""

    name: str

    def plan(self, problem: PlanningProblem) -> PlanResult:
        """A path from ``problem.start`` to ``problem.goal``, or ``found: False``."""
        ...


def make_planner(
    name: str,
    space: EllipseStateSpace,
    checker: ValidityChecker,
    *,
    vertices: int = 100_000,
    k: int = 10,
    resolution: float = 0.05,
    time_limit: float | None = 10.0,
    seed: int | None = 0,
    world: Map | None = None,
    simplify: bool = True,
    prefer_clearance: float | None = None,
) -> Planner:
    """The planner ``name`` for ``space`` and ``checker``, given ``time_limit`` seconds (None:
    no clock; the PRM only, bounded by ``vertices``).

    ``prm``: ``PRMPlanner`` growing a roadmap of at most ``vertices`` vertices, each joined to
    its ``k`` nearest neighbours, motions checked every ``resolution``, passages sampled on
    ``world``. ``ompl:NAME``: ``OmplPlanner`` (``ompl_backend.PLANNERS``). With ``simplify``,
    either's path is shortcut and smoothed by ``simplify.simplify_path``, keeping
    ``prefer_clearance`` beyond the checker's margin where space allows (default: the margin).
    Raises ``ValueError`` for an unknown name, ``ImportError`` if OMPL is missing.
    """
    check_planner_name(name)
    if name == "prm":
        from swarmnav.planning.prm import PRMPlanner

        return PRMPlanner(space, checker, n_vertices=vertices, k=k, resolution=resolution,
                          seed=seed, world=world, time_limit=time_limit, simplify=simplify,
                          prefer_clearance=prefer_clearance)  # fmt: skip
    from swarmnav.planning.ompl_backend import OmplPlanner

    if time_limit is None:
        raise ValueError("an OMPL planner needs a time limit")

    return OmplPlanner(name.split(":", 1)[1], space, checker, time_limit=time_limit, seed=seed,
                       resolution=resolution, simplify="swarmnav" if simplify else None,
                       world=world, prefer_clearance=prefer_clearance)  # fmt: skip
