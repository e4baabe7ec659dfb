# Mistake: one 'target' for two robots (use 'targets' per robot).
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
    robots: [R1, R2]  # <-- mistake
    target: [1.0, 1.0]
    level: 1
simulation:
  duration: 5.0
