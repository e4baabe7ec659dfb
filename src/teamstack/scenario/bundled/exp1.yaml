# Experiment 1 of the paper (Figs. 3-4): three iRobot Create robots, hierarchy
# e_o < e_c < e_g (obstacle avoidance above the formation circle above the goals).
#
# The paper gives timings and the hierarchy but no coordinates: every position
# below is CHOSEN to tell the figure's story, not published. As in the paper
# there is ONE formation circle (radius 0.9 m, the same for every robot) and the
# Phase-2 targets lie on it; R1 and R2 travel along it in opposite directions.
#
# The pass of R1 and R2. With the circle tasks strictly above the goals, two
# robots moving in opposite directions on one circle stop face to face at the
# pair-avoidance distance (variant `no_giving_way` below; docs/design.md,
# "When tasks switch"). R2 gives way to R1:
#  - circle_R2 yields to the pair-avoidance trigger (`yield_to`): while R1 and
#    R2 avoid each other R2 may leave the circle (H3 in Fig. 3), and it rejoins
#    it with a fresh 6-s TBG window once the way is clear (H4);
#  - goal_R2 is one level below goal_R1 (the paper's e_g split by right of
#    way): in the pass, the conflict of the two goals along the line between
#    the robots is settled in R1's favour instead of stalling both.
# Avoidance is measured body to body (`between: bodies`): the footprint of a
# Create is its 0.17 m body plus the 0.1 m look-ahead, so R1 and R2 keep their
# footprints 0.02 m apart and their bodies never touch; R1 and R2 keep their
# footprints 0.05 m away from the obstacle O1. Every robot whose path can
# reach O1 (R1 in Phase 1, R2 near its target) has its own avoidance task.
name: exp1
description: >
  Experiment 1: three robots reach one formation circle in 20 s (R1 avoids an
  obstacle), then targets on it in 26 s (R1, R2, opposite directions; R2 gives
  way to R1) and 20 s (R3), at camera rate (30 Hz).
geometry_note: chosen, not published
robots:
  - {name: R1, model: unicycle, preset: create1, lookahead: 0.1, pose: [-1.40, -1.05, 0.3]}
  - {name: R2, model: unicycle, preset: create1, lookahead: 0.1, pose: [1.35, -1.05, 2.6]}
  - {name: R3, model: unicycle, preset: create1, lookahead: 0.1, pose: [0.35, 1.25, -2.0]}
obstacles:
  - {name: O1, position: [-1.02, -0.70], safety_distance: 0.05}
tasks:
  # level 1: obstacle avoidance (R1 and R2 vs O1, R1 vs R2), state-triggered
  - name: avoid_O1
    kind: obstacle
    between: bodies
    obstacle: O1
    robots: [R1, R2]
    level: 1
    gain: {type: constant, alpha: 1.0}
    trigger: {policy: early, activation_distance: 0.6}
    transition: {shape: cosine, duration: 1.0}
  - name: avoid_R1_R2
    kind: pair_avoidance
    between: bodies
    robots: [R1, R2]
    safety_distance: 0.02
    level: 1
    # a low rate bound (approach at most 0.6 e per second) switches the
    # avoidance on while the footprints are still ~0.24 m apart (30.2 s), so
    # R2 leaves the circle early and the pass is short
    gain: {type: constant, alpha: 0.6}
    trigger: {policy: early, activation_distance: 0.5}
    transition: {shape: cosine, duration: 1.0}
  # level 2: the formation circle, reached in 20 s (Phase 1) and kept; circle_R2
  # gives way to the pair avoidance and comes back with a fresh TBG window.
  - {name: circle_R1, kind: circle, robots: R1, center: [0, 0], radius: 0.9, level: 2,
     gain: {type: tbg, t0: 0, tf: 20, alpha0: 0.01, delta: 0.01}}
  - {name: circle_R2, kind: circle, robots: R2, center: [0, 0], radius: 0.9, level: 2,
     gain: {type: tbg, t0: 0, tf: 20, alpha0: 0.01, delta: 0.01},
     yield_to: [avoid_R1_R2], rejoin_time: 6.0, transition: {shape: cosine, duration: 1.0}}
  - {name: circle_R3, kind: circle, robots: R3, center: [0, 0], radius: 0.9, level: 2,
     gain: {type: tbg, t0: 0, tf: 20, alpha0: 0.01, delta: 0.01}}
  # levels 3-4: Phase 2 targets on the circle, from 20 s: 26 s for R1 and R2,
  # 20 s for R3; R2's goal below R1's (R1 has the right of way)
  - {name: goal_R1, kind: goal, robots: R1, target: [0.7461, -0.5033], level: 3,
     active: {start: 20}, transition: {shape: cosine, duration: 1.0},
     gain: {type: tbg, t0: 20, tf: 46, alpha0: 0.0, delta: 0.01}}
  - {name: goal_R3, kind: goal, robots: R3, target: [0.6364, 0.6364], level: 3,
     active: {start: 20}, transition: {shape: cosine, duration: 1.0},
     gain: {type: tbg, t0: 20, tf: 40, alpha0: 0.0, delta: 0.01}}
  - {name: goal_R2, kind: goal, robots: R2, target: [-0.6688, -0.6022], level: 4,
     active: {start: 20}, transition: {shape: cosine, duration: 1.0},
     gain: {type: tbg, t0: 20, tf: 46, alpha0: 0.0, delta: 0.01}}
levels:
  1: {damping: 0.0}
  2: {damping: 0.001}
  3: {damping: 0.001}
  4: {damping: 0.001}
simulation:
  duration: 50.0
  dt: 0.001
  control_period: 0.033      # camera rate, ~30 Hz, zero-order hold on the wheel speeds
  integrator: rk4
variants:
  - name: no_giving_way
    description: >
      no giving way (circle_R2 without yield_to, the goals on one level): R1
      and R2 stop face to face on the circle and miss their targets
    tasks:
      circle_R2: {yield_to: null, rejoin_time: null, transition: null}
      goal_R2: {level: 3}
