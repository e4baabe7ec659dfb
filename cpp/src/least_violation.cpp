// Least violation of one inequality level on sparse rows: proximal steps on the regularized
// slack QP (SparseQP, or the caller's ProximalQP), each checked by the level's KKT
// certificate (least_violation.hpp).
#include "teamstack/least_violation.hpp"

#include <algorithm>
#include <cmath>

#include "workspace.hpp"

namespace teamstack {

namespace {

using detail::grow;

inline double scale_of(double bound) { return std::isinf(bound) ? 1.0 : std::max(1.0, std::abs(bound)); }

inline double violation(double v, double lo, double hi) {
  if (v > hi) return v - hi;
  if (v < lo) return v - lo;
  return 0.0;
}

}  // namespace

void LeastViolation::relax(const SparseRows& rows, int first, int last, const double* x, double* lo, double* hi,
                           double margin) {
  for (int i = first; i < last; ++i) {
    const double v = rows.dot(i, x);
    const double d = margin * std::max(1.0, std::abs(v));
    if (v < lo[i]) lo[i] = v - d;
    if (v > hi[i]) hi[i] = v + d;
  }
}

bool LeastViolation::solve(const SparseRows& rows, int first, int last, const double* lo, const double* hi, double* x,
                           double* w, LeastViolationReport& rep, bool same_rows) {
  const int n = rows.cols;
  const bool reuse = same_rows && built_n_ == n && built_first_ == first && built_last_ == last;
  if (!reuse) {
    sparse_.keep[0] = sparse_.keep[1] = false;
    sparse_.built_eps[0] = sparse_.built_eps[1] = 0.0;  // aug rebuilt on the first step of each phase
  }
  built_n_ = n;
  built_first_ = first;
  built_last_ = last;
  sparse_.rows = &rows;
  sparse_.lo = lo;
  sparse_.hi = hi;
  sparse_.first = first;
  sparse_.last = last;
  sparse_.max_iterations = options_.max_iterations;
  return solve(sparse_, rows, first, last, lo, hi, x, w, rep);
}

bool LeastViolation::Sparse::step(int ph, double eps, const double* tc, double* x, LeastViolationReport& rep) {
  const int n = rows->cols, m = last - first, nz = n + m;
  if (built_eps[ph] != eps) {  // the augmented rows (a_i, −√ε e_{n+i}) of this phase
    const double s = std::sqrt(eps);
    SparseRows& a = aug[ph];
    a.clear(nz);
    for (int i = 0; i < last; ++i) {
      const int e0 = rows->start[static_cast<size_t>(i)], e1 = rows->start[static_cast<size_t>(i) + 1];
      a.index.insert(a.index.end(), rows->index.begin() + e0, rows->index.begin() + e1);
      a.value.insert(a.value.end(), rows->value.begin() + e0, rows->value.begin() + e1);
      if (i >= first) {
        a.index.push_back(n + i - first);
        a.value.push_back(-s);
      }
      a.start.push_back(static_cast<int>(a.index.size()));
    }
    built_eps[ph] = eps;
    keep[ph] = false;
  }
  if (qp[ph].cols() != nz || !qp[ph].has_objective()) qp[ph].set_identity_objective(nz);
  if (qp[ph].options().max_iterations != max_iterations || qp[ph].options().match_columns != n) {
    SparseQPOptions o = qp[ph].options();
    o.max_iterations = max_iterations;
    o.match_columns = n;  // the warm start matches rows by their x entries (v_i is numbered by position)
    qp[ph].set_options(o);
  }
  grow(t, static_cast<size_t>(nz));
  grow(z, static_cast<size_t>(nz));
  std::copy(tc, tc + n, t.begin());
  std::fill(t.begin() + n, t.begin() + nz, 0.0);
  if (keep[ph]) qp[ph].assume_same_rows();
  keep[ph] = true;
  const bool ok = qp[ph].solve(aug[ph], lo, hi, t.data(), z.data(), qrep);
  rep.qp_iterations += qrep.iterations;
  if (!ok) {
    keep[ph] = false;
    rep.infeasible = qrep.infeasible;
    rep.hit_cap = qrep.hit_cap;
    return false;
  }
  std::copy(z.begin(), z.begin() + n, x);
  hard_rows.clear();
  hard_nu.clear();
  for (size_t q = 0; q < qrep.rows.size(); ++q) {
    const int i = qrep.rows[q];
    if (i >= first) continue;
    hard_rows.push_back(i);
    hard_nu.push_back(eps * qrep.multipliers[q] * qrep.sides[q]);
  }
  return true;
}

bool LeastViolation::solve(ProximalQP& qp, const SparseRows& rows, int first, int last, const double* lo,
                           const double* hi, double* x, double* w, LeastViolationReport& rep) {
  const int n = rows.cols;
  const int m = last - first;
  rep = LeastViolationReport{};
  grow(t_, static_cast<size_t>(n));
  grow(z_, static_cast<size_t>(n));
  grow(r_, static_cast<size_t>(n));
  grow(anorm_, static_cast<size_t>(last));
  grow(wbest_, static_cast<size_t>(m));
  // ε per phase from the largest squared row norm
  double big = 0.0;
  for (int i = 0; i < last; ++i) {
    double s2 = 0.0, amax = 0.0;
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e) {
      const double a = rows.value[static_cast<size_t>(e)];
      s2 += a * a;
      amax = std::max(amax, std::abs(a));
    }
    anorm_[static_cast<size_t>(i)] = amax;
    big = std::max(big, s2);
  }
  const double eps[2] = {options_.regularization * (big > 0.0 ? big : 1.0),
                         options_.polish_regularization * (big > 0.0 ? big : 1.0)};
  std::copy(x, x + n, t_.begin());
  // Phase 0 (ε small: fast convergence) until the certificate passes; phase 1 (ε larger: its
  // solves carry less cancellation) polishes while each step halves the stationarity.
  int ph = 0, polish = 0;
  for (int step = 0; step < options_.max_refinements + options_.max_polish; ++step) {
    if (ph == 0 && step >= options_.max_refinements) break;
    ++rep.refinements;
    if (!qp.step(ph, eps[ph], t_.data(), z_.data(), rep)) {
      if (rep.certified) break;  // a polish step that fails: keep the certified point
      return false;
    }
    double stationarity;
    bool feasible;
    certificate(qp, rows, first, last, lo, hi, z_.data(), w, stationarity, feasible);
    const bool pass = feasible && stationarity <= options_.kkt_tolerance;
    if (ph == 1 && (!pass || stationarity > 0.5 * rep.stationarity)) break;  // polish over
    std::copy(z_.begin(), z_.begin() + n, t_.begin());  // the next proximal centre
    if (pass || ph == 0) {
      rep.stationarity = stationarity;
      std::copy(z_.begin(), z_.begin() + n, x);
    }
    if (pass) {
      rep.certified = true;
      std::copy(w, w + m, wbest_.begin());
      if (stationarity <= 1e-16 || ++polish > options_.max_polish) break;
      ph = 1;
    }
  }
  if (rep.certified) std::copy(wbest_.begin(), wbest_.begin() + m, w);
  return rep.certified;
}

void LeastViolation::certificate(const ProximalQP& qp, const SparseRows& rows, int first, int last, const double* lo,
                                 const double* hi, const double* xz, double* w, double& stationarity, bool& feasible) {
  const int n = rows.cols;
  // r = Σ w_i a_i + Σ ν_q c_q
  std::fill(r_.begin(), r_.begin() + n, 0.0);
  double scale = 1.0;
  for (int i = first; i < last; ++i) {
    const double wi = violation(rows.dot(i, xz), lo[i], hi[i]);
    w[i - first] = wi;
    if (wi == 0.0) continue;
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e)
      r_[static_cast<size_t>(rows.index[static_cast<size_t>(e)])] += wi * rows.value[static_cast<size_t>(e)];
    scale += std::abs(wi) * anorm_[static_cast<size_t>(i)];
  }
  feasible = true;
  for (size_t q = 0; q < qp.hard_rows.size(); ++q) {
    const int i = qp.hard_rows[q];
    const double nu = qp.hard_nu[q];
    if (nu == 0.0) continue;
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e)
      r_[static_cast<size_t>(rows.index[static_cast<size_t>(e)])] += nu * rows.value[static_cast<size_t>(e)];
    scale += std::abs(nu) * anorm_[static_cast<size_t>(i)];
    // a multiplier only on a row at its bound (complementarity)
    const double v = rows.dot(i, xz), b = nu > 0 ? hi[i] : lo[i];
    feasible = feasible && std::abs(v - b) <= options_.feasibility_tolerance * scale_of(b);
  }
  for (int i = 0; feasible && i < first; ++i) {
    const double v = rows.dot(i, xz);
    feasible = v <= hi[i] + options_.feasibility_tolerance * scale_of(hi[i]) &&
               v >= lo[i] - options_.feasibility_tolerance * scale_of(lo[i]);
  }
  double rmax = 0.0;
  for (int l = 0; l < n; ++l) rmax = std::max(rmax, std::abs(r_[static_cast<size_t>(l)]));
  stationarity = rmax / scale;
}

}  // namespace teamstack
