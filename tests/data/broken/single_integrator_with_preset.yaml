# Mistake: presets describe differential-drive robots only.
robots:
  - name: R1
    model: single_integrator
    preset: create1  # <-- mistake
    pose: [0.0, 0.0]
tasks:
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 1
simulation:
  duration: 5.0
