# Mistake: the top-level key 'simulation' is misspelt.
name: unknown_top_level_key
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
simulaton:  # <-- mistake
  duration: 5.0
