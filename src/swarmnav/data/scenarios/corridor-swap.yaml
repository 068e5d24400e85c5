name: corridor-swap
description: >
  Two groups of 8 robots swap rooms through a corridor 3 m wide and 14 m long: only one
  ellipse wide, so eqs. 5-7 cannot make them pass each other and they meet head on (the hard
  deadlock). The deadlock is detected and the lower-priority group (the second) backs off
  into its room, clear of the other's path, waits for it to pass, then replans
  (docs/multigroup.md).
world: {xmin: 0, xmax: 34, ymin: 0, ymax: 14}
map:
  obstacles:
    - [[10, 0], [24, 0], [24, 5.5], [10, 5.5]]
    - [[10, 8.5], [24, 8.5], [24, 14], [10, 14]]
planning: {planner: prm, k: 10, resolution: 0.05, margin: 0.3}
groups:
  - name: west
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [5, 7, 0, 1.6, 0.85]
    target: [29, 7, 0, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: east
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [29, 7, 0, 1.6, 0.85]
    target: [5, 7, 0, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 30000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
