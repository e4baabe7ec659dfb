// The task contract: a task of dimension m over a set of robots gives, at a
// configuration q (2N, stacked (x_i, y_i) in m) and time t (s), its error
// e(q, t) (m), its Jacobian de/dq restricted to the columns of its robots
// (m x 2k, "local" Jacobian; the full m x 2N Jacobian is zero elsewhere) and
// the explicit time derivative de/dt (m) of moving references.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace teamstack {

class Task {
 public:
  virtual ~Task() = default;

  /// Short kind name: "circle", "obstacle", ...
  virtual std::string kind() const = 0;
  /// Whether the task is a distance task: a scalar signed distance e >= 0 that must be kept
  /// non-negative, switched on by a trigger policy (docs/design.md#switching).
  virtual bool is_distance() const { return false; }
  /// Safety distance d_s [m] a distance task subtracts from its distance; 0 for other tasks.
  virtual double safety_distance() const { return 0.0; }
  /// Task dimension m.
  int dim() const { return dim_; }
  /// Robot indices the task acts on; empty means "all robots of the team".
  const std::vector<int>& robots() const { return robots_; }
  bool acts_on_all() const { return robots_.empty(); }
  /// Number of robots the task involves in a team of `team_size` robots.
  int num_robots(int team_size) const {
    return robots_.empty() ? team_size : static_cast<int>(robots_.size());
  }
  /// Team index of the j-th robot of the task.
  int robot(int j) const { return robots_.empty() ? j : robots_[static_cast<size_t>(j)]; }
  /// Fewest robots the task is defined on (2 for variance and adjacent distance): an
  /// explicit robot list or, for a task over all robots, the team (checked by check_team).
  virtual int min_robots() const { return 1; }
  /// Smallest team size for which the task is defined (largest index + 1).
  int min_team_size() const;
  /// Throws RobotIndex / InvalidArgument errors if the task cannot act on a team of that size.
  void check_team(int team_size) const;

  const std::string& name() const { return name_; }
  void set_name(std::string name) { name_ = std::move(name); }

  /// Core evaluation, allocation-free. q: 2N values. e: m. J_local: column-major
  /// m x 2k with leading dimension m. e_t: m.
  virtual void evaluate(const double* q, int team_size, double t, double* e, double* J_local,
                        double* e_t) const = 0;

  // Allocating conveniences (validate q).
  Eigen::VectorXd value(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const;
  Eigen::MatrixXd jacobian(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const;
  Eigen::VectorXd time_derivative(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const;

 protected:
  Task(int dim, std::vector<int> robots, std::string name);
  int dim_;
  std::vector<int> robots_;
  std::string name_;

 private:
  void check_q(const Eigen::Ref<const Eigen::VectorXd>& q, double t) const;
};

using TaskPtr = std::shared_ptr<Task>;

}  // namespace teamstack
