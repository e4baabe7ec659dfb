// The controller's block QP (block_qp.hpp): dual active set with sparse LDLᵀ subproblems.
#include "block_qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace teamstack {
namespace detail {

void BlockQP::clear(int nrobots) {
  robots = nrobots;
  H.assign(3 * static_cast<size_t>(nrobots), 0.0);
  v.assign(2 * static_cast<size_t>(nrobots), 0.0);
  ra.clear();
  rb.clear();
  g.clear();
  c.clear();
  key.clear();
}

void BlockQP::add(int a, double ax, double ay, int b, double bx, double by, double bound, std::uint64_t k) {
  ra.push_back(a);
  rb.push_back(b);
  g.push_back(ax);
  g.push_back(ay);
  g.push_back(b >= 0 ? bx : 0.0);
  g.push_back(b >= 0 ? by : 0.0);
  c.push_back(bound);
  key.push_back(k);
}

// M_ij = g_iᵀ H⁻¹ g_j (nonzero only when rows i and j share a robot).
double BlockQPSolver::cross(const BlockQP& p, size_t i, size_t j) const {
  double m = 0.0;
  const int ri[2] = {p.ra[i], p.rb[i]}, rj[2] = {p.ra[j], p.rb[j]};
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b)
      if (ri[a] >= 0 && ri[a] == rj[b]) {
        const double* gi = p.g.data() + 4 * i + 2 * a;
        const double* wj = w_.data() + 4 * j + 2 * b;
        m += gi[0] * wj[0] + gi[1] * wj[1];
      }
  return m;
}

// Factors M_PP = G_P H⁻¹ G_Pᵀ and solves M_PP z_P = d_P into z_ (indexed by row).
bool BlockQPSolver::factor_solve(const BlockQP& p, bool with_rhs) {
  const int np = static_cast<int>(P_.size());
  const int nr = p.robots;
  // rows of P per robot (counting sort)
  bucket_start_.assign(static_cast<size_t>(nr) + 1, 0);
  for (int i : P_) {
    ++bucket_start_[static_cast<size_t>(p.ra[static_cast<size_t>(i)]) + 1];
    if (p.rb[static_cast<size_t>(i)] >= 0) ++bucket_start_[static_cast<size_t>(p.rb[static_cast<size_t>(i)]) + 1];
  }
  for (int r = 0; r < nr; ++r) bucket_start_[static_cast<size_t>(r) + 1] += bucket_start_[static_cast<size_t>(r)];
  bucket_.resize(static_cast<size_t>(bucket_start_[static_cast<size_t>(nr)]));
  pos_.assign(bucket_start_.begin(), bucket_start_.end() - 1);
  // entry: 2 * (position in P) + slot (0: ra, 1: rb)
  for (int k = 0; k < np; ++k) {
    const auto i = static_cast<size_t>(P_[static_cast<size_t>(k)]);
    bucket_[static_cast<size_t>(pos_[static_cast<size_t>(p.ra[i])]++)] = 2 * k;
    if (p.rb[i] >= 0) bucket_[static_cast<size_t>(pos_[static_cast<size_t>(p.rb[i])]++)] = 2 * k + 1;
  }
  trip_.clear();
  for (int r = 0; r < nr; ++r) {
    const int b0 = bucket_start_[static_cast<size_t>(r)], b1 = bucket_start_[static_cast<size_t>(r) + 1];
    for (int u = b0; u < b1; ++u) {
      const int eu = bucket_[static_cast<size_t>(u)], ku = eu / 2, su = eu % 2;
      const double* gu = p.g.data() + 4 * static_cast<size_t>(P_[static_cast<size_t>(ku)]) + 2 * su;
      for (int t = b0; t < b1; ++t) {
        const int et = bucket_[static_cast<size_t>(t)], kt = et / 2, st = et % 2;
        if (kt > ku) continue;  // lower triangle
        const double* wt = w_.data() + 4 * static_cast<size_t>(P_[static_cast<size_t>(kt)]) + 2 * st;
        trip_.emplace_back(ku, kt, gu[0] * wt[0] + gu[1] * wt[1]);
      }
    }
  }
  M_.resize(np, np);
  M_.setFromTriplets(trip_.begin(), trip_.end());
  if (np == 0) return true;
  ldlt_.compute(M_);
  if (ldlt_.info() != Eigen::Success) return false;
  const auto& D = ldlt_.vectorD();
  double dmax = 0.0;
  for (int k = 0; k < np; ++k) dmax = std::max(dmax, std::abs(D[k]));
  for (int k = 0; k < np; ++k)
    if (!(D[k] > 1e-12 * dmax) || !(dmax > 0.0)) return false;  // dependent active rows
  if (!with_rhs) return true;
  rhs_.resize(np);
  for (int k = 0; k < np; ++k) rhs_[k] = d_[static_cast<size_t>(P_[static_cast<size_t>(k)])];
  sol_ = ldlt_.solve(rhs_);
  for (int k = 0; k < np; ++k) z_[static_cast<size_t>(P_[static_cast<size_t>(k)])] = sol_[k];
  return true;
}

bool BlockQPSolver::solve(const BlockQP& p, double* x, int max_iterations) {
  const int nr = p.robots, m = p.rows();
  const auto mu = static_cast<size_t>(m);
  iterations_ = 0;
  failure_ = "";
  Hinv_.resize(3 * static_cast<size_t>(nr));
  for (int r = 0; r < nr; ++r) {
    const double* h = p.H.data() + 3 * r;
    const double det = h[0] * h[2] - h[1] * h[1];
    if (!(det > 1e-14 * (h[0] + h[2]) * (h[0] + h[2]))) { failure_ = "a robot the equality level does not fix"; return false; }
    double* hi = Hinv_.data() + 3 * r;
    hi[0] = h[2] / det;
    hi[1] = -h[1] / det;
    hi[2] = h[0] / det;
  }
  w_.resize(4 * mu);
  d_.resize(mu);
  lam_.assign(mu, 0.0);
  z_.assign(mu, 0.0);
  inP_.assign(mu, 0);
  P_.clear();
  for (size_t i = 0; i < mu; ++i) {
    const double* gi = p.g.data() + 4 * i;
    double* wi = w_.data() + 4 * i;
    const int rs[2] = {p.ra[i], p.rb[i]};
    double gv = 0.0;
    for (int s = 0; s < 2; ++s) {
      if (rs[s] < 0) {
        wi[2 * s] = wi[2 * s + 1] = 0.0;
        continue;
      }
      const double* hi = Hinv_.data() + 3 * rs[s];
      wi[2 * s] = hi[0] * gi[2 * s] + hi[1] * gi[2 * s + 1];
      wi[2 * s + 1] = hi[1] * gi[2 * s] + hi[2] * gi[2 * s + 1];
      gv += gi[2 * s] * p.v[2 * static_cast<size_t>(rs[s])] + gi[2 * s + 1] * p.v[2 * static_cast<size_t>(rs[s]) + 1];
    }
    d_[i] = p.c[i] - gv;
    if (!warm_.empty() && std::binary_search(warm_.begin(), warm_.end(), p.key[i])) {
      inP_[i] = 1;
      P_.push_back(static_cast<int>(i));
    }
  }
  auto primal = [&]() {
    std::copy(p.v.begin(), p.v.end(), x);
    for (int i : P_) {
      const auto iu = static_cast<size_t>(i);
      const double l = lam_[iu];
      const double* wi = w_.data() + 4 * iu;
      x[2 * p.ra[iu]] += l * wi[0];
      x[2 * p.ra[iu] + 1] += l * wi[1];
      if (p.rb[iu] >= 0) {
        x[2 * p.rb[iu]] += l * wi[2];
        x[2 * p.rb[iu] + 1] += l * wi[3];
      }
    }
  };
  auto slack = [&](size_t i, double& scale) {
    const double* gi = p.g.data() + 4 * i;
    const int a = p.ra[i], b = p.rb[i];
    double s = gi[0] * x[2 * a] + gi[1] * x[2 * a + 1];
    scale = std::abs(p.c[i]) + std::abs(gi[0] * x[2 * a]) + std::abs(gi[1] * x[2 * a + 1]);
    if (b >= 0) {
      s += gi[2] * x[2 * b] + gi[3] * x[2 * b + 1];
      scale += std::abs(gi[2] * x[2 * b]) + std::abs(gi[3] * x[2 * b + 1]);
    }
    return s - p.c[i];
  };
  bool multi = true;  // add every violated row at once until a batch makes no progress
  bool warm = !P_.empty();
  // warm start: the previous active rows, less those whose multiplier comes out negative,
  // until every multiplier is positive (λ ≥ 0 is a feasible dual point to start from)
  while (warm && !P_.empty()) {
    if (++iterations_ > max_iterations) { failure_ = "iteration cap"; return false; }
    if (!factor_solve(p)) {
      for (int i : P_) inP_[static_cast<size_t>(i)] = 0;
      P_.clear();
      break;
    }
    size_t w = 0;
    for (size_t k = 0; k < P_.size(); ++k) {
      const auto iu = static_cast<size_t>(P_[k]);
      if (z_[iu] > 0.0) P_[w++] = P_[k];
      else inP_[iu] = 0;
    }
    const bool done = w == P_.size();
    P_.resize(w);
    if (done) {
      for (int i : P_) lam_[static_cast<size_t>(i)] = z_[static_cast<size_t>(i)];
      break;
    }
  }
  warm = false;
  int fresh_row = -1;  // single mode: the row just added
  bool retry_multi = false;
  int added = 0;      // rows added by the last outer iteration
  std::vector<int>& P = P_;
  viol_.reserve(mu);
  while (true) {
    // Lawson-Hanson inner loop: from λ ≥ 0 (supported on P) towards the subproblem optimum
    int fresh_kept = 0;
    while (!P.empty()) {
      if (++iterations_ > max_iterations) { failure_ = "iteration cap"; return false; }
      if (!factor_solve(p)) {
        if (!multi && fresh_row >= 0) {
          // the new row j is dependent on P's rows: the dual direction δ = e_j − μ (M_PP μ = M_Pj)
          // has zero curvature and slope s_j < 0; step along it until a multiplier of P reaches
          // zero (none: the primal is infeasible), then swap that row for j
          const auto j = static_cast<size_t>(fresh_row);
          P.pop_back();
          inP_[j] = 0;
          if (!factor_solve(p, false)) { failure_ = "singular exchange"; return false; }
          const int np = static_cast<int>(P.size());
          rhs_.resize(np);
          for (int k = 0; k < np; ++k) rhs_[k] = cross(p, static_cast<size_t>(P[static_cast<size_t>(k)]), j);
          sol_ = ldlt_.solve(rhs_);
          double t = std::numeric_limits<double>::infinity();
          for (int k = 0; k < np; ++k) {
            const double muk = sol_[k];
            if (muk > 1e-12) t = std::min(t, lam_[static_cast<size_t>(P[static_cast<size_t>(k)])] / muk);
          }
          if (!std::isfinite(t)) { failure_ = "the rows cannot all hold (dual ray)"; return false; }  // a ray of the dual: the rows cannot all hold
          for (int k = 0; k < np; ++k) {
            const auto iu = static_cast<size_t>(P[static_cast<size_t>(k)]);
            lam_[iu] -= t * sol_[k];
          }
          size_t w = 0;
          bool removed = false;
          for (size_t k = 0; k < P.size(); ++k) {
            const auto iu = static_cast<size_t>(P[k]);
            if (!removed && sol_[static_cast<Eigen::Index>(k)] > 1e-12 &&
                lam_[iu] <= 1e-14 * (1.0 + t * sol_[static_cast<Eigen::Index>(k)])) {
              lam_[iu] = 0.0;
              inP_[iu] = 0;
              removed = true;
            } else {
              if (lam_[iu] < 0.0) lam_[iu] = 0.0;
              P[w++] = P[k];
            }
          }
          P.resize(w);
          lam_[j] = t;
          inP_[j] = 2;
          P.push_back(fresh_row);
          fresh_row = -1;  // P is independent again; the inner loop goes on from here
          continue;
        }
        if (warm && added == 0) {  // the kept active set no longer fits: start cold
          for (int i : P) {
            inP_[static_cast<size_t>(i)] = 0;
            lam_[static_cast<size_t>(i)] = 0.0;
          }
          P.clear();
          warm = false;
          break;
        }
        if (!multi || added == 0) { failure_ = "dependent active rows"; return false; }
        // the batch made the active rows dependent: undo it, add only its most violated row
        multi = false;
        size_t w = 0;
        int first = -1;
        for (size_t k = 0; k < P.size(); ++k) {
          const auto iu = static_cast<size_t>(P[k]);
          if (inP_[iu] == 2) {
            if (first < 0) first = P[k];
            inP_[iu] = 0;
            lam_[iu] = 0.0;
          } else {
            P[w++] = P[k];
          }
        }
        P.resize(w);
        if (first >= 0) {  // P's batch order is most violated first
          inP_[static_cast<size_t>(first)] = 2;
          P.push_back(first);
          fresh_row = first;
        }
        added = 0;
        continue;
      }
      double alpha = 1.0;
      for (int i : P) {
        const auto iu = static_cast<size_t>(i);
        if (z_[iu] <= 0.0) alpha = std::min(alpha, lam_[iu] / (lam_[iu] - z_[iu]));
      }
      if (alpha >= 1.0) {
        for (int i : P) lam_[static_cast<size_t>(i)] = z_[static_cast<size_t>(i)];
        break;
      }
      for (int i : P) {
        const auto iu = static_cast<size_t>(i);
        lam_[iu] += alpha * (z_[iu] - lam_[iu]);
      }
      // drop the rows whose multiplier reached zero (at least the blocking one)
      size_t w = 0;
      for (size_t k = 0; k < P.size(); ++k) {
        const auto iu = static_cast<size_t>(P[k]);
        if (lam_[iu] <= 0.0 || (z_[iu] <= 0.0 && lam_[iu] <= 1e-15 * (1.0 + std::abs(z_[iu])))) {
          lam_[iu] = 0.0;
          inP_[iu] = 0;
        } else {
          P[w++] = P[k];
        }
      }
      P.resize(w);
    }
    fresh_row = -1;
    fresh_kept = 0;
    for (int i : P)
      if (inP_[static_cast<size_t>(i)] == 2) ++fresh_kept;
    for (int i : P) inP_[static_cast<size_t>(i)] = 1;
    primal();
    // rows outside P that are violated
    if (multi && added > 0 && fresh_kept == 0) multi = false;  // the batch was undone: one row at a time
    else if (retry_multi) multi = true;                          // one single step, then batches again
    retry_multi = false;
    // violated rows outside P, most violated first; a batch takes at most one new row per robot
    // (rows on one robot beyond two are dependent)
    viol_.clear();
    for (size_t i = 0; i < mu; ++i) {
      if (inP_[i]) continue;
      double scale = 0.0;
      const double s = slack(i, scale);
      if (s < -1e-12 * (1.0 + scale)) viol_.emplace_back(s, static_cast<int>(i));
    }
    if (viol_.empty()) break;  // KKT: λ ≥ 0, every row feasible, λ_i > 0 only on rows at their bound
    added = 0;
    if (multi) {
      std::sort(viol_.begin(), viol_.end());
      mark_.assign(static_cast<size_t>(nr), 0);
      for (const auto& vi : viol_) {
        const auto i = static_cast<size_t>(vi.second);
        const int a = p.ra[i], b = p.rb[i];
        if (mark_[static_cast<size_t>(a)] || (b >= 0 && mark_[static_cast<size_t>(b)])) continue;
        mark_[static_cast<size_t>(a)] = 1;
        if (b >= 0) mark_[static_cast<size_t>(b)] = 1;
        inP_[i] = 2;
        P.push_back(vi.second);
        ++added;
      }
    } else {
      const auto worst = std::min_element(viol_.begin(), viol_.end());
      inP_[static_cast<size_t>(worst->second)] = 2;
      P.push_back(worst->second);
      fresh_row = worst->second;
      retry_multi = true;
    }
    if (iterations_ > max_iterations) { failure_ = "iteration cap"; return false; }
  }
  warm_.clear();
  for (int i : P) warm_.push_back(p.key[static_cast<size_t>(i)]);
  std::sort(warm_.begin(), warm_.end());
  return true;
}

}  // namespace detail
}  // namespace teamstack
