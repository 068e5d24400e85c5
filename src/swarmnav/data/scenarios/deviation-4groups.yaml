name: deviation-4groups
description: >
  Paper Fig. 12 (real robots, four groups). Four groups of 12 robots start on the four
  sides of a square, 16 m across, and cross to the opposite side at the same time; the
  congestion forces make them turn the same way round and pass each other.
world: {xmin: -12, xmax: 12, ymin: -12, ymax: 12}
method: coordinated
groups:
  - name: g0
    robots:
      count: 12
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [8.0, 0.0, 0, 1.6, 1.6]
    target: [-8.0, 0.0, 0, 1.6, 1.6]
  - name: g1
    robots:
      count: 12
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [0.0, 8.0, 0, 1.6, 1.6]
    target: [0.0, -8.0, 0, 1.6, 1.6]
  - name: g2
    robots:
      count: 12
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [-8.0, 0.0, 0, 1.6, 1.6]
    target: [8.0, 0.0, 0, 1.6, 1.6]
  - name: g3
    robots:
      count: 12
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [0.0, -8.0, 0, 1.6, 1.6]
    target: [0.0, 8.0, 0, 1.6, 1.6]
simulation: {dt: 0.02, max_steps: 20000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
