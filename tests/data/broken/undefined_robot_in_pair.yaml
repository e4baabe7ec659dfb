# Mistake: a misspelt robot name in a pair_avoidance task.
robots:
  - name: alpha
    model: single_integrator
    pose: [0.0, 0.0]
  - name: bravo
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: apart
    kind: pair_avoidance
    robots: [alpha, bravoo]  # <-- mistake
    safety_distance: 0.3
    level: 1
simulation:
  duration: 5.0
