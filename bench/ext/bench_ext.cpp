// teamstack_bench: timing loops for the benchmarks in bench/, kept out of the
// teamstack module. Built only for benchmarks (CMake option TEAMSTACK_BUILD_BENCH,
// scripts/build-bench.sh); it works on the objects of teamstack._core of the same
// source tree (Controller, Level), which must be imported first.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <nanobind/stl/map.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>
#include <vector>

#include <Eigen/OrderingMethods>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseCore>

#include "../../cpp/src/block_qp.hpp"
#include "../../cpp/src/sparse_ldlt.hpp"

#include "teamstack/controller.hpp"
#include "teamstack/defaults.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/solver.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace teamstack;

namespace {

using Clock = std::chrono::steady_clock;

double ns_since(Clock::time_point a, int calls) {
  return std::chrono::duration<double, std::nano>(Clock::now() - a).count() / calls;
}

void check_counts(int repeats, int batch) {
  if (repeats < 1 || batch < 1) throw_invalid("repeats, batch: expected integers >= 1");
}

// The base matrices the block QP factors while a controller steps (every stride-th, at most limit).
struct Base {
  int n = 0;
  std::vector<Eigen::Triplet<double>> entries;
  std::vector<int> start, idx, pos, rows;
  bool fresh = false;
};
std::vector<Base> g_bases;
int g_seen = 0, g_total = 0, g_stride = 1, g_limit = 0;

void record_base(int n, const Eigen::Triplet<double>* e, size_t count, int ncl, const int* start, const int* idx,
                 const int* pos, const int* rows, bool fresh) {
  // a run of consecutive bases from a fresh order on (every stride-th run), so that the order
  // the block QP used before (AMD on a solve's first base, that rank order later) can be replayed
  static bool taking = false;
  ++g_total;
  if (fresh) taking = g_seen++ % g_stride == 0 && static_cast<int>(g_bases.size()) < g_limit;
  if (!taking) return;
  Base b;
  b.n = n;
  b.entries.assign(e, e + count);
  b.start.assign(start, start + ncl + 1);
  b.idx.assign(idx + start[0], idx + start[ncl]);
  for (int& v : b.start) v -= start[0];
  b.pos.assign(pos, pos + n);
  b.rows.assign(rows, rows + n);
  b.fresh = fresh;
  g_bases.push_back(std::move(b));
}

// Best of `reps` runs of f, in µs.
template <class F>
double best_us(int reps, F&& f) {
  double best = 1e300;
  for (int r = 0; r < reps; ++r) {
    const auto a = Clock::now();
    f();
    best = std::min(best, std::chrono::duration<double, std::micro>(Clock::now() - a).count());
  }
  return best;
}

}  // namespace

NB_MODULE(teamstack_bench, m) {
  m.doc() = "Timing loops in C++ for bench/ (not part of the teamstack API).";
  m.attr("core_version") = version();

  m.def("solve_loop",
        [](const std::vector<Level>& levels, int repeats, int batch) {
          check_counts(repeats, batch);
          HierarchySolver solver;
          HierarchyResult res = solver.solve(levels);  // validates once, sizes the result
          std::vector<double> per_call(static_cast<size_t>(repeats));
          for (int r = 0; r < repeats; ++r) {
            const auto a = Clock::now();
            for (int b = 0; b < batch; ++b) solver.solve_unchecked(levels, res);
            per_call[static_cast<size_t>(r)] = ns_since(a, batch);
          }
          return per_call;
        },
        "levels"_a, "repeats"_a = 50, "batch"_a = 1000,
        "Time solve_hierarchy(levels) in a C++ loop: ns per call, one value per batch.");

  m.def("step_loop",
        [](Controller& c, double t0, double dt, nb::ndarray<const double, nb::c_contig, nb::device::cpu> q,
           int repeats, int batch) {
          check_counts(repeats, batch);
          if (q.size() != static_cast<size_t>(2 * c.num_robots()))
            throw_shape("positions: expected " + std::to_string(2 * c.num_robots()) + " values");
          std::vector<double> out(q.size());
          std::vector<double> per_call(static_cast<size_t>(repeats));
          double t = t0;
          for (int r = 0; r < repeats; ++r) {
            const auto a = Clock::now();
            for (int b = 0; b < batch; ++b) c.step(t, q.data(), out.data());
            per_call[static_cast<size_t>(r)] = ns_since(a, batch);
            t += dt;
          }
          return per_call;
        },
        "controller"_a, "t"_a, "dt"_a, "positions"_a, "repeats"_a = 50, "batch"_a = 1000,
        "Time controller.step at fixed positions (C-contiguous float64, (N, 2) or (2N,)) in a C++ loop: "
        "ns per call, one value per batch (t advances by dt between batches).");

  m.def("crowd_factor_comparison",
        [](Controller& c, nb::ndarray<const double, nb::c_contig, nb::device::cpu> q0,
           nb::ndarray<const double, nb::c_contig, nb::device::cpu> th0, int steps, double dt, int stride, int limit,
           int reps) {
          const int N = c.num_robots();
          if (q0.size() != static_cast<size_t>(2 * N) || th0.size() != static_cast<size_t>(N))
            throw_shape("positions (2N) and headings (N) expected");
          if (steps < 1 || stride < 1 || limit < 1 || reps < 1) throw_invalid("steps, stride, limit, reps: expected >= 1");
          // the closed loop (points integrated, headings along the motion), bases recorded
          g_bases.clear();
          g_seen = 0;
          g_total = 0;
          g_stride = stride;
          g_limit = limit;
          std::vector<double> q(q0.data(), q0.data() + 2 * N), th(th0.data(), th0.data() + N), u(q.size());
          detail::base_observer = record_base;
          for (int k = 0; k < steps; ++k) {
            c.step(dt * k, q.data(), u.data(), th.data());
            for (int i = 0; i < N; ++i) {
              if (std::hypot(u[2 * i], u[2 * i + 1]) > 1e-3) th[i] = std::atan2(u[2 * i + 1], u[2 * i]);
              q[2 * i] += dt * u[2 * i];
              q[2 * i + 1] += dt * u[2 * i + 1];
            }
          }
          detail::base_observer = nullptr;
          // each base: teamstack's LDLᵀ in the order the controller used, and with a fresh
          // minimum degree; Eigen's AMD + SimplicialLDLT (as before) with its own order
          std::map<std::string, double> r;
          r["bases"] = static_cast<double>(g_bases.size());
          r["solves"] = g_seen;
          r["seen"] = g_total;
          detail::SparseLDLT f;
          Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::AMDOrdering<int>> eig;
          Eigen::SparseMatrix<double> M, full;
          Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>, Eigen::Lower, Eigen::NaturalOrdering<int>> nat;
          std::vector<int> order, pos;
          std::map<int, int> rank;  // the previous code's rank per row (AMD on the solve's first base)
          int nranked = 0;
          std::vector<Eigen::Triplet<double>> perm;
          for (const Base& b : g_bases) {
            // as before: AMD on a solve's first base, that rank order later (rows new since then
            // last, in base order); Eigen's SimplicialLDLT in that order (NaturalOrdering)
            std::vector<int> ord(static_cast<size_t>(b.n));
            r["us_before"] += best_us(reps, [&] {
              if (b.fresh) {
                M.resize(b.n, b.n);
                M.setFromTriplets(b.entries.begin(), b.entries.end());
                full = M.selfadjointView<Eigen::Lower>();
                Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, int> pinv;
                Eigen::AMDOrdering<int> amd;
                amd(full, pinv);
                rank.clear();
                for (int k = 0; k < b.n; ++k) {
                  ord[static_cast<size_t>(pinv.indices()[k])] = k;
                  rank[b.rows[static_cast<size_t>(pinv.indices()[k])]] = k;
                }
                nranked = b.n;
              } else {
                std::vector<std::pair<int, int>> byrank;
                int k = 0;
                for (int u = 0; u < b.n; ++u) {
                  const auto it = rank.find(b.rows[static_cast<size_t>(u)]);
                  if (it != rank.end() && it->second < nranked) byrank.emplace_back(it->second, u);
                }
                std::sort(byrank.begin(), byrank.end());
                std::vector<char> seen(static_cast<size_t>(b.n), 0);
                for (const auto& pr : byrank) ord[static_cast<size_t>(pr.second)] = k++, seen[static_cast<size_t>(pr.second)] = 1;
                for (int u = 0; u < b.n; ++u)
                  if (!seen[static_cast<size_t>(u)]) ord[static_cast<size_t>(u)] = k++;
              }
              perm.clear();
              for (const auto& t : b.entries) {
                const int a = ord[static_cast<size_t>(t.row())], c2 = ord[static_cast<size_t>(t.col())];
                perm.emplace_back(std::max(a, c2), std::min(a, c2), t.value());
              }
              M.resize(b.n, b.n);
              M.setFromTriplets(perm.begin(), perm.end());
              nat.analyzePattern(M);
              nat.factorize(M);
            });
            {
              const Eigen::SparseMatrix<double> Ln = nat.matrixL();
              r["nnz_before"] += static_cast<double>(Ln.nonZeros() - b.n);
            }
            r["rows_sum"] += b.n;
            r["rows_max"] = std::max(r["rows_max"], static_cast<double>(b.n));
            order.resize(static_cast<size_t>(b.n));
            pos.resize(static_cast<size_t>(b.n));
            r["us_used"] += best_us(reps, [&] {  // the ordering on a solve's first base, the factorization
              if (b.fresh)
                f.minimum_degree(b.n, static_cast<int>(b.start.size()) - 1, b.start.data(), b.idx.data(), order.data());
              f.factor(b.n, b.entries.data(), b.entries.size(), b.pos.data());
            });
            r["nnz_used"] += static_cast<double>(f.nnz_L());
            r["us_md_fresh"] += best_us(reps, [&] {
              f.minimum_degree(b.n, static_cast<int>(b.start.size()) - 1, b.start.data(), b.idx.data(), order.data());
              for (int k = 0; k < b.n; ++k) pos[static_cast<size_t>(order[static_cast<size_t>(k)])] = k;
              f.factor(b.n, b.entries.data(), b.entries.size(), pos.data());
            });
            r["us_md_only"] += best_us(reps, [&] {
              f.minimum_degree(b.n, static_cast<int>(b.start.size()) - 1, b.start.data(), b.idx.data(), order.data());
            });
            r["nnz_md_fresh"] += static_cast<double>(f.nnz_L());
            r["us_eigen_amd"] += best_us(reps, [&] {
              M.resize(b.n, b.n);
              M.setFromTriplets(b.entries.begin(), b.entries.end());
              eig.compute(M);
            });
            const Eigen::SparseMatrix<double> Lm = eig.matrixL();
            r["nnz_eigen_amd"] += static_cast<double>(Lm.nonZeros() - b.n);  // strictly lower part
          }
          return r;
        },
        "controller"_a, "positions"_a, "headings"_a, "steps"_a, "dt"_a = 0.033, "stride"_a = 1, "limit"_a = 400,
        "reps"_a = 3,
        "Run the controller's closed loop from positions/headings for `steps` periods, record every stride-th "
        "solve's base matrices its block QP factors (at most limit), and compare on them: teamstack's sparse LDLT "
        "in the order the controller used and with a fresh minimum degree, the previous scheme (Eigen's AMD on a "
        "solve's first base, that rank order later, SimplicialLDLT) and Eigen's AMD + SimplicialLDLT on each "
        "base (nnz(L) summed, best-of-reps time in µs summed).");
}
