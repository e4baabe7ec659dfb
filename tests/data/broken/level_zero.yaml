# Mistake: levels start at 1.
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
  - name: ring
    kind: circle
    robots: R1
    center: [0.0, 0.0]
    radius: 1.0
    level: 0  # <-- mistake
simulation:
  duration: 5.0
