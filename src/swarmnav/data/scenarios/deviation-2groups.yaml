name: deviation-2groups
description: >
  Paper Figs. 6 and 7. Forty-eight robots in two groups of 24 start 16 m apart and move in
  opposite directions, head on, each group to where the other started. Coordinated: the groups
  deviate around each other (eqs. 5-7); uncoordinated: only the robots' local repulsion.
world: {xmin: -12, xmax: 12, ymin: -7, ymax: 7}
method: coordinated
groups:
  - name: east-bound
    robots:
      count: 24
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [-8, 0, 0, 2.0, 2.0]
    target: [8, 0, 0, 2.0, 2.0]
  - name: west-bound
    robots:
      count: 24
      radius: 0.2
      distribution: {kind: normal, std: [1.0, 1.0]}
    ellipse: [8, 0, 0, 2.0, 2.0]
    target: [-8, 0, 0, 2.0, 2.0]
simulation: {dt: 0.02, max_steps: 15000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
