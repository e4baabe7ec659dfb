// The controller's block QP (block_qp.hpp): dual active set, sparse LDLᵀ of a base working
// set with Schur-complement updates for the rows that join and leave.
//
// Notation. Rows i with g_iᵀx + μ_i λ_i ≥ c_i (μ_i = 0: hard), w_i = H⁻¹g_i (4 numbers: the
// two robots), M_ij = g_iᵀw_j + μ_i [i = j], d_i = c_i − g_iᵀv. With λ ≥ 0 the primal point is
// x = v + Σ λ_i w_i and the slack of row i is s_i = g_iᵀx + μ_i λ_i − c_i = (Mλ − d)_i, the
// gradient of the dual objective ½λᵀMλ − dᵀλ.
// The working set P holds the rows with λ > 0; its subproblem is M_PP z = d_P.
//
// Base and updates. K = M_BB is factored (sparse LDLᵀ, ordered by AMD once per solve and in
// that rank order afterwards) for a base set B. The working set P = B − R + A (A: rows that
// joined, R: base rows that left) is solved through the bordered system
//   [K   M_BA  E_R] [z_B]   [d_B]
//   [M_AB M_AA  0 ] [z_A] = [d_A]      (E_R: the columns of the identity at R; z_R = 0)
//   [E_Rᵀ 0     0 ] [y  ]   [ 0 ]
// with the dense Schur complement S = [M_AA 0; 0 0] − [M_BA E_R]ᵀ K⁻¹ [M_BA E_R] of size
// |A| + |R|: each joined or left row costs one solve with K (its column K⁻¹[M_BA E_R], cached
// while the base stays), and S is gathered from the cached products. When |A| + |R| passes a
// bound (or S is singular), P becomes the new base.
#include "block_qp.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

namespace teamstack {
namespace detail {

namespace {
constexpr int kPool = 32;          // cached update columns per base
constexpr int kMaxUpdates = 16;    // joined plus left rows on one base
static_assert(kMaxUpdates <= BlockQPSolver::kSchurMax, "the Schur complement's storage");
constexpr int kMaxTests = 4;       // violated rows tested per round (joins and exchanges)
constexpr int kMaxExchanges = kMaxTests, kMaxJoins = kMaxTests;
constexpr size_t kSorted = 64;     // violated rows put in order per round
constexpr int kTested = 16;        // K⁻¹ columns of tested rows kept for their update slots
constexpr double kRefill = 2.0;    // L's fill per row above this × the last fresh order's: reorder
inline size_t U(int i) { return static_cast<size_t>(i); }
}  // namespace

BaseObserver base_observer = nullptr;

void BlockQP::clear(int nrobots) {
  robots = nrobots;
  H.assign(3 * static_cast<size_t>(nrobots), 0.0);
  v.assign(2 * static_cast<size_t>(nrobots), 0.0);
  ra.clear();
  rb.clear();
  g.clear();
  c.clear();
  mu.clear();
  key.clear();
}

void BlockQP::add(int a, double ax, double ay, int b, double bx, double by, double bound, std::uint64_t k) {
  ra.push_back(a);
  rb.push_back(b);
  g.push_back(ax);
  g.push_back(ay);
  g.push_back(b >= 0 ? bx : 0.0);
  g.push_back(b >= 0 ? by : 0.0);
  c.push_back(bound);
  mu.push_back(0.0);
  key.push_back(k);
}

// M_ij = g_iᵀ H⁻¹ g_j + μ_i [i = j] (nonzero only when rows i and j share a robot).
double BlockQPSolver::cross(const BlockQP& p, size_t i, size_t j) const {
  double m = i == j ? p.mu[i] : 0.0;
  const int ri[2] = {p.ra[i], p.rb[i]}, rj[2] = {p.ra[j], p.rb[j]};
  for (int a = 0; a < 2; ++a)
    for (int b = 0; b < 2; ++b)
      if (ri[a] >= 0 && ri[a] == rj[b]) {
        const double* gi = p.g.data() + 4 * i + 2 * a;
        const double* wj = w_.data() + 4 * j + 2 * b;
        m += gi[0] * wj[0] + gi[1] * wj[1];
      }
  return m;
}

void BlockQPSolver::add_row(const BlockQP& p, double* x, size_t i, double delta) const {
  const double* wi = w_.data() + 4 * i;
  x[2 * p.ra[i]] += delta * wi[0];
  x[2 * p.ra[i] + 1] += delta * wi[1];
  if (p.rb[i] >= 0) {
    x[2 * p.rb[i]] += delta * wi[2];
    x[2 * p.rb[i] + 1] += delta * wi[3];
  }
}

double BlockQPSolver::slack_of(const BlockQP& p, const double* x, size_t i, double& scale) const {
  const double* gi = p.g.data() + 4 * i;
  const int a = p.ra[i], b = p.rb[i];
  double s = gi[0] * x[2 * a] + gi[1] * x[2 * a + 1];
  scale = std::abs(p.c[i]) + std::abs(gi[0] * x[2 * a]) + std::abs(gi[1] * x[2 * a + 1]);
  if (b >= 0) {
    s += gi[2] * x[2 * b] + gi[3] * x[2 * b + 1];
    scale += std::abs(gi[2] * x[2 * b]) + std::abs(gi[3] * x[2 * b + 1]);
  }
  if (p.mu[i] > 0.0) {  // a soft row's slack w_i = μ_i λ_i
    const double wi = p.mu[i] * lam_[i];
    s += wi;
    scale += std::abs(wi);
  }
  return s - p.c[i];
}

inline double BlockQPSolver::slack(const BlockQP& p, const double* x, size_t i) const {
  double s = p.dot(i, x);
  if (p.mu[i] > 0.0) s += p.mu[i] * lam_[i];  // a soft row's slack w_i = μ_i λ_i
  return s - p.c[i];
}

// s_i < −tol (1 + scale_i): the scale (|c_i| and the row's terms at x) only for a negative slack.
// pres: the largest relative slack of the rows of P (their round-off). A hard row counts when its
// violation exceeds 10 pres and 1e-12: a row that duplicates one of P, or depends on P's rows, is
// not "violated" by round-off. A soft row (μ_i > 0) is never dependent on P (M + diag(μ)), so it
// counts above 10 pres alone: its slack w_i = μ_i λ_i is then resolved to round-off, not left up
// to 1e-12 of its scale, which a least-violation level's certificate would count as violation
// (N = 1000 dense disc of bench/bench_crowd.py, step 915: 267 pair rows left so, the proximal
// steps stalled at a relative stationarity of 1e-12).
inline bool BlockQPSolver::violated(const BlockQP& p, const double* x, size_t i, double pres, double& s) const {
  if (!(slack(p, x, i) < 0.0)) return false;
  double scale = 0.0;
  s = slack_of(p, x, i, scale);
  const double tol = p.mu[i] > 0.0 ? 10.0 * pres : std::max(1e-12, 10.0 * pres);
  return s < -tol * (1.0 + scale);
}

void BlockQPSolver::primal(const BlockQP& p, double* x) const {
  std::copy(p.v.begin(), p.v.end(), x);
  for (int i : P_) add_row(p, x, U(i), lam_[U(i)]);
}

// ---- base factorization -------------------------------------------------------------------

// B = P_: K = M_BB factored (sparse_ldlt.hpp: grown once, no allocation when warm). False when
// K is singular (dep_: the rows with a pivot at most 1e-12 of the largest, in P's order) or
// the factorization fails.
bool BlockQPSolver::factor_base(const BlockQP& p) {
  ++factorizations_;
  ++base_id_;
  have_base_ = false;
  dep_.clear();
  for (int r : base_rows_) basepos_[U(r)] = -1;
  for (int s = 0; s < slots_; ++s)  // the cached columns belong to the old base
    if (slot_row_[U(s)] >= 0) slot_join_[U(slot_row_[U(s)])] = -1;
  slots_ = 0;
  A_.clear();
  R_.clear();
  nupd_ = 0;
  base_rows_.assign(P_.begin(), P_.end());
  const int np = static_cast<int>(P_.size());
  nb_ = np;
  for (int k = 0; k < np; ++k) basepos_[U(P_[U(k)])] = k;
  slot_left_.assign(U(np), -1);
  left_.assign(U(np), 0);
  const int nr = p.robots;
  // rows of B per robot (counting sort); entry: 2 * (base position) + side (0: ra, 1: rb)
  bucket_start_.assign(U(nr) + 1, 0);
  for (int i : P_) {
    ++bucket_start_[U(p.ra[U(i)]) + 1];
    if (p.rb[U(i)] >= 0) ++bucket_start_[U(p.rb[U(i)]) + 1];
  }
  for (int r = 0; r < nr; ++r) bucket_start_[U(r) + 1] += bucket_start_[U(r)];
  bucket_.resize(U(bucket_start_[U(nr)]));
  pos_.assign(bucket_start_.begin(), bucket_start_.end() - 1);
  for (int k = 0; k < np; ++k) {
    const auto i = U(P_[U(k)]);
    bucket_[U(pos_[U(p.ra[i])]++)] = 2 * k;
    if (p.rb[i] >= 0) bucket_[U(pos_[U(p.rb[i])]++)] = 2 * k + 1;
  }
  u0_.assign(U(np), 0.0);
  if (np == 0) {
    have_base_ = true;
    return true;
  }
  trip_.clear();
  for (int r = 0; r < nr; ++r) {
    const int b0 = bucket_start_[U(r)], b1 = bucket_start_[U(r) + 1];
    for (int u = b0; u < b1; ++u) {
      const int eu = bucket_[U(u)], ku = eu / 2, su = eu % 2;
      const double* gu = p.g.data() + 4 * U(P_[U(ku)]) + 2 * su;
      for (int t = b0; t < b1; ++t) {
        const int et = bucket_[U(t)], kt = et / 2, st = et % 2;
        if (kt > ku) continue;  // lower triangle
        const double* wt = w_.data() + 4 * U(P_[U(kt)]) + 2 * st;
        trip_.emplace_back(ku, kt, gu[0] * wt[0] + gu[1] * wt[1]);
      }
    }
  }
  for (int k = 0; k < np; ++k)  // soft rows: M + diag(μ)
    if (p.mu[U(P_[U(k)])] > 0.0) trip_.emplace_back(k, k, p.mu[U(P_[U(k)])]);
  // Ordering: minimum degree on the first base of this solve (the pattern of M_BB is the union
  // of one clique per robot, its rows: the buckets), kept as a rank per row; later bases factor
  // in rank order (rows new since then last), so the ordering is not recomputed. Rows new since
  // the ranking come last in no fill-reducing order: when many rows joined (a jam whose working
  // set moves far from the solve's first base), L fills in (hundreds of thousands of entries
  // for 2,000 rows). A factor whose L has more than kRefill times the fill per row of the last
  // fresh order (plus one per row) makes the next base take a fresh minimum degree.
  ord_.resize(U(np));
  const bool fresh_order = !rank_valid_;
  if (!rank_valid_ || base_observer) {
    bucket_rows_.resize(bucket_.size());
    for (size_t u = 0; u < bucket_.size(); ++u) bucket_rows_[u] = bucket_[u] / 2;
  }
  if (!rank_valid_) {
    ++orderings_;
    order_tmp_.resize(U(np));
    ldl_.minimum_degree(np, nr, bucket_start_.data(), bucket_rows_.data(), order_tmp_.data());
    for (int k = 0; k < np; ++k) {
      ord_[U(order_tmp_[U(k)])] = k;
      rank_[U(P_[U(order_tmp_[U(k)])])] = k;
    }
    nranked_ = np;
    rank_valid_ = true;
  } else {
    // the ranked rows (distinct ranks below nranked_) in rank order, then the rest in P's order
    order_tmp_.assign(U(nranked_), -1);
    for (int u = 0; u < np; ++u) {
      const int r = rank_[U(P_[U(u)])];
      if (r < nranked_) order_tmp_[U(r)] = u;
    }
    int k = 0;
    for (int r = 0; r < nranked_; ++r)
      if (order_tmp_[U(r)] >= 0) ord_[U(order_tmp_[U(r)])] = k++;
    for (int u = 0; u < np; ++u)
      if (rank_[U(P_[U(u)])] >= nranked_) ord_[U(u)] = k++;
  }
  if (base_observer)
    base_observer(np, trip_.data(), trip_.size(), nr, bucket_start_.data(), bucket_rows_.data(), ord_.data(), P_.data(),
                  fresh_order);
  // a pivot at round-off level (at most 1e-14 of the largest diagonal entry) is dropped, the
  // later rows see that row removed; dropped or not, a pivot at most 1e-12 of the largest marks
  // a dependent row
  if (!ldl_.factor(np, trip_.data(), trip_.size(), ord_.data())) return false;
  if (fresh_order) {
    fill_ref_ = static_cast<double>(ldl_.nnz_L()) / np;
  } else if (static_cast<double>(ldl_.nnz_L()) > kRefill * fill_ref_ * np + np) {
    std::fill(rank_.begin(), rank_.end(), std::numeric_limits<int>::max());
    rank_valid_ = false;  // the next base is ordered afresh
  }
  double dmax = 0.0;
  for (int k = 0; k < np; ++k) dmax = std::max(dmax, std::abs(ldl_.pivot(k)));
  if (!(dmax > 0.0)) return false;
  for (int k = 0; k < np; ++k)
    if (!(ldl_.pivot(ord_[U(k)]) > 1e-12 * dmax)) dep_.push_back(P_[U(k)]);
  if (!dep_.empty()) return false;
  std::vector<double>& rhs = sys_a_;
  rhs.resize(U(np));
  for (int k = 0; k < np; ++k) rhs[U(k)] = d_[U(P_[U(k)])];
  ldl_.solve(rhs.data(), u0_.data());  // d_B: every component
  psys_.resize(U(np));
  for (int k = 0; k < np; ++k) psys_[U(k)] = k;
  have_base_ = true;
  return true;
}

// The right-hand sides here are a row's column M_{B,j} (the base rows sharing one of its two
// robots) or a unit vector: K⁻¹ of it lives on the components of K those rows belong to.
void BlockQPSolver::base_solve(const double* rhs, double* out) { ldl_.solve_local(rhs, out); }

// ---- the current working set ----------------------------------------------------------------

// M_{B,j} at base positions (rows of B sharing a robot with j).
void BlockQPSolver::mcol(const BlockQP& p, size_t j, double* rhs) const {
  std::fill(rhs, rhs + nb_ + static_cast<int>(A_.size()), 0.0);
  const int a = p.ra[j], b = p.rb[j];
  for (int sl = 0; sl < (b >= 0 ? 2 : 1); ++sl) {
    const int r = sl == 0 ? a : b;
    const double* wj = w_.data() + 4 * j + 2 * sl;
    for (int u = bucket_start_[U(r)]; u < bucket_start_[U(r) + 1]; ++u) {
      const int e = bucket_[U(u)], k = e / 2, su = e % 2;
      const double* gk = p.g.data() + 4 * U(base_rows_[U(k)]) + 2 * su;
      rhs[k] += gk[0] * wj[0] + gk[1] * wj[1];
    }
  }
  if (basepos_[j] >= 0) rhs[basepos_[j]] += p.mu[j];  // j a base row that left: M_jj
  for (size_t q = 0; q < A_.size(); ++q) rhs[U(nb_) + q] = cross(p, U(A_[q]), j);
}

// A, R and S for P_. Columns are computed once per base and cached in slots; S(s, s') of the
// slots is kept in slot order (sfull: kPool x kPool), so S for the current P is a gather.
bool BlockQPSolver::prepare(const BlockQP& p) {
  if (!have_base_) return factor_base(p);
  A_.clear();
  R_.clear();
  for (int i : P_)
    if (basepos_[U(i)] < 0) A_.push_back(i);
  for (int r = 0; r < nb_; ++r) {
    left_[U(r)] = inP_[U(base_rows_[U(r)])] ? 0 : 1;
    if (left_[U(r)]) R_.push_back(r);
  }
  const int nA = static_cast<int>(A_.size()), k = nA + static_cast<int>(R_.size());
  const int kmax = std::min(kMaxUpdates, std::max(4, nb_ / 8));
  if (k > kmax) return factor_base(p);
  const auto nb = U(nb_);
  ucol_.resize(nb * kPool);
  ucnz_.resize(nb * kPool);
  ucnz_len_.resize(U(kPool));
  if (bscratch_.size() < nb) bscratch_.assign(nb, 0.0);  // zero between uses
  bnz_start_.resize(U(kPool) + 1);
  sfac_.resize(U(kPool) * kPool);  // slot matrix: S entries between slots (row-major)
  slot_row_.resize(U(kPool));
  auto new_slot = [&](int row, int pos) -> int {  // row ≥ 0: a joined row; else base position pos
    const int s = slots_++;
    double* uc = ucol_.data() + U(s) * nb;
    double* bc = bscratch_.data();
    if (s == 0) bnz_idx_.clear(), bnz_val_.clear();
    bnz_start_[U(s)] = static_cast<int>(bnz_idx_.size());
    if (row >= 0) {  // M_{B,row}: its nonzeros (the base rows sharing a robot with it) kept sparse
      const int a = p.ra[U(row)], b = p.rb[U(row)];
      for (int sl = 0; sl < (b >= 0 ? 2 : 1); ++sl) {
        const int r = sl == 0 ? a : b;
        const double* wj = w_.data() + 4 * U(row) + 2 * sl;
        for (int u = bucket_start_[U(r)]; u < bucket_start_[U(r) + 1]; ++u) {
          const int e = bucket_[U(u)], kk = e / 2, su = e % 2;
          const double* gk = p.g.data() + 4 * U(base_rows_[U(kk)]) + 2 * su;
          bc[kk] += gk[0] * wj[0] + gk[1] * wj[1];
          bnz_idx_.push_back(kk);
        }
      }
      int cached = -1;
      if (tcol_base_ == base_id_)
        for (int q = 0; q < kTested; ++q)
          if (tcol_row_[U(q)] == row) cached = q;
      if (cached >= 0) std::copy(tcol_.data() + U(cached) * nb, tcol_.data() + U(cached + 1) * nb, uc);
      else base_solve(bc, uc);
      size_t w = U(bnz_start_[U(s)]);
      for (size_t e = w; e < bnz_idx_.size(); ++e) {  // gather (a position listed twice: once)
        const int kk = bnz_idx_[e];
        if (bc[kk] == 0.0) continue;
        bnz_idx_[w++] = kk;
        bnz_val_.push_back(bc[kk]);
        bc[kk] = 0.0;
      }
      bnz_idx_.resize(w);
    } else {
      bc[pos] = 1.0;
      base_solve(bc, uc);
      bc[pos] = 0.0;  // E_R's column is handled through the position
    }
    bnz_start_[U(s) + 1] = static_cast<int>(bnz_idx_.size());
    {  // the column's support (the base components its right-hand side touches), or dense
      int* sp = ucnz_.data() + U(s) * nb;
      int cnt = 0;
      for (size_t t = 0; t < nb; ++t)
        if (uc[t] != 0.0) sp[cnt++] = static_cast<int>(t);
      ucnz_len_[U(s)] = 2 * U(cnt) > nb ? -1 : cnt;
    }
    slot_row_[U(s)] = row >= 0 ? row : -1 - pos;
    // S entries against every slot so far (and itself)
    for (int t = 0; t <= s; ++t) {
      const int rt = slot_row_[U(t)];
      const double* ut = ucol_.data() + U(t) * nb;
      double v;
      if (row >= 0 && rt >= 0) {
        v = cross(p, U(row), U(rt));
        for (int e = bnz_start_[U(s)]; e < bnz_start_[U(s) + 1]; ++e) v -= bnz_val_[U(e)] * ut[bnz_idx_[U(e)]];
      } else if (row >= 0) {
        v = -uc[U(-1 - rt)];
      } else {  // a left position against a joined row or another left position
        v = -ut[U(pos)];
      }
      sfac_[U(s) * kPool + U(t)] = v;
      sfac_[U(t) * kPool + U(s)] = v;
    }
    return s;
  };
  for (int a : A_)
    if (slot_join_[U(a)] < 0) {
      if (slots_ >= kPool) return factor_base(p);
      slot_join_[U(a)] = new_slot(a, -1);
    }
  for (int r : R_)
    if (slot_left_[U(r)] < 0) {
      if (slots_ >= kPool) return factor_base(p);
      slot_left_[U(r)] = new_slot(-1, r);
    }
  nupd_ = k;
  upd_slot_.resize(U(k));
  for (int q = 0; q < nA; ++q) upd_slot_[U(q)] = slot_join_[U(A_[U(q)])];
  for (size_t q = 0; q < R_.size(); ++q) upd_slot_[U(nA) + q] = slot_left_[U(R_[q])];
  if (k > 0) {
    S_.resize(k, k);
    for (int a = 0; a < k; ++a)
      for (int b = 0; b < k; ++b) S_(a, b) = sfac_[U(upd_slot_[U(a)]) * kPool + U(upd_slot_[U(b)])];
    lu_.compute(S_);
    if (!(lu_.rcond() > 1e-12)) return factor_base(p);
  }
  // system coordinates of P's rows: base position, or nb + index in A
  psys_.resize(P_.size());
  int qa = 0;
  for (size_t t = 0; t < P_.size(); ++t) {
    const int bp = basepos_[U(P_[t])];
    psys_[t] = bp >= 0 ? bp : nb_ + qa++;
  }
  return true;
}

// sys_b_ = the bordered system's solution for sys_a_ = mcol(j) (a row tested against P); its
// base solve K⁻¹ M_{B,j} is kept, so that j's update slot, if it joins, costs no second solve.
void BlockQPSolver::tested_solve(size_t j) {
  const auto nb = U(nb_);
  if (tcol_base_ != base_id_) tcol_row_.assign(U(kTested), -1), tcol_base_ = base_id_, tcol_next_ = 0;
  tcol_.resize(nb * kTested);
  double* col = tcol_.data() + U(tcol_next_) * nb;
  base_solve(sys_a_.data(), col);
  tcol_row_[U(tcol_next_)] = static_cast<int>(j);
  tcol_next_ = (tcol_next_ + 1) % kTested;
  std::copy(col, col + nb, sys_b_.begin());
  sys_finish(sys_a_.data(), sys_b_.data());
}

// out = the bordered system's solution for rhs (system coordinates: base positions, then A).
// With use_u0, the base part of rhs is d_B (its solve is cached).
void BlockQPSolver::sys_solve(const double* rhs, double* out, bool use_u0) {
  if (use_u0) std::copy(u0_.begin(), u0_.begin() + nb_, out);
  else base_solve(rhs, out);
  sys_finish(rhs, out);
}

// The updates of the bordered solve, on out's base part K⁻¹ rhs_B.
void BlockQPSolver::sys_finish(const double* rhs, double* out) {
  const auto nb = U(nb_);
  const int k = nupd_, nA = static_cast<int>(A_.size());
  if (k == 0) return;
  srhs_.resize(k);
  for (int q = 0; q < k; ++q) {
    const int s = upd_slot_[U(q)];
    if (q < nA) {
      double v = rhs[nb + U(q)];
      for (int e = bnz_start_[U(s)]; e < bnz_start_[U(s) + 1]; ++e) v -= bnz_val_[U(e)] * out[bnz_idx_[U(e)]];
      srhs_[q] = v;
    } else {
      srhs_[q] = -out[U(R_[U(q - nA)])];
    }
  }
  ssol_ = lu_.solve(srhs_);
  for (int q = 0; q < k; ++q) {
    const auto sl = U(upd_slot_[U(q)]);
    const double* uc = ucol_.data() + sl * nb;
    const double tq = ssol_[q];
    if (ucnz_len_[sl] < 0) {
      for (size_t t = 0; t < nb; ++t) out[t] -= uc[t] * tq;
    } else {  // zero off its support
      const int* sp = ucnz_.data() + sl * nb;
      for (int e = 0; e < ucnz_len_[sl]; ++e) out[sp[e]] -= uc[sp[e]] * tq;
    }
  }
  for (int q = 0; q < nA; ++q) out[nb + U(q)] = ssol_[q];
}

// z_P = M_PP⁻¹ d_P.
bool BlockQPSolver::subproblem(const BlockQP& p) {
  if (!prepare(p)) return false;
  const size_t ns = U(nb_) + A_.size();
  sys_a_.resize(ns);
  sys_b_.resize(ns);
  for (size_t q = 0; q < A_.size(); ++q) sys_a_[U(nb_) + q] = d_[U(A_[q])];
  sys_solve(sys_a_.data(), sys_b_.data(), true);
  for (size_t t = 0; t < P_.size(); ++t) z_[U(P_[t])] = sys_b_[U(psys_[t])];
  return true;
}

// ---- the iteration ----------------------------------------------------------------------------

// The rows with λ > 0 form P (less those that make it dependent); λ_P becomes the exact
// solution of M_PP λ_P = d_P, λ = 0 off P. Returns 1 when that satisfies the KKT conditions
// (every multiplier positive, every other row holds), 0 when not (solve() then goes on from the
// warm multipliers on P, psave_/lsave_, whose factorization is the current base), −1 at the
// iteration cap.
int BlockQPSolver::polish(const BlockQP& p, double* x) {
  const size_t m = U(p.rows());
  P_.clear();
  for (size_t i = 0; i < m; ++i) {
    inP_[i] = lam_[i] > 0.0 ? 1 : 0;
    if (inP_[i]) P_.push_back(static_cast<int>(i));
  }
  psave_.assign(P_.begin(), P_.end());  // the warm start, for solve() to go on from
  lsave_.resize(P_.size());
  for (size_t k = 0; k < P_.size(); ++k) lsave_[k] = lam_[U(P_[k])];
  while (!P_.empty()) {
    if (++iterations_ > max_iterations_) { stop_ = Stop::iteration_cap; return -1; }
    if (!subproblem(p)) {
      if (dep_.empty()) {  // not a dependence: start the iteration from nothing
        for (int i : P_) inP_[U(i)] = 0;
        P_.clear();
        psave_.clear();
        lsave_.clear();
        break;
      }
      for (int i : dep_) inP_[U(i)] = 0;
      size_t ws = 0;  // the dependent rows leave the warm start too
      for (size_t k = 0; k < psave_.size(); ++k)
        if (inP_[U(psave_[k])] || std::find(dep_.begin(), dep_.end(), psave_[k]) == dep_.end()) {
          psave_[ws] = psave_[k];
          lsave_[ws++] = lsave_[k];
        }
      psave_.resize(ws);
      lsave_.resize(ws);
      size_t w = 0;
      for (size_t k = 0; k < P_.size(); ++k)
        if (inP_[U(P_[k])]) P_[w++] = P_[k];
      P_.resize(w);
      continue;
    }
    // A nonpositive multiplier: the warm rows do not solve this step. Dropping those rows and
    // solving again almost never does either (it leaves many rows violated).
    for (int i : P_)
      if (!(z_[U(i)] > 0.0)) {
        for (size_t r = 0; r < m; ++r)
          if (!inP_[r]) lam_[r] = 0.0;
        return 0;
      }
    break;
  }
  for (size_t i = 0; i < m; ++i) lam_[i] = inP_[i] ? z_[i] : 0.0;
  primal(p, x);
  double pres = 0.0;
  for (int i : P_) {
    double scale = 0.0;
    pres = std::max(pres, std::abs(slack_of(p, x, U(i), scale)) / (1.0 + scale));
  }
  if (pres > 1e-11) return 0;  // solve() refactors and decides
  double s = 0.0;
  for (size_t i = 0; i < m; ++i)
    if (!inP_[i] && violated(p, x, i, pres, s)) return 0;
  return 1;
}

// One round of joins against the working set P (its system prepared). The violated rows
// (viol_, most violated first): a row independent of P joins (λ = 0; at most one new row per
// robot, and only if it is also independent of the rows joined so far: the pivot of their
// Schur complement); a row dependent on P is exchanged at once: with m_j = Σ ρ_q m_q over the
// current rows, δ = e_j − Σ ρ_q e_q has Mδ = 0, so along δ the dual objective is linear with
// slope s_j − Σ ρ_q s_q; if that is negative, λ moves along δ until a multiplier reaches zero
// (that row leaves: x does not move, the span of P is kept). ρ after earlier exchanges of the
// round comes from the exchanges' coefficient vectors (product form). No leaving row on a
// negative slope: a dual ray, the rows cannot all hold. Returns the rows that joined or
// entered, −1 on a ray.
int BlockQPSolver::exchange_round(const BlockQP& p) {
  const int np = static_cast<int>(P_.size());
  const auto npu = U(np);
  const size_t ns = U(nb_) + A_.size();
  eta_.resize(npu * kMaxExchanges);
  jmpj_.resize(npu * kMaxJoins);
  jfac_.resize(U(kMaxJoins) * kMaxJoins);
  eta_pos_.clear();
  bslack_.assign(npu, 0.0);  // slack of the row at each position (0: a row at its bound)
  joins_.clear();
  rhoP_.resize(npu);
  rhsP_.resize(npu);
  sys_a_.resize(ns);
  sys_b_.resize(ns);
  // rows of P per robot: a row on a robot that no row of P touches is independent of P (and of
  // the other joins, which touch other robots): it joins without a test
  // (or on a robot whose only row in P is a single-robot row not parallel to it: in that
  // robot's two coordinates the two rows are independent, and no other row of P or join has any)
  touch_.assign(U(p.robots), 0);
  loc_.assign(U(p.robots), -1);
  for (int i : P_) {
    ++touch_[U(p.ra[U(i)])];
    if (p.rb[U(i)] >= 0) ++touch_[U(p.rb[U(i)])];
    else loc_[U(p.ra[U(i)])] = i;
  }
  auto private_robot = [&](size_t j) {
    for (int sl = 0; sl < (p.rb[j] >= 0 ? 2 : 1); ++sl) {
      const auto r = U(sl == 0 ? p.ra[j] : p.rb[j]);
      if (touch_[r] == 0) return true;
      if (touch_[r] == 1 && loc_[r] >= 0) {
        const double* gk = p.g.data() + 4 * U(loc_[r]);
        const double* gj = p.g.data() + 4 * j + 2 * sl;
        const double cr = gk[0] * gj[1] - gk[1] * gj[0];
        if (cr * cr > 1e-18 * (gk[0] * gk[0] + gk[1] * gk[1]) * (gj[0] * gj[0] + gj[1] * gj[1])) return true;
      }
    }
    return false;
  };
  int tests = 0, entered = 0, free_joins = 0;
  for (const auto& vi : viol_) {
    const auto j = U(vi.second);
    const int a = p.ra[j], b = p.rb[j];
    if (mark_[U(a)] || (b >= 0 && mark_[U(b)])) continue;
    if (private_robot(j)) {
      mark_[U(a)] = 1;
      if (b >= 0) mark_[U(b)] = 1;
      inP_[j] = 2;
      P_.push_back(vi.second);
      ++free_joins;
      continue;
    }
    if (tests >= kMaxTests || static_cast<int>(eta_pos_.size()) >= kMaxExchanges) continue;
    ++tests;
    mcol(p, j, sys_a_.data());
    tested_solve(j);
    for (int k = 0; k < np; ++k) {
      rhsP_[U(k)] = sys_a_[U(psys_[U(k)])];
      rhoP_[U(k)] = sys_b_[U(psys_[U(k)])];
    }
    double d2 = mii_[j];
    for (int k = 0; k < np; ++k) d2 -= rhsP_[U(k)] * rhoP_[U(k)];
    if (d2 > 1e-11 * mii_[j]) {
      const size_t nj = joins_.size();
      if (nj >= U(kMaxJoins)) continue;
      double* srow = jfac_.data() + nj * kMaxJoins;
      double piv = d2;
      for (size_t q = 0; q < nj; ++q) {
        double v = cross(p, U(joins_[q]), j);
        const double* mq = jmpj_.data() + q * npu;
        for (int k = 0; k < np; ++k) v -= mq[k] * rhoP_[U(k)];
        const double* sq = jfac_.data() + q * kMaxJoins;
        for (size_t c = 0; c < q; ++c) v -= sq[c] * srow[c];
        srow[q] = v / sq[q];
        piv -= srow[q] * srow[q];
      }
      if (!(piv > 1e-11 * mii_[j])) continue;
      srow[nj] = std::sqrt(piv);
      std::copy(rhsP_.begin(), rhsP_.begin() + np, jmpj_.data() + nj * npu);
      joins_.push_back(vi.second);
      mark_[U(a)] = 1;
      if (b >= 0) mark_[U(b)] = 1;
      continue;
    }
    mark_[U(a)] = 1;
    if (b >= 0) mark_[U(b)] = 1;
    double* rho = rhoP_.data();
    for (size_t e = 0; e < eta_pos_.size(); ++e) {
      const int q = eta_pos_[e];
      const double* et = eta_.data() + e * npu;
      const double cq = rho[q] / et[q];
      for (int k = 0; k < np; ++k) rho[k] -= cq * et[k];
      rho[q] = cq;
    }
    double slope = vi.first, rmax = 0.0;
    for (int k = 0; k < np; ++k) {
      slope -= rho[k] * bslack_[U(k)];
      rmax = std::max(rmax, std::abs(rho[k]));
    }
    if (!(slope < 0.0)) continue;
    double t = std::numeric_limits<double>::infinity();
    int out = -1;
    for (int k = 0; k < np; ++k)
      if (rho[k] > 1e-12 * rmax) {
        const double tk = lam_[U(P_[U(k)])] / rho[k];
        if (tk < t) t = tk, out = k;
      }
    if (out < 0) { stop_ = Stop::dual_ray; return -1; }
    for (int k = 0; k < np; ++k) {
      double& lk = lam_[U(P_[U(k)])];
      lk = k == out ? 0.0 : std::max(0.0, lk - t * rho[k]);
    }
    const auto leaving = U(P_[U(out)]);
    inP_[leaving] = 0;
    lam_[leaving] = 0.0;
    P_[U(out)] = vi.second;
    inP_[j] = 3;
    lam_[j] = t;
    bslack_[U(out)] = vi.first;
    std::copy(rho, rho + np, eta_.data() + eta_pos_.size() * npu);
    eta_pos_.push_back(out);
    ++entered;
    ++exchanges_;
  }
  for (int i : joins_) {
    inP_[U(i)] = 2;
    P_.push_back(i);
  }
  return entered + free_joins + static_cast<int>(joins_.size());
}

// Single mode: row j (the last of P_) turned out dependent on the rest of P. The dual
// direction δ = e_j − μ (M_PP μ = M_Pj) has zero curvature and slope s_j < 0: step along it
// until a multiplier of P reaches zero (none: the primal is infeasible), then swap that row
// for j. False on a ray or a singular system.
bool BlockQPSolver::dependent_exchange(const BlockQP& p, int jrow) {
  const auto j = U(jrow);
  P_.pop_back();
  inP_[j] = 0;
  if (!prepare(p)) { stop_ = Stop::singular_exchange; return false; }
  const size_t ns = U(nb_) + A_.size();
  sys_a_.resize(ns);
  sys_b_.resize(ns);
  mcol(p, j, sys_a_.data());
  tested_solve(j);
  const int np = static_cast<int>(P_.size());
  rhoP_.resize(U(np));
  for (int k = 0; k < np; ++k) rhoP_[U(k)] = sys_b_[U(psys_[U(k)])];
  double t = std::numeric_limits<double>::infinity();
  for (int k = 0; k < np; ++k)
    if (rhoP_[U(k)] > 1e-12) t = std::min(t, lam_[U(P_[U(k)])] / rhoP_[U(k)]);
  if (!std::isfinite(t)) { stop_ = Stop::dual_ray; return false; }
  for (int k = 0; k < np; ++k) lam_[U(P_[U(k)])] -= t * rhoP_[U(k)];
  size_t w = 0;
  bool removed = false;
  for (size_t k = 0; k < P_.size(); ++k) {
    const auto iu = U(P_[k]);
    if (!removed && rhoP_[k] > 1e-12 && lam_[iu] <= 1e-14 * (1.0 + t * rhoP_[k])) {
      lam_[iu] = 0.0;
      inP_[iu] = 0;
      removed = true;
    } else {
      if (lam_[iu] < 0.0) lam_[iu] = 0.0;
      P_[w++] = P_[k];
    }
  }
  P_.resize(w);
  lam_[j] = t;
  inP_[j] = 2;
  P_.push_back(jrow);
  return true;
}

void BlockQPSolver::store_warm(const BlockQP& p) {
  // every success ends here with the system (base, updates) prepared for the final P_
  reuse_ready_ = true;
  reuse_rows_ = p.rows();
  reuse_robots_ = p.robots;
  warm_.clear();
  for (int i : P_) warm_.emplace_back(p.key[U(i)], lam_[U(i)]);
  std::sort(warm_.begin(), warm_.end());
}

// ---- factor reuse: only v and c changed since the last successful solve ---------------------

// The last solve's working set P and its system (the base factor K = M_BB with the Schur
// complement of the rows that joined and left), unchanged because the rows, H and μ are: with
// d = c − Gv recomputed, u0 = K⁻¹d_B and the bordered solve give z_P = M_PP⁻¹d_P. If z_P > 0,
// P's rows are at their bound to 1e-11 and no other row is violated (the tests of solve()),
// that is the KKT point; else false and solve() goes on as usual.
bool BlockQPSolver::reuse_solve(const BlockQP& p, double* x) {
  if (!reuse_ready_ || p.rows() != reuse_rows_ || p.robots != reuse_robots_) return false;
  const size_t m = U(p.rows());
  if (m == 0 || (!P_.empty() && !have_base_)) return false;
  // d = c − Gv (w_ and mii_ depend on the rows and H only: kept)
  for (size_t i = 0; i < m; ++i) d_[i] = p.c[i] - p.dot(i, p.v.data());
  iterations_ = 1;
  factorizations_ = 0;
  orderings_ = 0;
  exchanges_ = 0;
  tcol_base_ = -1;
  stop_ = Stop::none;
  if (!P_.empty()) {
    sys_a_.resize(U(nb_));
    for (int k = 0; k < nb_; ++k) sys_a_[U(k)] = d_[U(base_rows_[U(k)])];
    ldl_.solve(sys_a_.data(), u0_.data());  // d_B: every component
    if (!subproblem(p)) return false;  // (prepare() keeps the base: P and its updates are the same)
    for (int i : P_)
      if (!(z_[U(i)] > 0.0)) return false;
    for (int i : P_) lam_[U(i)] = z_[U(i)];
  }
  primal(p, x);
  double pres = 0.0;
  for (int i : P_) {
    double scale = 0.0;
    pres = std::max(pres, std::abs(slack_of(p, x, U(i), scale)) / (1.0 + scale));
  }
  if (pres > 1e-11) return false;
  double s = 0.0;
  for (size_t i = 0; i < m; ++i)
    if (!inP_[i] && violated(p, x, i, pres, s)) return false;
  store_warm(p);
  return true;
}

void BlockQPSolver::warm_start_from_stop(const BlockQP& p) {
  warm_.clear();
  for (int i : P_)
    if (U(i) < lam_.size() && lam_[U(i)] > 0.0) warm_.emplace_back(p.key[U(i)], lam_[U(i)]);
  std::sort(warm_.begin(), warm_.end());
}

const char* BlockQPSolver::failure() const {
  switch (stop_) {
    case Stop::none: return "";
    case Stop::iteration_cap: return "iteration cap";
    case Stop::dual_ray: return "the rows cannot all hold (dual ray)";
    case Stop::dependent_rows: return "dependent active rows";
    case Stop::singular_exchange: return "singular exchange";
    case Stop::ill_conditioned: return "ill-conditioned active rows";
    case Stop::robot_not_fixed: return "a robot the equality level does not fix";
  }
  return "";
}

bool BlockQPSolver::solve(const BlockQP& p, double* x, int max_iterations) {
  reused_ = false;
  if (same_rows_) {
    same_rows_ = false;
    if (reuse_solve(p, x)) return reused_ = true;
  }
  reuse_ready_ = false;
  const int nr = p.robots, m = p.rows();
  const auto mu = U(m);
  iterations_ = 0;
  factorizations_ = 0;
  orderings_ = 0;
  tcol_base_ = -1;
  exchanges_ = 0;
  max_iterations_ = max_iterations;
  stop_ = Stop::none;
  Hinv_.resize(3 * U(nr));
  for (int r = 0; r < nr; ++r) {
    const double* h = p.H.data() + 3 * r;
    const double det = h[0] * h[2] - h[1] * h[1];
    if (!(det > 1e-14 * (h[0] + h[2]) * (h[0] + h[2]))) { stop_ = Stop::robot_not_fixed; return false; }
    double* hi = Hinv_.data() + 3 * r;
    hi[0] = h[2] / det;
    hi[1] = -h[1] / det;
    hi[2] = h[0] / det;
  }
  w_.resize(4 * mu);
  d_.resize(mu);
  mii_.resize(mu);
  lam_.assign(mu, 0.0);
  z_.assign(mu, 0.0);
  inP_.assign(mu, 0);
  rank_.assign(mu, std::numeric_limits<int>::max());
  rank_valid_ = false;
  have_base_ = false;
  base_rows_.clear();
  basepos_.assign(mu, -1);
  slot_join_.assign(mu, -1);
  A_.clear();
  R_.clear();
  P_.clear();
  for (size_t i = 0; i < mu; ++i) {
    const double* gi = p.g.data() + 4 * i;
    double* wi = w_.data() + 4 * i;
    const int rs[2] = {p.ra[i], p.rb[i]};
    double gw = 0.0;
    for (int s = 0; s < 2; ++s) {
      if (rs[s] < 0) {
        wi[2 * s] = wi[2 * s + 1] = 0.0;
        continue;
      }
      const double* hi = Hinv_.data() + 3 * rs[s];
      wi[2 * s] = hi[0] * gi[2 * s] + hi[1] * gi[2 * s + 1];
      wi[2 * s + 1] = hi[1] * gi[2 * s] + hi[2] * gi[2 * s + 1];
      gw += gi[2 * s] * wi[2 * s] + gi[2 * s + 1] * wi[2 * s + 1];
    }
    d_[i] = p.c[i] - p.dot(i, p.v.data());
    mii_[i] = gw + p.mu[i];
    if (!warm_.empty()) {  // the previous multiplier of the same row (0 for a new row)
      const auto it = std::lower_bound(warm_.begin(), warm_.end(), std::make_pair(p.key[i], -1.0));
      if (it != warm_.end() && it->first == p.key[i]) lam_[i] = it->second;
    }
  }
  // ---- warm start: the previous step's active rows, solved exactly; the KKT test decides,
  // else the iteration goes on from there (λ ≥ 0 supported on P_, independent rows)
  if (m == 0) {
    std::copy(p.v.begin(), p.v.end(), x);
    warm_.clear();
    return true;
  }
  {
    const int st = polish(p, x);
    if (st == 1) {
      store_warm(p);
      return true;
    }
    if (st < 0) return false;
  }
  std::vector<int>& P = P_;
  bool multi = true;               // add violated rows in rounds until a round makes no progress
  bool skip_inner = false;         // λ already solves the subproblem of P
  {
    // Polish's point leaves rows violated: the iteration goes on from the warm multipliers
    // themselves (dual feasible, next to the last step's answer) towards the subproblem optimum,
    // dropping one blocking row at a time, rather than from polish's point, which drops every
    // row of nonpositive exact multiplier at once and can land far from the answer (in a jam,
    // a thousand rows violated where the warm multipliers leave a few hundred).
    for (int i : P) {
      inP_[U(i)] = 0;
      lam_[U(i)] = 0.0;
    }
    P.assign(psave_.begin(), psave_.end());
    for (size_t k = 0; k < P.size(); ++k) {
      inP_[U(P[k])] = 1;
      lam_[U(P[k])] = lsave_[k];
    }
  }
  bool refactored_check = false;   // the final check was redone on a fresh factorization
  int fresh_row = -1;              // single mode: the row just added
  bool retry_multi = false;
  int added = 0;                   // rows added by the last round
  viol_.reserve(mu);
  while (true) {
    // Lawson-Hanson inner loop: from λ ≥ 0 (supported on P) towards the subproblem optimum
    while (!P.empty() && !skip_inner) {
      if (++iterations_ > max_iterations) { stop_ = Stop::iteration_cap; return false; }
      if (!subproblem(p)) {
        if (!multi && fresh_row >= 0) {
          if (!dependent_exchange(p, fresh_row)) return false;
          fresh_row = -1;  // P is independent again; the inner loop goes on from here
          continue;
        }
        if (!multi || added == 0) { stop_ = Stop::dependent_rows; return false; }
        // the round made the active rows dependent: undo its joins, add only the first
        multi = false;
        size_t w = 0;
        int first = -1;
        for (size_t k = 0; k < P.size(); ++k) {
          const auto iu = U(P[k]);
          if (inP_[iu] == 2) {
            if (first < 0) first = P[k];
            inP_[iu] = 0;
            lam_[iu] = 0.0;
          } else {
            P[w++] = P[k];
          }
        }
        P.resize(w);
        if (first >= 0) {  // the round's joins are in order, most violated first
          inP_[U(first)] = 2;
          P.push_back(first);
          fresh_row = first;
        }
        added = 0;
        continue;
      }
      double alpha = 1.0;
      int blocking = -1;
      for (int i : P) {
        const auto iu = U(i);
        if (z_[iu] <= 0.0) {
          const double ai = lam_[iu] / (lam_[iu] - z_[iu]);
          if (ai < alpha) alpha = ai, blocking = i;
        }
      }
      if (alpha >= 1.0) {
        for (int i : P) lam_[U(i)] = z_[U(i)];
        break;
      }
      for (int i : P) {
        const auto iu = U(i);
        lam_[iu] += alpha * (z_[iu] - lam_[iu]);
      }
      // drop the blocking row and the rows whose multiplier reached zero on the way down (a
      // row whose λ is 0 but whose z is positive stays: it grows on the next step)
      size_t w = 0;
      for (size_t k = 0; k < P.size(); ++k) {
        const auto iu = U(P[k]);
        if (P[k] == blocking || lam_[iu] < 0.0 || (z_[iu] <= 0.0 && lam_[iu] <= 1e-15 * (1.0 + std::abs(z_[iu])))) {
          lam_[iu] = 0.0;
          inP_[iu] = 0;
        } else {
          P[w++] = P[k];
        }
      }
      P.resize(w);
    }
    skip_inner = false;
    fresh_row = -1;
    int fresh_kept = 0;
    for (int i : P)
      if (inP_[U(i)] >= 2) ++fresh_kept;
    for (int i : P) inP_[U(i)] = 1;
    primal(p, x);
    if (multi && added > 0 && fresh_kept == 0) multi = false;  // the round was undone: one row at a time
    else if (retry_multi) multi = true;                          // one single step, then rounds again
    retry_multi = false;
    // violated rows outside P, most violated first
    // (a violation counts when it exceeds 10x the round-off of the rows held at their bound:
    // a row that duplicates one of P is not violated by that round-off)
    viol_.clear();
    double pres = 0.0;  // rows of P off their bound (relative)
    for (int i : P) {
      double scale = 0.0;
      pres = std::max(pres, std::abs(slack_of(p, x, U(i), scale)) / (1.0 + scale));
    }
    for (size_t i = 0; i < mu; ++i) {
      double s = 0.0;
      if (!inP_[i] && violated(p, x, i, pres, s)) viol_.emplace_back(s, static_cast<int>(i));
    }
    if (viol_.empty()) {
      // KKT: λ ≥ 0, every row feasible, λ_i > 0 only on rows at their bound. A subproblem solved
      // through updates that leaves rows of P off their bound by more than 1e-11 is redone on a
      // fresh factorization, which must bring them within 1e-9 (else: ill-conditioned, refused).
      if (pres <= 1e-11 || P.empty() || (refactored_check && pres <= 1e-9)) break;
      if (refactored_check) { stop_ = Stop::ill_conditioned; return false; }
      refactored_check = true;
      have_base_ = false;
      continue;
    }
    {  // most violated first: a round tests rows from the front (the rest join in any order)
      const auto head = viol_.begin() + static_cast<std::ptrdiff_t>(std::min<size_t>(viol_.size(), kSorted));
      std::partial_sort(viol_.begin(), head, viol_.end());
    }
    mark_.assign(U(nr), 0);
    added = 0;
    if (++iterations_ > max_iterations) { stop_ = Stop::iteration_cap; return false; }
    if (multi && !P.empty()) {
      if (!prepare(p)) {  // P's rows dependent (an inaccurate update): refactor from P
        stop_ = Stop::dependent_rows;
        return false;
      }
      const int st = exchange_round(p);
      if (st < 0) return false;
      added = st;
    } else if (multi) {
      for (const auto& vi : viol_) {
        const auto i = U(vi.second);
        const int a = p.ra[i], b = p.rb[i];
        if (mark_[U(a)] || (b >= 0 && mark_[U(b)])) continue;
        mark_[U(a)] = 1;
        if (b >= 0) mark_[U(b)] = 1;
        inP_[i] = 2;
        P.push_back(vi.second);
        ++added;
      }
    }
    if (added == 0) {  // single mode: the most violated row
      const int i = viol_.front().second;
      inP_[U(i)] = 2;
      P.push_back(i);
      fresh_row = i;
      retry_multi = true;
      multi = false;
      added = 1;
    }
  }
  store_warm(p);
  return true;
}

}  // namespace detail
}  // namespace teamstack
