# Mistake: the task names a robot that does not exist.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: centroid
    kind: mean
    robots:
      - R1
      - R4  # <-- mistake
    target: [0.5, 0.5]
    level: 1
simulation:
  duration: 5.0
