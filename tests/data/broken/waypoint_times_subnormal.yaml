# Mistake: waypoint times 1e-320 s apart for half a metre (the velocity overflows).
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
    times:
      - 1.0e-320  # <-- mistake
      - 2.0
tasks:
  - name: avoid
    kind: obstacle
    robots: R1
    obstacle: O1
    level: 1
simulation:
  duration: 1.0
