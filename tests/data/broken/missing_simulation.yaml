# Mistake: the required 'simulation' section is missing.
name: missing_simulation  # <-- mistake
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
