# Mistake: waypoint times that go back in time.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - name: O1
    position: [0.5, 0.5]
    safety_distance: 0.2
    waypoints:
      - [1.0, 0.5]
      - [1.0, 1.0]
      - [0.5, 1.0]
    times:
      - 1.0
      - 3.0
      - 2.0  # <-- mistake
tasks:
  - name: avoid
    kind: obstacle
    robots: R1
    obstacle: O1
    level: 1
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 2
simulation:
  duration: 5.0
