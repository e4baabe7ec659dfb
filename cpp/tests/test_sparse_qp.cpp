// SparseQP (cpp/include/teamstack/sparse_qp.hpp) against closed forms and an independent
// reference: the optimum of a small strictly convex QP found by enumerating every working set
// (each row free, at its lower or at its upper bound), solving that equality-constrained
// problem by its KKT system and keeping the one that is primal feasible with multipliers of
// the right signs. Also: infeasible bounds, degenerate rows, warm starts across shape
// changes, the fast path of solve_hierarchy against the general path.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <random>
#include <vector>

#include <Eigen/Dense>

#include "check.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/sparse_qp.hpp"

using namespace teamstack;

static const double inf = std::numeric_limits<double>::infinity();

static SparseRows csr(const Eigen::MatrixXd& M) {
  SparseRows R;
  R.clear(static_cast<int>(M.cols()));
  for (int i = 0; i < M.rows(); ++i) R.push_dense_row(M, i);
  return R;
}

// Enumeration reference: returns false when no working set is optimal (infeasible bounds).
static bool brute_force(const Eigen::MatrixXd& J, const Eigen::VectorXd& t, const Eigen::MatrixXd& A,
                        const Eigen::VectorXd& lo, const Eigen::VectorXd& hi, Eigen::VectorXd& x) {
  const int n = static_cast<int>(J.cols()), m = static_cast<int>(A.rows());
  const Eigen::MatrixXd H = J.transpose() * J;
  const Eigen::VectorXd c = J.transpose() * t;
  int combos = 1;
  for (int i = 0; i < m; ++i) combos *= 3;
  double best = inf;
  for (int code = 0; code < combos; ++code) {
    std::vector<int> rows, side;
    int cc = code;
    bool ok = true;
    for (int i = 0; i < m; ++i, cc /= 3) {
      const int s = cc % 3;  // 0 free, 1 lower, 2 upper
      if (s == 1 && !std::isfinite(lo[i])) ok = false;
      if (s == 2 && !std::isfinite(hi[i])) ok = false;
      if (s) rows.push_back(i), side.push_back(s);
    }
    if (!ok) continue;
    const int k = static_cast<int>(rows.size());
    if (k > n) continue;
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + k, n + k);
    Eigen::VectorXd rhs(n + k);
    K.topLeftCorner(n, n) = H;
    rhs.head(n) = c;
    for (int q = 0; q < k; ++q) {
      K.block(0, n + q, n, 1) = A.row(rows[q]).transpose();
      K.block(n + q, 0, 1, n) = A.row(rows[q]);
      rhs[n + q] = side[q] == 1 ? lo[rows[q]] : hi[rows[q]];
    }
    Eigen::FullPivLU<Eigen::MatrixXd> lu(K);
    if (lu.rank() < n + k) continue;
    const Eigen::VectorXd z = lu.solve(rhs);
    const Eigen::VectorXd xz = z.head(n);
    // H x − c + Σ ν_q a_q = 0: at lower ν <= 0, at upper ν >= 0
    for (int q = 0; q < k && ok; ++q) ok = side[q] == 1 ? z[n + q] <= 1e-9 : z[n + q] >= -1e-9;
    const Eigen::VectorXd v = A * xz;
    for (int i = 0; i < m && ok; ++i) ok = v[i] >= lo[i] - 1e-9 && v[i] <= hi[i] + 1e-9;
    if (!ok) continue;
    const double f = 0.5 * (J * xz - t).squaredNorm();
    if (f < best) best = f, x = xz;
  }
  return best < inf;
}

static void random_against_enumeration() {
  std::mt19937 gen(11);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  int feasible = 0, infeasible = 0;
  SparseQP qp;  // one solver for all problems: warm starts across shape changes
  for (int trial = 0; trial < 400; ++trial) {
    const int n = 2 + trial % 4, m = 1 + static_cast<int>(U(gen) * 6);
    Eigen::MatrixXd J;
    if (trial % 3 == 0) {
      J = Eigen::MatrixXd::Identity(n, n);
    } else if (trial % 3 == 1) {  // block diagonal: 2 x 2 blocks
      J = Eigen::MatrixXd::Zero(n + 1, n);
      for (int c = 0; c < n; c += 2)
        for (int r = c; r < std::min(c + 2, n); ++r)
          for (int s = c; s < std::min(c + 2, n); ++s) J(r, s) = N01(gen) + (r == s ? 2.0 : 0.0);
      J(n, 0) = N01(gen);
    } else {
      J = Eigen::MatrixXd::NullaryExpr(n + 2, n, [&]() { return N01(gen); });
    }
    Eigen::MatrixXd A = Eigen::MatrixXd::NullaryExpr(m, n, [&]() { return U(gen) < 0.5 ? N01(gen) : 0.0; });
    Eigen::VectorXd lo(m), hi(m), t = Eigen::VectorXd::NullaryExpr(J.rows(), [&]() { return 3 * N01(gen); });
    for (int i = 0; i < m; ++i) {
      lo[i] = N01(gen) - 1.0;
      hi[i] = lo[i] + 2.0 * U(gen);
      if (U(gen) < 0.25) lo[i] = -inf;
      else if (U(gen) < 0.25) hi[i] = inf;
    }
    if (trial % 7 == 0 && m >= 2) {  // degenerate: a repeated row, or its negative
      A.row(1) = (trial % 2 ? 1.0 : -1.0) * A.row(0);
      lo[1] = trial % 2 ? lo[0] : -hi[0];
      hi[1] = trial % 2 ? hi[0] : -lo[0];
    }
    if (trial % 5 == 0) A(0, 0) = 0.0, A.row(0).setZero();  // an empty row
    const bool is_identity = trial % 3 == 0;
    if (is_identity) qp.set_identity_objective(n);
    else CHECK(qp.set_objective(csr(J)), "objective accepted");
    const SparseRows R = csr(A);
    Eigen::VectorXd x(n), xr(n);
    SparseQPReport rep;
    const bool ok = qp.solve(R, lo.data(), hi.data(), t.data(), x.data(), rep);
    const bool ref = brute_force(J, t, A, lo, hi, xr);
    CHECK(x.allFinite(), "finite x");
    CHECK(!rep.hit_cap, "no cap on small problems");
    CHECK(ok == ref, "feasibility agrees with the enumeration (trial " + std::to_string(trial) + ")");
    if (ok && ref) {
      ++feasible;
      CHECK((x - xr).norm() < 1e-7 * (1.0 + xr.norm()), "x agrees with the enumeration (trial " + std::to_string(trial) +
                                                              ", diff " + std::to_string((x - xr).norm()) + ")");
      // KKT from the report: H x − Jᵀt = Σ λ_i (−side_i) a_i, λ >= 0, rows held at their side
      Eigen::VectorXd g = J.transpose() * (J * x - t);
      for (size_t q = 0; q < rep.rows.size(); ++q) {
        const int r = rep.rows[q];
        CHECK(rep.multipliers[q] >= -1e-9, "multiplier sign");
        g += rep.multipliers[q] * rep.sides[q] * A.row(r).transpose();
        const double b = rep.sides[q] > 0 ? hi[r] : lo[r];
        CHECK(std::abs(A.row(r).dot(x) - b) < 1e-9 * (1 + std::abs(b)), "working-set row on its bound");
      }
      CHECK(g.norm() < 1e-8 * (1.0 + (J.transpose() * t).norm()), "stationarity");
    }
    if (!ref) ++infeasible;
  }
  CHECK(feasible > 100 && infeasible > 10, "both kinds drawn: " + std::to_string(feasible) + " feasible, " +
                                               std::to_string(infeasible) + " infeasible");
}

static void closed_forms() {
  SparseQP qp;
  qp.set_identity_objective(2);
  Eigen::MatrixXd A(1, 2);
  A << 1, 1;
  const SparseRows R = csr(A);
  const double lo = -inf, hi = 1.0;
  Eigen::Vector2d t(2, 1), x;
  SparseQPReport rep;
  CHECK(qp.solve(R, &lo, &hi, t.data(), x.data(), rep), "projection solved");
  CHECK((x - Eigen::Vector2d(1, 0)).norm() < 1e-14, "projection onto x + y <= 1");
  CHECK(rep.rows.size() == 1 && rep.sides[0] == 1 && std::abs(rep.multipliers[0] - 1.0) < 1e-14, "its multiplier");
  // warm start: the same problem again takes one iteration
  CHECK(qp.solve(R, &lo, &hi, t.data(), x.data(), rep) && rep.iterations == 1, "warm start: one iteration");
  // infeasible: x >= 1 and x <= 0
  Eigen::MatrixXd B(2, 2);
  B << 1, 0, 1, 0;
  const double l2[2] = {1.0, -inf}, h2[2] = {inf, 0.0};
  CHECK(!qp.solve(csr(B), l2, h2, t.data(), x.data(), rep) && rep.infeasible && x.allFinite(), "infeasible detected");
  // many rows through one point (degenerate): x_i <= 0 written 5 times with scalings
  Eigen::MatrixXd C(6, 2);
  C << 1, 0, 2, 0, 0.5, 0, 1, 1, 0, 1, 3, 3;
  const double l6[6] = {-inf, -inf, -inf, -inf, -inf, -inf}, h6[6] = {0, 0, 0, 0, 0, 0};
  t << 1, 1;
  CHECK(qp.solve(csr(C), l6, h6, t.data(), x.data(), rep) && x.norm() < 1e-14, "degenerate vertex");
  // a full-rank objective with coupled columns; a rank-deficient one is refused
  Eigen::MatrixXd J(2, 2);
  J << 1, 1, 1, 2;
  CHECK(qp.set_objective(csr(J)), "coupled objective");
  Eigen::MatrixXd Jd(2, 2);
  Jd << 1, 2, 2, 4;
  CHECK(!qp.set_objective(csr(Jd)), "rank-deficient objective refused");
}

static void fast_path_matches_general_path() {
  std::mt19937 gen(3);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  SolverOptions general;
  general.fast_path = false;
  HierarchySolver fast_solver, general_solver(general);
  int used = 0, fell_back = 0, least = 0;
  for (int trial = 0; trial < 300; ++trial) {
    const int n = 2 + trial % 6;
    std::vector<Level> L;
    const int pre = 1 + trial % 2;
    for (int k = 0; k < pre; ++k) {
      const int m = 1 + static_cast<int>(U(gen) * 7);
      Eigen::MatrixXd A = Eigen::MatrixXd::NullaryExpr(m, n, [&]() { return U(gen) < 0.6 ? N01(gen) : 0.0; });
      Eigen::VectorXd lo(m), hi(m);
      for (int i = 0; i < m; ++i) {
        lo[i] = N01(gen) - 1.5;
        hi[i] = lo[i] + 3.0 * U(gen) + 1e-3;
        if (U(gen) < 0.3) lo[i] = -inf;
      }
      L.push_back(Level::bounds(A, lo, hi));
    }
    Eigen::MatrixXd J = trial % 2 ? Eigen::MatrixXd::NullaryExpr(n + 1, n, [&]() { return N01(gen); })
                                  : Eigen::MatrixXd(Eigen::MatrixXd::Identity(n, n));
    L.emplace_back(J, Eigen::VectorXd::NullaryExpr(J.rows(), [&]() { return 2 * N01(gen); }));
    L.push_back(Level::bounds(Eigen::MatrixXd::NullaryExpr(2, n, [&]() { return N01(gen); }), Eigen::Vector2d(-1, -1),
                              Eigen::Vector2d(1, 1)));
    L.emplace_back(Eigen::MatrixXd::NullaryExpr(1, n, [&]() { return N01(gen); }), Eigen::VectorXd::Ones(1));
    const HierarchyResult a = fast_solver.solve(L), b = general_solver.solve(L);
    used += a.fast_path;
    fell_back += a.fast_path_fallback;
    least += a.least_violation;
    CHECK(!a.least_violation || a.fast_path, "least violation is a fast-path answer");
    CHECK(!b.fast_path, "general path forced");
    CHECK((a.qdot - b.qdot).norm() < 1e-8 * (1 + b.qdot.norm()), "fast path q̇ = general path q̇ (trial " +
                                                                     std::to_string(trial) + ")");
    for (size_t k = 0; k < L.size(); ++k) {
      const LevelReport &x = a.levels[k], &y = b.levels[k];
      const double tol = 1e-8 * (1.0 + y.residual);
      CHECK(std::abs(x.slack_norm - y.slack_norm) < tol && std::abs(x.residual - y.residual) < tol,
            "slack and residual per level (trial " + std::to_string(trial) + ", level " + std::to_string(k) + ": " +
                std::to_string(x.slack_norm) + " " + std::to_string(y.slack_norm) + " " + std::to_string(x.residual) +
                " " + std::to_string(y.residual) + ", fast " + std::to_string(a.fast_path) + ")");
      CHECK(x.rank == y.rank && x.rows == y.rows, "rank per level");
      CHECK(x.active == y.active, "active rows per level (trial " + std::to_string(trial) + ")");
    }
  }
  // the infeasible prefixes are answered by the least-violation step; the general path only
  // for the few whose level optimum is not certified (ill-conditioned rows)
  std::printf("fast path vs general path: %d fast (%d after the least-violation step), %d fallbacks\n", used, least,
              fell_back);
  CHECK(used > 50 && least > 20 && fell_back * 5 < least,
        "outcomes drawn: " + std::to_string(used) + " fast, " + std::to_string(least) + " least violation, " +
            std::to_string(fell_back) + " fallbacks");
}

int main() {
  closed_forms();
  random_against_enumeration();
  fast_path_matches_general_path();
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
