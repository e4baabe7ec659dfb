# Mistake: the control period is not a whole number of integration steps.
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
  dt: 0.001
  control_period: 0.0335  # <-- mistake
