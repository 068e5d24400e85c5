name: aggregation
description: 'Paper Fig. 4. Forty robots spread by a normal distribution are gathered
  by the potential field of their group''s ellipse, whose shape and orientation are
  then transformed into several elliptical formations in turn (each held for a few
  seconds).

  '
world:
  xmin: -7.0
  xmax: 7.0
  ymin: -7.0
  ymax: 7.0
method: coordinated
map: null
planning:
  planner: prm
  vertices: 2000
  k: 10
  resolution: 0.05
  time_limit: 10.0
  packing_density: 0.35
  min_area: null
  shape_bounds: null
  margin: null
  waypoint_spacing: 0.25
  obstacle_delta: 0.5
  obstacle_k_rep: 0.01
groups:
- name: swarm
  robots:
    count: 40
    radius: 0.2
    distribution:
      kind: normal
      centre: null
      std:
      - 1.6
      - 1.6
      region: null
      inside_ellipse: true
      clearance: 0.1
  ellipse:
  - 0.0
  - 0.0
  - 0.0
  - 5.5
  - 5.5
  target: null
  waypoints:
  - - 0.0
    - 0.0
    - 0.0
    - 2.3
    - 2.3
  - - 0.0
    - 0.0
    - 0.0
    - 3.6
    - 1.45
  - - 0.0
    - 0.0
    - 0.785398
    - 3.6
    - 1.45
  - - 0.0
    - 0.0
    - 1.570796
    - 3.6
    - 1.45
  - - 0.0
    - 0.0
    - 1.570796
    - 5.2
    - 1.0
  plan: false
  gains:
    k1: 3.0
    k2: 1.0
    gamma: 4.0
    delta: 0.6
    k_rep: 0.01
  controller:
    kp: 1.0
    kd: 2.0
    max_speed: 0.3
    max_accel: 0.5
    max_angular_speed: 0.25
    max_shape_rate: 0.4
    position_tol: 0.1
    angle_tol: 0.05
    shape_tol: 0.05
    pass_factor: 5.0
    hold: 4.0
    k3: 1.0
    max_group_accel: 1.0
simulation:
  dt: 0.02
  max_steps: 5
  record_stride: 25
  seed: 1
  max_speed: 1.0
  max_accel: 10.0
  engine: numba
  stop_on_completion: true
completion:
  kind: settled
  cohesion: 0.95
  speed: 0.05
  goal_scale: 1.0
  congestion_speed: 0.03
