// Controller: the structured path (row space of the levels above kept as blocks on
// the supports of the rows).
#include <algorithm>
#include <cmath>
#include <sstream>

#include <Eigen/Cholesky>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "controller_internal.hpp"
#include "sparse_ldlt.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::grow;

// The factors of a Sparse or Fixed component (docs/design.md#structure). Sparse: the rows A
// (mc x n, group columns) and the LDLᵀ of their Gram matrix A Aᵀ (its pivots are the squared
// residuals of the rows, each projected off the rows before it, which is what the per-row
// rank rule compares). Fixed: its rows R (single-robot rows on the columns of the Sparse
// component `base` above), H⁻¹ = (RᵀR)⁻¹ (2 x 2 blocks) and the LDLᵀ of A H⁻¹ Aᵀ, for the
// KKT system H Δ + Aᵀμ = Rᵀb, A Δ = 0 (minimize ‖R Δ − b‖ on the null space of A).
struct Controller::SparseComp {
  using SpMat = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
  SpMat A, R, Hinv;
  Eigen::SimplicialLDLT<SpMat> ldlt;  // Sparse: of A Aᵀ; Fixed: of A H⁻¹ Aᵀ
  Eigen::SimplicialLDLT<SpMat> damped;  // Sparse on a damped level: of A Aᵀ + λ²I
  double lambda2 = 0.0;                 // λ² of the level
  std::shared_ptr<SparseComp> base;   // Fixed: the Sparse component above
  StructuredNode* base_node = nullptr;
  int base_comp = -1;
  std::vector<Eigen::Triplet<double, int>> trip;
  Eigen::VectorXd t, y, x, g, h, r1, r2;
  // Sparse with dependent rows (split_dependent): A holds the independent rows B only (at the
  // positions `kept` of the component's rows), the others (positions `dep`) are D = C B with
  // C = D Bᵀ(B Bᵀ)⁻¹, Ct = Cᵀ (mb x md), Y = F⁻¹ Ct with F the factor of B Bᵀ (+ λ²I when
  // damped), and the md x md Cholesky factor of T = I + C (Cᵀ − λ² Y).
  std::vector<int> kept, dep;
  Eigen::MatrixXd Ct, Y;
  Eigen::LLT<Eigen::MatrixXd> T;
  Eigen::VectorXd bt, w, dw, kw, s;
  detail::SparseLDLT reveal;  // the rank-revealing LDLᵀ of the scaled Gram matrix of all rows
  std::vector<int> order, pos, start, idx, rowsel;
  std::vector<Eigen::Triplet<double>> gram;
  // Sparse: the norms of the rows of A before projection (the rank rule's). Stacked (a level
  // below a Sparse component whose single-robot rows do not fix every robot): A = [A_base; R],
  // the first `stacked` rows the base's (target 0), the level's own rows R after them.
  std::vector<double> norms;
  int stacked = 0;
  // (members so that they read the controller's projected rows)
  static bool split_dependent(Controller& self, StructuredNode::Comp& comp, int n, const SpMat& G);
  static bool factor_stacked(Controller& self, StructuredNode::Comp& comp, StructuredNode::Comp& base, int n);
};

namespace {
using SpMat = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
// t = A v over the columns `cols` of v (A: mc x n column-major)
void times_cols(const SpMat& A, const double* v, const std::vector<int>& cols, Eigen::VectorXd& t) {
  t.setZero();
  for (int c : cols) {
    const double vc = v[c];
    if (vc == 0.0) continue;
    for (SpMat::InnerIterator it(A, c); it; ++it) t[it.row()] += it.value() * vc;
  }
}
// The projected rows `rows` (their supports `cols` and values `vals`) as a rows.size() x n
// sparse matrix M, the nonzero values only (trip: workspace).
void rows_matrix(const std::vector<int>& rows, const std::vector<std::vector<int>>& cols,
                 const std::vector<std::vector<double>>& vals, int n, std::vector<Eigen::Triplet<double, int>>& trip,
                 SpMat& M) {
  trip.clear();
  const int mc = static_cast<int>(rows.size());
  for (int rr = 0; rr < mc; ++rr) {
    const auto& sup = cols[static_cast<size_t>(rows[rr])];
    const auto& val = vals[static_cast<size_t>(rows[rr])];
    for (size_t t = 0; t < sup.size(); ++t)
      if (val[t] != 0.0) trip.emplace_back(rr, sup[t], val[t]);
  }
  M.resize(mc, n);
  M.setFromTriplets(trip.begin(), trip.end());
}
// (Aᵀ y)_c for column c
double dot_col(const SpMat& A, int c, const Eigen::VectorXd& y) {
  double s = 0.0;
  for (SpMat::InnerIterator it(A, c); it; ++it) s += it.value() * y[it.row()];
  return s;
}
// Most dependent rows a Sparse component may have (each costs a solve when the component is
// factored and a dense column of Cᵀ in every step); beyond, it is factored densely.
constexpr int kMaxDependentRows = 64;

// factor_sparse's bar for a clearly independent row: its pivot at least max(κ·‖row‖, floor)²
// with κ = max(1e-5, 1e3·rank_tolerance) and floor = 100·absolute_tolerance.
struct PivotBar {
  double kappa, floor;
  explicit PivotBar(const SolverOptions& o)
      : kappa(std::max(1e-5, 1e3 * o.rank_tolerance)), floor(100.0 * o.absolute_tolerance) {}
  double threshold(double norm) const { return std::max(kappa * norm, floor); }
};

// Every pivot of F (an LDLᵀ of the Gram matrix of m rows, succeeded) above the bar, with
// norm(j) the norm the rank rule gives row j.
template <class Norm>
bool pivots_clear(const Eigen::SimplicialLDLT<SpMat>& F, int m, const PivotBar& bar, Norm norm) {
  const auto& D = F.vectorD();
  const auto& P = F.permutationP().indices();
  for (int j = 0; j < m; ++j) {
    const double th = bar.threshold(norm(j));
    if (!(D[P[j]] >= th * th)) return false;
  }
  return true;
}
}  // namespace

// Structured factorization of a level: each row r is projected on the complement of the
// row space of the levels above, r − Σ_b ⟨r, b⟩ b over the orthonormal blocks b whose
// support overlaps r's (the others are orthogonal to r already); the projected rows are
// split into components of connected support and each is factored on its own columns.
void Controller::factor_structured(Group& g, StructuredNode& node, const StructuredNode* parent, size_t s0,
                                   size_t s1, int mask, double damping) {
  const int n = g.n, nrob = n / 2;
  grow(sw_, n);
  grow(smark_, n);
  grow(spos_, n);
  grow(sroot_, nrob);
  grow(sfix_robot_, nrob);
  sn_ = n;
  node.parent = parent;
  for (int attempt = 0; attempt < 2; ++attempt) {
    sfix_off_ = attempt > 0;  // a Fixed component failed its checks: factor the level as before
    mark_fixed_rows(g, parent, s0, s1, mask, damping);
    node.m = project_level_rows(g, parent, s0, s1, mask);
    split_components(node, nrob);
    if (factor_components(node, damping)) break;
  }
  sfix_off_ = false;
  index_components(node, n);
}

// Step 0 (sparse path): the level's rows that complete a Sparse component above into the
// whole of its columns, or are stacked on it. A Sparse component is a candidate when no
// other component with rank, on any level above, touches its robots (the row space above is
// then span(A) on its columns); its rows are kept when every row of the level that touches
// its robots is a single-robot row. Kept rows are not projected (srow_fix_[row] =
// candidate); factor_fixed then takes the KKT system when they fix each of its robots
// (H_r = Σ J_rᵀJ_r positive definite), else factor_stacked when the level is undamped, else
// the level is factored again without candidates.
void Controller::mark_fixed_rows(Group& g, const StructuredNode* parent, size_t s0, size_t s1, int mask,
                                 double damping) {
  auto present = [mask](const Entry& en) { return !en.member || ((mask >> en.bit) & 1); };
  int m = 0;
  for (size_t i = s0; i < s1; ++i)
    if (present(entries_[g.entries[i]])) m += entries_[g.entries[i]].m;
  srow_fix_.assign(static_cast<size_t>(m), -1);
  sfix_.clear();
  (void)damping;  // a damped level is solved through the damped KKT system (factor_fixed)
  if (options_.sparse_rows == 0 || sfix_off_ || !parent) return;
  const int nrob = g.n / 2;
  std::fill(sfix_robot_.begin(), sfix_robot_.begin() + nrob, -1);
  for (const StructuredNode* p = parent; p; p = p->parent) {
    for (int ci = 0; ci < p->ncomp; ++ci) {
      const auto& comp = p->comps[ci];
      if (comp.kind != StructuredNode::Comp::Kind::Sparse || comp.rank == 0) continue;
      bool top = true;
      int last = -1;
      for (size_t t = 0; t < comp.cols.size() && top; ++t) {
        const int rb = comp.cols[t] / 2;
        if (rb == last) continue;
        last = rb;
        int count = 0;
        for (const StructuredNode* q = parent; q; q = q->parent)
          count += (q->robot_start[rb + 1] - q->robot_start[rb]) + static_cast<int>(q->dense.size());
        top = count == 1;
      }
      if (!top) continue;
      const int k = static_cast<int>(sfix_.size());
      sfix_.push_back(FixCandidate{const_cast<StructuredNode*>(p), ci, true});
      for (int c : comp.cols) sfix_robot_[c / 2] = k;
    }
  }
  if (sfix_.empty()) return;
  // a candidate's rows must all be single-robot rows (whether they fix every robot, or the
  // level is stacked on the component instead, factor_fixed decides)
  for (size_t i = s0; i < s1; ++i) {
    const Entry& en = entries_[g.entries[i]];
    if (!present(en) || en.k == 1) continue;
    for (int j = 0; j < en.k; ++j) {
      const int k = sfix_robot_[local_of_[static_cast<size_t>(en.task->robot(j))]];
      if (k >= 0) sfix_[k].ok = false;  // a row coupling this component to other columns
    }
  }
  int row = 0;
  for (size_t i = s0; i < s1; ++i) {
    const Entry& en = entries_[g.entries[i]];
    if (!present(en)) continue;
    int k = -1;
    if (en.k == 1) {
      k = sfix_robot_[local_of_[static_cast<size_t>(en.task->robot(0))]];
      if (k >= 0 && !sfix_[k].ok) k = -1;
    }
    for (int ii = 0; ii < en.m; ++ii) srow_fix_[row++] = k;
  }
}

// Step 1: the level's present rows, each projected off the row space of the levels above
// (prow_cols_/prow_vals_: sparse, on group columns; prow_norm_: norms before projection).
// Returns the number of rows.
int Controller::project_level_rows(Group& g, const StructuredNode* parent, size_t s0, size_t s1, int mask) {
  auto present = [mask](const Entry& en) { return !en.member || ((mask >> en.bit) & 1); };
  int m = 0;
  for (size_t i = s0; i < s1; ++i) {
    const Entry& en = entries_[g.entries[i]];
    if (!present(en)) continue;
    for (int ii = 0; ii < en.m; ++ii, ++m) {
      if (prow_cols_.size() <= static_cast<size_t>(m)) {
        prow_cols_.resize(m + 1);
        prow_vals_.resize(m + 1);
      }
      std::vector<int>& sup = prow_cols_[m];
      sup.clear();
      ++sstamp_;
      const double* Je = J_.data() + en.off_J;
      double norm2 = 0.0;
      for (int j = 0; j < 2 * en.k; ++j) {
        const int c = 2 * local_of_[static_cast<size_t>(en.task->robot(j / 2))] + j % 2;
        const double v = Je[ii + static_cast<size_t>(j) * en.m];
        sw_[c] = v;
        norm2 += v * v;
        smark_[c] = sstamp_;
        sup.push_back(c);
      }
      grow(prow_norm_, m + 1);
      prow_norm_[m] = std::sqrt(norm2);
      auto project = [&](StructuredNode::Comp& comp) {
        if (comp.stamp == sstamp_ || comp.rank == 0) return;
        comp.stamp = sstamp_;
        if (comp.kind == StructuredNode::Comp::Kind::Sparse) {
          if (comp.sp->stacked > 0) comp.sp->base_node->comps[comp.sp->base_comp].stamp = sstamp_;  // within it
          project_sparse(comp, sup);
          return;
        }
        if (comp.kind == StructuredNode::Comp::Kind::Fixed) {
          // with its Sparse component above, the whole of its columns: the row loses its part there
          comp.sp->base_node->comps[comp.sp->base_comp].stamp = sstamp_;
          for (int c : comp.cols)
            if (smark_[c] == sstamp_) sw_[c] = 0.0;
          sup.erase(std::remove_if(sup.begin(), sup.end(),
                                   [&](int c) { return std::binary_search(comp.cols.begin(), comp.cols.end(), c); }),
                    sup.end());
          return;
        }
        const double* Q = comp.F.range_basis();
        const int nc = static_cast<int>(comp.cols.size());
        for (int q = 0; q < comp.F.rank(); ++q) {
          const double* qc = Q + static_cast<size_t>(q) * nc;
          double dot = 0.0;
          for (int t = 0; t < nc; ++t) dot += qc[t] * sw_[comp.cols[t]];
          if (dot == 0.0) continue;
          for (int t = 0; t < nc; ++t) {
            const int c = comp.cols[t];
            if (smark_[c] != sstamp_) {
              smark_[c] = sstamp_;
              sw_[c] = 0.0;
              sup.push_back(c);
            }
            sw_[c] -= dot * qc[t];
          }
        }
      };
      for (const StructuredNode* p = srow_fix_[static_cast<size_t>(m)] >= 0 ? nullptr : parent; p; p = p->parent) {
        auto* pn = const_cast<StructuredNode*>(p);
        for (int j = 0; j < en.k; ++j) {
          const int rl = local_of_[static_cast<size_t>(en.task->robot(j))];
          for (int x = pn->robot_start[rl]; x < pn->robot_start[rl + 1]; ++x) project(pn->comps[pn->robot_list[x]]);
        }
        for (int d : pn->dense) project(pn->comps[d]);
      }
      std::vector<double>& vals = prow_vals_[m];
      vals.resize(sup.size());
      for (size_t t = 0; t < sup.size(); ++t) {
        vals[t] = sw_[sup[t]];
        sw_[sup[t]] = 0.0;
      }
    }
  }
  return m;
}

// Step 2: components of connected support of the projected rows (union-find over the
// group's robots); node.comps[0, ncomp) get their rows.
void Controller::split_components(StructuredNode& node, int nrob) {
  const int m = node.m;
  for (int r = 0; r < nrob; ++r) sroot_[r] = r;
  auto root = [&](int r) {
    while (sroot_[r] != r) r = sroot_[r] = sroot_[sroot_[r]];
    return r;
  };
  for (int i = 0; i < m; ++i) {
    if (srow_fix_[static_cast<size_t>(i)] >= 0) continue;  // its own component (mark_fixed_rows)
    const auto& sup = prow_cols_[i];
    const int r0 = root(sup[0] / 2);
    for (size_t t = 1; t < sup.size(); ++t) {
      const int rt = root(sup[t] / 2);
      if (rt != r0) sroot_[rt] = r0;
    }
  }
  grow(sroot_comp_, nrob);
  for (int i = 0; i < m; ++i) sroot_comp_[root(prow_cols_[i][0] / 2)] = -1;
  int nc = 0;
  grow(srow_comp_, m);
  auto open = [&]() {
    ++nc;
    if (node.comps.size() < static_cast<size_t>(nc)) node.comps.resize(nc);
    auto& c = node.comps[nc - 1];
    c.rows.clear();
    c.cols.clear();
    c.stamp = -1;
    c.kind = StructuredNode::Comp::Kind::Dense;
    c.rank = 0;
    return nc - 1;
  };
  std::vector<int>& fix_comp = sx_idx_;
  fix_comp.assign(sfix_.size(), -1);
  for (int i = 0; i < m; ++i) {
    const int k = srow_fix_[static_cast<size_t>(i)];
    if (k >= 0) {
      if (fix_comp[k] < 0) {
        fix_comp[k] = open();
        node.comps[fix_comp[k]].kind = StructuredNode::Comp::Kind::Fixed;
      }
      srow_comp_[i] = fix_comp[k];
    } else {
      const int rt = root(prow_cols_[i][0] / 2);
      if (sroot_comp_[rt] < 0) sroot_comp_[rt] = open();
      srow_comp_[i] = sroot_comp_[rt];
    }
    node.comps[srow_comp_[i]].rows.push_back(i);
  }
  node.ncomp = nc;
}

// Step 3: each component factored on its own columns (thin: range basis only), with the
// per-row rank rule applied to the rows' norms before projection.
bool Controller::factor_components(StructuredNode& node, double damping) {
  node.rank = 0;
  const int n = sn_;
  for (int ci = 0; ci < node.ncomp; ++ci) {
    auto& comp = node.comps[ci];
    ++sstamp_;
    for (int i : comp.rows)
      for (int c : prow_cols_[i])
        if (smark_[c] != sstamp_) {
          smark_[c] = sstamp_;
          comp.cols.push_back(c);
        }
    std::sort(comp.cols.begin(), comp.cols.end());
    const int ncols = static_cast<int>(comp.cols.size()), mc = static_cast<int>(comp.rows.size());
    if (comp.kind == StructuredNode::Comp::Kind::Fixed) {
      if (!factor_fixed(comp, n, damping)) return false;
      node.rank += comp.rank;
      continue;
    }
    if (options_.sparse_rows > 0 && mc >= options_.sparse_rows) {
      size_t nnz = 0;
      for (int i : comp.rows) nnz += prow_cols_[i].size();
      if (nnz <= 8 * static_cast<size_t>(mc) && factor_sparse(comp, n, damping)) {
        node.rank += comp.rank;
        continue;
      }
    }
    comp.kind = StructuredNode::Comp::Kind::Dense;
    for (int t = 0; t < ncols; ++t) spos_[comp.cols[t]] = t;
    grow(Jlevel_, static_cast<size_t>(mc) * ncols);
    grow(sb_, mc);
    double* J = Jlevel_.data();
    std::fill(J, J + static_cast<size_t>(mc) * ncols, 0.0);
    for (int rr = 0; rr < mc; ++rr) {
      const auto& sup = prow_cols_[comp.rows[rr]];
      const auto& vals = prow_vals_[comp.rows[rr]];
      for (size_t t = 0; t < sup.size(); ++t) J[rr + static_cast<size_t>(spos_[sup[t]]) * mc] = vals[t];
      sb_[rr] = prow_norm_[comp.rows[rr]];  // norms before projection: the rank rule is per row
    }
    comp.F.factor(nullptr, ncols, J, mc, mc, ncols, damping, options_.solver, /*thin=*/true, sb_.data());
    comp.rank = comp.F.rank();
    node.rank += comp.rank;
  }
  return true;
}

// A Sparse component: its rows A and the LDLᵀ of A Aᵀ. A row is independent when its pivot
// (the squared residual of the row projected off the rows eliminated before it) is clearly
// above the rank rule's threshold: at least max(κ·‖row‖, 100·absolute_tolerance)² with
// κ = max(1e-5, 1e3·rank_tolerance), far above the pivots' round-off. When every pivot is,
// the component has full row rank. Otherwise split_dependent looks for the rows that
// depend on the others (a duplicated pair task, a closed ring of robots on a line); when it
// finds them the component stays sparse on its independent rows, and when a row is neither
// clearly independent nor dependent the component is factored densely (which applies the
// rule row by row).
bool Controller::factor_sparse(StructuredNode::Comp& comp, int n, double damping) {
  if (!comp.sp) comp.sp = std::make_shared<SparseComp>();
  SparseComp& S = *comp.sp;
  const int mc = static_cast<int>(comp.rows.size());
  rows_matrix(comp.rows, prow_cols_, prow_vals_, n, S.trip, S.A);
  SpMat G = S.A * S.A.transpose();
  S.ldlt.compute(G);
  S.kept.clear();
  S.dep.clear();
  const bool full = S.ldlt.info() == Eigen::Success &&
                    pivots_clear(S.ldlt, mc, PivotBar(options_.solver), [&](int j) { return prow_norm_[comp.rows[j]]; });
  if (!full) {
    if (!SparseComp::split_dependent(*this, comp, n, G)) return false;
    G = S.A * S.A.transpose();
  }
  const int mb = static_cast<int>(S.A.rows());
  S.stacked = 0;
  S.norms.resize(mb);
  for (int j = 0; j < mb; ++j) S.norms[j] = prow_norm_[comp.rows[S.kept.empty() ? j : S.kept[j]]];
  S.lambda2 = damping * damping;
  if (damping > 0.0) {  // the step of a damped level: Aᵀ(A Aᵀ + λ²I)⁻¹ b
    SpMat I(mb, mb);
    I.setIdentity();
    S.damped.compute(G + S.lambda2 * I);
    if (S.damped.info() != Eigen::Success) return false;
  }
  if (!S.dep.empty()) {
    const int md = static_cast<int>(S.dep.size());
    S.Y = damping > 0.0 ? Eigen::MatrixXd(S.damped.solve(S.Ct)) : Eigen::MatrixXd(S.ldlt.solve(S.Ct));
    Eigen::MatrixXd T = S.Ct.transpose() * (S.Ct - S.lambda2 * S.Y);
    T.diagonal().array() += 1.0;
    S.T.compute(T);
    if (S.T.info() != Eigen::Success) return false;
    S.s.resize(md);
  }
  S.t.resize(mb);
  S.y.resize(mb);
  S.x.resize(n);
  comp.kind = StructuredNode::Comp::Kind::Sparse;
  comp.rank = mb;
  ++diag_.sparse_components;
  return true;
}

// A Sparse component whose Gram matrix G = A Aᵀ (all its rows) has pivots below the bar of
// factor_sparse. The rows are scaled by 1/max(‖row‖, floor/κ) (norms before projection), so
// that a row's scaled pivot is below κ² exactly when its pivot is below factor_sparse's bar,
// and factored by a rank-revealing sparse LDLᵀ (detail::SparseLDLT, minimum-degree order,
// pivots below κ² dropped: the later rows see a dropped row as removed, so the rows kept are
// those of an LDLᵀ of their own Gram matrix and clearly independent). Each dropped row d is
// then projected off the rows kept, accurately (the coefficients c = (B Bᵀ)⁻¹ B dᵀ with one
// refinement step), and counts as dependent only when its residual ‖d − Bᵀc‖ is below a
// hundredth of the rank rule's threshold max(absolute_tolerance, rank_tolerance·‖row‖):
// a row that the rule, applied row by row in any order, finds dependent too (the residual
// off all the other rows is at most this one). Otherwise (a row nearly but not exactly
// dependent, which the Gram matrix cannot resolve) or with more than kMaxDependentRows
// dependent rows: false, and the component is factored densely. On success S.A holds the
// independent rows B, S.ldlt the LDLᵀ of B Bᵀ, S.kept / S.dep the positions of the rows in
// comp.rows and S.Ct the coefficients Cᵀ (D = C B to the tolerance above).
bool Controller::SparseComp::split_dependent(Controller& self, StructuredNode::Comp& comp, int n, const SpMat& G) {
  SparseComp& S = *comp.sp;
  const auto& prow_norm_ = self.prow_norm_;
  const auto& prow_cols_ = self.prow_cols_;
  const auto& prow_vals_ = self.prow_vals_;
  auto& sb_ = self.sb_;
  const int mc = static_cast<int>(comp.rows.size());
  const SolverOptions& o = self.options_.solver;
  const PivotBar bar(o);
  const double kappa = bar.kappa, floor = bar.floor;
  grow(sb_, mc);
  for (int j = 0; j < mc; ++j) sb_[j] = 1.0 / std::max(prow_norm_[comp.rows[j]], floor / kappa);
  S.gram.clear();
  double dmax = 0.0;
  for (int k = 0; k < G.outerSize(); ++k)
    for (SpMat::InnerIterator it(G, k); it; ++it) {
      if (it.row() > k) continue;
      const double v = it.value() * sb_[it.row()] * sb_[k];
      S.gram.emplace_back(static_cast<int>(it.row()), k, v);
      if (it.row() == k) dmax = std::max(dmax, v);
    }
  if (!(dmax > kappa * kappa)) return false;  // every row below the bar: the dense path decides
  // the pattern of G as cliques: per column of the component, the rows that touch it
  S.start.assign(1, 0);
  S.idx.clear();
  for (int c : comp.cols) {
    for (SpMat::InnerIterator it(S.A, c); it; ++it) S.idx.push_back(static_cast<int>(it.row()));
    S.start.push_back(static_cast<int>(S.idx.size()));
  }
  S.order.resize(mc);
  S.pos.resize(mc);
  S.reveal.minimum_degree(mc, static_cast<int>(S.start.size()) - 1, S.start.data(), S.idx.data(), S.order.data());
  for (int k = 0; k < mc; ++k) S.pos[S.order[k]] = k;
  if (!S.reveal.factor(mc, S.gram.data(), S.gram.size(), S.pos.data(), kappa * kappa / dmax)) return false;
  for (int j = 0; j < mc; ++j) (S.reveal.pivot(S.pos[j]) == 0.0 ? S.dep : S.kept).push_back(j);
  const int mb = static_cast<int>(S.kept.size()), md = static_cast<int>(S.dep.size());
  if (md == 0 || mb == 0 || md > kMaxDependentRows) return false;
  // B (S.A) and D, the rows' indices in the level
  std::vector<int>& rows = S.rowsel;
  rows.clear();
  for (int j : S.kept) rows.push_back(comp.rows[j]);
  rows_matrix(rows, prow_cols_, prow_vals_, n, S.trip, S.A);
  rows.clear();
  for (int j : S.dep) rows.push_back(comp.rows[j]);
  SpMat Dm;
  rows_matrix(rows, prow_cols_, prow_vals_, n, S.trip, Dm);
  S.ldlt.compute(SpMat(S.A * S.A.transpose()));
  if (S.ldlt.info() != Eigen::Success ||
      !pivots_clear(S.ldlt, mb, bar, [&](int j) { return prow_norm_[comp.rows[S.kept[j]]]; }))
    return false;
  const Eigen::MatrixXd Dt = Eigen::MatrixXd(Dm.transpose());  // n x md
  S.Ct = S.ldlt.solve(Eigen::MatrixXd(S.A * Dt));
  Eigen::MatrixXd R = Dt - S.A.transpose() * S.Ct;
  S.Ct += S.ldlt.solve(Eigen::MatrixXd(S.A * R));
  R = Dt - S.A.transpose() * S.Ct;
  for (int j = 0; j < md; ++j) {
    const double th = std::max(o.absolute_tolerance, o.rank_tolerance * prow_norm_[comp.rows[S.dep[j]]]);
    if (!(R.col(j).norm() <= 1e-2 * th)) return false;
  }
  return true;
}

// A Fixed component (mark_fixed_rows): with the Sparse component A above on the same columns,
// the level's step minimizes ‖R Δ − b‖ over A Δ = 0, which has one solution (RᵀR positive
// definite): H Δ + Aᵀμ = Rᵀb, A Δ = 0, with H = RᵀR block diagonal (one 2 x 2 block per
// robot), so μ solves (A H⁻¹ Aᵀ) μ = A H⁻¹ Rᵀ b, a sparse positive definite system. The level
// fixes the columns left after A: rank = columns − rank(A).
bool Controller::factor_fixed(StructuredNode::Comp& comp, int n, double damping) {
  const int k = srow_fix_[static_cast<size_t>(comp.rows[0])];
  const FixCandidate& fc = sfix_[static_cast<size_t>(k)];
  auto& base = fc.node->comps[fc.comp];
  if (!comp.sp) comp.sp = std::make_shared<SparseComp>();
  SparseComp& S = *comp.sp;
  S.base = base.sp;
  S.base_node = fc.node;
  S.base_comp = fc.comp;
  S.stacked = 0;
  rows_matrix(comp.rows, prow_cols_, prow_vals_, n, S.trip, S.R);
  const SpMat H = S.R.transpose() * S.R;
  bool fixes = comp.cols == base.cols;  // every robot has rows, and they fix it:
  for (size_t t = 0; t + 1 < comp.cols.size() && fixes; t += 2) {
    const int c = comp.cols[t];
    if (comp.cols[t + 1] != c + 1 || c % 2 != 0) return false;
    const double h00 = H.coeff(c, c), h01 = H.coeff(c, c + 1), h11 = H.coeff(c + 1, c + 1);
    const double tr = h00 + h11, det = h00 * h11 - h01 * h01;
    fixes = tr > 0.0 && det > 1e-8 * tr * tr;  // λ_min/λ_max above about 1e-8
  }
  if (!fixes) return damping == 0.0 && SparseComp::factor_stacked(*this, comp, base, n);
  S.lambda2 = damping * damping;
  S.trip.clear();
  for (size_t t = 0; t + 1 < comp.cols.size(); t += 2) {
    const int c = comp.cols[t];
    if (comp.cols[t + 1] != c + 1 || c % 2 != 0) return false;
    double h00 = H.coeff(c, c), h01 = H.coeff(c, c + 1), h11 = H.coeff(c + 1, c + 1);
    double tr = h00 + h11, det = h00 * h11 - h01 * h01;
    if (!(tr > 0.0 && det > 1e-8 * tr * tr)) return false;  // RᵀR fixes the robot (the rank)
    h00 += S.lambda2;  // a damped level: H + λ²I
    h11 += S.lambda2;
    det = h00 * h11 - h01 * h01;
    S.trip.emplace_back(c, c, h11 / det);
    S.trip.emplace_back(c, c + 1, -h01 / det);
    S.trip.emplace_back(c + 1, c, -h01 / det);
    S.trip.emplace_back(c + 1, c + 1, h00 / det);
  }
  if (comp.cols.size() % 2 != 0) return false;
  S.Hinv.resize(n, n);
  S.Hinv.setFromTriplets(S.trip.begin(), S.trip.end());
  const SpMat& A = base.sp->A;
  const SpMat AH = A * S.Hinv;
  const SpMat M = AH * A.transpose();
  S.ldlt.compute(M);
  if (S.ldlt.info() != Eigen::Success) return false;
  const auto& D = S.ldlt.vectorD();
  double dmax = 0.0;
  for (int j = 0; j < M.rows(); ++j) dmax = std::max(dmax, M.coeff(j, j));
  for (int j = 0; j < D.size(); ++j)
    if (!(D[j] > 1e-12 * dmax)) return false;
  const int ma = static_cast<int>(A.rows());
  S.t.resize(ma);
  S.y.resize(ma);
  S.x.resize(n);
  S.g.resize(n);
  S.h.resize(n);
  S.r1.resize(n);
  S.r2.resize(ma);
  comp.kind = StructuredNode::Comp::Kind::Fixed;
  comp.rank = static_cast<int>(comp.cols.size()) - base.rank;
  ++diag_.kkt_components;
  return true;
}

// A level below a Sparse component A (rows B of factor_sparse) whose rows R on its columns
// are single-robot rows that do not fix every robot (goals on some robots, a goal ramping in),
// undamped. The dense path projects R off A (R̄ = R − R A⁺A: dense rows, a dense component)
// and takes the minimum-norm solution of R̄ Δ = b. When the stacked rows [A; R] are clearly
// independent (every pivot of the LDLᵀ of their Gram matrix at least factor_sparse's bar, the
// rows of A with their own norms), R̄ has full row rank and R̄ Δ = R Δ on the null space of A,
// so that solution is the minimum-norm solution of [A; R] Δ = [0; b]: the component is kept
// as a Sparse component of the stacked rows (rank: the rows of R), and the rows of the levels
// below are projected off its row space, span(A) + span(R̄). Otherwise false (the level is
// factored again without Fixed components, as before).
bool Controller::SparseComp::factor_stacked(Controller& self, StructuredNode::Comp& comp, StructuredNode::Comp& base,
                                            int n) {
  SparseComp& S = *comp.sp;
  const SparseComp& Bs = *base.sp;
  // (Bs.A: the base's independent rows, which span its row space; its damping does not change it)
  const int mb = static_cast<int>(Bs.A.rows()), mr = static_cast<int>(S.R.rows());
  S.trip.clear();
  for (int k = 0; k < Bs.A.outerSize(); ++k)
    for (SpMat::InnerIterator it(Bs.A, k); it; ++it) S.trip.emplace_back(static_cast<int>(it.row()), k, it.value());
  for (int k = 0; k < S.R.outerSize(); ++k)
    for (SpMat::InnerIterator it(S.R, k); it; ++it) S.trip.emplace_back(mb + static_cast<int>(it.row()), k, it.value());
  S.A.resize(mb + mr, n);
  S.A.setFromTriplets(S.trip.begin(), S.trip.end());
  S.ldlt.compute(SpMat(S.A * S.A.transpose()));
  if (S.ldlt.info() != Eigen::Success ||
      !pivots_clear(S.ldlt, mb + mr, PivotBar(self.options_.solver),
                    [&](int j) { return j < mb ? Bs.norms[j] : self.prow_norm_[comp.rows[j - mb]]; }))
    return false;
  S.stacked = mb;
  S.lambda2 = 0.0;
  S.kept.clear();
  S.dep.clear();
  S.t.resize(mb + mr);
  S.y.resize(mb + mr);
  S.x.resize(n);
  comp.cols = base.cols;
  comp.kind = StructuredNode::Comp::Kind::Sparse;
  comp.rank = mr;
  ++self.diag_.sparse_components;
  return true;
}

// A row r (sw_ on its support `sup`) projected off a Sparse component's row space:
// r − Aᵀ(A Aᵀ)⁻¹ A r, twice (the second pass removes what round-off left).
void Controller::project_sparse(StructuredNode::Comp& comp, std::vector<int>& sup) {
  SparseComp& S = *comp.sp;
  times_cols(S.A, sw_.data(), sup, S.t);
  for (int pass = 0; pass < 2; ++pass) {
    S.y = S.ldlt.solve(S.t);
    for (int c : comp.cols) {
      const double d = dot_col(S.A, c, S.y);
      if (d == 0.0) continue;
      if (smark_[c] != sstamp_) {
        smark_[c] = sstamp_;
        sw_[c] = 0.0;
        sup.push_back(c);
      }
      sw_[c] -= d;
    }
    if (pass == 0) times_cols(S.A, sw_.data(), comp.cols, S.t);
  }
}

// qdot += the step of a Sparse (minimum-norm solution of A x = b: x = Aᵀ(A Aᵀ)⁻¹ b, with one
// refinement step) or Fixed (the KKT system, one refinement step) component.
void Controller::solve_sparse(StructuredNode::Comp& comp, const double* b, double* out) {
  SparseComp& S = *comp.sp;
  const int mc = static_cast<int>(comp.rows.size());
  if (comp.kind == StructuredNode::Comp::Kind::Sparse && !S.dep.empty()) {
    // with dependent rows D = C B: the dense path's step on the rank-revealed part [I; C] B,
    // x = Bᵀw with (W K + λ²I) w = b̃, K = B Bᵀ, W = I + CᵀC, b̃ = b_B + Cᵀ b_D (the normal
    // equations of ‖[I; C] B x − b‖² + λ²‖x‖² on the row space of B; λ = 0: the minimum-norm
    // least-squares solution). Solved by (K + λ²I) w = b̃ − Cᵀs, s = C K w, i.e.
    // T s = C (r − λ²t) with t = (K + λ²I)⁻¹ r, w = t − Y s; one refinement step.
    const auto& F = S.lambda2 > 0.0 ? S.damped : S.ldlt;
    const int mb = static_cast<int>(S.kept.size()), md = static_cast<int>(S.dep.size());
    S.bt.resize(mb);
    for (int j = 0; j < mb; ++j) S.bt[j] = b[comp.rows[S.kept[j]]];
    for (int j = 0; j < md; ++j) S.s[j] = b[comp.rows[S.dep[j]]];
    S.bt.noalias() += S.Ct * S.s;
    auto apply = [&](const Eigen::VectorXd& r, Eigen::VectorXd& w) {
      S.t = F.solve(r);
      S.s.noalias() = S.Ct.transpose() * (r - S.lambda2 * S.t);
      S.s = S.T.solve(S.s);
      w = S.t;
      w.noalias() -= S.Y * S.s;
    };
    apply(S.bt, S.w);
    S.x.setZero();
    for (int c : comp.cols) S.x[c] = dot_col(S.A, c, S.w);
    S.kw = S.A * S.x;  // K w
    S.s.noalias() = S.Ct.transpose() * S.kw;
    Eigen::VectorXd rho = S.bt - S.kw - S.lambda2 * S.w;
    rho.noalias() -= S.Ct * S.s;
    apply(rho, S.dw);
    S.w += S.dw;
    for (int c : comp.cols) out[c] += dot_col(S.A, c, S.w);
    return;
  }
  if (comp.kind == StructuredNode::Comp::Kind::Sparse && S.lambda2 > 0.0) {
    // damped: y = (A Aᵀ + λ²I)⁻¹ b, one refinement step, x = Aᵀ y
    for (int rr = 0; rr < mc; ++rr) S.t[rr] = b[comp.rows[rr]];
    S.y = S.damped.solve(S.t);
    S.x.setZero();
    for (int c : comp.cols) S.x[c] = dot_col(S.A, c, S.y);
    Eigen::VectorXd rho = S.t - S.A * S.x - S.lambda2 * S.y;
    S.y += S.damped.solve(rho);
    for (int c : comp.cols) out[c] += dot_col(S.A, c, S.y);
    return;
  }
  if (comp.kind == StructuredNode::Comp::Kind::Sparse) {
    S.t.head(S.stacked).setZero();  // Stacked: the base's rows keep their values (target 0)
    for (int rr = 0; rr < mc; ++rr) S.t[S.stacked + rr] = b[comp.rows[rr]];
    S.y = S.ldlt.solve(S.t);
    S.x.setZero();
    for (int c : comp.cols) S.x[c] = dot_col(S.A, c, S.y);
    Eigen::VectorXd rho = S.t - S.A * S.x;
    S.y += S.ldlt.solve(rho);
    for (int c : comp.cols) out[c] += dot_col(S.A, c, S.y);
    return;
  }
  const SpMat& A = S.base->A;
  Eigen::VectorXd bb(mc);
  for (int rr = 0; rr < mc; ++rr) bb[rr] = b[comp.rows[rr]];
  S.g = S.R.transpose() * bb;           // Rᵀ b
  S.h = S.Hinv * S.g;                    // H⁻¹ Rᵀ b
  S.t = A * S.h;
  S.y = S.ldlt.solve(S.t);               // μ
  S.x = S.h - S.Hinv * (A.transpose() * S.y);  // Δ
  // one refinement step on the KKT residuals (ρ1 = Rᵀb − (H + λ²I)Δ − Aᵀμ, ρ2 = −AΔ)
  S.r1 = S.g - S.R.transpose() * (S.R * S.x) - S.lambda2 * S.x - A.transpose() * S.y;
  S.r2 = -(A * S.x);
  S.h = S.Hinv * S.r1;
  S.t = A * S.h - S.r2;
  const Eigen::VectorXd dmu = S.ldlt.solve(S.t);
  S.x += S.h - S.Hinv * (A.transpose() * dmu);
  for (int c : comp.cols) out[c] += S.x[c];
}

// Step 4: the lookup used when projecting the rows of the levels below: per robot, the
// components with rank that touch it; components spanning every column are kept apart.
void Controller::index_components(StructuredNode& node, int n) {
  const int nrob = n / 2, nc = node.ncomp;
  node.dense.clear();
  node.robot_start.assign(nrob + 1, 0);
  for (int ci = 0; ci < nc; ++ci) {
    const auto& comp = node.comps[ci];
    if (comp.rank == 0) continue;
    if (static_cast<int>(comp.cols.size()) == n) {
      node.dense.push_back(ci);
    } else {
      int last = -1;
      for (int c : comp.cols)
        if (c / 2 != last) ++node.robot_start[(last = c / 2) + 1];
    }
  }
  for (int r = 0; r < nrob; ++r) node.robot_start[r + 1] += node.robot_start[r];
  node.robot_list.resize(node.robot_start[nrob]);
  std::vector<int>& fill = sroot_comp_;  // reuse as per-robot fill counters
  for (int r = 0; r < nrob; ++r) fill[r] = node.robot_start[r];
  for (int ci = 0; ci < nc; ++ci) {
    const auto& comp = node.comps[ci];
    if (comp.rank == 0 || static_cast<int>(comp.cols.size()) == n) continue;
    int last = -1;
    for (int c : comp.cols)
      if (c / 2 != last) node.robot_list[fill[last = c / 2]++] = ci;
  }
}

void Controller::solve_structured(StructuredNode& node, const double* b, double* out) {
  for (int ci = 0; ci < node.ncomp; ++ci) {
    auto& comp = node.comps[ci];
    if (comp.rank == 0) continue;
    if (comp.kind != StructuredNode::Comp::Kind::Dense) {
      solve_sparse(comp, b, out);
      continue;
    }
    const int mc = static_cast<int>(comp.rows.size()), ncols = static_cast<int>(comp.cols.size());
    grow(sb_, mc);
    grow(sx_, ncols);
    for (int rr = 0; rr < mc; ++rr) sb_[rr] = b[comp.rows[rr]];
    std::fill(sx_.begin(), sx_.begin() + ncols, 0.0);
    comp.F.solve(sb_.data(), sx_.data());
    for (int t = 0; t < ncols; ++t) out[comp.cols[t]] += sx_[t];
  }
}

}  // namespace teamstack
