# Mistake: there is no 'create3' preset.
robots:
  - name: R1
    model: unicycle
    preset: create2
    pose: [0.0, 0.0, 0.0]
  - name: R2
    model: unicycle
    preset: create3  # <-- mistake
    pose: [1.0, 0.0, 0.0]
tasks:
  - name: reach
    kind: goal
    targets: {R1: [1.0, 1.0], R2: [2.0, 1.0]}
    level: 1
simulation:
  duration: 5.0
