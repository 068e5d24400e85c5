name: rooms
description: >
  One group of 8 robots crosses a building (the bundled occupancy grid `rooms`, ROS map_server
  format, 20 x 12 m at 0.1 m per cell) from one room to another through its doorways.
world: {xmin: 0, xmax: 20, ymin: 0, ymax: 12}
map: {grid: rooms}
planning: {planner: prm, k: 10, resolution: 0.05, margin: 0.3}
groups:
  - name: swarm
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.6, 0.6]}
    ellipse: [3, 3, 0, 1.15, 1.15]
    target: [16, 9, 0, 1.15, 1.15]
    plan: true
    gains: {gamma: 9.0}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 25000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
