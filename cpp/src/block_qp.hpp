// A strictly convex QP whose Hessian is block diagonal in 2x2 robot blocks and whose rows
// each touch at most two robots (internal to the controller's constrained path):
//   minimize ½ Σ_r (x_r − v_r)ᵀ H_r (x_r − v_r)   subject to   g_iᵀ x ≥ c_i  (one-sided rows).
// Solved on its dual, a bound-constrained QP in the multipliers λ ≥ 0 with the sparse
// Hessian M = G H⁻¹ Gᵀ (M_ij ≠ 0 only when rows i and j share a robot), by an active set on
// the bounds (Lawson-Hanson steps: the dual objective decreases monotonically), each
// subproblem a sparse LDLᵀ of M on the free set. Warm-started from the previous solve's
// active rows (matched by key). Returns false (the caller falls back to the lexicographic
// solver) when the subproblem is singular (dependent active rows), the primal is
// infeasible (the dual grows without bound) or the iteration cap is reached.
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

namespace teamstack {
namespace detail {

struct BlockQP {
  int robots = 0;
  std::vector<double> H;  ///< 3 per robot: h00, h01, h11 (symmetric positive definite)
  std::vector<double> v;  ///< 2 per robot: the unconstrained minimizer
  std::vector<int> ra, rb;           ///< robots of each row (rb = −1: one robot)
  std::vector<double> g;             ///< 4 per row: coefficients on ra (2), on rb (2)
  std::vector<double> c;             ///< bound: g_iᵀ x ≥ c_i
  std::vector<std::uint64_t> key;    ///< identity of the row across steps (warm start)
  void clear(int nrobots);
  void add(int a, double ax, double ay, int b, double bx, double by, double bound, std::uint64_t k);
  int rows() const { return static_cast<int>(c.size()); }
};

class BlockQPSolver {
 public:
  /// x: 2 x robots. True when the KKT conditions hold to round-off.
  bool solve(const BlockQP& p, double* x, int max_iterations);
  void reset_warm_start() { warm_.clear(); }
  int iterations() const { return iterations_; }
  /// Why the last solve returned false ("" after a success).
  const char* failure() const { return failure_; }
  /// Rows at their bound (positive multiplier) in the last solve.
  int active() const { return static_cast<int>(P_.size()); }
  /// Multiplier of row i after a successful solve (0 when inactive).
  double multiplier(int i) const { return lam_[static_cast<size_t>(i)]; }

 private:
  bool factor_solve(const BlockQP& p, bool with_rhs = true);
  double cross(const BlockQP& p, size_t i, size_t j) const;
  std::vector<std::uint64_t> warm_;
  std::vector<double> Hinv_, w_, d_, lam_, z_;
  std::vector<int> P_, pos_, bucket_start_, bucket_;
  std::vector<char> inP_, mark_;
  std::vector<std::pair<double, int>> viol_;
  std::vector<Eigen::Triplet<double>> trip_;
  Eigen::SparseMatrix<double> M_;
  Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> ldlt_;
  Eigen::VectorXd rhs_, sol_;
  int iterations_ = 0;
  const char* failure_ = "";
};

}  // namespace detail
}  // namespace teamstack
