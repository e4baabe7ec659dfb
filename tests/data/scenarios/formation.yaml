# Six single integrators reach a hexagon of radius 0.5 m while the centroid
# moves to a goal (the shape of the paper's Experiment 2); R4 meets a moving
# obstacle. Geometry is chosen for the test, not published.
name: formation
description: Six robots form a hexagon around a moving centroid.
robots:
  - {name: R1, model: single_integrator, pose: [-1.0, -1.0]}
  - {name: R2, model: single_integrator, pose: [-0.5, -1.2]}
  - {name: R3, model: single_integrator, pose: [0.0, -1.1]}
  - {name: R4, model: single_integrator, pose: [0.5, -1.3]}
  - {name: R5, model: single_integrator, pose: [1.0, -0.9]}
  - {name: R6, model: single_integrator, pose: [1.5, -1.0]}
obstacles:
  - name: walker
    position: [0.0, 0.0]
    safety_distance: 0.2
    waypoints: [[3.0, 0.0], [3.0, 4.0]]
    speed: 0.5
  - name: cart
    position: [2.0, 2.0]
    safety_distance: 0.3
    velocity: [-0.1, 0.0]
  - name: door
    position: [1.0, 1.0]
    safety_distance: 0.15
    waypoints: [[1.0, 2.0], [0.0, 2.0]]
    times: [4.0, 9.0]
  - name: post
    position: [1.0, 0.5]
    safety_distance: 0.2
tasks:
  - name: avoid_walker
    kind: obstacle
    obstacle: walker
    robots: R4
    level: 1
    trigger: {}
    transition: {shape: cosine, duration: 0.5}
  - name: spread
    kind: variance
    robots: all
    formation_radius: 0.5
    level: 2
    gain: {type: tbg, t0: 0, tf: 15}
  - name: ring
    kind: adjacent_distance
    formation_radius: 0.5
    level: 3
    gain: {type: tbg, t0: 0, tf: 15}
  - name: centroid
    kind: mean
    target: [0.5, 1.0]
    level: 4
    gain: {type: constant, alpha: 2.0}
  - name: sub_ring
    kind: adjacent_distance
    robots: [R1, R2, R3]
    formation_radius: 0.3
    level: 5
  - name: sub_spread
    kind: variance
    robots: [R4, R5]
    target: [0.1, 0.05]
    level: 5
  - name: explicit_ring
    kind: adjacent_distance
    robots: [R4, R5, R6]
    target: 0.27
    level: 6
simulation:
  duration: 20.0
  dt: 0.002
  control_period: 0.01
  integrator: euler
