// Using the teamstack core from C++ (no Python): a differential-drive robot driven
// through its controlled point to a target within a prescribed time, avoiding an
// obstacle, at 30 Hz. Prints the error at tf and exits non-zero if the target was
// not reached.
#include <cmath>
#include <cstdio>
#include <memory>

#include "teamstack/controller.hpp"
#include "teamstack/simulator.hpp"
#include "teamstack/tasks.hpp"

int main() {
  using namespace teamstack;
  Controller ctrl(1);
  const int avoid = ctrl.add_level();
  const int reach = ctrl.add_level();
  TaskOptions obstacle;
  obstacle.policy = Policy::Early;
  obstacle.activation_distance = 0.45;
  obstacle.duration = 0.5;
  ctrl.add_task(std::make_shared<ObstacleTask>(0, Path::fixed({0.5, 0.05}), 0.2, "avoid"), avoid, obstacle);
  TaskOptions goal;
  goal.gain = Gain::tbg(0.0, 10.0, 0.0, 0.01);
  ctrl.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.2, 0.3}), "reach"), reach, goal);

  RobotParams robot = RobotParams::preset("create2");
  robot.lookahead = 0.1;
  Eigen::MatrixXd pose(1, 3);
  pose << -0.1, 0.0, 0.0;
  SimulationOptions sim;
  sim.duration = 12.0;
  sim.dt = 1e-3;
  sim.control_period = 0.033;
  SimulationLog log = Simulator(ctrl, {robot}, pose, sim).run();

  const int k_tf = static_cast<int>(std::lround(10.0 / sim.control_period));
  const double ex = log.error[static_cast<size_t>(k_tf) * log.E + 1];  // reach's rows follow avoid's
  const double ey = log.error[static_cast<size_t>(k_tf) * log.E + 2];
  const double e0 = std::hypot(log.error[1], log.error[2]);
  const double e_tf = std::hypot(ex, ey);
  std::printf("reach: |e(0)| = %.3f m, |e(tf)| = %.4f m (delta-residual %.4f m)\n", e0, e_tf, e0 * 0.01 / 1.01);
  return e_tf < 2.0 * e0 * 0.01 / 1.01 ? 0 : 1;
}
