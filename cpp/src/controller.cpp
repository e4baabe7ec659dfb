#include "teamstack/controller.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "teamstack/errors.hpp"
#include "teamstack/tasks.hpp"

namespace teamstack {

namespace {

template <class T>
inline void grow(std::vector<T>& v, size_t n) {
  if (v.size() < n) v.resize(n);
}

bool is_trigger(Policy p) { return p == Policy::Early || p == Policy::Paper; }

double safety_distance_of(const Task& task) {
  if (auto* o = dynamic_cast<const ObstacleTask*>(&task)) return o->safety_distance();
  if (auto* p = dynamic_cast<const PairAvoidanceTask*>(&task)) return p->safety_distance();
  return 0.0;
}

}  // namespace

Policy parse_policy(const std::string& name) {
  if (name == "always") return Policy::Always;
  if (name == "window") return Policy::Window;
  if (name == "early") return Policy::Early;
  if (name == "paper") return Policy::Paper;
  throw_invalid("policy: expected one of 'always', 'window', 'early', 'paper', got '" + name + "'");
}

std::string policy_name(Policy p) {
  switch (p) {
    case Policy::Always: return "always";
    case Policy::Window: return "window";
    case Policy::Early: return "early";
    case Policy::Paper: return "paper";
  }
  return "always";
}

Controller::Controller(int num_robots, ControllerOptions options)
    : n_robots_(num_robots), options_(options) {
  if (num_robots < 1) {
    std::ostringstream s;
    s << "num_robots: expected at least 1 robot, got " << num_robots;
    throw_invalid(s.str());
  }
  if (options.transition_cap < 1 || options.transition_cap > 20) {
    std::ostringstream s;
    s << "transition_cap: expected 1..20 (each step runs 2^cap solves at most), got "
      << options.transition_cap;
    throw_invalid(s.str());
  }
}

// ------------------------------------------------------------------ levels

int Controller::add_level(double damping, int index) {
  require_nonnegative(damping, "damping");
  const int p = num_levels();
  if (index < 0) index = p;
  if (index > p) {
    std::ostringstream s;
    s << "level: expected a new level index in 0.." << p << ", got " << index;
    throw_invalid(s.str());
  }
  levels_.insert(levels_.begin() + index, LevelInfo{damping});
  for (auto& en : entries_)
    if (en.level >= index) ++en.level;
  return index;
}

void Controller::check_level(int level, bool allow_end) const {
  const int p = num_levels();
  if (level < 0 || level > p || (!allow_end && level == p)) {
    std::ostringstream s;
    s << "level: priority level " << level << " does not exist (the stack has " << p
      << " level" << (p == 1 ? "" : "s") << ": 0.." << p - 1 << "; add one with add_level())";
    throw_invalid(s.str());
  }
}

void Controller::set_damping(int level, double damping) {
  check_level(level, false);
  require_nonnegative(damping, "damping");
  levels_[level].damping = damping;
}

double Controller::damping(int level) const {
  check_level(level, false);
  return levels_[level].damping;
}

// ------------------------------------------------------------------ stack edits

int Controller::find_index(const std::string& name) const {
  int found = -1;
  for (size_t i = 0; i < entries_.size(); ++i)
    if (entries_[i].name == name && !entries_[i].leaving) found = static_cast<int>(i);
  return found;
}

bool Controller::has_task(const std::string& name) const { return find_index(name) >= 0; }

std::vector<std::string> Controller::task_names() const {
  std::vector<std::string> out;
  for (const auto& en : entries_)
    if (!en.leaving) out.push_back(en.name);
  return out;
}

Controller::Entry& Controller::find(const std::string& name) {
  return const_cast<Entry&>(static_cast<const Controller*>(this)->find(name));
}

const Controller::Entry& Controller::find(const std::string& name) const {
  const int i = find_index(name);
  if (i < 0) {
    std::ostringstream s;
    s << "task '" << name << "' is not in the stack";
    const auto names = task_names();
    if (!names.empty()) {
      s << " (tasks: ";
      for (size_t k = 0; k < names.size(); ++k) s << (k ? ", " : "") << "'" << names[k] << "'";
      s << ")";
    }
    throw Error(ErrorKind::UnknownTask, s.str());
  }
  return entries_[static_cast<size_t>(i)];
}

void Controller::check_task(const TaskPtr& task, const std::string& name) const {
  if (!task) throw_invalid("task: expected a task, got None");
  task->check_team(n_robots_);
  if (has_task(name)) throw_invalid("task name '" + name + "' is already in the stack; give each task a unique name");
}

static void check_options(const Task& task, const TaskOptions& o) {
  require_nonnegative(o.duration, "duration");
  require_nonnegative(o.hysteresis, "hysteresis");
  if (is_trigger(o.policy) && task.dim() != 1)
    throw_invalid("policy: state triggers ('early', 'paper') need a 1-D distance task (obstacle, "
                  "pair_avoidance); task '" + task.name() + "' has dimension " + std::to_string(task.dim()));
  if (o.policy == Policy::Window && !(o.end > o.start)) {
    std::ostringstream s;
    s << "end: expected end > start = " << o.start << ", got " << o.end;
    throw_invalid(s.str());
  }
  if (!std::isnan(o.activation_distance)) require_nonnegative(o.activation_distance, "activation_distance");
}

static std::string default_name(const Task& task, size_t index) {
  if (!task.name().empty()) return task.name();
  std::ostringstream s;
  s << task.kind();
  for (int r : task.robots()) s << "_" << r;
  s << "#" << index;
  return s.str();
}

void Controller::add_task(TaskPtr task, int level, const TaskOptions& options) {
  if (started_) throw_invalid("add_task: the controller is running; use insert() to add a task while running");
  if (!task) throw_invalid("task: expected a task, got None");
  check_level(level, false);
  const std::string name = default_name(*task, entries_.size());
  check_task(task, name);
  check_options(*task, options);
  Entry en;
  en.task = std::move(task);
  en.name = name;
  en.opt = options;
  en.level = level;
  en.order = next_order_++;
  const bool on = options.policy == Policy::Always ||
                  (options.policy == Policy::Window && std::isinf(options.start) && options.start < 0);
  en.act = Activation(on ? 1.0 : 0.0);
  en.initial = en.act;
  en.started = on;
  if (on) en.activations = 1;
  entries_.push_back(std::move(en));
  layout();
}

int Controller::count_transitions() const {
  int c = 0;
  for (const auto& en : entries_)
    if (en.member) ++c;
  return c;
}

void Controller::insert(TaskPtr task, int level, double t, const TaskOptions& options, bool new_level) {
  require_finite(t, "t");
  if (!task) throw_invalid("task: expected a task, got None");
  check_level(level, new_level);
  const std::string name = default_name(*task, entries_.size());
  check_task(task, name);
  check_options(*task, options);
  if (!is_trigger(options.policy) && options.duration > 0 &&
      count_transitions() + 1 > options_.transition_cap) {
    std::ostringstream s;
    s << "insert '" << name << "': " << count_transitions() << " tasks are already in transition; the cap is "
      << options_.transition_cap << " (ControllerOptions.transition_cap)";
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  if (new_level) add_level(0.0, level);
  Entry en;
  en.task = std::move(task);
  en.name = name;
  en.opt = options;
  en.level = level;
  en.order = next_order_++;
  en.act = Activation(0.0);
  if (!is_trigger(options.policy)) {
    en.opt.policy = Policy::Always;
    en.act.ramp(t, 1.0, options.duration, options.shape);
    en.started = true;
    en.activations = 1;
  }
  en.initial = Activation(0.0);
  entries_.push_back(std::move(en));
  layout();
}

void Controller::remove(const std::string& name, double t, double duration, TransitionShape shape) {
  require_finite(t, "t");
  require_nonnegative(duration, "duration");
  Entry& en = find(name);
  if (duration > 0 && !en.member && count_transitions() + 1 > options_.transition_cap) {
    std::ostringstream s;
    s << "remove '" << name << "': " << count_transitions() << " tasks are already in transition; the cap is "
      << options_.transition_cap;
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  en.leaving = true;
  en.act.ramp(t, 0.0, duration, shape);
  ++en.deactivations;
  layout();
}

void Controller::swap(const std::string& a, const std::string& b, double t, double duration,
                      TransitionShape shape) {
  require_finite(t, "t");
  require_nonnegative(duration, "duration");
  if (a == b) throw_invalid("swap: expected two different tasks, got '" + a + "' twice");
  const int ia = find_index(a), ib = find_index(b);
  if (ia < 0) find(a);  // throws UnknownTask
  if (ib < 0) find(b);
  if (entries_[ia].level == entries_[ib].level)
    throw_invalid("swap: tasks '" + a + "' and '" + b + "' are on the same level (" +
                  std::to_string(entries_[ia].level) + "); nothing to swap");
  if (duration > 0 && count_transitions() + 2 > options_.transition_cap) {
    std::ostringstream s;
    s << "swap: " << count_transitions() << " tasks are already in transition and a swap adds 2; the cap is "
      << options_.transition_cap;
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  const int hi = entries_[ia].level < entries_[ib].level ? ia : ib;
  const int lo = hi == ia ? ib : ia;
  Entry copy = entries_[hi];
  const int below = entries_[lo].level + 1;
  Entry& old = entries_[hi];
  old.leaving = true;
  old.act.ramp(t, 0.0, duration, shape);
  ++old.deactivations;
  add_level(0.0, below);  // shifts levels >= below (not hi, lo)
  copy.level = below;
  copy.order = next_order_++;
  copy.leaving = false;
  const double target = copy.act.target();  // keep an inactive trigger task inactive
  copy.act = Activation(0.0);
  copy.act.ramp(t, target, duration, shape);
  copy.initial = Activation(0.0);
  entries_.push_back(std::move(copy));
  layout();
}

// ------------------------------------------------------------------ layout

void Controller::layout() {
  ++version_;
  int off_e = 0, off_J = 0;
  for (auto& en : entries_) {
    en.m = en.task->dim();
    en.k = en.task->num_robots(n_robots_);
    en.off_e = off_e;
    en.off_J = off_J;
    off_e += en.m;
    off_J += en.m * 2 * en.k;
  }
  grow(e_, off_e);
  grow(et_, off_e);
  grow(rate_, off_e);
  grow(des_, off_e);
  int mmax = 1;
  for (const auto& en : entries_) mmax = std::max(mmax, en.m);
  grow(jq_, mmax);
  grow(J_, off_J);
  sorted_.resize(entries_.size());
  for (size_t i = 0; i < entries_.size(); ++i) sorted_[i] = static_cast<int>(i);
  std::sort(sorted_.begin(), sorted_.end(), [&](int x, int y) {
    const Entry &a = entries_[x], &b = entries_[y];
    return a.level != b.level ? a.level < b.level : a.order < b.order;
  });
  diag_.levels.resize(levels_.size());
}

void Controller::reset() {
  entries_.erase(std::remove_if(entries_.begin(), entries_.end(), [](const Entry& e) { return e.leaving; }),
                 entries_.end());
  for (auto& en : entries_) {
    en.act = en.initial;
    en.started = en.initial.target() > 0.0;
    en.ended = false;
    en.trigger_on = false;
    en.activations = en.started ? 1 : 0;
    en.deactivations = 0;
  }
  started_ = false;
  last_t_ = -std::numeric_limits<double>::infinity();
  layout();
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

void Controller::update_activations(double t) {
  for (auto& en : entries_) {
    if (en.opt.policy == Policy::Window && !en.leaving) {
      if (!en.started && t >= en.opt.start) {
        en.act.ramp(en.opt.start, 1.0, en.opt.duration, en.opt.shape);
        en.started = true;
        ++en.activations;
      }
      if (en.started && !en.ended && t >= en.opt.end) {
        en.act.ramp(en.opt.end, 0.0, en.opt.duration, en.opt.shape);
        en.ended = true;
        ++en.deactivations;
      }
    }
    en.a = en.act.at(t);
  }
  // Entries that finished leaving are dropped.
  const size_t before = entries_.size();
  entries_.erase(std::remove_if(entries_.begin(), entries_.end(),
                                [&](const Entry& e) { return e.leaving && e.a == 0.0 && e.act.settled(t); }),
                 entries_.end());
  if (entries_.size() != before) layout();
}

// ė'_k(W) of an entry present in subset `mask` (its plain ė*_k when fully active).
void Controller::desired(const Entry& en, int mask, double* out) const {
  const double* rate = rate_.data() + en.off_e;
  if (!en.member) {
    std::copy(rate, rate + en.m, out);
    return;
  }
  // ė'_k = a ė_k + (1 − a) J_k S(W ∖ {k}); an early trigger asks for max(ė*_k, J_k S(W ∖ {k})).
  const double* other = sol_.data() + static_cast<size_t>(mask ^ (1 << en.bit)) * (2 * n_robots_);
  task_J_times(en, other, out);
  for (int i = 0; i < en.m; ++i) {
    const double d = en.opt.policy == Policy::Early ? std::max(rate[i], out[i]) : rate[i];
    out[i] = en.a * d + (1.0 - en.a) * out[i];
  }
}

void Controller::solve_subset(int mask, double* out) {
  const int n = 2 * n_robots_;
  std::fill(out, out + n, 0.0);
  const bool full = mask == (1 << members_.size()) - 1;
  auto present = [mask](const Entry& en) {
    return en.a > 0.0 && (!en.member || ((mask >> en.bit) & 1));
  };
  const double* Z = nullptr;
  int r = n;
  size_t s = 0;
  for (int l = 0; l < num_levels(); ++l) {
    const size_t s0 = s;
    int m = 0;
    for (; s < sorted_.size() && entries_[sorted_[s]].level == l; ++s)
      if (present(entries_[sorted_[s]])) m += entries_[sorted_[s]].m;
    if (full) diag_.levels[l] = LevelReport{m, 0, 0.0};
    if (m == 0) continue;
    const int key = mask & ((1 << level_prefix_[l]) - 1);
    const size_t node = static_cast<size_t>(node_offset_[l] + key);
    LevelFactor& F = factors_[node];
    if (!factored_[node]) {
      // Assemble the level's rows (m x n, column-major) from the entries' local Jacobians.
      grow(Jlevel_, static_cast<size_t>(m) * n);
      double* J = Jlevel_.data();
      std::fill(J, J + static_cast<size_t>(m) * n, 0.0);
      int row = 0;
      for (size_t i = s0; i < s; ++i) {
        const Entry& en = entries_[sorted_[i]];
        if (!present(en)) continue;
        const double* Je = J_.data() + en.off_J;
        for (int j = 0; j < 2 * en.k; ++j) {
          const int col = 2 * en.task->robot(j / 2) + j % 2;
          for (int ii = 0; ii < en.m; ++ii)
            J[row + ii + static_cast<size_t>(col) * m] = Je[ii + static_cast<size_t>(j) * en.m];
        }
        row += en.m;
      }
      F.factor(Z, r, J, m, m, n, levels_[l].damping, options_.solver);
      factored_[node] = 1;
      ++diag_.factorizations;
    }
    if (full) diag_.levels[l].rank = F.rank();
    if (F.rank() > 0 || full) {
      // rhs = ė'_l − J_l q̇ (q̇: the solution of the levels above)
      grow(rhs_, m);
      int row = 0;
      for (size_t i = s0; i < s; ++i) {
        const Entry& en = entries_[sorted_[i]];
        if (!present(en)) continue;
        double* b = rhs_.data() + row;
        desired(en, mask, b);
        if (full) std::copy(b, b + en.m, des_.data() + en.off_e);
        task_J_times(en, out, jq_.data());
        for (int ii = 0; ii < en.m; ++ii) b[ii] -= jq_[ii];
        row += en.m;
      }
      if (F.rank() > 0) F.solve(rhs_.data(), out);
    }
    Z = F.null_basis();
    r = F.nullity();
  }
}

void Controller::update_triggers(double t) {
  const int n = 2 * n_robots_;
  const int full = (1 << members_.size()) - 1;
  for (auto& en : entries_) {
    if (!is_trigger(en.opt.policy) || en.leaving || en.m != 1) continue;
    // J_k S(T ∖ {k}): what the rest of the stack does along the task.
    const double* rest_sol = sol_.data() + static_cast<size_t>(en.member ? full ^ (1 << en.bit) : full) * n;
    double rest;
    task_J_times(en, rest_sol, &rest);
    const double e = e_[en.off_e], bound = rate_[en.off_e];
    bool on = en.trigger_on;
    if (en.opt.policy == Policy::Early) {
      const double margin = std::isnan(en.opt.activation_distance)
                                ? 0.2
                                : en.opt.activation_distance - safety_distance_of(*en.task);
      if (!on && e < margin && rest < bound) on = true;
      else if (on && rest >= bound + en.opt.hysteresis) on = false;
    } else {  // Paper: on inside d_s while the rest drives inwards; off once it no longer does
      if (!on && e < 0.0 && rest < 0.0) on = true;
      else if (on && rest >= en.opt.hysteresis) on = false;
    }
    if (on != en.trigger_on) {
      en.trigger_on = on;
      en.act.ramp(t, on ? 1.0 : 0.0, en.opt.duration, en.opt.shape);
      ++(on ? en.activations : en.deactivations);
    }
  }
}

void Controller::step(double t, const double* q, double* qdot) {
  require_finite(t, "t");
  const int n = 2 * n_robots_;
  for (int i = 0; i < n; ++i)
    if (!std::isfinite(q[i])) {
      std::ostringstream s;
      s << "positions: expected finite values, got " << q[i] << " for robot " << i / 2;
      throw_invalid(s.str());
    }
  started_ = true;
  last_t_ = t;
  update_activations(t);

  // Evaluate every task (triggers need the inactive ones too).
  for (auto& en : entries_) {
    en.task->evaluate(q, n_robots_, t, e_.data() + en.off_e, J_.data() + en.off_J, et_.data() + en.off_e);
    en.alpha = en.opt.gain.alpha(t);
    for (int i = 0; i < en.m; ++i)
      rate_[en.off_e + i] = -en.alpha * e_[en.off_e + i] - et_[en.off_e + i];
  }

  // U: tasks in transition and active state triggers, by priority.
  members_.clear();
  bool has_active = false;
  for (int idx : sorted_) {
    Entry& en = entries_[idx];
    en.member = (en.a > 0.0 && en.a < 1.0) || (is_trigger(en.opt.policy) && en.a > 0.0);
    en.bit = -1;
    if (en.member) {
      en.bit = static_cast<int>(members_.size());
      members_.push_back(idx);
    } else if (en.a > 0.0) {
      has_active = true;
    }
  }
  const int u = static_cast<int>(members_.size());
  if (u > options_.transition_cap) {
    std::ostringstream s;
    s << "step at t = " << t << ": " << u << " tasks are in transition (or active triggers) at once; the cap is "
      << options_.transition_cap << " (ControllerOptions.transition_cap)";
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  const int p = num_levels();
  level_prefix_.resize(p);
  node_offset_.resize(p);
  {
    size_t s = 0;
    int count = 0, offset = 0;
    for (int l = 0; l < p; ++l) {
      for (; s < sorted_.size() && entries_[sorted_[s]].level == l; ++s)
        if (entries_[sorted_[s]].member) ++count;
      level_prefix_[l] = count;
      node_offset_[l] = offset;
      offset += 1 << count;
    }
    if (factors_.size() < static_cast<size_t>(offset)) factors_.resize(offset);
    factored_.assign(offset, 0);
  }
  const int subsets = 1 << u;
  grow(sol_, static_cast<size_t>(subsets) * n);
  if (static_cast<int>(masks_.size()) != subsets) {
    masks_.clear();
    for (int c = 0; c <= u; ++c)
      for (int mask = 0; mask < subsets; ++mask)
        if (__builtin_popcount(static_cast<unsigned>(mask)) == c) masks_.push_back(mask);
  }
  diag_.factorizations = 0;
  diag_.solve_count = 0;
  for (int mask : masks_) {
    double* out = sol_.data() + static_cast<size_t>(mask) * n;
    if (mask == 0 && !has_active) {
      std::fill(out, out + n, 0.0);
      if (u == 0) diag_.levels.assign(levels_.size(), LevelReport{});
      continue;
    }
    solve_subset(mask, out);
    ++diag_.solve_count;
  }
  const double* full = sol_.data() + static_cast<size_t>(subsets - 1) * n;
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(full[i])) {
      std::ostringstream s;
      s << "step at t = " << t << ": the solution is not finite (robot " << i / 2
        << "); add damping to the levels with singular tasks";
      throw Error(ErrorKind::Numerical, s.str());
    }
    qdot[i] = full[i];
  }
  // Residuals of the full solve against the desired values it used.
  {
    size_t s = 0;
    for (int l = 0; l < p; ++l) {
      double r2 = 0.0;
      for (; s < sorted_.size() && entries_[sorted_[s]].level == l; ++s) {
        const Entry& en = entries_[sorted_[s]];
        if (!(en.a > 0.0)) continue;
        task_J_times(en, full, jq_.data());
        for (int i = 0; i < en.m; ++i) {
          const double d = jq_[i] - des_[en.off_e + i];
          r2 += d * d;
        }
      }
      diag_.levels[l].residual = std::sqrt(r2);
    }
  }
  update_triggers(t);
  diag_.t = t;
  diag_.n_transition = u;
  diag_.restricted_solves = subsets - 1;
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
  std::vector<EntryStatus> out;
  out.reserve(entries_.size());
  for (int idx : sorted_) {
    const Entry& en = entries_[idx];
    EntryStatus st;
    st.name = en.name;
    st.kind = en.task->kind();
    st.level = en.level;
    st.activation = en.a;
    st.alpha = en.alpha;
    double e2 = 0.0;
    for (int i = 0; i < en.m; ++i) e2 += e_[en.off_e + i] * e_[en.off_e + i];
    st.error_norm = std::sqrt(e2);
    st.in_transition = en.a > 0.0 && en.a < 1.0;
    st.leaving = en.leaving;
    st.activations = en.activations;
    st.deactivations = en.deactivations;
    out.push_back(st);
  }
  return out;
}

Eigen::VectorXd Controller::error(const std::string& name) const {
  const Entry& en = find(name);
  return Eigen::Map<const Eigen::VectorXd>(e_.data() + en.off_e, en.m);
}

}  // namespace teamstack
