// Python bindings: The online controller: stack, edits, steps and diagnostics.
#include "common.hpp"

namespace teamstack_py {

void bind_controller(nb::module_& m) {
  // ------------------------------------------------------------ controller
  nb::class_<StepDiagnostics>(m, "StepDiagnostics", "What the last control step did.")
      .def_ro("t", &StepDiagnostics::t, "Time of the step [s].")
      .def_ro("n_transition", &StepDiagnostics::n_transition, "Tasks in transition (and active triggers): the size of the set U.")
      .def_ro("groups", &StepDiagnostics::groups, "Independent robot groups solved.")
      .def_ro("restricted_solves", &StepDiagnostics::restricted_solves, "Strict subsets of U solved: 2^|U| − 1.")
      .def_ro("solve_count", &StepDiagnostics::solve_count, "Hierarchy solves run in the step.")
      .def_ro("factorizations", &StepDiagnostics::factorizations, "Level factorizations computed (shared by subsets).")
      .def_ro("levels", &StepDiagnostics::levels, "Per level: rows, rank, residual of the full solve.")
      .def_prop_ro("limit_levels", [](const StepDiagnostics& d) {
        return std::vector<LevelReport>{d.limit_levels[0], d.limit_levels[1]};
      }, "The limits on top of the hierarchy: [speed and wheel rows, acceleration rows]; a nonzero "
         "slack_norm reports the least violation when they could not all hold.")
      .def_ro("barrier_rows", &StepDiagnostics::barrier_rows, "Barrier rows in the full solves.")
      .def_ro("dropped_barrier_rows", &StepDiagnostics::dropped_barrier_rows,
              "Barrier rows left out: they provably cannot bind within the speed limits.")
      .def_ro("capped_levels", &StepDiagnostics::capped_levels,
              "Levels that stopped at the active-set iteration cap.")
      .def_ro("fast_groups", &StepDiagnostics::fast_groups,
              "Groups solved as one strictly convex QP (limits, barriers, one full-rank equality level).")
      .def_ro("fast_fallbacks", &StepDiagnostics::fast_fallbacks,
              "Groups of that form that fell back to the lexicographic solver.")
      .def_ro("least_violation", &StepDiagnostics::least_violation,
              "Of fast_groups: groups whose limits and barriers could not all hold, answered by the "
              "least-violation step (slack per level in levels / limit_levels).")
      .def_ro("fast_fallback_reason", &StepDiagnostics::fast_fallback_reason,
              "Why the last fallback of the step happened ('' if none).")
      .def_ro("sparse_components", &StepDiagnostics::sparse_components,
              "Structured path: components factored sparsely this step (docs/design.md#structure).")
      .def_ro("kkt_components", &StepDiagnostics::kkt_components,
              "Structured path: components below a sparse one solved through its KKT system.");
  nb::class_<EntryStatus>(m, "TaskStatus", "State of one task of the stack at the last step.")
      .def_ro("name", &EntryStatus::name, "Name of the task.")
      .def_ro("kind", &EntryStatus::kind, "Kind of the task ('circle', 'obstacle', ...).")
      .def_ro("level", &EntryStatus::level, "Priority level (numbered from 1: level 1 is the highest priority).")
      .def_ro("activation", &EntryStatus::activation, "Activation a in [0, 1] (1: fully active).")
      .def_ro("alpha", &EntryStatus::alpha, "α(t) of its gain [1/s].")
      .def_ro("error_norm", &EntryStatus::error_norm, "‖e‖ at the last step (units of the task).")
      .def_ro("in_transition", &EntryStatus::in_transition, "Whether the activation is ramping (0 < a < 1).")
      .def_ro("leaving", &EntryStatus::leaving, "Whether the task is being removed (ramping out).")
      .def_ro("activations", &EntryStatus::activations, "Times its trigger switched it on.")
      .def_ro("deactivations", &EntryStatus::deactivations, "Times its trigger switched it off.")
      .def("__repr__", [](const EntryStatus& s) {
        std::ostringstream o;
        o << "TaskStatus('" << s.name << "', level=" << s.level << ", activation=" << s.activation
          << ", error=" << s.error_norm << ")";
        return o.str();
      });

  nb::class_<Controller>(m, "Controller", nb::type_slots(controller_slots),
                         "Online hierarchical controller of a team: a stack of tasks on priority levels "
                         "(numbered from 1: level 1 is the highest priority) with gains, activation policies and smooth transitions.\n\n"
                         "num_robots: team size N. transition_cap: most tasks in transition at once (2^cap subsets "
                         "are solved). rank_tolerance, absolute_tolerance: the solver's rank decisions. "
                         "split_groups: solve independent robot groups apart. path: 'auto', 'dense' or "
                         "'structured' (docs/design.md#structure). sparse_rows: on the structured path, components "
                         "of at least this many rows (a chain or crowd of pair tasks) are factored sparsely "
                         "(0: never).")
      .def("__init__", [](Controller* self, int num_robots, int transition_cap, double rank_tolerance,
                          double absolute_tolerance, bool split_groups, const std::string& path, int sparse_rows) {
        ControllerOptions o;
        o.transition_cap = transition_cap;
        o.split_groups = split_groups;
        o.path = parse_path(path);
        o.sparse_rows = sparse_rows;
        o.solver.rank_tolerance = rank_tolerance;
        o.solver.absolute_tolerance = absolute_tolerance;
        new (self) Controller(num_robots, o);
      }, "num_robots"_a, "transition_cap"_a = defaults::transition_cap,
         "rank_tolerance"_a = defaults::rank_tolerance, "absolute_tolerance"_a = defaults::absolute_tolerance,
         "split_groups"_a = true, "path"_a = "auto", "sparse_rows"_a = ControllerOptions{}.sparse_rows)
      .def_prop_ro("sparse_rows", [](const Controller& c) { return c.options().sparse_rows; },
                   "Structured path: least rows of a component factored sparsely (0: never).")
      .def_prop_ro("split_groups", [](const Controller& c) { return c.options().split_groups; },
                   "Whether independent robot groups are solved apart.")
      .def_prop_ro("path", [](const Controller& c) { return path_name(c.options().path); },
                   "Solution path: 'auto', 'dense' or 'structured'.")
      .def_prop_ro("num_robots", &Controller::num_robots, "Team size N.")
      .def_prop_ro("num_levels", &Controller::num_levels, "Number of priority levels.")
      .def_prop_ro("transition_cap", [](const Controller& c) { return c.options().transition_cap; },
                   "Most tasks in transition at once.")
      .def("add_level", [](Controller& c, double damping, std::optional<int> level) {
        return level ? c.add_level(damping, *level) : c.add_level(damping);
      }, "damping"_a = 0.0, "level"_a = nb::none(),
         "Add a priority level at the bottom, or as level number `level` (pushing the levels from there "
         "down); returns its number. Levels are numbered from 1 (level 1 = highest priority).")
      .def("set_damping", &Controller::set_damping, "level"_a, "damping"_a,
           "Set the damping λ >= 0 of a level (numbered from 1).")
      .def("damping", &Controller::damping, "level"_a, "Damping λ of a level (numbered from 1).")
      .def("add_task",
           [](Controller& c, std::shared_ptr<Task> task, int level, const Gain* gain, const std::string& policy,
              std::optional<double> start, std::optional<double> end, const std::string& shape, double duration,
              std::optional<double> activation_distance, double hysteresis, std::vector<std::string> yield_to,
              std::optional<double> rejoin_time, std::optional<double> barrier) {
             TaskOptions o = make_options(gain, policy, start, end, shape, duration, activation_distance, hysteresis,
                                          std::move(yield_to), rejoin_time);
             if (barrier) o.barrier = true, o.gamma = *barrier;
             c.add_task(std::move(task), level, o);
           },
           "task"_a, "level"_a, "gain"_a = nb::none(), "policy"_a = "always", "start"_a = nb::none(),
           "end"_a = nb::none(), "shape"_a = "cosine", "duration"_a = 0.0, "activation_distance"_a = nb::none(),
           "hysteresis"_a = defaults::hysteresis, "yield_to"_a = std::vector<std::string>{}, "rejoin_time"_a = nb::none(),
           "barrier"_a = nb::none(),
           "Add a task before running. policy: 'always', 'window' (start/end [s]), 'early' or 'paper' "
           "(state triggers for obstacle / pair tasks). shape: 'cosine', 'quintic' or 'abrupt'; duration [s]. "
           "yield_to: names of trigger tasks this task gives way to while they are switched on; "
           "rejoin_time [s]: when it comes back its gain becomes a TBG converging that long after. "
           "barrier=γ [1/s]: the task is the always-present inequality ė ≥ −γ e (e ≥ 0 safe) instead of "
           "the equality ė = −α e.")
      .def("insert",
           [](Controller& c, std::shared_ptr<Task> task, int level, double t, const Gain* gain, double duration,
              const std::string& shape, bool new_level, const std::string& policy,
              std::optional<double> activation_distance, double hysteresis, std::optional<double> barrier) {
             TaskOptions o = make_options(gain, policy, std::nullopt, std::nullopt, shape, duration,
                                          activation_distance, hysteresis);
             if (barrier) o.barrier = true, o.gamma = *barrier;
             c.insert(std::move(task), level, t, o, new_level);
           },
           "task"_a, "level"_a, "t"_a, "gain"_a = nb::none(), "duration"_a = 0.0, "shape"_a = "cosine",
           "new_level"_a = false, "policy"_a = "always", "activation_distance"_a = nb::none(),
           "hysteresis"_a = defaults::hysteresis, "barrier"_a = nb::none(),
           "Insert a task while running at time t [s]; its activation ramps 0 → 1 over `duration` [s]. "
           "With new_level=True a new level numbered `level` is created (pushing the others down).")
      .def("remove", [](Controller& c, const std::string& name, double t, double duration, const std::string& shape) {
        c.remove(name, t, duration, parse_shape(shape));
      }, "name"_a, "t"_a, "duration"_a = 0.0, "shape"_a = "cosine",
         "Remove a task at time t [s]; its activation ramps to 0 over `duration` [s].")
      .def("swap", [](Controller& c, const std::string& a, const std::string& b, double t, double duration,
                      const std::string& shape) {
        c.swap(a, b, t, duration, parse_shape(shape));
      }, "a"_a, "b"_a, "t"_a, "duration"_a = 0.0, "shape"_a = "cosine",
         "Swap the priorities of two tasks over `duration` [s] (the higher one moves just below the other).")
      .def("has_task", &Controller::has_task, "name"_a, "Whether a task of that name is in the stack.")
      .def_prop_ro("task_names", &Controller::task_names, "Names of the tasks, in priority order.")
      .def("set_limits", [](Controller& c, const RobotLimits& l, std::optional<int> robot) {
        c.set_limits(robot ? *robot : -1, l);
      }, "limits"_a, "robot"_a = nb::none(),
         "Limits of one robot (index) or of every robot (None), on top of the hierarchy: no task overrides them.")
      .def("limits", &Controller::limits, "robot"_a, "Limits of a robot (index).")
      .def("set_robot_model", [](Controller& c, const RobotParams& p, std::optional<int> robot) {
        c.set_robot_model(robot ? *robot : -1, p);
      }, "params"_a, "robot"_a = nb::none(),
         "Robot model of one robot (or all): a unicycle's wheel limit gives exact rows at the heading given to step().")
      .def("set_drop_inactive_barriers", &Controller::set_drop_inactive_barriers, "on"_a,
           "Leave out barrier rows that provably cannot bind within the speed limits (exact; on by default).")
      .def("set_fast_constrained", &Controller::set_fast_constrained, "on"_a,
           "Solve limits + barrier levels + one full-rank equality level of single-robot tasks as one "
           "strictly convex QP (exact; on by default). Off: always the lexicographic solver.")
      .def("set_fast_least_violation", &Controller::set_fast_least_violation, "on"_a,
           "When that QP's limits and barriers cannot all hold, answer by the least-violation step "
           "(exact; on by default). Off: the lexicographic solver answers those steps.")
      .def("step", [](Controller& c, double t, nb::handle positions, nb::handle headings) {
        const int n = c.num_robots();
        CArray a = as_array(positions, "positions");
        if (!((a.ndim() == 2 && a.shape(0) == static_cast<size_t>(n) && a.shape(1) == 2) ||
              (a.ndim() == 1 && a.shape(0) == static_cast<size_t>(2 * n)))) {
          std::ostringstream s;
          s << "positions: expected shape (" << n << ", 2) for a team of " << n << " robots, got (";
          for (size_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
          s << (a.ndim() == 1 ? ",)" : ")");
          throw_shape(s.str());
        }
        Eigen::VectorXd th;
        if (!headings.is_none()) {
          th = as_vector(headings, "headings");
          if (th.size() != n) throw_shape("headings: expected shape (" + std::to_string(n) + ",), got (" +
                                          std::to_string(th.size()) + ",)");
        }
        double* out = new double[2 * n];
        nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
        c.step(t, a.data(), out, headings.is_none() ? nullptr : th.data());  // on error the capsule frees `out`
        size_t shape[2] = {static_cast<size_t>(n), 2};
        return nb::ndarray<nb::numpy, double, nb::ndim<2>>(out, 2, shape, owner);
      }, "t"_a, "positions"_a.none(), "headings"_a = nb::none(),
         "One control step: measured positions (N, 2) [m] at time t [s] -> commanded velocities (N, 2) [m/s]. "
         "headings (N,) [rad]: the unicycles' θ, for their wheel-limit rows.")
      .def_prop_ro("diagnostics", &Controller::diagnostics, nb::rv_policy::copy, "What the last step did (a copy).")
      .def("status", &Controller::status, "Per-task state at the last step, in priority order.")
      .def("error", &Controller::error, "name"_a, "Error vector of a task at the last step.")
      .def("reset", &Controller::reset, "Restart activations and triggers as before the first step.");
}

}  // namespace teamstack_py
