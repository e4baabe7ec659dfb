# Mistake: a task that comes back after giving way converges again within 1e-320 s,
# far less than a control tick.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: apart
    kind: pair_avoidance
    robots: [R1, R2]
    safety_distance: 0.3
    level: 1
    trigger: {policy: early}
  - name: reach
    kind: goal
    robots: R1
    target: [2.0, 0.0]
    level: 2
    yield_to: [apart]
    rejoin_time: 1.0e-320  # <-- mistake
simulation:
  duration: 1.0
