# Three robots, hierarchy obstacle < circle < goal (the shape of the paper's
# Experiment 1). Geometry is chosen for the test, not published.
name: circle_phases
description: >
  Three robots reach a circle within 20 s, avoiding a static obstacle and
  each other, then go to targets on the circle.
notes: |
  Exercises circle, obstacle, pair_avoidance and goal (targets) tasks,
  time windows, triggers, transitions and level damping.
geometry_note: chosen, not published
robots:
  - name: R1
    model: unicycle
    preset: create1
    pose: [-1.2, -0.6, 0.5]
    max_wheel_speed: 0.4          # overrides the preset's 0.5
  - name: R2
    model: unicycle
    preset: create1
    pose: [1.2, -0.5]
    lookahead: 0.08
    wheel_time_constant: 0.05
  - name: R3
    model: unicycle
    axle_length: 0.3
    pose: [0.0, 1.3, -1.5708]
obstacles:
  - name: O1
    position: [-0.7, -0.2]
    safety_distance: 0.25
tasks:
  - name: avoid
    kind: obstacle
    obstacle: O1
    robots: R1
    level: 1
    trigger: {policy: early, activation_distance: 0.5}
    transition: {shape: cosine, duration: 1.0}
  - name: apart
    kind: pair_avoidance
    robots: [R1, R2]
    safety_distance: 0.35
    level: 1
    trigger: {policy: paper}
    transition: {shape: quintic, duration: 0.8}
  - name: ring
    kind: circle
    robots: [R1, R2, R3]
    center: [0.0, 0.0]
    radius: 0.8
    level: 2
    damping: 0.02
    gain: {type: tbg, t0: 0, tf: 20}
  - name: final
    kind: goal
    targets:
      R1: [0.8, 0.0]
      R2: [-0.8, 0.0]
    level: 3
    active: {start: 20}
    gain: {type: tbg, t0: 20, tf: 46}
    transition: {duration: 1.0}
  - name: final_R3
    kind: goal
    robots: R3
    target: [0.0, 0.8]
    level: 3
    active: {start: 20, end: 50}
    gain: {type: tbg, t0: 20, tf: 40, delta: 0.02}
levels:
  1: {damping: 0.001}
simulation:
  duration: 50.0
  dt: 0.001
  control_period: 0.033
  integrator: rk4
  seed: 3
