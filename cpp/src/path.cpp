#include "teamstack/path.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "teamstack/errors.hpp"

namespace teamstack {

Path Path::fixed(const Eigen::Vector2d& position) {
  require_finite(position, "position");
  Path p;
  p.kind_ = Kind::Static;
  p.p0_ = position;
  return p;
}

Path Path::constant_velocity(const Eigen::Vector2d& position, const Eigen::Vector2d& velocity,
                             double t0) {
  require_finite(position, "position");
  require_finite(velocity, "velocity");
  require_finite(t0, "t0");
  Path p;
  p.kind_ = Kind::ConstantVelocity;
  p.p0_ = position;
  p.v_ = velocity;
  p.t0_ = t0;
  return p;
}

Path Path::waypoints(const Eigen::MatrixX2d& points, const Eigen::VectorXd& times) {
  if (points.rows() < 1) throw_shape("waypoints: expected at least one point, got 0");
  if (times.size() != points.rows()) {
    std::ostringstream s;
    s << "times: expected one time per waypoint (" << points.rows() << "), got " << times.size();
    throw_shape(s.str());
  }
  require_finite(points, "waypoints");
  require_finite(times, "times");
  for (Eigen::Index k = 1; k < times.size(); ++k)
    if (!(times[k] > times[k - 1])) {
      std::ostringstream s;
      s << "times: expected strictly increasing times, got " << times[k - 1] << " then " << times[k];
      throw_invalid(s.str());
    }
  // Each segment's velocity (p_{k+1} − p_k)/(t_{k+1} − t_k) and the interpolation
  // s = (t − t_k)/(t_{k+1} − t_k) must be finite: refuse intervals that overflow, and intervals
  // too short (down to subnormal) for the distance covered in them.
  for (Eigen::Index k = 1; k < times.size(); ++k) {
    const double dt = times[k] - times[k - 1];
    const double dx = points(k, 0) - points(k - 1, 0), dy = points(k, 1) - points(k - 1, 1);
    if (!std::isfinite(dx) || !std::isfinite(dy)) {
      std::ostringstream s;
      s << "waypoints: expected waypoints " << k - 1 << " and " << k << " a finite distance apart, got ("
        << points(k - 1, 0) << ", " << points(k - 1, 1) << ") and (" << points(k, 0) << ", " << points(k, 1)
        << ") (their difference overflows)";
      throw_invalid(s.str());
    }
    if (!std::isfinite(dt) || !std::isfinite(dx / dt) || !std::isfinite(dy / dt)) {
      std::ostringstream s;
      s << "times: expected times that give a finite velocity from waypoint " << k - 1 << " to " << k
        << " (a finite interval, not too short for the distance), got " << times[k - 1] << " then " << times[k]
        << " s (an interval of " << dt << " s for a displacement of (" << dx << ", " << dy << ") m)";
      throw_invalid(s.str());
    }
  }
  Path p;
  p.kind_ = points.rows() == 1 ? Kind::Static : Kind::Waypoints;
  p.p0_ = points.row(0).transpose();
  p.points_ = points;
  p.times_ = times;
  return p;
}

int Path::segment(double t) const {
  // index k such that times[k] <= t < times[k+1]; clamps to [0, K-2]
  const auto* b = times_.data();
  const auto* e = b + times_.size();
  int k = static_cast<int>(std::upper_bound(b, e, t) - b) - 1;
  return std::clamp(k, 0, static_cast<int>(times_.size()) - 2);
}

Eigen::Vector2d Path::position(double t) const {
  switch (kind_) {
    case Kind::Static: return p0_;
    case Kind::ConstantVelocity: return p0_ + v_ * (t - t0_);
    case Kind::Waypoints: {
      if (t <= times_[0]) return points_.row(0).transpose();
      if (t >= times_[times_.size() - 1]) return points_.row(points_.rows() - 1).transpose();
      const int k = segment(t);
      const double s = (t - times_[k]) / (times_[k + 1] - times_[k]);
      return ((1.0 - s) * points_.row(k) + s * points_.row(k + 1)).transpose();
    }
  }
  return p0_;
}

Eigen::Vector2d Path::velocity(double t) const {
  switch (kind_) {
    case Kind::Static: return Eigen::Vector2d::Zero();
    case Kind::ConstantVelocity: return v_;
    case Kind::Waypoints: {
      if (t < times_[0] || t >= times_[times_.size() - 1]) return Eigen::Vector2d::Zero();
      const int k = segment(t);
      return ((points_.row(k + 1) - points_.row(k)) / (times_[k + 1] - times_[k])).transpose();
    }
  }
  return Eigen::Vector2d::Zero();
}

}  // namespace teamstack
