// LeastViolation (cpp/include/teamstack/least_violation.hpp) on a level whose rows see
// directions with σ² far below the proximal ε: a chain of N + 1 points on a line, x_0 held at
// 0 and x_N ≤ L (hard rows), the level asking every gap x_{i+1} − x_i ≥ d_i with Σ d_i > L.
// The least violation has a closed form: every gap is short by the same s = (Σ d_i − L) / N
// (minimize Σ (d_i − g_i)² with Σ g_i = L), so w_i = −s and x_i = Σ_{k<i} (d_k − s). On that face
// the level's rows (the difference operator on x_1 … x_{N−1}) have σ_min² ≈ (π / N)², some
// 30× below ε at N = 400: the proximal steps alone shrink that direction's error by only
// ε / (σ² + ε) per step (checked: with the face's limit off they do not certify), the face's
// limit certifies it against the closed form.
#include <cmath>
#include <cstdio>
#include <vector>

#include "check.hpp"
#include "teamstack/least_violation.hpp"

using namespace teamstack;

namespace {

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

int main() {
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
