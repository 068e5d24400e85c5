name: epuck-aggregation
description: >
  Paper Fig. 10 (real robots, aggregation). Eight e-pucks spread over the arena gather
  inside their group's ellipse, which then changes shape and turns. Differential drives,
  with noise.
# The paper's scenarios scaled to e-puck size: lengths by 0.175 (the e-puck's radius over 0.2 m),
# times kept, so speeds and accelerations scale by 0.175, gamma (1 / wall thickness^2) by
# 1 / 0.175^2, k1 (k1 sqrt(gamma) is an acceleration) by 0.175^2, k_rep (k_rep / gap^3 is an
# acceleration) by 0.175^4. The ellipse holds eight robots.
# k3 (eq. 7: an acceleration per metre of overlap) is kept.
# Noise: 5 % on each wheel speed (stepper slip), 1 mm and 0.01 rad of localisation error (an
# overhead camera), neighbours sensed within 12 cm centre to centre (the e-puck's IR proximity
# sensors reach about 6 cm from its rim, 13 cm centre to centre), one detection in twenty dropped.
# delta 0.12 (not 0.105 scaled): eq. 4 steers the point ahead of the axle, and a robot turning
# round swings its centre up to two offsets (2 cm) from it, so bodies touched while the points
# were still 2 cm apart (epuck-2groups, seed 1, as the groups spread out); the longer range
# pushes the points apart sooner. Sensing reaches 12 cm so the whole range is felt.
# Offset 1 cm: at 2 cm the centre lags enough for bodies to touch when the groups cross.
world: {xmin: -0.8, xmax: 0.8, ymin: -0.8, ymax: 0.8}
groups:
  - name: swarm
    robots:
      count: 8
      radius: 0.035
      distribution: {inside_ellipse: true, kind: normal, std: [0.25, 0.25], clearance: 0.015}
      model: differential_drive
      wheel_distance: 0.053
      max_wheel_speed: 0.13
      max_wheel_accel: 1.0
      offset: 0.01
    gains: {k1: 0.092, k2: 1.0, gamma: 130.0, delta: 0.12, k_rep: 9.4e-6}
    controller: {max_speed: 0.0525, max_accel: 0.0875, max_group_accel: 0.175, position_tol: 0.0175, shape_tol: 0.00875, hold: 4.0, max_shape_rate: 0.07, max_angular_speed: 0.25}
    ellipse: [0, 0, 0, 0.7, 0.7]
    waypoints:
      - [0, 0, 0, 0.25, 0.25]
      - [0, 0, 0, 0.36, 0.17]
      - [0, 0, 0.785398, 0.36, 0.17]
      - [0, 0, 1.570796, 0.36, 0.17]
noise: {wheel_speed: 0.05, position: 0.001, heading: 0.01}
sensing: {range: 0.12, dropout: 0.05}
simulation: {dt: 0.02, max_steps: 15000, record_stride: 25, seed: 1, max_speed: 0.175, max_accel: 1.75}
completion: {kind: settled, cohesion: 0.95, speed: 0.01}
