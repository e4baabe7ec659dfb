# Mistake: a pose with four numbers.
robots:
  - name: R1
    model: unicycle
    preset: create2
    pose: [0.0, 0.0, 0.0, 1.0]  # <-- mistake
tasks:
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 1
simulation:
  duration: 5.0
