name: epuck-2groups
description: >
  Paper Fig. 11 (real robots, two groups). Two groups of five e-pucks start 1.6 m apart and
  cross head on, each to where the other started; the congestion forces make them deviate
  around each other. Differential drives with wheel, localisation and sensing noise.
# deviation-2groups scaled to e-puck size: lengths by 0.175 (the e-puck's radius over 0.2 m),
# times kept, so speeds and accelerations scale by 0.175, gamma (1 / wall thickness^2) by
# 1 / 0.175^2, k1 (k1 sqrt(gamma) is an acceleration) by 0.175^2, k_rep (k_rep / gap^3 is an
# acceleration) by 0.175^4. Ellipses hold five robots at deviation-2groups' density.
# k3 (eq. 7: an acceleration per metre of overlap) is kept.
# Noise: 5 % on each wheel speed (stepper slip), 1 mm and 0.01 rad of localisation error (an
# overhead camera), neighbours sensed within 12 cm centre to centre (the e-puck's IR proximity
# sensors reach about 6 cm from its rim, 13 cm centre to centre), one detection in twenty dropped.
# delta 0.12 (not 0.105 scaled): eq. 4 steers the point ahead of the axle, and a robot turning
# round swings its centre up to two offsets (2 cm) from it, so bodies touched while the points
# were still 2 cm apart (epuck-2groups, seed 1, as the groups spread out); the longer range
# pushes the points apart sooner. Sensing reaches 12 cm so the whole range is felt.
# Offset 1 cm: at 2 cm the centre lags enough for bodies to touch when the groups cross.
world: {xmin: -1.0, xmax: 1.0, ymin: -0.6, ymax: 0.6}
method: coordinated
groups:
  - name: east-bound
    robots: &epuck
      count: 5
      radius: 0.035
      distribution: {kind: normal, std: [0.08, 0.08], clearance: 0.015}
      model: differential_drive
      wheel_distance: 0.053
      max_wheel_speed: 0.13
      max_wheel_accel: 1.0
      offset: 0.01
    ellipse: [-0.8, 0, 0, 0.18, 0.18]
    target: [0.8, 0, 0, 0.18, 0.18]
    gains: &gains {k1: 0.092, k2: 1.0, gamma: 130.0, delta: 0.12, k_rep: 9.4e-6}
    controller: &abstraction
      max_speed: 0.0525
      max_accel: 0.0875
      max_group_accel: 0.175
      k3: 1.0
      position_tol: 0.0175
      shape_tol: 0.00875
  - name: west-bound
    robots: *epuck
    ellipse: [0.8, 0, 0, 0.18, 0.18]
    target: [-0.8, 0, 0, 0.18, 0.18]
    gains: *gains
    controller: *abstraction
noise: {wheel_speed: 0.05, position: 0.001, heading: 0.01}
sensing: {range: 0.12, dropout: 0.05}
simulation: {dt: 0.02, max_steps: 15000, record_stride: 25, seed: 0, max_speed: 0.175, max_accel: 1.75}
completion: {kind: goal_region, congestion_speed: 0.00525}
