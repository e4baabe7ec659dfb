# Mistake: the obstacle task names an undefined obstacle.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - name: O1
    position: [0.5, 0.5]
    safety_distance: 0.2
tasks:
  - name: avoid
    kind: obstacle
    robots: R1
    obstacle: O2  # <-- mistake
    level: 1
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 2
simulation:
  duration: 5.0
