"""Ready-made planning problems for tests, benchmarks and demos."""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmnav.planning.maps import Map, PolygonMap
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import ValidityChecker, make_checker


@dataclass(frozen=True, eq=False)
class PlanningSetup:
    """A map, the space over it, a checker and a query: everything a planner needs."""

    map: Map
    space: EllipseStateSpace
    checker: ValidityChecker
    problem: PlanningProblem
    resolution: float


def corridor_problem(
    gap: float = 1.8,
    wall_thickness: float = 0.4,
    radius: float = 1.6,
    area_fraction: float = 0.8,
    resolution: float = 0.05,
) -> PlanningSetup:
    """A 30 x 16 world split by a wall at x = 15 with one gap, ``|y - 8| < gap / 2``.

    Start and goal are circles of ``radius`` (diameter 3.2 > gap) at (3, 8) and (27, 8); the
    area must stay at least ``area_fraction`` of the circle's (6.43 by default), so the group
    must stretch into an ellipse such as s = 2.8, t = 0.75 (area 6.6) to pass along x.
    """
    xw0, xw1 = 15.0 - wall_thickness / 2, 15.0 + wall_thickness / 2
    lo, hi = 8.0 - gap / 2, 8.0 + gap / 2
    world = PolygonMap(
        (0.0, 0.0, 30.0, 16.0),
        [
            [(xw0, 0.0), (xw1, 0.0), (xw1, lo), (xw0, lo)],
            [(xw0, hi), (xw1, hi), (xw1, 16.0), (xw0, 16.0)],
        ],
    )
    space = EllipseStateSpace(
        bounds=world.bounds,
        s_bounds=(0.5, 3.2),
        t_bounds=(0.5, 3.2),
        min_area=area_fraction * math.pi * radius * radius,
    )
    problem = PlanningProblem([3.0, 8.0, 0.0, radius, radius], [27.0, 8.0, 0.0, radius, radius])
    return PlanningSetup(world, space, make_checker(space, world), problem, resolution)
