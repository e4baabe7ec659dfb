# A small variant scenario (Fig. 2 in miniature; geometry chosen for the
# tests, not published): one robot reaches a target in 4 s (TBG gain) past
# an obstacle just off its straight path; obstacle avoidance above the goal,
# switched on by a trigger. The variants remove the avoidance task and change
# its transition duration.
name: variants_small
description: One robot, a TBG goal and a triggered obstacle task; four runs.
robots:
  - name: R1
    model: single_integrator
    pose: [0.0, 0.0]
obstacles:
  - name: O1
    position: [1.0, 0.08]
    safety_distance: 0.25
tasks:
  - name: avoid
    kind: obstacle
    obstacle: O1
    robots: R1
    level: 1
    gain: {type: constant, alpha: 5.0}
    trigger: {policy: early, activation_distance: 0.5}
    transition: {shape: cosine, duration: 0.2}
  - name: reach
    kind: goal
    robots: R1
    target: [2.0, 0.0]
    level: 2
    gain: {type: tbg, t0: 0.0, tf: 4.0, delta: 0.01}
simulation:
  duration: 5.0
  dt: 0.005
  control_period: 0.01
variants:
  - name: no_avoid
    description: without the obstacle task
    remove_tasks: [avoid]
  - name: fast
    description: transition in 0.05 s
    tasks:
      avoid:
        transition: {duration: 0.05}
  - name: slow
    description: transition in 0.5 s
    tasks:
      avoid: {transition: {duration: 0.5}}
