# Mistake: a unicycle needs a preset or an axle_length.
robots:
  - name: R1  # <-- mistake
    model: unicycle
    pose: [0.0, 0.0, 0.0]
    wheel_diameter: 0.07
tasks:
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 1.0]
    level: 1
simulation:
  duration: 5.0
