"""A group hook of your own: an extra force on every group's centre, next to eq. 7's.

    python examples/custom_group_hook.py

Four groups cross a square (the paper's Fig. 12). A "current" pushes every group towards +y;
the controller adds it to the congestion forces before their common limit, so the groups still
deviate around each other, drift with the current, and their PD laws bring them back.
"""

import numpy as np

import swarmnav


def current(controller: swarmnav.Controller) -> np.ndarray:
    """(G, 2) accelerations on the groups' centres: 0.15 m/s^2 towards +y, near the middle."""
    centres = controller.params[:, :2]
    near_middle = np.linalg.norm(centres, axis=1) < 4.0
    return np.where(near_middle[:, None], [0.0, 0.15], [0.0, 0.0])


plain = swarmnav.make("deviation-4groups")
drifting = swarmnav.make("deviation-4groups")
drifting.controller.group_hook = current

drift = 0.0  # the largest shift of a group's centre towards +y the current caused
while not (plain.done() and drifting.done()):
    plain.step(25)
    drifting.step(25)
    drift = max(drift, (drifting.state.params[:, 1] - plain.state.params[:, 1]).max())
for world in (plain, drifting):
    m = world.metrics()
    print(
        f"group hook {'on ' if world.controller.group_hook else 'off'}: completed "
        f"{m['completed']} at step {m['completion_step']}, contacts {m['contacts']}"
    )
print(f"the current shifted a group's centre by up to {drift:.2f} m towards +y")
