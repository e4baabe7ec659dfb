# Mistake: only obstacle and pair_avoidance tasks can be triggered.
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
    trigger: {policy: early}  # <-- mistake
simulation:
  duration: 5.0
