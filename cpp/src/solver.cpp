#include "teamstack/solver.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "solver_internal.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/scaled_norm.hpp"

namespace teamstack {

using solver_detail::grow;

namespace {

// Householder reflector H = I − τ v vᵀ (v[0] = 1 implicit) with H x = β e1, x = (x0, x[1:]).
// Overwrites x[1:] with v[1:], returns τ, sets beta.
inline double make_reflector(double* x, int len, double& beta) {
  double xnorm2 = 0.0;
  for (int i = 1; i < len; ++i) xnorm2 += x[i] * x[i];
  const double alpha = x[0];
  if (xnorm2 == 0.0) {
    beta = alpha;
    return 0.0;
  }
  beta = -std::copysign(std::sqrt(alpha * alpha + xnorm2), alpha);
  const double tau = (beta - alpha) / beta;
  const double scale = 1.0 / (alpha - beta);
  for (int i = 1; i < len; ++i) x[i] *= scale;
  return tau;
}

// y ← H y for the reflector (v with implicit leading 1) of length len.
inline void apply_reflector(const double* v, double tau, double* y, int len) {
  if (tau == 0.0) return;
  double w = y[0];
  for (int i = 1; i < len; ++i) w += v[i] * y[i];
  w *= tau;
  y[0] -= w;
  for (int i = 1; i < len; ++i) y[i] -= w * v[i];
}

}  // namespace

// ------------------------------------------------------------------ Level

Level::Level(Eigen::MatrixXd J, Eigen::VectorXd r, double d, bool check_jacobian)
    : jacobian(std::move(J)), rate(std::move(r)), damping(d) {
  if (rate.size() != jacobian.rows()) {
    std::ostringstream s;
    s << "rate: expected " << jacobian.rows() << " values (one per Jacobian row), got "
      << rate.size();
    throw_shape(s.str());
  }
  if (check_jacobian) require_finite(jacobian, "jacobian");
  require_finite(rate, "rate");
  require_nonnegative(damping, "damping");
}

Level Level::bounds(Eigen::MatrixXd J, Eigen::VectorXd lower, Eigen::VectorXd upper, double d, bool check_jacobian) {
  Level L;
  L.jacobian = std::move(J);
  L.lower = std::move(lower);
  L.upper = std::move(upper);
  L.damping = d;
  if (!L.bounded()) throw_invalid("bounds: expected lower or upper bounds (one value per Jacobian row), got neither");
  validate_levels(&L, 1, check_jacobian);  // in place (a list of it would copy the Jacobian)
  return L;
}

int validate_levels(const std::vector<Level>& levels) { return validate_levels(levels.data(), levels.size()); }

namespace {
// Whether a bounded level's bounds are all admissible (no NaN, lower <= upper, lower < +inf,
// upper > −inf): one pass without an early exit (the messages come from the loops below).
bool bounds_admissible(const Level& L) {
  constexpr double inf = std::numeric_limits<double>::infinity();
  const Eigen::Index m = L.jacobian.rows();
  const double* lo = L.lower.size() ? L.lower.data() : nullptr;
  const double* hi = L.upper.size() ? L.upper.data() : nullptr;
  if ((lo && L.lower.size() != m) || (hi && L.upper.size() != m)) return false;
  bool ok = true;
  if (lo && hi) {
    for (Eigen::Index i = 0; i < m; ++i) ok &= lo[i] <= hi[i] && lo[i] < inf && hi[i] > -inf;  // false for NaN
  } else if (lo) {
    for (Eigen::Index i = 0; i < m; ++i) ok &= lo[i] < inf;
  } else if (hi) {
    for (Eigen::Index i = 0; i < m; ++i) ok &= hi[i] > -inf;
  }
  return ok;
}

// levels[k]'s Jacobian has levels[0]'s n columns, else a ShapeError naming it.
void require_columns(const Level& L, size_t k, Eigen::Index n) {
  if (L.jacobian.cols() == n) return;
  std::ostringstream s;
  s << "levels[" << k << "].jacobian: expected " << n << " columns (as levels[0]), got " << L.jacobian.cols();
  throw_shape(s.str());
}
}  // namespace

int validate_levels(const Level* levels, size_t count) { return validate_levels(levels, count, true); }

int validate_levels(const Level* levels, size_t count, bool check_jacobian) {
  if (count == 0) throw_invalid("levels: expected at least one level, got none");
  const Eigen::Index n = levels[0].jacobian.cols();
  if (n < 1) throw_shape("levels[0].jacobian: expected at least one column, got 0");
  for (size_t k = 0; k < count; ++k) {
    const Level& L = levels[k];
    const Eigen::Index m = L.jacobian.rows();
    require_columns(L, k, n);
    if (L.bounded() && L.rate.size() == 0 && bounds_admissible(L)) {
      // admissible: nothing to report
    } else if (L.bounded()) {
      if (L.rate.size() != 0) {
        std::ostringstream s;
        s << "levels[" << k << "]: expected either a rate (equality rows) or lower/upper bounds, got both "
          << "(write an equality row of a bounded level as lower = upper)";
        throw_invalid(s.str());
      }
      for (const auto* side : {&L.lower, &L.upper}) {
        const char* name = side == &L.lower ? "lower" : "upper";
        if (side->size() != 0 && side->size() != m) {
          std::ostringstream s;
          s << "levels[" << k << "]." << name << ": expected " << m << " values (one per Jacobian row), got "
            << side->size();
          throw_shape(s.str());
        }
        for (Eigen::Index i = 0; i < side->size(); ++i)
          if (std::isnan((*side)[i])) {
            std::ostringstream s;
            s << "levels[" << k << "]." << name << "[" << i << "]: expected a number or ±inf, got nan";
            throw_invalid(s.str());
          }
      }
      for (Eigen::Index i = 0; i < m; ++i) {
        const double lo = L.lo(static_cast<int>(i)), hi = L.hi(static_cast<int>(i));
        if (lo > hi || lo == std::numeric_limits<double>::infinity() ||
            hi == -std::numeric_limits<double>::infinity()) {
          std::ostringstream s;
          s << "levels[" << k << "] row " << i << ": expected lower <= upper with lower < +inf and upper > -inf, got ["
            << lo << ", " << hi << "]";
          throw_invalid(s.str());
        }
      }
    } else if (L.rate.size() != m) {
      std::ostringstream s;
      s << "levels[" << k << "].rate: expected " << m << " values, got " << L.rate.size();
      throw_shape(s.str());
    }
    if (!(L.damping >= 0.0) || !std::isfinite(L.damping)) {
      std::ostringstream s;
      s << "levels[" << k << "].damping: expected a finite value >= 0, got " << L.damping;
      throw_invalid(s.str());
    }
    if (check_jacobian) require_finite(L.jacobian, "jacobian");
    require_finite(L.rate, "rate");
  }
  return static_cast<int>(n);
}

// ------------------------------------------------------------------ LevelFactor

void LevelFactor::factor(const double* Z, int r, const double* J, int ldj, int m, int n,
                         double damping, const SolverOptions& opt, bool thin, const double* row_norms) {
  thin = thin && Z == nullptr;
  n_ = n;
  m_ = m;
  r_ = r;
  damping_ = damping;
  rank_ = 0;
  cod_ = false;
  layout_buffer(thin);
  init_basis(Z, thin);
  if (m == 0 || r == 0) return;
  project_rows(Z, J, ldj);
  row_thresholds(J, ldj, opt, row_norms);
  pivoted_qr(thin);
  if (rank_ == 0) return;
  if (thin) thin_range_basis();
  if (damping > 0.0) {
    factor_damped();
  } else if (rank_ < m) {
    factor_cod();
  }
}

// One buffer for every array of the factorization (few, contiguous allocations).
void LevelFactor::layout_buffer(bool thin) {
  const int r = r_, m = m_, n = n_;
  const size_t kk = static_cast<size_t>(std::max(std::min(r, m), 1));
  const size_t mm = static_cast<size_t>(std::max(m, 1));
  size_t at = 0;
  auto take = [&at](size_t count) {
    const size_t o = at;
    at += count;
    return o;
  };
  o_zq_ = take(static_cast<size_t>(n) * (thin ? kk : static_cast<size_t>(std::max(r, 1))));
  o_a_ = take(static_cast<size_t>(std::max(r, 1)) * mm);
  o_tau_ = take(kk);
  o_work_ = take(static_cast<size_t>(std::max({m, r, n, 1})));
  o_thresh_ = take(mm);
  o_s_ = take(kk * kk);
  o_g_ = take(kk);
  o_q2_ = take(mm * kk);
  o_tau2_ = take(kk);
  grow(buf_, at);
  grow(perm_, mm);
}

// Z Q starts as Z (or the identity; a thin factorization forms its range basis at the end).
void LevelFactor::init_basis(const double* Z, bool thin) {
  const int n = n_;
  double* zq = buf_.data() + o_zq_;
  if (Z) {
    std::copy(Z, Z + static_cast<size_t>(n) * r_, zq);
  } else if (!thin) {
    std::fill(zq, zq + static_cast<size_t>(n) * n, 0.0);
    for (int i = 0; i < n; ++i) zq[i * n + i] = 1.0;
  }
}

// A = (J Z)ᵀ = Zᵀ Jᵀ, r x m, column j = Zᵀ (row j of J); perm_ = identity.
void LevelFactor::project_rows(const double* Z, const double* J, int ldj) {
  const int r = r_, m = m_, n = n_;
  double* A = buf_.data() + o_a_;
  for (int j = 0; j < m; ++j) {
    double* aj = A + static_cast<size_t>(j) * r;
    if (Z) {
      for (int i = 0; i < r; ++i) {
        const double* zi = Z + static_cast<size_t>(i) * n;
        double s = 0.0;
        for (int l = 0; l < n; ++l) s += zi[l] * J[j + static_cast<size_t>(l) * ldj];
        aj[i] = s;
      }
    } else {
      for (int i = 0; i < n; ++i) aj[i] = J[j + static_cast<size_t>(i) * ldj];
    }
    perm_[j] = j;
  }
}

// Per-row thresholds (relative to each row's own norm before projection), stored as
// 1/threshold² for the pivot search.
void LevelFactor::row_thresholds(const double* J, int ldj, const SolverOptions& opt, const double* row_norms) {
  const int m = m_, n = n_;
  double* inv_thr2 = buf_.data() + o_thresh_;
  for (int j = 0; j < m; ++j) {
    double nj;
    if (row_norms) {
      nj = row_norms[j];
    } else {
      double s2 = 0.0;
      for (int l = 0; l < n; ++l) s2 += J[j + static_cast<size_t>(l) * ldj] * J[j + static_cast<size_t>(l) * ldj];
      nj = std::sqrt(s2);
    }
    const double th = std::max(opt.absolute_tolerance, opt.rank_tolerance * nj);
    inv_thr2[j] = 1.0 / (th * th);
  }
}

// Householder QR with column pivoting of A (largest remaining norm relative to the row's
// threshold), stopped when no remaining row exceeds its threshold: the numerical rank.
// Unless thin, Z Q is updated reflector by reflector.
void LevelFactor::pivoted_qr(bool thin) {
  const int r = r_, m = m_, n = n_;
  double* A = buf_.data() + o_a_;
  double* taus = buf_.data() + o_tau_;
  const double* inv_thr2 = buf_.data() + o_thresh_;
  double* zq = buf_.data() + o_zq_;
  const int kmax = std::min(r, m);
  for (int i = 0; i < kmax; ++i) {
    int p = -1;
    double best = 1.0;
    for (int j = i; j < m; ++j) {
      const double* aj = A + static_cast<size_t>(j) * r;
      double s2 = 0.0;
      for (int l = i; l < r; ++l) s2 += aj[l] * aj[l];
      const double ratio = s2 * inv_thr2[perm_[j]];  // (norm / threshold)²
      if (ratio > best) {
        best = ratio;
        p = j;
      }
    }
    if (p < 0) break;
    if (p != i) {
      std::swap_ranges(A + static_cast<size_t>(i) * r, A + static_cast<size_t>(i + 1) * r,
                       A + static_cast<size_t>(p) * r);
      std::swap(perm_[i], perm_[p]);
    }
    double* ai = A + static_cast<size_t>(i) * r + i;
    double beta;
    const double tau = make_reflector(ai, r - i, beta);
    taus[i] = tau;
    for (int j = i + 1; j < m; ++j) apply_reflector(ai, tau, A + static_cast<size_t>(j) * r + i, r - i);
    ai[0] = beta;
    // Z Q: columns i..r-1 of zq ← zq[:, i:] H_i.
    if (tau != 0.0 && !thin) {
      double* w = buf_.data() + o_work_;
      const double* zc = zq + static_cast<size_t>(i) * n;
      for (int l = 0; l < n; ++l) w[l] = zc[l];
      for (int c = 1; c < r - i; ++c) {
        const double vc = ai[c];
        const double* zcol = zq + static_cast<size_t>(i + c) * n;
        for (int l = 0; l < n; ++l) w[l] += vc * zcol[l];
      }
      for (int l = 0; l < n; ++l) w[l] *= tau;
      double* z0 = zq + static_cast<size_t>(i) * n;
      for (int l = 0; l < n; ++l) z0[l] -= w[l];
      for (int c = 1; c < r - i; ++c) {
        const double vc = ai[c];
        double* zcol = zq + static_cast<size_t>(i + c) * n;
        for (int l = 0; l < n; ++l) zcol[l] -= vc * w[l];
      }
    }
    rank_ = i + 1;
  }
}

// Thin factorization: the range basis Q1 = H_0 ... H_{k-1} [I_k; 0], column by column.
void LevelFactor::thin_range_basis() {
  const int k = rank_, r = r_, n = n_;
  const double* A = buf_.data() + o_a_;
  const double* taus = buf_.data() + o_tau_;
  double* zq = buf_.data() + o_zq_;
  for (int j = 0; j < k; ++j) {
    double* col = zq + static_cast<size_t>(j) * n;
    std::fill(col, col + n, 0.0);
    col[j] = 1.0;
    for (int i = std::min(j, k - 1); i >= 0; --i)
      apply_reflector(A + static_cast<size_t>(i) * r + i, taus[i], col + i, r - i);
  }
}

// Damped level: S = chol(R̃ R̃ᵀ + λ² I), lower triangular, column-major k x k (R̃ = A[:k, :m]).
void LevelFactor::factor_damped() {
  const int k = rank_, m = m_, r = r_;
  const double* A = buf_.data() + o_a_;
  double* S = buf_.data() + o_s_;
  auto R = [&](int i, int j) { return A[i + static_cast<size_t>(j) * r]; };
  const double lam2 = damping_ * damping_;
  for (int i = 0; i < k; ++i)
    for (int j = 0; j <= i; ++j) {
      double s = (i == j) ? lam2 : 0.0;
      for (int c = i; c < m; ++c) s += R(i, c) * R(j, c);  // R(j, c) = 0 for c < j <= i
      S[i + static_cast<size_t>(j) * k] = s;
    }
  for (int j = 0; j < k; ++j) {
    double d = S[j + static_cast<size_t>(j) * k];
    for (int c = 0; c < j; ++c) d -= S[j + static_cast<size_t>(c) * k] * S[j + static_cast<size_t>(c) * k];
    d = std::sqrt(std::max(d, lam2 * 1e-300));
    S[j + static_cast<size_t>(j) * k] = d;
    for (int i = j + 1; i < k; ++i) {
      double s = S[i + static_cast<size_t>(j) * k];
      for (int c = 0; c < j; ++c) s -= S[i + static_cast<size_t>(c) * k] * S[j + static_cast<size_t>(c) * k];
      S[i + static_cast<size_t>(j) * k] = s / d;
    }
  }
}

// Undamped, rank-deficient level: complete orthogonal decomposition R̃ᵀ (m x k, full
// column rank) = Q2 R2, for the minimum-norm least-squares step.
void LevelFactor::factor_cod() {
  const int k = rank_, m = m_, r = r_;
  cod_ = true;
  const double* A = buf_.data() + o_a_;
  double* S = buf_.data() + o_s_;
  double* B = buf_.data() + o_q2_;
  double* taus2 = buf_.data() + o_tau2_;
  auto R = [&](int i, int j) { return A[i + static_cast<size_t>(j) * r]; };
  for (int j = 0; j < k; ++j)
    for (int i = 0; i < m; ++i) B[i + static_cast<size_t>(j) * m] = i >= j ? R(j, i) : 0.0;
  for (int j = 0; j < k; ++j) {
    double* bj = B + static_cast<size_t>(j) * m + j;
    double beta;
    const double tau = make_reflector(bj, m - j, beta);
    taus2[j] = tau;
    for (int c = j + 1; c < k; ++c) apply_reflector(bj, tau, B + static_cast<size_t>(c) * m + j, m - j);
    bj[0] = beta;
  }
  for (int j = 0; j < k; ++j)
    for (int i = 0; i <= j; ++i) S[i + static_cast<size_t>(j) * k] = B[i + static_cast<size_t>(j) * m];
}

void LevelFactor::multipliers(const double* g, double* nu) {
  const int k = rank_, r = r_, n = n_;
  std::fill(nu, nu + m_, 0.0);
  if (k == 0) return;
  const double* A = buf_.data() + o_a_;
  const double* zq = buf_.data() + o_zq_;
  double* c = buf_.data() + o_work_;
  for (int i = 0; i < k; ++i) {  // c = ((Z Q)[:, :k])ᵀ g
    const double* col = zq + static_cast<size_t>(i) * n;
    double s = 0.0;
    for (int l = 0; l < n; ++l) s += col[l] * g[l];
    c[i] = s;
  }
  for (int i = k - 1; i >= 0; --i) {  // R[:k, :k] z = c
    double s = c[i];
    for (int j = i + 1; j < k; ++j) s -= A[i + static_cast<size_t>(j) * r] * c[j];
    c[i] = s / A[i + static_cast<size_t>(i) * r];
  }
  for (int j = 0; j < k; ++j) nu[perm_[j]] = c[j];
}

void LevelFactor::solve(const double* b, double* qdot) {
  const int k = rank_;
  if (k == 0) return;
  const int m = m_, r = r_, n = n_;
  const double* A = buf_.data() + o_a_;
  double* c = buf_.data() + o_work_;
  for (int j = 0; j < m; ++j) c[j] = b[perm_[j]];  // c = Pᵀ b
  auto R = [&](int i, int j) { return A[i + static_cast<size_t>(j) * r]; };
  const double* S = buf_.data() + o_s_;
  // y (k) is written over c[0:k].
  if (damping_ > 0.0) {
    // (R̃ R̃ᵀ + λ²I) y = R̃ c with S = chol.
    double* g = buf_.data() + o_g_;
    for (int i = 0; i < k; ++i) {
      double s = 0.0;
      for (int j = i; j < m; ++j) s += R(i, j) * c[j];
      g[i] = s;
    }
    for (int i = 0; i < k; ++i) {  // L z = g
      double s = g[i];
      for (int j = 0; j < i; ++j) s -= S[i + static_cast<size_t>(j) * k] * g[j];
      g[i] = s / S[i + static_cast<size_t>(i) * k];
    }
    for (int i = k - 1; i >= 0; --i) {  // Lᵀ y = z
      double s = g[i];
      for (int j = i + 1; j < k; ++j) s -= S[j + static_cast<size_t>(i) * k] * g[j];
      g[i] = s / S[i + static_cast<size_t>(i) * k];
    }
    for (int i = 0; i < k; ++i) c[i] = g[i];
  } else if (!cod_) {
    // k == m: R11ᵀ y = c (forward substitution).
    for (int i = 0; i < k; ++i) {
      double s = c[i];
      for (int j = 0; j < i; ++j) s -= R(j, i) * c[j];
      c[i] = s / R(i, i);
    }
  } else {
    // min ‖R̃ᵀ y − c‖ with R̃ᵀ = Q2 R2: y = R2⁻¹ (Q2ᵀ c)[:k].
    const double* B = buf_.data() + o_q2_;
    const double* taus2 = buf_.data() + o_tau2_;
    for (int j = 0; j < k; ++j) apply_reflector(B + static_cast<size_t>(j) * m + j, taus2[j], c + j, m - j);
    for (int i = k - 1; i >= 0; --i) {
      double s = c[i];
      for (int j = i + 1; j < k; ++j) s -= S[i + static_cast<size_t>(j) * k] * c[j];
      c[i] = s / S[i + static_cast<size_t>(i) * k];
    }
  }
  // q̇ += (Z Q)[:, :k] y
  const double* zq = buf_.data() + o_zq_;
  for (int i = 0; i < k; ++i) {
    const double yi = c[i];
    const double* col = zq + static_cast<size_t>(i) * n;
    for (int l = 0; l < n; ++l) qdot[l] += yi * col[l];
  }
}

// ------------------------------------------------------------------ HierarchySolver

LevelFactor& HierarchySolver::factor(size_t k) {
  if (factors_.size() <= k) factors_.resize(k + 1);
  return factors_[k];
}

int validate_level_columns(const std::vector<Level>& levels) {
  if (levels.empty()) throw_invalid("levels: expected at least one level, got none");
  const Eigen::Index n = levels[0].jacobian.cols();
  if (n < 1) throw_shape("levels[0].jacobian: expected at least one column, got 0");
  for (size_t k = 1; k < levels.size(); ++k) require_columns(levels[k], k, n);
  return static_cast<int>(n);
}

HierarchyResult HierarchySolver::solve(const std::vector<Level>& levels, bool values_checked) {
  const int n = values_checked ? validate_level_columns(levels) : validate_levels(levels);
  HierarchyResult res;
  res.qdot.resize(n);
  res.levels.resize(levels.size());
  solve_unchecked(levels, res);
  return res;
}

void HierarchySolver::solve_unchecked(const std::vector<Level>& levels, HierarchyResult& res) {
  res.fast_path = false;
  res.least_violation = false;
  res.fast_path_fallback = false;
  res.fallback_reason = nullptr;
  for (const Level& L : levels)
    if (L.bounded()) {
      if (solve_fast_path(levels, res)) return;
      solve_lexicographic(levels, res);
      return;
    }
  const int p = static_cast<int>(levels.size());
  const int n = static_cast<int>(res.qdot.size());
  if (factors_.size() < levels.size()) factors_.resize(levels.size());
  double* qdot = res.qdot.data();
  std::fill(qdot, qdot + n, 0.0);
  const double* Z = nullptr;
  int r = n;
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[k];
    const int m = static_cast<int>(L.jacobian.rows());
    LevelFactor& F = factors_[k];
    F.factor(Z, r, L.jacobian.data(), m, m, n, L.damping, options_);
    res.levels[k].rows = m;
    res.levels[k].rank = F.rank();
    if (F.rank() > 0) {
      grow(rhs_, m);
      // b = ė* − J q̇_{k−1}
      for (int i = 0; i < m; ++i) rhs_[i] = L.rate[i];
      const double* Jd = L.jacobian.data();
      for (int l = 0; l < n; ++l) {
        const double ql = qdot[l];
        if (ql == 0.0) continue;
        const double* col = Jd + static_cast<size_t>(l) * m;
        for (int i = 0; i < m; ++i) rhs_[i] -= col[i] * ql;
      }
      F.solve(rhs_.data(), qdot);
    }
    Z = F.null_basis();
    r = F.nullity();
  }
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[k];
    const int m = static_cast<int>(L.jacobian.rows());
    ScaledNorm s2;
    const double* Jd = L.jacobian.data();
    for (int i = 0; i < m; ++i) {
      double v = -L.rate[i];
      for (int l = 0; l < n; ++l) v += Jd[i + static_cast<size_t>(l) * m] * qdot[l];
      s2.add(v);
    }
    LevelReport& rep = res.levels[k];
    rep.residual = s2.value();
    rep.slack_norm = rep.residual;
    rep.active.clear();
    rep.iterations = 0;
    rep.hit_cap = false;
  }
}

HierarchyResult solve_hierarchy(const std::vector<Level>& levels, const SolverOptions& options, bool values_checked) {
  thread_local HierarchySolver solver;
  solver.set_options(options);
  return solver.solve(levels, values_checked);
}

}  // namespace teamstack
