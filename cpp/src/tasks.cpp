#include "teamstack/tasks.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <set>
#include <sstream>

#include "teamstack/errors.hpp"

namespace teamstack {

namespace {

constexpr double kCoincident = 1e-12;  // below this distance the direction is undefined

std::vector<int> checked_robots(std::vector<int> robots, const char* what, size_t min_count) {
  std::set<int> seen;
  for (int r : robots) {
    if (r < 0) {
      std::ostringstream s;
      s << what << ": expected robot indices >= 0, got " << r;
      throw Error(ErrorKind::RobotIndex, s.str());
    }
    if (!seen.insert(r).second) {
      std::ostringstream s;
      s << what << ": robot index " << r << " appears twice";
      throw_invalid(s.str());
    }
  }
  if (!robots.empty() && robots.size() < min_count) {
    std::ostringstream s;
    s << what << ": expected at least " << min_count << " robots, got " << robots.size();
    throw_invalid(s.str());
  }
  return robots;
}

// Unit vector from b to a and the distance; deterministic +x when they coincide.
inline double unit_from(const double* a, const Eigen::Vector2d& b, double* u) {
  const double dx = a[0] - b[0], dy = a[1] - b[1];
  const double d = std::hypot(dx, dy);
  if (d > kCoincident) {
    u[0] = dx / d;
    u[1] = dy / d;
  } else {
    u[0] = 1.0;
    u[1] = 0.0;
  }
  return d;
}

}  // namespace

// ---------------------------------------------------------------- Task base

Task::Task(int dim, std::vector<int> robots, std::string name)
    : dim_(dim), robots_(std::move(robots)), name_(std::move(name)) {}

int Task::min_team_size() const {
  int m = 0;
  for (int r : robots_) m = std::max(m, r + 1);
  return m;
}

void Task::check_team(int team_size) const {
  for (int r : robots_)
    if (r >= team_size) {
      std::ostringstream s;
      s << "task '" << (name_.empty() ? kind() : name_) << "': robot index " << r
        << " is out of range for a team of " << team_size << " robots (valid: 0.."
        << team_size - 1 << ")";
      throw Error(ErrorKind::RobotIndex, s.str());
    }
  if (robots_.empty() && team_size < std::max(1, min_robots())) {
    std::ostringstream s;
    s << "task '" << (name_.empty() ? kind() : name_) << "': robots: expected at least " << std::max(1, min_robots())
      << " robots (a " << kind() << " task over all robots), got a team of " << team_size;
    throw_invalid(s.str());
  }
}

void Task::check_q(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const {
  if (q.size() == 0 || q.size() % 2 != 0) {
    std::ostringstream s;
    s << "q: expected shape (N, 2) or (2N,), got " << q.size() << " values";
    throw_shape(s.str());
  }
  require_finite(q, "q");
  require_finite(t, "t");
  check_team(static_cast<int>(q.size() / 2));
}

Eigen::VectorXd Task::value(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const {
  check_q(q, t);
  const int n = static_cast<int>(q.size() / 2);
  Eigen::VectorXd e(dim_), et(dim_);
  Eigen::MatrixXd J(dim_, 2 * num_robots(n));
  evaluate(q.data(), n, t, e.data(), J.data(), et.data());
  return e;
}

Eigen::MatrixXd Task::jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const {
  check_q(q, t);
  const int n = static_cast<int>(q.size() / 2);
  const int k = num_robots(n);
  Eigen::VectorXd e(dim_), et(dim_);
  Eigen::MatrixXd Jl(dim_, 2 * k);
  evaluate(q.data(), n, t, e.data(), Jl.data(), et.data());
  Eigen::MatrixXd J = Eigen::MatrixXd::Zero(dim_, 2 * n);
  for (int j = 0; j < k; ++j) J.middleCols(2 * robot(j), 2) = Jl.middleCols(2 * j, 2);
  return J;
}

Eigen::VectorXd Task::time_derivative(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const {
  check_q(q, t);
  const int n = static_cast<int>(q.size() / 2);
  Eigen::VectorXd e(dim_), et(dim_);
  Eigen::MatrixXd J(dim_, 2 * num_robots(n));
  evaluate(q.data(), n, t, e.data(), J.data(), et.data());
  return et;
}

// ---------------------------------------------------------------- circle (10)

CircleTask::CircleTask(int robot, Path center, double radius, std::string name)
    : Task(1, checked_robots({robot}, "robot", 1), std::move(name)),
      center_(std::move(center)),
      radius_(radius) {
  require_positive(radius, "radius");
}

void CircleTask::evaluate(const double* q, int, double t, double* e, double* J,
                          double* e_t) const {
  const double* qi = q + 2 * robots_[0];
  const Eigen::Vector2d c = center_.position(t);
  const double dx = qi[0] - c[0], dy = qi[1] - c[1];
  e[0] = 0.5 * (dx * dx + dy * dy) - 0.5 * radius_ * radius_;
  J[0] = dx;
  J[1] = dy;
  if (center_.is_static()) {
    e_t[0] = 0.0;
  } else {
    const Eigen::Vector2d v = center_.velocity(t);
    e_t[0] = -(dx * v[0] + dy * v[1]);
  }
}

// ---------------------------------------------------------------- obstacle (11)

ObstacleTask::ObstacleTask(int robot, Path obstacle, double safety_distance, std::string name,
                           double radius)
    : Task(1, checked_robots({robot}, "robot", 1), std::move(name)),
      obstacle_(std::move(obstacle)),
      safety_distance_(safety_distance),
      radius_(radius) {
  require_nonnegative(safety_distance, "safety_distance");
  require_nonnegative(radius, "radius");
}

void ObstacleTask::evaluate(const double* q, int, double t, double* e, double* J,
                            double* e_t) const {
  const double* qi = q + 2 * robots_[0];
  double u[2];
  const double d = unit_from(qi, obstacle_.position(t), u);
  e[0] = d - radius_ - safety_distance_;
  J[0] = u[0];
  J[1] = u[1];
  if (obstacle_.is_static()) {
    e_t[0] = 0.0;
  } else {
    const Eigen::Vector2d v = obstacle_.velocity(t);
    e_t[0] = -(u[0] * v[0] + u[1] * v[1]);
  }
}

// ---------------------------------------------------------------- robot pair

PairAvoidanceTask::PairAvoidanceTask(int robot_i, int robot_j, double safety_distance,
                                     std::string name, double radius_i, double radius_j)
    : Task(1, checked_robots({robot_i, robot_j}, "robots", 2), std::move(name)),
      safety_distance_(safety_distance),
      radius_i_(radius_i),
      radius_j_(radius_j) {
  require_nonnegative(safety_distance, "safety_distance");
  require_nonnegative(radius_i, "radius_i");
  require_nonnegative(radius_j, "radius_j");
}

void PairAvoidanceTask::evaluate(const double* q, int, double, double* e, double* J,
                                 double* e_t) const {
  const double* qi = q + 2 * robots_[0];
  const double* qj = q + 2 * robots_[1];
  double u[2];
  const double d = unit_from(qi, Eigen::Vector2d(qj[0], qj[1]), u);
  e[0] = d - radius_i_ - radius_j_ - safety_distance_;
  J[0] = u[0];
  J[1] = u[1];
  J[2] = -u[0];
  J[3] = -u[1];
  e_t[0] = 0.0;
}

// ---------------------------------------------------------------- pair-avoidance set

PairAvoidanceSetTask::PairAvoidanceSetTask(std::vector<int> robots, double safety_distance,
                                           std::vector<double> radii, std::string name)
    : Task(1, checked_robots(std::move(robots), "robots", 2), std::move(name)),
      safety_distance_(safety_distance),
      radii_(std::move(radii)) {
  require_nonnegative(safety_distance, "safety_distance");
  for (double r : radii_) require_nonnegative(r, "radii");
  if (radii_.size() > 1 && !robots_.empty() && radii_.size() != robots_.size()) {
    std::ostringstream s;
    s << "radii: expected one value or one per robot (" << robots_.size() << "), got " << radii_.size();
    throw_invalid(s.str());
  }
}

double PairAvoidanceSetTask::max_radius() const {
  double r = 0.0;
  for (double x : radii_) r = std::max(r, x);
  return r;
}

void PairAvoidanceSetTask::evaluate(const double* q, int n, double, double* e, double* J, double* e_t) const {
  const int k = num_robots(n);
  if (radii_.size() > 1 && static_cast<int>(radii_.size()) != k) {
    std::ostringstream s;
    s << "radii: expected one value or one per robot (" << k << "), got " << radii_.size();
    throw_invalid(s.str());
  }
  std::fill(J, J + 2 * k, 0.0);
  double best = std::numeric_limits<double>::infinity();
  int bi = 0, bj = 1;
  double bu[2] = {1.0, 0.0};
  for (int i = 0; i < k; ++i)
    for (int j = i + 1; j < k; ++j) {
      double u[2];
      const double* qj = q + 2 * robot(j);
      const double d = unit_from(q + 2 * robot(i), Eigen::Vector2d(qj[0], qj[1]), u) - radius(i) - radius(j);
      if (d < best) {
        best = d;
        bi = i;
        bj = j;
        bu[0] = u[0];
        bu[1] = u[1];
      }
    }
  e[0] = best - safety_distance_;
  J[2 * bi] = bu[0];
  J[2 * bi + 1] = bu[1];
  J[2 * bj] = -bu[0];
  J[2 * bj + 1] = -bu[1];
  e_t[0] = 0.0;
}

// ---------------------------------------------------------------- goal (12)

GoalTask::GoalTask(int robot, Path target, std::string name)
    : Task(2, checked_robots({robot}, "robot", 1), std::move(name)), target_(std::move(target)) {}

void GoalTask::evaluate(const double* q, int, double t, double* e, double* J, double* e_t) const {
  const double* qi = q + 2 * robots_[0];
  const Eigen::Vector2d x = target_.position(t);
  e[0] = qi[0] - x[0];
  e[1] = qi[1] - x[1];
  J[0] = 1.0; J[1] = 0.0;  // column-major 2x2 identity
  J[2] = 0.0; J[3] = 1.0;
  if (target_.is_static()) {
    e_t[0] = e_t[1] = 0.0;
  } else {
    const Eigen::Vector2d v = target_.velocity(t);
    e_t[0] = -v[0];
    e_t[1] = -v[1];
  }
}

// ---------------------------------------------------------------- mean (13-14)

MeanTask::MeanTask(Path target, std::vector<int> robots, std::string name)
    : Task(2, checked_robots(std::move(robots), "robots", 1), std::move(name)),
      target_(std::move(target)) {}

void MeanTask::evaluate(const double* q, int n, double t, double* e, double* J,
                        double* e_t) const {
  const int k = num_robots(n);
  const double w = 1.0 / k;
  double mx = 0.0, my = 0.0;
  for (int j = 0; j < k; ++j) {
    const double* qi = q + 2 * robot(j);
    mx += qi[0];
    my += qi[1];
    double* c = J + 4 * j;  // 2x2 block, column-major
    c[0] = w; c[1] = 0.0; c[2] = 0.0; c[3] = w;
  }
  const Eigen::Vector2d x = target_.position(t);
  e[0] = mx * w - x[0];
  e[1] = my * w - x[1];
  if (target_.is_static()) {
    e_t[0] = e_t[1] = 0.0;
  } else {
    const Eigen::Vector2d v = target_.velocity(t);
    e_t[0] = -v[0];
    e_t[1] = -v[1];
  }
}

// ---------------------------------------------------------------- variance (15-16)

VarianceTask::VarianceTask(const Eigen::Vector2d& target, std::vector<int> robots,
                           std::string name)
    : Task(2, checked_robots(std::move(robots), "robots", 2), std::move(name)), target_(target) {
  require_finite(target, "target");
}

void VarianceTask::evaluate(const double* q, int n, double, double* e, double* J,
                            double* e_t) const {
  const int k = num_robots(n);
  const double w = 1.0 / k;
  double mx = 0.0, my = 0.0;
  for (int j = 0; j < k; ++j) {
    const double* qi = q + 2 * robot(j);
    mx += qi[0];
    my += qi[1];
  }
  mx *= w;
  my *= w;
  double vx = 0.0, vy = 0.0;
  for (int j = 0; j < k; ++j) {
    const double* qi = q + 2 * robot(j);
    const double dx = qi[0] - mx, dy = qi[1] - my;
    vx += dx * dx;
    vy += dy * dy;
    double* c = J + 4 * j;
    c[0] = 2.0 * w * dx; c[1] = 0.0; c[2] = 0.0; c[3] = 2.0 * w * dy;
  }
  e[0] = vx * w - target_[0];
  e[1] = vy * w - target_[1];
  e_t[0] = e_t[1] = 0.0;
}

// ---------------------------------------------------------------- adjacent distance (17-18)

AdjacentDistanceTask::AdjacentDistanceTask(double target, std::vector<int> robots,
                                           std::string name)
    : Task(1, checked_robots(std::move(robots), "robots", 2), std::move(name)), target_(target) {
  require_finite(target, "target");
}

void AdjacentDistanceTask::evaluate(const double* q, int n, double, double* e, double* J,
                                    double* e_t) const {
  const int k = num_robots(n);
  double s = 0.0;
  for (int j = 0; j < k; ++j) {
    const double* qi = q + 2 * robot(j);
    const double* qp = q + 2 * robot((j + k - 1) % k);
    const double* qn = q + 2 * robot((j + 1) % k);
    const double dx = qi[0] - qp[0], dy = qi[1] - qp[1];
    s += dx * dx + dy * dy;  // edge (j-1, j); for k = 2 eq. (18) counts the pair twice, as here
    J[2 * j] = 2.0 * qi[0] - qp[0] - qn[0];
    J[2 * j + 1] = 2.0 * qi[1] - qp[1] - qn[1];
  }
  e[0] = 0.5 * s - target_;
  e_t[0] = 0.0;
}

// ---------------------------------------------------------------- callback

CallbackTask::CallbackTask(int dim, VectorFn value, MatrixFn jacobian, VectorFn time_derivative,
                           std::vector<int> robots, std::string name, std::string kind)
    : Task(dim, checked_robots(std::move(robots), "robots", 1), std::move(name)),
      value_(std::move(value)),
      jacobian_(std::move(jacobian)),
      time_derivative_(std::move(time_derivative)),
      kind_(std::move(kind)) {
  if (dim < 1) {
    std::ostringstream s;
    s << "dim: expected a task dimension >= 1, got " << dim;
    throw_invalid(s.str());
  }
  if (!value_) throw_invalid("value: expected a callable value(q, t)");
  if (!jacobian_) throw_invalid("jacobian: expected a callable jacobian(q, t)");
}

void CallbackTask::evaluate(const double* q, int n, double t, double* e, double* J,
                            double* e_t) const {
  const Eigen::VectorXd qv = Eigen::Map<const Eigen::VectorXd>(q, 2 * n);
  const std::string who = "task '" + (name_.empty() ? kind_ : name_) + "': ";
  const Eigen::VectorXd ev = value_(qv, t);
  if (ev.size() != dim_) {
    std::ostringstream s;
    s << who << "value(q, t) returned " << ev.size() << " values, expected " << dim_;
    throw_shape(s.str());
  }
  const Eigen::MatrixXd Jf = jacobian_(qv, t);
  if (Jf.rows() != dim_ || Jf.cols() != 2 * n) {
    std::ostringstream s;
    s << who << "jacobian(q, t) returned shape (" << Jf.rows() << ", " << Jf.cols()
      << "), expected (" << dim_ << ", " << 2 * n << ")";
    throw_shape(s.str());
  }
  require_finite(ev, (who + "value(q, t)").c_str());
  require_finite(Jf, (who + "jacobian(q, t)").c_str());
  Eigen::Map<Eigen::VectorXd>(e, dim_) = ev;
  const int k = num_robots(n);
  Eigen::Map<Eigen::MatrixXd> Jl(J, dim_, 2 * k);
  for (int j = 0; j < k; ++j) Jl.middleCols(2 * j, 2) = Jf.middleCols(2 * robot(j), 2);
  if (time_derivative_) {
    const Eigen::VectorXd tv = time_derivative_(qv, t);
    if (tv.size() != dim_) {
      std::ostringstream s;
      s << who << "time_derivative(q, t) returned " << tv.size() << " values, expected " << dim_;
      throw_shape(s.str());
    }
    require_finite(tv, (who + "time_derivative(q, t)").c_str());
    Eigen::Map<Eigen::VectorXd>(e_t, dim_) = tv;
  } else {
    Eigen::Map<Eigen::VectorXd>(e_t, dim_).setZero();
  }
}

// ---------------------------------------------------------------- closed forms

Eigen::Vector2d regular_polygon_variance(double radius) {
  require_positive(radius, "radius");
  return Eigen::Vector2d::Constant(0.5 * radius * radius);
}

double regular_polygon_adjacent_distance(int num_robots, double radius) {
  require_positive(radius, "radius");
  if (num_robots < 2) throw_invalid("num_robots: expected at least 2 robots");
  const double s = std::sin(M_PI / num_robots);
  return 2.0 * num_robots * radius * radius * s * s;
}

}  // namespace teamstack
