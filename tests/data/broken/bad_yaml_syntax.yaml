# Mistake: an unquoted colon inside a plain value.
name: bad_yaml_syntax
description: Robots: one  # <-- mistake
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
