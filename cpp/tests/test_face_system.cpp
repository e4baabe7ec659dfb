// The linear system of LeastViolation's face's limit (cpp/src/face_system.hpp) on random
// instances shaped like a crowd's jam (pair rows on two robots' velocities, speed-like rows on
// one), against two independent references:
//  - a dense solve of the same unregularized KKT system K_0 (Eigen's FullPivLU, K_0 assembled
//    here from the rows), to the accuracy K_0's condition number allows, and a backward error
//    (‖K_0 sol − rhs‖ relative to ‖K_0‖ ‖sol‖ + ‖rhs‖) at round-off;
//  - what the face's limit solved it with before (Eigen's SimplicialLDLT in AMD order on K_δ,
//    refined against K_0 the same way), to the same accuracy;
// the factor's inertia (quasi-definite: n positive pivots, nv + nw negative, Sylvester's law);
// with a held row duplicated (K_0 singular, the case δ is for) the x part against the dense
// solve without the duplicate and the two multipliers summing to its one; and no allocation
// once warm.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "../src/face_system.hpp"
#include "check.hpp"

#include "alloc_counter.hpp"

using namespace teamstack;
using Eigen::MatrixXd;
using Eigen::VectorXd;

namespace {

struct Instance {
  SparseRows rows;    // n = rows.cols columns
  std::vector<int> src;  // the system's rows: nv level rows, then nw held rows
  int nv = 0, nw = 0;
  double eps = 0, delta = 0;
  VectorXd rhs;
};

// N robots (2N columns); m rows, each a pair row (4 entries) or a single-robot row (2);
// nv of them as the level's violated rows, nw (distinct robots' single rows or pair rows) held.
Instance make(std::mt19937& g, int N, int nv, int nw, double eps_rel, bool duplicate) {
  Instance I;
  const int n = 2 * N;
  I.rows.clear(n);
  std::uniform_int_distribution<int> robot(0, N - 1);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  auto push = [&](bool pair) {
    const int i = robot(g);
    int j = robot(g);
    while (pair && j == i) j = robot(g);
    const double a = u(g) * M_PI, r = 0.5 + 0.5 * std::abs(u(g));
    const double c = r * std::cos(a), s = r * std::sin(a);
    if (pair) {
      const int idx[4] = {2 * i, 2 * i + 1, 2 * j, 2 * j + 1};
      const double val[4] = {c, s, -c, -s};
      I.rows.push_row(idx, val, 4);
    } else {
      const int idx[2] = {2 * i, 2 * i + 1};
      const double val[2] = {c, s};
      I.rows.push_row(idx, val, 2);
    }
    I.src.push_back(I.rows.rows() - 1);
  };
  for (int k = 0; k < nv; ++k) push(u(g) < 0.7);
  for (int k = 0; k < nw; ++k) push(u(g) < 0.3);
  I.nv = nv;
  I.nw = nw;
  if (duplicate && nw > 0) {  // the last held row again (the same bound in rhs below)
    I.src.push_back(I.src.back());
    ++I.nw;
  }
  double big = 0.0;
  for (int r = 0; r < I.rows.rows(); ++r) {
    double s2 = 0.0;
    for (int e = I.rows.start[r]; e < I.rows.start[r + 1]; ++e) s2 += I.rows.value[e] * I.rows.value[e];
    big = std::max(big, s2);
  }
  I.eps = eps_rel * big;
  I.delta = I.eps;
  const int M = n + I.nv + I.nw;
  I.rhs.resize(M);
  for (int l = 0; l < n; ++l) I.rhs[l] = I.eps * u(g);  // ε_F x_c
  for (int k = 0; k < I.nv + I.nw; ++k) I.rhs[n + k] = u(g);
  if (duplicate && nw > 0) I.rhs[M - 1] = I.rhs[M - 2];
  return I;
}

// K with the held rows' diagonal −d (d = δ: K_δ, d = 0: K_0), dense, from the rows.
MatrixXd dense_K(const Instance& I, double d) {
  const int n = I.rows.cols, M = n + I.nv + I.nw;
  MatrixXd K = MatrixXd::Zero(M, M);
  for (int l = 0; l < n; ++l) K(l, l) = I.eps;
  for (int k = 0; k < I.nv + I.nw; ++k) {
    const int r = n + k, i = I.src[static_cast<size_t>(k)];
    for (int e = I.rows.start[i]; e < I.rows.start[i + 1]; ++e) {
      K(r, I.rows.index[e]) += I.rows.value[e];
      K(I.rows.index[e], r) += I.rows.value[e];
    }
    K(r, r) = k < I.nv ? -1.0 : -d;
  }
  return K;
}

// The face's limit's solve as it was (Eigen SimplicialLDLT, AMD order, on K_δ; refined
// against K_0 while the residual halves).
VectorXd eigen_solve(const Instance& I) {
  const MatrixXd Kd = dense_K(I, I.delta), K0 = dense_K(I, 0.0);
  const Eigen::SparseMatrix<double> S = Kd.sparseView();
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt(S);
  VectorXd sol = ldlt.solve(I.rhs);
  double last = INFINITY;
  for (int it = 0; it < 10; ++it) {
    const VectorXd r = I.rhs - K0 * sol;
    const double rn = r.lpNorm<Eigen::Infinity>();
    if (!(rn < 0.5 * last)) break;
    last = rn;
    sol += ldlt.solve(r);
  }
  return sol;
}

double inf_norm(const MatrixXd& A) { return A.cwiseAbs().rowwise().sum().maxCoeff(); }

}  // namespace

int main() {
  std::mt19937 g(20261215);
  const double u = 1.1e-16;
  double worst_dense = 0.0, worst_eigen = 0.0, worst_backward = 0.0, max_eigen = 0.0, max_kappa = 0.0;
  int cases = 0;
  detail::FaceSystem F;
  for (int c = 0; c < 240; ++c) {
    const int N = 4 + c % 37;
    const int nv = 1 + static_cast<int>(g() % static_cast<unsigned>(3 * N));
    const int nw = static_cast<int>(g() % static_cast<unsigned>(N / 2 + 1));
    const double eps_rel = c % 3 == 0 ? 1e-4 : 1e-8;  // the face's own ε_F: 1e-8
    const Instance I = make(g, N, nv, nw, eps_rel, false);
    const int n = I.rows.cols, M = n + I.nv + I.nw;
    CHECK(F.factor(I.rows, I.src.data(), I.nv, I.nw, I.eps, I.delta), "factor: quasi-definite K_δ");
    CHECK(F.size() == M, "size");
    int pos = 0, neg = 0;
    for (int k = 0; k < M; ++k) pos += F.ldlt().pivot(k) > 0, neg += F.ldlt().pivot(k) < 0;
    CHECK(pos == n && neg == I.nv + I.nw, "inertia: n positive pivots, nv + nw negative");
    VectorXd sol(M);
    CHECK(F.solve(I.rhs.data(), sol.data()), "solve");
    const MatrixXd K0 = dense_K(I, 0.0);
    Eigen::FullPivLU<MatrixXd> lu(K0);
    if (lu.rank() < M) continue;  // K_0 singular (dependent held rows by chance): the dense reference has none
    ++cases;
    const VectorXd ref = lu.solve(I.rhs);
    const double kappa = inf_norm(K0) * inf_norm(lu.inverse());
    const double scale = ref.lpNorm<Eigen::Infinity>();
    const double e_dense = (sol - ref).lpNorm<Eigen::Infinity>() / scale;
    const double e_eigen = (sol - eigen_solve(I)).lpNorm<Eigen::Infinity>() / scale;
    const double backward = (K0 * sol - I.rhs).lpNorm<Eigen::Infinity>() /
                            (inf_norm(K0) * sol.lpNorm<Eigen::Infinity>() + I.rhs.lpNorm<Eigen::Infinity>());
    // forward error allowed: 100 u κ(K_0) (the reference carries an error of that order too)
    CHECK(e_dense <= 100 * u * kappa, "against the dense solve: " + std::to_string(e_dense) + " > 100 u κ, κ = " +
                                          std::to_string(kappa));
    CHECK(e_eigen <= 100 * u * kappa, "against Eigen's SimplicialLDLT: " + std::to_string(e_eigen));
    CHECK(backward <= 100 * u, "backward error " + std::to_string(backward));
    worst_dense = std::max(worst_dense, e_dense / (u * kappa));
    worst_eigen = std::max(worst_eigen, e_eigen / (u * kappa));
    worst_backward = std::max(worst_backward, backward / u);
    max_eigen = std::max(max_eigen, e_eigen);
    max_kappa = std::max(max_kappa, kappa);
  }
  std::printf("%d random faces (κ(K_0) up to %.2g): worst error against the dense solve %.2g u κ, against "
              "Eigen's SimplicialLDLT %.2g u κ (relative difference up to %.2g), worst backward error %.2g u\n",
              cases, max_kappa, worst_dense, worst_eigen, max_eigen, worst_backward);
  CHECK(cases >= 200, "most random faces have a nonsingular K_0");
  // A held row twice (K_0 singular; δ > 0 keeps K_δ's pivots off zero): x as without the
  // duplicate, and the two multipliers sum to its one.
  double worst_dup = 0.0;
  int dropped = 0;
  for (int c = 0; c < 60; ++c) {
    const int N = 5 + c % 20;
    Instance I = make(g, N, 1 + static_cast<int>(g() % static_cast<unsigned>(2 * N)), 1 + c % (N / 2), 1e-8, true);
    const int n = I.rows.cols, M = n + I.nv + I.nw;
    CHECK(F.factor(I.rows, I.src.data(), I.nv, I.nw, I.eps, I.delta), "factor with a duplicated held row");
    VectorXd sol(M);
    CHECK(F.solve(I.rhs.data(), sol.data()), "solve with a duplicated held row");
    CHECK(F.ldlt().dropped() <= 1, "at most the duplicate's pivot dropped");
    dropped += F.ldlt().dropped();
    Instance J = I;  // without the duplicate
    J.src.pop_back();
    --J.nw;
    J.rhs.conservativeResize(M - 1);
    const MatrixXd K0 = dense_K(J, 0.0);
    Eigen::FullPivLU<MatrixXd> lu(K0);
    if (lu.rank() < M - 1) continue;
    const VectorXd ref = lu.solve(J.rhs);
    const double kappa = inf_norm(K0) * inf_norm(lu.inverse());
    const double ex = (sol.head(n) - ref.head(n)).lpNorm<Eigen::Infinity>() / ref.lpNorm<Eigen::Infinity>();
    const double enu = std::abs(sol[M - 1] + sol[M - 2] - ref[M - 2]) / ref.lpNorm<Eigen::Infinity>();
    CHECK(ex <= 100 * u * kappa && enu <= 100 * u * kappa,
          "duplicated held row: x " + std::to_string(ex) + ", ν " + std::to_string(enu) + ", κ " + std::to_string(kappa));
    worst_dup = std::max(worst_dup, std::max(ex, enu) / (u * kappa));
  }
  std::printf("a held row duplicated: worst error of x and of the summed multipliers %.2g u κ (%d of 60 with the "
              "duplicate's pivot 0 by cancellation, dropped)\n", worst_dup, dropped);
  // Warm (grown to the largest system seen above), the same and smaller systems allocate nothing.
  {
    std::mt19937 h(7);
    std::vector<Instance> set;
    for (int c = 0; c < 20; ++c) set.push_back(make(h, 10 + c, 2 * (10 + c), 3, 1e-8, c % 4 == 0));
    std::vector<double> sol(1000);
    for (const Instance& I : set) F.factor(I.rows, I.src.data(), I.nv, I.nw, I.eps, I.delta);
    const long before = g_allocations.load();
    bool ok = true;
    for (int r = 0; r < 3; ++r)
      for (const Instance& I : set)
        ok = F.factor(I.rows, I.src.data(), I.nv, I.nw, I.eps, I.delta) && F.solve(I.rhs.data(), sol.data()) && ok;
    const long a = g_allocations.load() - before;
    std::printf("warm: %ld allocations in 60 factorizations and solves\n", a);
    CHECK(ok && a == 0, "warm face systems allocate nothing");
  }
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
