name: arc
description: >
  Paper Fig. 5. Forty robots start in a predefined area and follow a path given by hand as a
  sequence of configurations along an arc of a circle (radius 8 m): the ellipse translates,
  rotates to stay tangent to the arc and stretches in the middle of it.
world: {xmin: -13, xmax: 13, ymin: -5, ymax: 12}
groups:
  - name: swarm
    robots:
      count: 40
      radius: 0.2
      distribution: {kind: uniform, region: [-10.4, -4.0, -5.6, 4.0], clearance: 0.1}
    ellipse: [-8, 0, 1.570796, 4.0, 2.4]
    waypoints:
      - [-8.0, 0.0, 1.5708, 3.2, 1.75]
      - [-7.391, 3.0615, 1.1781, 3.2, 1.75]
      - [-5.6569, 5.6569, 0.7854, 3.2, 1.75]
      - [-3.0615, 7.391, 0.3927, 3.2, 1.75]
      - [0.0, 8.0, 0.0, 4.0, 1.4]
      - [3.0615, 7.391, -0.3927, 4.0, 1.4]
      - [5.6569, 5.6569, -0.7854, 3.2, 1.75]
      - [7.391, 3.0615, -1.1781, 3.2, 1.75]
      - [8.0, 0.0, -1.5708, 3.2, 1.75]
    controller: {max_speed: 0.3, max_angular_speed: 0.1, pass_factor: 8.0}
simulation: {dt: 0.02, max_steps: 15000, record_stride: 25, seed: 2}
completion: {kind: settled, cohesion: 0.95, speed: 0.05}
