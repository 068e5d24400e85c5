name: circle-6groups
description: >
  Beyond the paper: six groups of 10 robots on a circle of radius 9 m swap places with
  the group opposite, all meeting in the middle at once.
world: {xmin: -13, xmax: 13, ymin: -13, ymax: 13}
method: coordinated
groups:
  - name: g0
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [9.0, 0.0, 0, 1.5, 1.5]
    target: [-9.0, 0.0, 0, 1.5, 1.5]
  - name: g1
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [4.5, 7.7942, 0, 1.5, 1.5]
    target: [-4.5, -7.7942, 0, 1.5, 1.5]
  - name: g2
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [-4.5, 7.7942, 0, 1.5, 1.5]
    target: [4.5, -7.7942, 0, 1.5, 1.5]
  - name: g3
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [-9.0, 0.0, 0, 1.5, 1.5]
    target: [9.0, 0.0, 0, 1.5, 1.5]
  - name: g4
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [-4.5, -7.7942, 0, 1.5, 1.5]
    target: [4.5, 7.7942, 0, 1.5, 1.5]
  - name: g5
    robots:
      count: 10
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [4.5, -7.7942, 0, 1.5, 1.5]
    target: [-4.5, 7.7942, 0, 1.5, 1.5]
simulation: {dt: 0.02, max_steps: 20000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
