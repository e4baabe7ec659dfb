# Exponential versus TBG gain: the paper's motivation for the terminal attractor
# (Section III). The same reaching task, ė* = −α e, from four initial errors
# (0.25, 0.5, 1 and 2 m; one robot each, independent of the others), switched
# on at 1 s:
#  - base run: TBG gain, t0 = 1 s, tf = 6 s, δ = 0.01 (eq. 19). Whatever e(t0),
#    e(t) = e(t0)·(1 − ζ(t) + δ)/(1 + δ): every robot starts from zero velocity
#    and is within the δ-residual e(t0)·δ/(1 + δ) at t_f;
#  - exponential: constant gain with the TBG's peak speed, α = ζ̇_max/(1 + δ)
#    = 1.875/(5·1.01) = 0.3713 1/s; e(t) = e(t0)·exp(−α (t − t0)): the speed
#    jumps from 0 to α e(t0) at the switch-on and at t_f the error is still
#    exp(−5α) = 15.6 % of e(t0);
#  - exponential_fast: the constant gain that is at the δ-residual at t_f,
#    α = ln((1 + δ)/δ)/5 = 0.9230 1/s: its speed jumps to 2.49 times the TBG's
#    peak speed. A smaller residual needs a larger α (and jump) without bound;
#    the TBG's peak speed does not depend on δ.
# `teamstack run tbg_vs_exponential` draws compare_convergence.png: normalised
# errors ‖e(t)‖/‖e(t0)‖, the errors and the speeds of every run, t_f marked.
name: tbg_vs_exponential
description: >
  Exponential versus TBG gain: one reaching task from four initial errors
  (0.25-2 m), TBG with tf = 5 s after the switch-on against two constant gains.
robots:
  - {name: R1, model: single_integrator, pose: [0.0, 0.0]}
  - {name: R2, model: single_integrator, pose: [0.0, 0.4]}
  - {name: R3, model: single_integrator, pose: [0.0, 0.8]}
  - {name: R4, model: single_integrator, pose: [0.0, 1.2]}
tasks:
  - {name: reach_R1, kind: goal, robots: R1, target: [0.25, 0.0], level: 1, active: {start: 1.0},
     gain: {type: tbg, t0: 1.0, tf: 6.0, alpha0: 0.0, delta: 0.01}}
  - {name: reach_R2, kind: goal, robots: R2, target: [0.5, 0.4], level: 1, active: {start: 1.0},
     gain: {type: tbg, t0: 1.0, tf: 6.0, alpha0: 0.0, delta: 0.01}}
  - {name: reach_R3, kind: goal, robots: R3, target: [1.0, 0.8], level: 1, active: {start: 1.0},
     gain: {type: tbg, t0: 1.0, tf: 6.0, alpha0: 0.0, delta: 0.01}}
  - {name: reach_R4, kind: goal, robots: R4, target: [2.0, 1.2], level: 1, active: {start: 1.0},
     gain: {type: tbg, t0: 1.0, tf: 6.0, alpha0: 0.0, delta: 0.01}}
simulation:
  duration: 14.0
  dt: 0.001
  control_period: 0.005
  integrator: rk4
variants:
  - name: exponential
    description: constant gain with the TBG's peak speed (alpha = 0.3713 1/s)
    tasks:
      reach_R1: {gain: {type: constant, alpha: 0.3713, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R2: {gain: {type: constant, alpha: 0.3713, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R3: {gain: {type: constant, alpha: 0.3713, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R4: {gain: {type: constant, alpha: 0.3713, t0: null, tf: null, alpha0: null, delta: null}}
  - name: exponential_fast
    description: constant gain at the delta-residual at t_f (alpha = 0.9230 1/s)
    tasks:
      reach_R1: {gain: {type: constant, alpha: 0.9230, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R2: {gain: {type: constant, alpha: 0.9230, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R3: {gain: {type: constant, alpha: 0.9230, t0: null, tf: null, alpha0: null, delta: null}}
      reach_R4: {gain: {type: constant, alpha: 0.9230, t0: null, tf: null, alpha0: null, delta: null}}
