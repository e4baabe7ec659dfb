// Closed-loop simulation: the same Controller as online use, called at the control
// rate on the measured controlled points; its commands are held (zero-order hold:
// velocities for single integrators, wheel speeds for differential-drive robots)
// while the robot models are integrated with a fixed step (RK4 or Euler).
#pragma once

#include <array>
#include <functional>
#include <string>
#include <utility>
#include <vector>

#include <Eigen/Core>

#include "teamstack/controller.hpp"
#include "teamstack/defaults.hpp"
#include "teamstack/models.hpp"

namespace teamstack {

enum class Integrator { RK4, Euler };
Integrator parse_integrator(const std::string& name);  ///< 'rk4' or 'euler'

struct SimulationOptions {
  double duration = 10.0;        ///< [s]
  double dt = defaults::dt;      ///< integration step [s]
  double control_period = defaults::dt;  ///< [s], an integer multiple of dt
  Integrator integrator = Integrator::RK4;
};

/// Everything sampled at each control tick k = 0..K−1 (t_k = k·control_period).
struct SimulationLog {
  int K = 0, N = 0, T = 0, E = 0;        // ticks, robots, tasks, total task rows
  std::vector<double> t;                 // K
  std::vector<double> q;                 // K x N x 2   controlled points
  std::vector<double> qdot;              // K x N x 2   commanded velocities
  std::vector<double> pose;              // K x N x 3   (θ NaN for single integrators)
  std::vector<double> activation;        // K x T
  std::vector<double> alpha;             // K x T
  std::vector<double> error;             // K x E       task errors, tasks in insertion order
  std::vector<double> step_wall_time;    // K [s]
  std::vector<int> solve_count;          // K
  /// Robots whose wheel commands the simulator's saturation had to scale at each tick (K):
  /// the last resort behind the controller's limits, counted every time it acts.
  std::vector<int> saturated;
  std::vector<std::string> task_names;   // T
  std::vector<int> task_dims;            // T
  /// Per task (T): the TBG windows {t0, tf, alpha0, delta} its gain used, in the order it used
  /// them: the configured one and each rejoin window (TaskOptions::rejoin_time); none for a
  /// constant gain that never rejoined.
  std::vector<std::vector<std::array<double, 4>>> gain_windows;
};

class Simulator {
 public:
  /// poses: N x 3 initial (x, y, θ) of each robot (axle centre for unicycles).
  Simulator(Controller& controller, std::vector<RobotParams> robots, const Eigen::MatrixXd& poses,
            SimulationOptions options);
  /// Runs the whole simulation. `progress(fraction)` is called about every 1 % when given;
  /// returning false from it stops the run early (the log is truncated).
  /// `on_tick(t)`, when given, is called at each control tick before the controller's step at
  /// time t: between two steps, where editing the stack (insert, remove, swap) is safe.
  /// `extra_tasks` (name, dimension) are logged besides the tasks of the stack at the start:
  /// tasks inserted during the run (NaN error and alpha, zero activation while absent).
  /// `poll()`, when given, is called about every 0.1 s of wall time (the Python bindings
  /// check for Ctrl-C there); an exception from it aborts the run. A robot whose state
  /// becomes non-finite raises a Numerical error naming its index.
  SimulationLog run(const std::function<bool(double)>& progress = nullptr,
                    const std::function<void(double)>& on_tick = nullptr,
                    const std::vector<std::pair<std::string, int>>& extra_tasks = {},
                    const std::function<void()>& poll = nullptr);

 private:
  Controller& ctrl_;
  std::vector<RobotParams> robots_;
  Eigen::MatrixXd poses0_;
  SimulationOptions opt_;
  int substeps_ = 1;
  void derivative(const Eigen::VectorXd& x, const Eigen::VectorXd& x0, const Eigen::VectorXd& cmd, double s,
                  Eigen::VectorXd& dx) const;
  void advance_lag(Eigen::VectorXd& x, const Eigen::VectorXd& cmd, double h) const;
};

}  // namespace teamstack
