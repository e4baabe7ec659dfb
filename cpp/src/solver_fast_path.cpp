// HierarchySolver, fast path (docs/design.md#inequalities, "Fast path"), and prepared levels.
//
// Levels 1 … k*−1 hold only inequality rows (lower < upper), undamped; level k* is the first
// with equality rows, undamped, all of its rows equalities, J_{k*} of full column rank. If
// the inequality rows of the levels above k* have a common point, each of those levels has
// zero optimal slack, so the general path keeps every one of their rows as an inequality on
// its own bounds and fixes none; level k* then minimizes ½‖J_{k*} q̇ − ė*‖² over that
// polyhedron, a strictly convex QP with a unique solution, and the levels below k* have an
// empty null space (only their residuals are reported). SparseQP solves that QP; when it
// finds no common point (or stops at its cap) the general path runs.
#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"

namespace teamstack {

namespace {

inline double scale_of(double bound) { return std::max(1.0, std::abs(bound)); }

}  // namespace

bool HierarchySolver::solve_fast_path(const std::vector<Level>& levels, HierarchyResult& res, bool prepared) {
  if (!options_.fast_path) return false;
  const int p = static_cast<int>(levels.size());
  const int n = static_cast<int>(res.qdot.size());
  int ks = -1;
  for (int k = 0; k < p && ks < 0; ++k) {
    const Level& L = levels[static_cast<size_t>(k)];
    const int m = static_cast<int>(L.jacobian.rows());
    if (!L.bounded()) {
      ks = k;
      break;
    }
    int eq = 0;
    for (int i = 0; i < m; ++i) eq += L.lo(i) == L.hi(i);
    if (eq == 0) {
      if (L.damping > 0.0) return false;
      continue;
    }
    if (eq < m) return false;  // a mixed level first: the general path
    ks = k;
  }
  if (ks < 0) return false;
  const Level& E = levels[static_cast<size_t>(ks)];
  const int me = static_cast<int>(E.jacobian.rows());
  if (E.damping > 0.0 || me < n) return false;

  const bool reuse = prepared && cache_prepared_ && fast_ks_ == ks;
  if (!reuse) {
    fast_ks_ = -1;
    cache_prepared_ = prepared;
    fa_.clear(n);
    for (int k = 0; k < ks; ++k) {
      const Level& L = levels[static_cast<size_t>(k)];
      for (int i = 0; i < static_cast<int>(L.jacobian.rows()); ++i) fa_.push_dense_row(L.jacobian, i);
    }
    fj_.clear(n);
    bool identity = me == n;
    for (int i = 0; i < me; ++i) {
      fj_.push_dense_row(E.jacobian, i);
      const int e0 = fj_.start[static_cast<size_t>(i)];
      identity = identity && fj_.start[static_cast<size_t>(i) + 1] - e0 == 1 &&
                 fj_.index[static_cast<size_t>(e0)] == i && fj_.value[static_cast<size_t>(e0)] == 1.0;
    }
    if (identity) {
      qp_.set_identity_objective(n);
      fast_objective_ = true;
    } else {
      fast_objective_ = qp_.set_objective(fj_);
    }
    fast_ks_ = ks;
  }
  if (!fast_objective_) return false;
  const int ma = fa_.rows();
  if (flo_.size() < static_cast<size_t>(ma)) flo_.resize(static_cast<size_t>(ma));
  if (fhi_.size() < static_cast<size_t>(ma)) fhi_.resize(static_cast<size_t>(ma));
  if (ft_.size() < static_cast<size_t>(me)) ft_.resize(static_cast<size_t>(me));
  {
    int r = 0;
    for (int k = 0; k < ks; ++k) {
      const Level& L = levels[static_cast<size_t>(k)];
      for (int i = 0; i < static_cast<int>(L.jacobian.rows()); ++i, ++r) {
        flo_[static_cast<size_t>(r)] = L.lo(i);
        fhi_[static_cast<size_t>(r)] = L.hi(i);
      }
    }
    for (int i = 0; i < me; ++i) ft_[static_cast<size_t>(i)] = E.lo(i);
  }
  double* x = res.qdot.data();
  if (qp_.options().max_iterations != options_.max_iterations) {
    SparseQPOptions qo = qp_.options();
    qo.max_iterations = options_.max_iterations;
    qp_.set_options(qo);
  }
  if (reuse) qp_.assume_same_rows();  // prepared levels: the rows are those of the last solve
  if (!qp_.solve(fa_, flo_.data(), fhi_.data(), ft_.data(), x, qp_report_)) {
    res.fast_path_fallback = true;
    return false;
  }
  res.fast_path = true;
  // Reports as the general path gives them: the levels above k* fix nothing (rank 0) and
  // have zero slack; level k* fixes every direction; the levels below have no null space.
  int r = 0;
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[static_cast<size_t>(k)];
    const int m = static_cast<int>(L.jacobian.rows());
    LevelReport& rep = res.levels[static_cast<size_t>(k)];
    rep.rows = m;
    rep.rank = k == ks ? n : 0;
    rep.iterations = k == ks ? qp_report_.iterations : 0;
    rep.hit_cap = false;
    rep.active.clear();
    ScaledNorm s2;
    for (int i = 0; i < m; ++i) {
      double v;
      if (k < ks) {
        v = fa_.dot(r++, x);
      } else {
        const double* a = L.jacobian.data() + i;
        v = 0.0;
        for (int l = 0; l < n; ++l) v += a[static_cast<size_t>(l) * m] * x[l];
      }
      const double lo = L.lo(i), hi = L.hi(i);
      double w = 0.0;
      if (v > hi) w = v - hi;
      else if (v < lo) w = v - lo;
      s2.add(w);
      if (lo != hi && (v >= hi - options_.slack_tolerance * scale_of(hi) ||
                       v <= lo + options_.slack_tolerance * scale_of(lo)))
        rep.active.push_back(i);
    }
    rep.residual = s2.value();
    rep.slack_norm = rep.residual;
  }
  return true;
}

// ------------------------------------------------------------------ prepared levels

void HierarchySolver::prepare(std::vector<Level> levels) {
  const int n = validate_levels(levels);
  prepared_ = std::move(levels);
  prepared_result_.qdot.setZero(n);
  prepared_result_.levels.assign(prepared_.size(), LevelReport{});
  cache_prepared_ = false;
}

static Level& prepared_level(std::vector<Level>& levels, int level) {
  if (level < 1) {
    std::ostringstream s;
    s << "level: priority levels are numbered from 1 (level 1 = highest priority), got " << level;
    throw_invalid(s.str());
  }
  if (static_cast<size_t>(level) > levels.size()) {
    std::ostringstream s;
    s << "level: expected 1.." << levels.size() << " (the prepared levels), got " << level;
    throw_invalid(s.str());
  }
  return levels[static_cast<size_t>(level) - 1];
}

void HierarchySolver::set_bounds(int level, const double* lower, int n_lower, const double* upper, int n_upper) {
  Level& L = prepared_level(prepared_, level);
  const int m = static_cast<int>(L.jacobian.rows());
  std::ostringstream s;
  if (!L.bounded()) {
    s << "level " << level << ": expected a level given by bounds, got an equality level (use set_rate)";
    throw_invalid(s.str());
  }
  for (int side = 0; side < 2; ++side) {
    const int cnt = side ? n_upper : n_lower;
    Eigen::VectorXd& have = side ? L.upper : L.lower;
    if (cnt == 0) continue;
    if (cnt != m) {
      s << "level " << level << ": " << (side ? "upper" : "lower") << ": expected " << m
        << " values (one per Jacobian row), got " << cnt;
      throw_shape(s.str());
    }
    if (have.size() == 0) {
      s << "level " << level << ": " << (side ? "upper" : "lower")
        << ": the level was prepared without this side; prepare it with that side (±inf where unbounded)";
      throw_invalid(s.str());
    }
  }
  // check before changing anything
  for (int i = 0; i < m; ++i) {
    const double lo = n_lower ? lower[i] : L.lo(i), hi = n_upper ? upper[i] : L.hi(i);
    if (std::isnan(lo) || std::isnan(hi) || lo > hi || lo == std::numeric_limits<double>::infinity() ||
        hi == -std::numeric_limits<double>::infinity()) {
      s << "level " << level << " row " << i
        << ": expected lower <= upper with lower < +inf and upper > -inf (no nan), got [" << lo << ", " << hi << "]";
      throw_invalid(s.str());
    }
  }
  if (n_lower) std::copy(lower, lower + m, L.lower.data());
  if (n_upper) std::copy(upper, upper + m, L.upper.data());
}

void HierarchySolver::set_rate(int level, const double* rate, int n) {
  Level& L = prepared_level(prepared_, level);
  const int m = static_cast<int>(L.jacobian.rows());
  std::ostringstream s;
  if (L.bounded()) {
    s << "level " << level << ": expected an equality level, got a level given by bounds (use set_bounds)";
    throw_invalid(s.str());
  }
  if (n != m) {
    s << "level " << level << ": rate: expected " << m << " values (one per Jacobian row), got " << n;
    throw_shape(s.str());
  }
  for (int i = 0; i < m; ++i)
    if (!std::isfinite(rate[i])) {
      s << "level " << level << ": rate[" << i << "]: expected a finite value, got " << rate[i];
      throw_invalid(s.str());
    }
  std::copy(rate, rate + m, L.rate.data());
}

const HierarchyResult& HierarchySolver::solve_prepared() {
  if (prepared_.empty()) throw_invalid("solve_prepared: no levels prepared (call prepare(levels) first)");
  in_prepared_ = true;
  try {
    solve_unchecked(prepared_, prepared_result_);
  } catch (...) {
    in_prepared_ = false;
    throw;
  }
  in_prepared_ = false;
  return prepared_result_;
}

}  // namespace teamstack
