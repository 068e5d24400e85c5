name: obstacles
description: >
  Paper Fig. 9. One group of 16 robots navigates among polygonal obstacles: a Probabilistic
  Roadmap with A* plans the path of its ellipse in R^4 x S^1, whatever the number of robots, and
  the robots follow the ellipse along it.
world: {xmin: 0, xmax: 24, ymin: 0, ymax: 16}
map:
  obstacles:
    - [[5, 0], [7, 0], [7, 9.5], [5, 9.5]]
    - [[12, 5.5], [14, 5.5], [14, 16], [12, 16]]
    - [[17, 1.5], [20, 2.5], [19.5, 5.5], [16.5, 5]]
    - [[16.5, 10.5], [19.5, 10], [21, 13], [18, 14]]
planning: {planner: prm, k: 10, resolution: 0.05}
groups:
  - name: swarm
    robots:
      count: 16
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [2.5, 12.5, 0, 1.6, 1.6]
    target: [21.5, 8, 0, 1.6, 1.6]
    plan: true
    gains: {gamma: 9.0}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 25000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
