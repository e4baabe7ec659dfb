# Mistake: a negative transition duration.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
tasks:
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 1
    active: {start: 1.0}
    transition:
      shape: cosine
      duration: -1.0  # <-- mistake
simulation:
  duration: 5.0
