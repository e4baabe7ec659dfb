// A dual active-set solver for least-squares objectives under sparse two-sided row bounds
// (docs/design.md#inequalities, "Fast path"):
//
//   min ½‖J x − t‖²  subject to  lo_i ≤ a_i x ≤ hi_i  (i = 0 … m−1),
//
// with J of full column rank (H = JᵀJ positive definite) and rows a_i that touch few
// columns. Both J and the rows are given in compressed sparse row form (SparseRows).
//
// Method. H is factored once per objective, H = L Lᵀ, block by block: the columns of J split
// into groups that no row of J couples (H is block diagonal on them; J = I gives blocks of one
// column). With u = Lᵀ x the problem is a least-distance problem min ½‖u − u₀‖² subject to
// lo ≤ M u ≤ hi, M = A L⁻ᵀ (row i of M is sparse: the blocks row i touches). The dual
// active-set iteration keeps dual-feasible multipliers λ ≥ 0 of a working set W of rows held
// at one of their bounds, with the rows of W linearly independent; the Cholesky factor of the
// small |W| x |W| Gram matrix M_W M_Wᵀ is updated when a row joins (one forward solve) and
// downdated when one leaves (Givens rotations). An iteration solves the working set's
// equality problem; if its multipliers keep their signs, it takes them, and the most violated
// row (if any) joins W; otherwise it steps the multipliers towards them until one reaches
// zero and that row leaves. A row that would join but is linearly dependent on W moves the
// multipliers along the dependence until one of W reaches zero (it leaves); if none can, the
// bounds have no common point: the problem is reported infeasible (unless that gap is within
// the round-off of the combination: the row is then implied by W, set aside until a row leaves).
//
// Warm start. The working set of the last solve is the start of the next (multipliers 0 on it:
// dual feasible for any working set, so any start gives the same optimum), found by content,
// not by row index: each held row is remembered by its column pattern, its unit-norm values
// and its side, and the next problem's row with the same pattern and the closest direction
// (cosine ≥ 0.9) joins on that side. Rows may be permuted, dropped or added between solves
// (a control loop's barrier rows, kept only where they can bind) and the rows still held
// are found; a sequence of similar problems takes one or two iterations each.
//
// Allocation: none once the workspace has grown to the problem's shape (rows, columns, the
// largest working set).
#pragma once

#include <algorithm>
#include <vector>

#include <Eigen/Core>

namespace teamstack {

/// Rows of a sparse matrix in compressed sparse row form: row r holds the entries
/// (index[e], value[e]) for e in [start[r], start[r+1]). Column indices need not be sorted
/// but must be distinct within a row and in [0, cols).
struct SparseRows {
  int cols = 0;
  std::vector<int> start{0};
  std::vector<int> index;
  std::vector<double> value;

  int rows() const { return static_cast<int>(start.size()) - 1; }
  int nonzeros() const { return start.back(); }
  /// Empties the matrix (keeps the storage) and sets the column count.
  void clear(int columns) {
    cols = columns;
    start.resize(1);
    start[0] = 0;
    index.clear();
    value.clear();
  }
  /// Appends a row with `count` entries.
  void push_row(const int* idx, const double* val, int count) {
    index.insert(index.end(), idx, idx + count);
    value.insert(value.end(), val, val + count);
    start.push_back(static_cast<int>(index.size()));
  }
  /// Appends row `row` of the dense matrix M (its nonzero entries); M.cols() must be cols.
  void push_dense_row(const Eigen::MatrixXd& M, int row) {
    const Eigen::Index ld = M.rows();
    const double* a = M.data() + row;
    for (int c = 0; c < cols; ++c) {
      const double v = a[static_cast<size_t>(c) * ld];
      if (v != 0.0) {
        index.push_back(c);
        value.push_back(v);
      }
    }
    start.push_back(static_cast<int>(index.size()));
  }
  /// Appends every row of the dense column-major matrix M (M.cols() must be cols), each row's
  /// nonzeros in column order as push_dense_row gives them, reading M column by column
  /// (contiguously, not with the row stride): a count pass, then a fill pass. `fill` is
  /// scratch (M.rows() + 1 counters).
  void append_dense(const Eigen::MatrixXd& M, std::vector<int>& fill) {
    const int m = static_cast<int>(M.rows());
    const size_t r0 = start.size() - 1;
    const int base = start.back();
    if (fill.size() < static_cast<size_t>(m) + 1) fill.resize(static_cast<size_t>(m) + 1);
    std::fill(fill.begin(), fill.begin() + m + 1, 0);
    const double* a = M.data();
    for (int c = 0; c < cols; ++c, a += m)
      for (int i = 0; i < m; ++i) fill[static_cast<size_t>(i) + 1] += a[i] != 0.0;
    fill[0] = base;
    for (int i = 0; i < m; ++i) fill[static_cast<size_t>(i) + 1] += fill[static_cast<size_t>(i)];
    start.resize(r0 + 1 + static_cast<size_t>(m));
    for (int i = 0; i < m; ++i) start[r0 + 1 + static_cast<size_t>(i)] = fill[static_cast<size_t>(i) + 1];
    const size_t end = static_cast<size_t>(fill[static_cast<size_t>(m)]);
    index.resize(end);
    value.resize(end);
    a = M.data();
    for (int c = 0; c < cols; ++c, a += m)
      for (int i = 0; i < m; ++i)
        if (a[i] != 0.0) {
          const size_t at = static_cast<size_t>(fill[static_cast<size_t>(i)]++);
          index[at] = c;
          value[at] = a[i];
        }
  }
  /// Row r dotted with the dense vector x.
  double dot(int r, const double* x) const {
    double s = 0.0;
    for (int e = start[static_cast<size_t>(r)]; e < start[static_cast<size_t>(r) + 1]; ++e)
      s += value[static_cast<size_t>(e)] * x[index[static_cast<size_t>(e)]];
    return s;
  }
};

struct SparseQPOptions {
  /// Iterations allowed per solve; 0 = automatic (3 × (rows + columns) + 50).
  int max_iterations = 0;
  /// A row counts as violated when it is outside a bound by more than this × max(1, |bound|).
  double feasibility_tolerance = 1e-12;
  /// A joining row counts as linearly dependent on the working set when the squared norm of
  /// what is left of it (in the metric of H⁻¹), once projected off the working set, is at most
  /// this × its squared norm.
  double dependence_tolerance = 1e-12;
  /// The warm start matches rows by their entries in columns [0, match_columns) (−1: all
  /// columns): columns at or beyond it (e.g. one slack variable per row, numbered by the
  /// row's position) say nothing about which row of the next problem is the same row.
  int match_columns = -1;
};

struct SparseQPReport {
  int iterations = 0;        ///< iterations of the last solve (joins, leaves, steps)
  bool infeasible = false;   ///< the bounds have no common point (x: the last iterate, finite)
  bool hit_cap = false;      ///< stopped at max_iterations (x: the last iterate, finite)
  /// The working set at the end: row indices, their held side (+1 upper, −1 lower) and their
  /// multipliers λ ≥ 0 (Hx − Jᵀt = Σ λ_i (−side_i) a_i over the working set: the KKT
  /// conditions). Rows at a bound with a zero multiplier may be absent.
  std::vector<int> rows;
  std::vector<signed char> sides;
  std::vector<double> multipliers;
};

/// The solver; keeps its factorization of H, its workspace and the last working set.
class SparseQP {
 public:
  explicit SparseQP(SparseQPOptions options = {}) : options_(options) {}
  const SparseQPOptions& options() const { return options_; }
  void set_options(const SparseQPOptions& o) { options_ = o; }

  /// Factors H = JᵀJ (J: m_J x n CSR, kept as a copy for Jᵀt). Returns false when H is not
  /// numerically positive definite (a Cholesky pivot, squared, at most 1e-10 × its diagonal
  /// entry or × the block's largest diagonal entry, or not finite); solve() then must not be
  /// called until an objective is accepted. Keeps the warm start (rows are matched by content,
  /// so it carries over a change of the column count too).
  bool set_objective(const SparseRows& J);
  /// The objective ½‖x − t‖² (J = I, n columns).
  void set_identity_objective(int n);
  bool has_objective() const { return have_objective_; }
  int cols() const { return n_; }
  /// Rows of the objective's J (n for the identity objective): the size of t.
  int objective_rows() const { return identity_ ? n_ : J_.rows(); }

  /// Solves with the current objective: A (m x n CSR, A.cols == cols()), bounds lo, hi (m
  /// values each, lo_i <= hi_i, ±inf allowed), t (the m_J targets of the objective's rows),
  /// x (n, output). Returns true at the optimum; false when the report says infeasible or
  /// hit_cap (x is then the last iterate: finite, but it may violate some bounds).
  /// The rows of A that match the previous solve's working set (same column pattern, closest
  /// direction; see the header comment) are the start, held on the same side where that bound
  /// is finite; it works for any start.
  bool solve(const SparseRows& A, const double* lo, const double* hi, const double* t, double* x,
             SparseQPReport& report);

  /// Promise for the next solve: A and the objective are those of the last solve (only lo,
  /// hi and t change), so the working set's Gram factor is kept instead of rebuilt (the
  /// counterpart of updating a QP model's bounds). Applies to one solve.
  void assume_same_rows() { same_rows_ = true; }

  /// Forgets the working set (the next solve starts from the unconstrained optimum).
  void reset_warm_start() {
    ws_count_ = 0;
    factor_valid_ = false;
  }

 private:
  SparseQPOptions options_;
  bool have_objective_ = false;
  int n_ = 0;
  // H = L Lᵀ block by block: block b holds the columns cols_[bstart_[b] .. bstart_[b+1]),
  // its lower-triangular factor (column-major, size s x s) at lfac_[loff_[b]].
  std::vector<int> block_of_, pos_in_block_, bstart_, cols_, loff_;
  std::vector<double> lfac_;
  bool identity_ = false;

  // working set: rows W[q], sides, multipliers, targets d_q = bound − a x₀ ; M rows stored
  // sparse in slots (slot_[q]); Gram factor R (row-major, stride cap_).
  int nw_ = 0, cap_ = 0;
  std::vector<int> w_row_, slot_, free_slots_;
  std::vector<signed char> w_side_;
  std::vector<double> lam_, mu_, dvec_, R_, gram_, pvec_;
  std::vector<std::vector<int>> slot_idx_;
  std::vector<std::vector<double>> slot_val_;
  std::vector<signed char> in_w_;
  std::vector<long> implied_;  // per row: the epoch_ in which it was found implied by the working set
  long epoch_ = 0;             // advanced at each solve and each time a row leaves the working set
  std::vector<double> x0_, work_, scatter_, vals_, v_;
  std::vector<int> touched_;
  // The last working set by content (warm start): per held row q its side, its entries in the
  // matched columns sorted by column (ws_idx_/ws_val_ from ws_start_[q], values of unit norm),
  // its pattern's hash, chained per hash bucket of ws_table_ (ws_mask_ + 1 buckets).
  int ws_count_ = 0;
  unsigned ws_mask_ = 0;
  std::vector<int> ws_start_, ws_idx_, ws_row_, ws_next_, ws_table_, match_row_;
  std::vector<double> ws_val_, match_cos_, mval_;
  std::vector<int> midx_;
  std::vector<unsigned long long> ws_hash_;
  std::vector<signed char> ws_side_;

  SparseRows J_;
  int nblocks_ = 0, stamp_ = 0;
  bool same_rows_ = false, factor_valid_ = false;
  bool ws_changed_ = false;  // the working set changed in this solve (rows joined or left)
  int last_m_ = -1;
  std::vector<int> bmark_;
  std::vector<double> rnorm_;

  void solve_h(double* y);          // y ← H⁻¹ y
  void apply_linv_t(double* y);     // y ← L⁻ᵀ y
  int compute_m(const SparseRows& A, int row, int slot);  // M row into slot; returns nnz
  bool try_add(const SparseRows& A, int row, signed char side, const double* lo, const double* hi,
               bool& dependent);
  void remove_at(int q);
  void solve_gram(const double* rhs, double* out) const;  // (R Rᵀ) out = rhs
  void primal(double* x);            // x = x₀ + L⁻ᵀ Σ μ_q m_q
  // Row r's entries in the matched columns, sorted by column, into midx_/mval_; returns the
  // count (0 when none) and their hash (order-independent) in h.
  int match_entries(const SparseRows& A, int r, unsigned long long& h);
  double held_cosine(int q, int k) const;  // remembered row q against midx_/mval_ (k entries)
  void remember_working_set(const SparseRows& A);  // the warm start by content
  void warm_from_content(const SparseRows& A, const double* lo, const double* hi);
};

}  // namespace teamstack
