# Mistake: gain type 'tgb' instead of 'tbg'.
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
    gain:
      type: tgb  # <-- mistake
      t0: 0.0
      tf: 3.0
simulation:
  duration: 5.0
