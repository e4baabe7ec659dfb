// SparseQP: dual active set on the least-distance form of min ½‖Jx − t‖² s.t. lo ≤ A x ≤ hi
// (cpp/include/teamstack/sparse_qp.hpp, docs/design.md#inequalities).
//
// Notation. H = JᵀJ = L Lᵀ, x₀ = H⁻¹Jᵀt, m_i = L⁻¹ a_i (row i of M = A L⁻ᵀ). A working-set row
// q is held at its side s_q (+1: a x = hi, −1: a x = lo) and written as the "≥" row
// n_q = −s_q m_q with bound b_q (lo, or −hi). With multipliers λ ≥ 0, the primal point is
// x = x₀ + L⁻ᵀ Σ λ_q n_q = x₀ + L⁻ᵀ Σ μ_q m_q with μ_q = −s_q λ_q. The equality problem of the
// working set (every row on its bound) has μ* = G⁻¹ d with G = M_W M_Wᵀ and
// d_q = bound_q − a_q x₀; R is the lower Cholesky factor of G (row-major, stride cap_).
#include "teamstack/sparse_qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "dot4.hpp"
#include "union_find.hpp"
#include "workspace.hpp"

namespace teamstack {

using detail::dot4;
using detail::find_root;
using detail::grow;

namespace {

// Rᵀ y = c in place (y holds c on entry), R lower triangular, row-major with stride ld:
// backward substitution by rows of R (each solved entry's contribution leaves the entries
// before it as one contiguous axpy, not a strided column walk).
inline void solve_rt(const double* R, size_t ld, int k, double* y) {
  for (int i = k - 1; i >= 0; --i) {
    const double* Ri = R + static_cast<size_t>(i) * ld;
    const double yi = y[i] / Ri[i];
    y[i] = yi;
    for (int j = 0; j < i; ++j) y[j] -= Ri[j] * yi;
  }
}

}  // namespace

void SparseQP::set_identity_objective(int n) {
  factor_valid_ = false;
  n_ = n;
  identity_ = true;
  have_objective_ = true;
  J_.clear(n);
}

bool SparseQP::set_objective(const SparseRows& J) {
  const int n = J.cols;
  factor_valid_ = false;
  n_ = n;
  identity_ = false;
  have_objective_ = false;
  J_ = J;
  // Blocks: columns coupled by a row of J (union-find), numbered by their first column.
  grow(block_of_, static_cast<size_t>(n));
  grow(pos_in_block_, static_cast<size_t>(n));
  std::vector<int>& parent = pos_in_block_;  // reused as the union-find forest
  for (int c = 0; c < n; ++c) parent[static_cast<size_t>(c)] = c;
  const int mJ = J.rows();
  for (int r = 0; r < mJ; ++r) {
    const int e0 = J.start[static_cast<size_t>(r)], e1 = J.start[static_cast<size_t>(r) + 1];
    if (e1 - e0 < 2) continue;
    const int a = find_root(parent, J.index[static_cast<size_t>(e0)]);
    for (int e = e0 + 1; e < e1; ++e) {
      const int b = find_root(parent, J.index[static_cast<size_t>(e)]);
      if (a != b) parent[static_cast<size_t>(b)] = a;
    }
  }
  for (int c = 0; c < n; ++c) block_of_[static_cast<size_t>(c)] = find_root(parent, c);
  // block ids 0..nb-1 in the order of each block's first column; counts, then columns.
  grow(bstart_, static_cast<size_t>(n) + 1);
  grow(cols_, static_cast<size_t>(n));
  grow(work_, static_cast<size_t>(n));
  std::vector<int>& id_of_root = pos_in_block_;
  int nb = 0;
  for (int c = 0; c < n; ++c)
    if (block_of_[static_cast<size_t>(c)] == c) id_of_root[static_cast<size_t>(c)] = nb++;
  for (int c = 0; c < n; ++c) block_of_[static_cast<size_t>(c)] = id_of_root[static_cast<size_t>(block_of_[static_cast<size_t>(c)])];
  std::fill(bstart_.begin(), bstart_.begin() + nb + 1, 0);
  for (int c = 0; c < n; ++c) ++bstart_[static_cast<size_t>(block_of_[static_cast<size_t>(c)]) + 1];
  for (int b = 0; b < nb; ++b) bstart_[static_cast<size_t>(b) + 1] += bstart_[static_cast<size_t>(b)];
  nblocks_ = nb;
  {
    std::vector<int>& fill = touched_;
    grow(fill, static_cast<size_t>(nb));
    for (int b = 0; b < nb; ++b) fill[static_cast<size_t>(b)] = bstart_[static_cast<size_t>(b)];
    for (int c = 0; c < n; ++c) {
      const int b = block_of_[static_cast<size_t>(c)];
      pos_in_block_[static_cast<size_t>(c)] = fill[static_cast<size_t>(b)] - bstart_[static_cast<size_t>(b)];
      cols_[static_cast<size_t>(fill[static_cast<size_t>(b)]++)] = c;
    }
  }
  grow(loff_, static_cast<size_t>(nb) + 1);
  loff_[0] = 0;
  for (int b = 0; b < nb; ++b) {
    const int s = bstart_[static_cast<size_t>(b) + 1] - bstart_[static_cast<size_t>(b)];
    loff_[static_cast<size_t>(b) + 1] = loff_[static_cast<size_t>(b)] + s * s;
  }
  grow(lfac_, static_cast<size_t>(loff_[static_cast<size_t>(nb)]));
  std::fill(lfac_.begin(), lfac_.begin() + loff_[static_cast<size_t>(nb)], 0.0);
  // H_b = Σ a aᵀ over the rows of J in block b (lower triangle, column-major).
  for (int r = 0; r < mJ; ++r) {
    const int e0 = J.start[static_cast<size_t>(r)], e1 = J.start[static_cast<size_t>(r) + 1];
    if (e1 == e0) continue;
    const int b = block_of_[static_cast<size_t>(J.index[static_cast<size_t>(e0)])];
    const int s = bstart_[static_cast<size_t>(b) + 1] - bstart_[static_cast<size_t>(b)];
    double* Hb = lfac_.data() + loff_[static_cast<size_t>(b)];
    for (int e = e0; e < e1; ++e) {
      const int pi = pos_in_block_[static_cast<size_t>(J.index[static_cast<size_t>(e)])];
      const double vi = J.value[static_cast<size_t>(e)];
      for (int f = e0; f < e1; ++f) {
        const int pj = pos_in_block_[static_cast<size_t>(J.index[static_cast<size_t>(f)])];
        if (pj <= pi) Hb[pi + static_cast<size_t>(pj) * s] += vi * J.value[static_cast<size_t>(f)];
      }
    }
  }
  // Cholesky per block; refuse pivots that reveal (near) rank deficiency.
  for (int b = 0; b < nb; ++b) {
    const int s = bstart_[static_cast<size_t>(b) + 1] - bstart_[static_cast<size_t>(b)];
    double* Lb = lfac_.data() + loff_[static_cast<size_t>(b)];
    double dmax = 0.0;
    for (int j = 0; j < s; ++j) dmax = std::max(dmax, Lb[j + static_cast<size_t>(j) * s]);
    for (int j = 0; j < s; ++j) {
      const double hjj = Lb[j + static_cast<size_t>(j) * s];
      double d = hjj;
      for (int c = 0; c < j; ++c) d -= Lb[j + static_cast<size_t>(c) * s] * Lb[j + static_cast<size_t>(c) * s];
      if (!(d > 1e-10 * hjj) || !(d > 1e-10 * dmax) || !std::isfinite(d)) return false;
      d = std::sqrt(d);
      Lb[j + static_cast<size_t>(j) * s] = d;
      for (int i = j + 1; i < s; ++i) {
        double v = Lb[i + static_cast<size_t>(j) * s];
        for (int c = 0; c < j; ++c) v -= Lb[i + static_cast<size_t>(c) * s] * Lb[j + static_cast<size_t>(c) * s];
        Lb[i + static_cast<size_t>(j) * s] = v / d;
      }
    }
  }
  have_objective_ = true;
  return true;
}

// y ← L⁻ᵀ y (back substitution per block).
void SparseQP::apply_linv_t(double* y) {
  if (identity_) return;
  double* w = work_.data();
  for (int b = 0; b < nblocks_; ++b) {
    const int b0 = bstart_[static_cast<size_t>(b)], s = bstart_[static_cast<size_t>(b) + 1] - b0;
    const double* Lb = lfac_.data() + loff_[static_cast<size_t>(b)];
    if (s == 1) {
      y[cols_[static_cast<size_t>(b0)]] /= Lb[0];
      continue;
    }
    for (int j = 0; j < s; ++j) w[j] = y[cols_[static_cast<size_t>(b0 + j)]];
    for (int i = s - 1; i >= 0; --i) {
      double v = w[i];
      for (int j = i + 1; j < s; ++j) v -= Lb[j + static_cast<size_t>(i) * s] * w[j];
      w[i] = v / Lb[i + static_cast<size_t>(i) * s];
    }
    for (int j = 0; j < s; ++j) y[cols_[static_cast<size_t>(b0 + j)]] = w[j];
  }
}

// y ← H⁻¹ y.
void SparseQP::solve_h(double* y) {
  if (identity_) return;
  double* w = work_.data();
  for (int b = 0; b < nblocks_; ++b) {
    const int b0 = bstart_[static_cast<size_t>(b)], s = bstart_[static_cast<size_t>(b) + 1] - b0;
    const double* Lb = lfac_.data() + loff_[static_cast<size_t>(b)];
    for (int j = 0; j < s; ++j) w[j] = y[cols_[static_cast<size_t>(b0 + j)]];
    for (int i = 0; i < s; ++i) {
      double v = w[i];
      for (int j = 0; j < i; ++j) v -= Lb[i + static_cast<size_t>(j) * s] * w[j];
      w[i] = v / Lb[i + static_cast<size_t>(i) * s];
    }
    for (int i = s - 1; i >= 0; --i) {
      double v = w[i];
      for (int j = i + 1; j < s; ++j) v -= Lb[j + static_cast<size_t>(i) * s] * w[j];
      w[i] = v / Lb[i + static_cast<size_t>(i) * s];
    }
    for (int j = 0; j < s; ++j) y[cols_[static_cast<size_t>(b0 + j)]] = w[j];
  }
}

// m = L⁻¹ a_row, stored sparse in the slot: the columns of the blocks the row touches.
int SparseQP::compute_m(const SparseRows& A, int row, int slot) {
  std::vector<int>& idx = slot_idx_[static_cast<size_t>(slot)];
  std::vector<double>& val = slot_val_[static_cast<size_t>(slot)];
  idx.clear();
  val.clear();
  const int e0 = A.start[static_cast<size_t>(row)], e1 = A.start[static_cast<size_t>(row) + 1];
  if (identity_) {
    for (int e = e0; e < e1; ++e) {
      idx.push_back(A.index[static_cast<size_t>(e)]);
      val.push_back(A.value[static_cast<size_t>(e)]);
    }
    return e1 - e0;
  }
  // scatter the row, then one forward solve per touched block
  double* sc = scatter_.data();
  touched_.clear();
  for (int e = e0; e < e1; ++e) {
    const int c = A.index[static_cast<size_t>(e)];
    sc[c] = A.value[static_cast<size_t>(e)];
    const int b = block_of_[static_cast<size_t>(c)];
    if (bmark_[static_cast<size_t>(b)] != stamp_) {
      bmark_[static_cast<size_t>(b)] = stamp_;
      touched_.push_back(b);
    }
  }
  ++stamp_;
  double* w = work_.data();
  for (const int b : touched_) {
    const int b0 = bstart_[static_cast<size_t>(b)], s = bstart_[static_cast<size_t>(b) + 1] - b0;
    const double* Lb = lfac_.data() + loff_[static_cast<size_t>(b)];
    for (int j = 0; j < s; ++j) {
      const int c = cols_[static_cast<size_t>(b0 + j)];
      w[j] = sc[c];
      sc[c] = 0.0;
    }
    for (int i = 0; i < s; ++i) {
      double v = w[i];
      for (int j = 0; j < i; ++j) v -= Lb[i + static_cast<size_t>(j) * s] * w[j];
      w[i] = v / Lb[i + static_cast<size_t>(i) * s];
    }
    for (int j = 0; j < s; ++j)
      if (w[j] != 0.0) {
        idx.push_back(cols_[static_cast<size_t>(b0 + j)]);
        val.push_back(w[j]);
      }
  }
  return static_cast<int>(idx.size());
}

// (R Rᵀ) out = rhs.
void SparseQP::solve_gram(const double* rhs, double* out) const {
  const int k = nw_;
  const size_t ld = static_cast<size_t>(cap_);
  for (int i = 0; i < k; ++i) {
    const double* Ri = R_.data() + i * ld;
    out[i] = (rhs[i] - dot4(Ri, out, i)) / Ri[i];
  }
  solve_rt(R_.data(), ld, k, out);
}

// x = x₀ + L⁻ᵀ Σ μ_q m_q with μ_q = −s_q λ_q.
void SparseQP::primal(double* x) {
  const int n = n_;
  double* v = v_.data();
  std::fill(v, v + n, 0.0);
  for (int q = 0; q < nw_; ++q) {
    const double mu = -w_side_[static_cast<size_t>(q)] * lam_[static_cast<size_t>(q)];
    if (mu == 0.0) continue;
    const int s = slot_[static_cast<size_t>(q)];
    const std::vector<int>& idx = slot_idx_[static_cast<size_t>(s)];
    const std::vector<double>& val = slot_val_[static_cast<size_t>(s)];
    for (size_t e = 0; e < idx.size(); ++e) v[idx[e]] += mu * val[e];
  }
  apply_linv_t(v);
  for (int l = 0; l < n; ++l) x[l] = x0_[static_cast<size_t>(l)] + v[l];
}

// Row `row` held at `side` joins the working set if it is linearly independent of it
// (returns true, λ = 0). Otherwise dependent = true and pvec_ holds p with m_row = Σ p_q m_q.
bool SparseQP::try_add(const SparseRows& A, int row, signed char side, const double* lo, const double* hi,
                       bool& dependent) {
  dependent = false;
  int slot;
  if (!free_slots_.empty()) {
    slot = free_slots_.back();
    free_slots_.pop_back();
  } else {
    slot = static_cast<int>(slot_idx_.size());
    slot_idx_.emplace_back();
    slot_val_.emplace_back();
  }
  compute_m(A, row, slot);
  const std::vector<int>& idx = slot_idx_[static_cast<size_t>(slot)];
  const std::vector<double>& val = slot_val_[static_cast<size_t>(slot)];
  double gii = 0.0;
  double* sc = scatter_.data();
  for (size_t e = 0; e < idx.size(); ++e) {
    sc[idx[e]] = val[e];
    gii += val[e] * val[e];
  }
  const int k = nw_;
  const size_t ld = static_cast<size_t>(cap_);
  double* g = gram_.data();
  for (int q = 0; q < k; ++q) {
    const int s = slot_[static_cast<size_t>(q)];
    const std::vector<int>& iq = slot_idx_[static_cast<size_t>(s)];
    const std::vector<double>& vq = slot_val_[static_cast<size_t>(s)];
    double d = 0.0;
    for (size_t e = 0; e < iq.size(); ++e) d += vq[e] * sc[iq[e]];
    g[q] = d;
  }
  for (size_t e = 0; e < idx.size(); ++e) sc[idx[e]] = 0.0;
  // l = R⁻¹ g (forward), the new row of R
  double* l = R_.data() + static_cast<size_t>(k) * ld;
  double l2 = 0.0;
  for (int i = 0; i < k; ++i) {
    const double* Ri = R_.data() + i * ld;
    l[i] = (g[i] - dot4(Ri, l, i)) / Ri[i];
    l2 += l[i] * l[i];
  }
  const double d2 = gii - l2;
  if (k < n_ && d2 > options_.dependence_tolerance * gii && gii > 0.0) {
    l[k] = std::sqrt(d2);
    w_row_[static_cast<size_t>(k)] = row;
    w_side_[static_cast<size_t>(k)] = side;
    slot_[static_cast<size_t>(k)] = slot;
    lam_[static_cast<size_t>(k)] = 0.0;
    const double bound = side > 0 ? hi[row] : lo[row];
    dvec_[static_cast<size_t>(k)] = bound - A.dot(row, x0_.data());
    in_w_[static_cast<size_t>(row)] = 1;
    nw_ = k + 1;
    ws_changed_ = true;
    return true;
  }
  free_slots_.push_back(slot);
  dependent = true;
  // p = R⁻ᵀ l
  double* p = pvec_.data();
  std::copy(l, l + k, p);
  solve_rt(R_.data(), ld, k, p);
  return false;
}

// Working-set row at position q leaves: its row of R is deleted and R made triangular again
// by Givens rotations of neighbouring columns.
void SparseQP::remove_at(int q) {
  const int k = nw_;
  const size_t ld = static_cast<size_t>(cap_);
  in_w_[static_cast<size_t>(w_row_[static_cast<size_t>(q)])] = 0;
  free_slots_.push_back(slot_[static_cast<size_t>(q)]);
  for (int i = q + 1; i < k; ++i) {
    std::copy(R_.data() + i * ld, R_.data() + i * ld + i + 1, R_.data() + (i - 1) * ld);
    w_row_[static_cast<size_t>(i) - 1] = w_row_[static_cast<size_t>(i)];
    w_side_[static_cast<size_t>(i) - 1] = w_side_[static_cast<size_t>(i)];
    slot_[static_cast<size_t>(i) - 1] = slot_[static_cast<size_t>(i)];
    lam_[static_cast<size_t>(i) - 1] = lam_[static_cast<size_t>(i)];
    dvec_[static_cast<size_t>(i) - 1] = dvec_[static_cast<size_t>(i)];
  }
  nw_ = k - 1;
  ws_changed_ = true;
  ++epoch_;  // the rows set aside as implied by the working set are reconsidered
  for (int j = q; j < nw_; ++j) {
    double* Rj = R_.data() + j * ld;
    const double a = Rj[j], b = Rj[j + 1];
    const double r = std::hypot(a, b);
    if (r == 0.0) continue;
    const double c = a / r, s = b / r;
    for (int i = j; i < nw_; ++i) {
      double* Ri = R_.data() + i * ld;
      const double xv = Ri[j], yv = Ri[j + 1];
      Ri[j] = c * xv + s * yv;
      Ri[j + 1] = -s * xv + c * yv;
    }
    Rj[j + 1] = 0.0;
  }
}

// ------------------------------------------------------------------ warm start by content

namespace {

inline unsigned long long mix_column(int c) {  // splitmix64 finalizer
  unsigned long long z = static_cast<unsigned long long>(c) + 0x9e3779b97f4a7c15ULL;
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// The cosine a warm-start row must reach with a held row of the last solve to stand for it,
// and the one above which the row at the held row's old index is taken without a search.
constexpr double kMatchCosine = 0.9;
constexpr double kSameCosine = 0.99;

}  // namespace

int SparseQP::match_entries(const SparseRows& A, int r, unsigned long long& h) {
  const int mc = options_.match_columns < 0 ? A.cols : options_.match_columns;
  const int e0 = A.start[static_cast<size_t>(r)], e1 = A.start[static_cast<size_t>(r) + 1];
  int k = 0;
  h = 0;
  for (int e = e0; e < e1; ++e) {
    const int c = A.index[static_cast<size_t>(e)];
    const double v = A.value[static_cast<size_t>(e)];
    if (c >= mc || v == 0.0) continue;
    // insertion by column (rows are usually sorted already: no moves)
    int j = k++;
    for (; j > 0 && midx_[static_cast<size_t>(j) - 1] > c; --j) {
      midx_[static_cast<size_t>(j)] = midx_[static_cast<size_t>(j) - 1];
      mval_[static_cast<size_t>(j)] = mval_[static_cast<size_t>(j) - 1];
    }
    midx_[static_cast<size_t>(j)] = c;
    mval_[static_cast<size_t>(j)] = v;
    h += mix_column(c);
  }
  return k;
}

// Cosine between remembered row q and the k entries in midx_/mval_ (0 when the patterns differ).
double SparseQP::held_cosine(int q, int k) const {
  const int o = ws_start_[static_cast<size_t>(q)];
  if (ws_start_[static_cast<size_t>(q) + 1] - o != k) return 0.0;
  double d = 0.0, s2 = 0.0;
  for (int j = 0; j < k; ++j) {
    if (ws_idx_[static_cast<size_t>(o + j)] != midx_[static_cast<size_t>(j)]) return 0.0;
    const double v = mval_[static_cast<size_t>(j)];
    d += ws_val_[static_cast<size_t>(o + j)] * v;
    s2 += v * v;
  }
  return s2 > 0.0 ? d / std::sqrt(s2) : 0.0;
}

// After a solve: the working set's rows by content, for the next solve's start.
void SparseQP::remember_working_set(const SparseRows& A) {
  grow(midx_, static_cast<size_t>(n_));
  grow(mval_, static_cast<size_t>(n_));
  grow(ws_start_, static_cast<size_t>(nw_) + 1);
  grow(ws_row_, static_cast<size_t>(nw_));
  grow(ws_side_, static_cast<size_t>(nw_));
  grow(ws_hash_, static_cast<size_t>(nw_));
  grow(ws_next_, static_cast<size_t>(nw_));
  unsigned buckets = 8;
  while (buckets < 2u * static_cast<unsigned>(nw_)) buckets *= 2;
  grow(ws_table_, buckets);
  ws_mask_ = buckets - 1;
  std::fill(ws_table_.begin(), ws_table_.begin() + buckets, -1);
  int cnt = 0, at = 0;
  ws_start_[0] = 0;
  for (int q = 0; q < nw_; ++q) {
    const int r = w_row_[static_cast<size_t>(q)];
    unsigned long long h;
    const int k = match_entries(A, r, h);
    double s2 = 0.0;
    for (int j = 0; j < k; ++j) s2 += mval_[static_cast<size_t>(j)] * mval_[static_cast<size_t>(j)];
    if (k == 0 || !(s2 > 0.0)) continue;
    const double inv = 1.0 / std::sqrt(s2);
    grow(ws_idx_, static_cast<size_t>(at + k));
    grow(ws_val_, static_cast<size_t>(at + k));
    for (int j = 0; j < k; ++j) {
      ws_idx_[static_cast<size_t>(at + j)] = midx_[static_cast<size_t>(j)];
      ws_val_[static_cast<size_t>(at + j)] = mval_[static_cast<size_t>(j)] * inv;
    }
    at += k;
    ws_row_[static_cast<size_t>(cnt)] = r;
    ws_side_[static_cast<size_t>(cnt)] = w_side_[static_cast<size_t>(q)];
    ws_hash_[static_cast<size_t>(cnt)] = h;
    const unsigned b = static_cast<unsigned>(h) & ws_mask_;
    ws_next_[static_cast<size_t>(cnt)] = ws_table_[b];
    ws_table_[b] = cnt;
    ws_start_[static_cast<size_t>(++cnt)] = at;
  }
  ws_count_ = cnt;
}

// Before a solve on other rows: each remembered row picks the row of A with the same pattern
// and the largest cosine (at least kMatchCosine; on a tie the row at its old index; the row
// at its old index outright when within kSameCosine), which joins the working set on the
// remembered side if that bound is finite.
void SparseQP::warm_from_content(const SparseRows& A, const double* lo, const double* hi) {
  if (ws_count_ == 0) return;
  const int m = A.rows(), cnt = ws_count_;
  grow(midx_, static_cast<size_t>(n_));
  grow(mval_, static_cast<size_t>(n_));
  grow(match_row_, static_cast<size_t>(cnt));
  grow(match_cos_, static_cast<size_t>(cnt));
  // first the row at the old index: the same row when its pattern is the same and its
  // direction within kSameCosine (rows kept in place); the others are looked up by pattern
  int left = 0;
  for (int q = 0; q < cnt; ++q) {
    const int r = ws_row_[static_cast<size_t>(q)];
    match_row_[static_cast<size_t>(q)] = -1;
    match_cos_[static_cast<size_t>(q)] = kMatchCosine;
    if (r < m && !(std::isinf(lo[r]) && std::isinf(hi[r]))) {
      unsigned long long h;
      const int k = match_entries(A, r, h);
      const double cs = k > 0 && h == ws_hash_[static_cast<size_t>(q)] ? held_cosine(q, k) : 0.0;
      if (cs >= kSameCosine) {
        match_row_[static_cast<size_t>(q)] = r;
        match_cos_[static_cast<size_t>(q)] = 2.0;  // settled
        continue;
      }
    }
    ++left;
  }
  // The search by pattern: a pass over the rows' column indices, and row comparisons within
  // a budget of a few per row, so that rows sharing one pattern (dense rows) cost about one
  // pass over A, not one per held row; past the budget the rows found so far are the start.
  const int mc = options_.match_columns < 0 ? A.cols : options_.match_columns;
  long budget = 4L * (static_cast<long>(m) + cnt);
  for (int r = 0; left > 0 && budget > 0 && r < m; ++r) {
    if (std::isinf(lo[r]) && std::isinf(hi[r])) continue;
    // the pattern's hash first (cheap); entries only when a remembered row has it
    unsigned long long h = 0;
    int k = 0;
    for (int e = A.start[static_cast<size_t>(r)]; e < A.start[static_cast<size_t>(r) + 1]; ++e) {
      const int c = A.index[static_cast<size_t>(e)];
      if (c < mc && A.value[static_cast<size_t>(e)] != 0.0) h += mix_column(c), ++k;
    }
    if (k == 0) continue;
    int q = ws_table_[static_cast<unsigned>(h) & ws_mask_];
    while (q >= 0 && ws_hash_[static_cast<size_t>(q)] != h) q = ws_next_[static_cast<size_t>(q)];
    if (q < 0) continue;
    match_entries(A, r, h);
    for (; q >= 0; q = ws_next_[static_cast<size_t>(q)]) {
      if (ws_hash_[static_cast<size_t>(q)] != h || match_cos_[static_cast<size_t>(q)] > 1.0) continue;
      --budget;
      const double cs = held_cosine(q, k);
      const double best = match_cos_[static_cast<size_t>(q)];
      if (cs > best || (cs == best && r == ws_row_[static_cast<size_t>(q)])) {
        match_cos_[static_cast<size_t>(q)] = cs;
        match_row_[static_cast<size_t>(q)] = r;
      }
    }
  }
  for (int q = 0; q < cnt; ++q) {
    const int r = match_row_[static_cast<size_t>(q)];
    if (r < 0 || in_w_[static_cast<size_t>(r)]) continue;
    const signed char s = ws_side_[static_cast<size_t>(q)];
    if (s > 0 ? !std::isfinite(hi[r]) : !std::isfinite(lo[r])) continue;
    bool dep;
    try_add(A, r, s, lo, hi, dep);
  }
}

bool SparseQP::solve(const SparseRows& A, const double* lo, const double* hi, const double* t, double* x,
                     SparseQPReport& rep) {
  const int n = n_, m = A.rows();
  rep.iterations = 0;
  rep.infeasible = false;
  rep.hit_cap = false;
  cap_ = n + 1;
  grow(R_, static_cast<size_t>(cap_) * cap_);
  for (auto* v : {&lam_, &mu_, &dvec_, &gram_, &pvec_}) grow(*v, static_cast<size_t>(cap_));
  grow(w_row_, static_cast<size_t>(cap_));
  grow(slot_, static_cast<size_t>(cap_));
  grow(w_side_, static_cast<size_t>(cap_));
  grow(x0_, static_cast<size_t>(n));
  grow(v_, static_cast<size_t>(n));
  grow(work_, static_cast<size_t>(n));
  if (scatter_.size() < static_cast<size_t>(n)) scatter_.assign(static_cast<size_t>(n), 0.0);
  if (bmark_.size() < static_cast<size_t>(std::max(nblocks_, 1))) bmark_.assign(static_cast<size_t>(std::max(nblocks_, 1)), -1);
  grow(in_w_, static_cast<size_t>(m));
  grow(implied_, static_cast<size_t>(m));
  ++epoch_;
  std::fill(in_w_.begin(), in_w_.begin() + m, 0);
  grow(rnorm_, static_cast<size_t>(m));
  grow(touched_, static_cast<size_t>(std::max(nblocks_, 1)));
  // the previous working set is kept (with its factor) when the rows are the last solve's
  const bool keep = same_rows_ && factor_valid_ && last_m_ == m;
  same_rows_ = false;
  ws_changed_ = false;
  if (!keep)  // the same rows keep their norms
    for (int r = 0; r < m; ++r) {
      double s2 = 0.0;
      for (int e = A.start[static_cast<size_t>(r)]; e < A.start[static_cast<size_t>(r) + 1]; ++e)
        s2 += A.value[static_cast<size_t>(e)] * A.value[static_cast<size_t>(e)];
      rnorm_[static_cast<size_t>(r)] = s2 > 0.0 ? 1.0 / std::sqrt(s2) : 0.0;
    }
  // x₀ = H⁻¹ Jᵀ t
  double* x0 = x0_.data();
  if (identity_) {
    std::copy(t, t + n, x0);
  } else {
    std::fill(x0, x0 + n, 0.0);
    for (int r = 0; r < J_.rows(); ++r) {
      const double tr = t[r];
      if (tr == 0.0) continue;
      for (int e = J_.start[static_cast<size_t>(r)]; e < J_.start[static_cast<size_t>(r) + 1]; ++e)
        x0[J_.index[static_cast<size_t>(e)]] += J_.value[static_cast<size_t>(e)] * tr;
    }
    solve_h(x0);
  }
  // the previous working set (its rows that still make sense), multipliers 0
  if (keep) {  // the same rows: keep the factor, new targets; rows whose side lost its bound leave
    for (int q = nw_ - 1; q >= 0; --q) {
      const int r = w_row_[static_cast<size_t>(q)];
      if (!std::isfinite(w_side_[static_cast<size_t>(q)] > 0 ? hi[r] : lo[r])) {
        in_w_[static_cast<size_t>(r)] = 1;
        remove_at(q);
      }
    }
    for (int q = 0; q < nw_; ++q) {
      const int r = w_row_[static_cast<size_t>(q)];
      in_w_[static_cast<size_t>(r)] = 1;
      lam_[static_cast<size_t>(q)] = 0.0;
      dvec_[static_cast<size_t>(q)] = (w_side_[static_cast<size_t>(q)] > 0 ? hi[r] : lo[r]) - A.dot(r, x0);
    }
  } else {
    for (int q = 0; q < nw_; ++q) free_slots_.push_back(slot_[static_cast<size_t>(q)]);
    nw_ = 0;
  }
  last_m_ = m;
  factor_valid_ = true;
  if (!keep) warm_from_content(A, lo, hi);
  const int cap = options_.max_iterations > 0 ? options_.max_iterations : 3 * (m + n) + 50;
  const double ftol = options_.feasibility_tolerance;
  bool optimal = false;
  int it = 0;
  for (; it < cap; ++it) {
    solve_gram(dvec_.data(), mu_.data());
    // λ* = −s μ*; the most negative
    int worst = -1;
    double lam_max = 0.0;
    for (int q = 0; q < nw_; ++q) lam_max = std::max(lam_max, std::abs(mu_[static_cast<size_t>(q)]));
    const double dtol = 1e-13 * std::max(1.0, lam_max);
    double amin = std::numeric_limits<double>::infinity();
    for (int q = 0; q < nw_; ++q) {
      const double ls = -w_side_[static_cast<size_t>(q)] * mu_[static_cast<size_t>(q)];
      if (ls < -dtol) {
        const double lq = std::max(lam_[static_cast<size_t>(q)], 0.0);
        const double a = lq / (lq - ls);
        if (a < amin) amin = a, worst = q;
      }
    }
    if (worst >= 0) {
      // step towards μ* until a multiplier reaches zero; that row leaves
      for (int q = 0; q < nw_; ++q) {
        const double ls = -w_side_[static_cast<size_t>(q)] * mu_[static_cast<size_t>(q)];
        lam_[static_cast<size_t>(q)] += amin * (ls - lam_[static_cast<size_t>(q)]);
      }
      remove_at(worst);
      continue;
    }
    for (int q = 0; q < nw_; ++q) lam_[static_cast<size_t>(q)] = -w_side_[static_cast<size_t>(q)] * mu_[static_cast<size_t>(q)];
    primal(x);
    // the most violated row outside the working set (violation relative to the row norm)
    int join = -1;
    signed char join_side = 0;
    double vmax = 0.0, join_viol = 0.0;
    for (int r = 0; r < m; ++r) {
      if (in_w_[static_cast<size_t>(r)] || implied_[static_cast<size_t>(r)] == epoch_) continue;
      const double lr = lo[r], hr = hi[r];
      if (std::isinf(lr) && std::isinf(hr)) continue;
      const double v = A.dot(r, x);
      double viol = 0.0;
      signed char side = 0;
      if (v > hr + ftol * std::max(1.0, std::abs(hr))) viol = v - hr, side = 1;
      else if (v < lr - ftol * std::max(1.0, std::abs(lr))) viol = lr - v, side = -1;
      if (side == 0) continue;
      const double rel = rnorm_[static_cast<size_t>(r)] > 0.0 ? viol * rnorm_[static_cast<size_t>(r)]
                                                               : std::numeric_limits<double>::infinity();
      if (rel > vmax) vmax = rel, join = r, join_side = side, join_viol = viol;
    }
    if (join < 0) {
      optimal = true;
      ++it;
      break;
    }
    bool dep;
    if (try_add(A, join, join_side, lo, hi, dep)) continue;
    // Dependent on the working set: n_join = Σ ρ_q n_q with ρ_q = p_q s_join s_q. Raising the
    // joining row's multiplier by τ and lowering λ_q by τ ρ_q keeps x; the first λ_q to reach
    // zero leaves. When no ρ_q > 0, the bounds have no common point (Farkas).
    double pmax = 0.0;
    for (int q = 0; q < nw_; ++q) pmax = std::max(pmax, std::abs(pvec_[static_cast<size_t>(q)]));
    const double ptol = 1e-11 * std::max(1.0, pmax);
    int leave = -1;
    double tau = std::numeric_limits<double>::infinity();
    for (int q = 0; q < nw_; ++q) {
      const double rho = pvec_[static_cast<size_t>(q)] * join_side * w_side_[static_cast<size_t>(q)];
      if (rho > ptol) {
        const double tq = std::max(lam_[static_cast<size_t>(q)], 0.0) / rho;
        if (tq < tau) tau = tq, leave = q;
      }
    }
    if (leave < 0) {
      // Farkas: n_join = Σ ρ_q n_q with every ρ_q ≤ 0 gives n_join x ≤ Σ ρ_q b_q on the working
      // set's rows, so the row's bound is out of reach by the gap b_join − Σ ρ_q b_q, which is
      // its violation here (the working set is tight). Each held row is known to the
      // feasibility tolerance of its bound, so the combination only to Σ |ρ_q| × theirs: a gap
      // within that is round-off (the rows meet on a face, e.g. rows fixed at the values of a
      // common point), the row is implied by the working set and set aside until a row leaves.
      double slack_tol = ftol * std::max(1.0, std::abs(join_side > 0 ? hi[join] : lo[join]));
      for (int q = 0; q < nw_; ++q) {
        const int r = w_row_[static_cast<size_t>(q)];
        const double b = w_side_[static_cast<size_t>(q)] > 0 ? hi[r] : lo[r];
        slack_tol += ftol * std::abs(pvec_[static_cast<size_t>(q)]) * std::max(1.0, std::abs(b));
      }
      if (join_viol <= slack_tol) {
        implied_[static_cast<size_t>(join)] = epoch_;
        continue;
      }
      rep.infeasible = true;
      ++it;
      break;
    }
    for (int q = 0; q < nw_; ++q) {
      const double rho = pvec_[static_cast<size_t>(q)] * join_side * w_side_[static_cast<size_t>(q)];
      lam_[static_cast<size_t>(q)] -= tau * rho;
    }
    lam_[static_cast<size_t>(leave)] = 0.0;
    remove_at(leave);
    if (try_add(A, join, join_side, lo, hi, dep)) lam_[static_cast<size_t>(nw_) - 1] = tau;
  }
  if (!optimal) {
    rep.hit_cap = !rep.infeasible;
    primal(x);
  }
  rep.iterations = it;
  rep.rows.assign(w_row_.begin(), w_row_.begin() + nw_);
  rep.sides.assign(w_side_.begin(), w_side_.begin() + nw_);
  rep.multipliers.assign(lam_.begin(), lam_.begin() + nw_);
  // by content, for a later solve on other rows; unchanged when the rows and the working set
  // are those it was taken from
  if (!keep || ws_changed_) remember_working_set(A);
  return optimal;
}

}  // namespace teamstack
