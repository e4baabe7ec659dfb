// Python bindings: Levels and the strict-hierarchy solver.
#include "common.hpp"

namespace teamstack_py {

void bind_solver(nb::module_& m) {
  // ------------------------------------------------------------ solver
  nb::class_<Level>(m, "Level",
                    "One priority level: Jacobian J (m, n) and either equality rows J q̇ = rate (rate: m values)\n"
                    "or two-sided bounds lower <= J q̇ <= upper (keyword arguments, m values each; either may be\n"
                    "omitted for an unbounded side, entries may be ±inf, lower = upper makes an equality row);\n"
                    "damping λ >= 0 adds λ²‖q̇ − q̇_above‖² to the level's problem.")
      .def("__init__",
           [](Level* self, nb::handle J, nb::handle rate, double damping, nb::handle lower, nb::handle upper) {
             Eigen::MatrixXd Jm = as_matrix(J, "jacobian");
             const bool bounded = !lower.is_none() || !upper.is_none();
             if (bounded && !rate.is_none())
               throw_invalid("Level: expected either rate (equality rows) or lower/upper (bounds), got both; "
                             "write an equality row of a bounded level as lower = upper");
             if (!bounded) {
               if (rate.is_none())
                 throw_invalid("Level: expected rate (equality rows) or lower/upper (bounds), got neither");
               new (self) Level(std::move(Jm), as_vector(rate, "rate"), damping);
               return;
             }
             Eigen::VectorXd lo, hi;
             if (!lower.is_none()) lo = as_vector(lower, "lower");
             if (!upper.is_none()) hi = as_vector(upper, "upper");
             if (lo.size() == 0 && hi.size() == 0 && Jm.rows() > 0)
               throw_shape("Level: lower/upper: expected one value per Jacobian row, got empty arrays");
             if (lo.size() == 0 && hi.size() == 0) hi = Eigen::VectorXd::Constant(0, 0.0);
             new (self) Level(Level::bounds(std::move(Jm), std::move(lo), std::move(hi), damping));
           },
           "jacobian"_a.none(), "rate"_a.none() = nb::none(), "damping"_a = 0.0, nb::kw_only(),
           "lower"_a.none() = nb::none(), "upper"_a.none() = nb::none())
      .def_ro("jacobian", &Level::jacobian, "The level's Jacobian, shape (m, n).")
      .def_ro("rate", &Level::rate, "Equality targets (empty for a level given by bounds).")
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
      .def_ro("levels", &HierarchyResult::levels, "One LevelReport per level, in priority order.");
  auto make_options = [](double rank_tolerance, double absolute_tolerance, int max_iterations, double slack_tolerance) {
    SolverOptions o;
    o.rank_tolerance = rank_tolerance;
    o.absolute_tolerance = absolute_tolerance;
    o.max_iterations = max_iterations;
    o.slack_tolerance = slack_tolerance;
    o.validate();
    return o;
  };
  m.def("solve_hierarchy",
        [make_options](const std::vector<Level>& levels, double rank_tolerance, double absolute_tolerance,
                       int max_iterations, double slack_tolerance) {
          return solve_hierarchy(levels, make_options(rank_tolerance, absolute_tolerance, max_iterations, slack_tolerance));
        },
        "levels"_a, "rank_tolerance"_a = defaults::rank_tolerance, "absolute_tolerance"_a = defaults::absolute_tolerance,
        "max_iterations"_a = 0, "slack_tolerance"_a = SolverOptions{}.slack_tolerance,
        "Solve the strict hierarchy; levels[0] has the highest priority. Equality levels follow eqs. (8)-(9);\n"
        "levels with bounds are solved lexicographically (docs/design.md#inequalities).");
  nb::class_<HierarchySolver>(m, "HierarchySolver",
                              "A reusable solver: keeps its workspace and, for levels with bounds, the active sets of\n"
                              "its last solve, from which the next solve starts (warm start). The options are those of solve_hierarchy.")
      .def("__init__",
           [make_options](HierarchySolver* self, double rank_tolerance, double absolute_tolerance, int max_iterations,
                          double slack_tolerance) {
             new (self) HierarchySolver(make_options(rank_tolerance, absolute_tolerance, max_iterations, slack_tolerance));
           },
           "rank_tolerance"_a = defaults::rank_tolerance, "absolute_tolerance"_a = defaults::absolute_tolerance,
           "max_iterations"_a = 0, "slack_tolerance"_a = SolverOptions{}.slack_tolerance)
      .def("solve", [](HierarchySolver& s, const std::vector<Level>& levels) { return s.solve(levels); }, "levels"_a,
           "Solve the hierarchy (as solve_hierarchy), starting from the last solve's active sets.")
      .def("reset_warm_start", &HierarchySolver::reset_warm_start, "Forget the active sets of the last solve.");
}

}  // namespace teamstack_py
