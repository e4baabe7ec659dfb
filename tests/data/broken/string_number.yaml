# Mistake: a quoted number is a string.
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
  duration: "10"  # <-- mistake
  dt: 0.001
