# Monte Carlo study of Experiment 1 (src/teamstack/scenario/bundled/exp1.yaml):
# 1,000 runs with the three initial poses and the obstacle position perturbed.
# It checks the arrival-time claim over the whole set (every TBG task's error
# at its t_f against its delta-residual e(t0)*delta/(1+delta)) and the obstacle
# clearance (the controlled points stay outside the safety distance of O1;
# the avoidance acts body to body, see min_body_clearance).
name: exp1_montecarlo
description: >
  Experiment 1 with perturbed initial poses (normal, 5 cm / 0.1 rad, clipped at
  2 sigma) and obstacle position (uniform, +-5 cm), 1,000 runs.
scenario: exp1
sweep:
  runs: 1000
  seed: 20240613
  parameters:
    robots.*.pose: {sampler: perturb, std: [0.05, 0.05, 0.1], clip: [0.1, 0.1, 0.2]}
    obstacles.O1.position: {sampler: perturb, half_width: [0.05, 0.05]}
  success: {residual_ratio_max: 2.0, min_clearance: 0.0}
