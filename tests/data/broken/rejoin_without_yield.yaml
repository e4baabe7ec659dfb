# Mistake: rejoin_time without yield_to.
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
    rejoin_time: 2.0  # <-- mistake
simulation:
  duration: 5.0
