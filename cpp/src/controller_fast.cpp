// Controller: the fast constrained path (docs/design.md#crowds). A group whose stack is
//   limits (speed/wheel rows, acceleration rows) -> barrier levels (rows on one or two
//   robots) -> one equality level of single-robot tasks whose rows fix every robot (full
//   column rank: Σ J_kᵀJ_k is positive definite per robot), every level undamped,
// has the same lexicographic solution as the strictly convex QP
//   minimize ‖J q̇ − ė'‖² over the limit and barrier rows, all hard,
// whenever that QP is feasible: each higher level then reaches zero violation, so the
// lexicographically optimal set is the feasible set, and the last level has a unique
// minimizer on it. The QP is solved by the block QP (block_qp.hpp); an infeasible or
// singular case falls back to the lexicographic solver, which also reports the least
// violation.
#include <cmath>
#include <limits>

#include "block_qp.hpp"
#include "controller_internal.hpp"

namespace teamstack {

using controller_detail::grow;

struct Controller::FastPath {
  detail::BlockQP qp;
  detail::BlockQPSolver solver;
  std::vector<double> x, a, lo, hi;
  std::vector<int> level_rows;  // barrier rows per controller level
};

namespace {
constexpr std::uint64_t key_of(std::uint64_t type, std::uint64_t a, std::uint64_t b) {
  return (type << 60) | ((a & 0x3FFFFFFFull) << 30) | (b & 0x3FFFFFFFull);
}
}  // namespace

bool Controller::solve_fast(Group& g, int gi, double* out) {
  const size_t ne = g.entries.size();
  if (ne == 0) return false;
  const int last = entries_[g.entries[ne - 1]].level;
  if (levels_[last].damping != 0.0) return false;
  for (int k = g.prow_begin; k < g.prow_end; ++k) {
    const int l = prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(k)])].level;
    if (l >= last || levels_[l].damping != 0.0) return false;
  }
  for (int idx : g.entries) {
    const Entry& en = entries_[idx];
    if (en.level != last) {
      if (!en.opt.barrier || en.k > 2 || levels_[en.level].damping != 0.0) return false;
    } else if (en.opt.barrier || en.k != 1) {
      return false;
    }
  }
  if (fast_.size() <= static_cast<size_t>(gi)) fast_.resize(static_cast<size_t>(gi) + 1);
  if (!fast_[gi]) fast_[gi] = std::make_shared<FastPath>();
  FastPath& F = *fast_[gi];
  detail::BlockQP& p = F.qp;
  const int nr = static_cast<int>(g.robots.size());
  p.clear(nr);
  // ---- the equality level: H_r = Σ JᵀJ, h_r = Σ Jᵀ ė*, v_r = H_r⁻¹ h_r
  grow(F.x, 2 * static_cast<size_t>(nr));
  std::fill(F.x.begin(), F.x.begin() + 2 * nr, 0.0);
  double* hv = F.x.data();
  for (size_t s = 0; s < ne; ++s) {
    const Entry& en = entries_[g.entries[s]];
    if (en.level != last) continue;
    const int lr = local_of_[static_cast<size_t>(en.task->robot(0))];
    const double* J = J_.data() + en.off_J;
    const double* b = rate_.data() + en.off_e;
    std::copy(b, b + en.m, des_.data() + en.off_e);
    double* H = p.H.data() + 3 * lr;
    for (int i = 0; i < en.m; ++i) {
      const double jx = J[i], jy = J[i + en.m];
      H[0] += jx * jx;
      H[1] += jx * jy;
      H[2] += jy * jy;
      hv[2 * lr] += jx * b[i];
      hv[2 * lr + 1] += jy * b[i];
    }
  }
  for (int r = 0; r < nr; ++r) {
    const double* H = p.H.data() + 3 * r;
    const double det = H[0] * H[2] - H[1] * H[1];
    if (!(det > 1e-12 * (H[0] + H[2]) * (H[0] + H[2]))) return false;  // a robot the level does not fix
    p.v[2 * r] = (H[2] * hv[2 * r] - H[1] * hv[2 * r + 1]) / det;
    p.v[2 * r + 1] = (H[0] * hv[2 * r + 1] - H[1] * hv[2 * r]) / det;
  }
  // ---- limit rows: speed and wheel rows (type 0), acceleration rows (type 1)
  int limit_rows_of[2] = {0, 0};
  for (int lr = 0; lr < nr; ++lr) {
    const int r = g.robots[static_cast<size_t>(lr)];
    for (int pass = 0; pass < 2; ++pass) {
      const int k = limit_pass_rows(r, pass, F.a, F.lo, F.hi);
      limit_rows_of[pass] += k;
      for (int i = 0; i < k; ++i) {
        const double ax = F.a[2 * static_cast<size_t>(i)], ay = F.a[2 * static_cast<size_t>(i) + 1];
        if (std::isfinite(F.lo[i])) p.add(lr, ax, ay, -1, 0, 0, F.lo[i], key_of(pass, r, 2 * i));
        if (std::isfinite(F.hi[i])) p.add(lr, -ax, -ay, -1, 0, 0, -F.hi[i], key_of(pass, r, 2 * i + 1));
      }
    }
  }
  // ---- barrier rows J_i q̇ ≥ −γ e_i − ∂e_i/∂t on one or two robots (type 2)
  F.level_rows.assign(static_cast<size_t>(num_levels()), 0);
  int barrier_rows = 0;
  for (int idx : g.entries) {
    const Entry& en = entries_[idx];
    if (en.level == last) continue;
    const double* J = J_.data() + en.off_J;
    const double* b = rate_.data() + en.off_e;
    std::copy(b, b + en.m, des_.data() + en.off_e);
    const int ra = local_of_[static_cast<size_t>(en.task->robot(0))];
    const int rb = en.k > 1 ? local_of_[static_cast<size_t>(en.task->robot(1))] : -1;
    for (int i = 0; i < en.m; ++i) {
      const double ax = J[i], ay = J[i + en.m];
      const double bx = rb >= 0 ? J[i + 2 * en.m] : 0.0, by = rb >= 0 ? J[i + 3 * en.m] : 0.0;
      p.add(ra, ax, ay, rb, bx, by, b[i], key_of(2, static_cast<std::uint64_t>(idx), i));
    }
    F.level_rows[static_cast<size_t>(en.level)] += en.m;
    barrier_rows += en.m;
  }
  for (int k = g.prow_begin; k < g.prow_end; ++k) {  // pair-set rows (type 3)
    const PairRow& pr = prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(k)])];
    p.add(local_of_[static_cast<size_t>(pr.a)], pr.ux, pr.uy, local_of_[static_cast<size_t>(pr.b)], -pr.ux, -pr.uy,
          pr.lower, key_of(3, static_cast<std::uint64_t>(pr.a), static_cast<std::uint64_t>(pr.b)));
    F.level_rows[static_cast<size_t>(pr.level)] += 1;
    ++barrier_rows;
  }
  const int cap = options_.solver.max_iterations > 0 ? options_.solver.max_iterations : 50 + 4 * p.rows();
  if (!F.solver.solve(p, out, cap)) {
    ++diag_.fast_fallbacks;
    diag_.fast_fallback_reason = F.solver.failure();
    return false;
  }
  ++diag_.fast_groups;
  diag_.barrier_rows += barrier_rows;
  for (int pass = 0; pass < 2; ++pass) diag_.limit_levels[pass].rows += limit_rows_of[pass];
  diag_.limit_levels[0].iterations += F.solver.iterations();
  for (int l = 0; l < num_levels(); ++l) diag_.levels[static_cast<size_t>(l)].rows += F.level_rows[static_cast<size_t>(l)];
  diag_.levels[static_cast<size_t>(last)].rank += 2 * nr;
  for (size_t s = 0; s < ne; ++s) {
    const Entry& en = entries_[g.entries[s]];
    if (en.level == last) diag_.levels[static_cast<size_t>(last)].rows += en.m;
  }
  return true;
}

}  // namespace teamstack
