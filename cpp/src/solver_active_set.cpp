// HierarchySolver, lexicographic path: levels with bounds (docs/design.md#inequalities).
//
// Level k minimizes ½‖w_k‖² + ½λ_k²‖q̇ − q̇_{k−1}‖² over q̇ = q̇_{k−1} + Z y (Z: null basis of
// the rows fixed by the levels above) subject to the inequality rows of the levels above
// that are at zero slack ("hard" rows, on their own bounds). Primal active set in the
// variables (y, w): an inequality row of the level in the working set (state ±1) contributes
// (J_i q̇ − bound)² to the objective, i.e. its slack w_i = J_i q̇ − bound is free; a row out
// of it has w_i = 0 and must stay within its bounds; a hard row in the working set is held at
// its bound. Each iteration solves the equality-constrained problem of the working set
// (hard rows on Z: null basis Z2; then the objective rows on Z2, the level's damped or
// minimum-norm least squares), steps towards it until a row blocks, and otherwise drops a
// row whose multiplier has the wrong sign (for a level row, its slack: it wants to be inside).
#include <algorithm>
#include <cmath>
#include <limits>

#include "solver_internal.hpp"
#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"

namespace teamstack {

using solver_detail::grow;
using solver_detail::scale_of;

namespace {

constexpr signed char kFree = 0, kUpper = 1, kLower = -1, kEquality = 2, kUnconstrained = 3;

// Row i of the column-major J dotted with v.
inline double row_dot(const Eigen::MatrixXd& J, int i, const double* v) {
  const Eigen::Index m = J.rows();
  const int n = static_cast<int>(J.cols());
  const double* a = J.data() + i;
  double s = 0.0;
  for (int l = 0; l < n; ++l) s += a[static_cast<size_t>(l) * m] * v[l];
  return s;
}

inline void row_copy(const Eigen::MatrixXd& J, int i, double* out, int ld) {
  const Eigen::Index m = J.rows();
  const int n = static_cast<int>(J.cols());
  const double* a = J.data() + i;
  for (int l = 0; l < n; ++l) out[static_cast<size_t>(l) * ld] = a[static_cast<size_t>(l) * m];
}

// out = Z Zᵀ v for an orthonormal Z (n x r), or v when Z is the identity (nullptr).
inline void project(const double* Z, int r, int n, const double* v, double* out) {
  if (!Z) {
    std::copy(v, v + n, out);
    return;
  }
  std::fill(out, out + n, 0.0);
  for (int c = 0; c < r; ++c) {
    const double* z = Z + static_cast<size_t>(c) * n;
    double s = 0.0;
    for (int l = 0; l < n; ++l) s += z[l] * v[l];
    if (s != 0.0)
      for (int l = 0; l < n; ++l) out[l] += s * z[l];
  }
}


}  // namespace

void HierarchySolver::solve_lexicographic(const std::vector<Level>& levels, HierarchyResult& res) {
  const int p = static_cast<int>(levels.size());
  const int n = static_cast<int>(res.qdot.size());
  for (auto* v : {&x_, &x0_, &xs_, &d_, &g_, &pz_}) grow(*v, static_cast<size_t>(n));
  std::fill(x_.begin(), x_.begin() + n, 0.0);
  hard_.clear();
  if (warm_.size() != static_cast<size_t>(p)) {
    warm_.assign(p, {});
    warm_hard_.assign(p, {});
    warm_key_.assign(p, {});
  }
  if (factors_.size() < static_cast<size_t>(p)) factors_.resize(p);
  const double* Z = nullptr;
  int r = n;
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[k];
    const int m = static_cast<int>(L.jacobian.rows());
    LevelReport& rep = res.levels[k];
    rep.rows = m;
    rep.rank = 0;
    rep.iterations = 0;
    rep.hit_cap = false;
    solve_level_qp(levels, k, Z, r, rep);
    {  // the hard rows' held sides at the end of this level, for the next solve's warm guess
      std::vector<signed char>& wh = warm_hard_[static_cast<size_t>(k)];
      std::vector<long>& key = warm_key_[static_cast<size_t>(k)];
      wh.resize(hard_.size());
      key.resize(hard_.size());
      for (size_t j = 0; j < hard_.size(); ++j) {
        wh[j] = hard_[j].state;
        key[j] = static_cast<long>(hard_[j].level) * (1L << 32) + hard_[j].row;
      }
    }
    // The level's rows for the levels below: equality rows and rows with nonzero optimal
    // slack are fixed at their values (they define the new null space); the other
    // inequality rows stay inequalities on their own bounds.
    grow(jw_, static_cast<size_t>(std::max(m, 1)) * n);
    int mf = 0;
    ScaledNorm s2;
    for (int i = 0; i < m; ++i) {
      const signed char st = state_[i];
      if (st == kUnconstrained) continue;
      const double v = lv_[i], lo = L.lo(i), hi = L.hi(i);
      double w = 0.0;
      if (st == kEquality) w = v - lo;
      else if (v > hi) w = v - hi;
      else if (v < lo) w = v - lo;
      s2.add(w);
      bool fixed = st == kEquality;
      if (st == kUpper || st == kLower) {
        const double bound = st == kUpper ? hi : lo;
        fixed = std::abs(v - bound) > options_.slack_tolerance * scale_of(bound);
      }
      if (fixed) {
        row_copy(L.jacobian, i, jw_.data() + mf, m);
        ++mf;
      } else {
        hard_.push_back(HardRow{k, i, lo, hi, an_[i], st == kFree ? kFree : st});
      }
    }
    rep.slack_norm = s2.value();
    // rows were gathered with leading dimension m (mf <= m): factor with ldj = m
    LevelFactor& F = factors_[k];
    F.factor(Z, r, jw_.data(), m, mf, n, 0.0, options_);
    rep.rank = F.rank();
    Z = F.null_basis();
    r = F.nullity();
    std::vector<signed char>& warm = warm_[k];
    warm.resize(m);
    for (int i = 0; i < m; ++i) warm[i] = (state_[i] == kUpper || state_[i] == kLower) ? state_[i] : kFree;
  }
  // Among the lexicographic optima, the one of smallest norm.
  if (r > 0) {
    LevelReport final_rep;
    solve_level_qp(levels, -1, Z, r, final_rep);
  }
  std::copy(x_.begin(), x_.begin() + n, res.qdot.data());
  // Per-level residuals and active rows at the final q̇.
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[k];
    solver_detail::report_at_solution(L, options_.slack_tolerance,
                                      [&](int i) { return row_dot(L.jacobian, i, res.qdot.data()); }, res.levels[k]);
  }
}

void HierarchySolver::solve_level_qp(const std::vector<Level>& levels, int k, const double* Z, int r,
                                     LevelReport& rep) {
  LevelQP c;
  c.levels = &levels;
  c.final = k < 0;
  c.k = k;
  c.L = c.final ? nullptr : &levels[static_cast<size_t>(k)];
  c.Z = Z;
  c.r = r;
  c.n = static_cast<int>(levels[0].jacobian.cols());
  c.m = c.final ? 0 : static_cast<int>(c.L->jacobian.rows());
  c.lam = c.final ? 0.0 : c.L->damping;
  c.nh = static_cast<int>(hard_.size());
  level_qp_buffers(c);
  rep.iterations = 0;
  rep.hit_cap = false;
  level_qp_start(c);
  if (r == 0) return;
  const bool guess = level_qp_warm_guess(c, rep);
  if (guess && rep.iterations == 1) return;  // the guess held: one solve
  level_qp_primal(c, guess, rep);
}

// Workspace of the level (grown, never shrunk) and q̇_{k−1} kept as x0_.
void HierarchySolver::level_qp_buffers(LevelQP& c) {
  const int n = c.n, m = c.m, nh = c.nh;
  grow(state_, static_cast<size_t>(m));
  grow(cold_state_, static_cast<size_t>(m));
  grow(lv_, static_cast<size_t>(m));
  grow(ls_, static_cast<size_t>(m));
  grow(an_, static_cast<size_t>(m));
  grow(hv_, static_cast<size_t>(nh));
  grow(hs_, static_cast<size_t>(nh));
  grow(nu_, static_cast<size_t>(nh));
  grow(hard_cold_, static_cast<size_t>(nh));
  grow(tw_, static_cast<size_t>(std::max(m, nh)));
  grow(bw_, static_cast<size_t>(std::max(m, nh)));
  std::copy(x_.begin(), x_.begin() + n, x0_.begin());
  c.x = x_.data();
  c.xs = xs_.data();
}

void HierarchySolver::level_qp_start(LevelQP& c) {
  // Row norms, values at q̇_{k−1} and the cold working set: the previous solve's active
  // sides, and every row violated at q̇_{k−1} (a row out of the working set must hold its
  // bounds); the hard rows keep what the level above left held.
  c.warm = nullptr;
  if (!c.final && warm_[static_cast<size_t>(c.k)].size() == static_cast<size_t>(c.m)) c.warm = &warm_[static_cast<size_t>(c.k)];
  std::vector<signed char>* warm = c.warm;
  for (int i = 0; i < c.m; ++i) {
    const double lo = c.L->lo(i), hi = c.L->hi(i);
    double s2 = 0.0;
    const double* a = c.L->jacobian.data() + i;
    for (int l = 0; l < c.n; ++l) s2 += a[static_cast<size_t>(l) * c.m] * a[static_cast<size_t>(l) * c.m];
    an_[i] = std::sqrt(s2);
    const double v = row_dot(c.L->jacobian, i, c.x);
    lv_[i] = v;
    signed char st;
    if (lo == hi) {
      st = kEquality;
    } else if (std::isinf(lo) && std::isinf(hi)) {
      st = kUnconstrained;
    } else {
      st = warm ? (*warm)[i] : kFree;
      if (st == kUpper && std::isinf(hi)) st = kFree;
      if (st == kLower && std::isinf(lo)) st = kFree;
      cold_state_[i] = st;  // the warm guess keeps the previous sides as they are
      if (v > hi) st = kUpper;
      else if (v < lo) st = kLower;
    }
    state_[i] = st;
  }
  if (c.r == 0) return;
  for (int j = 0; j < c.nh; ++j) {
    const HardRow& h = hard_[j];
    hv_[j] = row_dot(c.level(h.level).jacobian, h.row, c.x);
  }
}

// Hard working set on Z, kept linearly independent: null basis Z2 in hard_factor_.
void HierarchySolver::level_qp_factor_hard(LevelQP& c) {
  for (int j = 0; j < c.nh; ++j) hard_[j].dependent = false;
  for (;;) {
    hard_w_.clear();
    for (int j = 0; j < c.nh; ++j)
      if (hard_[j].state != kFree) hard_w_.push_back(j);
    c.nw = static_cast<int>(hard_w_.size());
    grow(jw_, static_cast<size_t>(std::max(c.nw, 1)) * c.n);
    for (int q = 0; q < c.nw; ++q) {
      const HardRow& h = hard_[hard_w_[q]];
      row_copy(c.level(h.level).jacobian, h.row, jw_.data() + q, c.nw);
    }
    hard_factor_.factor(c.Z, c.r, jw_.data(), c.nw, c.nw, c.n, 0.0, options_);
    if (hard_factor_.rank() == c.nw) break;
    for (int q = hard_factor_.rank(); q < c.nw; ++q) {
      HardRow& h = hard_[hard_w_[hard_factor_.pivot(q)]];
      h.state = kFree;
      h.dependent = true;
    }
  }
}

// The working set's equality-constrained problem from a point x on the held hard rows: xs.
void HierarchySolver::level_qp_solve_eqp(LevelQP& c) {
  const double* Z2 = hard_factor_.null_basis();
  const int r2 = hard_factor_.nullity();
  c.mo = 0;
  if (c.final) {
    project(Z2, r2, c.n, c.x, pz_.data());
    for (int l = 0; l < c.n; ++l) c.xs[l] = c.x[l] - pz_[l];
    return;
  }
  obj_rows_.clear();
  for (int i = 0; i < c.m; ++i)
    if (state_[i] == kEquality || state_[i] == kUpper || state_[i] == kLower) obj_rows_.push_back(i);
  c.mo = static_cast<int>(obj_rows_.size());
  grow(jo_, static_cast<size_t>(std::max(c.mo, 1)) * c.n);
  for (int q = 0; q < c.mo; ++q) {
    const int i = obj_rows_[q];
    row_copy(c.L->jacobian, i, jo_.data() + q, c.mo);
    tw_[q] = state_[i] == kUpper ? c.L->hi(i) : c.L->lo(i);
    bw_[q] = tw_[q] - lv_[i];
  }
  std::copy(c.x, c.x + c.n, c.xs);
  if (c.lam > 0.0) {
    // min ‖J (x + Z2 v) − t‖² + λ²‖x − x0 + Z2 v‖²: with u = v + Z2ᵀ(x − x0), a damped
    // least squares in u from the point x − Z2 Z2ᵀ (x − x0).
    for (int l = 0; l < c.n; ++l) d_[l] = c.x[l] - x0_[l];
    project(Z2, r2, c.n, d_.data(), pz_.data());
    for (int l = 0; l < c.n; ++l) c.xs[l] -= pz_[l];
    for (int q = 0; q < c.mo; ++q) bw_[q] += row_dot(c.L->jacobian, obj_rows_[q], pz_.data());
  }
  if (c.mo > 0 && r2 > 0) {
    obj_factor_.factor(Z2, r2, jo_.data(), c.mo, c.mo, c.n, c.lam, options_);
    obj_factor_.solve(bw_.data(), c.xs);
  }
}

// At the working set's optimum x: the row whose multiplier has the wrong sign the most
// (>= 0: level row; < -1: hard row −2 − j), or -1 when x is optimal.
int HierarchySolver::level_qp_wrong_sign(LevelQP& c) {
  int drop = -1;
  double worst = 0.0;
  for (int i = 0; i < c.m; ++i) {
    const signed char st = state_[i];
    if (st != kUpper && st != kLower) continue;
    const double bound = st == kUpper ? c.L->hi(i) : c.L->lo(i);
    const double w = lv_[i] - bound;  // its multiplier: >= 0 at hi, <= 0 at lo
    const double an = std::max(an_[i], 1e-300);
    const double wrong = (st == kUpper ? -w : w) / an;
    if (wrong > 1e-12 * scale_of(bound) / an && wrong > worst) worst = wrong, drop = i;
  }
  if (drop >= 0 || c.nw == 0) return drop;
  // g = −∇f at x; the hard rows' multipliers ν solve (C Z)ᵀ ν = −Zᵀ ∇f.
  double gn2 = 0.0;
  if (c.final) {
    for (int l = 0; l < c.n; ++l) g_[l] = -c.x[l];
  } else {
    for (int l = 0; l < c.n; ++l) g_[l] = -c.lam * c.lam * (c.x[l] - x0_[l]);
    for (int q = 0; q < c.mo; ++q) {
      const int i = obj_rows_[q];
      const double res_i = lv_[i] - tw_[q];
      if (res_i == 0.0) continue;
      const double* a = c.L->jacobian.data() + i;
      for (int l = 0; l < c.n; ++l) g_[l] -= res_i * a[static_cast<size_t>(l) * c.m];
    }
  }
  for (int l = 0; l < c.n; ++l) gn2 += g_[l] * g_[l];
  hard_factor_.multipliers(g_.data(), nu_.data());
  const double tol = 1e-10 * std::max(1.0, std::sqrt(gn2));
  worst = 0.0;
  for (int q = 0; q < c.nw; ++q) {
    const HardRow& h = hard_[hard_w_[q]];
    // Held at hi (c q̇ <= hi): ν >= 0; held at lo: ν <= 0.
    const double wrong = (h.state == kUpper ? -nu_[q] : nu_[q]) * h.norm;
    if (wrong > tol && wrong > worst) worst = wrong, drop = -2 - hard_w_[q];
  }
  return drop;
}

void HierarchySolver::level_qp_refresh(LevelQP& c) {
  for (int i = 0; i < c.m; ++i) lv_[i] = row_dot(c.L->jacobian, i, c.x);
  for (int j = 0; j < c.nh; ++j) hv_[j] = row_dot(c.level(hard_[j].level).jacobian, hard_[j].row, c.x);
}

// The warm guess: true when it was tried (rep.iterations = 1 when it held).
bool HierarchySolver::level_qp_warm_guess(LevelQP& c, LevelReport& rep) {
  // --- warm guess: the previous solve's working sets (level rows and hard rows) as they
  // were, solved directly; kept when the result is feasible and its multipliers are right.
  std::vector<signed char>* warm_hard = c.final ? nullptr : &warm_hard_[static_cast<size_t>(c.k)];
  std::vector<signed char>* warm = c.warm;
  bool guess = warm && warm_hard && warm_hard->size() == static_cast<size_t>(c.nh);
  for (int j = 0; guess && j < c.nh; ++j)
    guess = warm_key_[static_cast<size_t>(c.k)][j] == static_cast<long>(hard_[j].level) * (1L << 32) + hard_[j].row;
  if (guess) {
    for (int i = 0; i < c.m; ++i) std::swap(state_[i], cold_state_[i]);  // state_: the warm sides as they were
    for (int i = 0; i < c.m; ++i)
      if (cold_state_[i] == kEquality || cold_state_[i] == kUnconstrained) state_[i] = cold_state_[i];
    for (int j = 0; j < c.nh; ++j) {
      hard_cold_[j] = hard_[j].state;
      hard_[j].state = (*warm_hard)[j];
    }
    level_qp_factor_hard(c);
    // a point on the held hard rows: x0 + the minimum-norm correction in span Z
    for (int q = 0; q < c.nw; ++q) {
      const HardRow& h = hard_[hard_w_[q]];
      bw_[q] = (h.state == kUpper ? h.hi : h.lo) - hv_[hard_w_[q]];
    }
    if (c.nw > 0) hard_factor_.solve(bw_.data(), c.x);
    level_qp_refresh(c);
    level_qp_solve_eqp(c);
    std::copy(c.xs, c.xs + c.n, c.x);
    level_qp_refresh(c);
    bool ok = true;
    for (int i = 0; ok && i < c.m; ++i)
      if (state_[i] == kFree)
        ok = lv_[i] <= c.L->hi(i) + 1e-12 * scale_of(c.L->hi(i)) && lv_[i] >= c.L->lo(i) - 1e-12 * scale_of(c.L->lo(i));
    for (int j = 0; ok && j < c.nh; ++j)
      if (hard_[j].state == kFree)
        ok = hv_[j] <= hard_[j].hi + 1e-12 * scale_of(hard_[j].hi) && hv_[j] >= hard_[j].lo - 1e-12 * scale_of(hard_[j].lo);
    if (ok) ok = level_qp_wrong_sign(c) == -1;
    if (ok) {
      rep.iterations = 1;
      return true;
    }
    // back to the cold start at q̇_{k−1}
    std::copy(x0_.begin(), x0_.begin() + c.n, c.x);
    level_qp_refresh(c);
    for (int i = 0; i < c.m; ++i) std::swap(state_[i], cold_state_[i]);
    for (int j = 0; j < c.nh; ++j) hard_[j].state = hard_cold_[j];
  }

  return guess;
}

void HierarchySolver::level_qp_primal(LevelQP& c, bool guess, LevelReport& rep) {
  // --- primal active set from q̇_{k−1}
  const int cap = options_.max_iterations > 0 ? options_.max_iterations : 3 * (c.m + c.nh) + 20;
  int it = 0;
  bool optimal = false;
  for (; it < cap; ++it) {
    level_qp_factor_hard(c);
    level_qp_solve_eqp(c);
    double dn2 = 0.0;
    for (int l = 0; l < c.n; ++l) {
      d_[l] = c.xs[l] - c.x[l];
      dn2 += d_[l] * d_[l];
    }
    const double dn = std::sqrt(dn2);
    // step towards xs until a row out of the working set blocks
    double alpha = 1.0;
    int block = -1;  // >= 0: level row; < -1: hard row −2 − j
    signed char block_side = kFree;
    if (dn > 0.0) {
      // a row blocks when its rate along d exceeds thr; a hard row the rank test just left out
      // (its part off the working set's span within its rank threshold, so |rate| ≤ that × |d|)
      // blocks only above that: else it would be taken, left out again, and block the same
      // step forever (a degenerate vertex: more rows through the point than its dimension)
      const double eps = 1e-13 * dn;
      auto test = [&](double v, double s, double lo, double hi, double thr, int who) {
        if (s > thr && !std::isinf(hi)) {
          const double a = std::max(0.0, (hi - v) / s);
          if (a < alpha) alpha = a, block = who, block_side = kUpper;
        } else if (s < -thr && !std::isinf(lo)) {
          const double a = std::max(0.0, (lo - v) / s);
          if (a < alpha) alpha = a, block = who, block_side = kLower;
        }
      };
      for (int i = 0; i < c.m; ++i) {
        ls_[i] = row_dot(c.L->jacobian, i, d_.data());
        if (state_[i] == kFree) test(lv_[i], ls_[i], c.L->lo(i), c.L->hi(i), eps * an_[i], i);
      }
      for (int j = 0; j < c.nh; ++j) {
        const HardRow& h = hard_[j];
        hs_[j] = row_dot(c.level(h.level).jacobian, h.row, d_.data());
        const double thr = h.dependent ? std::max(options_.absolute_tolerance, options_.rank_tolerance * h.norm) * dn
                                       : eps * h.norm;
        if (h.state == kFree) test(hv_[j], hs_[j], h.lo, h.hi, thr, -2 - j);
      }
      for (int l = 0; l < c.n; ++l) c.x[l] += alpha * d_[l];
      for (int i = 0; i < c.m; ++i) lv_[i] += alpha * ls_[i];
      for (int j = 0; j < c.nh; ++j) hv_[j] += alpha * hs_[j];
    }
    if (block >= 0) {
      state_[block] = block_side;
      continue;
    }
    if (block < -1) {
      hard_[-2 - block].state = block_side;
      continue;
    }
    // at the working set's optimum: release a row whose multiplier has the wrong sign
    const int drop = level_qp_wrong_sign(c);
    if (drop >= 0) {
      const double v = lv_[drop];
      state_[drop] = v < c.L->lo(drop) ? kLower : v > c.L->hi(drop) ? kUpper : kFree;
      continue;
    }
    if (drop < -1) {
      hard_[-2 - drop].state = kFree;
      continue;
    }
    optimal = true;
    break;
  }
  rep.iterations = it + (optimal ? 1 : 0) + (guess ? 1 : 0);
  rep.hit_cap = !optimal;
}


}  // namespace teamstack
