// Least violation of one inequality level on sparse rows: proximal steps on the regularized
// slack QP (SparseQP), each checked by the level's KKT certificate (least_violation.hpp).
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
  const int m = last - first;
  const int nz = n + m;
  rep = LeastViolationReport{};
  grow(t_, static_cast<size_t>(nz));
  grow(z_, static_cast<size_t>(nz));
  grow(r_, static_cast<size_t>(n));
  grow(anorm_, static_cast<size_t>(last));
  grow(wbest_, static_cast<size_t>(m));
  const bool reuse = same_rows && built_n_ == n && built_first_ == first && built_last_ == last;
  if (!reuse) {
    // ε from the largest squared row norm; per phase the augmented rows (a_i, −s e_i), s = √ε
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
    for (int ph = 0; ph < 2; ++ph) {
      eps_[ph] = (ph ? options_.polish_regularization : options_.regularization) * (big > 0.0 ? big : 1.0);
      const double s = std::sqrt(eps_[ph]);
      SparseRows& aug = aug_[ph];
      aug.clear(nz);
      for (int i = 0; i < last; ++i) {
        const int e0 = rows.start[static_cast<size_t>(i)], e1 = rows.start[static_cast<size_t>(i) + 1];
        aug.index.insert(aug.index.end(), rows.index.begin() + e0, rows.index.begin() + e1);
        aug.value.insert(aug.value.end(), rows.value.begin() + e0, rows.value.begin() + e1);
        if (i >= first) {
          aug.index.push_back(n + i - first);
          aug.value.push_back(-s);
        }
        aug.start.push_back(static_cast<int>(aug.index.size()));
      }
      keep_[ph] = false;
    }
    built_n_ = n;
    built_first_ = first;
    built_last_ = last;
  }
  for (int ph = 0; ph < 2; ++ph) {
    if (qp_[ph].cols() != nz || !qp_[ph].has_objective()) qp_[ph].set_identity_objective(nz);
    if (qp_[ph].options().max_iterations != options_.max_iterations || qp_[ph].options().match_columns != n) {
      SparseQPOptions o = qp_[ph].options();
      o.max_iterations = options_.max_iterations;
      o.match_columns = n;  // the warm start matches rows by their x entries (v_i is numbered by position)
      qp_[ph].set_options(o);
    }
  }
  std::copy(x, x + n, t_.begin());
  std::fill(t_.begin() + n, t_.begin() + nz, 0.0);
  // Phase 0 (ε small: fast convergence) until the certificate passes; phase 1 (ε larger: its
  // solves carry less cancellation) polishes while each step halves the stationarity.
  int ph = 0, polish = 0;
  for (int step = 0; step < options_.max_refinements + options_.max_polish; ++step) {
    if (ph == 0 && step >= options_.max_refinements) break;
    double stationarity;
    bool feasible;
    if (!prox_step(ph, rows, first, last, lo, hi, w, rep, stationarity, feasible)) {
      if (rep.certified) break;  // a polish step that fails: keep the certified point
      return false;
    }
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

bool LeastViolation::prox_step(int ph, const SparseRows& rows, int first, int last, const double* lo, const double* hi,
                               double* w, LeastViolationReport& rep, double& stationarity, bool& feasible) {
  const int n = rows.cols;
  if (keep_[ph]) qp_[ph].assume_same_rows();
  keep_[ph] = true;
  const bool ok = qp_[ph].solve(aug_[ph], lo, hi, t_.data(), z_.data(), qrep_);
  rep.qp_iterations += qrep_.iterations;
  ++rep.refinements;
  if (!ok) {
    keep_[ph] = false;
    rep.infeasible = qrep_.infeasible;
    rep.hit_cap = qrep_.hit_cap;
    return false;
  }
  // the certificate at x = z[0:n]: r = Σ w_i a_i + Σ ν_q c_q
  const double* xz = z_.data();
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
  for (size_t q = 0; q < qrep_.rows.size(); ++q) {
    const int i = qrep_.rows[q];
    if (i >= first) continue;
    const double nu = eps_[ph] * qrep_.multipliers[q] * qrep_.sides[q];
    if (nu == 0.0) continue;
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e)
      r_[static_cast<size_t>(rows.index[static_cast<size_t>(e)])] += nu * rows.value[static_cast<size_t>(e)];
    scale += std::abs(nu) * anorm_[static_cast<size_t>(i)];
    // a multiplier only on a row at its bound (complementarity)
    const double v = rows.dot(i, xz), b = qrep_.sides[q] > 0 ? hi[i] : lo[i];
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
  return true;
}

}  // namespace teamstack
