// The task library of the paper (Sec. II-B), eqs. (10)-(18), plus robot-pair
// avoidance and user-defined tasks. Jacobians are analytic (docs/design.md#tasks).
#pragma once

#include <functional>

#include "teamstack/path.hpp"
#include "teamstack/task.hpp"

namespace teamstack {

/// Keep robot i on a circle, eq. (10): e = ½‖q_i − x_c‖² − ½r² [m²].
class CircleTask : public Task {
 public:
  CircleTask(int robot, Path center, double radius, std::string name = "");
  std::string kind() const override { return "circle"; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  const Path& center() const { return center_; }
  double radius() const { return radius_; }

 private:
  Path center_;
  double radius_;
};

/// Keep robot i at distance d_s from a (possibly moving) point, eq. (11), measured from
/// the robot's footprint (a disc of radius r about the controlled point; r = 0 gives the
/// paper's centre distance): e = ‖q_i − x_o(t)‖ − r − d_s [m].
class ObstacleTask : public Task {
 public:
  ObstacleTask(int robot, Path obstacle, double safety_distance, std::string name = "",
               double radius = 0.0);
  double radius() const { return radius_; }
  std::string kind() const override { return "obstacle"; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  const Path& obstacle() const { return obstacle_; }
  bool is_distance() const override { return true; }
  double safety_distance() const override { return safety_distance_; }

 private:
  Path obstacle_;
  double safety_distance_;
  double radius_;
};

/// Keep robots i and j apart, footprint to footprint (discs of radii r_i, r_j about the
/// controlled points; 0 gives the centre distance): e = ‖q_i − q_j‖ − r_i − r_j − d_s [m].
class PairAvoidanceTask : public Task {
 public:
  PairAvoidanceTask(int robot_i, int robot_j, double safety_distance, std::string name = "",
                    double radius_i = 0.0, double radius_j = 0.0);
  std::string kind() const override { return "pair_avoidance"; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  bool is_distance() const override { return true; }
  double safety_distance() const override { return safety_distance_; }
  double radius_i() const { return radius_i_; }
  double radius_j() const { return radius_j_; }

 private:
  double safety_distance_;
  double radius_i_, radius_j_;
};

/// Keep every pair of a set of robots apart, footprint to footprint: one task for the
/// k(k−1)/2 pairs of its robots (empty: all robots). As a task its value is the smallest
/// pair error, e = min_{i<j} ‖q_i − q_j‖ − r_i − r_j − d_s [m] (its Jacobian that of the
/// closest pair). The controller solves it in barrier form only, as one row per pair that
/// can bind within the speed limits, found with a spatial grid (docs/design.md#crowds): the
/// step never forms the k(k−1)/2 x 2k Jacobian.
class PairAvoidanceSetTask : public Task {
 public:
  /// radii: empty (0 for all), one value for every robot, or one per robot of the set.
  PairAvoidanceSetTask(std::vector<int> robots, double safety_distance, std::vector<double> radii = {},
                       std::string name = "");
  std::string kind() const override { return "pair_avoidance"; }
  int min_robots() const override { return 2; }  // a set over all robots needs a pair
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  bool is_distance() const override { return true; }
  double safety_distance() const override { return safety_distance_; }
  /// Footprint radius of the j-th robot of the set.
  double radius(int j) const {
    return radii_.empty() ? 0.0 : radii_.size() == 1 ? radii_[0] : radii_[static_cast<size_t>(j)];
  }
  double max_radius() const;
  const std::vector<double>& radii() const { return radii_; }

 private:
  double safety_distance_;
  std::vector<double> radii_;
};

/// Reach a (possibly moving) target, eq. (12): e = q_i − x_d(t) [m].
class GoalTask : public Task {
 public:
  GoalTask(int robot, Path target, std::string name = "");
  std::string kind() const override { return "goal"; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  const Path& target() const { return target_; }

 private:
  Path target_;
};

/// Centroid of the robots, eqs. (13)-(14): e = (1/N)Σ q_i − x_m^d(t) [m].
class MeanTask : public Task {
 public:
  MeanTask(Path target, std::vector<int> robots = {}, std::string name = "");
  std::string kind() const override { return "mean"; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  const Path& target() const { return target_; }

 private:
  Path target_;
};

/// Spread of the robots per axis, eqs. (15)-(16) [m²].
class VarianceTask : public Task {
 public:
  VarianceTask(const Eigen::Vector2d& target, std::vector<int> robots = {}, std::string name = "");
  std::string kind() const override { return "variance"; }
  int min_robots() const override { return 2; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  const Eigen::Vector2d& target() const { return target_; }

 private:
  Eigen::Vector2d target_;
};

/// Sum of squared distances of cyclically adjacent robots, eqs. (17)-(18) [m²].
class AdjacentDistanceTask : public Task {
 public:
  AdjacentDistanceTask(double target, std::vector<int> robots = {}, std::string name = "");
  std::string kind() const override { return "adjacent_distance"; }
  int min_robots() const override { return 2; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;
  double target() const { return target_; }

 private:
  double target_;
};

/// A task whose value and Jacobian come from user code (e.g. Python callables).
/// The callbacks receive the full configuration q (2N) and t; `jacobian` returns
/// the full m x 2N Jacobian, of which the columns of the task's robots are used.
class CallbackTask : public Task {
 public:
  using VectorFn = std::function<Eigen::VectorXd(const Eigen::VectorXd&, double)>;
  using MatrixFn = std::function<Eigen::MatrixXd(const Eigen::VectorXd&, double)>;
  CallbackTask(int dim, VectorFn value, MatrixFn jacobian, VectorFn time_derivative = nullptr,
               std::vector<int> robots = {}, std::string name = "", std::string kind = "custom");
  std::string kind() const override { return kind_; }
  void evaluate(const double* q, int n, double t, double* e, double* J, double* e_t) const override;

 private:
  VectorFn value_;
  MatrixFn jacobian_;
  VectorFn time_derivative_;
  std::string kind_;
};

/// Closed forms of docs/design.md#tasks for a regular N-gon of radius R.
Eigen::Vector2d regular_polygon_variance(double radius);
double regular_polygon_adjacent_distance(int num_robots, double radius);

}  // namespace teamstack
