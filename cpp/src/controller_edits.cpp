// Controller: the stack (levels, tasks) and its edits (insert, remove, swap), and its layout.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "controller_internal.hpp"
#include "teamstack/tasks.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::grow;
using controller_detail::is_trigger;

// ------------------------------------------------------------------ re-entrancy

// A task callback runs inside step(), which holds offsets into the stack's buffers and
// iterates over its entries: an edit from there would invalidate them (use after free).
void Controller::refuse_in_step(const char* what) const {
  if (!in_step_) return;
  std::ostringstream s;
  s << what << ": not allowed from inside a step (a task callback called it while the controller was "
    << "using its stack); edit the stack between steps, after step() has returned";
  throw_invalid(s.str());
}

// ------------------------------------------------------------------ levels

int Controller::add_level(double damping) {
  refuse_in_step("add_level");
  return insert_level(damping, num_levels()) + 1;
}

int Controller::add_level(double damping, int level) {
  refuse_in_step("add_level");
  const int index = level_index(level, true);
  insert_level(damping, index);
  return level;
}

int Controller::insert_level(double damping, int index) {
  require_nonnegative(damping, "damping");
  levels_.insert(levels_.begin() + index, LevelInfo{damping});
  for (auto& en : entries_)
    if (en.level >= index) ++en.level;
  dirty_ = true;
  return index;
}

int Controller::level_index(int level, bool allow_end) const {
  const int p = num_levels();
  if (level < 1) {
    std::ostringstream s;
    s << "level: priority levels are numbered from 1 (level 1 = highest priority), got " << level;
    throw_invalid(s.str());
  }
  const int last = allow_end ? p + 1 : p;
  if (level > last) {
    std::ostringstream s;
    if (allow_end)
      s << "level: expected a new level number in 1.." << last << ", got " << level;
    else
      s << "level: priority level " << level << " does not exist (the stack has " << p << " level"
        << (p == 1 ? "" : "s") << (p > 0 ? ", numbered 1.." + std::to_string(p) : std::string()) 
        << "; add one with add_level())";
    throw_invalid(s.str());
  }
  return level - 1;
}

void Controller::set_damping(int level, double damping) {
  refuse_in_step("set_damping");
  const int l = level_index(level, false);
  require_nonnegative(damping, "damping");
  levels_[l].damping = damping;
}

double Controller::damping(int level) const { return levels_[level_index(level, false)].damping; }

// ------------------------------------------------------------------ stack edits

int Controller::find_index(const std::string& name) const {
  int found = -1;
  for (size_t i = 0; i < entries_.size(); ++i)
    if (entries_[i].name == name && !entries_[i].leaving) found = static_cast<int>(i);
  return found;
}

bool Controller::has_task(const std::string& name) const { return names_.count(name) > 0; }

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
  if (std::isnan(o.start) || std::isnan(o.end))
    throw_invalid(std::string(std::isnan(o.start) ? "start" : "end") +
                  ": expected a time [s] (or none for an open window), got nan");
  // Unset optional values mean "default"; a set one is checked like any other value (a NaN
  // is refused, never read as "unset").
  if (o.activation_distance) {
    const double d = *o.activation_distance;
    require_nonnegative(d, "activation_distance");
    if (is_trigger(o.policy)) {
      const double ds = task.safety_distance();
      const bool early = o.policy == Policy::Early;
      if (early ? !(d > ds) : !(d >= ds)) {
        std::ostringstream s;
        s << "activation_distance: expected activation_distance " << (early ? ">" : ">=") << " safety_distance = "
          << ds << " m for the " << policy_name(o.policy) << " policy of task '" << task.name() << "', got " << d;
        throw_invalid(s.str());
      }
    }
  }
  if (o.rejoin_time) {
    require_positive(*o.rejoin_time, "rejoin_time");
    // the rejoin window is a TBG over [t, t + rejoin_time]: it must be one (finite α)
    const Gain& g = o.gain;
    try {
      (void)Gain::tbg(0.0, *o.rejoin_time, g.is_tbg() ? g.alpha0() : defaults::alpha0,
                      g.is_tbg() ? g.delta() : defaults::delta);
    } catch (const Error& e) {
      throw_invalid(std::string("rejoin_time: the window of the gain after rejoining is not valid (") + e.what() +
                    ")");
    }
  }
  if (o.barrier) {
    if (!(o.gamma > 0.0) || !std::isfinite(o.gamma)) {
      std::ostringstream s;
      s << "gamma: expected a barrier rate > 0 [1/s], got " << o.gamma;
      throw_invalid(s.str());
    }
    if (is_trigger(o.policy))
      throw_invalid("barrier: task '" + task.name() + "' is a barrier (always present, never switched); "
                    "it takes no state trigger ('early', 'paper')");
  }
}

TaskOptions normalized(TaskOptions o) {
  if (o.policy == Policy::Always && (std::isfinite(o.start) || std::isfinite(o.end))) o.policy = Policy::Window;
  o.duration = effective_duration(o.shape, o.duration);
  return o;
}

static std::string default_name(const Task& task, size_t index) {
  if (!task.name().empty()) return task.name();
  std::ostringstream s;
  s << task.kind();
  for (int r : task.robots()) s << "_" << r;
  s << "#" << index;
  return s.str();
}

void Controller::add_task(TaskPtr task, int level, const TaskOptions& given) {
  refuse_in_step("add_task");
  const TaskOptions options = normalized(given);
  if (started_) throw_invalid("add_task: the controller is running; use insert() to add a task while running");
  if (!task) throw_invalid("task: expected a task, got None");
  const int l = level_index(level, false);
  const std::string name = default_name(*task, entries_.size());
  check_task(task, name);
  check_options(*task, options);
  check_yields(name, options);
  const bool on = options.policy == Policy::Always ||
                  (options.policy == Policy::Window && std::isinf(options.start) && options.start < 0);
  Entry& en = push_entry(std::move(task), name, options, l);
  en.act = Activation(on ? 1.0 : 0.0);
  en.initial = en.act;
  en.started = on;
  if (on) en.activations = 1;
}

Controller::Entry& Controller::push_entry(TaskPtr task, const std::string& name, const TaskOptions& options,
                                          int level) {
  if (dynamic_cast<const PairAvoidanceSetTask*>(task.get()) && !options.barrier)
    throw_invalid("task '" + name + "': a pair-avoidance set (one task over every pair of its robots) is solved in "
                  "barrier form only: give it a barrier (barrier=gamma)");
  Entry en;
  en.task = std::move(task);
  en.name = name;
  en.opt = options;
  en.level = level;
  en.order = next_order_++;
  entries_.push_back(std::move(en));
  names_.insert(name);
  dirty_ = true;
  return entries_.back();
}

void Controller::check_yields(const std::string& name, const TaskOptions& o) const {
  for (const auto& y : o.yield_to) {
    const int i = find_index(y);
    if (i < 0) {
      std::ostringstream s;
      s << "yield_to: task '" << name << "' gives way to '" << y << "', which is not in the stack "
        << "(add the trigger task first)";
      throw Error(ErrorKind::UnknownTask, s.str());
    }
    if (!is_trigger(entries_[static_cast<size_t>(i)].opt.policy))
      throw_invalid("yield_to: '" + y + "' is not a state-triggered task (policy 'early' or 'paper')");
  }
  if (!o.yield_to.empty() && is_trigger(o.policy))
    throw_invalid("yield_to: a state-triggered task cannot itself give way to triggers");
}

bool Controller::in_transition(const Entry& en, double t) {
  // in U at time t: ramping, or an active state trigger
  const double a = en.act.at(t);
  return (a > 0.0 && a < 1.0) || a != en.act.target() || (is_trigger(en.opt.policy) && a > 0.0);
}

int Controller::count_transitions(double t) const {
  int c = 0;
  for (const auto& en : entries_) c += in_transition(en, t);
  return c;
}

void Controller::insert(TaskPtr task, int level, double t, const TaskOptions& given, bool new_level) {
  refuse_in_step("insert");
  const TaskOptions options = normalized(given);
  require_finite(t, "t");
  if (!task) throw_invalid("task: expected a task, got None");
  const int l = level_index(level, new_level);
  const std::string name = default_name(*task, entries_.size());
  check_task(task, name);
  check_options(*task, options);
  if (!is_trigger(options.policy) && options.duration > 0 &&
      count_transitions(t) + 1 > options_.transition_cap) {
    std::ostringstream s;
    s << "insert '" << name << "': " << count_transitions(t) << " tasks are already in transition; the cap is "
      << options_.transition_cap << " (ControllerOptions.transition_cap)";
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  check_yields(name, options);
  if (new_level) insert_level(0.0, l);
  Entry& en = push_entry(std::move(task), name, options, l);
  en.act = Activation(0.0);
  if (!is_trigger(options.policy)) {
    en.opt.policy = Policy::Always;
    en.act.ramp(t, 1.0, options.duration, options.shape);
    en.started = true;
    en.activations = 1;
  }
  en.initial = Activation(0.0);
}

void Controller::remove(const std::string& name, double t, double duration, TransitionShape shape) {
  refuse_in_step("remove");
  require_finite(t, "t");
  require_nonnegative(duration, "duration");
  duration = effective_duration(shape, duration);
  Entry& en = find(name);
  if (duration > 0 && !in_transition(en, t) && count_transitions(t) + 1 > options_.transition_cap) {
    std::ostringstream s;
    s << "remove '" << name << "': " << count_transitions(t) << " tasks are already in transition; the cap is "
      << options_.transition_cap;
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  en.leaving = true;
  names_.erase(name);
  en.act.ramp(t, 0.0, duration, shape);
  ++en.deactivations;
  dirty_ = true;
}

void Controller::swap(const std::string& a, const std::string& b, double t, double duration,
                      TransitionShape shape) {
  refuse_in_step("swap");
  require_finite(t, "t");
  require_nonnegative(duration, "duration");
  duration = effective_duration(shape, duration);
  if (a == b) throw_invalid("swap: expected two different tasks, got '" + a + "' twice");
  const int ia = find_index(a), ib = find_index(b);
  if (ia < 0) find(a);  // throws UnknownTask
  if (ib < 0) find(b);
  if (entries_[ia].level == entries_[ib].level)
    throw_invalid("swap: tasks '" + a + "' and '" + b + "' are on the same level (" +
                  std::to_string(entries_[ia].level + 1) + "); nothing to swap");
  if (duration > 0 && count_transitions(t) + 2 > options_.transition_cap) {
    std::ostringstream s;
    s << "swap: " << count_transitions(t) << " tasks are already in transition and a swap adds 2; the cap is "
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
  insert_level(0.0, below);  // shifts levels >= below (not hi, lo)
  copy.level = below;
  copy.order = next_order_++;
  copy.leaving = false;
  const double target = copy.act.target();  // keep an inactive trigger task inactive
  copy.act = Activation(0.0);
  copy.act.ramp(t, target, duration, shape);
  copy.initial = Activation(0.0);
  entries_.push_back(std::move(copy));
  dirty_ = true;
}

// ------------------------------------------------------------------ layout

void Controller::ensure_layout() const {
  if (dirty_) const_cast<Controller*>(this)->layout();
}

void Controller::layout() {
  dirty_ = false;
  ++version_;
  int off_e = 0, off_J = 0;
  any_barrier_ = any_pairs_ = false;
  for (auto& en : entries_) {
    en.m = en.task->dim();
    en.k = en.task->num_robots(n_robots_);
    en.pairs = dynamic_cast<const PairAvoidanceSetTask*>(en.task.get());
    any_pairs_ = any_pairs_ || en.pairs;
    any_barrier_ = any_barrier_ || (en.opt.barrier && !en.pairs);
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
  for (auto& en : entries_) {
    en.yield_idx.clear();
    for (const auto& name : en.opt.yield_to) {
      const int i = find_index(name);
      if (i >= 0) en.yield_idx.push_back(i);
    }
  }
  sorted_.resize(entries_.size());
  for (size_t i = 0; i < entries_.size(); ++i) sorted_[i] = static_cast<int>(i);
  std::sort(sorted_.begin(), sorted_.end(), [&](int x, int y) {
    const Entry &a = entries_[x], &b = entries_[y];
    return a.level != b.level ? a.level < b.level : a.order < b.order;
  });
  diag_.levels.resize(levels_.size());
}

void Controller::clear_tasks() {
  refuse_in_step("clear_tasks");
  entries_.clear();
  names_.clear();
  dirty_ = true;
}

void Controller::reset() {
  refuse_in_step("reset");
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
  have_prev_ = false;
  for (auto& c : csolve_) c.solver.reset_warm_start();
  dirty_ = true;
}

}  // namespace teamstack
