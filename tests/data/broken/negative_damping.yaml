# Mistake: damping must be >= 0.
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
    damping: -0.01  # <-- mistake
simulation:
  duration: 5.0
