// Least violation of one inequality level on sparse rows: proximal steps on the regularized
// slack QP (SparseQP, or the caller's ProximalQP), each checked by the level's KKT
// certificate (least_violation.hpp).
#include "teamstack/least_violation.hpp"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>

#include "face_system.hpp"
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

struct LeastViolation::Face {
  std::vector<int> rows;  // the system's rows: the level's violated rows V, then the held rows W
  std::vector<double> rhs, sol;
  detail::FaceSystem system;
};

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
  // The face's limit: once a step's working set is that of the step before and the
  // certificate does not pass, the point the proximal steps would converge to on that working
  // set (face_step) is tried once per working set; a wrong face costs that solve only.
  std::uint64_t last_sig = 0, tried_sig = 0;
  int faces = 0;
  for (int step = 0; step < options_.max_refinements + options_.max_polish; ++step) {
    if (ph == 0 && step >= options_.max_refinements) break;
    ++rep.refinements;
    if (!qp.step(ph, eps[ph], t_.data(), z_.data(), rep)) {
      if (rep.certified) break;  // a polish step that fails: keep the certified point
      return false;
    }
    double stationarity;
    bool feasible;
    std::uint64_t sig;
    certificate(qp.hard_rows, qp.hard_nu, rows, first, last, lo, hi, z_.data(), w, stationarity, feasible, sig);
    const bool pass = feasible && stationarity <= options_.kkt_tolerance;
    if (ph == 1) {  // polish: kept while each step halves the stationarity
      if (!feasible || stationarity > 0.5 * rep.stationarity) break;
    }
    std::copy(z_.begin(), z_.begin() + n, t_.begin());  // the next proximal centre
    rep.stationarity = stationarity;
    std::copy(z_.begin(), z_.begin() + n, x);
    if (pass) {
      rep.certified = true;
      std::copy(w, w + m, wbest_.begin());
      if (stationarity <= 1e-16 || ++polish > options_.max_polish) break;
      ph = 1;
      continue;
    }
    if (ph == 0) {
      if (sig == last_sig && sig != tried_sig && feasible && faces < options_.max_faces) {
        tried_sig = sig;
        ++faces;
        double fstat;
        bool ffeas;
        std::uint64_t fsig;
        if (face_step(qp, rows, first, last, lo, hi, z_.data(), w, options_.face_regularization * (big > 0.0 ? big : 1.0))) {
          certificate(face_rows_, face_nu_, rows, first, last, lo, hi, xf_.data(), wf_.data(), fstat, ffeas, fsig);
          if (!(ffeas && fstat <= options_.kkt_tolerance)) {
            // not certified (the face is not the optimum's): its point, as far towards it as the
            // hard rows allow, is the next centre (the proximal steps take the blocking row)
            const double alpha = towards_face(rows, first, lo, hi, z_.data());
            if (alpha > 0.0) {
              for (int l = 0; l < n; ++l) t_[static_cast<size_t>(l)] = z_[static_cast<size_t>(l)] + alpha * (xf_[static_cast<size_t>(l)] - z_[static_cast<size_t>(l)]);
              tried_sig = 0;
              last_sig = 0;
              continue;
            }
          } else {
            std::copy(xf_.begin(), xf_.begin() + n, t_.begin());
            std::copy(xf_.begin(), xf_.begin() + n, x);
            std::copy(wf_.begin(), wf_.begin() + m, w);
            rep.stationarity = fstat;
            rep.certified = true;
            ++rep.faces;
            std::copy(w, w + m, wbest_.begin());
            if (fstat <= 1e-16) break;
            ph = 1;
            continue;
          }
        }
      }
      last_sig = sig;
    }
  }
  if (rep.certified) std::copy(wbest_.begin(), wbest_.begin() + m, w);
  return rep.certified;
}

// The face's limit from centre xc: with W the hard rows the QP holds (qp.hard_rows, each at
// the bound its multiplier's sign names) and V the level's rows violated at xc (each against
// the bound it violates), the minimizer of ½‖A_V x − b_V‖² + ½ε_F‖x − xc‖² with C_W x = d_W,
// from the quasi-definite system
//   [ε_F I  A_Vᵀ  C_Wᵀ] [x]   [ε_F xc]
//   [A_V    −I    0   ] [y] = [b_V   ]      (y = A_V x − b_V, the violations w; ν the
//   [C_W    0     −δI ] [ν]   [d_W   ]       certificate's multipliers of the rows of W)
// factored once (detail::FaceSystem: sparse LDLᵀ with signed pivots in minimum-degree order;
// δ = ε_F keeps the pivots of dependent rows of W off zero) and refined against the system
// with δ = 0 until the residual stops halving. With
// ε_F ≪ ε each direction the rows see with σ² ≫ ε_F reaches its limit in this one solve.
bool LeastViolation::face_step(const ProximalQP& qp, const SparseRows& rows, int first, int last, const double* lo,
                               const double* hi, const double* xc, const double* wc, double eps_f) {
  const int n = rows.cols;
  if (!face_) face_ = std::make_shared<Face>();
  Face& F = *face_;
  F.rows.clear();
  F.rhs.resize(static_cast<size_t>(n));
  for (int l = 0; l < n; ++l) F.rhs[static_cast<size_t>(l)] = eps_f * xc[l];
  for (int i = first; i < last; ++i) {
    const double wi = wc[i - first];
    if (wi == 0.0) continue;
    F.rows.push_back(i);
    F.rhs.push_back(wi > 0.0 ? hi[i] : lo[i]);
  }
  const int nv = static_cast<int>(F.rows.size());
  face_rows_.clear();
  for (size_t q = 0; q < qp.hard_rows.size(); ++q) {
    if (qp.hard_nu[q] == 0.0) continue;
    const int i = qp.hard_rows[q];
    face_rows_.push_back(i);
    F.rows.push_back(i);
    F.rhs.push_back(qp.hard_nu[q] > 0.0 ? hi[i] : lo[i]);
  }
  const int nw = static_cast<int>(face_rows_.size());
  const double delta = eps_f;
  if (!F.system.factor(rows, F.rows.data(), nv, nw, eps_f, delta)) return false;
  grow(F.sol, F.rhs.size());
  if (!F.system.solve(F.rhs.data(), F.sol.data())) return false;
  grow(xf_, static_cast<size_t>(n));
  grow(wf_, static_cast<size_t>(last - first));
  std::copy(F.sol.begin(), F.sol.begin() + n, xf_.begin());
  face_nu_.resize(static_cast<size_t>(nw));
  std::copy(F.sol.begin() + n + nv, F.sol.begin() + n + nv + nw, face_nu_.begin());
  return true;
}

// The largest α ≤ 1 with the hard rows [0, first) within their bounds on x + α (xf_ − x)
// (a row already outside stays ignored: the proximal steps' points hold them to round-off).
double LeastViolation::towards_face(const SparseRows& rows, int first, const double* lo, const double* hi,
                                    const double* x) const {
  double alpha = 1.0;
  for (int i = 0; i < first; ++i) {
    const double v0 = rows.dot(i, x), v1 = rows.dot(i, xf_.data()), d = v1 - v0;
    if (d > 0.0 && v1 > hi[i] && v0 <= hi[i]) alpha = std::min(alpha, (hi[i] - v0) / d);
    if (d < 0.0 && v1 < lo[i] && v0 >= lo[i]) alpha = std::min(alpha, (lo[i] - v0) / d);
  }
  return std::max(0.0, alpha);
}

void LeastViolation::certificate(const std::vector<int>& hard_rows, const std::vector<double>& hard_nu,
                                 const SparseRows& rows, int first, int last, const double* lo,
                                 const double* hi, const double* xz, double* w, double& stationarity, bool& feasible,
                                 std::uint64_t& sig) {
  const int n = rows.cols;
  sig = 0x9E3779B97F4A7C15ull;  // the working set: the level's violated rows (with side), the hard rows held
  auto mix = [&sig](std::uint64_t v) { sig = (sig ^ (v + 0x9E3779B97F4A7C15ull + (sig << 6) + (sig >> 2))) * 0xFF51AFD7ED558CCDull; };
  // r = Σ w_i a_i + Σ ν_q c_q
  std::fill(r_.begin(), r_.begin() + n, 0.0);
  double scale = 1.0;
  for (int i = first; i < last; ++i) {
    const double wi = violation(rows.dot(i, xz), lo[i], hi[i]);
    w[i - first] = wi;
    if (wi == 0.0) continue;
    mix(2 * static_cast<std::uint64_t>(i) + (wi > 0.0));
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e)
      r_[static_cast<size_t>(rows.index[static_cast<size_t>(e)])] += wi * rows.value[static_cast<size_t>(e)];
    scale += std::abs(wi) * anorm_[static_cast<size_t>(i)];
  }
  feasible = true;
  for (size_t q = 0; q < hard_rows.size(); ++q) {
    const int i = hard_rows[q];
    const double nu = hard_nu[q];
    if (nu == 0.0) continue;
    mix(2 * static_cast<std::uint64_t>(i) + (nu > 0.0) + (std::uint64_t{1} << 40));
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

namespace detail {

bool FaceSystem::factor(const SparseRows& rows, const int* src, int nv, int nw, double eps, double delta) {
  const int n = rows.cols, N = n + nv + nw;
  n_ = n;
  nv_ = nv;
  size_ = 0;
  trip_.clear();
  cidx_.clear();
  cstart_.assign(1, 0);  // the pattern for the ordering: one clique per off-diagonal entry
  for (int l = 0; l < n; ++l) trip_.emplace_back(l, l, eps);
  for (int k = 0; k < nv + nw; ++k) {
    const int r = n + k, i = src[k];
    for (int e = rows.start[static_cast<size_t>(i)]; e < rows.start[static_cast<size_t>(i) + 1]; ++e) {
      const int c = rows.index[static_cast<size_t>(e)];
      trip_.emplace_back(r, c, rows.value[static_cast<size_t>(e)]);
      cidx_.push_back(r);
      cidx_.push_back(c);
      cstart_.push_back(static_cast<int>(cidx_.size()));
    }
    trip_.emplace_back(r, r, k < nv ? -1.0 : -delta);
  }
  grow(order_, static_cast<size_t>(N));
  grow(pos_, static_cast<size_t>(N));
  grow(res_, static_cast<size_t>(N));
  ldlt_.minimum_degree(N, static_cast<int>(cstart_.size()) - 1, cstart_.data(), cidx_.data(), order_.data());
  for (int k = 0; k < N; ++k) pos_[static_cast<size_t>(order_[static_cast<size_t>(k)])] = k;
  // signed pivots; only an exact zero (or one not finite) is dropped: K_δ has none in exact
  // arithmetic, but a held row dependent on held rows before it (its pivot about −2δ) can come
  // out 0 by cancellation against the x block's 1/ε_F; dropping it solves K_0 without that row
  // (the refinement below then meets a consistent K_0 to round-off, else its residual stays)
  if (!ldlt_.factor(N, trip_.data(), trip_.size(), pos_.data(), 0.0, true)) return false;
  size_ = N;
  return true;
}

bool FaceSystem::solve(const double* rhs, double* sol, int max_refinements) {
  const int N = size_, held = n_ + nv_;
  double* r = res_.data();
  ldlt_.solve(rhs, sol);
  double last_norm = std::numeric_limits<double>::infinity();
  for (int it = 0; it < max_refinements; ++it) {
    std::copy(rhs, rhs + N, r);  // r = rhs − K_0 sol (trip_ holds each entry of the lower triangle once)
    for (const Eigen::Triplet<double>& t : trip_) {
      const int i = t.row(), j = t.col();
      if (i == j) {
        if (i < held) r[i] -= t.value() * sol[j];
      } else {
        r[i] -= t.value() * sol[j];
        r[j] -= t.value() * sol[i];
      }
    }
    double rn = 0.0;
    for (int k = 0; k < N; ++k) rn = std::max(rn, std::abs(r[k]));
    if (!std::isfinite(rn)) return false;
    if (!(rn < 0.5 * last_norm)) break;
    last_norm = rn;
    ldlt_.solve(r, r);
    for (int k = 0; k < N; ++k) sol[k] += r[k];
  }
  for (int k = 0; k < N; ++k)
    if (!std::isfinite(sol[k])) return false;
  return true;
}

}  // namespace detail
}  // namespace teamstack
