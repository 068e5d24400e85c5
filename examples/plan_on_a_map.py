"""Plan a group's path on an occupancy map from your own code: space, checker, planner, problem.

    python examples/plan_on_a_map.py [OUT_DIR]

Generates a SLAM-like office map (as `swarmnav make-map office` writes it), derives the group's
shape bounds and margin from its robots as a scenario's group gets them, plans with the anytime
PRM, prints what it found, and saves OUT_DIR/office.yaml (+ .pgm) and OUT_DIR/plan.png
(default: results/examples).
"""

import sys
from pathlib import Path

from swarmnav.planning.group_paths import least_circle, margin_for, shape_limits
from swarmnav.planning.mapgen import generate_map, sample_pairs
from swarmnav.planning.planner import make_planner
from swarmnav.planning.problem import PlanningProblem
from swarmnav.planning.space import EllipseStateSpace
from swarmnav.planning.validity import make_checker
from swarmnav.scenario import Planning
from swarmnav.viz.plan_plot import plot_plan

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples")
out.mkdir(parents=True, exist_ok=True)

office = generate_map("office", seed=3)
office.write(out / "office.yaml")
grid = office.grid()

# A group of 12 e-pucks: the ellipse holds their footprint, keeps their radius + 0.2 m away.
robots, radius, settings = 12, 0.037, Planning()
circle = least_circle(settings, robots, radius)
lo, hi, min_area = shape_limits(settings, robots, radius, (circle,))
margin = margin_for(settings, radius)
space = EllipseStateSpace(grid.bounds, (lo, hi), (lo, hi), min_area=min_area)
checker = make_checker(space, grid, margin)

((start, goal),) = sample_pairs(grid, 1, circle + margin, seed=1)  # two far-apart free places
problem = PlanningProblem([*start, 0.0, circle, circle], [*goal, 0.0, circle, circle])
planner = make_planner("prm", space, checker, world=grid, time_limit=10.0, seed=0)
result = planner.plan(problem)

print(f"margin {margin:.3f} m, area at least {min_area:.3f} m^2, semi-axes {lo:.3f}-{hi:.3f} m")
if result.found:
    before, after = result.extra["centre_length_before"], result.extra["centre_length_after"]
    print(f"found in {result.planning_time_s:.2f} s (first path after "
          f"{result.first_solution_s:.2f} s) with {result.roadmap_vertices} vertices; "
          f"the centre travels {after:.1f} m (the roadmap's path: {before:.1f} m)")  # fmt: skip
else:
    print(f"not found: {result.message}")
plot_plan(grid, planner.roadmap, result, out / "plan.png")
print(f"map and picture in {out}/")
