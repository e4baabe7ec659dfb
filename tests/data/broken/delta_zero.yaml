# Mistake: TBG delta must be > 0.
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
      type: tbg
      t0: 0.0
      tf: 3.0
      delta: 0.0  # <-- mistake
simulation:
  duration: 10.0
