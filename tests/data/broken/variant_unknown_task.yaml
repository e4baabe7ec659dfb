# Mistake: a variant changes task 'reech' (no such task; 'reach' meant).
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - name: O1
    position: [1.0, 0.1]
    safety_distance: 0.25
tasks:
  - name: avoid
    kind: obstacle
    obstacle: O1
    robots: R1
    level: 1
    trigger: {policy: early}
    transition: {shape: cosine, duration: 0.2}
  - name: reach
    kind: goal
    robots: R1
    target: [2.0, 0.0]
    level: 2
simulation:
  duration: 3.0
  dt: 0.01
variants:
  - name: slow_goal
    tasks:
      reech: {gain: {type: constant, alpha: 0.5}}  # <-- mistake
