# Mistake: 'ring' over R1 and R2 expands to ring_R1 and ring_R2, and another
# task is already called ring_R1.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: ring_R1
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 2
  - name: ring  # <-- mistake
    kind: circle
    robots: [R1, R2]
    center: [0.0, 0.0]
    radius: 1.0
    level: 1
simulation:
  duration: 5.0
