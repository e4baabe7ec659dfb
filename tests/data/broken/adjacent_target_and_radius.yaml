# Mistake: both an explicit target and a formation radius.
robots:
  - {name: R1, model: single_integrator, pose: [0.0, 0.0]}
  - {name: R2, model: single_integrator, pose: [1.0, 0.0]}
  - {name: R3, model: single_integrator, pose: [0.0, 1.0]}
tasks:
  - name: ring
    kind: adjacent_distance
    target: 0.75
    formation_radius: 0.5  # <-- mistake
    level: 1
simulation:
  duration: 5.0
