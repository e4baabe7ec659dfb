# Mistake: a per-robot target for a robot that does not exist.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: reach
    kind: goal
    targets:
      R1: [1.0, 1.0]
      R5: [2.0, 1.0]  # <-- mistake
    level: 1
simulation:
  duration: 5.0
