// Python bindings: Levels and the strict-hierarchy solver.
#include "common.hpp"

#include <nanobind/stl/pair.h>

#include <algorithm>
#include <cstdint>
#include <cstring>

namespace teamstack_py {

namespace {

// A read-only view of the values of a 1-D array-like, for the per-call setters: a contiguous
// float64 buffer (a numpy array) is read in place through the buffer protocol; anything else
// (lists, other dtypes, strided arrays) goes through as_array's conversion. Refuses more than
// one dimension.
class Values {
 public:
  Values(nb::handle h, const char* what) {
    PyObject* o = h.ptr();
    if (PyObject_CheckBuffer(o)) {
      if (PyObject_GetBuffer(o, &view_, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
        held_ = true;
        const char* f = view_.format ? view_.format : "B";
        if (view_.itemsize == 8 && (f[0] == 'd' || ((f[0] == '<' || f[0] == '=' || f[0] == '@') && f[1] == 'd'))) {
          set(static_cast<const double*>(view_.buf), static_cast<size_t>(view_.len / 8), view_.ndim, what);
          return;
        }
        PyBuffer_Release(&view_);
        held_ = false;
      } else {
        PyErr_Clear();
      }
    }
    array_ = as_array(h, what);
    set(array_.data(), array_.size(), static_cast<int>(array_.ndim()), what);
  }
  ~Values() {
    if (held_) PyBuffer_Release(&view_);
  }
  Values(const Values&) = delete;
  Values& operator=(const Values&) = delete;
  const double* data() const { return data_; }
  int size() const { return size_; }

 private:
  void set(const double* data, size_t size, int ndim, const char* what) {
    if (ndim > 1)
      throw_shape(std::string(what) + ": expected a 1-D array, got " + std::to_string(ndim) + " dimensions");
    data_ = data;
    size_ = static_cast<int>(size);
  }
  Py_buffer view_{};
  bool held_ = false;
  CArray array_;
  const double* data_ = nullptr;
  int size_ = 0;
};

// A Jacobian from Python: a C-contiguous 2-D float64 buffer (a numpy array) is read in place
// and copied into the column-major matrix by 2 x 2 tiles (two rows read contiguously, each
// pair of their entries written as one column's two entries), checking on the way that every
// value is finite (`checked`: then the caller need not check again); anything else goes
// through as_matrix's conversion (`checked` false).
Eigen::MatrixXd jacobian_of(nb::handle h, bool& checked) {
  checked = false;
  PyObject* o = h.ptr();
  if (PyObject_CheckBuffer(o)) {
    Py_buffer view{};
    if (PyObject_GetBuffer(o, &view, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) == 0) {
      const char* f = view.format ? view.format : "B";
      const bool f64 = view.itemsize == 8 && (f[0] == 'd' || ((f[0] == '<' || f[0] == '=' || f[0] == '@') && f[1] == 'd'));
      if (f64 && view.ndim == 2) {
        const Eigen::Index m = view.shape[0], n = view.shape[1];
        const double* a = static_cast<const double*>(view.buf);
        Eigen::MatrixXd M(m, n);
        double* d = M.data();
        // finite: an exponent field below all ones (integer tests, no dependency chain)
        std::uint64_t bad = 0;
        auto nonfinite = [](double x) {
          std::uint64_t b;
          std::memcpy(&b, &x, sizeof b);
          return static_cast<std::uint64_t>((b & 0x7FF0000000000000ULL) == 0x7FF0000000000000ULL);
        };
        Eigen::Index i = 0;
        for (; i + 2 <= m; i += 2) {
          const double* r0 = a + i * n;
          const double* r1 = r0 + n;
          for (Eigen::Index c = 0; c < n; ++c) {
            const double x = r0[c], y = r1[c];
            d[i + c * m] = x;
            d[i + 1 + c * m] = y;
            bad |= nonfinite(x) | nonfinite(y);
          }
        }
        for (; i < m; ++i)
          for (Eigen::Index c = 0; c < n; ++c) {
            const double x = a[i * n + c];
            d[i + c * m] = x;
            bad |= nonfinite(x);
          }
        PyBuffer_Release(&view);
        checked = bad == 0;  // else the validation finds and names the entry
        return M;
      }
      PyBuffer_Release(&view);
    } else {
      PyErr_Clear();
    }
  }
  return as_matrix(h, "jacobian");
}

// A 1-D level argument (rate, lower, upper) as as_vector gives it, read through Values.
Eigen::VectorXd vector_of(nb::handle h, const char* what) {
  const Values v(h, what);
  return Eigen::Map<const Eigen::VectorXd>(v.data(), v.size());
}

// The levels of a Python sequence as the solver takes them, without copying their arrays:
// each Level's arrays are swapped (pointers only) into `scratch`, a vector kept from call to
// call, for the duration of the call, and swapped back when it ends (also when it throws).
// The solve holds the GIL and calls no Python code, so no Python code sees a Level while its
// arrays are lent out; their memory is never freed or moved meanwhile (views of them stay
// valid). A Level listed twice is copied the second time. Scratch copies over kKeepValues
// values are released at the end of the call.
constexpr size_t kKeepValues = size_t{1} << 16;

struct LevelList {
  explicit LevelList(nb::handle seq) : levels(scratch()) {
    PyObject* fast = PySequence_Fast(seq.ptr(), "levels: expected a sequence of teamstack.Level");
    if (!fast) throw nb::python_error();
    nb::object hold = nb::steal(fast);
    const Py_ssize_t p = PySequence_Fast_GET_SIZE(fast);
    PyObject** items = PySequence_Fast_ITEMS(fast);
    levels.resize(static_cast<size_t>(p));
    lent_.clear();
    size_t values = 0;
    for (Py_ssize_t k = 0; k < p; ++k) {
      nb::handle item(items[k]);
      if (!nb::isinstance<Level>(item)) {
        restore();
        release();
        throw nb::type_error(("levels[" + std::to_string(k) + "]: expected a teamstack.Level, got " +
                              nb::cast<std::string>(nb::str(nb::handle(item.type()).attr("__name__"))))
                                 .c_str());
      }
      Level* L = nb::inst_ptr<Level>(item);
      Level& dst = levels[static_cast<size_t>(k)];
      bool twice = false;
      for (const auto& e : lent_) twice = twice || e.second == L;
      if (twice) {  // its arrays are lent out already: a copy of them
        dst = levels[static_cast<size_t>(std::find_if(lent_.begin(), lent_.end(), [L](const auto& e) {
                                            return e.second == L;
                                          })->first)];
        values += static_cast<size_t>(dst.jacobian.size() + dst.rate.size() + dst.lower.size() + dst.upper.size());
        continue;
      }
      swap_arrays(dst, *L);
      dst.damping = L->damping;
      lent_.emplace_back(static_cast<size_t>(k), L);
    }
    keep = values <= kKeepValues;
  }
  ~LevelList() {
    restore();
    if (!keep) release();
  }
  void restore() {
    for (const auto& e : lent_) swap_arrays(levels[e.first], *e.second);
    lent_.clear();
  }
  void release() { std::vector<Level>().swap(levels); }
  LevelList(const LevelList&) = delete;
  LevelList& operator=(const LevelList&) = delete;
  static void swap_arrays(Level& a, Level& b) {
    a.jacobian.swap(b.jacobian);
    a.rate.swap(b.rate);
    a.lower.swap(b.lower);
    a.upper.swap(b.upper);
  }
  static std::vector<Level>& scratch() {
    thread_local std::vector<Level> s;
    return s;
  }
  std::vector<Level>& levels;
  bool keep = true;

 private:
  std::vector<std::pair<size_t, Level*>>& lent_ = lent_list();
  static std::vector<std::pair<size_t, Level*>>& lent_list() {
    thread_local std::vector<std::pair<size_t, Level*>> s;
    return s;
  }
};

}  // namespace

void bind_solver(nb::module_& m) {
  // ------------------------------------------------------------ solver
  nb::class_<Level>(m, "Level",
                    "One priority level: Jacobian J (m, n) and either equality rows J q̇ = rate (rate: m values)\n"
                    "or two-sided bounds lower <= J q̇ <= upper (keyword arguments, m values each; either may be\n"
                    "omitted for an unbounded side, entries may be ±inf, lower = upper makes an equality row);\n"
                    "damping λ >= 0 adds λ²‖q̇ − q̇_above‖² to the level's problem.")
      .def("__init__",
           [](Level* self, nb::handle J, nb::handle rate, double damping, nb::handle lower, nb::handle upper) {
             bool checked = false;
             Eigen::MatrixXd Jm = jacobian_of(J, checked);
             const bool bounded = !lower.is_none() || !upper.is_none();
             if (bounded && !rate.is_none())
               throw_invalid("Level: expected either rate (equality rows) or lower/upper (bounds), got both; "
                             "write an equality row of a bounded level as lower = upper");
             if (!bounded) {
               if (rate.is_none())
                 throw_invalid("Level: expected rate (equality rows) or lower/upper (bounds), got neither");
               new (self) Level(std::move(Jm), vector_of(rate, "rate"), damping, /*check_jacobian=*/!checked);
               return;
             }
             Eigen::VectorXd lo, hi;
             if (!lower.is_none()) lo = vector_of(lower, "lower");
             if (!upper.is_none()) hi = vector_of(upper, "upper");
             if (lo.size() == 0 && hi.size() == 0 && Jm.rows() > 0)
               throw_shape("Level: lower/upper: expected one value per Jacobian row, got empty arrays");
             if (lo.size() == 0 && hi.size() == 0) hi = Eigen::VectorXd::Constant(0, 0.0);
             new (self)
                 Level(Level::bounds(std::move(Jm), std::move(lo), std::move(hi), damping, /*check_jacobian=*/!checked));
           },
           "jacobian"_a.none(), "rate"_a.none() = nb::none(), "damping"_a = 0.0, nb::kw_only(),
           "lower"_a.none() = nb::none(), "upper"_a.none() = nb::none())
      // read-only views: a Level is validated once, when it is made (the solves then check only
      // that the levels' column counts agree)
      .def_prop_ro("jacobian", [](nb::handle self) {
        const Level& L = *nb::inst_ptr<Level>(self);
        const size_t m = static_cast<size_t>(L.jacobian.rows()), n = static_cast<size_t>(L.jacobian.cols());
        return nb::ndarray<nb::numpy, const double, nb::ndim<2>>(L.jacobian.data(), {m, n}, self,
                                                                  {1, static_cast<int64_t>(m)});
      }, "The level's Jacobian, shape (m, n) (read-only).")
      .def_prop_ro("rate", [](nb::handle self) {
        const Level& L = *nb::inst_ptr<Level>(self);
        return nb::ndarray<nb::numpy, const double, nb::ndim<1>>(L.rate.data(), {static_cast<size_t>(L.rate.size())},
                                                                  self);
      }, "Equality targets (empty for a level given by bounds; read-only).")
      .def_ro("damping", &Level::damping, "Damping λ >= 0.")
      .def_prop_ro("lower", [](const Level& L) {
        Eigen::VectorXd v(L.jacobian.rows());
        for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = L.lo(static_cast<int>(i));
        return v;
      }, "Lower bound per row (the rate for an equality level, −inf where unbounded).")
      .def_prop_ro("upper", [](const Level& L) {
        Eigen::VectorXd v(L.jacobian.rows());
        for (Eigen::Index i = 0; i < v.size(); ++i) v[i] = L.hi(static_cast<int>(i));
        return v;
      }, "Upper bound per row (the rate for an equality level, +inf where unbounded).")
      .def_prop_ro("bounded", &Level::bounded, "True when the level was given by lower/upper bounds.")
      .def("__repr__", [](const Level& L) {
        return "Level(rows=" + std::to_string(L.jacobian.rows()) + ", cols=" + std::to_string(L.jacobian.cols()) +
               ", damping=" + std::to_string(L.damping) + (L.bounded() ? ", bounded" : "") + ")";
      });
  nb::class_<LevelReport>(m, "LevelReport", "Per-level outcome of a hierarchy solve.")
      .def_ro("rows", &LevelReport::rows, "Rows of the level.")
      .def_ro("rank", &LevelReport::rank,
              "Directions the level fixes for the levels below (rank of J_k Q_{k−1} for an equality level).")
      .def_ro("residual", &LevelReport::residual, "‖violation‖ at the final q̇ (‖J_k q̇ − ė*_k‖ for equality rows).")
      .def_ro("slack_norm", &LevelReport::slack_norm, "The level's optimal violation ‖w_k‖ when it was solved.")
      .def_prop_ro("active", [](const LevelReport& r) { return r.active; },
                   "Inequality rows at or beyond a bound at the final q̇.")
      .def_ro("iterations", &LevelReport::iterations, "Active-set iterations of the level.")
      .def_ro("hit_cap", &LevelReport::hit_cap, "The level stopped at the iteration cap.")
      .def("__repr__", [](const LevelReport& r) {
        std::ostringstream s;
        s << "LevelReport(rows=" << r.rows << ", rank=" << r.rank << ", residual=" << r.residual
          << ", slack_norm=" << r.slack_norm << ", active=" << r.active.size() << " rows, iterations=" << r.iterations
          << (r.hit_cap ? ", hit_cap" : "") << ")";
        return s.str();
      });
  nb::class_<HierarchyResult>(m, "HierarchyResult", "Solution of a hierarchy: .qdot (n,) and .levels.")
      .def_ro("qdot", &HierarchyResult::qdot, "The solution q̇, shape (n,).")
      .def_ro("levels", &HierarchyResult::levels, "One LevelReport per level, in priority order.")
      .def_ro("fast_path", &HierarchyResult::fast_path,
              "The answer came from the fast path (one sparse QP, docs/design.md#fast-path).")
      .def_ro("least_violation", &HierarchyResult::least_violation,
              "The fast path answered after its least-violation step: an inequality level above the first\n"
              "equality level had no common point with the levels above it; its optimal slack was computed\n"
              "on the sparse rows, KKT-certified, and its bounds relaxed by it (docs/design.md#fast-path).")
      .def_ro("fast_path_fallback", &HierarchyResult::fast_path_fallback,
              "The fast path applied but could not answer (its QP hit its cap, or a level's least violation\n"
              "was not certified): the general lexicographic path gave the answer.")
      .def_prop_ro("fallback_reason",
                   [](const HierarchyResult& r) -> std::optional<std::string> {
                     if (!r.fallback_reason) return std::nullopt;
                     return std::string(r.fallback_reason);
                   },
                   "With fast_path_fallback: why the fast path gave way (None otherwise).");
  auto make_options = [](double rank_tolerance, double absolute_tolerance, int max_iterations, double slack_tolerance,
                         bool fast_path) {
    SolverOptions o;
    o.rank_tolerance = rank_tolerance;
    o.absolute_tolerance = absolute_tolerance;
    o.max_iterations = max_iterations;
    o.slack_tolerance = slack_tolerance;
    o.fast_path = fast_path;
    o.validate();
    return o;
  };
  m.def("solve_hierarchy",
        [make_options](nb::handle levels, double rank_tolerance, double absolute_tolerance, int max_iterations,
                       double slack_tolerance, bool fast_path) {
          const SolverOptions o =
              make_options(rank_tolerance, absolute_tolerance, max_iterations, slack_tolerance, fast_path);
          LevelList list(levels);
          return solve_hierarchy(list.levels, o, /*values_checked=*/true);
        },
        "levels"_a, "rank_tolerance"_a = defaults::rank_tolerance, "absolute_tolerance"_a = defaults::absolute_tolerance,
        "max_iterations"_a = 0, "slack_tolerance"_a = SolverOptions{}.slack_tolerance, "fast_path"_a = true,
        nb::sig("def solve_hierarchy(levels: collections.abc.Sequence[Level], rank_tolerance: float = 1e-10, "
                "absolute_tolerance: float = 1e-12, max_iterations: int = 0, slack_tolerance: float = 1e-09, "
                "fast_path: bool = True) -> HierarchyResult"),
        "Solve the strict hierarchy; levels[0] has the highest priority. Equality levels follow eqs. (8)-(9);\n"
        "levels with bounds are solved lexicographically (docs/design.md#inequalities).");
  nb::class_<HierarchySolver>(m, "HierarchySolver",
                              "A reusable solver: keeps its workspace and, for levels with bounds, the active sets of\n"
                              "its last solve, from which the next solve starts (warm start). The options are those of solve_hierarchy.")
      .def("__init__",
           [make_options](HierarchySolver* self, double rank_tolerance, double absolute_tolerance, int max_iterations,
                          double slack_tolerance, bool fast_path) {
             new (self) HierarchySolver(
                 make_options(rank_tolerance, absolute_tolerance, max_iterations, slack_tolerance, fast_path));
           },
           "rank_tolerance"_a = defaults::rank_tolerance, "absolute_tolerance"_a = defaults::absolute_tolerance,
           "max_iterations"_a = 0, "slack_tolerance"_a = SolverOptions{}.slack_tolerance, "fast_path"_a = true)
      .def("solve",
           [](HierarchySolver& s, nb::handle levels) {
             if (levels.is_none()) return HierarchyResult(s.solve_prepared());
             LevelList list(levels);
             return s.solve(list.levels, /*values_checked=*/true);
           },
           "levels"_a = nb::none(),
           nb::sig("def solve(self, levels: collections.abc.Sequence[Level] | None = None) -> HierarchyResult"),
           "Solve the given levels, or with no argument the prepared ones (prepare(), set_bounds(), set_rate()).")
      .def("prepare", [](HierarchySolver& s, std::vector<Level> levels) { s.prepare(std::move(levels)); }, "levels"_a,
           "Keep a copy of the levels for solve() without arguments; their bounds and rates can then be changed\n"
           "in place (set_bounds, set_rate), and what depends only on the Jacobians is reused between solves.")
      .def("set_bounds",
           [](HierarchySolver& s, int level, nb::handle lower, nb::handle upper) {
             const bool has_lo = !lower.is_none(), has_hi = !upper.is_none();
             std::optional<Values> lo, hi;
             if (has_lo) lo.emplace(lower, "lower");
             if (has_hi) hi.emplace(upper, "upper");
             s.set_bounds(level, has_lo ? lo->data() : nullptr, has_lo ? lo->size() : 0, has_hi ? hi->data() : nullptr,
                          has_hi ? hi->size() : 0);
           },
           "level"_a, "lower"_a.none() = nb::none(), "upper"_a.none() = nb::none(),
           "Replace the bounds of a prepared bounded level (numbered from 1; None keeps that side).")
      .def("set_rate",
           [](HierarchySolver& s, int level, nb::handle rate) {
             Values r(rate, "rate");
             s.set_rate(level, r.data(), r.size());
           },
           "level"_a, "rate"_a.none(), "Replace the rates of a prepared equality level (numbered from 1).")
      .def_prop_ro("prepared", [](const HierarchySolver& s) { return s.prepared(); }, "The prepared levels (copies).")
      .def("reset_warm_start", &HierarchySolver::reset_warm_start, "Forget the active sets of the last solve.");

  // ------------------------------------------------------------ SparseQP
  nb::class_<SparseQPReport>(m, "SparseQPReport", "Outcome of a SparseQP solve.")
      .def_ro("iterations", &SparseQPReport::iterations, "Iterations of the last solve.")
      .def_ro("infeasible", &SparseQPReport::infeasible, "The bounds have no common point.")
      .def_ro("hit_cap", &SparseQPReport::hit_cap, "Stopped at max_iterations.")
      .def_prop_ro("rows", [](const SparseQPReport& r) { return r.rows; }, "Working-set rows at the end.")
      .def_prop_ro("sides", [](const SparseQPReport& r) { return std::vector<int>(r.sides.begin(), r.sides.end()); },
                   "Their held sides: +1 upper, -1 lower.")
      .def_prop_ro("multipliers", [](const SparseQPReport& r) { return r.multipliers; },
                   "Their multipliers λ >= 0: Hx − Jᵀt = Σ λ_i (−side_i) a_i.");
  auto to_csr = [](nb::handle M, const char* what, int cols) {
    Eigen::MatrixXd D = as_matrix(M, what);
    if (cols >= 0 && D.cols() != cols) {
      std::ostringstream s;
      s << what << ": expected " << cols << " columns, got " << D.cols();
      throw_shape(s.str());
    }
    require_finite(D, what);
    SparseRows R;
    R.clear(static_cast<int>(D.cols()));
    for (Eigen::Index i = 0; i < D.rows(); ++i) R.push_dense_row(D, static_cast<int>(i));
    return R;
  };
  nb::class_<SparseQP>(m, "SparseQP",
                       "min ½‖J x − t‖² subject to lower <= A x <= upper, J of full column rank: the dual active-set\n"
                       "kernel of the fast path (cpp/include/teamstack/sparse_qp.hpp). Keeps its working set between\n"
                       "solves (warm start). Arrays are dense here; the C++ interface takes sparse rows.")
      .def("__init__",
           [](SparseQP* self, int max_iterations) {
             if (max_iterations < 0) throw_invalid("max_iterations: expected >= 0 (0: automatic)");
             SparseQPOptions o;
             o.max_iterations = max_iterations;
             new (self) SparseQP(o);
           },
           "max_iterations"_a = 0)
      .def("set_objective",
           [to_csr](SparseQP& s, nb::handle J) {
             if (!s.set_objective(to_csr(J, "J", -1)))
               throw_invalid("J: expected full column rank (JᵀJ positive definite)");
           },
           "J"_a, "The objective ½‖J x − t‖² (J: 2-D array of full column rank; refused otherwise).")
      .def("set_identity_objective", &SparseQP::set_identity_objective, "n"_a, "The objective ½‖x − t‖² on n columns.")
      .def("solve",
           [to_csr](SparseQP& s, nb::handle A, nb::handle lower, nb::handle upper, nb::handle t) {
             if (!s.has_objective()) throw_invalid("SparseQP.solve: set an objective first");
             SparseRows R = to_csr(A, "A", s.cols());
             Eigen::VectorXd lo = as_vector(lower, "lower"), hi = as_vector(upper, "upper"), tv = as_vector(t, "t");
             if (lo.size() != R.rows() || hi.size() != R.rows()) throw_shape("lower/upper: expected one value per row of A");
             if (tv.size() != s.objective_rows()) throw_shape("t: expected one value per row of J");
             require_finite(tv, "t");
             for (int i = 0; i < R.rows(); ++i)
               if (std::isnan(lo[i]) || std::isnan(hi[i]) || lo[i] > hi[i])
                 throw_invalid("lower/upper: expected lower <= upper (no nan) in row " + std::to_string(i));
             Eigen::VectorXd x(s.cols());
             SparseQPReport rep;
             s.solve(R, lo.data(), hi.data(), tv.data(), x.data(), rep);
             return std::make_pair(x, rep);
           },
           "A"_a, "lower"_a, "upper"_a, "t"_a,
           "Returns (x, report). t: one value per row of J (n values for the identity objective).")
      .def("reset_warm_start", &SparseQP::reset_warm_start, "Forget the working set of the last solve.");
}

}  // namespace teamstack_py
