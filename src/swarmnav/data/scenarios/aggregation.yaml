name: aggregation
description: >
  Paper Fig. 4. Forty robots spread by a normal distribution are gathered by the potential
  field of their group's ellipse, whose shape and orientation are then transformed into several
  elliptical formations in turn (each held for a few seconds).
world: {xmin: -7, xmax: 7, ymin: -7, ymax: 7}
groups:
  - name: swarm
    robots:
      count: 40
      radius: 0.2
      distribution: {kind: normal, std: [1.6, 1.6]}
    ellipse: [0, 0, 0, 5.5, 5.5]
    waypoints:
      - [0, 0, 0, 2.3, 2.3]
      - [0, 0, 0, 3.6, 1.45]
      - [0, 0, 0.785398, 3.6, 1.45]
      - [0, 0, 1.570796, 3.6, 1.45]
      - [0, 0, 1.570796, 5.2, 1.0]
    controller: {hold: 4.0, max_shape_rate: 0.4, max_angular_speed: 0.25}
simulation: {dt: 0.02, max_steps: 15000, record_stride: 25, seed: 1}
completion: {kind: settled, cohesion: 0.95, speed: 0.05}
