"""Plan a group's path on an occupancy map from your own code.

    python examples/plan_on_a_map.py [OUT_DIR]

Generates a SLAM-like office map (as `swarmnav make-map office` writes it), plans a path for a
group of 12 e-pucks between two far-apart free places with one call (`swarmnav.planning.plan`:
the group's shape bounds and margin from its robots, the state space, the validity checker,
the problem and the anytime PRM), prints what it found, and saves OUT_DIR/office.yaml (+ .pgm)
and OUT_DIR/plan.png (default: results/examples).
"""

import sys
from pathlib import Path

from swarmnav.planning import plan
from swarmnav.planning.mapgen import generate_map, sample_pairs
from swarmnav.viz.plan_plot import plot_plan

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples")
out.mkdir(parents=True, exist_ok=True)

office = generate_map("office", seed=3)
office.write(out / "office.yaml")
grid = office.grid()

((start, goal),) = sample_pairs(grid, 1, 0.5, seed=1)  # far apart, 0.5 m from the walls
found = plan(grid, start, goal, robots=12, radius=0.037, time_limit=10.0, seed=0)

lo, hi = found.semi_axes
print(f"margin {found.margin:.3f} m, area at least {found.min_area:.3f} m^2, "
      f"semi-axes {lo:.3f}-{hi:.3f} m")  # fmt: skip
if found.found:
    print(f"found in {found.planning_time_s:.2f} s (first path after "
          f"{found.first_solution_s:.2f} s) with {found.result.roadmap_vertices} vertices; "
          f"the centre travels {found.centre_length:.1f} m (the roadmap's path: "
          f"{found.roadmap_centre_length:.1f} m)")  # fmt: skip
else:
    print(f"not found: {found.message}")
plot_plan(grid, found.roadmap, found.result, out / "plan.png")
print(f"map and picture in {out}/")
