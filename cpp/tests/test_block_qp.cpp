// The controller's block QP (cpp/src/block_qp.hpp) on sequences of jam-like problems: robots
// pulled through each other, each boxed by a polygon of single-robot rows around its previous
// velocity, pairs coupled by rows on two robots, with degenerate vertices (several rows
// through one point), duplicated rows and rows that are combinations of others. The answer is
// checked by the KKT conditions computed here from the problem data (λ ≥ 0, every row holds,
// complementarity, stationarity H(x − v) = Σ λ_i g_i): for a strictly convex QP they hold
// only at its unique minimizer. Also: a problem whose rows cannot all hold is refused, and a
// closed-form case (one robot, one binding row). Soft rows (μ_i > 0: the penalty w_i²/(2μ_i)
// on the row's slack w_i): a closed form (and one with the row violated by less than the
// hard rows' floor of 1e-12, resolved by proximal steps to round-off), small random problems against every active set
// solved densely (the KKT system of the penalized QP in x with w = μλ), and jams whose pair
// rows cannot all hold as hard rows, solved soft and checked by the penalized KKT conditions.
// Factor reuse (assume_same_rows): sequences where only v or c moves, answered from the kept
// factorization (counted), against a fresh solver and the KKT conditions. The base's ordering:
// on a jam whose working set moves far from the first base, every base's fill (Eigen's
// SimplicialLDLT in the base's order) against the refill rule, and the answers by KKT.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <random>
#include <string>
#include <vector>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>

#include "../src/block_qp.hpp"
#include "check.hpp"

using teamstack::detail::BlockQP;
using teamstack::detail::BlockQPSolver;

namespace {
struct BaseFill {
  int n;
  long nnz;  // strictly lower nonzeros of L in the base's order (Eigen's SimplicialLDLT)
  bool fresh;
};
std::vector<BaseFill> g_bases;
void record_base(int n, const Eigen::Triplet<double>* entries, size_t count, int, const int*, const int*, const int* pos,
                 const int*, bool fresh) {
  std::vector<Eigen::Triplet<double>> t;
  for (size_t e = 0; e < count; ++e) {  // lower triangle, permuted to elimination positions
    const int i = pos[entries[e].row()], j = pos[entries[e].col()];
    t.emplace_back(std::max(i, j), std::min(i, j), entries[e].value());
  }
  Eigen::SparseMatrix<double> K(n, n);
  K.setFromTriplets(t.begin(), t.end());
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> f(K);
  const Eigen::SparseMatrix<double> L = f.matrixL();
  g_bases.push_back({n, static_cast<long>(L.nonZeros()) - n, fresh});
}
}  // namespace

namespace {

struct Kkt {
  double dual = 0, primal = 0, comp = 0, stat = 0;
  void take_worst(const Kkt& o) {  // each measure's worst over a sequence
    dual = std::max(dual, o.dual);
    primal = std::max(primal, o.primal);
    comp = std::max(comp, o.comp);
    stat = std::max(stat, o.stat);
  }
};

Kkt kkt(const BlockQP& p, const BlockQPSolver& s, const std::vector<double>& x) {
  Kkt k;
  std::vector<double> r(2 * static_cast<size_t>(p.robots), 0.0), scale(r.size(), 0.0);
  for (int i = 0; i < p.robots; ++i) {
    const double* h = p.H.data() + 3 * i;
    const double dx = x[2 * i] - p.v[2 * i], dy = x[2 * i + 1] - p.v[2 * i + 1];
    r[2 * i] = h[0] * dx + h[1] * dy;
    r[2 * i + 1] = h[1] * dx + h[2] * dy;
    scale[2 * i] = std::abs(h[0] * dx) + std::abs(h[1] * dy);
    scale[2 * i + 1] = std::abs(h[1] * dx) + std::abs(h[2] * dy);
  }
  for (int i = 0; i < p.rows(); ++i) {
    const double l = s.multiplier(i);
    const double* g = p.g.data() + 4 * i;
    const int a = p.ra[i], b = p.rb[i];
    double gx = g[0] * x[2 * a] + g[1] * x[2 * a + 1];
    double gs = std::abs(g[0] * x[2 * a]) + std::abs(g[1] * x[2 * a + 1]) + std::abs(p.c[i]) + 1.0;
    if (b >= 0) {
      gx += g[2] * x[2 * b] + g[3] * x[2 * b + 1];
      gs += std::abs(g[2] * x[2 * b]) + std::abs(g[3] * x[2 * b + 1]);
    }
    const double slack = gx + p.mu[i] * l - p.c[i];  // a soft row's slack w_i = μ_i λ_i counts
    k.dual = std::max(k.dual, -l);
    k.primal = std::max(k.primal, -slack / gs);
    k.comp = std::max(k.comp, std::abs(l * slack) / gs);
    for (int sl = 0; sl < (b >= 0 ? 2 : 1); ++sl) {
      const int rob = sl == 0 ? a : b;
      r[2 * rob] -= l * g[2 * sl];
      r[2 * rob + 1] -= l * g[2 * sl + 1];
      scale[2 * rob] += std::abs(l * g[2 * sl]);
      scale[2 * rob + 1] += std::abs(l * g[2 * sl + 1]);
    }
  }
  for (size_t j = 0; j < r.size(); ++j) k.stat = std::max(k.stat, std::abs(r[j]) / (1.0 + scale[j]));
  return k;
}

// side × side robots on a unit grid, each jittered by N(0, 0.03²) per coordinate.
std::vector<double> jittered_grid(int side, std::mt19937& rng) {
  std::normal_distribution<double> jit(0.0, 0.03);
  std::vector<double> pos(2 * static_cast<size_t>(side) * static_cast<size_t>(side));
  for (int i = 0; i < side * side; ++i) {
    pos[2 * i] = i % side + jit(rng);
    pos[2 * i + 1] = i / side + jit(rng);
  }
  return pos;
}

// A jam: n robots on a jittered grid at spacing 1, each pulled towards the opposite side
// (v), boxed by an 8-gon of half-width `box` around its previous velocity u (rows on one
// robot), pairs of neighbours within 1.5 kept apart by e·(x_a − x_b) ≥ −γ(dist − 0.9) (rows on
// two robots; their bound lowered to what u satisfies, so every problem is feasible). Degenerate extras: every `dup`-th row duplicated, and per robot a third row
// through the vertex of two box rows when `vertex`.
void jam(BlockQP& p, const std::vector<double>& pos, const std::vector<double>& u, const std::vector<double>& v,
         std::mt19937& rng, double box, int dup, bool vertex) {
  const int n = static_cast<int>(pos.size() / 2);
  std::uniform_real_distribution<double> U(0.5, 2.0), A(-0.3, 0.3);
  p.clear(n);
  for (int i = 0; i < n; ++i) {
    const double a = U(rng), c = U(rng), off = A(rng);
    p.H[3 * i] = a;
    p.H[3 * i + 1] = off * std::sqrt(a * c);
    p.H[3 * i + 2] = c;
    p.v[2 * i] = v[2 * i];
    p.v[2 * i + 1] = v[2 * i + 1];
  }
  std::uint64_t key = 0;
  for (int i = 0; i < n; ++i) {
    for (int k = 0; k < 8; ++k) {  // −n_kᵀ x ≥ −(n_kᵀ u + box): the 8-gon
      const double t = 2 * M_PI * k / 8, nx = std::cos(t), ny = std::sin(t);
      p.add(i, -nx, -ny, -1, 0, 0, -(nx * u[2 * i] + ny * u[2 * i + 1] + box), key++);
      if (dup > 0 && (key % static_cast<unsigned>(dup)) == 0)
        p.add(i, -nx, -ny, -1, 0, 0, -(nx * u[2 * i] + ny * u[2 * i + 1] + box), key++);
    }
    if (vertex) {  // through the vertex of rows k = 0 and k = 1 (between their normals)
      const double t0 = 0.0, t1 = 2 * M_PI / 8;
      const double n0x = std::cos(t0), n0y = std::sin(t0), n1x = std::cos(t1), n1y = std::sin(t1);
      const double det = n0x * n1y - n0y * n1x;
      const double b0 = n0x * u[2 * i] + n0y * u[2 * i + 1] + box, b1 = n1x * u[2 * i] + n1y * u[2 * i + 1] + box;
      const double vx = (b0 * n1y - b1 * n0y) / det, vy = (n0x * b1 - n1x * b0) / det;
      const double mx = n0x + n1x, my = n0y + n1y, nm = std::hypot(mx, my);
      p.add(i, -mx / nm, -my / nm, -1, 0, 0, -(mx * vx + my * vy) / nm, key++);
    }
  }
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double dx = pos[2 * i] - pos[2 * j], dy = pos[2 * i + 1] - pos[2 * j + 1], d = std::hypot(dx, dy);
      if (d > 1.5) continue;
      const double ex = dx / d, ey = dy / d;
      // the bound, lowered where needed so that x = u (the previous answer) satisfies it: every
      // problem of the sequence is feasible
      const double held = ex * (u[2 * i] - u[2 * j]) + ey * (u[2 * i + 1] - u[2 * j + 1]);
      p.add(i, ex, ey, j, -ex, -ey, std::min(-2.0 * (d - 0.9), held), (1ull << 40) + static_cast<std::uint64_t>(i * n + j));
    }
}

// The minimizer of a small problem by enumeration, independent of the solver: every subset S
// of rows whose gradients are independent gives x_S = v + H⁻¹G_Sᵀλ_S with G_S x_S = c_S; the
// one with λ_S ≥ 0 and every row holding is the unique minimizer (for a feasible problem
// some independent S qualifies). Returns false when none does.
bool enumerate(const BlockQP& p, std::vector<double>& xbest) {
  const int n = 2 * p.robots, m = p.rows();
  Eigen::MatrixXd G = Eigen::MatrixXd::Zero(m, n), Hinv = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd v(n), c(m);
  for (int r = 0; r < p.robots; ++r) {
    Eigen::Matrix2d h;
    h << p.H[3 * r], p.H[3 * r + 1], p.H[3 * r + 1], p.H[3 * r + 2];
    Hinv.block<2, 2>(2 * r, 2 * r) = h.inverse();
    v[2 * r] = p.v[2 * r];
    v[2 * r + 1] = p.v[2 * r + 1];
  }
  for (int i = 0; i < m; ++i) {
    G(i, 2 * p.ra[i]) = p.g[4 * i];
    G(i, 2 * p.ra[i] + 1) = p.g[4 * i + 1];
    if (p.rb[i] >= 0) {
      G(i, 2 * p.rb[i]) = p.g[4 * i + 2];
      G(i, 2 * p.rb[i] + 1) = p.g[4 * i + 3];
    }
    c[i] = p.c[i];
  }
  for (unsigned mask = 0; mask < (1u << m); ++mask) {
    std::vector<int> S;
    for (int i = 0; i < m; ++i)
      if (mask & (1u << i)) S.push_back(i);
    if (static_cast<int>(S.size()) > n) continue;
    Eigen::MatrixXd GS(S.size(), n);
    Eigen::VectorXd cS(S.size());
    for (size_t k = 0; k < S.size(); ++k) GS.row(static_cast<Eigen::Index>(k)) = G.row(S[k]), cS[static_cast<Eigen::Index>(k)] = c[S[k]];
    Eigen::VectorXd x = v;
    if (!S.empty()) {
      const Eigen::MatrixXd MS = GS * Hinv * GS.transpose();
      Eigen::FullPivLU<Eigen::MatrixXd> lu(MS);
      lu.setThreshold(1e-9);
      if (lu.rank() < static_cast<Eigen::Index>(S.size())) continue;
      const Eigen::VectorXd lam = lu.solve(cS - GS * v);
      if (lam.minCoeff() < -1e-10) continue;
      x = v + Hinv * GS.transpose() * lam;
    }
    if (((G * x - c).array() < -1e-10 * (1.0 + c.cwiseAbs().maxCoeff())).any()) continue;
    xbest.assign(x.data(), x.data() + n);
    return true;
  }
  return false;
}

// The penalized QP by enumeration: for every set A of rows held (hard: g_iᵀx = c_i; soft:
// g_iᵀx + μ_iλ_i = c_i), the dense KKT system H(x − v) = G_Aᵀλ_A, G_A x + diag(μ_A)λ_A = c_A;
// the answer is the set whose λ_A ≥ 0 and whose other rows hold (g_iᵀx ≥ c_i). Returns false
// when no set qualifies.
bool enumerate_soft(const BlockQP& p, std::vector<double>& x, std::vector<double>& lam) {
  const int n = 2 * p.robots, m = p.rows();
  auto G = [&](int i) {
    Eigen::VectorXd g = Eigen::VectorXd::Zero(n);
    g(2 * p.ra[i]) = p.g[4 * i];
    g(2 * p.ra[i] + 1) = p.g[4 * i + 1];
    if (p.rb[i] >= 0) {
      g(2 * p.rb[i]) = p.g[4 * i + 2];
      g(2 * p.rb[i] + 1) = p.g[4 * i + 3];
    }
    return g;
  };
  Eigen::MatrixXd H = Eigen::MatrixXd::Zero(n, n);
  Eigen::VectorXd v(n);
  for (int r = 0; r < p.robots; ++r) {
    H(2 * r, 2 * r) = p.H[3 * r];
    H(2 * r, 2 * r + 1) = H(2 * r + 1, 2 * r) = p.H[3 * r + 1];
    H(2 * r + 1, 2 * r + 1) = p.H[3 * r + 2];
    v(2 * r) = p.v[2 * r];
    v(2 * r + 1) = p.v[2 * r + 1];
  }
  for (unsigned set = 0; set < (1u << m); ++set) {
    std::vector<int> A;
    for (int i = 0; i < m; ++i)
      if (set & (1u << i)) A.push_back(i);
    const int k = static_cast<int>(A.size());
    Eigen::MatrixXd K = Eigen::MatrixXd::Zero(n + k, n + k);
    Eigen::VectorXd r = Eigen::VectorXd::Zero(n + k);
    K.topLeftCorner(n, n) = H;
    r.head(n) = H * v;
    for (int q = 0; q < k; ++q) {
      const Eigen::VectorXd g = G(A[q]);
      K.block(0, n + q, n, 1) = -g;
      K.block(n + q, 0, 1, n) = g.transpose();
      K(n + q, n + q) = p.mu[A[q]];
      r(n + q) = p.c[A[q]];
    }
    Eigen::FullPivLU<Eigen::MatrixXd> lu(K);
    if (lu.rank() < n + k) continue;  // dependent hard rows: another set holds the answer
    const Eigen::VectorXd sol = lu.solve(r);
    bool ok = true;
    for (int q = 0; q < k && ok; ++q) ok = sol(n + q) >= -1e-12;
    for (int i = 0; i < m && ok; ++i)
      if (!(set & (1u << i))) ok = G(i).dot(sol.head(n)) >= p.c[i] - 1e-12 * (1.0 + std::abs(p.c[i]));
    if (!ok) continue;
    x.assign(sol.data(), sol.data() + n);
    lam.assign(static_cast<size_t>(m), 0.0);
    for (int q = 0; q < k; ++q) lam[static_cast<size_t>(A[q])] = sol(n + q);
    return true;
  }
  return false;
}

}  // namespace

int main() {
  // soft rows, closed form: one robot, H = I, v = (1, 2), −x + w ≥ −0.25 with μ = 0.5:
  // λ = (c − gᵀv) / (gᵀg + μ) = 0.75 / 1.5 = 0.5, x = v + λg = (0.5, 2), w = μλ = 0.25
  {
    BlockQP p;
    p.clear(1);
    p.H = {1.0, 0.0, 1.0};
    p.v = {1.0, 2.0};
    p.add(0, -1.0, 0.0, -1, 0, 0, -0.25, 1);
    p.mu[0] = 0.5;
    BlockQPSolver s;
    std::vector<double> x(2);
    CHECK(s.solve(p, x.data(), 100), "soft row: solved");
    CHECK(std::abs(x[0] - 0.5) < 1e-15 && std::abs(x[1] - 2.0) < 1e-15, "soft row: x = v + λg");
    CHECK(std::abs(s.multiplier(0) - 0.5) < 1e-15, "soft row: λ = 0.5");
  }
  // a soft row violated by less than 1e-12 of its scale at v (where a hard row counts as
  // holding: the floor for rows dependent on P's) is still resolved: one robot, H = I, v = 0,
  // x + w ≥ c with c = 5e-13, μ = 0.5: λ = c / (1 + μ), x = (λ, 0), w = μλ. The steps of a
  // least-violation level near a feasible optimum are such rows (N = 1000 dense disc of
  // bench/bench_crowd.py, step 915): left at λ = 0, every proximal step returned its centre.
  // Then the proximal steps from x (each centre the last answer, factor reused) shrink the
  // violation c − x by μ / (1 + μ) each, to round-off.
  {
    BlockQP p;
    p.clear(1);
    p.H = {1.0, 0.0, 1.0};
    p.v = {0.0, 0.0};
    const double c = 5e-13, mu = 0.5;
    p.add(0, 1.0, 0.0, -1, 0, 0, c, 1);
    p.mu[0] = mu;
    BlockQPSolver s;
    std::vector<double> x(2);
    CHECK(s.solve(p, x.data(), 100), "tiny soft violation: solved");
    const double lam = c / (1.0 + mu);
    std::printf("soft row violated by 5e-13: λ %.6e (closed form %.6e)\n", s.multiplier(0), lam);
    CHECK(std::abs(s.multiplier(0) - lam) <= 1e-12 * lam, "tiny soft violation: λ = c / (1 + μ)");
    CHECK(std::abs(x[0] - lam) <= 1e-12 * lam && x[1] == 0.0, "tiny soft violation: x = v + λg");
    double viol = c - x[0];
    for (int step = 0; step < 40; ++step) {
      p.v = x;
      s.assume_same_rows();
      CHECK(s.solve(p, x.data(), 100), "tiny soft violation: proximal step solved");
      const double next = c - x[0];
      if (viol > 1e-22)
        CHECK(std::abs(next - viol * mu / (1.0 + mu)) <= 1e-3 * viol, "proximal step: the violation × μ / (1 + μ)");
      viol = next;
    }
    CHECK(viol <= 1e-27, "tiny soft violation: the proximal steps resolve it to round-off");
  }
  // soft rows against enumeration: 3 robots, 9 rows (single- and two-robot, some duplicated
  // or parallel, each soft or hard; the hard rows hold at a point x0, the soft ones need not)
  {
    std::mt19937 rng(77u);
    std::uniform_real_distribution<double> U(-1.0, 1.0), P(0.5, 2.0);
    double worst = 0.0;
    int cases = 0, active_soft = 0;
    for (int t = 0; t < 300; ++t) {
      BlockQP p;
      p.clear(3);
      std::vector<double> x0(6);
      for (int r = 0; r < 3; ++r) {
        const double a = P(rng), c = P(rng), off = 0.8 * U(rng);
        p.H[3 * r] = a;
        p.H[3 * r + 1] = off * std::sqrt(a * c);
        p.H[3 * r + 2] = c;
        p.v[2 * r] = 2.0 * U(rng);
        p.v[2 * r + 1] = 2.0 * U(rng);
        x0[2 * r] = 0.5 * U(rng);
        x0[2 * r + 1] = 0.5 * U(rng);
      }
      for (int i = 0; i < 9; ++i) {
        const int a = static_cast<int>(rng() % 3), b = (rng() % 2) ? static_cast<int>((a + 1 + rng() % 2) % 3) : -1;
        double g[4] = {U(rng), U(rng), U(rng), U(rng)};
        if (i > 0 && rng() % 5 == 0) {  // a copy (or a multiple) of the previous row
          const size_t q = static_cast<size_t>(p.rows() - 1);
          const double f = rng() % 2 ? 1.0 : 2.5;
          p.add(p.ra[q], f * p.g[4 * q], f * p.g[4 * q + 1], p.rb[q], f * p.g[4 * q + 2], f * p.g[4 * q + 3],
                f * p.c[q] + 0.1 * U(rng), 100 + static_cast<std::uint64_t>(i));
        } else {
          double gx = g[0] * x0[2 * a] + g[1] * x0[2 * a + 1];
          if (b >= 0) gx += g[2] * x0[2 * b] + g[3] * x0[2 * b + 1];
          p.add(a, g[0], g[1], b, g[2], g[3], gx + 0.3 * U(rng), 100 + static_cast<std::uint64_t>(i));
        }
        if (rng() % 2) p.mu.back() = std::pow(10.0, -3.0 + 3.0 * (U(rng) + 1.0) / 2.0);
      }
      // hard rows must hold at x0
      for (int i = 0; i < p.rows(); ++i) {
        if (p.mu[static_cast<size_t>(i)] > 0.0) continue;
        const double* g = p.g.data() + 4 * i;
        double gx = g[0] * x0[2 * p.ra[i]] + g[1] * x0[2 * p.ra[i] + 1];
        if (p.rb[i] >= 0) gx += g[2] * x0[2 * p.rb[i]] + g[3] * x0[2 * p.rb[i] + 1];
        p.c[static_cast<size_t>(i)] = std::min(p.c[static_cast<size_t>(i)], gx);
      }
      std::vector<double> xr, lr, x(6);
      if (!enumerate_soft(p, xr, lr)) continue;
      BlockQPSolver s;
      const bool ok = s.solve(p, x.data(), 200);
      CHECK(ok, std::string("random soft problem solved: ") + s.failure());
      if (!ok) continue;
      ++cases;
      double scale = 1.0;
      for (double xi : xr) scale = std::max(scale, std::abs(xi));
      for (int j = 0; j < 6; ++j) worst = std::max(worst, std::abs(x[j] - xr[j]) / scale);
      for (int i = 0; i < p.rows(); ++i)
        if (p.mu[static_cast<size_t>(i)] > 0.0 && lr[static_cast<size_t>(i)] > 1e-9) {
          ++active_soft;
          // a soft row's multiplier is unique (its slack μλ is determined by x)
          worst = std::max(worst, std::abs(s.multiplier(i) - lr[static_cast<size_t>(i)]) / (1.0 + lr[static_cast<size_t>(i)]));
        }
    }
    std::printf("soft rows vs enumeration: %d problems, %d active soft rows, worst %.1e\n", cases, active_soft, worst);
    CHECK(cases >= 250 && active_soft > 100, "enough soft problems compared");
    CHECK(worst <= 1e-9, "soft rows: the enumerated minimizer");
  }
  // jams whose pair rows cannot all hold as hard rows (their bounds raised past what the boxes
  // allow), solved with the pair rows soft: warm-started sequences, penalized KKT
  for (int variant = 0; variant < 2; ++variant) {
    std::mt19937 rng(99u + static_cast<unsigned>(variant));
    const int side = 6, n = side * side;
    std::vector<double> pos = jittered_grid(side, rng), u(pos.size(), 0.0), v(pos.size()), x(pos.size());
    BlockQP p;
    BlockQPSolver s;
    Kkt worst;
    double wsum = 0;
    int solved = 0, hard_refused = 0;
    const int steps = 20;
    for (int step = 0; step < steps; ++step) {
      for (int i = 0; i < n; ++i) {
        v[2 * i] = 0.4 * (2.5 - pos[2 * i]) + 0.2 * std::sin(0.3 * step + i);
        v[2 * i + 1] = 0.4 * (2.5 - pos[2 * i + 1]) + 0.2 * std::cos(0.2 * step + i);
      }
      jam(p, pos, u, v, rng, 0.05, variant ? 5 : 0, variant == 1);
      for (int i = 0; i < p.rows(); ++i)
        if (p.rb[i] >= 0) p.c[static_cast<size_t>(i)] += 0.5;  // a separation the boxes cannot give
      {
        BlockQPSolver hard;
        std::vector<double> xh(x.size());
        if (!hard.solve(p, xh.data(), 50 + 4 * p.rows())) ++hard_refused;
      }
      for (int i = 0; i < p.rows(); ++i)
        if (p.rb[i] >= 0) p.mu[static_cast<size_t>(i)] = variant ? 1e-3 : 0.2;
      if (!s.solve(p, x.data(), 50 + 4 * p.rows())) {
        std::printf("soft jam %d step %d: %s\n", variant, step, s.failure());
        continue;
      }
      ++solved;
      const Kkt k = kkt(p, s, x);
      worst.take_worst(k);
      for (int i = 0; i < p.rows(); ++i) wsum += p.mu[static_cast<size_t>(i)] * s.multiplier(i);
      for (size_t j = 0; j < pos.size(); ++j) {
        u[j] = x[j];
        pos[j] += 0.1 * x[j];
      }
    }
    std::printf("soft jam %d: hard refused %d of %d, KKT dual %.1e primal %.1e comp %.1e stat %.1e, Σw %.2f\n", variant,
                hard_refused, steps, worst.dual, worst.primal, worst.comp, worst.stat, wsum);
    CHECK(2 * hard_refused >= steps, "the jam's rows cannot all hold as hard rows (most steps)");
    CHECK(solved == steps, "every soft jam step solved");
    CHECK(wsum > 1.0, "the soft rows do give way");
    CHECK(worst.dual <= 0.0 && worst.primal <= 1e-10, "soft jam: λ ≥ 0, g x + μλ ≥ c");
    CHECK(worst.comp <= 1e-9 && worst.stat <= 1e-9, "soft jam: complementarity, stationarity");
  }

  // closed form: one robot, H = I, v = (1, 0), row x ≥ 0.25 binding only in its normal's direction
  {
    BlockQP p;
    p.clear(1);
    p.H = {1.0, 0.0, 1.0};
    p.v = {1.0, 2.0};
    p.add(0, -1.0, 0.0, -1, 0, 0, -0.25, 1);  // −x ≥ −0.25: x ≤ 0.25
    BlockQPSolver s;
    std::vector<double> x(2);
    CHECK(s.solve(p, x.data(), 100), "one row: solved");
    CHECK(std::abs(x[0] - 0.25) < 1e-15 && std::abs(x[1] - 2.0) < 1e-15, "one row: the projection");
    CHECK(std::abs(s.multiplier(0) - 0.75) < 1e-15, "one row: λ = 0.75");
  }
  // jam sequences, warm-started from step to step
  int worst_steps = 0;
  long factorizations = 0, iterations = 0, exchanges = 0;
  for (int variant = 0; variant < 6; ++variant) {
    std::mt19937 rng(1234u + static_cast<unsigned>(variant));
    const int side = variant < 3 ? 6 : 12, n = side * side;
    std::vector<double> pos = jittered_grid(side, rng), u(pos.size(), 0.0), v(pos.size());
    const double cx = 0.5 * (side - 1);
    BlockQP p;
    BlockQPSolver s;
    std::vector<double> x(pos.size());
    const int dup = variant % 3 == 1 ? 5 : 0;
    const bool vertex = variant % 3 == 2;
    Kkt worst;
    int solved = 0;
    const int steps = 40;
    for (int step = 0; step < steps; ++step) {
      for (int i = 0; i < n; ++i) {  // pulled through the middle, harder as the steps go
        v[2 * i] = 0.4 * (cx - pos[2 * i]) + 0.2 * std::sin(0.3 * step + i);
        v[2 * i + 1] = 0.4 * (cx - pos[2 * i + 1]) + 0.2 * std::cos(0.2 * step + i);
      }
      jam(p, pos, u, v, rng, 0.05, dup, vertex);
      if (!s.solve(p, x.data(), 50 + 4 * p.rows())) {
        std::printf("variant %d step %d: %s\n", variant, step, s.failure());
        continue;
      }
      ++solved;
      const Kkt k = kkt(p, s, x);
      worst.take_worst(k);
      factorizations += s.factorizations();
      iterations += s.iterations();
      exchanges += s.exchanges();
      for (size_t j = 0; j < pos.size(); ++j) {
        u[j] = x[j];
        pos[j] += 0.1 * x[j];
      }
    }
    worst_steps = std::max(worst_steps, steps - solved);
    std::printf("jam variant %d (%d robots, dup %d, vertex %d): KKT dual %.1e primal %.1e comp %.1e stat %.1e\n",
                variant, n, dup, static_cast<int>(vertex), worst.dual, worst.primal, worst.comp, worst.stat);
    CHECK(solved == steps, "every jam step solved");
    CHECK(worst.dual <= 0.0, "λ ≥ 0");
    CHECK(worst.primal <= 1e-10, "every row holds");
    CHECK(worst.comp <= 1e-9, "complementarity");
    CHECK(worst.stat <= 1e-9, "stationarity H(x − v) = Σ λ_i g_i");
  }
  std::printf("subproblems %ld, factorizations %ld, exchanges %ld\n", iterations, factorizations, exchanges);
  CHECK(factorizations < iterations, "working-set changes are mostly updates, not refactorizations");
  CHECK(exchanges > 0, "dependent rows exchanged");
  // separate jams in one problem: clusters far apart (no row couples two of them), so the base
  // factor is a forest with a tree per cluster and a tested or joining row's solve touches its
  // own cluster's tree only (SparseLDLT::solve_local); warm-started sequences checked by the KKT
  // conditions, and each cluster against the same cluster solved as a problem of its own
  {
    std::mt19937 rng(4321);
    std::normal_distribution<double> jit(0.0, 0.03);
    const int clusters = 5, side = 4, per = side * side, n = clusters * per;
    std::vector<double> pos(2 * static_cast<size_t>(n)), u(pos.size(), 0.0), v(pos.size()), x(pos.size());
    for (int c = 0; c < clusters; ++c)
      for (int k = 0; k < per; ++k) {
        const int i = c * per + k;
        pos[2 * i] = 100.0 * c + k % side + jit(rng);
        pos[2 * i + 1] = k / side + jit(rng);
      }
    std::vector<std::vector<double>> cu(clusters, std::vector<double>(2 * per, 0.0));
    std::vector<BlockQPSolver> alone(clusters);
    BlockQP p, q;
    BlockQPSolver s;
    Kkt worst;
    double diff = 0.0;
    int solved = 0, agree = 0;
    const int steps = 30;
    for (int step = 0; step < steps; ++step) {
      const unsigned seed = rng();
      for (int i = 0; i < n; ++i) {  // each cluster pulled through its own middle
        const double cx = 100.0 * (i / per) + 0.5 * (side - 1), cy = 0.5 * (side - 1);
        v[2 * i] = 0.5 * (cx - pos[2 * i]) + 0.2 * std::sin(0.3 * step + i);
        v[2 * i + 1] = 0.5 * (cy - pos[2 * i + 1]) + 0.2 * std::cos(0.2 * step + i);
      }
      std::mt19937 r1(seed);
      jam(p, pos, u, v, r1, 0.05, step % 2 ? 5 : 0, step % 3 == 2);
      if (!s.solve(p, x.data(), 50 + 4 * p.rows())) {
        std::printf("separate jams, step %d: %s\n", step, s.failure());
        continue;
      }
      ++solved;
      worst.take_worst(kkt(p, s, x));
      // the same rows, cluster by cluster (the problem separates: its minimizer is theirs)
      std::vector<int> of(static_cast<size_t>(n));
      for (int c = 0; c < clusters; ++c) {
        q.clear(per);
        for (int k = 0; k < per; ++k) {
          const int i = c * per + k;
          of[static_cast<size_t>(i)] = k;
          for (int h = 0; h < 3; ++h) q.H[3 * k + h] = p.H[3 * static_cast<size_t>(i) + h];
          q.v[2 * k] = p.v[2 * i];
          q.v[2 * k + 1] = p.v[2 * i + 1];
        }
        for (int r = 0; r < p.rows(); ++r) {
          if (p.ra[r] / per != c) continue;
          const double* g = p.g.data() + 4 * r;
          q.add(of[static_cast<size_t>(p.ra[r])], g[0], g[1], p.rb[r] >= 0 ? of[static_cast<size_t>(p.rb[r])] : -1, g[2], g[3],
                p.c[r], p.key[r]);
        }
        std::vector<double>& xc = cu[static_cast<size_t>(c)];
        if (!alone[static_cast<size_t>(c)].solve(q, xc.data(), 50 + 4 * q.rows())) continue;
        ++agree;
        for (int k = 0; k < 2 * per; ++k) diff = std::max(diff, std::abs(xc[static_cast<size_t>(k)] - x[2 * static_cast<size_t>(c * per) + static_cast<size_t>(k)]));
      }
      for (size_t j = 0; j < pos.size(); ++j) {
        u[j] = x[j];
        pos[j] += 0.1 * x[j];
      }
    }
    std::printf("separate jams (%d clusters of %d robots): KKT dual %.1e primal %.1e comp %.1e stat %.1e, "
                "against each cluster alone %.1e\n", clusters, per, worst.dual, worst.primal, worst.comp, worst.stat, diff);
    CHECK(solved == steps, "separate jams: every step solved");
    CHECK(agree == steps * clusters, "separate jams: every cluster solved alone");
    CHECK(worst.dual <= 0.0 && worst.primal <= 1e-10, "separate jams: λ ≥ 0, every row holds");
    CHECK(worst.comp <= 1e-9 && worst.stat <= 1e-9, "separate jams: complementarity, stationarity");
    CHECK(diff <= 1e-9, "separate jams: each cluster's answer is its own problem's");
  }
  // small problems against enumeration, warm-started in sequences (rows keep their keys while
  // their bounds and the targets move): 2-3 robots, 6-9 rows on one or two robots, duplicated
  // rows and rows through a common point, every problem feasible (the rows hold at a point x0)
  {
    std::mt19937 rng(99);
    std::uniform_real_distribution<double> Uu(-1.0, 1.0), Up(0.5, 2.0);
    double worst = 0.0;
    int cases = 0, failed = 0;
    for (int seq = 0; seq < 60; ++seq) {
      const int nr = 2 + seq % 2, m = 6 + seq % 4;
      BlockQP p;
      BlockQPSolver s;
      std::vector<double> gs(4 * static_cast<size_t>(m));
      std::vector<int> ras(static_cast<size_t>(m)), rbs(static_cast<size_t>(m));
      for (int i = 0; i < m; ++i) {
        ras[static_cast<size_t>(i)] = static_cast<int>(rng() % static_cast<unsigned>(nr));
        rbs[static_cast<size_t>(i)] = (i % 3 == 0) ? -1 : (ras[static_cast<size_t>(i)] + 1) % nr;
        for (int k = 0; k < 4; ++k) gs[4 * static_cast<size_t>(i) + static_cast<size_t>(k)] = Uu(rng);
        if (i % 4 == 3) {  // a duplicate of the previous row
          ras[static_cast<size_t>(i)] = ras[static_cast<size_t>(i - 1)];
          rbs[static_cast<size_t>(i)] = rbs[static_cast<size_t>(i - 1)];
          for (int k = 0; k < 4; ++k) gs[4 * static_cast<size_t>(i) + static_cast<size_t>(k)] = gs[4 * static_cast<size_t>(i - 1) + static_cast<size_t>(k)];
        }
      }
      std::vector<double> H(3 * static_cast<size_t>(nr)), x0(2 * static_cast<size_t>(nr));
      for (int r = 0; r < nr; ++r) {
        const double a = Up(rng), c = Up(rng), off = 0.4 * Uu(rng);
        H[3 * static_cast<size_t>(r)] = a;
        H[3 * static_cast<size_t>(r) + 1] = off * std::sqrt(a * c);
        H[3 * static_cast<size_t>(r) + 2] = c;
      }
      for (int step = 0; step < 8; ++step) {
        p.clear(nr);
        p.H = H;
        for (auto& xi : x0) xi = 0.3 * Uu(rng);
        for (int k = 0; k < 2 * nr; ++k) p.v[static_cast<size_t>(k)] = 2.0 * Uu(rng);
        for (int i = 0; i < m; ++i) {
          const auto iu = static_cast<size_t>(i);
          const double* g = gs.data() + 4 * iu;
          const int a = ras[iu], b = rbs[iu];
          double at = g[0] * x0[2 * static_cast<size_t>(a)] + g[1] * x0[2 * static_cast<size_t>(a) + 1];
          if (b >= 0) at += g[2] * x0[2 * static_cast<size_t>(b)] + g[3] * x0[2 * static_cast<size_t>(b) + 1];
          // every other row exactly at x0 (several rows through one point), the rest below it
          const double slack = (i % 2 == 0 || i % 4 == 3) ? 0.0 : 0.2 * (1.0 + Uu(rng));
          const double bound = (i % 4 == 3) ? p.c.back() : at - slack;
          p.add(a, g[0], g[1], b, g[2], g[3], bound, static_cast<std::uint64_t>(i));
        }
        std::vector<double> x(2 * static_cast<size_t>(nr)), xr;
        ++cases;
        if (!s.solve(p, x.data(), 50 + 4 * m)) {
          ++failed;
          std::printf("small seq %d step %d: %s\n", seq, step, s.failure());
          continue;
        }
        if (!enumerate(p, xr)) {
          ++failed;
          std::printf("small seq %d step %d: no subset qualifies\n", seq, step);
          continue;
        }
        for (size_t k = 0; k < x.size(); ++k) worst = std::max(worst, std::abs(x[k] - xr[k]) / (1.0 + std::abs(xr[k])));
        const Kkt k = kkt(p, s, x);
        worst = std::max({worst, k.primal, k.comp, k.stat});
      }
    }
    std::printf("small problems against enumeration: %d cases, %d failed, worst %.1e\n", cases, failed, worst);
    CHECK(failed == 0, "small problems: solved and an enumerated minimizer found");
    CHECK(worst <= 1e-9, "small problems: the enumerated minimizer, KKT to round-off");
  }
  // rows that cannot all hold: x ≥ 1 and x ≤ 0 on one robot, with a pair row beside them
  {
    BlockQP p;
    p.clear(2);
    p.H = {1.0, 0.0, 1.0, 2.0, 0.5, 1.0};
    p.v = {0.5, 0.0, 0.0, 0.0};
    p.add(0, 1.0, 0.0, -1, 0, 0, 1.0, 1);
    p.add(0, -1.0, 0.0, -1, 0, 0, 0.0, 2);
    p.add(0, 0.6, 0.8, 1, -0.6, -0.8, -0.1, 3);
    BlockQPSolver s;
    std::vector<double> x(4);
    CHECK(!s.solve(p, x.data(), 100), "infeasible rows refused");
    CHECK(std::string(s.failure()).find("cannot all hold") != std::string::npos, "infeasibility reported");
    for (double xi : x) CHECK(std::isfinite(xi), "finite x");
    // the same rows soft: a solution (the enumerated one)
    p.mu = {0.1, 0.3, 0.0};
    std::vector<double> xr, lr;
    CHECK(enumerate_soft(p, xr, lr), "soft: the enumeration finds the minimizer");
    CHECK(s.solve(p, x.data(), 100), "soft rows never infeasible");
    for (int j = 0; j < 4; ++j) CHECK(std::abs(x[j] - xr[j]) <= 1e-12, "soft: the enumerated minimizer");
  }
  // factor reuse (assume_same_rows: only v or c changed since the last solve): sequences on one
  // jam's rows, each solve against a fresh solver and the KKT conditions. (a) v moved a little
  // (b) c moved a little on the rows held at the first answer (c) proximal steps on the soft jam, H = I, each centre the last answer,
  // as the controller's least-violation loop takes them (d) v moved far: the kept working set
  // does not answer, the solve goes on as usual and still gives the minimizer.
  for (int mode = 0; mode < 4; ++mode) {
    std::mt19937 rng(4242u + static_cast<unsigned>(mode));
    const int side = 6, n = side * side;
    std::normal_distribution<double> jit(0.0, 0.03);
    std::vector<double> pos(2 * static_cast<size_t>(n)), u(pos.size(), 0.0), v(pos.size()), x(pos.size()),
        xf(pos.size());
    for (int i = 0; i < n; ++i) {
      pos[2 * i] = i % side + jit(rng);
      pos[2 * i + 1] = i / side + jit(rng);
      v[2 * i] = 0.4 * (2.5 - pos[2 * i]);
      v[2 * i + 1] = 0.4 * (2.5 - pos[2 * i + 1]);
    }
    BlockQP p;
    jam(p, pos, u, v, rng, 0.05, 0, false);
    if (mode == 2) {  // the soft jam of the least-violation step: pair rows soft, H = I
      for (int i = 0; i < p.rows(); ++i)
        if (p.rb[i] >= 0) p.c[static_cast<size_t>(i)] += 0.5, p.mu[static_cast<size_t>(i)] = 1e-3;
      for (int r = 0; r < n; ++r) p.H[3 * r] = 1.0, p.H[3 * r + 1] = 0.0, p.H[3 * r + 2] = 1.0;
    }
    const std::vector<double> c0 = p.c;
    BlockQPSolver s;
    CHECK(s.solve(p, x.data(), 50 + 4 * p.rows()), std::string("reuse: the first solve: ") + s.failure());
    std::vector<char> held(c0.size());
    for (size_t i = 0; i < c0.size(); ++i) held[i] = s.multiplier(static_cast<int>(i)) > 0.0;
    const int steps = 30;
    int reused = 0, fresh_factorizations = 0, kept_factorizations = 0;
    double worst = 0.0;
    Kkt wk;
    std::uniform_real_distribution<double> Ud(-1.0, 1.0);
    for (int step = 0; step < steps; ++step) {
      if (mode == 0 || mode == 3) {
        const double amp = mode == 0 ? 1e-4 : 0.3;
        for (size_t j = 0; j < v.size(); ++j) p.v[j] = v[j] + amp * Ud(rng);
      } else if (mode == 1) {
        // the rows held at the first answer moved by up to 1e-6, the others loosened by 0.01 (a
        // row at its bound with λ = 0 would be violated by any move of the answer)
        for (size_t i = 0; i < c0.size(); ++i) p.c[i] = held[i] ? c0[i] + 1e-6 * Ud(rng) : c0[i] - 0.01;
      } else {
        std::copy(x.begin(), x.end(), p.v.begin());  // the next proximal centre
      }
      s.assume_same_rows();
      const bool ok = s.solve(p, x.data(), 50 + 4 * p.rows());
      CHECK(ok, std::string("reuse: solved: ") + s.failure());
      if (!ok) continue;
      CHECK(!s.reused() || s.factorizations() == 0, "reuse: an answer from the kept factor refactors nothing");
      reused += s.reused() ? 1 : 0;
      kept_factorizations += s.factorizations();
      wk.take_worst(kkt(p, s, x));
      BlockQPSolver f;
      CHECK(f.solve(p, xf.data(), 50 + 4 * p.rows()), "reuse: the fresh solver solves it too");
      fresh_factorizations += f.factorizations();
      double scale = 1.0;
      for (double xi : xf) scale = std::max(scale, std::abs(xi));
      for (size_t j = 0; j < x.size(); ++j) worst = std::max(worst, std::abs(x[j] - xf[j]) / scale);
    }
    std::printf("reuse mode %d: %d of %d solves from the kept factor, factorizations %d (fresh solver %d), "
                "|x - fresh| %.1e, KKT dual %.1e primal %.1e comp %.1e stat %.1e\n",
                mode, reused, steps, kept_factorizations, fresh_factorizations, worst, wk.dual, wk.primal, wk.comp,
                wk.stat);
    if (mode < 3) {
      CHECK(reused >= steps - 2, "reuse: small changes of v or c answered from the kept factor");
    } else {
      CHECK(reused <= steps / 2, "reuse: a far v is not answered by the old working set (the test's premise)");
    }
    CHECK(worst <= 1e-9, "reuse: the fresh solver's answer");
    CHECK(wk.dual <= 0.0 && wk.primal <= 1e-10 && wk.comp <= 1e-9 && wk.stat <= 1e-9, "reuse: KKT to round-off");
  }
  {
    // The base's ordering on a jam whose working set moves far from the solve's first base (the
    // robots pushed apart, then pulled together from that warm start): the rows new since the ranking
    // come last in rank order, and a base whose L has more than twice the fill per row of the
    // last fresh order (plus one per row) makes the next base take a fresh minimum degree.
    // Each base's fill measured by Eigen's SimplicialLDLT in the base's order; answers by KKT.
    std::mt19937 rng(77u);
    const int side = 16, n = side * side;
    std::vector<double> pos = jittered_grid(side, rng), u(pos.size(), 0.0), v(pos.size());
    const double cx = 0.5 * (side - 1);
    BlockQP p;
    BlockQPSolver s;
    std::vector<double> x(pos.size());
    for (int i = 0; i < n; ++i) {  // first pushed apart: the box rows hold, the pair rows do not
      v[2 * i] = 0.8 * (pos[2 * i] - cx);
      v[2 * i + 1] = 0.8 * (pos[2 * i + 1] - cx);
    }
    jam(p, pos, u, v, rng, 1.0, 0, false);
    CHECK(s.solve(p, x.data(), 50 + 4 * p.rows()), "reorder: the warm start solved");
    for (int i = 0; i < n; ++i) {  // then pulled together, from that warm start: the pair rows join
      v[2 * i] = 0.8 * (cx - pos[2 * i]);
      v[2 * i + 1] = 0.8 * (cx - pos[2 * i + 1]);
    }
    jam(p, pos, u, v, rng, 1.0, 0, false);
    g_bases.clear();
    teamstack::detail::base_observer = record_base;
    const bool ok = s.solve(p, x.data(), 50 + 4 * p.rows());
    teamstack::detail::base_observer = nullptr;
    CHECK(ok, std::string("reorder: solved: ") + s.failure());
    const Kkt k = kkt(p, s, x);
    CHECK(k.dual <= 0.0 && k.primal <= 1e-10 && k.comp <= 1e-9 && k.stat <= 1e-9, "reorder: KKT to round-off");
    int refilled = 0, fresh = 0, rule_kept = 1;
    double ref = 0.0, worst = 0.0;  // fill per row of the last fresh order; the worst ratio
    for (size_t b = 0; b < g_bases.size(); ++b) {
      const BaseFill& f = g_bases[b];
      if (f.fresh) {
        ++fresh;
        ref = static_cast<double>(f.nnz) / f.n;
        continue;
      }
      worst = std::max(worst, static_cast<double>(f.nnz) / (f.n * (ref + 1.0)));
      if (f.nnz > 2.0 * ref * f.n + f.n && b + 1 < g_bases.size()) {
        ++refilled;
        if (!g_bases[b + 1].fresh) rule_kept = 0;
      }
    }
    std::printf("reorder: %zu bases, %d fresh orders (solver: %d), %d filled in, worst fill per row %.2f x (fresh + 1), "
                "subproblems %d, factorizations %d\n",
                g_bases.size(), fresh, s.orderings(), refilled, worst, s.iterations(), s.factorizations());
    CHECK(static_cast<int>(g_bases.size()) == s.factorizations(), "reorder: every base observed");
    CHECK(fresh == s.orderings(), "reorder: the solver counts its fresh orders");
    CHECK(refilled > 0, "reorder: the jam fills the rank order in (the test's premise)");
    CHECK(rule_kept == 1, "reorder: a base that filled in is followed by a fresh order");
    CHECK(fresh == refilled + 1, "reorder: fresh orders only on the first base and after a fill-in");
  }
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
