# Mistake: pair avoidance between one robot.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: apart
    kind: pair_avoidance
    robots: [R1]  # <-- mistake
    safety_distance: 0.3
    level: 1
  - name: centroid
    kind: mean
    target: [0.5, 0.5]
    level: 2
simulation:
  duration: 5.0
