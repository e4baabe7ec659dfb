# Mistake: task kind 'circel' instead of 'circle'.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
tasks:
  - name: ring
    kind: circel  # <-- mistake
    robots: R1
    center: [0.0, 0.0]
    radius: 1.0
    level: 1
simulation:
  duration: 5.0
