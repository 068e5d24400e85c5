"""The world loop: make a world from a bundled scenario, step it to the end, read its metrics.

    python examples/world_loop.py [OUT_DIR]

Runs the paper's two-group deviation (Fig. 7), prints the metrics swarmnav run would write, and
saves a picture of the last state as OUT_DIR/world_loop.png (default: results/examples).
"""

import sys
from pathlib import Path

import swarmnav

out = Path(sys.argv[1] if len(sys.argv) > 1 else "results/examples")
out.mkdir(parents=True, exist_ok=True)

world = swarmnav.make("deviation-2groups", seed=1)
while not world.done():
    world.step()
m = world.metrics()
print(f"{m['n_robots']} robots, completed: {m['completed']} at step {m['completion_step']}")
print(f"contacts {m['contacts']}, lowest coherence {m['min_coherence']:.2f}")

ax = world.render()  # a matplotlib Axes on its own figure (no pyplot needed)
ax.figure.savefig(out / "world_loop.png", dpi=90)
print(f"picture in {out / 'world_loop.png'}")
