// Sparse LDLᵀ (sparse_ldlt.hpp): minimum external degree on the quotient graph of cliques, the
// elimination tree and column counts, an up-looking numeric factorization, triangular solves.
#include "sparse_ldlt.hpp"

#include <algorithm>
#include <cmath>

#include "workspace.hpp"

namespace teamstack {
namespace detail {

namespace {
inline std::size_t U(int i) { return static_cast<std::size_t>(i); }

// x ← L⁻ᵀ D⁻¹ L⁻¹ x on the elimination positions at(0), …, at(count − 1) (in elimination order,
// closed under the elimination tree's parents: a whole tree, or every position), x in
// elimination order; a dropped pivot (D = 0) gives 0.
template <class At>
void sweeps(const std::vector<int>& Lp, const std::vector<int>& Li, const std::vector<double>& Lx,
            const std::vector<double>& D, int count, At at, double* x) {
  for (int q = 0; q < count; ++q) {
    const int j = at(q);
    const double xj = x[j];
    if (xj != 0.0)
      for (int p = Lp[U(j)]; p < Lp[U(j) + 1]; ++p) x[Li[U(p)]] -= Lx[U(p)] * xj;
  }
  for (int q = 0; q < count; ++q) {
    const int j = at(q);
    x[j] = D[U(j)] != 0.0 ? x[j] / D[U(j)] : 0.0;
  }
  for (int q = count; q-- > 0;) {
    const int j = at(q);
    double s = x[j];
    for (int p = Lp[U(j)]; p < Lp[U(j) + 1]; ++p) s -= Lx[U(p)] * x[Li[U(p)]];
    x[j] = s;
  }
}
}  // namespace

// ---- ordering ------------------------------------------------------------------------------

void SparseLDLT::minimum_degree(int n, int ncliques, const int* start, const int* idx, int* order) {
  if (n <= 0) return;
  const auto nu = U(n), ne = U(ncliques) + nu;  // elements: the cliques, then one per variable
  grow(el_start_, ne);
  grow(el_len_, ne);
  grow(live_el_, ne);
  grow(group_, ne);
  grow(outside_, ne);
  grow(outside_tag_, ne);
  std::fill(group_.begin(), group_.begin() + static_cast<std::ptrdiff_t>(ne), 0);
  std::fill(outside_tag_.begin(), outside_tag_.begin() + static_cast<std::ptrdiff_t>(ne), -1);
  grow(ve_start_, nu + 1);
  grow(ve_len_, nu);
  grow(deg_, nu);
  grow(head_, nu);
  grow(next_, nu);
  grow(prev_, nu);
  grow(mark_, nu);
  grow(done_, nu);
  std::fill(mark_.begin(), mark_.begin() + n, -1);
  std::fill(ve_len_.begin(), ve_len_.begin() + n, 0);
  int tag = 0;
  // the cliques into the arena, each index once per clique; count the elements per variable
  std::size_t top = 0;
  const auto total = U(start[ncliques] - start[0]);
  grow(arena_, total + nu);
  for (int c = 0; c < ncliques; ++c) {
    ++tag;
    el_start_[U(c)] = static_cast<int>(top);
    for (int t = start[c]; t < start[c + 1]; ++t) {
      const int v = idx[t];
      if (mark_[U(v)] == tag) continue;
      mark_[U(v)] = tag;
      arena_[top++] = v;
      ++ve_len_[U(v)];
    }
    el_len_[U(c)] = static_cast<int>(top) - el_start_[U(c)];
    live_el_[U(c)] = 1;
  }
  ve_start_[0] = 0;
  for (std::size_t i = 0; i < nu; ++i) ve_start_[i + 1] = ve_start_[i] + ve_len_[i];
  grow(ve_, U(ve_start_[nu]));
  std::fill(ve_len_.begin(), ve_len_.begin() + n, 0);
  for (int c = 0; c < ncliques; ++c)
    for (int t = el_start_[U(c)]; t < el_start_[U(c)] + el_len_[U(c)]; ++t) {
      const auto v = U(arena_[U(t)]);
      ve_[U(ve_start_[v] + ve_len_[v]++)] = c;
    }
  // degree buckets (doubly linked, new entries at the head)
  std::fill(head_.begin(), head_.begin() + n, -1);
  std::fill(done_.begin(), done_.begin() + n, 0);
  int mindeg = n;
  auto insert = [&](int i) {
    const int d = deg_[U(i)];
    prev_[U(i)] = -1;
    next_[U(i)] = head_[U(d)];
    if (head_[U(d)] >= 0) prev_[U(head_[U(d)])] = i;
    head_[U(d)] = i;
    mindeg = std::min(mindeg, d);
  };
  auto remove = [&](int i) {
    const int d = deg_[U(i)];
    if (prev_[U(i)] >= 0) next_[U(prev_[U(i)])] = next_[U(i)];
    else head_[U(d)] = next_[U(i)];
    if (next_[U(i)] >= 0) prev_[U(next_[U(i)])] = prev_[U(i)];
  };
  // external degree: the variables i reaches through its elements, less those with the same
  // elements as i (indistinguishable from i: they are eliminated with it at no extra fill)
  auto same = [&](std::size_t v, std::size_t i) {
    if (ve_len_[v] != ve_len_[i]) return false;
    for (int a = ve_start_[v]; a < ve_start_[v] + ve_len_[v]; ++a) {
      bool found = false;
      for (int b = ve_start_[i]; b < ve_start_[i] + ve_len_[i] && !found; ++b) found = ve_[U(a)] == ve_[U(b)];
      if (!found) return false;
    }
    return true;
  };
  auto degree = [&](int iv) {
    const auto i = U(iv);
    const int ti = ++tag;
    mark_[i] = ti;
    int d = 0;
    for (int q = ve_start_[i]; q < ve_start_[i] + ve_len_[i]; ++q) {
      const auto e = U(ve_[U(q)]);
      for (int t = el_start_[e]; t < el_start_[e] + el_len_[e]; ++t) {
        const auto v = U(arena_[U(t)]);
        if (mark_[v] == ti) continue;
        mark_[v] = ti;
        if (!same(v, i)) ++d;
      }
    }
    return d;
  };
  for (int i = 0; i < n; ++i) {  // ties: the last inserted first (here: the highest index)
    deg_[U(i)] = degree(i);
    insert(i);
  }
  for (int k = 0; k < n; ++k) {
    while (head_[U(mindeg)] < 0) ++mindeg;
    const int p = head_[U(mindeg)];
    remove(p);
    order[k] = p;
    done_[U(p)] = 1;
    // the new element L_p: the union of p's elements, less p; those elements are absorbed
    std::size_t need = 0;
    for (int q = ve_start_[U(p)]; q < ve_start_[U(p)] + ve_len_[U(p)]; ++q) need += U(el_len_[U(ve_[U(q)])]);
    if (arena_.size() < top + need) arena_.resize(std::max(2 * arena_.size(), top + need));
    const int ep = ncliques + p, lp0 = static_cast<int>(top);
    const int tagp = ++tag;
    mark_[U(p)] = tagp;
    for (int q = ve_start_[U(p)]; q < ve_start_[U(p)] + ve_len_[U(p)]; ++q) {
      const auto e = U(ve_[U(q)]);
      for (int t = el_start_[e]; t < el_start_[e] + el_len_[e]; ++t) {
        const int v = arena_[U(t)];
        if (mark_[U(v)] != tagp) mark_[U(v)] = tagp, arena_[top++] = v;
      }
      live_el_[e] = 0;
    }
    el_start_[U(ep)] = lp0;
    el_len_[U(ep)] = static_cast<int>(top) - lp0;
    live_el_[U(ep)] = 1;
    const int lp = el_len_[U(ep)];
    // each member of L_p: its absorbed elements replaced by p's (at least one was p's), then
    // its external degree
    for (int t = lp0; t < lp0 + lp; ++t) {
      const int i = arena_[U(t)];
      remove(i);
      const int s = ve_start_[U(i)];
      int w = s;
      for (int q = s; q < s + ve_len_[U(i)]; ++q)
        if (live_el_[U(ve_[U(q)])]) ve_[U(w++)] = ve_[U(q)];
      ve_[U(w++)] = ep;
      ve_len_[U(i)] = w - s;
    }
    // a member with one or two elements (p's and e): the members of L_p outside its group of
    // indistinguishable ones (those with the same e), plus |L_e \ L_p| (computed once per e);
    // with more elements, the full count
    for (int t = lp0; t < lp0 + lp; ++t) {
      const int i = arena_[U(t)];
      const int len = ve_len_[U(i)];
      const int key = len == 1 ? ep : len == 2 ? ve_[U(ve_start_[U(i)])] : -1;
      if (key >= 0) ++group_[U(key)];
      if (key >= 0 && key != ep && outside_tag_[U(key)] != tagp) {
        outside_tag_[U(key)] = tagp;
        int c = 0;
        for (int u = el_start_[U(key)]; u < el_start_[U(key)] + el_len_[U(key)]; ++u) c += mark_[U(arena_[U(u)])] != tagp;
        outside_[U(key)] = c;
      }
    }
    for (int t = lp0; t < lp0 + lp; ++t) {
      const int i = arena_[U(t)];
      const int len = ve_len_[U(i)];
      const int key = len == 1 ? ep : len == 2 ? ve_[U(ve_start_[U(i)])] : -1;
      int d;
      if (key < 0) d = -1;  // below, after the marks of L_p are no longer needed
      else d = lp - group_[U(key)] + (key == ep ? 0 : outside_[U(key)]);
      deg_[U(i)] = d;
    }
    for (int t = lp0 + lp - 1; t >= lp0; --t) {  // reversed: ties go to L_p's first members
      const int i = arena_[U(t)];
      const int len = ve_len_[U(i)];
      const int key = len == 1 ? ep : len == 2 ? ve_[U(ve_start_[U(i)])] : -1;
      if (key >= 0) group_[U(key)] = 0;
      if (deg_[U(i)] < 0) deg_[U(i)] = degree(i);
      insert(i);
    }
  }
}

// ---- factorization --------------------------------------------------------------------------

bool SparseLDLT::factor(int n, const Eigen::Triplet<double>* entries, std::size_t count, const int* pos,
                        double drop_tol, bool signed_pivots) {
  n_ = 0;
  dropped_ = 0;
  if (n < 0) return false;
  const auto nu = U(n);
  grow(Ap_, nu + 1);
  grow(Lp_, nu + 1);
  grow(parent_, nu);
  grow(cnt_, nu);
  grow(flag_, nu);
  grow(stack_, nu);
  grow(pos_, nu);
  grow(D_, nu);
  grow(y_, nu);
  grow(x_, nu);
  grow(Ai_, count);
  grow(Ax_, count);
  Lp_[0] = 0;
  if (n == 0) return true;
  std::copy(pos, pos + n, pos_.begin());
  // A's upper triangle by columns in elimination coordinates (counting sort, repeats kept)
  std::fill(Ap_.begin(), Ap_.begin() + n + 1, 0);
  std::fill(y_.begin(), y_.begin() + n, 0.0);
  for (std::size_t e = 0; e < count; ++e) {
    const int a = pos[entries[e].row()], b = pos[entries[e].col()];
    ++Ap_[U(std::max(a, b)) + 1];
    if (a == b) y_[U(a)] += entries[e].value();
  }
  double maxdiag = 0.0;
  for (std::size_t k = 0; k < nu; ++k) maxdiag = std::max(maxdiag, std::abs(y_[k]));
  if (!(maxdiag > 0.0) || !std::isfinite(maxdiag)) return false;
  for (std::size_t k = 0; k < nu; ++k) Ap_[k + 1] += Ap_[k];
  std::copy(Ap_.begin(), Ap_.begin() + n, cnt_.begin());  // fill pointers
  for (std::size_t e = 0; e < count; ++e) {
    const int a = pos[entries[e].row()], b = pos[entries[e].col()];
    const auto q = U(cnt_[U(std::max(a, b))]++);
    Ai_[q] = std::min(a, b);
    Ax_[q] = entries[e].value();
  }
  // symbolic: the elimination tree and the column counts of L, row by row (the nonzeros of row
  // k of L are the nodes on the tree paths from A's entries (i, k), i < k, up to k)
  for (int k = 0; k < n; ++k) {
    parent_[U(k)] = -1;
    flag_[U(k)] = k;
    cnt_[U(k)] = 0;
    for (int q = Ap_[U(k)]; q < Ap_[U(k) + 1]; ++q)
      for (int i = Ai_[U(q)]; flag_[U(i)] != k; i = parent_[U(i)]) {
        if (parent_[U(i)] < 0) parent_[U(i)] = k;
        ++cnt_[U(i)];
        flag_[U(i)] = k;
      }
  }
  for (std::size_t k = 0; k < nu; ++k) Lp_[k + 1] = Lp_[k] + cnt_[k];
  grow(Li_, U(Lp_[nu]));
  grow(Lx_, U(Lp_[nu]));
  // numeric, up-looking: row k of L from the sparse triangular solve L_{0:k,0:k} D y = A_{0:k,k}
  std::fill(y_.begin(), y_.begin() + n, 0.0);
  const double drop = drop_tol * maxdiag;
  for (int k = 0; k < n; ++k) {
    int top = n;
    flag_[U(k)] = k;
    cnt_[U(k)] = 0;
    for (int q = Ap_[U(k)]; q < Ap_[U(k) + 1]; ++q) {
      int i = Ai_[U(q)];
      y_[U(i)] += Ax_[U(q)];
      int len = 0;
      for (; flag_[U(i)] != k; i = parent_[U(i)]) {
        stack_[U(len++)] = i;
        flag_[U(i)] = k;
      }
      while (len > 0) stack_[U(--top)] = stack_[U(--len)];
    }
    double d = y_[U(k)];
    y_[U(k)] = 0.0;
    for (int t = top; t < n; ++t) {
      const int i = stack_[U(t)];
      const double yi = y_[U(i)];
      y_[U(i)] = 0.0;
      if (D_[U(i)] == 0.0) continue;  // a dropped pivot: row i is out of the matrix
      const int p0 = Lp_[U(i)], p1 = p0 + cnt_[U(i)];
      for (int p = p0; p < p1; ++p) y_[U(Li_[U(p)])] -= Lx_[U(p)] * yi;
      const double l = yi / D_[U(i)];
      d -= l * yi;
      Li_[U(p1)] = k;
      Lx_[U(p1)] = l;
      ++cnt_[U(i)];
    }
    if (!((signed_pivots ? std::abs(d) : d) > drop) || !std::isfinite(d)) {
      d = 0.0;
      ++dropped_;
    }
    D_[U(k)] = d;
  }
  // compact the columns (dropped rows leave gaps) so that Lp_ gives the stored nonzeros
  int w = 0;
  for (int k = 0; k < n; ++k) {
    const int p0 = Lp_[U(k)], c = cnt_[U(k)];
    Lp_[U(k)] = w;
    for (int p = p0; p < p0 + c; ++p, ++w) {
      Li_[U(w)] = Li_[U(p)];
      Lx_[U(w)] = Lx_[U(p)];
    }
  }
  Lp_[nu] = w;
  n_ = n;
  forest_ = false;  // built by the first solve_local
  return true;
}

// The elimination forest's trees (parent_[k] > k, so a root is known before its nodes).
void SparseLDLT::build_forest() {
  const int n = n_;
  const auto nu = U(n);
  grow(root_, nu);
  grow(tstart_, nu + 1);
  grow(tnode_, nu);
  grow(iperm_, nu);
  grow(troot_, nu);
  if (tmark_.size() < nu) tmark_.assign(nu, 0), tstamp_ = 0;
  for (int k = n - 1; k >= 0; --k) root_[U(k)] = parent_[U(k)] < 0 ? k : root_[U(parent_[U(k)])];
  std::fill(tstart_.begin(), tstart_.begin() + n + 1, 0);
  for (int k = 0; k < n; ++k) ++tstart_[U(root_[U(k)]) + 1];
  for (std::size_t k = 0; k < nu; ++k) tstart_[k + 1] += tstart_[k];
  std::copy(tstart_.begin(), tstart_.begin() + n, cnt_.begin());
  for (int k = 0; k < n; ++k) tnode_[U(cnt_[U(root_[U(k)])]++)] = k;
  for (int i = 0; i < n; ++i) iperm_[U(pos_[U(i)])] = i;
  forest_ = true;
}

void SparseLDLT::solve_local(const double* rhs, double* out) {
  const int n = n_;
  if (!forest_) build_forest();
  if (++tstamp_ == 0) {  // the stamp wrapped: clear the marks
    std::fill(tmark_.begin(), tmark_.end(), 0);
    tstamp_ = 1;
  }
  int trees = 0, nodes = 0;
  for (int i = 0; i < n; ++i)
    if (rhs[i] != 0.0) {
      const int r = root_[U(pos_[U(i)])];
      if (tmark_[U(r)] == tstamp_) continue;
      tmark_[U(r)] = tstamp_;
      troot_[U(trees++)] = r;
      nodes += tstart_[U(r) + 1] - tstart_[U(r)];
      if (2 * nodes > n) break;  // the full solve
    }
  if (2 * nodes > n) {
    solve(rhs, out);
    return;
  }
  double* x = x_.data();
  for (int t = 0; t < trees; ++t) {  // the trees are independent: each solved on its own
    const int* b = tnode_.data() + tstart_[U(troot_[U(t)])];
    const int* e = tnode_.data() + tstart_[U(troot_[U(t)]) + 1];
    for (const int* k = b; k < e; ++k) x[*k] = rhs[iperm_[U(*k)]];
    sweeps(Lp_, Li_, Lx_, D_, static_cast<int>(e - b), [b](int q) { return b[q]; }, x);
  }
  if (out != rhs) std::fill(out, out + n, 0.0);  // in place, rhs is 0 outside the trees already
  for (int t = 0; t < trees; ++t)
    for (int q = tstart_[U(troot_[U(t)])]; q < tstart_[U(troot_[U(t)]) + 1]; ++q) {
      const int k = tnode_[U(q)];
      out[iperm_[U(k)]] = x[k];
    }
}

void SparseLDLT::solve(const double* rhs, double* out) const {
  const int n = n_;
  double* x = x_.data();
  for (int i = 0; i < n; ++i) x[pos_[U(i)]] = rhs[i];
  sweeps(Lp_, Li_, Lx_, D_, n, [](int q) { return q; }, x);
  for (int i = 0; i < n; ++i) out[i] = x[pos_[U(i)]];
}

}  // namespace detail
}  // namespace teamstack
