# Mistake: yield_to names a task that has no trigger.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - {name: O1, position: [0.5, 0.5], safety_distance: 0.2}
tasks:
  - name: avoid
    kind: obstacle
    obstacle: O1
    robots: R1
    level: 1
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 2
    yield_to: [avoid]  # <-- mistake
simulation:
  duration: 5.0
