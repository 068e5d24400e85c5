name: warehouse
description: >
  Eight groups of 8 robots among the rack rows of a warehouse (the bundled occupancy grid
  `warehouse`, made by `swarmnav make-map warehouse --seed 0 --resolution 0.1`: 41 x 29 m at
  0.1 m per cell, ROS map_server format). Four pairs swap places between the far ends of the
  aisles and the loading area, so pairs meet head on in aisles one ellipse wide; the groups
  from the loading area come last and so give way (docs/multigroup.md).
world: {xmin: -2.9, xmax: 38.2, ymin: -3.1, ymax: 25.7}
map: {grid: warehouse}
planning: {planner: prm, k: 10, resolution: 0.05, margin: 0.3}
groups:
  - name: aisle-1
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [4.5, 1.35, 0, 1.6, 0.85]
    target: [35.5, 3.0, 1.5708, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: aisle-2
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [4.5, 8.8, 0, 1.6, 0.85]
    target: [35.5, 7.0, 1.5708, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: aisle-3
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [4.5, 12.5, 0, 1.6, 0.85]
    target: [35.5, 14.0, 1.5708, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: aisle-4
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [4.5, 21.85, 0, 1.6, 0.85]
    target: [35.5, 19.5, 1.5708, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: dock-1
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [35.5, 3.0, 1.5708, 1.6, 0.85]
    target: [4.5, 1.35, 0, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: dock-2
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [35.5, 7.0, 1.5708, 1.6, 0.85]
    target: [4.5, 8.8, 0, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: dock-3
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [35.5, 14.0, 1.5708, 1.6, 0.85]
    target: [4.5, 12.5, 0, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: dock-4
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [35.5, 19.5, 1.5708, 1.6, 0.85]
    target: [4.5, 21.85, 0, 1.6, 0.85]
    plan: true
    gains: {k1: 5.0, gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 100000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
