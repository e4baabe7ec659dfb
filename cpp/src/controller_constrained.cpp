// Controller: the constrained path. A group with limits or barrier rows is solved as one
// lexicographic problem (HierarchySolver with bounded levels, docs/design.md#limits):
//   level L1: speed and wheel rows of its robots (always feasible: q̇ = 0 satisfies them),
//   level L2: acceleration rows |q̇ − q̇_prev| ≤ a_max Δt (least violation if they conflict),
//   then the controller's levels, each mixing equality rows (ė'_k) and barrier rows
//   J q̇ ≥ −γ e − ∂e/∂t (their bound ramped while they are inserted or removed).
#include <algorithm>
#include <cmath>
#include <limits>

#include "controller_internal.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::grow;

// A barrier row i is left out when −(its bound) is at least the largest |J_i q̇| the speed
// limits allow, Σ_j ‖J_i,j‖ s_j over its robots: every q̇ that satisfies the limits satisfies
// it, so the lexicographic solution does not change. Only fully active barriers are dropped.
void Controller::drop_barriers() {
  int dropped = 0;
  for (auto& en : entries_) {
    en.dropped = false;
    if (!en.opt.barrier || !drop_barriers_ || !(en.a >= 1.0) || en.leaving || en.pairs) continue;
    bool all = true;
    const double* J = J_.data() + en.off_J;
    for (int i = 0; i < en.m && all; ++i) {
      double reach = 0.0;
      for (int j = 0; j < en.k && std::isfinite(reach); ++j) {
        const double jx = J[i + static_cast<size_t>(2 * j) * en.m], jy = J[i + static_cast<size_t>(2 * j + 1) * en.m];
        const double norm = std::hypot(jx, jy);
        if (norm > 0.0) reach += norm * speed_bound_of(en.task->robot(j));
      }
      const double lower = rate_[en.off_e + i];
      all = std::isfinite(reach) && lower <= -reach * (1.0 + 1e-9) - 1e-12;
    }
    if (all) {
      en.dropped = true;
      dropped += en.m;
    }
  }
  diag_.dropped_barrier_rows = dropped + pair_dropped_;
}

bool Controller::limit_pass(int r, int pass, RobotLimits& l, const RobotParams*& model, const double*& prev) const {
  const auto ri = static_cast<size_t>(r);
  model = nullptr;
  prev = nullptr;
  if (!limited_[ri]) return false;
  l = limits_[ri];
  if (pass == 0) {
    l.max_acceleration = std::numeric_limits<double>::infinity();
    if (has_model_[ri]) model = &models_[ri];
    return true;
  }
  if (!(have_prev_ && step_dt_ > 0.0 && std::isfinite(l.max_acceleration))) return false;
  l.max_speed = std::numeric_limits<double>::infinity();
  l.wheels = false;
  prev = prev_qdot_.data() + 2 * r;
  return true;
}

int Controller::limit_pass_capacity(int r, int pass) const {
  RobotLimits l;
  const RobotParams* model;
  const double* prev;
  return limit_pass(r, pass, l, model, prev) ? max_limit_rows(l) : 0;
}

int Controller::limit_pass_rows(int r, int pass, std::vector<double>& a, std::vector<double>& lo,
                                std::vector<double>& hi) const {
  RobotLimits l;
  const RobotParams* model;
  const double* prev;
  if (!limit_pass(r, pass, l, model, prev)) return 0;
  const int cap = max_limit_rows(l);
  grow(a, 2 * static_cast<size_t>(cap));
  grow(lo, static_cast<size_t>(cap));
  grow(hi, static_cast<size_t>(cap));
  return limit_rows(l, model, theta_[static_cast<size_t>(r)], prev, step_dt_, a.data(), lo.data(), hi.data());
}

static void add_report(LevelReport& into, const LevelReport& r) {
  into.rows += r.rows;
  into.rank += r.rank;
  into.residual = std::hypot(into.residual, r.residual);
  into.slack_norm = std::hypot(into.slack_norm, r.slack_norm);
  into.iterations += r.iterations;
  into.hit_cap = into.hit_cap || r.hit_cap;
}

void Controller::solve_subset_constrained(Group& g, int gi, int mask, double* out) {
  if (csolve_.size() <= static_cast<size_t>(gi)) csolve_.resize(static_cast<size_t>(gi) + 1);
  Constrained& C = csolve_[static_cast<size_t>(gi)];
  const int n = g.n;
  const bool full = mask == (1 << g.members.size()) - 1;
  if (g.members.empty() && fast_constrained_ && solve_fast(g, gi, out)) return;
  auto present = [mask](const Entry& en) { return !en.member || ((mask >> en.bit) & 1); };
  std::vector<Level>& L = C.levels;
  std::vector<int> origin;  // per level of L: −1, −2 the limit levels, else the controller level
  size_t used = 0;
  auto next_level = [&](int rows, bool bounded) -> Level& {
    if (L.size() <= used) L.emplace_back();
    Level& lv = L[used++];
    lv.jacobian.setZero(rows, n);
    lv.damping = 0.0;
    if (bounded) {
      lv.rate.resize(0);
      lv.lower.resize(rows);
      lv.upper.resize(rows);
    } else {
      lv.rate.resize(rows);
      lv.lower.resize(0);
      lv.upper.resize(0);
    }
    return lv;
  };

  // ---- limits: speed and wheel rows (level L1), acceleration rows (level L2)
  for (int pass = 0; pass < 2; ++pass) {
    int rows = 0;
    for (size_t lr = 0; lr < g.robots.size(); ++lr) rows += limit_pass_capacity(g.robots[lr], pass);
    if (rows == 0) continue;
    Level& lv = next_level(rows, true);
    int row = 0;
    for (size_t lr = 0; lr < g.robots.size(); ++lr) {
      const int k = limit_pass_rows(g.robots[lr], pass, lim_a_, lim_lo_, lim_hi_);
      for (int i = 0; i < k; ++i, ++row) {
        lv.jacobian(row, 2 * static_cast<int>(lr)) = lim_a_[2 * static_cast<size_t>(i)];
        lv.jacobian(row, 2 * static_cast<int>(lr) + 1) = lim_a_[2 * static_cast<size_t>(i) + 1];
        lv.lower[row] = lim_lo_[static_cast<size_t>(i)];
        lv.upper[row] = lim_hi_[static_cast<size_t>(i)];
      }
    }
    if (row == 0) {
      --used;
      continue;
    }
    lv.jacobian.conservativeResize(row, n);
    lv.lower.conservativeResize(row);
    lv.upper.conservativeResize(row);
    origin.push_back(-1 - pass);
  }

  // ---- the controller's levels (with the group's pair-set rows, sorted by level)
  size_t s = 0;
  const size_t ne = g.entries.size();
  int barrier_rows = 0;
  int pk = g.prow_begin;
  for (int l = 0; l < num_levels() && (s < ne || pk < g.prow_end); ++l) {
    const size_t s0 = s;
    const int pk0 = pk;
    int m = 0;
    bool bounded = false;
    for (; s < ne && entries_[g.entries[s]].level == l; ++s) {
      const Entry& en = entries_[g.entries[s]];
      if (!present(en)) continue;
      m += en.m;
      bounded = bounded || en.opt.barrier;
    }
    for (; pk < g.prow_end && prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(pk)])].level == l; ++pk) {
      ++m;
      bounded = true;
    }
    if (m == 0) continue;
    Level& lv = next_level(m, bounded);
    lv.damping = levels_[l].damping;
    grow(rhs_, m);
    int row = 0;
    for (size_t i = s0; i < s; ++i) {
      const Entry& en = entries_[g.entries[i]];
      if (!present(en)) continue;
      const double* Je = J_.data() + en.off_J;
      for (int j = 0; j < 2 * en.k; ++j) {
        const int col = 2 * local_of_[static_cast<size_t>(en.task->robot(j / 2))] + j % 2;
        for (int ii = 0; ii < en.m; ++ii) lv.jacobian(row + ii, col) = Je[ii + static_cast<size_t>(j) * en.m];
      }
      double* b = rhs_.data() + row;
      desired(g, en, mask, b);
      if (full) std::copy(b, b + en.m, des_.data() + en.off_e);
      for (int ii = 0; ii < en.m; ++ii) {
        if (bounded) {
          lv.lower[row + ii] = b[ii];
          lv.upper[row + ii] = en.opt.barrier ? std::numeric_limits<double>::infinity() : b[ii];
        } else {
          lv.rate[row + ii] = b[ii];
        }
      }
      if (en.opt.barrier) barrier_rows += en.m;
      row += en.m;
    }
    for (int k = pk0; k < pk; ++k, ++row) {
      const PairRow& pr = prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(k)])];
      const int a = local_of_[static_cast<size_t>(pr.a)], b = local_of_[static_cast<size_t>(pr.b)];
      lv.jacobian(row, 2 * a) = pr.ux;
      lv.jacobian(row, 2 * a + 1) = pr.uy;
      lv.jacobian(row, 2 * b) = -pr.ux;
      lv.jacobian(row, 2 * b + 1) = -pr.uy;
      lv.lower[row] = pr.lower;
      lv.upper[row] = std::numeric_limits<double>::infinity();
      ++barrier_rows;
    }
    origin.push_back(l);
  }

  std::fill(out, out + n, 0.0);
  if (used == 0) return;  // nothing to satisfy: the minimum-norm q̇ is 0
  L.resize(used);
  // warm start only between solves of the same shape (rows per level)
  std::vector<int> sig;
  sig.reserve(2 * used);
  for (size_t k = 0; k < used; ++k) {
    sig.push_back(origin[k]);
    sig.push_back(static_cast<int>(L[k].jacobian.rows()));
  }
  if (full && sig != C.signature) {
    C.solver.reset_warm_start();
    C.signature = sig;
  }
  C.solver.set_options(options_.solver);
  C.result.qdot.resize(n);
  C.result.levels.resize(used);
  C.solver.solve_unchecked(L, C.result);
  for (int i = 0; i < n; ++i) out[i] = C.result.qdot[i];
  if (full) {
    diag_.barrier_rows += barrier_rows;
    for (size_t k = 0; k < used; ++k) {
      const LevelReport& r = C.result.levels[k];
      if (r.hit_cap) ++diag_.capped_levels;
      if (origin[k] < 0) {
        add_report(diag_.limit_levels[-1 - origin[k]], r);
      } else {
        LevelReport& d = diag_.levels[static_cast<size_t>(origin[k])];
        d.rows += r.rows;
        d.rank += r.rank;
        d.slack_norm = std::hypot(d.slack_norm, r.slack_norm);
        d.iterations += r.iterations;
        d.hit_cap = d.hit_cap || r.hit_cap;
      }
    }
  }
}

}  // namespace teamstack
