"""Path planning for a group's ellipse in R^4 x S^1: maps, validity, PRM + A*, OMPL planners.

Names below are loaded lazily on first use (PEP 562), so ``import swarmnav.planning.maps`` does
not pull in numba or scipy. ``ompl_backend`` (needs the optional ``ompl``), ``plot``
(matplotlib) and ``bench`` are never imported from here.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "plan": "facade",
    "GroupPlan": "facade",
    "MapError": "maps",
    "OccupancyGrid": "maps",
    "PolygonMap": "maps",
    "load_occupancy_grid": "maps",
    "Planner": "planner",
    "make_planner": "planner",
    "PlanningProblem": "problem",
    "PlanResult": "problem",
    "PlanningSetup": "problems",
    "corridor_problem": "problems",
    "PRMPlanner": "prm",
    "Roadmap": "prm",
    "check_motions": "motion",
    "path_is_valid": "motion",
    "EllipseStateSpace": "space",
    "GridValidityChecker": "validity",
    "PolygonValidityChecker": "validity",
    "ValidityChecker": "validity",
    "make_checker": "validity",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
