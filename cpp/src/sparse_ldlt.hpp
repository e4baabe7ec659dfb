// Sparse LDLᵀ of a symmetric positive (semi)definite matrix (internal to the block QP): a
// minimum-degree ordering, an elimination tree with column counts, an up-looking numeric
// factorization into compressed columns and the two triangular solves. Every buffer is
// grown to the largest problem seen and never shrunk, so refactoring a matrix no larger
// than one already factored allocates nothing (docs/design.md#crowds).
//
// Ordering. The pattern is given as a union of cliques (for the block QP's M = G H⁻¹ Gᵀ:
// one clique per robot, the rows that touch it; for a general pattern: one per entry).
// That is the quotient graph of elimination in which every variable is adjacent to
// elements only: eliminating p makes the element L_p = (∪_{e ∋ p} L_e) \ {p} and absorbs
// the elements that held p, so a variable is never adjacent to more elements than it
// started with (at most two for the block QP). The variable of least external degree goes
// next: the variables it reaches through its elements, less those with the same elements
// (indistinguishable from it, which follow it at no extra fill); only the members of L_p
// change degree, and a member with one or two elements gets its degree from counts per
// element (its group in L_p, the members of its other element outside L_p). Ties: the
// variable inserted last (initially the highest index; after an elimination, L_p's first).
// Pivots. A pivot at most drop_tol · max_k |A_kk| (or not finite) is dropped: its pivot is
// stored as 0, its column of L is empty and the later rows see it as removed, so the
// pivots of the rows kept are those of the matrix without the dropped rows. The caller
// reads the pivots in elimination order to decide which rows are dependent.
// Signed pivots (signed_pivots = true, for a quasi-definite matrix [H Aᵀ; A −G] with H, G
// positive definite, which has an LDLᵀ factorization in every symmetric order, D with
// both signs): a pivot is dropped when |D_kk| ≤ drop_tol · max_k |A_kk| (or not finite).
#pragma once

#include <cstddef>
#include <vector>

#include <Eigen/SparseCore>  // Eigen::Triplet

namespace teamstack {
namespace detail {

class SparseLDLT {
 public:
  /// Minimum-degree order of the n × n pattern given as the union of the cliques
  /// idx[start[c] … start[c + 1]) (c < ncliques; an index listed twice in a clique counts
  /// once). order[k] = the k-th index to eliminate.
  void minimum_degree(int n, int ncliques, const int* start, const int* idx, int* order);

  /// Factors P A Pᵀ = L D Lᵀ, with A given by entries (i, j, v) of either triangle (an
  /// off-diagonal entry and its mirror are one entry: give it once; repeated entries are
  /// summed) and pos[i] the elimination position of index i. False only when n < 0 or the
  /// matrix has no nonzero diagonal entry; dropped pivots (see above) are counted.
  bool factor(int n, const Eigen::Triplet<double>* entries, std::size_t count, const int* pos,
              double drop_tol = 1e-14, bool signed_pivots = false);

  /// out = A⁻¹ rhs in the original coordinates (dropped pivots: their component is 0).
  /// rhs and out may be the same array.
  void solve(const double* rhs, double* out) const;

  /// The same answer as solve, bit for bit, for a sparse rhs: the elimination forest has one
  /// tree per connected component of A's pattern, and A⁻¹ rhs is zero outside the trees that
  /// hold rhs's nonzeros, so only those trees' nodes are solved (both triangular solves in the
  /// same order as solve's); out is 0 elsewhere. When those trees hold more than half of the
  /// rows, it is solve. rhs and out may be the same array.
  void solve_local(const double* rhs, double* out);

  int size() const { return n_; }
  /// D_kk of the k-th eliminated index (0 for a dropped pivot).
  double pivot(int k) const { return D_[static_cast<std::size_t>(k)]; }
  int dropped() const { return dropped_; }
  /// Nonzeros of L below the diagonal.
  std::size_t nnz_L() const { return n_ > 0 ? static_cast<std::size_t>(Lp_[static_cast<std::size_t>(n_)]) : 0; }

 private:
  int n_ = 0, dropped_ = 0;
  // A in elimination coordinates, upper triangle by columns (row ≤ column), repeats kept
  std::vector<int> Ap_, Ai_;
  std::vector<double> Ax_;
  // L (strict lower part) by columns, D, the elimination tree
  std::vector<int> Lp_, Li_, parent_, cnt_, flag_, stack_, pos_;
  std::vector<double> Lx_, D_, y_;
  mutable std::vector<double> x_;
  // the elimination forest: per elimination position its tree's root; per root its nodes in
  // elimination order (tnode_[tstart_[root] …]); position → original index; the trees a
  // solve_local touches (troot_, marked in tmark_ with the stamp tstamp_); built on the first
  // solve_local after a factorization
  std::vector<int> root_, tstart_, tnode_, iperm_, troot_, tmark_;
  int tstamp_ = 0;
  bool forest_ = false;  // the forest of the current factor is built (on the first solve_local)
  void build_forest();
  // minimum degree: element lists in an arena, the variables' element lists, degree buckets
  std::vector<int> el_start_, el_len_, arena_, ve_start_, ve_len_, ve_, deg_, head_, next_, prev_, mark_;
  std::vector<int> group_, outside_, outside_tag_;  // per element: the degree update's counts
  std::vector<char> live_el_, done_;
};

}  // namespace detail
}  // namespace teamstack
