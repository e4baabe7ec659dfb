// SparseQP (cpp/include/teamstack/sparse_qp.hpp) against closed forms and an independent
// reference: the optimum of a small strictly convex QP found by enumerating every working set
// (each row free, at its lower or at its upper bound), solving that equality-constrained
// problem by its KKT system and keeping the one that is primal feasible with multipliers of
// the right signs. Also: infeasible bounds, degenerate rows, warm starts across shape
// changes, the fast path of solve_hierarchy against the general path.
#include <cmath>
#include <cstdio>
#include <algorithm>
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

// The warm start by content: a sequence of problems whose rows are perturbed, permuted,
// dropped and added between solves (and whose column count changes once), each solved by
// one warm SparseQP and by a fresh one; the optima must agree (the QP is strictly convex: any
// start gives the same x) and satisfy the KKT conditions. Rows are pairs of "robots" (4
// entries) and per-robot rows (2 entries), so patterns repeat within a robot; some rows are
// written negated (−a x ≥ −hi, the same row's pattern with the opposite direction), some
// duplicated with a nearby direction. A pure permutation is solved in one iteration (the
// held rows are found by content, not by index).
static void warm_start_by_content() {
  std::mt19937 gen(21);
  std::normal_distribution<double> N01(0.0, 1.0);
  std::uniform_real_distribution<double> U(0.0, 1.0);
  struct Row {
    std::vector<int> idx;
    std::vector<double> val;
    double lo, hi;
  };
  int robots = 8;
  std::vector<Row> rows;
  auto add_pair = [&](int a, int b) {
    const double th = 2 * M_PI * U(gen);
    const double c = std::cos(th), s = std::sin(th);
    rows.push_back({{2 * a, 2 * a + 1, 2 * b, 2 * b + 1}, {c, s, -c, -s}, -0.3 * U(gen) - 0.05, inf});
  };
  auto add_single = [&](int a) {
    const double th = 2 * M_PI * U(gen);
    rows.push_back({{2 * a, 2 * a + 1}, {std::cos(th), std::sin(th)}, -inf, 0.2 + 0.3 * U(gen)});
  };
  for (int a = 0; a < robots; ++a) {
    for (int k = 0; k < 3; ++k) add_single(a);
    for (int b = a + 1; b < robots; ++b)
      if (U(gen) < 0.4) add_pair(a, b);
  }
  SparseQP warm;
  Eigen::VectorXd t;
  int permutation_steps = 0, one_iteration = 0;
  for (int step = 0; step < 60; ++step) {
    if (step == 30) {  // two more robots: the column count changes, the held rows stay
      robots += 2;
      for (int b = 0; b < robots - 2; ++b) add_pair(robots - 1, b);
      add_single(robots - 2);
    }
    const int n = 2 * robots;
    const bool permute_only = step % 5 == 4;
    if (!permute_only && step > 0) {
      for (Row& r : rows) {  // drift: directions turn a little, bounds move
        for (double& v : r.val) v += 0.02 * N01(gen);
        if (std::isfinite(r.lo)) r.lo += 0.02 * N01(gen);
        if (std::isfinite(r.hi)) r.hi += 0.02 * N01(gen);
      }
      for (size_t i = 0; i < rows.size();)  // drop some rows, add others
        if (U(gen) < 0.08) rows.erase(rows.begin() + static_cast<long>(i));
        else ++i;
      for (int k = 0; k < 3; ++k) {
        const int a = static_cast<int>(U(gen) * robots), b = static_cast<int>(U(gen) * robots);
        if (a != b) add_pair(a, b);
        else add_single(a);
      }
      // one row written negated, one duplicated with a nearby direction
      Row& r = rows[static_cast<size_t>(U(gen) * rows.size())];
      for (double& v : r.val) v = -v;
      std::swap(r.lo, r.hi);
      r.lo = -r.lo;
      r.hi = -r.hi;
      Row d = rows[static_cast<size_t>(U(gen) * rows.size())];
      for (double& v : d.val) v += 0.1 * N01(gen);
      rows.push_back(d);
    }
    std::shuffle(rows.begin(), rows.end(), gen);
    if (t.size() != n || !permute_only) t = Eigen::VectorXd::NullaryExpr(n, [&]() { return 1.5 * N01(gen); });
    SparseRows A;
    A.clear(n);
    Eigen::VectorXd lo(static_cast<Eigen::Index>(rows.size())), hi(lo.size());
    for (size_t i = 0; i < rows.size(); ++i) {
      A.push_row(rows[i].idx.data(), rows[i].val.data(), static_cast<int>(rows[i].idx.size()));
      lo[static_cast<Eigen::Index>(i)] = rows[i].lo;
      hi[static_cast<Eigen::Index>(i)] = rows[i].hi;
    }
    warm.set_identity_objective(n);
    SparseQP fresh;
    fresh.set_identity_objective(n);
    Eigen::VectorXd xw(n), xf(n);
    SparseQPReport rw, rf;
    const bool ow = warm.solve(A, lo.data(), hi.data(), t.data(), xw.data(), rw);
    const bool of = fresh.solve(A, lo.data(), hi.data(), t.data(), xf.data(), rf);
    const std::string at = " (step " + std::to_string(step) + ")";
    CHECK(ow == of && !rw.infeasible && !rw.hit_cap, "warm and fresh solves agree on the outcome" + at);
    if (!ow || !of) continue;
    CHECK((xw - xf).norm() < 1e-10 * (1.0 + xf.norm()), "warm x = fresh x" + at);
    Eigen::VectorXd g = xw - t;  // stationarity: x − t = Σ λ_q (−side_q) a_q ... (sign: side)
    for (size_t q = 0; q < rw.rows.size(); ++q) {
      const int r = rw.rows[q];
      CHECK(rw.multipliers[q] >= -1e-12, "multiplier sign" + at);
      const double b = rw.sides[q] > 0 ? hi[r] : lo[r];
      CHECK(std::abs(A.dot(r, xw.data()) - b) < 1e-9 * (1.0 + std::abs(b)), "held row on its bound" + at);
      for (int e = A.start[static_cast<size_t>(r)]; e < A.start[static_cast<size_t>(r) + 1]; ++e)
        g[A.index[static_cast<size_t>(e)]] += rw.sides[q] * rw.multipliers[q] * A.value[static_cast<size_t>(e)];
    }
    CHECK(g.norm() < 1e-9 * (1.0 + t.norm()), "stationarity of the warm solve" + at);
    for (int r = 0; r < A.rows(); ++r) {
      const double v = A.dot(r, xw.data());
      CHECK(v >= lo[r] - 1e-9 * (1 + std::abs(lo[r])) && v <= hi[r] + 1e-9 * (1 + std::abs(hi[r])), "feasible" + at);
    }
    if (permute_only) {
      ++permutation_steps;
      one_iteration += rw.iterations == 1;
    }
  }
  // Dense rows (one pattern for all): the search by pattern within its budget; a coupled
  // objective (J not the identity); rows turned, permuted and resized between solves.
  {
    const int n = 6;
    Eigen::MatrixXd Jd = Eigen::MatrixXd::NullaryExpr(n + 2, n, [&]() { return N01(gen); });
    SparseQP dense;
    CHECK(dense.set_objective(csr(Jd)), "dense objective accepted");
    Eigen::MatrixXd A = Eigen::MatrixXd::NullaryExpr(40, n, [&]() { return N01(gen); });
    for (int step = 0; step < 30; ++step) {
      A += 0.03 * Eigen::MatrixXd::NullaryExpr(A.rows(), n, [&]() { return N01(gen); });
      std::vector<int> perm(static_cast<size_t>(A.rows()));
      for (size_t i = 0; i < perm.size(); ++i) perm[i] = static_cast<int>(i);
      std::shuffle(perm.begin(), perm.end(), gen);
      const int m = static_cast<int>(A.rows()) - (step % 3 == 0 ? 3 : 0);
      Eigen::MatrixXd B(m, n);
      for (int i = 0; i < m; ++i) B.row(i) = A.row(perm[static_cast<size_t>(i)]);
      A = B;
      Eigen::VectorXd lo = Eigen::VectorXd::Constant(m, -inf), hi = Eigen::VectorXd::Constant(m, 0.3);
      const Eigen::VectorXd t = Eigen::VectorXd::NullaryExpr(n + 2, [&]() { return 3.0 * N01(gen); });
      SparseQP fresh;
      CHECK(fresh.set_objective(csr(Jd)), "dense objective accepted (fresh)");
      Eigen::VectorXd xw(n), xf(n);
      SparseQPReport rw, rf;
      const SparseRows R = csr(B);
      const bool ow = dense.solve(R, lo.data(), hi.data(), t.data(), xw.data(), rw);
      const bool of = fresh.solve(R, lo.data(), hi.data(), t.data(), xf.data(), rf);
      CHECK(ow && of && (xw - xf).norm() < 1e-10 * (1.0 + xf.norm()),
            "dense rows: warm x = fresh x (step " + std::to_string(step) + ")");
    }
  }
  CHECK(permutation_steps == 12 && one_iteration == permutation_steps,
        "permuted rows: the warm start finds the held rows (" + std::to_string(one_iteration) + " of " +
            std::to_string(permutation_steps) + " in one iteration)");
}

int main() {
  closed_forms();
  random_against_enumeration();
  fast_path_matches_general_path();
  warm_start_by_content();
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
