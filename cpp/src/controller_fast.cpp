// Controller: the fast constrained path (docs/design.md#crowds). A group whose stack is
//   limits (speed/wheel rows, acceleration rows) -> barrier levels (rows on one or two
//   robots) -> one equality level of single-robot tasks whose rows fix every robot (full
//   column rank: Σ J_kᵀJ_k is positive definite per robot), every level undamped,
// has the same lexicographic solution as the strictly convex QP
//   minimize ‖J q̇ − ė'‖² over the limit and barrier rows, all hard,
// whenever that QP is feasible: each higher level then reaches zero violation, so the
// lexicographically optimal set is the feasible set, and the last level has a unique
// minimizer on it. The QP is solved by the block QP (block_qp.hpp).
//
// When the rows cannot all hold (the block QP finds a dual ray), the least-violation step:
// level by level (speed and wheel rows, acceleration rows, then each barrier level), the
// level's optimal slack over the levels above as relaxed so far (LeastViolation's proximal
// steps and KKT certificate, each step a block QP: H = I, v = the proximal centre, the level's
// rows soft with μ = ε, the rows above hard), then its bounds relaxed to the values at that optimum
// (LeastViolation::relax); the relaxed rows describe the set the lexicographic solver keeps,
// so the block QP on the relaxed bounds gives the lexicographic answer. A level whose optimum
// is not certified, or a block QP that still stops, falls back to the lexicographic solver;
// so does a singular case.
#include <algorithm>
#include <cmath>
#include <limits>
#include <memory>
#include <string>

#include "block_proximal.hpp"
#include "block_qp.hpp"
#include "controller_internal.hpp"
#include "teamstack/least_violation.hpp"
#include "teamstack/scaled_norm.hpp"

namespace teamstack {

using controller_detail::grow;

using detail::BlockProximal;

struct Controller::FastPath {
  detail::BlockQP qp;
  detail::BlockQPSolver solver;
  std::vector<double> x, a, lo, hi;
  std::vector<int> level_rows;  // barrier rows per controller level
  // least-violation step: the block QP's rows as sparse rows sorted by level
  std::vector<int> group;        // per block-QP row: 0, 1 the limit passes, 2 + l barrier level l
  std::vector<int> pos;          // per block-QP row: its row in `rows`
  std::vector<int> row_of;       // per row of `rows`: its block-QP row
  std::vector<int> start;        // rows of level group k: [start[k], start[k + 1])
  SparseRows rows;
  std::vector<double> rlo, rhi, rx, rw;
  std::vector<double> centre;  // the first proximal centre: the previous command (0 without one)
  std::vector<LeastViolation> lv;  // per level group
  std::vector<std::unique_ptr<BlockProximal>> prox;  // per level group: its proximal steps' block QP (warm starts kept)
  LeastViolationReport lrep;
  std::vector<double> clo;  // the block QP's bounds as given
  std::vector<double> olo;  // rows' bounds before relaxing
  std::vector<std::vector<double>> xs;  // per level group: its optimum
  std::vector<char> solved;             // per level group: relaxed by its optimum
  std::string why;

  /// The least-violation step on the rows of `qp` (which cannot all hold), then the block QP
  /// on the relaxed bounds into out. nullptr on success (rw: each row's violation at out, by
  /// level group), else why it stopped; qp's bounds are restored either way.
  const char* least_violation(double* out, int cap);
};

const char* Controller::FastPath::least_violation(double* out, int cap) {
  const int m = qp.rows(), n = 2 * qp.robots;
  int ng = 0;
  for (int i = 0; i < m; ++i) ng = std::max(ng, group[static_cast<size_t>(i)] + 1);
  start.assign(static_cast<size_t>(ng) + 1, 0);
  for (int i = 0; i < m; ++i) ++start[static_cast<size_t>(group[static_cast<size_t>(i)]) + 1];
  for (int k = 0; k < ng; ++k) start[static_cast<size_t>(k) + 1] += start[static_cast<size_t>(k)];
  pos.resize(static_cast<size_t>(m));
  row_of.assign(start.begin(), start.end() - 1);  // the next free row of each group
  for (int i = 0; i < m; ++i) pos[static_cast<size_t>(i)] = row_of[static_cast<size_t>(group[static_cast<size_t>(i)])]++;
  row_of.resize(static_cast<size_t>(m));
  for (int i = 0; i < m; ++i) row_of[static_cast<size_t>(pos[static_cast<size_t>(i)])] = i;
  rows.clear(n);
  rlo.resize(static_cast<size_t>(m));
  rhi.assign(static_cast<size_t>(m), std::numeric_limits<double>::infinity());
  for (int r = 0; r < m; ++r) {
    const size_t i = static_cast<size_t>(row_of[static_cast<size_t>(r)]);
    int idx[4];
    double val[4];
    int cnt = 0;
    const int a = qp.ra[i], b = qp.rb[i];
    const double* gi = qp.g.data() + 4 * i;
    auto put = [&](int robot, const double* c) {
      idx[cnt] = 2 * robot;
      val[cnt++] = c[0];
      idx[cnt] = 2 * robot + 1;
      val[cnt++] = c[1];
    };
    if (b < 0) {
      put(a, gi);
    } else if (a < b) {
      put(a, gi);
      put(b, gi + 2);
    } else {
      put(b, gi + 2);
      put(a, gi);
    }
    rows.push_row(idx, val, cnt);
    rlo[static_cast<size_t>(r)] = qp.c[i];
  }
  if (lv.size() < static_cast<size_t>(ng)) lv.resize(static_cast<size_t>(ng));
  while (prox.size() < static_cast<size_t>(ng)) prox.push_back(std::make_unique<BlockProximal>());
  rx.assign(static_cast<size_t>(n), 0.0);  // the first proximal centre; then each level's optimum
  rw.assign(static_cast<size_t>(m), 0.0);
  olo.assign(rlo.begin(), rlo.end());
  if (xs.size() < static_cast<size_t>(ng)) xs.resize(static_cast<size_t>(ng));
  solved.assign(static_cast<size_t>(ng), 0);
  for (int k = 0; k < ng; ++k) {
    const int first = start[static_cast<size_t>(k)], last = start[static_cast<size_t>(k) + 1];
    if (first == last) continue;
    auto holds = [&](const double* x) {  // rows [0, last) hold at x: this level's slack is 0
      for (int r = 0; r < last; ++r) {
        const double v = rows.dot(r, x), lo = rlo[static_cast<size_t>(r)];
        if (!(v >= lo - 1e-12 * std::max(1.0, std::abs(lo)))) return false;
      }
      return true;
    };
    if (holds(rx.data())) continue;  // the point reached so far
    // Before any level is solved, the levels above hold at rx = 0 on their own bounds: the
    // first level solved starts from the previous command instead (nearer the answer; the
    // rows above need not hold there), or skips if that holds it too.
    bool any = false;
    for (int j = 0; j < k; ++j) any = any || solved[static_cast<size_t>(j)];
    if (!any) {
      if (holds(centre.data())) {
        std::copy(centre.begin(), centre.begin() + n, rx.begin());
        continue;
      }
      std::copy(centre.begin(), centre.begin() + n, rx.begin());
    }
    BlockProximal& B = *prox[static_cast<size_t>(k)];
    B.first = first;
    B.cap = cap;
    B.last_ph = -1;
    // a level solved for the first time in a while starts from the working set of the
    // group's last block QP (the same rows by key)
    if (!B.solver[0].has_warm_start()) B.solver[0].warm_start_from(solver);
    B.qp.clear(qp.robots);
    for (int r = 0; r < qp.robots; ++r) B.qp.H[3 * static_cast<size_t>(r)] = B.qp.H[3 * static_cast<size_t>(r) + 2] = 1.0;
    for (int r = 0; r < last; ++r) {
      const size_t i = static_cast<size_t>(row_of[static_cast<size_t>(r)]);
      const double* gi = qp.g.data() + 4 * i;
      B.qp.add(qp.ra[i], gi[0], gi[1], qp.rb[i], gi[2], gi[3], rlo[static_cast<size_t>(r)], qp.key[i]);
    }
    if (!lv[static_cast<size_t>(k)].solve(B, rows, first, last, rlo.data(), rhi.data(), rx.data(), rw.data() + first, lrep))
      return lrep.infeasible ? "least violation: the levels above have no common point"
                             : "least violation: a level's optimum was not certified";
    LeastViolation::relax(rows, first, last, rx.data(), rlo.data(), rhi.data());
    xs[static_cast<size_t>(k)].assign(rx.begin(), rx.end());
    solved[static_cast<size_t>(k)] = 1;
  }
  // The block QP on the relaxed bounds starts from where the step's first solve found the rows
  // unable to hold (qp's rows, bounds relaxed since), and each retry with a margin from where
  // the previous attempt stopped, not from the previous control step's answer (N = 100 ring,
  // step 286: 53 + 52 subproblems -> 12 + 1).
  solver.warm_start_from_stop(qp);
  clo.assign(qp.c.begin(), qp.c.end());
  // The relaxed rows with nonzero slack hold the set on a face of theirs; when round-off
  // makes it look empty to the block QP, or leaves it rows it finds dependent or singular on
  // that face (many relaxed rows through one point), or cycling there to its iteration cap,
  // the bounds are relaxed again with a margin of round-off scale (LeastViolation::relax),
  // which moves the answer by that much at most. A retry after a ray starts from where that
  // attempt stopped; after any other stop, cold (that stop's working set is the dependent or
  // cycling one; N = 24 ring of tests/test_crowd_fast.py, step 151).
  bool ok = false;
  for (double margin : {0.0, 1e-13, 1e-11}) {
    if (margin > 0.0) {
      std::copy(olo.begin(), olo.end(), rlo.begin());
      for (int k = 0; k < ng; ++k)
        if (solved[static_cast<size_t>(k)])
          LeastViolation::relax(rows, start[static_cast<size_t>(k)], start[static_cast<size_t>(k) + 1],
                                xs[static_cast<size_t>(k)].data(), rlo.data(), rhi.data(), margin);
    }
    for (int i = 0; i < m; ++i) qp.c[static_cast<size_t>(i)] = rlo[static_cast<size_t>(pos[static_cast<size_t>(i)])];
    ok = solver.solve(qp, out, cap);
    if (ok) break;
    if (solver.stop() == detail::BlockQPSolver::Stop::dual_ray)
      solver.warm_start_from_stop(qp);
    else
      solver.reset_warm_start();
  }
  std::copy(clo.begin(), clo.end(), qp.c.begin());
  if (ok) {  // each row's violation at the answer, on its own bound
    for (int r = 0; r < m; ++r)
      rw[static_cast<size_t>(r)] = std::max(0.0, olo[static_cast<size_t>(r)] - rows.dot(r, out));
    return nullptr;
  }
  why = std::string("least violation: the block QP on the relaxed bounds stopped (") + solver.failure() + ")";
  return why.c_str();
}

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
  F.group.clear();
  // ---- the equality level: H_r = Σ JᵀJ, h_r = Σ Jᵀ ė*, v_r = H_r⁻¹ h_r
  grow(F.x, 2 * static_cast<size_t>(nr));
  std::fill(F.x.begin(), F.x.begin() + 2 * nr, 0.0);
  double* hv = F.x.data();
  // f(entry, its robot in the group, J (m x 2, column-major), ė*) for each equality-level entry
  auto each_equality = [&](auto&& f) {
    for (size_t s = 0; s < ne; ++s) {
      const Entry& en = entries_[g.entries[s]];
      if (en.level == last)
        f(en, local_of_[static_cast<size_t>(en.task->robot(0))], J_.data() + en.off_J, rate_.data() + en.off_e);
    }
  };
  each_equality([&](const Entry& en, int lr, const double* J, const double* b) {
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
  });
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
        if (std::isfinite(F.lo[i])) {
          p.add(lr, ax, ay, -1, 0, 0, F.lo[i], key_of(pass, r, 2 * i));
          F.group.push_back(pass);
        }
        if (std::isfinite(F.hi[i])) {
          p.add(lr, -ax, -ay, -1, 0, 0, -F.hi[i], key_of(pass, r, 2 * i + 1));
          F.group.push_back(pass);
        }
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
      F.group.push_back(2 + en.level);
    }
    F.level_rows[static_cast<size_t>(en.level)] += en.m;
    barrier_rows += en.m;
  }
  for (int k = g.prow_begin; k < g.prow_end; ++k) {  // pair-set rows (type 3)
    const PairRow& pr = prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(k)])];
    p.add(local_of_[static_cast<size_t>(pr.a)], pr.ux, pr.uy, local_of_[static_cast<size_t>(pr.b)], -pr.ux, -pr.uy,
          pr.lower, key_of(3, static_cast<std::uint64_t>(pr.a), static_cast<std::uint64_t>(pr.b)));
    F.group.push_back(2 + pr.level);
    F.level_rows[static_cast<size_t>(pr.level)] += 1;
    ++barrier_rows;
  }
  const int cap = options_.solver.max_iterations > 0 ? options_.solver.max_iterations : 50 + 4 * p.rows();
  bool least = false;
  if (!F.solver.solve(p, out, cap)) {
    const char* why = F.solver.failure();
    // The least-violation step answers whenever the block QP stopped on its rows (a dual ray,
    // or active rows it found dependent or singular on a degenerate vertex of a jam), not only
    // on a ray: it is exact either way (each level's optimum certified from the point itself,
    // then the block QP on the relaxed bounds, whose KKT test is the same), and where the rows
    // can all hold every level's slack is 0 to round-off, so the relaxation moves no bound by
    // more than that. Its iteration cap and a robot the equality level does not fix still go
    // to the lexicographic solver.
    const detail::BlockQPSolver::Stop stop = F.solver.stop();
    if (fast_least_violation_ && stop != detail::BlockQPSolver::Stop::iteration_cap &&
        stop != detail::BlockQPSolver::Stop::robot_not_fixed) {
      F.centre.assign(2 * static_cast<size_t>(nr), 0.0);
      if (have_prev_)
        for (int lr = 0; lr < nr; ++lr) {
          const auto r = static_cast<size_t>(g.robots[static_cast<size_t>(lr)]);
          F.centre[2 * static_cast<size_t>(lr)] = prev_qdot_[2 * r];
          F.centre[2 * static_cast<size_t>(lr) + 1] = prev_qdot_[2 * r + 1];
        }
      why = F.least_violation(out, cap);
    }
    if (why) {
      ++diag_.fast_fallbacks;
      diag_.fast_fallback_reason = why;
      return false;
    }
    least = true;
  }
  ++diag_.fast_groups;
  {  // the equality level's slack is its residual ‖J q̇ − ė*‖ (as the lexicographic solver reports it)
    ScaledNorm res;
    each_equality([&](const Entry& en, int lr, const double* J, const double* b) {
      for (int i = 0; i < en.m; ++i) res.add(J[i] * out[2 * lr] + J[i + en.m] * out[2 * lr + 1] - b[i]);
    });
    LevelReport& d = diag_.levels[static_cast<size_t>(last)];
    d.slack_norm = std::hypot(d.slack_norm, res.value());
  }
  if (least) {  // each level's slack, as the lexicographic solver reports it
    ++diag_.least_violation;
    const int ng = static_cast<int>(F.start.size()) - 1;
    for (int k = 0; k < ng; ++k) {
      const int a = F.start[static_cast<size_t>(k)], b = F.start[static_cast<size_t>(k) + 1];
      if (a == b) continue;
      LevelReport& d = k < 2 ? diag_.limit_levels[k] : diag_.levels[static_cast<size_t>(k - 2)];
      d.slack_norm = std::hypot(d.slack_norm, scaled_norm(F.rw.data() + a, b - a));
    }
  }
  diag_.barrier_rows += barrier_rows;
  for (int pass = 0; pass < 2; ++pass) diag_.limit_levels[pass].rows += limit_rows_of[pass];
  diag_.limit_levels[0].iterations += F.solver.iterations();
  for (int l = 0; l < num_levels(); ++l) diag_.levels[static_cast<size_t>(l)].rows += F.level_rows[static_cast<size_t>(l)];
  diag_.levels[static_cast<size_t>(last)].rank += 2 * nr;
  each_equality([&](const Entry& en, int, const double*, const double*) {
    diag_.levels[static_cast<size_t>(last)].rows += en.m;
  });
  return true;
}

}  // namespace teamstack
