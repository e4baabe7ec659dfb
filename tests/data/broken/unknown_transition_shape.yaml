# Mistake: transition shape 'cosin'.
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
      shape: cosin  # <-- mistake
      duration: 0.5
simulation:
  duration: 5.0
