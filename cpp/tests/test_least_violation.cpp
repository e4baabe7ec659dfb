// LeastViolation (cpp/include/teamstack/least_violation.hpp) on a level whose rows see
// directions with σ² far below the proximal ε: a chain of N + 1 points on a line, x_0 held at
// 0 and x_N ≤ L (hard rows), the level asking every gap x_{i+1} − x_i ≥ d_i with Σ d_i > L.
// The least violation has a closed form: every gap is short by the same s = (Σ d_i − L) / N
// (minimize Σ (d_i − g_i)² with Σ g_i = L), so w_i = −s and x_i = Σ_{k<i} (d_k − s). On that face
// the level's rows (the difference operator on x_1 … x_{N−1}) have σ_min² ≈ (π / N)², some
// 30× below ε at N = 400: the proximal steps alone shrink that direction's error by only
// ε / (σ² + ε) per step (checked: with the face's limit off they do not certify), the face's
// limit certifies it against the closed form.
//
// A feasible level through block-QP proximal steps (the controller's least-violation step,
// cpp/src/controller_fast.cpp, answers a block QP that stopped on a degenerate vertex even when
// its rows can all hold): w* = 0, and the steps approach the feasible set from outside, each
// shrinking the violation by about ε / (σ² + ε), down to round-off only if the step's block QP
// resolves soft rows violated by less than its hard rows' floor (1e-12 of the row's scale).
// Left there, every step returned its centre and the certificate stalled near 1e-12 (N = 1000
// dense disc of bench/bench_crowd.py, step 915); checked with the face's limit off and on.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "../src/block_proximal.hpp"
#include "check.hpp"
#include "teamstack/least_violation.hpp"

using namespace teamstack;

namespace {

/// The level's least violation on the controller's block-QP proximal steps (BlockProximal, as
/// cpp/src/controller_fast.cpp takes them: H = I, v = the centre, rows [0, first) hard, the
/// level's rows [first, last) soft with μ = ε), both solvers' warm starts cleared first.
bool solve_on_block_steps(detail::BlockProximal& B, const SparseRows& rows, int last, const std::vector<double>& lo,
                          const std::vector<double>& hi, int faces, std::vector<double>& x, std::vector<double>& w,
                          LeastViolationReport& rep) {
  LeastViolationOptions o;
  o.max_faces = faces;
  LeastViolation lv(o);
  B.cap = 1000;
  B.solver[0].reset_warm_start();
  B.solver[1].reset_warm_start();
  B.last_ph = -1;
  return lv.solve(B, rows, B.first, last, lo.data(), hi.data(), x.data(), w.data(), rep);
}

/// A feasible level on three robots: hard rows 10 x_k ≥ −1000 (never binding; they set
/// ε = 1e-3 × 100), the level's rows 0.3 y_k ≥ 100 and 0.3 (x_k − x_{k+1}) ≥ 50 (σ² from 0.09
/// to 0.27, so each proximal step shrinks the violation by 0.27 to 0.53), from the centre 0.
/// A block QP that left soft rows violated by up to 1e-12 (1 + |c| + |g x|), here 2e-10,
/// stalls there: the certificate asks 0.3 w ≤ 1e-13.
void feasible_level() {
  const int R = 3, n = 2 * R;
  detail::BlockProximal B;
  SparseRows rows;
  rows.clear(n);
  std::vector<double> lo, hi;
  B.qp.clear(R);
  for (int r = 0; r < R; ++r) B.qp.H[3 * static_cast<size_t>(r)] = B.qp.H[3 * static_cast<size_t>(r) + 2] = 1.0;
  auto add = [&](int a, double ax, double ay, int b, double bx, double by, double c) {
    int idx[4];
    double val[4];
    int k = 0;
    idx[k] = 2 * a, val[k++] = ax;
    idx[k] = 2 * a + 1, val[k++] = ay;
    if (b >= 0) idx[k] = 2 * b, val[k++] = bx, idx[k] = 2 * b + 1, val[k++] = by;
    rows.push_row(idx, val, k);
    lo.push_back(c);
    hi.push_back(INFINITY);
    B.qp.add(a, ax, ay, b, bx, by, c, static_cast<std::uint64_t>(lo.size()));
  };
  for (int r = 0; r < R; ++r) add(r, 10.0, 0.0, -1, 0, 0, -1000.0);
  B.first = static_cast<int>(lo.size());
  for (int r = 0; r < R; ++r) add(r, 0.0, 0.3, -1, 0, 0, 100.0);
  for (int r = 0; r + 1 < R; ++r) add(r, 0.3, 0.0, r + 1, -0.3, 0.0, 50.0);
  const int first = B.first, last = static_cast<int>(lo.size());
  for (int faces : {0, 20}) {
    std::vector<double> x(static_cast<size_t>(n), 0.0), w(static_cast<size_t>(last - first));
    LeastViolationReport rep;
    const bool ok = solve_on_block_steps(B, rows, last, lo, hi, faces, x, w, rep);
    double wmax = 0.0, hard = 0.0;
    for (int i = first; i < last; ++i) wmax = std::max(wmax, std::max(0.0, lo[static_cast<size_t>(i)] - rows.dot(i, x.data())));
    for (int i = 0; i < first; ++i) hard = std::max(hard, std::max(0.0, lo[static_cast<size_t>(i)] - rows.dot(i, x.data())));
    std::printf("feasible level on block-QP steps, face's limit %s: certified %d, %d proximal steps, "
                "stationarity %.2e, largest violation %.2e\n",
                faces ? "on" : "off", static_cast<int>(ok), rep.refinements, rep.stationarity, wmax);
    CHECK(ok, "feasible level: certified by the proximal steps");
    // w* = 0: the certificate (relative stationarity 1e-13, rows of norm 0.3) leaves each row
    // within a few 1e-13 of its bound
    CHECK(wmax <= 1e-12, "feasible level: w* = 0 (every level row holds to round-off)");
    CHECK(hard == 0.0, "feasible level: the hard rows hold");
  }
}

struct Chain {
  int N;
  double L;
  std::vector<double> d;
  SparseRows rows;
  std::vector<double> lo, hi;
  int first = 0, last = 0;
};

Chain make_chain(int N, double L) {
  Chain c;
  c.N = N;
  c.L = L;
  c.rows.clear(N + 1);
  const double inf = INFINITY;
  int i0 = 0;
  double one = 1.0;
  c.rows.push_row(&i0, &one, 1);  // x_0 = 0
  c.lo.push_back(0.0);
  c.hi.push_back(0.0);
  int iN = N;
  c.rows.push_row(&iN, &one, 1);  // x_N ≤ L
  c.lo.push_back(-inf);
  c.hi.push_back(L);
  c.first = 2;
  for (int i = 0; i < N; ++i) {
    const int idx[2] = {i, i + 1};
    const double val[2] = {-1.0, 1.0};
    c.rows.push_row(idx, val, 2);
    c.d.push_back(1.0 + 0.5 * std::sin(0.37 * i));  // gap asked for
    c.lo.push_back(c.d.back());
    c.hi.push_back(inf);
  }
  c.last = c.first + N;
  return c;
}

}  // namespace

namespace {

/// A conflict below the block QP's floor for hard rows: one robot, the hard row 10 x ≥ −1000
/// (ε = 1e-3 × 100), the level's rows 0.3 y ≥ 100 and 0.3 y ≤ 100 − δ with δ = 1e-11, from the
/// centre 0. Closed form: both rows short by δ / 2 (w = (−δ/2, −δ/2)), 0.3 y = 100 − δ/2. The
/// second row is violated only once y is within δ of 100 / 0.3, by at most δ, under 1e-12 of
/// its scale (1 + |c| + |g x| ≈ 200): a block QP that counted soft rows as violated only above
/// that floor never took it, its steps converged to the first row's bound and stopped there,
/// and the certificate saw 0.3 δ ≈ 3e-12 (the stall of the N = 1000 dense disc, step 915).
void conflict_below_floor() {
  detail::BlockProximal B;
  SparseRows rows;
  rows.clear(2);
  std::vector<double> lo, hi;
  B.qp.clear(1);
  B.qp.H[0] = B.qp.H[2] = 1.0;
  const double delta = 1e-11;
  const int ix = 0, iy = 1;
  const double ten = 10.0, a = 0.3, na = -0.3;
  rows.push_row(&ix, &ten, 1);
  lo.push_back(-1000.0);
  B.qp.add(0, 10.0, 0.0, -1, 0, 0, -1000.0, 1);
  rows.push_row(&iy, &a, 1);
  lo.push_back(100.0);
  B.qp.add(0, 0.0, 0.3, -1, 0, 0, 100.0, 2);
  rows.push_row(&iy, &na, 1);
  lo.push_back(-(100.0 - delta));
  B.qp.add(0, 0.0, -0.3, -1, 0, 0, -(100.0 - delta), 3);
  hi.assign(3, INFINITY);
  B.first = 1;
  for (int faces : {0, 20}) {
    std::vector<double> x(2, 0.0), w(2);
    LeastViolationReport rep;
    const bool ok = solve_on_block_steps(B, rows, 3, lo, hi, faces, x, w, rep);
    std::printf("conflict of 1e-11 on block-QP steps, face's limit %s: certified %d, %d proximal steps, "
                "stationarity %.2e, w + δ/2 = (%.2e, %.2e)\n",
                faces ? "on" : "off", static_cast<int>(ok), rep.refinements, rep.stationarity, w[0] + 0.5 * delta,
                w[1] + 0.5 * delta);
    // (the certificate bounds 0.3 |w_1 − w_2| by 1e-13 (1 + Σ 0.3 |w_i|): each w within 1.7e-13 of
    // −δ/2, 2 % of δ; the block QP that stopped at the first row's bound left w = (0, −δ))
    CHECK(ok, "conflict below the floor: certified");
    CHECK(std::abs(w[0] + 0.5 * delta) <= 0.05 * delta && std::abs(w[1] + 0.5 * delta) <= 0.05 * delta,
          "conflict below the floor: each row short by δ / 2");
    CHECK(std::abs(0.3 * x[1] - (100.0 - 0.5 * delta)) <= 0.05 * delta, "conflict below the floor: 0.3 y = 100 − δ/2");
  }
}

}  // namespace

int main() {
  feasible_level();
  conflict_below_floor();
  for (int N : {100, 400}) {
    const Chain c = make_chain(N, 0.5 * N);
    double sd = 0.0;
    for (double v : c.d) sd += v;
    const double s = (sd - c.L) / N;  // every gap's shortfall
    for (int faces : {0, 20}) {
      LeastViolationOptions o;
      o.max_faces = faces;
      LeastViolation lv(o);
      std::vector<double> x(static_cast<size_t>(N) + 1, 0.0), w(static_cast<size_t>(N));
      LeastViolationReport rep;
      const bool ok = lv.solve(c.rows, c.first, c.last, c.lo.data(), c.hi.data(), x.data(), w.data(), rep);
      double werr = 0.0, xerr = 0.0, acc = 0.0;
      for (int i = 0; i < N; ++i) werr = std::max(werr, std::abs(w[static_cast<size_t>(i)] + s));
      for (int i = 0; i <= N; ++i) {
        xerr = std::max(xerr, std::abs(x[static_cast<size_t>(i)] - acc));
        if (i < N) acc += c.d[static_cast<size_t>(i)] - s;
      }
      std::printf("chain N = %d, face's limit %s: certified %d, %d proximal steps, %d QP iterations, "
                  "stationarity %.2e, |w - w*| %.2e, |x - x*| %.2e\n",
                  N, faces ? "on" : "off", static_cast<int>(ok), rep.refinements, rep.qp_iterations, rep.stationarity,
                  werr, xerr);
      if (faces == 0 && N == 400) {
        CHECK(!ok, "chain N = 400: the proximal steps alone do not certify (σ² ≪ ε)");
      } else if (faces > 0) {
        CHECK(ok, "chain: certified with the face's limit");
        CHECK(rep.faces >= 1 || N == 100, "chain: certified through the face's limit");
        // (the certificate bounds the stationarity; the distance to the optimum grows as 1 / σ_min²)
        CHECK(werr <= 1e-9 * (1.0 + s), "chain: the closed-form violation");
        CHECK(xerr <= 1e-8 * N, "chain: the closed-form point");
      }
    }
  }
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
