// Controller: construction, the control step, and what it reports.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "controller_internal.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::grow;

Controller::Controller(int num_robots, ControllerOptions options)
    : n_robots_(num_robots), options_(options) {
  if (num_robots < 1) {
    std::ostringstream s;
    s << "num_robots: expected at least 1 robot, got " << num_robots;
    throw_invalid(s.str());
  }
  options.validate();
  limits_.resize(static_cast<size_t>(num_robots));
  limited_.assign(static_cast<size_t>(num_robots), 0);
  limit_rows_.assign(static_cast<size_t>(num_robots), 0);
  models_.resize(static_cast<size_t>(num_robots));
  has_model_.assign(static_cast<size_t>(num_robots), 0);
  theta_.assign(static_cast<size_t>(num_robots), 0.0);
  prev_qdot_.assign(2 * static_cast<size_t>(num_robots), 0.0);
}

void ControllerOptions::validate() const {
  if (transition_cap < 1 || transition_cap > 20) {
    std::ostringstream s;
    s << "transition_cap: expected 1..20 (each step runs 2^cap solves at most), got " << transition_cap;
    throw_invalid(s.str());
  }
  if (sparse_rows < 0) throw_invalid("sparse_rows: expected >= 0 (0: never), got " + std::to_string(sparse_rows));
  solver.validate();
}

ControllerOptions::Path parse_path(const std::string& name) {
  if (name == "auto") return ControllerOptions::Path::Auto;
  if (name == "dense") return ControllerOptions::Path::Dense;
  if (name == "structured") return ControllerOptions::Path::Structured;
  throw_invalid("path: expected 'auto', 'dense' or 'structured', got '" + name + "'");
}

std::string path_name(ControllerOptions::Path path) {
  switch (path) {
    case ControllerOptions::Path::Dense: return "dense";
    case ControllerOptions::Path::Structured: return "structured";
    case ControllerOptions::Path::Auto: break;
  }
  return "auto";
}

// ------------------------------------------------------------------ limits

static void check_robot(int robot, int n, const char* what) {
  if (robot < -1 || robot >= n) {
    std::ostringstream s;
    s << what << ": robot index " << robot << " is out of range for a team of " << n
      << " robots (valid: 0.." << n - 1 << ", or -1 for every robot)";
    throw Error(ErrorKind::RobotIndex, s.str());
  }
}

void Controller::set_limits(int robot, const RobotLimits& limits) {
  check_robot(robot, n_robots_, "set_limits");
  limits.validate();
  for (int r = 0; r < n_robots_; ++r)
    if (robot < 0 || r == robot) {
      limits_[static_cast<size_t>(r)] = limits;
      limited_[static_cast<size_t>(r)] = 1;
    }
  refresh_limit_rows();
}

const RobotLimits& Controller::limits(int robot) const {
  check_robot(robot, n_robots_, "limits");
  return limits_[static_cast<size_t>(robot < 0 ? 0 : robot)];
}

void Controller::set_robot_model(int robot, const RobotParams& params) {
  check_robot(robot, n_robots_, "set_robot_model");
  params.validate();
  for (int r = 0; r < n_robots_; ++r)
    if (robot < 0 || r == robot) {
      models_[static_cast<size_t>(r)] = params;
      has_model_[static_cast<size_t>(r)] = 1;
    }
  refresh_limit_rows();
}

// Which robots have limit rows, computed when their limits or models change (the step
// skips the limit passes of a team without any).
void Controller::refresh_limit_rows() {
  any_limit_rows_ = false;
  for (int r = 0; r < n_robots_; ++r) {
    const auto i = static_cast<size_t>(r);
    const RobotLimits& l = limits_[i];
    const bool wheels = l.wheels && has_model_[i] && models_[i].model == RobotModel::Unicycle &&
                        std::isfinite(models_[i].max_wheel_speed);
    limit_rows_[i] = limited_[i] && (wheels || l.any());
    any_limit_rows_ = any_limit_rows_ || limit_rows_[i];
  }
  ++limits_version_;
}

bool Controller::has_limit_rows(int r) const { return limit_rows_[static_cast<size_t>(r)] != 0; }

double Controller::speed_bound_of(int r) const {
  const auto i = static_cast<size_t>(r);
  if (!limited_[i]) return std::numeric_limits<double>::infinity();
  return speed_bound(limits_[i], has_model_[i] ? &models_[i] : nullptr);
}

// ------------------------------------------------------------------ step

void Controller::task_J_times(const Entry& en, const double* v, double* out) const {
  const double* J = J_.data() + en.off_J;
  for (int i = 0; i < en.m; ++i) out[i] = 0.0;
  for (int j = 0; j < en.k; ++j) {
    const int r = en.task->robot(j);
    const double vx = v[2 * r], vy = v[2 * r + 1];
    const double* cx = J + static_cast<size_t>(2 * j) * en.m;
    const double* cy = cx + en.m;
    for (int i = 0; i < en.m; ++i) out[i] += cx[i] * vx + cy[i] * vy;
  }
}

// J_k v for a vector v in the local column layout of the entry's group.
void Controller::task_J_local(const Entry& en, const double* v, double* out) const {
  const double* J = J_.data() + en.off_J;
  for (int i = 0; i < en.m; ++i) out[i] = 0.0;
  for (int j = 0; j < en.k; ++j) {
    const int r = local_of_[static_cast<size_t>(en.task->robot(j))];
    const double vx = v[2 * r], vy = v[2 * r + 1];
    const double* cx = J + static_cast<size_t>(2 * j) * en.m;
    const double* cy = cx + en.m;
    for (int i = 0; i < en.m; ++i) out[i] += cx[i] * vx + cy[i] * vy;
  }
}

// Evaluates every task (triggers need the inactive ones too) and its rate ė* = −α e − ∂e/∂t.
void Controller::evaluate_tasks(double t, const double* q) {
  prows_.clear();
  pair_dropped_ = 0;
  for (auto& en : entries_) {
    if (en.pairs) {
      pair_rows(en, q);
      en.alpha = en.opt.gain.alpha(t);
      continue;
    }
    en.task->evaluate(q, n_robots_, t, e_.data() + en.off_e, J_.data() + en.off_J, et_.data() + en.off_e);
    en.alpha = en.opt.gain.alpha(t);
    // equality: ė* = −α e − ∂e/∂t; barrier: the lower bound −γ e − ∂e/∂t of J q̇
    const double k = en.opt.barrier ? en.opt.gamma : en.alpha;
    bool finite = true;
    for (int i = 0; i < en.m; ++i) {
      rate_[en.off_e + i] = -k * e_[en.off_e + i] - et_[en.off_e + i];
      finite = finite && std::isfinite(rate_[en.off_e + i]);
    }
    const double* J = J_.data() + en.off_J;
    for (size_t i = 0, nJ = static_cast<size_t>(en.m) * static_cast<size_t>(2 * en.k); i < nJ && finite; ++i)
      finite = std::isfinite(J[i]);
    if (!finite) {  // finite positions and parameters whose error overflows (e.g. |p − c|² near 1e308)
      std::ostringstream s;
      s << "step at t = " << t << ": task '" << en.name << "' (" << en.task->kind()
        << ") has a non-finite error, Jacobian or desired rate at these positions (e = ";
      for (int i = 0; i < en.m; ++i) s << (i ? ", " : "") << e_[en.off_e + i];
      s << "); its values overflow: check its targets and parameters";
      throw Error(ErrorKind::Numerical, s.str());
    }
  }
}

void Controller::step(double t, const double* q, double* qdot, const double* headings) {
  refuse_in_step("step");
  struct InStep {  // set for the whole step, cleared on every exit (also by an exception)
    bool& flag;
    explicit InStep(bool& f) : flag(f) { flag = true; }
    ~InStep() { flag = false; }
  } in_step(in_step_);
  require_finite(t, "t");
  const int n = 2 * n_robots_;
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(q[i])) {
      std::ostringstream s;
      s << "positions: expected finite values, got " << q[i] << " for robot " << i / 2;
      throw_invalid(s.str());
    }
  if (headings)
    for (int r = 0; r < n_robots_; ++r) {
      if (!std::isfinite(headings[r])) {
        std::ostringstream s;
        s << "headings: expected finite values, got " << headings[r] << " for robot " << r;
        throw_invalid(s.str());
      }
      theta_[static_cast<size_t>(r)] = headings[r];
    }
  started_ = true;
  ensure_layout();
  update_activations(t);

  evaluate_tasks(t, q);
  step_dt_ = have_prev_ ? t - prev_t_ : 0.0;
  if (any_barrier_) drop_barriers();
  else diag_.dropped_barrier_rows = pair_dropped_;  // no barrier entry: none is dropped (layout())
  build_groups();
  const int p = num_levels();
  diag_.levels.assign(levels_.size(), LevelReport{});
  diag_.factorizations = 0;
  diag_.solve_count = 0;
  diag_.restricted_solves = 0;
  diag_.limit_levels[0] = LevelReport{};
  diag_.limit_levels[1] = LevelReport{};
  diag_.barrier_rows = 0;
  diag_.capped_levels = 0;
  diag_.fast_groups = 0;
  diag_.fast_fallbacks = 0;
  diag_.least_violation = 0;
  diag_.sparse_components = 0;
  diag_.kkt_components = 0;
  diag_.fast_fallback_reason.clear();
  int u_total = 0;
  level_norm_.assign(p, ScaledNorm{});
  std::fill(qdot, qdot + n, 0.0);
  for (int gi = 0; gi < n_groups_; ++gi) {
    Group& g = groups_[static_cast<size_t>(gi)];
    u_total += static_cast<int>(g.members.size());
    prepare_group(g, t);
    solve_group(g, qdot, gi);
  }
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(qdot[i])) {
      std::ostringstream s;
      s << "step at t = " << t << ": the solution is not finite (robot " << i / 2
        << "); add damping to the levels with singular tasks";
      throw Error(ErrorKind::Numerical, s.str());
    }
  for (int l = 0; l < p; ++l) diag_.levels[l].residual = level_norm_[l].value();
  update_triggers(t, qdot);
  std::copy(qdot, qdot + n, prev_qdot_.begin());
  have_prev_ = true;
  prev_t_ = t;
  diag_.t = t;
  last_t_ = t;
  diag_.n_transition = u_total;
  diag_.groups = n_groups_;
}

Eigen::VectorXd Controller::step(double t, const Eigen::Ref<const Eigen::VectorXd>& q) {
  if (q.size() != 2 * n_robots_) {
    std::ostringstream s;
    s << "positions: expected shape (" << n_robots_ << ", 2) for a team of " << n_robots_ << " robots, got "
      << q.size() << " values";
    throw_shape(s.str());
  }
  Eigen::VectorXd out(2 * n_robots_);
  step(t, q.data(), out.data());
  return out;
}

std::vector<EntryStatus> Controller::status() const {
  ensure_layout();
  std::vector<EntryStatus> out;
  out.reserve(entries_.size());
  for (int idx : sorted_) {
    const Entry& en = entries_[idx];
    EntryStatus st;
    st.name = en.name;
    st.kind = en.task->kind();
    st.level = en.level + 1;
    st.activation = en.a;
    st.alpha = en.alpha;
    st.error_norm = scaled_norm(e_.data() + en.off_e, en.m);
    st.in_transition = en.a > 0.0 && en.a < 1.0;
    st.leaving = en.leaving;
    st.activations = en.activations;
    st.deactivations = en.deactivations;
    out.push_back(st);
  }
  return out;
}

Eigen::VectorXd Controller::error(const std::string& name) const {
  ensure_layout();
  const Entry& en = find(name);
  return Eigen::Map<const Eigen::VectorXd>(e_.data() + en.off_e, en.m);
}

}  // namespace teamstack
