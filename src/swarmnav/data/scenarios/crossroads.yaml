name: crossroads
description: >
  Four groups of 8 robots cross where two corridors 5 m wide meet: north and south swap ends of
  one corridor, east and west of the other. Each group plans its own path (PRM in the 5-D space
  of its ellipse); eqs. 5-7 deviate them from each other, kept in free space, and a group that
  stops gaining ground backs off or replans (docs/multigroup.md).
world: {xmin: 0, xmax: 30, ymin: 0, ymax: 30}
map:
  obstacles:
    - [[0, 0], [12.5, 0], [12.5, 12.5], [0, 12.5]]
    - [[17.5, 0], [30, 0], [30, 12.5], [17.5, 12.5]]
    - [[0, 17.5], [12.5, 17.5], [12.5, 30], [0, 30]]
    - [[17.5, 17.5], [30, 17.5], [30, 30], [17.5, 30]]
planning: {planner: prm, k: 10, resolution: 0.05, margin: 0.3}
groups:
  - name: north
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [15, 26, 1.5708, 1.6, 0.85]
    target: [15, 4, 1.5708, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: south
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [15, 4, 1.5708, 1.6, 0.85]
    target: [15, 26, 1.5708, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: east
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [26, 15, 0, 1.6, 0.85]
    target: [4, 15, 0, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
  - name: west
    robots:
      count: 8
      radius: 0.2
      distribution: {kind: normal, std: [0.5, 0.5]}
    ellipse: [4, 15, 0, 1.6, 0.85]
    target: [26, 15, 0, 1.6, 0.85]
    plan: true
    gains: {gamma: 9.0, k_rep: 0.02}
    controller: {position_tol: 0.1, pass_factor: 3.0}
simulation: {dt: 0.02, max_steps: 30000, record_stride: 25, seed: 0}
completion: {kind: goal_region}
