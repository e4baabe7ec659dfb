# Mistake: with this speed the last waypoint (one ulp from the previous one) is reached
# at a time that rounds to the previous waypoint's time.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - name: O1
    position: [0.0, 0.5]
    safety_distance: 0.2
    waypoints:
      - [1.0, 0.5]
      - [1.0, 0.5000000000000001]
    speed: 1.0  # <-- mistake
tasks:
  - name: avoid
    kind: obstacle
    robots: R1
    obstacle: O1
    level: 1
simulation:
  duration: 1.0
