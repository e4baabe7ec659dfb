# Mistake: the control period is shorter than the integration step.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
tasks:
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 1
simulation:
  duration: 5.0
  dt: 0.01
  control_period: 0.005  # <-- mistake
