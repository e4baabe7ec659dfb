// The proximal steps of a least-violation level on the block QP (internal to the controller's
// fast path, cpp/src/controller_fast.cpp; also driven directly by cpp/tests/test_least_violation.cpp).
#pragma once

#include <algorithm>

#include "block_qp.hpp"
#include "teamstack/least_violation.hpp"

namespace teamstack {
namespace detail {

/// The proximal steps of one level group on the block QP: rows [0, last) of the sorted rows
/// (rows [0, first) hard, the level's rows soft with μ = ε), H = I, v = the centre.
struct BlockProximal : ProximalQP {
  BlockQP qp;
  BlockQPSolver solver[2];  // per phase (warm starts by row key)
  int first = 0, cap = 0;
  int last_ph = -1;  // phase of the last step of this least-violation solve (−1: none yet)
  double last_eps = 0.0;
  bool step(int ph, double eps, const double* t, double* x, LeastViolationReport& rep) override {
    const int m = qp.rows();
    // the polish starts from the working set the first phase ended on (w = ε λ kept)
    if (ph == 1 && last_ph == 0) solver[1].warm_start_from(solver[0], last_eps / eps);
    // the phase's previous step had the same rows, H and μ (only the centre v moved): its
    // factorization and working set answer first
    if (last_ph == ph) solver[ph].assume_same_rows();
    last_ph = ph;
    last_eps = eps;
    std::copy(t, t + 2 * qp.robots, qp.v.begin());
    for (int r = first; r < m; ++r) qp.mu[static_cast<size_t>(r)] = eps;
    BlockQPSolver& S = solver[ph];
    const bool ok = S.solve(qp, x, cap);
    rep.qp_iterations += S.iterations();
    if (!ok) {
      rep.infeasible = S.stop() == BlockQPSolver::Stop::dual_ray;
      rep.hit_cap = S.stop() == BlockQPSolver::Stop::iteration_cap;
      return false;
    }
    hard_rows.clear();
    hard_nu.clear();
    for (int r = 0; r < first; ++r) {
      const double l = S.multiplier(r);
      if (l == 0.0) continue;
      hard_rows.push_back(r);
      hard_nu.push_back(-eps * l);  // a lower bound (side −1)
    }
    return true;
  }
};

}  // namespace detail
}  // namespace teamstack
