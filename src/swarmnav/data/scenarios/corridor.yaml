name: corridor
description: >
  A passage narrower than the group's initial ellipse: 16 robots in a circle 3.6 m across must
  cross a wall through a 2.4 m gap. The area must still hold the robots, so the planner (PRM in
  the 5-D space of the ellipse) makes the group stretch into a thin ellipse to pass: the reason
  to plan in five dimensions.
world: {xmin: 0, xmax: 30, ymin: 0, ymax: 16}
map:
  obstacles:
    - [[14.8, 0], [15.2, 0], [15.2, 6.8], [14.8, 6.8]]
    - [[14.8, 9.2], [15.2, 9.2], [15.2, 16], [14.8, 16]]
planning: {planner: prm, k: 10, resolution: 0.05}
groups:
  - name: swarm
    robots:
      count: 16
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [4, 8, 0, 1.8, 1.8]
    target: [26, 8, 0, 1.8, 1.8]
    plan: true
    gains: {gamma: 9.0}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 20000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
