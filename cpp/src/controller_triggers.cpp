// Controller: activation policies (windows, giving way) and state triggers.
#include <algorithm>
#include <cmath>
#include <sstream>

#include "controller_internal.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::is_trigger;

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

void Controller::update_activations(double t) {
  for (auto& en : entries_) {
    if (!en.leaving && !is_trigger(en.opt.policy)) {
      // A time window, and giving way to state triggers, decide the target activation.
      double target = 1.0, anchor = t;
      if (en.opt.policy == Policy::Window) {
        if (t < en.opt.start) {
          target = 0.0;
        } else if (t >= en.opt.end) {
          target = 0.0;
          if (!en.ended) anchor = std::max(en.opt.end, last_t_), en.ended = true;
        } else if (!en.started) {
          anchor = std::max(en.opt.start, last_t_);
          en.started = true;
        }
      }
      bool yielded = false;
      for (int y : en.yield_idx) yielded = yielded || entries_[static_cast<size_t>(y)].trigger_on;
      en.yielded = yielded;
      if (yielded) target = 0.0;
      if (target != en.act.target()) {
        en.act.ramp(anchor, target, en.opt.duration, en.opt.shape);
        ++(target > 0.0 ? en.activations : en.deactivations);
        if (target > 0.0 && en.rejoining && en.opt.rejoin_time) {
          const Gain& g = en.opt.gain;
          const double tf = anchor + *en.opt.rejoin_time;
          if (!(tf > anchor)) {
            std::ostringstream s;
            s << "task '" << en.name << "': rejoin_time = " << *en.opt.rejoin_time << " s is lost in rounding at t = "
              << anchor << " s (the rejoin window would be empty); use a longer rejoin_time";
            throw Error(ErrorKind::Numerical, s.str());
          }
          en.opt.gain = Gain::tbg(anchor, tf, g.is_tbg() ? g.alpha0() : defaults::alpha0,
                                  g.is_tbg() ? g.delta() : defaults::delta);
        }
        en.rejoining = target == 0.0 && yielded;
      }
    }
    en.a = en.act.at(t);
  }
  // Entries that finished leaving are dropped, and so is a level they leave empty (after a
  // swap or a removal no empty level stays behind; levels below move up by one).
  const auto done = [&](const Entry& e) { return e.leaving && e.a == 0.0 && e.act.settled(t); };
  if (std::any_of(entries_.begin(), entries_.end(), done)) {  // rare: the counts below allocate
    std::vector<int> had(levels_.size(), 0), now(levels_.size(), 0);
    for (const auto& en : entries_) ++had[static_cast<size_t>(en.level)];
    entries_.erase(std::remove_if(entries_.begin(), entries_.end(), done), entries_.end());
    for (const auto& en : entries_) ++now[static_cast<size_t>(en.level)];
    for (int l = static_cast<int>(levels_.size()) - 1; l >= 0; --l) {
      if (had[static_cast<size_t>(l)] == 0 || now[static_cast<size_t>(l)] > 0) continue;
      levels_.erase(levels_.begin() + l);
      for (auto& en : entries_)
        if (en.level > l) --en.level;
    }
    layout();  // offsets are used right after
  }
}

void Controller::update_triggers(double t, const double* qdot) {
  for (auto& en : entries_) {
    if (!is_trigger(en.opt.policy) || en.leaving || en.m != 1) continue;
    // J_k S(T ∖ {k}): what the rest of the stack does along the task. A task that is not
    // in U is absent from T: the full solution is S(T ∖ {k}).
    double rest;
    if (en.member) {
      const Group& g = groups_[static_cast<size_t>(en.group)];
      const int full = (1 << g.members.size()) - 1;
      task_J_local(en, g.sol.data() + static_cast<size_t>(full ^ (1 << en.bit)) * g.n, &rest);
    } else {
      task_J_times(en, qdot, &rest);
    }
    const double e = e_[en.off_e], bound = rate_[en.off_e];
    bool on = en.trigger_on;
    if (en.opt.policy == Policy::Early) {
      const double margin = !en.opt.activation_distance
                                ? defaults::early_margin
                                : *en.opt.activation_distance - en.task->safety_distance();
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

}  // namespace teamstack
