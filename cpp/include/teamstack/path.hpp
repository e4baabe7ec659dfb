// A point in the plane that may move with time: the position of an obstacle,
// a goal or a circle centre. Static, constant velocity, or piecewise-linear
// through time-stamped waypoints (held at the ends).
#pragma once

#include <vector>

#include <Eigen/Core>

namespace teamstack {

class Path {
 public:
  enum class Kind { Static, ConstantVelocity, Waypoints };

  /// A fixed point [m].
  static Path fixed(const Eigen::Vector2d& position);
  /// position(t) = position + velocity * (t - t0) [m, m/s, s].
  static Path constant_velocity(const Eigen::Vector2d& position, const Eigen::Vector2d& velocity,
                                double t0 = 0.0);
  /// Piecewise-linear through points (K, 2) at strictly increasing times (K,).
  static Path waypoints(const Eigen::MatrixX2d& points, const Eigen::VectorXd& times);

  Path() = default;
  Kind kind() const { return kind_; }
  bool is_static() const { return kind_ == Kind::Static; }
  Eigen::Vector2d position(double t) const;
  Eigen::Vector2d velocity(double t) const;
  const Eigen::MatrixX2d& points() const { return points_; }
  const Eigen::VectorXd& times() const { return times_; }

 private:
  Kind kind_ = Kind::Static;
  Eigen::Vector2d p0_ = Eigen::Vector2d::Zero();
  Eigen::Vector2d v_ = Eigen::Vector2d::Zero();
  double t0_ = 0.0;
  Eigen::MatrixX2d points_;
  Eigen::VectorXd times_;
  int segment(double t) const;
};

}  // namespace teamstack
