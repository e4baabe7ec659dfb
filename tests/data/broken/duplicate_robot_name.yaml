# Mistake: two robots share a name.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
  - name: R1  # <-- mistake
    model: single_integrator
    pose: [1.0, 0.0]
tasks:
  - name: centroid
    kind: mean
    target: [0.5, 0.5]
    level: 1
simulation:
  duration: 5.0
