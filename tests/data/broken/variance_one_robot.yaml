# Mistake: a variance task over a single robot.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R2
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: spread
    kind: variance
    robots: R1  # <-- mistake
    formation_radius: 0.5
    level: 1
simulation:
  duration: 5.0
