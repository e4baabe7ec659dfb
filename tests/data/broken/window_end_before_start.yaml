# Mistake: an activation window that ends before it starts.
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
    active:
      start: 3.0
      end: 2.0  # <-- mistake
simulation:
  duration: 5.0
