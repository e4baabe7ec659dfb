// Least violation of one inequality level on sparse rows (docs/design.md#fast-path,
// "Least violation"). Used by HierarchySolver's fast path and meant for
// any caller that must find how far a set of bounds cannot hold below higher-priority bounds
// (the controller's crowd step when its barriers cannot all hold). C++ only (not bound).
//
// Problem. Rows [0, first) of a CSR matrix with bounds lo ≤ a x ≤ hi are the levels above
// ("hard": they must hold and have a common point); rows [first, last) are the level, whose
// violation w_i(x) (a_i x − hi_i above, a_i x − lo_i below, 0 inside) is minimized:
//
//   w* = argmin ½‖w(x)‖²  over  x with the hard rows within their bounds.
//
// w* is unique (strictly convex in w) though the minimizing x is not.
//
// Method. A proximal-point iteration on the regularized slack QP in (x, w):
//
//   min ½‖x − x_j‖² + ‖w‖²/(2ε)  s.t.  hard rows within their bounds,
//                                      level row i within its bounds relaxed by w_i,
//
// i.e. ½ε‖x − x_j‖² + ½‖w‖² up to the factor 1/ε (ε = regularization × the largest squared
// row norm); the next centre is x_{j+1}. Every step is exact for its regularized problem, the
// iterates converge to a minimizer of the level's violation (the proximal-point method), and
// once the working set has settled each step shrinks the error in the directions the level's
// rows see by about ε / (σ² + ε). The steps' QP is the caller's (ProximalQP): solve() on sparse
// rows takes SparseQP in z = (x, v), w = √ε v (identity objective, rows still sparse: each level
// row gains the entry −√ε e_{n+i}), warm-started from its last working set; the controller's
// crowd path takes its block QP with the level's rows soft (μ = ε, controller_fast.cpp). The
// loop, the certificate and the polish below are the same for both.
//
// Certificate. After each step the level's KKT conditions are checked from the iterate itself:
// with w = w(x) (the violation at x, not the QP's variable) and the hard rows' multipliers
// ν_q = ε λ_q side_q of the QP's working set (λ_q ≥ 0, so each ν has the sign its bound needs,
// and those rows are at their bounds),
//
//   ‖Σ_i w_i a_i + Σ_q ν_q c_q‖∞ ≤ kkt_tolerance × (1 + Σ |w_i| ‖a_i‖∞ + Σ |ν_q| ‖c_q‖∞)
//
// and every hard row within its bounds; together these say x minimizes ½‖w(x)‖² over the hard
// rows (convex problem: KKT is sufficient). Once an iterate passes, it is polished by steps of
// a second regularized QP with a larger ε (less cancellation, so a lower round-off floor)
// while each halves the stationarity, and the best certified point is returned; if none
// passes within max_refinements steps, or the QP stops (cap, or the hard rows have no common
// point), solve() returns false and the caller takes its general method.
//
// The face's limit. Where the level's rows see directions with σ² ≪ ε the steps stall (each
// shrinks that error by ε / (σ² + ε)). When a step's working set (the level's violated rows with
// their sides, the hard rows the QP holds) is the previous step's and the certificate does not
// pass, the limit those steps have on that working set is solved for once: the minimizer of
// ½‖A_V x − b_V‖² + ½ε_F‖x − x_j‖² with the held rows at their bounds (ε_F = face_regularization
// × the largest squared row norm), a sparse quasi-definite system refined against its
// unregularized form. Its point, with the solve's multipliers, goes through the certificate;
// if it fails, the next centre is the step's point moved towards it as far as the hard rows
// allow. docs/design.md#fast-path ("Least violation").
//
// Allocation: none once the workspace has grown to the problem's shape, the face's limit
// included (its system is factored by teamstack's sparse LDLᵀ with signed pivots,
// cpp/src/face_system.hpp, whose buffers grow to the largest face seen).
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "teamstack/sparse_qp.hpp"

namespace teamstack {

struct LeastViolationOptions {
  /// ε relative to the largest squared row norm of rows [0, last).
  double regularization = 1e-3;
  /// The face's limit (see the header comment): its ε_F, relative as `regularization`, and the
  /// most such solves per call.
  double face_regularization = 1e-8;
  int max_faces = 20;
  /// Proximal steps allowed until the certificate passes (each one warm-started QP solve,
  /// usually of one QP iteration).
  int max_refinements = 200;
  /// Polish: ε of the steps taken once certified, relative as `regularization` (a larger ε
  /// converges more slowly but its solves lose fewer digits to cancellation: the multipliers
  /// grow as ‖w‖/ε), and the most such steps (each must halve the stationarity).
  double polish_regularization = 1.0;
  int max_polish = 20;
  /// Relative stationarity accepted by the certificate (see the header comment).
  double kkt_tolerance = 1e-13;
  /// Hard rows: allowed violation, × max(1, |bound|).
  double feasibility_tolerance = 1e-9;
  /// Iteration cap of each QP solve (0: SparseQP's automatic cap).
  int max_iterations = 0;
};

struct LeastViolationReport {
  bool certified = false;   ///< the KKT certificate passed (x, w are the level's optimum)
  bool infeasible = false;  ///< the QP found the hard rows without a common point
  bool hit_cap = false;     ///< a QP solve stopped at its iteration cap
  int qp_iterations = 0;    ///< summed over the proximal steps
  int refinements = 0;      ///< proximal steps taken
  double stationarity = 0;  ///< the certificate's relative stationarity at the returned x
  int faces = 0;            ///< certified by the face's limit (face_step), not by a proximal step
};

/// The QP of one proximal step, for LeastViolation::solve(ProximalQP&, ...): the problem's
/// rows are those solve() is given (CSR, rows [0, first) hard, [first, last) the level).
class ProximalQP {
 public:
  virtual ~ProximalQP() = default;
  /// Phase ph (0: until certified, 1: polish), ε = eps, centre t (n): x (n) the minimizer of
  /// ½‖x − t‖² + ‖w‖²/(2ε) with the hard rows within their bounds and each level row within its
  /// bounds relaxed by w_i. hard_rows, hard_nu: the hard rows of the QP's working set and
  /// ν_q = ε λ_q side_q (λ_q ≥ 0 its multiplier, side_q +1 at the upper bound, −1 at the lower).
  /// rep.qp_iterations grows by the solve's iterations. False when the QP stopped (then
  /// rep.infeasible: the hard rows have no common point; rep.hit_cap: its iteration cap).
  virtual bool step(int ph, double eps, const double* t, double* x, LeastViolationReport& rep) = 0;
  std::vector<int> hard_rows;
  std::vector<double> hard_nu;
};

class LeastViolation {
 public:
  explicit LeastViolation(LeastViolationOptions options = {}) : options_(options) {}
  const LeastViolationOptions& options() const { return options_; }
  void set_options(const LeastViolationOptions& o) { options_ = o; }

  /// rows: CSR (rows.cols = n); rows [0, first) hard, [first, last) the level, rows beyond
  /// last ignored. lo, hi: bounds of rows [0, last) (±inf allowed, lo <= hi).
  /// x (n): in, the first proximal centre (any point; a point of the hard rows is best);
  /// out, a minimizer. w (last − first): out, the violation of the level's rows at x.
  /// same_rows: rows [0, last) and their row norms are those of the previous call (only the
  /// bounds changed), so the QP keeps its factor. Returns report.certified.
  bool solve(const SparseRows& rows, int first, int last, const double* lo, const double* hi, double* x, double* w,
             LeastViolationReport& report, bool same_rows = false);
  /// The same loop and certificate with the caller's QP for the proximal steps (its rows: rows
  /// [0, last) with these bounds). options().max_iterations is the caller's to apply.
  bool solve(ProximalQP& qp, const SparseRows& rows, int first, int last, const double* lo, const double* hi, double* x,
             double* w, LeastViolationReport& report);

  /// Relaxes the level's bounds to the optimum found: for rows [first, last) violated at x,
  /// lo_i ← a_i x − δ_i below, hi_i ← a_i x + δ_i above, δ_i = margin × max(1, |a_i x|). With x
  /// a certified minimizer and margin 0, the relaxed rows and the hard rows describe exactly the
  /// velocities that keep this level at its optimum (every such point has the unique slack w*),
  /// so the level can then be treated as feasible; the margin (round-off scale) keeps that set,
  /// which lies on a face of the relaxed rows, from looking empty to a solver by round-off.
  static void relax(const SparseRows& rows, int first, int last, const double* x, double* lo, double* hi,
                    double margin = 0.0);

  void reset_warm_start() {
    sparse_.qp[0].reset_warm_start();
    sparse_.qp[1].reset_warm_start();
  }

 private:
  /// The certificate at x (the step's point): w and the relative stationarity; feasible: the
  /// hard rows within their bounds and the rows of qp.hard_rows at theirs.
  void certificate(const std::vector<int>& hard_rows, const std::vector<double>& hard_nu, const SparseRows& rows,
                   int first, int last, const double* lo,
                   const double* hi, const double* x, double* w, double& stationarity, bool& feasible,
                   std::uint64_t& signature);
  /// The face's limit from xc (wc: the level's violations there) into xf_, with the hard rows
  /// face_rows_ and their multipliers face_nu_; false when the system cannot be solved.
  bool face_step(const ProximalQP& qp, const SparseRows& rows, int first, int last, const double* lo,
                 const double* hi, const double* xc, const double* wc, double eps_f);
  double towards_face(const SparseRows& rows, int first, const double* lo, const double* hi, const double* x) const;
  struct Face;  // its sparse system (least_violation.cpp), made on first use
  std::shared_ptr<Face> face_;
  std::vector<int> face_rows_;
  std::vector<double> face_nu_, xf_, wf_;
  /// The proximal steps by SparseQP in z = (x, v) (the first solve()).
  struct Sparse : ProximalQP {
    bool step(int ph, double eps, const double* t, double* x, LeastViolationReport& rep) override;
    const SparseRows* rows = nullptr;
    const double *lo = nullptr, *hi = nullptr;
    int first = 0, last = 0;
    SparseQP qp[2];     // per phase (its own rows: warm starts and factors kept)
    SparseQPReport qrep;
    SparseRows aug[2];  // rows [0, last) with −√ε e_{n+i} appended to level row i
    bool keep[2] = {false, false};  // aug[ph] is what qp[ph] solved last
    double built_eps[2] = {0.0, 0.0};
    int max_iterations = 0;
    std::vector<double> t, z;
  };
  LeastViolationOptions options_;
  Sparse sparse_;
  std::vector<double> t_, z_, r_, anorm_, wbest_;
  int built_n_ = -1, built_first_ = -1, built_last_ = -1;
};

}  // namespace teamstack
