// HierarchySolver, fast path (docs/design.md#inequalities, "Fast path"), and prepared levels.
//
// Levels 1 … k*−1 hold only inequality rows (lower < upper), undamped; level k* is the first
// with equality rows, undamped, all of its rows equalities, J_{k*} of full column rank. If
// the inequality rows of the levels above k* have a common point, each of those levels has
// zero optimal slack, so the general path keeps every one of their rows as an inequality on
// its own bounds and fixes none; level k* then minimizes ½‖J_{k*} q̇ − ė*‖² over that
// polyhedron, a strictly convex QP with a unique solution, and the levels below k* have an
// empty null space (only their residuals are reported). SparseQP solves that QP.
//
// When it finds no common point, the least-violation step: for each level above k*, in
// order, its optimal slack w* on the sparse rows (LeastViolation, KKT-certified) over the
// levels above it as relaxed so far, then its own bounds relaxed to the values at the
// optimum (rows with w*_i ≠ 0 end exactly where every lexicographic optimum has them). The
// relaxed rows describe exactly the set the general path keeps (its fixed rows at their
// values, its zero-slack rows on their bounds), so the QP on the relaxed bounds is the
// lexicographic answer. When a level's optimum is not certified, or a QP stops at its cap,
// the general path runs.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <sstream>

#include "dot4.hpp"
#include "solver_internal.hpp"
#include "union_find.hpp"
#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"

namespace teamstack {

using detail::find_root;
using solver_detail::scale_of;

int HierarchySolver::fast_path_level(const std::vector<Level>& levels) const {
  const int p = static_cast<int>(levels.size());
  const int n = p ? static_cast<int>(levels[0].jacobian.cols()) : 0;
  int ks = -1;
  for (int k = 0; k < p && ks < 0; ++k) {
    const Level& L = levels[static_cast<size_t>(k)];
    const int m = static_cast<int>(L.jacobian.rows());
    if (!L.bounded()) {
      ks = k;
      break;
    }
    int eq = 0;
    for (int i = 0; i < m; ++i) eq += L.lo(i) == L.hi(i);
    if (eq == 0) {
      if (L.damping > 0.0) return -1;
      continue;
    }
    if (eq < m) return -1;  // a mixed level first: the general path
    ks = k;
  }
  if (ks < 0) return -1;
  const Level& E = levels[static_cast<size_t>(ks)];
  if (E.damping > 0.0 || E.jacobian.rows() < n) return -1;
  return ks;
}

// The sparse rows of levels 1 … k*−1 into A (row0: each level's first row) and of level k*
// into E, from the column-major Jacobians read column by column (SparseRows::append_dense).
void HierarchySolver::gather_fast_rows(const std::vector<Level>& levels, int ks, SparseRows& A, SparseRows& E,
                                       std::vector<int>& row0) {
  const int n = static_cast<int>(levels[0].jacobian.cols());
  A.clear(n);
  row0.assign(static_cast<size_t>(ks) + 1, 0);
  for (int k = 0; k < ks; ++k) {
    A.append_dense(levels[static_cast<size_t>(k)].jacobian, fill_);
    row0[static_cast<size_t>(k) + 1] = A.rows();
  }
  E.clear(n);
  E.append_dense(levels[static_cast<size_t>(ks)].jacobian, fill_);
}

// fa_, frow0_ and fj_ hold the rows (gathered): a new version of the rows, and, when level
// k*'s rows changed, the objective.
void HierarchySolver::install_fast_rows(int ks, bool objective_changed) {
  ++rows_version_;
  fast_ks_ = ks;
  if (!objective_changed) return;
  ++objective_version_;
  const int n = fa_.cols;
  const int me = fj_.rows();
  bool identity = me == n;
  for (int i = 0; identity && i < me; ++i) {
    const int e0 = fj_.start[static_cast<size_t>(i)];
    identity = fj_.start[static_cast<size_t>(i) + 1] - e0 == 1 && fj_.index[static_cast<size_t>(e0)] == i &&
               fj_.value[static_cast<size_t>(e0)] == 1.0;
  }
  identity_objective_ = identity;
  if (identity) {
    qp_.set_identity_objective(n);
    fast_objective_ = true;
  } else {
    fast_objective_ = qp_.set_objective(fj_);
  }
}

void HierarchySolver::build_fast_rows(const std::vector<Level>& levels, int ks, bool reuse) {
  if (reuse) return;
  fast_ks_ = -1;
  gather_fast_rows(levels, ks, fa_, fj_, frow0_);
  install_fast_rows(ks, true);
}

namespace {
// The same shape and the same bits (exact; a −0.0 against a 0.0 counts as a change).
bool same_dense(const Eigen::MatrixXd& a, const Eigen::MatrixXd& b) {
  return a.rows() == b.rows() && a.cols() == b.cols() &&
         (a.size() == 0 || std::memcmp(a.data(), b.data(), sizeof(double) * static_cast<size_t>(a.size())) == 0);
}
}  // namespace

// Levels passed in: each level's Jacobian is compared with the copy kept from the last such
// solve (a contiguous comparison of its values); the sparse rows of an unchanged level are
// carried over, a changed level's are gathered from its Jacobian. When nothing changed, the
// rows are reused as prepared levels' are (the objective's factor, the QPs' Gram factors);
// when only levels above k* changed, the objective's factor is kept.
bool HierarchySolver::gather_and_compare(const std::vector<Level>& levels, int ks) {
  const int n = static_cast<int>(levels[0].jacobian.cols());
  const bool cached = cache_owner_ == CacheOwner::copy && fast_ks_ == ks && fa_.cols == n &&
                      fdense_.size() >= static_cast<size_t>(ks) + 1;
  solver_detail::grow(fdense_, static_cast<size_t>(ks) + 1);
  bool rows_same = cached;
  for (int k = 0; k < ks && rows_same; ++k)
    rows_same = same_dense(fdense_[static_cast<size_t>(k)], levels[static_cast<size_t>(k)].jacobian);
  const bool objective_same = cached && same_dense(fdense_[static_cast<size_t>(ks)], levels[static_cast<size_t>(ks)].jacobian);
  if (rows_same && objective_same) return true;
  if (!rows_same) {
    fb_.clear(n);
    frow0b_.assign(static_cast<size_t>(ks) + 1, 0);
    for (int k = 0; k < ks; ++k) {
      const Eigen::MatrixXd& J = levels[static_cast<size_t>(k)].jacobian;
      Eigen::MatrixXd& kept = fdense_[static_cast<size_t>(k)];
      if (cached && same_dense(kept, J)) {  // carried over from fa_
        const int r0 = frow0_[static_cast<size_t>(k)], r1 = frow0_[static_cast<size_t>(k) + 1];
        const int e0 = fa_.start[static_cast<size_t>(r0)], e1 = fa_.start[static_cast<size_t>(r1)];
        const int shift = fb_.nonzeros() - e0;
        fb_.index.insert(fb_.index.end(), fa_.index.begin() + e0, fa_.index.begin() + e1);
        fb_.value.insert(fb_.value.end(), fa_.value.begin() + e0, fa_.value.begin() + e1);
        for (int r = r0 + 1; r <= r1; ++r) fb_.start.push_back(fa_.start[static_cast<size_t>(r)] + shift);
      } else {
        fb_.append_dense(J, fill_);
        kept = J;
      }
      frow0b_[static_cast<size_t>(k) + 1] = fb_.rows();
    }
    std::swap(fa_, fb_);
    std::swap(frow0_, frow0b_);
  }
  if (!objective_same) {
    const Eigen::MatrixXd& E = levels[static_cast<size_t>(ks)].jacobian;
    fj_.clear(n);
    fj_.append_dense(E, fill_);
    fdense_[static_cast<size_t>(ks)] = E;
  }
  fast_ks_ = -1;
  install_fast_rows(ks, !objective_same);
  return false;
}

void HierarchySolver::load_fast_bounds(const std::vector<Level>& levels, int ks) {
  const int ma = fa_.rows();
  const int me = static_cast<int>(levels[static_cast<size_t>(ks)].jacobian.rows());
  solver_detail::grow(flo_, static_cast<size_t>(ma));
  solver_detail::grow(fhi_, static_cast<size_t>(ma));
  solver_detail::grow(ft_, static_cast<size_t>(me));
  int r = 0;
  for (int k = 0; k < ks; ++k) {
    const Level& L = levels[static_cast<size_t>(k)];
    for (int i = 0; i < static_cast<int>(L.jacobian.rows()); ++i, ++r) {
      flo_[static_cast<size_t>(r)] = L.lo(i);
      fhi_[static_cast<size_t>(r)] = L.hi(i);
    }
  }
  const Level& E = levels[static_cast<size_t>(ks)];
  for (int i = 0; i < me; ++i) ft_[static_cast<size_t>(i)] = E.lo(i);
}

bool HierarchySolver::relax_infeasible_levels(int ks, bool same_rows, double margin) {
  const int n = fa_.cols;
  if (slack_solvers_.size() < static_cast<size_t>(ks)) {
    slack_solvers_.resize(static_cast<size_t>(ks));
    slack_version_.resize(static_cast<size_t>(ks), -1);
  }
  solver_detail::grow(fx_, static_cast<size_t>(n));
  solver_detail::grow(fw_, static_cast<size_t>(fa_.rows()));
  fslack_.assign(static_cast<size_t>(ks), 0.0);
  fiter_.assign(static_cast<size_t>(ks), 0);
  std::fill(fx_.begin(), fx_.begin() + n, 0.0);  // the first proximal centre; then each level's optimum
  if (fxlast_.size() != static_cast<size_t>(ks)) fxlast_.assign(static_cast<size_t>(ks), {});
  for (int k = 0; k < ks; ++k) {
    const int first = frow0_[static_cast<size_t>(k)], last = frow0_[static_cast<size_t>(k) + 1];
    if (first == last) continue;
    // A point that holds the level's rows and those above is its optimum (w* = 0): the point
    // reached so far, or this level's optimum of the last solve (a control step later).
    std::vector<double>& prev = fxlast_[static_cast<size_t>(k)];
    auto holds = [&](const double* x) {
      for (int i = 0; i < last; ++i) {
        const double v = fa_.dot(i, x), lo = flo_[static_cast<size_t>(i)], hi = fhi_[static_cast<size_t>(i)];
        if (v > hi + 1e-12 * scale_of(hi) || v < lo - 1e-12 * scale_of(lo)) return false;
      }
      return true;
    };
    const bool have_prev = prev.size() == static_cast<size_t>(n);
    bool feasible = holds(fx_.data());
    if (!feasible && have_prev && holds(prev.data())) {
      std::copy(prev.begin(), prev.end(), fx_.begin());
      feasible = true;
    }
    if (feasible) {
      std::fill(fw_.begin() + first, fw_.begin() + last, 0.0);
      for (int i = first; i < last; ++i)
        fw_[static_cast<size_t>(i)] = solver_detail::violation(fa_.dot(i, fx_.data()), flo_[static_cast<size_t>(i)],
                                                                fhi_[static_cast<size_t>(i)]);
      fslack_[static_cast<size_t>(k)] = 0.0;
      LeastViolation::relax(fa_, first, last, fx_.data(), flo_.data(), fhi_.data(), margin);
      continue;
    }
    if (have_prev) std::copy(prev.begin(), prev.end(), fx_.begin());  // the centre: the last optimum
    LeastViolation& S = slack_solvers_[static_cast<size_t>(k)];
    if (S.options().max_iterations != options_.max_iterations) {
      LeastViolationOptions o = S.options();
      o.max_iterations = options_.max_iterations;
      S.set_options(o);
    }
    bool ok = S.solve(fa_, first, last, flo_.data(), fhi_.data(), fx_.data(), fw_.data() + first, slack_report_,
                      same_rows && slack_version_[static_cast<size_t>(k)] == rows_version_);
    slack_version_[static_cast<size_t>(k)] = rows_version_;
    int iterations = slack_report_.qp_iterations;
    if (!ok && !slack_report_.infeasible && !slack_report_.hit_cap) {
      // Not certified within its proximal steps. The level may have a common point with the
      // (relaxed) rows above (w* = 0; the proximal iteration approaches it slowly when the
      // level's rows and those above meet at a small angle): one QP on rows [0, last), the
      // point nearest the last iterate that holds them all, answers that directly.
      if (feasible_point(last, fx_.data(), iterations) && holds(probe_x_.data())) {
        std::copy(probe_x_.begin(), probe_x_.begin() + n, fx_.begin());
        fiter_[static_cast<size_t>(k)] = iterations;
        for (int i = first; i < last; ++i)
          fw_[static_cast<size_t>(i)] = solver_detail::violation(fa_.dot(i, fx_.data()), flo_[static_cast<size_t>(i)],
                                                                  fhi_[static_cast<size_t>(i)]);
        fslack_[static_cast<size_t>(k)] = 0.0;
        prev.assign(fx_.begin(), fx_.begin() + n);
        LeastViolation::relax(fa_, first, last, fx_.data(), flo_.data(), fhi_.data(), margin);
        continue;
      }
      // Otherwise its proximal iteration goes on from where it stopped (x: its last iterate), a
      // few more rounds of its steps: slow, not stuck, in the rank-deficient stacks of
      // tests/test_inequality.py (about 240 steps where one round is 200).
      for (int round = 1; !ok && round < kLeastViolationRounds && !slack_report_.infeasible && !slack_report_.hit_cap;
           ++round) {
        ok = S.solve(fa_, first, last, flo_.data(), fhi_.data(), fx_.data(), fw_.data() + first, slack_report_, true);
        iterations += slack_report_.qp_iterations;
      }
    }
    fiter_[static_cast<size_t>(k)] = iterations;
    if (!ok) return false;
    fslack_[static_cast<size_t>(k)] = scaled_norm(fw_.data() + first, last - first);
    prev.assign(fx_.begin(), fx_.begin() + n);
    LeastViolation::relax(fa_, first, last, fx_.data(), flo_.data(), fhi_.data(), margin);
  }
  return true;
}

// The point nearest x that holds rows [0, last) of fa_ within their bounds, into probe_x_, by
// SparseQP (identity objective; the rows beyond last unbounded). False when it finds none.
bool HierarchySolver::feasible_point(int last, const double* x, int& iterations) {
  const int n = fa_.cols, ma = fa_.rows();
  solver_detail::grow(probe_lo_, static_cast<size_t>(ma));
  solver_detail::grow(probe_hi_, static_cast<size_t>(ma));
  solver_detail::grow(probe_x_, static_cast<size_t>(n));
  constexpr double inf = std::numeric_limits<double>::infinity();
  std::copy(flo_.begin(), flo_.begin() + last, probe_lo_.begin());
  std::copy(fhi_.begin(), fhi_.begin() + last, probe_hi_.begin());
  std::fill(probe_lo_.begin() + last, probe_lo_.begin() + ma, -inf);
  std::fill(probe_hi_.begin() + last, probe_hi_.begin() + ma, inf);
  if (probe_qp_.cols() != n || !probe_qp_.has_objective()) probe_qp_.set_identity_objective(n);
  if (probe_qp_.options().max_iterations != options_.max_iterations) {
    SparseQPOptions o = probe_qp_.options();
    o.max_iterations = options_.max_iterations;
    probe_qp_.set_options(o);
  }
  const bool ok = probe_qp_.solve(fa_, probe_lo_.data(), probe_hi_.data(), x, probe_x_.data(), probe_report_);
  iterations += probe_report_.iterations;
  return ok;
}

int HierarchySolver::append_rank(double* rows, int mf, int c, int& nq) {
  // rows: mf x c row-major. Projected off the basis Q (nq orthonormal vectors of length c) of
  // the rows taken so far (twice: classical Gram-Schmidt with one re-orthogonalization), then
  // the pivoted Gram-Schmidt of LevelFactor's rank rule: the row whose remaining norm is
  // largest relative to its threshold max(absolute_tolerance, rank_tolerance × its own norm)
  // joins while that ratio exceeds 1; the others are projected off it.
  solver_detail::grow(comp_r_, static_cast<size_t>(2 * mf));
  double* Q = comp_q_.data();
  double* thr2 = comp_r_.data();  // per row: threshold² (< 0 once taken)
  double* res2 = comp_r_.data() + mf;  // per row: remaining norm² (downdated)
  auto dot = [c](const double* a, const double* b) { return detail::dot4(a, b, c); };
  auto project_off = [&](double* v) {
    for (int pass = 0; pass < 2; ++pass)
      for (int q = 0; q < nq; ++q) {
        const double* qc = Q + static_cast<size_t>(q) * c;
        const double d = dot(qc, v);
        for (int l = 0; l < c; ++l) v[l] -= d * qc[l];
      }
  };
  for (int i = 0; i < mf; ++i) {
    double* ri = rows + static_cast<size_t>(i) * c;
    const double th = std::max(options_.absolute_tolerance, options_.rank_tolerance * std::sqrt(dot(ri, ri)));
    thr2[i] = th * th;
    project_off(ri);
    res2[i] = dot(ri, ri);
  }
  int added = 0;
  while (nq < c) {
    int p = -1;
    double best = 1.0;
    for (int i = 0; i < mf; ++i)
      if (thr2[i] >= 0.0 && res2[i] > best * thr2[i]) best = res2[i] / thr2[i], p = i;
    if (p < 0) break;
    double* rp = rows + static_cast<size_t>(p) * c;
    const double exact = dot(rp, rp);
    if (!(exact > thr2[p])) {  // the downdated norm was stale: refresh all and pick again
      bool any = false;
      for (int i = 0; i < mf; ++i)
        if (thr2[i] >= 0.0) {
          const double* ri = rows + static_cast<size_t>(i) * c;
          res2[i] = dot(ri, ri);
          any = any || res2[i] > thr2[i];
        }
      if (!any) break;
      continue;
    }
    double* qn = Q + static_cast<size_t>(nq) * c;
    std::copy(rp, rp + c, qn);
    project_off(qn);
    const double inv = 1.0 / std::sqrt(dot(qn, qn));
    for (int l = 0; l < c; ++l) qn[l] *= inv;
    ++nq;
    ++added;
    thr2[p] = -1.0;
    for (int i = 0; i < mf; ++i) {
      if (thr2[i] < 0.0) continue;
      double* ri = rows + static_cast<size_t>(i) * c;
      const double d = dot(qn, ri);
      for (int l = 0; l < c; ++l) ri[l] -= d * qn[l];
      res2[i] -= d * d;
    }
  }
  return added;
}

void HierarchySolver::fixed_row_ranks(int ks) {
  // Rows with nonzero optimal slack are fixed. The per-row rank rule (SolverOptions) does not
  // depend on how rows split into components, so each set of columns the fixed rows couple is
  // factored on its own, level by level, as the general path factors them on the null space
  // of the levels above: O(c³) per component of c columns, not O(n³).
  const int n = fa_.cols;
  fast_rank_.assign(static_cast<size_t>(ks), 0);
  comp_rows_.clear();
  for (int r = 0; r < frow0_[static_cast<size_t>(ks)]; ++r) {
    const double w = fw_[static_cast<size_t>(r)];
    if (w == 0.0 || fa_.start[static_cast<size_t>(r) + 1] == fa_.start[static_cast<size_t>(r)]) continue;
    const double bound = w > 0.0 ? fhi_[static_cast<size_t>(r)] - w : flo_[static_cast<size_t>(r)] - w;
    if (std::abs(w) > options_.slack_tolerance * scale_of(bound)) comp_rows_.push_back(r);
  }
  // the same rows (prepared levels) and the same fixed ones as the last time: the same ranks
  if (rank_version_ == rows_version_ && comp_rows_ == last_fixed_ && last_rank_.size() == static_cast<size_t>(ks)) {
    fast_rank_ = last_rank_;
    return;
  }
  last_fixed_ = comp_rows_;
  rank_version_ = -1;
  if (comp_rows_.empty()) {
    last_rank_ = fast_rank_;
    rank_version_ = rows_version_;
    return;
  }
  for (auto* v : {&uf_, &comp_of_, &col_pos_}) if (v->size() < static_cast<size_t>(n)) v->resize(static_cast<size_t>(n));
  for (int c = 0; c < n; ++c) uf_[static_cast<size_t>(c)] = c;
  for (const int r : comp_rows_) {
    const int e0 = fa_.start[static_cast<size_t>(r)], e1 = fa_.start[static_cast<size_t>(r) + 1];
    const int a = find_root(uf_, fa_.index[static_cast<size_t>(e0)]);
    for (int e = e0 + 1; e < e1; ++e) {
      const int b = find_root(uf_, fa_.index[static_cast<size_t>(e)]);
      if (a != b) uf_[static_cast<size_t>(b)] = a;
    }
  }
  // component ids (by first appearance), each component's columns and local positions
  std::fill(comp_of_.begin(), comp_of_.begin() + n, -1);
  std::fill(col_pos_.begin(), col_pos_.begin() + n, -1);
  int nc = 0;
  comp_start_.assign(1, 0);
  for (const int r : comp_rows_)
    for (int e = fa_.start[static_cast<size_t>(r)]; e < fa_.start[static_cast<size_t>(r) + 1]; ++e) {
      const int c = fa_.index[static_cast<size_t>(e)];
      const size_t root = static_cast<size_t>(find_root(uf_, c));
      if (comp_of_[root] < 0) {
        comp_of_[root] = nc++;
        comp_start_.push_back(0);
      }
      if (col_pos_[static_cast<size_t>(c)] < 0) col_pos_[static_cast<size_t>(c)] = comp_start_[static_cast<size_t>(comp_of_[root]) + 1]++;
    }
  // the fixed rows grouped by component, in level order within each (counting sort)
  comp_cols_.assign(static_cast<size_t>(nc) + 1, 0);  // row counts per component, then offsets
  for (const int r : comp_rows_)
    ++comp_cols_[static_cast<size_t>(comp_of_[static_cast<size_t>(find_root(uf_, fa_.index[static_cast<size_t>(fa_.start[static_cast<size_t>(r)])]))]) + 1];
  for (int q = 0; q < nc; ++q) comp_cols_[static_cast<size_t>(q) + 1] += comp_cols_[static_cast<size_t>(q)];
  fiter_.resize(static_cast<size_t>(ks) + comp_rows_.size());  // scratch after the ks counters
  int* order = fiter_.data() + ks;
  for (const int r : comp_rows_) {
    const int id = comp_of_[static_cast<size_t>(find_root(uf_, fa_.index[static_cast<size_t>(fa_.start[static_cast<size_t>(r)])]))];
    order[comp_cols_[static_cast<size_t>(id)]++] = r;
  }
  // comp_cols_[id] is now the end of component id's rows
  int begin = 0;
  for (int id = 0; id < nc; ++id) {
    const int end = comp_cols_[static_cast<size_t>(id)];
    const int cc = comp_start_[static_cast<size_t>(id) + 1];  // its column count
    if (comp_q_.size() < static_cast<size_t>(cc) * cc) comp_q_.resize(static_cast<size_t>(cc) * cc);
    int nq = 0, j = begin, level = 0;
    while (j < end && nq < cc) {
      while (order[j] >= frow0_[static_cast<size_t>(level) + 1]) ++level;
      int mf = 0;
      while (j + mf < end && order[j + mf] < frow0_[static_cast<size_t>(level) + 1]) ++mf;
      if (comp_j_.size() < static_cast<size_t>(mf) * cc) comp_j_.resize(static_cast<size_t>(mf) * cc);
      std::fill(comp_j_.begin(), comp_j_.begin() + static_cast<long>(mf) * cc, 0.0);
      for (int q = 0; q < mf; ++q) {
        const int r = order[j + q];
        for (int e = fa_.start[static_cast<size_t>(r)]; e < fa_.start[static_cast<size_t>(r) + 1]; ++e)
          comp_j_[static_cast<size_t>(q) * static_cast<size_t>(cc) +
                  static_cast<size_t>(col_pos_[static_cast<size_t>(fa_.index[static_cast<size_t>(e)])])] =
              fa_.value[static_cast<size_t>(e)];
      }
      fast_rank_[static_cast<size_t>(level)] += append_rank(comp_j_.data(), mf, cc, nq);
      j += mf;
    }
    begin = end;
  }
  fiter_.resize(static_cast<size_t>(ks));
  last_rank_ = fast_rank_;
  rank_version_ = rows_version_;
}

void HierarchySolver::fast_path_reports(const std::vector<Level>& levels, int ks, bool least, HierarchyResult& res) {
  // As the general path gives them: the levels above k* fix their rows with nonzero slack
  // (none when their rows have a common point); level k* fixes every direction left; the
  // levels below have no null space.
  const int p = static_cast<int>(levels.size());
  const int n = static_cast<int>(res.qdot.size());
  const double* x = res.qdot.data();
  int above = 0;
  for (int k = 0; k < p; ++k) {
    const Level& L = levels[static_cast<size_t>(k)];
    LevelReport& rep = res.levels[static_cast<size_t>(k)];
    rep.hit_cap = false;
    if (k < ks) {
      const int r0 = frow0_[static_cast<size_t>(k)];
      solver_detail::report_at_solution(L, options_.slack_tolerance, [&](int i) { return fa_.dot(r0 + i, x); }, rep);
      rep.rank = least ? fast_rank_[static_cast<size_t>(k)] : 0;
      rep.iterations = least ? fiter_[static_cast<size_t>(k)] : 0;
      rep.slack_norm = least ? fslack_[static_cast<size_t>(k)] : rep.residual;
      above += rep.rank;
    } else if (k == ks && fj_.rows() == static_cast<int>(L.jacobian.rows())) {
      // level k*: its sparse rows (the objective's), not the dense Jacobian
      solver_detail::report_at_solution(L, options_.slack_tolerance, [&](int i) { return fj_.dot(i, x); }, rep);
      rep.rank = n - above;
      rep.iterations = qp_report_.iterations;
      rep.slack_norm = rep.residual;
    } else {
      const int m = static_cast<int>(L.jacobian.rows());
      solver_detail::report_at_solution(
          L, options_.slack_tolerance,
          [&](int i) {
            const double* a = L.jacobian.data() + i;
            double v = 0.0;
            for (int l = 0; l < n; ++l) v += a[static_cast<size_t>(l) * m] * x[l];
            return v;
          },
          rep);
      rep.rank = k == ks ? n - above : 0;
      rep.iterations = k == ks ? qp_report_.iterations : 0;
      rep.slack_norm = rep.residual;
    }
  }
}

bool HierarchySolver::solve_fast_path(const std::vector<Level>& levels, HierarchyResult& res) {
  if (!options_.fast_path) return false;
  const int ks = fast_path_level(levels);
  if (ks < 0) return false;
  // Reuse the rows (and what depends on them: the objective's factor, the QPs' Gram factors)
  // for the prepared levels (their Jacobians are fixed; prepare() clears the cache), and for
  // levels passed in whose rows equal those of the last such solve.
  bool reuse;
  if (in_prepared_) {
    if (cache_owner_ != CacheOwner::prepared) cache_prepared_ = false;
    cache_owner_ = CacheOwner::prepared;
    reuse = cache_prepared_ && fast_ks_ == ks;
    build_fast_rows(levels, ks, reuse);
  } else {
    reuse = gather_and_compare(levels, ks);
    cache_owner_ = CacheOwner::copy;
  }
  cache_prepared_ = in_prepared_;
  if (!fast_objective_) return false;
  load_fast_bounds(levels, ks);
  double* x = res.qdot.data();
  for (SparseQP* q : {&qp_, &lqp_})
    if (q->options().max_iterations != options_.max_iterations) {
      SparseQPOptions qo = q->options();
      qo.max_iterations = options_.max_iterations;
      q->set_options(qo);
    }
  // The route the last answer took: a stack that needed the least-violation step usually
  // needs it again at the next control step (when every level turns out feasible, it gives
  // the same answer, and the next solve tries the plain QP again).
  if (!last_least_) {
    if (reuse && qp_version_ == rows_version_) qp_.assume_same_rows();  // only the bounds changed
    qp_version_ = rows_version_;
    if (qp_.solve(fa_, flo_.data(), fhi_.data(), ft_.data(), x, qp_report_)) {
      res.fast_path = true;
      fast_path_reports(levels, ks, false, res);
      return true;
    }
    // no common point, or its cap (degenerate rows without a common point can keep the dual
    // iteration from proving it): the least-violation step, right either way
  }
  // No common point: the least-violation step, then the QP on the relaxed bounds. The rows
  // with nonzero slack hold that set on a face of theirs, at values a_i q̇* computed in
  // floating point, and SparseQP holds each row only to its feasibility tolerance
  // (× max(1, |bound|)): when round-off makes the face look empty (to the QP on the relaxed
  // rows, or to a later level's least-violation QP, whose rows above are relaxed), the step is
  // retried with the relaxed rows given a margin of that tolerance, then of ten times it
  // (LeastViolation::relax: δ_i = margin × max(1, |a_i q̇*|)); a larger margin would move the
  // answer by more than the tests' agreement with the general path allows, so the general
  // path answers instead.
  last_least_ = false;
  bool solved = false;
  const char* why = "the QP on the relaxed rows found their face empty at every margin";
  const double tol = lqp_.options().feasibility_tolerance;
  for (const double margin : {0.0, tol, 10.0 * tol}) {
    if (margin > 0.0) load_fast_bounds(levels, ks);  // the levels' own bounds, relaxed again
    if (!relax_infeasible_levels(ks, reuse || margin > 0.0, margin)) {
      if (slack_report_.infeasible) {  // a relaxed level above looked empty
        why = "a level's least-violation QP found the relaxed levels above empty at every margin";
        continue;
      }
      why = slack_report_.hit_cap ? "a level's least-violation QP stopped at its iteration cap"
                                  : "a level's least violation was not certified within its proximal steps";
      break;  // not certified (or its cap): the general path
    }
    if (lqp_objective_ != objective_version_) {
      if (identity_objective_) {
        lqp_.set_identity_objective(fa_.cols);
        lqp_objective_ = objective_version_;
      } else if (lqp_.set_objective(fj_)) {
        lqp_objective_ = objective_version_;
      }
    }
    if (lqp_objective_ != objective_version_) {
      why = "the objective was not accepted";
      break;
    }
    if (reuse && margin == 0.0 && lqp_version_ == rows_version_) lqp_.assume_same_rows();
    lqp_version_ = rows_version_;
    solved = lqp_.solve(fa_, flo_.data(), fhi_.data(), ft_.data(), x, qp_report_);
    if (!solved && !qp_report_.infeasible) why = "the QP on the relaxed rows stopped at its iteration cap";
    if (solved || !qp_report_.infeasible) break;
  }
  if (!solved) {
    res.fast_path_fallback = true;
    res.fallback_reason = why;
    return false;
  }
  fixed_row_ranks(ks);
  bool slack = false;  // some level above k* has nonzero slack
  for (int k = 0; k < ks; ++k) slack = slack || fslack_[static_cast<size_t>(k)] > 0.0;
  last_least_ = slack;
  res.fast_path = true;
  res.least_violation = slack;
  fast_path_reports(levels, ks, true, res);
  return true;
}

// ------------------------------------------------------------------ prepared levels

void HierarchySolver::prepare(std::vector<Level> levels) {
  const int n = validate_levels(levels);
  prepared_ = std::move(levels);
  prepared_result_.qdot.setZero(n);
  prepared_result_.levels.assign(prepared_.size(), LevelReport{});
  cache_prepared_ = false;
}

static Level& prepared_level(std::vector<Level>& levels, int level) {
  if (level < 1) {
    std::ostringstream s;
    s << "level: priority levels are numbered from 1 (level 1 = highest priority), got " << level;
    throw_invalid(s.str());
  }
  if (static_cast<size_t>(level) > levels.size()) {
    std::ostringstream s;
    s << "level: expected 1.." << levels.size() << " (the prepared levels), got " << level;
    throw_invalid(s.str());
  }
  return levels[static_cast<size_t>(level) - 1];
}

void HierarchySolver::set_bounds(int level, const double* lower, int n_lower, const double* upper, int n_upper) {
  Level& L = prepared_level(prepared_, level);
  const int m = static_cast<int>(L.jacobian.rows());
  if (!L.bounded()) {
    std::ostringstream s;
    s << "level " << level << ": expected a level given by bounds, got an equality level (use set_rate)";
    throw_invalid(s.str());
  }
  for (int side = 0; side < 2; ++side) {
    const int cnt = side ? n_upper : n_lower;
    Eigen::VectorXd& have = side ? L.upper : L.lower;
    if (cnt == 0) continue;
    if (cnt != m) {
      std::ostringstream s;
      s << "level " << level << ": " << (side ? "upper" : "lower") << ": expected " << m
        << " values (one per Jacobian row), got " << cnt;
      throw_shape(s.str());
    }
    if (have.size() == 0) {
      std::ostringstream s;
      s << "level " << level << ": " << (side ? "upper" : "lower")
        << ": the level was prepared without this side; prepare it with that side (±inf where unbounded)";
      throw_invalid(s.str());
    }
  }
  // check before changing anything
  for (int i = 0; i < m; ++i) {
    const double lo = n_lower ? lower[i] : L.lo(i), hi = n_upper ? upper[i] : L.hi(i);
    if (std::isnan(lo) || std::isnan(hi) || lo > hi || lo == std::numeric_limits<double>::infinity() ||
        hi == -std::numeric_limits<double>::infinity()) {
      std::ostringstream s;
      s << "level " << level << " row " << i
        << ": expected lower <= upper with lower < +inf and upper > -inf (no nan), got [" << lo << ", " << hi << "]";
      throw_invalid(s.str());
    }
  }
  if (n_lower) std::copy(lower, lower + m, L.lower.data());
  if (n_upper) std::copy(upper, upper + m, L.upper.data());
}

void HierarchySolver::set_rate(int level, const double* rate, int n) {
  Level& L = prepared_level(prepared_, level);
  const int m = static_cast<int>(L.jacobian.rows());
  if (L.bounded()) {
    std::ostringstream s;
    s << "level " << level << ": expected an equality level, got a level given by bounds (use set_bounds)";
    throw_invalid(s.str());
  }
  if (n != m) {
    std::ostringstream s;
    s << "level " << level << ": rate: expected " << m << " values (one per Jacobian row), got " << n;
    throw_shape(s.str());
  }
  for (int i = 0; i < m; ++i)
    if (!std::isfinite(rate[i])) {
      std::ostringstream s;
      s << "level " << level << ": rate[" << i << "]: expected a finite value, got " << rate[i];
      throw_invalid(s.str());
    }
  std::copy(rate, rate + m, L.rate.data());
}

const HierarchyResult& HierarchySolver::solve_prepared() {
  if (prepared_.empty()) throw_invalid("solve_prepared: no levels prepared (call prepare(levels) first)");
  in_prepared_ = true;
  try {
    solve_unchecked(prepared_, prepared_result_);
  } catch (...) {
    in_prepared_ = false;
    throw;
  }
  in_prepared_ = false;
  return prepared_result_;
}

}  // namespace teamstack
