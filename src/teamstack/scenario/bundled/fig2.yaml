# Fig. 2 of the paper: the problem of Fig. 1 (one robot, TBG reaching in 2 s,
# obstacle avoidance above it) with SMOOTH task transitions: the obstacle task
# is inserted and removed through intermediate desired values, so the
# commanded velocity has no jump. Runs as in the figure: the selected
# transition duration (the base run), without the obstacle task, and two
# other durations.
#
# The paper's caption says the selected trajectory avoids the obstacle. The
# bundled runs therefore use the `early` policy (docs/design.md, "When tasks
# switch"): the obstacle task is a unilateral constraint ė_o >= -α e_o that
# switches on, and ramps in, while the robot is still outside the safety
# distance. The base run (0.2 s) and `short` (0.05 s) stay outside it; the
# 0.5-s ramp of `long` is too slow to finish before it and goes 1.7 cm in.
# The paper's own policy (on only once the robot is inside d_s) goes in
# during every ramp: the variants `paper`, `paper_short` and `paper_long`.
#
# Coordinates are CHOSEN (the paper publishes none), not published.
name: fig2
description: >
  Fig. 2: the Fig. 1 problem with smooth transitions (early trigger: the
  selected run avoids the obstacle); runs without the obstacle task, with
  three transition durations, and with the paper's switching policy.
geometry_note: chosen, not published
robots:
  - {name: R1, model: single_integrator, pose: [0.0, 0.0]}
obstacles:
  - {name: O1, position: [0.55, 0.08], safety_distance: 0.15}
tasks:
  - name: avoid
    kind: obstacle
    between: centres   # the paper's safety distances are centre to centre
    obstacle: O1
    robots: R1
    level: 1
    # approach no faster than 3.5 e_o per second; on while e_o < 0.6 - 0.15 m
    # and the reaching task would approach faster
    gain: {type: constant, alpha: 3.5}
    trigger: {policy: early, activation_distance: 0.6}
    transition: {shape: cosine, duration: 0.2}
  - name: reach
    kind: goal
    robots: R1
    target: [1.0, 0.2]
    level: 2
    gain: {type: tbg, t0: 0.0, tf: 2.0, alpha0: 0.0, delta: 0.01}
simulation:
  duration: 2.5
  dt: 0.001
  control_period: 0.001
  integrator: rk4
variants:
  - name: without_obstacle
    description: no obstacle-avoidance task (the initial trajectory)
    remove_tasks: [avoid]
  - name: short
    description: transitions of 0.05 s
    tasks: {avoid: {transition: {duration: 0.05}}}
  - name: long
    description: transitions of 0.5 s (the ramp ends inside the safety distance)
    tasks: {avoid: {transition: {duration: 0.5}}}
  - name: paper
    description: the paper's switching policy (on inside d_s), transitions of 0.2 s
    tasks: {avoid: {trigger: {policy: paper, activation_distance: null}, gain: {alpha: 10.0}}}
  - name: paper_short
    description: the paper's switching policy, transitions of 0.05 s
    tasks: {avoid: {trigger: {policy: paper, activation_distance: null}, gain: {alpha: 10.0},
                    transition: {duration: 0.05}}}
  - name: paper_long
    description: the paper's switching policy, transitions of 0.5 s
    tasks: {avoid: {trigger: {policy: paper, activation_distance: null}, gain: {alpha: 10.0},
                    transition: {duration: 0.5}}}
