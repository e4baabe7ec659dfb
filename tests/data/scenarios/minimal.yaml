# The smallest useful scenario: one differential-drive robot reaches a target
# in a prescribed time (TBG gain, 5 s).
name: minimal
description: One Create 2 robot reaches a target in 5 s.
robots:
  - name: R1
    model: unicycle
    preset: create2
    pose: [0.0, 0.0, 0.0]
tasks:
  - name: reach
    kind: goal
    robots: R1
    level: 1
    target: [1.0, 0.5]
    gain: {type: tbg, t0: 0.0, tf: 5.0, alpha0: 0.0, delta: 0.01}
simulation:
  duration: 6.0
  dt: 0.001
  control_period: 0.01
