// The block QP's sparse LDLᵀ (cpp/src/sparse_ldlt.hpp) against independent references:
// - pivots and solutions against a dense LDLᵀ without pivoting of the same permuted matrix and
//   Eigen's dense Cholesky, on random sparse SPD matrices given as scattered triplets (either
//   triangle, repeated entries), in natural, random and minimum-degree orders;
// - nnz(L) against the fill counted by eliminating the dense boolean graph in the same order;
// - the ordering: a permutation whose fill (counted on the boolean graph) is within 5% of that of
//   Eigen's AMD ordering (an independent minimum-degree code) in total, on random patterns and on
//   the block QP's robot cliques; closed forms (an arrowhead has no fill once its hub goes
//   last, a path has none);
// - singular and dependent matrices G Gᵀ (duplicated, zero and combined rows): the rows whose
//   pivot is dropped are exactly those dependent on the rows eliminated before them (a rank
//   test of G), the other pivots are those of the matrix without the dependent rows, and the
//   solve solves the kept rows' system;
// - a refactorization into buffers already grown gives the same answer as a fresh factor;
// - block-diagonal matrices: solve_local (only the elimination trees a sparse right-hand side
//   touches) against the dense Cholesky, exactly 0 elsewhere, bit for bit solve's answer.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <random>
#include <vector>

#include <Eigen/Cholesky>
#include <Eigen/Core>
#include <Eigen/OrderingMethods>
#include <Eigen/QR>
#include <Eigen/SparseCore>

#include "../src/sparse_ldlt.hpp"
#include "check.hpp"

using teamstack::detail::SparseLDLT;
using Trip = Eigen::Triplet<double>;

namespace {

// Dense LDLᵀ without pivoting of B (n x n, SPD): the pivots.
Eigen::VectorXd dense_pivots(const Eigen::MatrixXd& B) {
  const Eigen::Index n = B.rows();
  Eigen::MatrixXd L = Eigen::MatrixXd::Identity(n, n);
  Eigen::VectorXd d(n);
  for (Eigen::Index k = 0; k < n; ++k) {
    double s = B(k, k);
    for (Eigen::Index j = 0; j < k; ++j) s -= L(k, j) * L(k, j) * d[j];
    d[k] = s;
    for (Eigen::Index i = k + 1; i < n; ++i) {
      double t = B(i, k);
      for (Eigen::Index j = 0; j < k; ++j) t -= L(i, j) * L(k, j) * d[j];
      L(i, k) = t / s;
    }
  }
  return d;
}

// Elimination of the boolean graph of `pattern` in `order`: the fill (nonzeros of L below the
// diagonal).
struct Elim {
  long fill = 0;
};
Elim eliminate(const std::vector<std::vector<char>>& pattern, const std::vector<int>& order) {
  const int n = static_cast<int>(pattern.size());
  auto B = pattern;
  std::vector<char> gone(static_cast<size_t>(n), 0);
  Elim e;
  for (int k = 0; k < n; ++k) {
    const int p = order[static_cast<size_t>(k)];
    std::vector<int> nb;
    for (int j = 0; j < n; ++j)
      if (j != p && !gone[static_cast<size_t>(j)] && B[static_cast<size_t>(p)][static_cast<size_t>(j)]) nb.push_back(j);
    e.fill += static_cast<long>(nb.size());
    for (int a : nb)
      for (int b : nb) B[static_cast<size_t>(a)][static_cast<size_t>(b)] = 1;
    gone[static_cast<size_t>(p)] = 1;
  }
  return e;
}

// Random sparse SPD matrix: a random pattern with a dominant diagonal.
Eigen::MatrixXd random_spd(int n, double density, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0), c(0.0, 1.0);
  Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < i; ++j)
      if (c(rng) < density) A(i, j) = A(j, i) = u(rng);
  for (int i = 0; i < n; ++i) A(i, i) = 1.0 + A.row(i).cwiseAbs().sum() + c(rng);
  return A;
}

// A's entries as triplets: each off-diagonal pair once, in a random triangle, some split in two
// repeated parts; the diagonal sometimes in two parts.
std::vector<Trip> scatter(const Eigen::MatrixXd& A, std::mt19937& rng) {
  std::uniform_real_distribution<double> c(0.0, 1.0);
  std::vector<Trip> t;
  const int n = static_cast<int>(A.rows());
  for (int i = 0; i < n; ++i)
    for (int j = 0; j <= i; ++j) {
      if (A(i, j) == 0.0) continue;
      const bool up = c(rng) < 0.5;
      const int r = up ? j : i, q = up ? i : j;
      if (c(rng) < 0.3) {
        const double f = c(rng);
        t.emplace_back(r, q, f * A(i, j));
        t.emplace_back(r, q, (1.0 - f) * A(i, j));
      } else {
        t.emplace_back(r, q, A(i, j));
      }
    }
  std::shuffle(t.begin(), t.end(), rng);
  return t;
}

std::vector<std::vector<char>> pattern_of(const Eigen::MatrixXd& A) {
  const auto n = static_cast<size_t>(A.rows());
  std::vector<std::vector<char>> P(n, std::vector<char>(n, 0));
  for (size_t i = 0; i < n; ++i)
    for (size_t j = 0; j < n; ++j) P[i][j] = A(static_cast<Eigen::Index>(i), static_cast<Eigen::Index>(j)) != 0.0;
  return P;
}

// Cliques of a general pattern: one per off-diagonal entry, one per index (so that every
// index is listed).
void entry_cliques(const Eigen::MatrixXd& A, std::vector<int>& start, std::vector<int>& idx) {
  start.assign(1, 0);
  idx.clear();
  const int n = static_cast<int>(A.rows());
  for (int i = 0; i < n; ++i) {
    idx.push_back(i);
    start.push_back(static_cast<int>(idx.size()));
    for (int j = 0; j < i; ++j)
      if (A(i, j) != 0.0) {
        idx.push_back(i);
        idx.push_back(j);
        start.push_back(static_cast<int>(idx.size()));
      }
  }
}

// The factor's order of A's indices (order[k]: the index eliminated k-th) and its positions
// (pos[i]: the rank of index i): minimum degree on A's entry cliques when `minimum_degree`,
// else a random permutation.
void order_of(SparseLDLT& f, const Eigen::MatrixXd& A, bool minimum_degree, std::mt19937& rng, std::vector<int>& order,
              std::vector<int>& pos) {
  const int n = static_cast<int>(A.rows());
  order.resize(static_cast<size_t>(n));
  pos.resize(static_cast<size_t>(n));
  if (minimum_degree) {
    std::vector<int> start, idx;
    entry_cliques(A, start, idx);
    f.minimum_degree(n, static_cast<int>(start.size()) - 1, start.data(), idx.data(), order.data());
  } else {
    std::iota(order.begin(), order.end(), 0);
    std::shuffle(order.begin(), order.end(), rng);
  }
  for (int k = 0; k < n; ++k) pos[static_cast<size_t>(order[static_cast<size_t>(k)])] = k;
}

// Eigen's AMD order of A's pattern (the reference ordering).
std::vector<int> amd_order(const Eigen::MatrixXd& A) {
  const Eigen::SparseMatrix<double> S = A.sparseView();
  Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> pinv;
  Eigen::AMDOrdering<int> amd;
  amd(S, pinv);
  return std::vector<int>(pinv.indices().data(), pinv.indices().data() + A.rows());
}

bool is_permutation(const std::vector<int>& order, int n) {
  std::vector<int> s(order);
  std::sort(s.begin(), s.end());
  for (int k = 0; k < n; ++k)
    if (s[static_cast<size_t>(k)] != k) return false;
  return static_cast<int>(order.size()) == n;
}

void check_factor(SparseLDLT& f, const Eigen::MatrixXd& A, const std::vector<int>& order, std::mt19937& rng,
                  const char* what) {
  const int n = static_cast<int>(A.rows());
  std::vector<int> pos(static_cast<size_t>(n));
  for (int k = 0; k < n; ++k) pos[static_cast<size_t>(order[static_cast<size_t>(k)])] = k;
  const auto t = scatter(A, rng);
  CHECK(f.factor(n, t.data(), t.size(), pos.data()), std::string(what) + ": factor");
  CHECK(f.dropped() == 0, std::string(what) + ": no pivot dropped on an SPD matrix");
  Eigen::MatrixXd B(n, n);  // P A Pᵀ
  for (int i = 0; i < n; ++i)
    for (int j = 0; j < n; ++j) B(pos[static_cast<size_t>(i)], pos[static_cast<size_t>(j)]) = A(i, j);
  const Eigen::VectorXd d = dense_pivots(B);
  double err = 0.0;
  for (int k = 0; k < n; ++k) err = std::max(err, std::abs(f.pivot(k) - d[k]) / std::abs(d[k]));
  CHECK(err < 1e-11, std::string(what) + ": pivots against the dense LDLT, rel. err " + std::to_string(err));
  const Elim e = eliminate(pattern_of(A), order);
  CHECK(static_cast<long>(f.nnz_L()) == e.fill,
        std::string(what) + ": nnz(L) " + std::to_string(f.nnz_L()) + " against the graph's fill " + std::to_string(e.fill));
  Eigen::VectorXd b = Eigen::VectorXd::Random(n), x(n);
  f.solve(b.data(), x.data());
  const Eigen::VectorXd xr = A.llt().solve(b);
  CHECK((x - xr).norm() <= 1e-11 * (1.0 + xr.norm()), std::string(what) + ": solve against the dense Cholesky");
  Eigen::VectorXd y = b;
  f.solve(y.data(), y.data());  // in place
  CHECK((y - x).norm() == 0.0, std::string(what) + ": the solve in place");
}

}  // namespace

int main() {
  std::mt19937 rng(7);
  SparseLDLT f;  // one object throughout: buffers grown by larger matrices, reused by smaller
  // ---- random SPD matrices in three orders
  int md_not_worse = 0, cases = 0;
  long fill_md = 0, fill_amd = 0;
  for (int trial = 0; trial < 60; ++trial) {
    const int n = 1 + static_cast<int>(rng() % 40);
    const double density = 0.02 + 0.25 * (trial % 5) / 4.0;
    const Eigen::MatrixXd A = random_spd(n, density, rng);
    std::vector<int> natural(static_cast<size_t>(n)), shuffled, md(static_cast<size_t>(n));
    std::iota(natural.begin(), natural.end(), 0);
    shuffled = natural;
    std::shuffle(shuffled.begin(), shuffled.end(), rng);
    std::vector<int> start, idx;
    entry_cliques(A, start, idx);
    f.minimum_degree(n, static_cast<int>(start.size()) - 1, start.data(), idx.data(), md.data());
    CHECK(is_permutation(md, n), "minimum degree: a permutation");
    const Elim e = eliminate(pattern_of(A), md);
    fill_md += e.fill;
    fill_amd += eliminate(pattern_of(A), amd_order(A)).fill;
    check_factor(f, A, natural, rng, "natural order");
    check_factor(f, A, shuffled, rng, "random order");
    check_factor(f, A, md, rng, "minimum-degree order");
    ++cases;
    md_not_worse += e.fill <= eliminate(pattern_of(A), natural).fill ? 1 : 0;
  }
  std::printf("minimum degree no worse than the natural order on %d of %d random patterns; fill %ld against "
              "Eigen's AMD %ld\n", md_not_worse, cases, fill_md, fill_amd);
  CHECK(fill_md <= 1.05 * static_cast<double>(fill_amd), "random patterns: fill within 5% of AMD's");
  CHECK(md_not_worse == cases, "random patterns: fill no worse than the natural order's");
  // ---- closed forms: an arrowhead (hub 0) and a path in a scrambled numbering
  {
    const int n = 30;
    Eigen::MatrixXd A = Eigen::MatrixXd::Identity(n, n) * static_cast<double>(n);
    for (int i = 1; i < n; ++i) A(0, i) = A(i, 0) = 1.0;
    std::vector<int> start, idx, md(static_cast<size_t>(n));
    entry_cliques(A, start, idx);
    f.minimum_degree(n, static_cast<int>(start.size()) - 1, start.data(), idx.data(), md.data());
    CHECK(md.back() == 0 || md[static_cast<size_t>(n - 2)] == 0, "arrowhead: the hub among the last two");
    check_factor(f, A, md, rng, "arrowhead");
    CHECK(f.nnz_L() == static_cast<size_t>(n - 1), "arrowhead: no fill (n - 1 nonzeros)");
    std::vector<int> natural(static_cast<size_t>(n));
    std::iota(natural.begin(), natural.end(), 0);
    check_factor(f, A, natural, rng, "arrowhead, hub first");
    CHECK(f.nnz_L() == static_cast<size_t>(n * (n - 1) / 2), "arrowhead, hub first: L is full");
    std::vector<int> lab(static_cast<size_t>(n));
    std::iota(lab.begin(), lab.end(), 0);
    std::shuffle(lab.begin(), lab.end(), rng);
    Eigen::MatrixXd T = Eigen::MatrixXd::Identity(n, n) * 3.0;
    for (int i = 0; i + 1 < n; ++i)
      T(lab[static_cast<size_t>(i)], lab[static_cast<size_t>(i) + 1]) = T(lab[static_cast<size_t>(i) + 1], lab[static_cast<size_t>(i)]) = -1.0;
    entry_cliques(T, start, idx);
    f.minimum_degree(n, static_cast<int>(start.size()) - 1, start.data(), idx.data(), md.data());
    check_factor(f, T, md, rng, "path");
    CHECK(f.nnz_L() == static_cast<size_t>(n - 1), "path: no fill");
  }
  // ---- the block QP's pattern: rows on one or two robots, one clique per robot
  long rc_md = 0, rc_amd = 0;
  for (int trial = 0; trial < 20; ++trial) {
    const int robots = 3 + static_cast<int>(rng() % 12), rows = robots + static_cast<int>(rng() % (3 * robots));
    std::vector<int> ra, rb;
    for (int i = 0; i < rows; ++i) {
      const int a = static_cast<int>(rng() % static_cast<unsigned>(robots));
      int b = rng() % 3 == 0 ? -1 : static_cast<int>(rng() % static_cast<unsigned>(robots));
      if (b == a) b = -1;
      ra.push_back(a);
      rb.push_back(b);
    }
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(rows, 2 * robots);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < rows; ++i) {
      G(i, 2 * ra[static_cast<size_t>(i)]) = u(rng);
      G(i, 2 * ra[static_cast<size_t>(i)] + 1) = u(rng);
      if (rb[static_cast<size_t>(i)] >= 0) {
        G(i, 2 * rb[static_cast<size_t>(i)]) = u(rng);
        G(i, 2 * rb[static_cast<size_t>(i)] + 1) = u(rng);
      }
    }
    Eigen::MatrixXd A = G * G.transpose() + Eigen::MatrixXd::Identity(rows, rows);
    // the pattern of A is exactly the robot cliques' union (values that cancel are unlikely)
    std::vector<int> start(1, 0), idx, md(static_cast<size_t>(rows));
    for (int r = 0; r < robots; ++r) {
      for (int i = 0; i < rows; ++i)
        if (ra[static_cast<size_t>(i)] == r || rb[static_cast<size_t>(i)] == r) idx.push_back(i);
      start.push_back(static_cast<int>(idx.size()));
    }
    f.minimum_degree(rows, robots, start.data(), idx.data(), md.data());
    CHECK(is_permutation(md, rows), "robot cliques: a permutation");
    rc_md += eliminate(pattern_of(A), md).fill;
    rc_amd += eliminate(pattern_of(A), amd_order(A)).fill;
    check_factor(f, A, md, rng, "robot cliques");
  }
  std::printf("robot cliques: fill %ld against Eigen's AMD %ld\n", rc_md, rc_amd);
  CHECK(rc_md <= 1.05 * static_cast<double>(rc_amd), "robot cliques: fill within 5% of AMD's");
  // ---- singular and dependent: A = G Gᵀ with duplicated, zero and combined rows of G
  for (int trial = 0; trial < 40; ++trial) {
    const int cols = 2 + static_cast<int>(rng() % 10), rows = cols + static_cast<int>(rng() % 8);
    Eigen::MatrixXd G = Eigen::MatrixXd::Zero(rows, cols);
    std::uniform_real_distribution<double> u(-1.0, 1.0);
    for (int i = 0; i < rows; ++i) {
      const int kind = static_cast<int>(rng() % 6);
      if (i >= 2 && kind == 0) {
        G.row(i) = G.row(static_cast<Eigen::Index>(rng() % static_cast<unsigned>(i)));  // duplicate
      } else if (i >= 2 && kind == 1) {
        const auto a = static_cast<Eigen::Index>(rng() % static_cast<unsigned>(i)),
                   b = static_cast<Eigen::Index>(rng() % static_cast<unsigned>(i));
        G.row(i) = 0.5 * G.row(a) - 2.0 * G.row(b);  // a combination
      } else if (kind == 2 && trial % 4 == 0) {
        // a zero row
      } else {
        for (int j = 0; j < cols; ++j)
          if (rng() % 3 != 0) G(i, j) = u(rng);
      }
    }
    const Eigen::MatrixXd A = G * G.transpose();
    const int n = rows;
    std::vector<int> order, pos;
    order_of(f, A, trial % 2 == 0, rng, order, pos);
    const auto t = scatter(A, rng);
    const bool ok = f.factor(n, t.data(), t.size(), pos.data(), 1e-12);
    if (A.diagonal().maxCoeff() == 0.0) {
      CHECK(!ok, "a zero matrix is refused");
      continue;
    }
    CHECK(ok, "singular: factor");
    // reference: row order[k] is dependent when it adds nothing to the rank of the rows before it
    std::vector<int> kept;
    int dropped = 0;
    bool agree = true;
    Eigen::Index rank = 0;
    for (int k = 0; k < n; ++k) {
      const int r = order[static_cast<size_t>(k)];
      Eigen::MatrixXd sub(static_cast<Eigen::Index>(kept.size()) + 1, cols);
      for (size_t q = 0; q < kept.size(); ++q) sub.row(static_cast<Eigen::Index>(q)) = G.row(kept[q]);
      sub.row(static_cast<Eigen::Index>(kept.size())) = G.row(r);
      Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(sub);
      qr.setThreshold(1e-9);
      const bool dependent = qr.rank() == rank;
      const bool was_dropped = f.pivot(k) == 0.0;
      agree = agree && dependent == was_dropped;
      if (!dependent) kept.push_back(r), rank = qr.rank();
      dropped += dependent ? 1 : 0;
    }
    CHECK(agree, "singular: the dropped pivots are the rows dependent on those before them (trial " +
                     std::to_string(trial) + ")");
    CHECK(f.dropped() == dropped, "singular: the dropped count");
    if (!agree) continue;
    // the kept rows' pivots are the dense pivots of A without the dependent rows (same order)
    const auto nk = static_cast<Eigen::Index>(kept.size());
    Eigen::MatrixXd Ak(nk, nk);
    for (Eigen::Index a = 0; a < nk; ++a)
      for (Eigen::Index b = 0; b < nk; ++b) Ak(a, b) = A(kept[static_cast<size_t>(a)], kept[static_cast<size_t>(b)]);
    const Eigen::VectorXd dk = dense_pivots(Ak);
    double err = 0.0;
    for (int k = 0, q = 0; k < n; ++k)
      if (f.pivot(k) != 0.0) err = std::max(err, std::abs(f.pivot(k) - dk[q]) / std::abs(dk[q])), ++q;
    CHECK(err < 1e-8, "singular: the kept pivots against the dense LDLT of the kept rows, rel. err " + std::to_string(err));
    // the solve: the kept rows' system A_KK x_K = b_K, x = 0 on the dropped rows
    Eigen::VectorXd b = Eigen::VectorXd::Random(n), x(n);
    f.solve(b.data(), x.data());
    Eigen::VectorXd bk(nk), xk(nk);
    for (Eigen::Index a = 0; a < nk; ++a) bk[a] = b[kept[static_cast<size_t>(a)]], xk[a] = x[kept[static_cast<size_t>(a)]];
    const Eigen::VectorXd xr = Ak.ldlt().solve(bk);
    CHECK((xk - xr).norm() <= 1e-6 * (1.0 + xr.norm()), "singular: the solve of the kept rows");
    double off = 0.0;
    for (int k = 0; k < n; ++k)
      if (f.pivot(k) == 0.0) off = std::max(off, std::abs(x[order[static_cast<size_t>(k)]]));
    CHECK(off == 0.0, "singular: the dropped rows' components are 0");
  }
  // ---- refactoring into grown buffers: the same pivots as a fresh object
  {
    const Eigen::MatrixXd A = random_spd(25, 0.15, rng);
    std::vector<int> natural(25), pos(25);
    std::iota(natural.begin(), natural.end(), 0);
    std::iota(pos.begin(), pos.end(), 0);
    const auto t = scatter(A, rng);
    SparseLDLT fresh;
    CHECK(fresh.factor(25, t.data(), t.size(), pos.data()) && f.factor(25, t.data(), t.size(), pos.data()),
          "refactor: factor");
    bool same = fresh.nnz_L() == f.nnz_L();
    for (int k = 0; k < 25; ++k) same = same && fresh.pivot(k) == f.pivot(k);
    CHECK(same, "refactor: the same pivots and fill as a fresh factorization");
    CHECK(f.factor(0, t.data(), 0, pos.data()) && f.size() == 0, "an empty matrix");
  }
  // ---- block-diagonal matrices (several connected components, their indices interleaved):
  // solve_local on a right-hand side inside one or two components against the dense Cholesky,
  // exactly 0 on the other components, bit for bit solve's answer, in place too
  {
    int local_cases = 0;
    for (int trial = 0; trial < 40; ++trial) {
      const int nblocks = 2 + static_cast<int>(rng() % 6);
      std::vector<int> block;  // the component of each index, before the shuffle
      for (int b = 0; b < nblocks; ++b)
        for (int k = 1 + static_cast<int>(rng() % 12); k > 0; --k) block.push_back(b);
      const int n = static_cast<int>(block.size());
      std::vector<int> perm(static_cast<size_t>(n));
      std::iota(perm.begin(), perm.end(), 0);
      std::shuffle(perm.begin(), perm.end(), rng);  // index perm[k] holds the k-th of `block`
      std::vector<int> comp(static_cast<size_t>(n));
      for (int k = 0; k < n; ++k) comp[static_cast<size_t>(perm[static_cast<size_t>(k)])] = block[static_cast<size_t>(k)];
      const Eigen::MatrixXd R = random_spd(n, 0.5, rng);
      Eigen::MatrixXd A = Eigen::MatrixXd::Zero(n, n);
      for (int i = 0; i < n; ++i)
        for (int j = 0; j < n; ++j)
          if (comp[static_cast<size_t>(i)] == comp[static_cast<size_t>(j)]) A(i, j) = R(i, j);
      for (int i = 0; i < n; ++i) A(i, i) = 1.0 + A.row(i).cwiseAbs().sum();  // diagonally dominant
      std::vector<int> order, pos;
      order_of(f, A, trial % 2 == 0, rng, order, pos);
      const auto t = scatter(A, rng);
      CHECK(f.factor(n, t.data(), t.size(), pos.data()), "components: factor");
      const Eigen::LLT<Eigen::MatrixXd> llt(A);
      for (int rep = 0; rep < 6; ++rep) {
        // rep 0-3: entries in one or two components; rep 4: one entry; rep 5: every entry
        const int c1 = static_cast<int>(rng() % static_cast<unsigned>(nblocks));
        const int c2 = rep % 2 ? static_cast<int>(rng() % static_cast<unsigned>(nblocks)) : c1;
        Eigen::VectorXd b = Eigen::VectorXd::Zero(n);
        std::uniform_real_distribution<double> u(-1.0, 1.0);
        int first = -1;
        for (int i = 0; i < n; ++i) {
          const int c = comp[static_cast<size_t>(i)];
          if (rep == 5 || ((c == c1 || c == c2) && (rep == 4 ? first < 0 : rng() % 3 != 0))) {
            b[i] = u(rng);
            if (first < 0) first = i;
          }
        }
        Eigen::VectorXd x(n), xs(n);
        f.solve_local(b.data(), x.data());
        f.solve(b.data(), xs.data());
        const Eigen::VectorXd xr = llt.solve(b);
        CHECK((x - xr).norm() <= 1e-11 * (1.0 + xr.norm()), "components: solve_local against the dense Cholesky");
        CHECK((x - xs).cwiseAbs().maxCoeff() == 0.0, "components: solve_local is solve, bit for bit");
        bool zero = true;  // the components rhs does not touch
        for (int i = 0; i < n; ++i) {
          bool touched = false;
          for (int j = 0; j < n; ++j) touched = touched || (b[j] != 0.0 && comp[static_cast<size_t>(j)] == comp[static_cast<size_t>(i)]);
          if (!touched) zero = zero && x[i] == 0.0;
        }
        CHECK(zero, "components: exactly 0 on the components without right-hand side");
        Eigen::VectorXd y = b;
        f.solve_local(y.data(), y.data());
        CHECK((y - x).cwiseAbs().maxCoeff() == 0.0, "components: solve_local in place");
        ++local_cases;
      }
    }
    CHECK(local_cases == 240, "components: every case ran");
  }
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
