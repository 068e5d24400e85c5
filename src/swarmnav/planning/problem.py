"""A planning query and a planner's answer."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


def _config(value: ArrayLike, name: str) -> FloatArray:
    v = np.asarray(value, dtype=float).reshape(-1)
    if v.shape != (5,) or not np.isfinite(v).all():
        raise ValueError(f"{name} must be 5 finite numbers [x, y, theta, s, t], got {value!r}")
    v = v.copy()
    v.setflags(write=False)
    return v


@dataclass(frozen=True, init=False, eq=False)
class PlanningProblem:
    """Start and goal configurations ``[x, y, theta, s, t]`` of one group's ellipse."""

    start: FloatArray
    goal: FloatArray

    def __init__(self, start: ArrayLike, goal: ArrayLike) -> None:
        object.__setattr__(self, "start", _config(start, "start"))
        object.__setattr__(self, "goal", _config(goal, "goal"))


@dataclass
class PlanResult:
    """A planner's answer.

    ``configurations`` is ``(P, 5)``: the first row is the start, the last the goal. Thetas are
    unwrapped along the path (each step turns the shortest way modulo pi), so the last theta may
    differ from the goal's by a multiple of pi: the same ellipse. Empty ``(0, 5)`` when not found.
    ``length`` is in the state space's metric (``inf`` when not found). ``first_solution_s``:
    time to the first path found, before it was simplified (None when not found).
    """

    found: bool
    configurations: FloatArray
    length: float
    planning_time_s: float
    roadmap_vertices: int = 0
    roadmap_edges: int = 0
    planner: str = "prm"
    message: str = ""
    first_solution_s: float | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable values (``length`` is None when not found)."""
        return {
            "planner": self.planner,
            "found": bool(self.found),
            "length": float(self.length) if math.isfinite(self.length) else None,
            "planning_time_s": float(self.planning_time_s),
            "first_solution_s": _plain(self.first_solution_s),
            "roadmap_vertices": int(self.roadmap_vertices),
            "roadmap_edges": int(self.roadmap_edges),
            "message": self.message,
            "configurations": np.asarray(self.configurations, dtype=float).tolist(),
            **{k: _plain(v) for k, v in self.extra.items()},
        }


def _plain(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v
