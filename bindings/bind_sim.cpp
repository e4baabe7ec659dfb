// Python bindings: Robot models and the simulator.
#include "common.hpp"

#include <nanobind/stl/pair.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include "teamstack/limits.hpp"

namespace teamstack_py {

void bind_sim(nb::module_& m) {
  // ------------------------------------------------------------ robots and simulation
  nb::class_<RobotParams>(m, "RobotParams",
                          "Robot model: 'single_integrator' or 'unicycle' (differential drive driven at the "
                          "point B at `lookahead` b ahead of the axle).\n\n"
                          "axle_length, wheel_diameter [m] and max_wheel_speed [m/s] (default: the first preset's), "
                          "wheel_time_constant [s] (first-order wheel lag; 0: none), radius [m] (body).")
      .def("__init__", [](RobotParams* self, const std::string& model, double lookahead, double axle_length,
                          double wheel_diameter, std::optional<double> max_wheel_speed, double tau,
                          double radius) {
        new (self) RobotParams();
        self->model = parse_robot_model(model);
        self->lookahead = lookahead;
        self->axle_length = axle_length;
        self->wheel_diameter = wheel_diameter;
        if (max_wheel_speed) self->max_wheel_speed = *max_wheel_speed;
        self->wheel_time_constant = tau;
        self->radius = radius;
        self->validate();
      }, "model"_a = "single_integrator", "lookahead"_a = defaults::lookahead,
         "axle_length"_a = robot_presets[0].axle_length, "wheel_diameter"_a = robot_presets[0].wheel_diameter,
         "max_wheel_speed"_a = nb::none(), "wheel_time_constant"_a = 0.0, "radius"_a = 0.0)
      .def_static("preset", &RobotParams::preset, "name"_a, "A unicycle with a preset's geometry (ROBOT_PRESETS).")
      .def_rw("radius", &RobotParams::radius, "Body radius [m] about the axle centre (or the robot).")
      .def_prop_ro("footprint_radius", &RobotParams::footprint_radius,
                   "Radius [m] of the disc about the controlled point that contains the body.")
      .def_prop_ro("max_point_speed", &RobotParams::max_point_speed,
                   "Largest speed [m/s] of the controlled point within the wheel limit.")
      .def_prop_ro("model", [](const RobotParams& p) { return robot_model_name(p.model); },
                   "'single_integrator' or 'unicycle'.")
      .def_rw("lookahead", &RobotParams::lookahead, "Distance b of the controlled point ahead of the axle [m].")
      .def_rw("axle_length", &RobotParams::axle_length, "Distance between the wheels [m].")
      .def_rw("wheel_diameter", &RobotParams::wheel_diameter, "Wheel diameter [m].")
      .def_rw("max_wheel_speed", &RobotParams::max_wheel_speed, "Largest wheel rim speed [m/s].")
      .def_rw("wheel_time_constant", &RobotParams::wheel_time_constant,
              "Time constant of the wheels' first-order lag [s] (0: none).");
  m.def("wheel_speeds", [](const RobotParams& p, double theta, nb::handle u) {
    return wheel_speeds(p, theta, as_point(u, "u"), nullptr);
  }, "params"_a, "theta"_a, "u"_a.none(), "Saturated wheel speeds (v_R, v_L) [m/s] for a velocity u of B.");
  nb::class_<RobotLimits>(m, "RobotLimits",
                          "Limits of one robot that no task can override: speed of the controlled point "
                          "(polygon 'inscribed' in the disc, 'circumscribed' about it, or 'box'), "
                          "acceleration (same shape), and the exact wheel-speed rows of a unicycle.")
      .def("__init__", [](RobotLimits* self, std::optional<double> max_speed, std::optional<double> max_acc,
                          const std::string& shape, int sides, bool wheels) {
        new (self) RobotLimits();
        if (max_speed) self->max_speed = *max_speed;
        if (max_acc) self->max_acceleration = *max_acc;
        self->shape = parse_limit_shape(shape);
        self->sides = sides;
        self->wheels = wheels;
        self->validate();
      }, "max_speed"_a = nb::none(), "max_acceleration"_a = nb::none(), "shape"_a = "inscribed", "sides"_a = 8,
         "wheels"_a = true)
      .def_ro("max_speed", &RobotLimits::max_speed, "Largest speed of the controlled point [m/s] (inf: none).")
      .def_ro("max_acceleration", &RobotLimits::max_acceleration, "Largest acceleration [m/s²] (inf: none).")
      .def_prop_ro("shape", [](const RobotLimits& l) { return limit_shape_name(l.shape); },
                   "Polygon of the speed and acceleration rows: 'inscribed', 'circumscribed' or 'box'.")
      .def_ro("sides", &RobotLimits::sides, "Sides of the polygon.")
      .def_ro("wheels", &RobotLimits::wheels, "Whether a unicycle's wheel-speed rows are added.");
  m.def("limit_rows", [](const RobotLimits& l, std::optional<RobotParams> model, double theta, nb::handle u_prev,
                         double dt) {
    const int cap = max_limit_rows(l);
    Eigen::Matrix<double, Eigen::Dynamic, 2, Eigen::RowMajor> A(cap, 2);
    Eigen::VectorXd lo(cap), hi(cap);
    Eigen::Vector2d up;
    const double* upp = nullptr;
    if (!u_prev.is_none()) {
      up = as_point(u_prev, "u_prev");
      upp = up.data();
    }
    const int r = limit_rows(l, model ? &*model : nullptr, theta, upp, dt, A.data(), lo.data(), hi.data());
    Eigen::MatrixXd Ar = A.topRows(r);
    Eigen::VectorXd lor = lo.head(r), hir = hi.head(r);
    return nb::make_tuple(Ar, lor, hir);
  }, "limits"_a, "model"_a = nb::none(), "theta"_a = 0.0, "u_prev"_a = nb::none(), "dt"_a = 0.0,
     "Rows (A (r, 2), lo, hi) with lo <= A u <= hi of one robot's limits.");
  m.def("speed_bound", [](const RobotLimits& l, std::optional<RobotParams> model) {
    return speed_bound(l, model ? &*model : nullptr);
  }, "limits"_a, "model"_a = nb::none(), "Upper bound of the speed the limits admit [m/s].");
  m.def("controlled_point", [](const RobotParams& p, const Eigen::Vector3d& pose) { return controlled_point(p, pose); },
        "params"_a, "pose"_a);

  // The log of one run, typed (the arrays are read-only views owned by the log).
  const auto view = [](const SimulationLog& l, const auto& v, std::initializer_list<size_t> shape) {
    using T = typename std::decay_t<decltype(v)>::value_type;
    (void)l;
    return nb::ndarray<nb::numpy, const T>(v.data(), shape.size(), shape.begin(), nb::handle());
  };
  nb::class_<SimulationLog>(m, "SimulationLog",
                            "Log of one closed-loop run (teamstack._core._simulate), sampled at each control tick: "
                            "K ticks, N robots, T tasks (the stack's at the start, then the inserted ones), E task "
                            "rows in total.")
      .def_prop_ro("t", [view](const SimulationLog& l) { return view(l, l.t, {size_t(l.K)}); },
                   nb::rv_policy::reference_internal, "Times (K,) [s].")
      .def_prop_ro("q", [view](const SimulationLog& l) { return view(l, l.q, {size_t(l.K), size_t(l.N), 2}); },
                   nb::rv_policy::reference_internal, "Controlled points (K, N, 2) [m].")
      .def_prop_ro("qdot", [view](const SimulationLog& l) { return view(l, l.qdot, {size_t(l.K), size_t(l.N), 2}); },
                   nb::rv_policy::reference_internal, "Commanded velocities (K, N, 2) [m/s].")
      .def_prop_ro("pose", [view](const SimulationLog& l) { return view(l, l.pose, {size_t(l.K), size_t(l.N), 3}); },
                   nb::rv_policy::reference_internal, "Axle centre x, y [m] and heading [rad] (K, N, 3).")
      .def_prop_ro("activation", [view](const SimulationLog& l) {
        return view(l, l.activation, {size_t(l.K), size_t(l.T)}); },
                   nb::rv_policy::reference_internal, "Activations (K, T).")
      .def_prop_ro("alpha", [view](const SimulationLog& l) { return view(l, l.alpha, {size_t(l.K), size_t(l.T)}); },
                   nb::rv_policy::reference_internal, "Gains alpha(t) (K, T) [1/s] (NaN while absent).")
      .def_prop_ro("error", [view](const SimulationLog& l) { return view(l, l.error, {size_t(l.K), size_t(l.E)}); },
                   nb::rv_policy::reference_internal, "Task errors (K, E), the tasks' rows side by side.")
      .def_prop_ro("step_wall_time", [view](const SimulationLog& l) { return view(l, l.step_wall_time, {size_t(l.K)}); },
                   nb::rv_policy::reference_internal, "Wall time of each control step (K,) [s].")
      .def_prop_ro("solve_count", [view](const SimulationLog& l) { return view(l, l.solve_count, {size_t(l.K)}); },
                   nb::rv_policy::reference_internal, "Hierarchy solves of each control step (K,).")
      .def_prop_ro("saturated", [view](const SimulationLog& l) { return view(l, l.saturated, {size_t(l.K)}); },
                   nb::rv_policy::reference_internal,
                   "Robots whose wheel commands the simulator's saturation scaled, per tick (K,).")
      .def_ro("task_names", &SimulationLog::task_names, "Names of the logged tasks (T).")
      .def_ro("task_dims", &SimulationLog::task_dims, "Rows of each logged task (T).")
      .def_prop_ro("gain_windows", [](const SimulationLog& l) {
        std::vector<std::vector<std::tuple<double, double, double, double>>> out(l.gain_windows.size());
        for (size_t j = 0; j < out.size(); ++j)
          for (const auto& w : l.gain_windows[j]) out[j].emplace_back(w[0], w[1], w[2], w[3]);
        return out;
      }, "Per task (T): the TBG windows (t0, tf, alpha0, delta) its gain used, in order (the configured one, "
         "then each rejoin window); empty for a constant gain that never rejoined.");

  m.def("_simulate",
        [](Controller& c, const std::vector<RobotParams>& robots, nb::handle poses, double duration, double dt,
           double control_period, const std::string& integrator, nb::object progress, nb::object on_tick,
           const std::vector<std::pair<std::string, int>>& extra_tasks) {
          SimulationOptions o;
          o.duration = duration;
          o.dt = dt;
          o.control_period = control_period;
          o.integrator = parse_integrator(integrator);
          Simulator sim(c, robots, as_matrix(poses, "poses"), o);
          std::function<bool(double)> cb;
          if (!progress.is_none())
            cb = [&progress](double f) {
              nb::object r = progress(f);
              if (r.is_none()) return true;
              const int truth = PyObject_IsTrue(r.ptr());  // any truthy value (numpy bools, ints...)
              if (truth < 0) throw nb::python_error();      // e.g. a numpy array: its own error
              return truth == 1;
            };
          std::function<void(double)> tick;
          if (!on_tick.is_none()) tick = [&on_tick](double t) { on_tick(t); };
          // Ctrl-C: Python only sets a flag; run its handler about every 0.1 s of wall time,
          // with or without a progress callback (the GIL is held here).
          auto poll = [] {
            if (PyErr_CheckSignals() != 0) throw nb::python_error();
          };
          return sim.run(cb, tick, extra_tasks, poll);
        },
        "controller"_a, "robots"_a, "poses"_a.none(), "duration"_a, "dt"_a = defaults::dt, "control_period"_a = defaults::dt,
        "integrator"_a = "rk4", "progress"_a = nb::none(), "on_tick"_a = nb::none(),
        "extra_tasks"_a = std::vector<std::pair<std::string, int>>{},
        "Closed-loop simulation in C++ (see teamstack.simulate for the scenario-level entry point). "
        "on_tick(t) is called at each control tick before the controller's step (edits are safe there); "
        "extra_tasks: (name, dim) of tasks inserted during the run, logged too.");
}

}  // namespace teamstack_py
