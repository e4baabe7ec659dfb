// A strictly convex QP whose Hessian is block diagonal in 2x2 robot blocks and whose rows
// each touch at most two robots (internal to the controller's constrained path):
//   minimize ½ Σ_r (x_r − v_r)ᵀ H_r (x_r − v_r) + Σ_i w_i² / (2 μ_i)
//   subject to   g_iᵀ x + w_i ≥ c_i  (one-sided rows; μ_i = 0: a hard row, w_i = 0).
// A soft row (μ_i > 0) adds μ_i to the dual Hessian's diagonal, M + diag(μ), and its slack
// at the answer is w_i = μ_i λ_i: it is never dependent and never makes the rows infeasible.
// Solved on its dual, a bound-constrained QP in the multipliers λ ≥ 0 with the sparse
// Hessian M = G H⁻¹ Gᵀ (M_ij ≠ 0 only when rows i and j share a robot), by an active set on
// the bounds (Lawson-Hanson steps: the dual objective never increases) whose subproblems
// M_PP z = d_P use one sparse LDLᵀ of M on a base working set and, while the working set
// differs from the base by a few rows, a small dense Schur complement for the rows that
// joined and left (docs/design.md#crowds). Rows dependent on the working set are exchanged
// along the zero-curvature dual direction, several per factorization. Warm-started from the
// previous solve's active rows and multipliers (matched by key). Returns false (the caller
// falls back to the lexicographic solver) when the primal is infeasible (a dual ray), the
// subproblem is singular or the iteration cap is reached.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/Core>
#include <Eigen/LU>
#include <Eigen/SparseCore>

#include "sparse_ldlt.hpp"

namespace teamstack {
namespace detail {

/// Benchmarks only (bench/ext): when set, called with every base matrix a block QP factors,
/// before it is factored: order n, its entries (lower triangle, base positions), its pattern
/// as cliques (one per robot: base positions), the elimination position of each row, the
/// rows' indices in the problem and whether the order is new (a solve's first base). Set it
/// only while no controller steps on another thread.
using BaseObserver = void (*)(int n, const Eigen::Triplet<double>* entries, size_t count, int ncliques,
                              const int* start, const int* idx, const int* pos, const int* rows, bool fresh);
extern BaseObserver base_observer;

struct BlockQP {
  int robots = 0;
  std::vector<double> H;  ///< 3 per robot: h00, h01, h11 (symmetric positive definite)
  std::vector<double> v;  ///< 2 per robot: the unconstrained minimizer
  std::vector<int> ra, rb;           ///< robots of each row (rb = −1: one robot)
  std::vector<double> g;             ///< 4 per row: coefficients on ra (2), on rb (2)
  std::vector<double> c;             ///< bound: g_iᵀ x ≥ c_i
  std::vector<double> mu;            ///< softness μ_i ≥ 0 (0: hard, add() sets 0)
  std::vector<std::uint64_t> key;    ///< identity of the row across steps (warm start)
  void clear(int nrobots);
  void add(int a, double ax, double ay, int b, double bx, double by, double bound, std::uint64_t k);
  int rows() const { return static_cast<int>(c.size()); }
  /// g_iᵀ x over the row's one or two robots (x: 2 per robot).
  double dot(size_t i, const double* x) const {
    const double* gi = g.data() + 4 * i;
    const auto a = static_cast<size_t>(ra[i]);
    double s = gi[0] * x[2 * a] + gi[1] * x[2 * a + 1];
    if (rb[i] >= 0) {
      const auto b = static_cast<size_t>(rb[i]);
      s += gi[2] * x[2 * b] + gi[3] * x[2 * b + 1];
    }
    return s;
  }
};

class BlockQPSolver {
 public:
  /// Rows of the Schur complement's storage (block_qp.cpp's kMaxUpdates is at most this).
  static constexpr int kSchurMax = 16;
  /// x: 2 x robots. True when the KKT conditions hold to round-off (checked on every row).
  bool solve(const BlockQP& p, double* x, int max_iterations);
  void reset_warm_start() {
    warm_.clear();
    reuse_ready_ = false;
  }
  /// Warm start from another solver's last successful solve: its active rows (matched by key)
  /// with their multipliers × scale.
  void warm_start_from(const BlockQPSolver& o, double scale = 1.0) {
    warm_ = o.warm_;
    for (auto& w : warm_) w.second *= scale;
  }
  bool has_warm_start() const { return !warm_.empty(); }
  /// After a solve of p that returned false: its working set and multipliers where it stopped
  /// (λ ≥ 0 on the rows of P) become the warm start of the next solve, so that a solve of nearly
  /// the same rows (the least-violation step's relaxed bounds) goes on from there.
  void warm_start_from_stop(const BlockQP& p);
  /// Factor reuse: the next solve's rows (ra, rb, g), H and μ are those of the last solve, only
  /// v and c differ (the proximal steps of a least-violation level: a new centre v). If the last
  /// solve succeeded, its factorization and working set answer first (the subproblem on them
  /// with the new d = c − Gv: a triangular solve pair and the Schur update); when that gives a
  /// multiplier ≤ 0 or leaves a row violated, the solve goes on as usual (warm-started). Applies
  /// to the next solve only; the caller vouches for the rows (the solver checks their number).
  void assume_same_rows() { same_rows_ = true; }
  /// The last solve was answered from the kept factorization (then factorizations() = 0).
  bool reused() const { return reused_; }
  /// Subproblem solves of the last solve.
  int iterations() const { return iterations_; }
  /// Sparse factorizations of the last solve (the rest of the subproblems were updates).
  int factorizations() const { return factorizations_; }
  /// Fresh minimum-degree orderings of the last solve: its first base's, and one after each
  /// factor that filled in (block_qp.cpp's factor_base); the other bases factor in rank order.
  int orderings() const { return orderings_; }
  /// Rows exchanged for a dependent one without a new factorization in the last solve.
  int exchanges() const { return exchanges_; }
  /// Why the last solve returned false (Stop::none after a success).
  enum class Stop { none, iteration_cap, dual_ray, dependent_rows, singular_exchange, ill_conditioned, robot_not_fixed };
  Stop stop() const { return stop_; }
  /// The same, in words ("" after a success).
  const char* failure() const;
  /// Rows at their bound (positive multiplier) in the last solve.
  int active() const { return static_cast<int>(P_.size()); }
  /// Multiplier of row i after a successful solve (0 when inactive); a soft row's slack
  /// w_i is μ_i times it.
  double multiplier(int i) const { return lam_[static_cast<size_t>(i)]; }

 private:
  // ---- the base factorization K = M_BB of the base working set B
  bool factor_base(const BlockQP& p);
  void base_solve(const double* rhs, double* out);  // out = K⁻¹ rhs (base positions)
  // ---- the current working set P = B − R + A: Schur complement S of the bordered system
  bool prepare(const BlockQP& p);             // A, R, S for P_ (refactors when needed)
  void sys_solve(const double* rhs, double* out, bool use_u0);  // system coordinates: base, then A
  void sys_finish(const double* rhs, double* out);  // out holds K⁻¹ rhs_B: the updates
  void mcol(const BlockQP& p, size_t j, double* rhs) const;  // M_{P,j} in system coordinates
  bool subproblem(const BlockQP& p);          // z_P = M_PP⁻¹ d_P
  double cross(const BlockQP& p, size_t i, size_t j) const;
  // ---- iteration
  void add_row(const BlockQP& p, double* x, size_t i, double delta) const;
  double slack_of(const BlockQP& p, const double* x, size_t i, double& scale) const;
  double slack(const BlockQP& p, const double* x, size_t i) const;  // slack_of without the scale
  bool violated(const BlockQP& p, const double* x, size_t i, double pres, double& s) const;
  void tested_solve(size_t j);  // sys_b_ = the system's solution for sys_a_ = mcol(j), K⁻¹ part kept
  void primal(const BlockQP& p, double* x) const;
  int polish(const BlockQP& p, double* x);
  int exchange_round(const BlockQP& p);
  bool dependent_exchange(const BlockQP& p, int j);
  void store_warm(const BlockQP& p);
  bool reuse_solve(const BlockQP& p, double* x);  // assume_same_rows(): the kept factor's answer

  // factor reuse: the last solve's factorization and working set (valid after a success)
  bool same_rows_ = false, reuse_ready_ = false, reused_ = false;
  int reuse_rows_ = -1, reuse_robots_ = -1;

  std::vector<std::pair<std::uint64_t, double>> warm_;  ///< (key, multiplier) of the last active rows
  std::vector<double> Hinv_, w_, d_, mii_, lam_, z_;
  std::vector<int> P_, dep_, psave_;
  std::vector<double> lsave_;
  std::vector<char> inP_, mark_;
  std::vector<std::pair<double, int>> viol_;
  // base
  bool have_base_ = false;
  int nb_ = 0;
  std::vector<int> base_rows_, basepos_, bucket_start_, bucket_, bucket_rows_, pos_, rank_, ord_, order_tmp_;
  std::vector<double> u0_;
  std::vector<Eigen::Triplet<double>> trip_;  ///< M_BB's entries (lower triangle, base positions)
  SparseLDLT ldl_;                            ///< K in the order ord_ (its buffers grow once)
  bool rank_valid_ = false;
  double fill_ref_ = 0.0;  ///< nnz(L) per row of the last base ordered afresh
  int nranked_ = 0;  ///< rows ranked by the first base's ordering (ranks 0 … nranked_ − 1)
  // updates on the base: joined rows A, left base positions R, cached columns per base
  std::vector<int> A_, R_, psys_, slot_join_, slot_left_, slot_row_, upd_slot_;
  std::vector<char> left_;
  std::vector<double> ucol_;       ///< per slot: K⁻¹ column (dense)
  std::vector<int> ucnz_, ucnz_len_;  ///< per slot: the column's nonzero positions (length −1: dense)
  std::vector<int> bnz_start_, bnz_idx_;  ///< per slot: M_{B,a} of a joined row, sparse (base positions)
  std::vector<double> bnz_val_, bscratch_;
  // K⁻¹ M_{B,j} of the rows tested against this base (a row that then joins reuses it as its slot)
  std::vector<double> tcol_;
  std::vector<int> tcol_row_;
  int tcol_next_ = 0, tcol_base_ = -1, base_id_ = 0;
  int slots_ = 0;
  // the Schur complement, held in place (no heap)
  using SchurMatrix = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, 0, kSchurMax, kSchurMax>;
  using SchurVector = Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kSchurMax, 1>;
  SchurMatrix S_;
  Eigen::PartialPivLU<SchurMatrix> lu_;
  int nupd_ = 0;  ///< |A| + |R| of the current system
  SchurVector srhs_, ssol_;
  std::vector<double> sys_a_, sys_b_;
  // exchange rounds
  std::vector<int> eta_pos_, joins_, touch_, loc_;
  std::vector<double> eta_, bslack_, jmpj_, jfac_, sfac_, rhoP_, rhsP_;
  int iterations_ = 0, factorizations_ = 0, orderings_ = 0, exchanges_ = 0, max_iterations_ = 0;
  Stop stop_ = Stop::none;
};

}  // namespace detail
}  // namespace teamstack
