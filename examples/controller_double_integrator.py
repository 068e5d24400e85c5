"""The controller driving robots it does not integrate: a double integrator written here.

    python examples/controller_double_integrator.py

swarmnav's Controller takes the robots' measured positions and velocities and returns each
robot's command (an acceleration); what moves the robots is up to you. Here, the simplest robot
model there is: semi-implicit Euler with a speed limit, no contact handling at all; the
controller's safety layer keeps the robots apart.
"""

import numpy as np

import swarmnav

scenario, _ = swarmnav.load_scenario("deviation-2groups")
state, _ = swarmnav.initial_state(scenario)  # the robots where the scenario places them
controller = swarmnav.Controller.from_scenario(scenario)

pos, vel = state.positions, state.velocities
group, radius = state.group, state.radius
dt, top_speed = scenario.simulation.dt, scenario.simulation.max_speed

closest = np.inf
for step in range(1, scenario.simulation.max_steps + 1):
    u = controller.commands(pos, vel, group, radius)  # eq. 4 for the robots as measured
    want = vel + u * dt  # my robots: v += u dt, capped, then q += v dt
    speed = np.linalg.norm(want, axis=1, keepdims=True)
    want = np.where(speed > top_speed, want * top_speed / np.maximum(speed, 1e-12), want)
    # The safety layer: the velocities nearest to those that keep every pair apart.
    vel, _, _ = controller.safe_velocities(pos, vel, group, radius, want, dt, max_speed=top_speed)
    pos = pos + vel * dt
    controller.advance(dt)  # the groups' ellipses move on (eqs. 5-7)
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(pos)) * 1e9
    closest = min(closest, gaps.min())
    if step % 100 == 0 and controller.in_goal(pos, group).all():
        break
print(f"all {len(pos)} robots in their goal regions after {step} steps")
print(f"closest two robots came: {closest:.3f} m apart (touching at {2 * radius.max():.1f} m)")
