// The linear system of LeastViolation's face's limit (least_violation.hpp, internal): for
// chosen rows of a CSR matrix, the first nv with diagonal −1 and the next nw with −δ,
//
//   K_δ = [ε I  Rᵀ ]      R: row k is rows' row src[k];  G_δ = diag(1 (nv times), δ (nw times)),
//         [R    −G_δ]
//
// quasi-definite for ε, δ > 0, so it has an LDLᵀ factorization in any symmetric order: it is
// factored once by SparseLDLT (minimum degree on K's pattern, signed pivots), and a solve is
// refined against K_0 (the last nw rows' diagonal 0) while each step halves the residual's
// largest entry. Every buffer is grown to the largest system seen and never shrunk, so once
// warm it allocates nothing.
#pragma once

#include <cstddef>
#include <vector>

#include "sparse_ldlt.hpp"
#include "teamstack/sparse_qp.hpp"

namespace teamstack {
namespace detail {

class FaceSystem {
 public:
  /// Builds and factors K_δ (n = rows.cols columns of x). A pivot exactly 0 or not finite is
  /// dropped (SparseLDLT: the row left out, ldlt().dropped() counts them). False only when
  /// nothing could be factored (then solve must not be called).
  bool factor(const SparseRows& rows, const int* src, int nv, int nw, double eps, double delta);
  /// sol (size()) from rhs (size()): K_δ⁻¹ rhs, then refinement steps against K_0 (at most
  /// max_refinements, each kept only while the residual halves). False when the residual is
  /// not finite.
  bool solve(const double* rhs, double* sol, int max_refinements = 10);
  int size() const { return size_; }
  /// The factor of K_δ (its pivots: n positive, nv + nw negative).
  const SparseLDLT& ldlt() const { return ldlt_; }

 private:
  int n_ = 0, nv_ = 0, size_ = 0;
  std::vector<Eigen::Triplet<double>> trip_;
  std::vector<int> cstart_, cidx_, order_, pos_;
  std::vector<double> res_;
  SparseLDLT ldlt_;
};

}  // namespace detail
}  // namespace teamstack
