// Strict-priority hierarchy of equality and inequality levels (docs/design.md#hierarchy, docs/design.md#inequalities).
//
// Equality-only stacks (eqs. 7-9):
//   J̄_k = J_k Q_{k−1},  q̇_k = q̇_{k−1} + J̄_k^{+λ_k}(ė*_k − J_k q̇_{k−1}),  Q_k = Q_{k−1} − J̄_k^+ J̄_k.
// Computed with an orthonormal null-space basis Z_{k−1} (Q_{k−1} = Z Zᵀ) and, per level, a
// Householder QR with column pivoting of (J_k Z)ᵀ that reveals the rank. With
// (J_k Z)ᵀ P = Q R: the new null basis is (Z Q)[:, rank:], and the level's step lies in
// span (Z Q)[:, :rank]. Undamped levels use the minimum-norm least-squares solution
// (a complete orthogonal decomposition when rank < rows); damped levels solve
// min ‖J̄ x − b‖² + λ²‖x − q̇_{k−1}‖². No explicit inverse is formed.
//
// Levels with bounds lower ≤ J q̇ ≤ upper: the lexicographic problem. Level k minimizes
// ½‖w_k‖² (+ ½λ_k²‖q̇ − q̇_{k−1}‖²) where w_k is the level's violation (its slack), over the
// q̇ that keep every level above at its optimum: rows of the levels above with nonzero
// optimal slack (and all equality rows) are fixed at their values; their rows at zero slack
// stay inequalities on their own bounds. Each level is solved by a primal active-set method
// on the null space of the fixed rows, warm-started from the previous solve's active sets.
// Without damping, the result has the smallest norm among the lexicographic optima.
#pragma once

#include <limits>
#include <string>
#include <vector>

#include <Eigen/Core>

#include "teamstack/defaults.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/least_violation.hpp"
#include "teamstack/sparse_qp.hpp"

namespace teamstack {

struct SolverOptions {
  /// A row of a level counts as dependent (adds no rank) when what is left of it, once
  /// projected off the levels above and off the rows of its level already taken, is below
  /// max(absolute_tolerance, rank_tolerance × its own norm). The rule is per row, so it does
  /// not depend on how the rows are split into groups or components, nor on their scale.
  /// Rows found dependent are left out of the level's step too: a damped level solves
  /// J̄ᵀ(J̄J̄ᵀ + λ²I)⁻¹ b on the rank-revealed part of J̄ (the dropped directions carry only
  /// round-off, which 1/λ² would amplify).
  double rank_tolerance = defaults::rank_tolerance;
  double absolute_tolerance = defaults::absolute_tolerance;
  /// Inequality levels: active-set iterations allowed per level; 0 = automatic
  /// (3 × (rows of the level and inequality rows above) + 20). A level that reaches the cap
  /// stops at its last iterate (feasible for every level above, finite) and reports hit_cap.
  /// Also the cap of the fast path's QP (0: its own automatic cap); when it is reached, the
  /// general path runs.
  int max_iterations = 0;
  /// Inequality levels: a row whose optimal slack is at most this (times max(1, |bound|))
  /// counts as satisfied and keeps its own bound for the levels below; a larger slack is
  /// fixed (the row becomes an equality at its optimal value).
  double slack_tolerance = 1e-9;
  /// Allow the fast path (docs/design.md#inequalities): when the levels above the first
  /// level with equality rows hold only inequality rows, every one of them undamped, and that
  /// level is undamped, all equality rows and of full column rank, the lexicographic optimum
  /// is the solution of one QP (SparseQP) if those inequality rows have a common point. When
  /// they have none (or the QP stops at its cap) the general path runs. Same answer either
  /// way; false forces the general path.
  bool fast_path = true;
  /// Throws InvalidArgument unless the tolerances are finite and >= 0 and max_iterations >= 0.
  void validate() const {
    require_nonnegative(rank_tolerance, "rank_tolerance");
    require_nonnegative(absolute_tolerance, "absolute_tolerance");
    require_nonnegative(slack_tolerance, "slack_tolerance");
    if (max_iterations < 0)
      throw_invalid("max_iterations: expected >= 0 (0: automatic), got " + std::to_string(max_iterations));
  }
};

/// One priority level: the stacked Jacobian J (m x n) and, per row, either an equality
/// J_i q̇ = ė*_i or two-sided bounds lower_i ≤ J_i q̇ ≤ upper_i; damping λ >= 0.
///  - equality level: `rate` has m values, `lower` and `upper` are empty;
///  - bounded level: `rate` is empty; `lower` and `upper` have m values each, or one of them
///    is empty (−∞ / +∞ for every row). A side may be ±∞ per row; a row with
///    lower_i = upper_i is an equality row; a row with both sides infinite constrains nothing.
///    Mixed levels (equalities and inequalities on one level) are written this way.
struct Level {
  Level() = default;
  /// Equality level J q̇ = rate. check_jacobian = false skips the Jacobian's finiteness (a
  /// caller that checked it while copying it in); every other check runs.
  Level(Eigen::MatrixXd jacobian, Eigen::VectorXd rate, double damping = 0.0, bool check_jacobian = true);
  /// Bounded level lower ≤ J q̇ ≤ upper (either vector may be empty: that side is unbounded).
  static Level bounds(Eigen::MatrixXd jacobian, Eigen::VectorXd lower, Eigen::VectorXd upper,
                      double damping = 0.0, bool check_jacobian = true);
  Eigen::MatrixXd jacobian;
  Eigen::VectorXd rate;
  double damping = 0.0;
  Eigen::VectorXd lower, upper;
  /// True when the level is given by bounds (rate empty).
  bool bounded() const { return lower.size() > 0 || upper.size() > 0; }
  /// Row i's bounds (rate_i twice for an equality level).
  double lo(int i) const {
    if (!bounded()) return rate[i];
    return lower.size() ? lower[i] : -std::numeric_limits<double>::infinity();
  }
  double hi(int i) const {
    if (!bounded()) return rate[i];
    return upper.size() ? upper[i] : std::numeric_limits<double>::infinity();
  }
};

struct LevelReport {
  int rows = 0;            ///< m_k
  int rank = 0;            ///< directions the level fixes for the levels below (rank of its
                           ///< equality rows and fixed inequality rows on the null space above)
  double residual = 0;     ///< ‖violation‖ at the final q̇ (‖J_k q̇ − ė*_k‖ for an equality level)
  double slack_norm = 0;   ///< ‖w_k‖: the level's optimal violation when it was solved (equal
                           ///< to residual up to round-off: the levels below keep it)
  std::vector<int> active; ///< inequality rows at or beyond a bound at the final q̇ (sorted)
  int iterations = 0;      ///< active-set iterations of the level (0 for equality levels)
  bool hit_cap = false;    ///< the level stopped at the iteration cap (SolverOptions::max_iterations)
};

struct HierarchyResult {
  Eigen::VectorXd qdot;
  std::vector<LevelReport> levels;
  /// The answer came from the fast path (SolverOptions::fast_path); its QP's iterations are
  /// reported on the first level with equality rows.
  bool fast_path = false;
  /// The fast path answered through its least-violation step and some inequality level above
  /// the first equality level had no common point with the levels above it (nonzero optimal
  /// slack): its slack was computed on the sparse rows (LeastViolation, KKT-certified) and its
  /// bounds relaxed by it (docs/design.md#fast-path). Implies fast_path.
  bool least_violation = false;
  /// The fast path applied but could not answer (its QP stopped at its cap, or a level's least
  /// violation was not certified): the general path gave the answer.
  bool fast_path_fallback = false;
  /// With fast_path_fallback: why (a static string), else nullptr.
  const char* fallback_reason = nullptr;
};

/// Factorization of one level given the null-space basis of the levels above; reusable
/// for several right-hand sides (the restricted solves of smooth transitions share them).
class LevelFactor {
 public:
  /// Z: n x r column-major null basis of the levels above, or nullptr for the identity (r = n).
  /// J: m x n column-major with leading dimension ldj.
  /// thin: with Z == nullptr, form only the n x rank range basis (no null basis), for
  /// levels whose rows are factored on their own support (structured path).
  /// row_norms: the norms of the level's rows before any projection (m), or nullptr to take
  /// them from J (which then must be unprojected).
  void factor(const double* Z, int r, const double* J, int ldj, int m, int n, double damping,
              const SolverOptions& options, bool thin = false, const double* row_norms = nullptr);
  /// qdot (n) += step of this level for the level's right-hand side b (m) (b = ė* − J q̇_prev).
  void solve(const double* b, double* qdot);

  /// Least-squares multipliers of an undamped, full (not thin) factorization: nu (m) with
  /// (J Z)ᵀ nu = Zᵀ g on the rank-revealed rows (the dependent rows get 0).
  void multipliers(const double* g, double* nu);
  /// Row of J taken as the j-th pivot (j < rank(): the rows that carry the rank).
  int pivot(int j) const { return perm_[static_cast<size_t>(j)]; }

  int rows() const { return m_; }
  int cols() const { return n_; }
  int rank() const { return rank_; }
  int nullity() const { return r_ - rank_; }
  /// n x nullity() column-major orthonormal basis of the null space of all levels so far
  /// (not available after a thin factorization).
  const double* null_basis() const { return buf_.data() + o_zq_ + static_cast<size_t>(rank_) * n_; }
  /// n x rank() column-major orthonormal basis of the range of the level's step.
  const double* range_basis() const { return buf_.data() + o_zq_; }

 private:
  // The steps of factor(), in order.
  void layout_buffer(bool thin);
  void init_basis(const double* Z, bool thin);
  void project_rows(const double* Z, const double* J, int ldj);
  void row_thresholds(const double* J, int ldj, const SolverOptions& options, const double* row_norms);
  void pivoted_qr(bool thin);
  void thin_range_basis();
  void factor_damped();
  void factor_cod();

  int n_ = 0, m_ = 0, r_ = 0, rank_ = 0;
  double damping_ = 0.0;
  bool cod_ = false;
  // One buffer, sub-arrays at these offsets: zq (n x r: Z Q), a (r x m: QR of (J Z)ᵀ in
  // place, R above and reflectors below), tau, work, thresh (per-row rank
  // thresholds), s (rank x rank: Cholesky factor or R2 of the COD), g, q2 (m x rank: COD
  // reflectors), tau2.
  std::vector<double> buf_;
  std::vector<int> perm_;     // column j of A P is row perm_[j] of J
  size_t o_zq_ = 0, o_a_ = 0, o_tau_ = 0, o_work_ = 0, o_thresh_ = 0, o_s_ = 0, o_g_ = 0,
         o_q2_ = 0, o_tau2_ = 0;
};

/// Reusable solver: keeps its workspace between calls (no allocation once shapes repeat).
class HierarchySolver {
 public:
  explicit HierarchySolver(SolverOptions options = {}) : options_(options) { options_.validate(); }
  const SolverOptions& options() const { return options_; }
  void set_options(const SolverOptions& o) {
    o.validate();
    options_ = o;
  }

  /// Validates shapes and values, then solves. values_checked: the levels' values were
  /// validated when they were made and cannot have changed since (the Python Levels, whose
  /// arrays are read-only): only the column counts are checked.
  HierarchyResult solve(const std::vector<Level>& levels, bool values_checked = false);
  /// No validation; result.qdot and result.levels must be sized (n, p). Allocation-free
  /// once the workspace has grown to the problem's shape.
  void solve_unchecked(const std::vector<Level>& levels, HierarchyResult& result);

  LevelFactor& factor(size_t k);

  /// Prepared levels (the counterpart of a QP model that is set up once): keeps a validated
  /// copy of the levels; their bounds and rates can then be changed in place and solved with
  /// solve_prepared(), which reuses what depends only on the Jacobians (the fast path's
  /// sparse rows and the factor of its objective).
  void prepare(std::vector<Level> levels);
  /// Level numbered from 1. Replaces the bounds of a bounded level (a vector of size 0
  /// keeps that side as it is). Throws InvalidArgument / Shape on a bad level or sizes.
  void set_bounds(int level, const double* lower, int n_lower, const double* upper, int n_upper);
  /// Level numbered from 1: replaces the rates of an equality level.
  void set_rate(int level, const double* rate, int n);
  /// Solves the prepared levels; the result is kept until the next solve.
  const HierarchyResult& solve_prepared();
  const std::vector<Level>& prepared() const { return prepared_; }
  /// Forgets the active sets kept from the previous solve (the next solve starts cold).
  void reset_warm_start() {
    warm_.clear();
    warm_hard_.clear();
    warm_key_.clear();
    qp_.reset_warm_start();
    lqp_.reset_warm_start();
    probe_qp_.reset_warm_start();
    last_least_ = false;
    fxlast_.clear();
    for (LeastViolation& s : slack_solvers_) s.reset_warm_start();
  }

 private:
  SolverOptions options_;
  std::vector<LevelFactor> factors_;
  std::vector<double> rhs_;

  // Fast path (solver_fast_path.cpp): true when it gave the answer.
  /// prepared: called from solve_prepared() (what depends on the Jacobians may be reused).
  bool solve_fast_path(const std::vector<Level>& levels, HierarchyResult& result);
  /// The fast path's steps.
  int fast_path_level(const std::vector<Level>& levels) const;  // k*, or -1: not applicable
  void build_fast_rows(const std::vector<Level>& levels, int ks, bool reuse);
  void gather_fast_rows(const std::vector<Level>& levels, int ks, SparseRows& A, SparseRows& E, std::vector<int>& row0);
  void install_fast_rows(int ks, bool objective_changed);
  bool gather_and_compare(const std::vector<Level>& levels, int ks);  // true: the rows of the last solve
  void load_fast_bounds(const std::vector<Level>& levels, int ks);
  /// Least-violation step: the optimal slack of each level above k*, in order, on the sparse
  /// rows; relaxes flo_/fhi_ by it (margin: relative room added, see LeastViolation::relax).
  /// False when a level's optimum was not certified.
  bool relax_infeasible_levels(int ks, bool same_rows, double margin);
  /// The point nearest x holding rows [0, last) of fa_ (SparseQP), into probe_x_; false if none.
  bool feasible_point(int last, const double* x, int& iterations);
  SparseQP probe_qp_;
  SparseQPReport probe_report_;
  std::vector<double> probe_lo_, probe_hi_, probe_x_;
  /// Rounds of a level's proximal steps (LeastViolationOptions::max_refinements each) before
  /// the fast path gives way.
  static constexpr int kLeastViolationRounds = 4;
  /// Per level above k*: the rank of its rows with nonzero slack on the null space of those
  /// of the levels above (by components of the columns they couple), into fast_rank_.
  void fixed_row_ranks(int ks);
  void fast_path_reports(const std::vector<Level>& levels, int ks, bool least, HierarchyResult& result);
  SparseQP qp_;       // the QP on the levels' own bounds
  SparseQP lqp_;      // the same QP on the bounds relaxed by the least-violation step
  SparseQPReport qp_report_;
  long rows_version_ = 0, qp_version_ = -1, lqp_version_ = -1, lqp_objective_ = -1;
  std::vector<long> slack_version_;
  bool last_least_ = false;  // the last fast-path answer needed the least-violation step
  SparseRows fa_, fj_;
  SparseRows fb_;                 // the spare rows (gather_and_compare)
  std::vector<int> frow0b_, fill_;
  std::vector<Eigen::MatrixXd> fdense_;  // levels 1 … k*: the Jacobians fa_ and fj_ were gathered from
  long objective_version_ = 0;           // advanced when fj_ changes
  std::vector<double> flo_, fhi_, ft_;
  std::vector<int> frow0_;                      // first row in fa_ of each level above k*
  std::vector<LeastViolation> slack_solvers_;   // one per level above k* (warm starts)
  LeastViolationReport slack_report_;
  std::vector<double> fx_, fw_, fslack_;        // least violation: point, slacks, per-level ‖w‖
  std::vector<std::vector<double>> fxlast_;     // per level above k*: its optimum at the last solve
  std::vector<int> fiter_, fast_rank_, uf_, comp_of_, col_pos_, comp_rows_, comp_start_, comp_cols_;
  std::vector<double> comp_j_, comp_q_, comp_r_;
  std::vector<int> last_fixed_, last_rank_;  // the ranks of the last fixed rows (rows_version_)
  long rank_version_ = -1;
  /// Rank the mf rows (mf x c row-major, overwritten) add to the orthonormal basis comp_q_ (c x nq) by
  /// the per-row rank rule; appends their directions and returns how many.
  int append_rank(double* rows, int mf, int c, int& nq);
  int fast_ks_ = -1;          // the first level with equality rows the cache was built for
  bool fast_objective_ = false;
  bool identity_objective_ = false;
  std::vector<Level> prepared_;
  HierarchyResult prepared_result_;
  bool in_prepared_ = false;     // inside solve_prepared()
  bool cache_prepared_ = false;  // fa_, fj_ and qp_'s objective were built from prepared_
  // Solves of levels passed in (solve(levels)): fa_ and fj_ were built from such levels, so
  // a stack whose rows equal them entry by entry reuses them as prepared levels do
  // (solver_fast_path.cpp, gather_and_compare).
  enum class CacheOwner { none, prepared, copy } cache_owner_ = CacheOwner::none;

  // Lexicographic path (some level has bounds), solver_active_set.cpp.
  void solve_lexicographic(const std::vector<Level>& levels, HierarchyResult& result);
  /// One level's active-set solve on the null space Z (n x r, nullptr: identity) of the
  /// fixed rows above; updates x_. level < 0: the final minimum-norm problem.
  void solve_level_qp(const std::vector<Level>& levels, int level, const double* Z, int r, LevelReport& rep);
  /// One level's solve: its data and the working set's sizes, passed to its steps (which
  /// read and update them as c.n, c.nw, ...).
  struct LevelQP {
    const std::vector<Level>* levels = nullptr;
    const Level* L = nullptr;  // nullptr: the final minimum-norm problem
    const double* Z = nullptr;
    int k = -1, r = 0, n = 0, m = 0, nh = 0;
    double lam = 0.0;
    bool final = false;
    int nw = 0, mo = 0;  // held hard rows, objective rows of the working set
    double* x = nullptr;   // the iterate (x_)
    double* xs = nullptr;  // the working set's solution (xs_)
    std::vector<signed char>* warm = nullptr;  // the level rows' sides of the last solve
    /// Level j of the stack (the hard rows' own levels).
    const Level& level(int j) const { return (*levels)[static_cast<size_t>(j)]; }
  };
  // The steps of solve_level_qp, in order (solver_active_set.cpp).
  void level_qp_buffers(LevelQP& c);
  void level_qp_start(LevelQP& c);        // row norms, values at q̇_{k−1}, the cold working set
  bool level_qp_warm_guess(LevelQP& c, LevelReport& rep);  // tried? (rep.iterations = 1: it held)
  void level_qp_primal(LevelQP& c, bool guess, LevelReport& rep);  // primal active set from q̇_{k−1}
  // The pieces of an iteration.
  void level_qp_factor_hard(LevelQP& c);
  void level_qp_solve_eqp(LevelQP& c);
  int level_qp_wrong_sign(LevelQP& c);
  void level_qp_refresh(LevelQP& c);
  struct HardRow {
    int level, row;
    double lo, hi, norm;
    signed char state;  // 0: free, +1: held at hi, −1: held at lo
    bool dependent = false;  // left out of the working set by its rank test at the last factoring
  };
  std::vector<HardRow> hard_;                // inequality rows of the levels above, at zero slack
  std::vector<std::vector<signed char>> warm_;  // per level and row: its active side at the last solve
  std::vector<std::vector<signed char>> warm_hard_;  // per level: the hard rows' held sides at its end
  std::vector<std::vector<long>> warm_key_;          // per level: which rows those were (level, row)
  std::vector<signed char> cold_state_, hard_cold_;
  std::vector<signed char> state_;           // the current level's rows: 0 free, ±1 at hi / lo, 2 equality, 3 unconstrained
  LevelFactor hard_factor_, obj_factor_;
  std::vector<double> x_, x0_, xs_, d_, g_, nu_, lv_, ls_, an_, hv_, hs_, jw_, jo_, tw_, bw_, pz_;
  std::vector<int> hard_w_, obj_rows_;
};

/// One-shot convenience around HierarchySolver::solve.
HierarchyResult solve_hierarchy(const std::vector<Level>& levels, const SolverOptions& options = {},
                                bool values_checked = false);

/// Validates a set of levels (same column count, matching rate sizes, finite, λ >= 0); returns n.
int validate_levels(const std::vector<Level>& levels);
/// The same for `count` levels from `levels`.
int validate_levels(const Level* levels, size_t count);
/// The same; check_jacobian = false skips the Jacobians' finiteness (checked by the caller).
int validate_levels(const Level* levels, size_t count, bool check_jacobian);
/// Only the column counts (levels whose shapes and values were validated one by one).
int validate_level_columns(const std::vector<Level>& levels);

}  // namespace teamstack
