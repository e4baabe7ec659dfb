// Python bindings: Paths (moving references) and the task library.
#include "common.hpp"

namespace teamstack_py {

void bind_tasks(nb::module_& m) {
  // ------------------------------------------------------------ Path
  nb::class_<Path>(m, "Path", "A point in the plane that may move: static, constant velocity or waypoints.")
      .def_static("fixed", [](nb::handle p) { return Path::fixed(as_point(p, "position")); },
                  "position"_a.none(), "A fixed point (x, y) [m].")
      .def_static("constant_velocity",
                  [](nb::handle p, nb::handle v, double t0) {
                    return Path::constant_velocity(as_point(p, "position"), as_point(v, "velocity"), t0);
                  },
                  "position"_a.none(), "velocity"_a.none(), "t0"_a = 0.0,
                  "position(t) = position + velocity (t − t0) [m, m/s, s].")
      .def_static("waypoints",
                  [](nb::handle pts, nb::handle times) {
                    Eigen::MatrixXd P = as_matrix(pts, "points");
                    if (P.cols() != 2) throw_shape("points: expected shape (K, 2), got (" + std::to_string(P.rows()) + ", " + std::to_string(P.cols()) + ")");
                    return Path::waypoints(P, as_vector(times, "times"));
                  },
                  "points"_a.none(), "times"_a.none(),
                  "Piecewise-linear through points (K, 2) [m] at strictly increasing times (K,) [s], held at the ends.")
      .def("position", &Path::position, "t"_a, "Position at time t [m], shape (2,).")
      .def("positions", [](const Path& p, const Eigen::VectorXd& t) {
        Eigen::MatrixX2d out(t.size(), 2);
        for (Eigen::Index k = 0; k < t.size(); ++k) out.row(k) = p.position(t[k]).transpose();
        return out;
      }, "t"_a, "Positions at the times t (K,) [m], shape (K, 2).")
      .def("velocity", &Path::velocity, "t"_a, "Velocity at time t [m/s], shape (2,).")
      .def_prop_ro("is_static", &Path::is_static, "Whether the point never moves.");

  // ------------------------------------------------------------ tasks
  nb::class_<Task>(m, "Task",
                   "A task function e(q, t) of dimension m over some robots, with its analytic Jacobian.")
      .def_prop_ro("dim", &Task::dim, "Task dimension m.")
      .def_prop_ro("kind", &Task::kind, "Short kind name: 'circle', 'obstacle', ...")
      .def_prop_ro("is_distance", &Task::is_distance,
                   "Whether the task is a distance task: a signed distance e >= 0 that a trigger policy "
                   "('early', 'paper') switches on.")
      .def_prop_ro("safety_distance", &Task::safety_distance,
                   "Safety distance d_s [m] of a distance task; 0 for other tasks.")
      .def_prop_ro("robots", [](const Task& t) -> nb::object {
        if (t.acts_on_all()) return nb::none();
        return nb::cast(t.robots());
      }, "Robot indices the task acts on (None: all robots of the team).")
      .def_prop_rw("name", &Task::name, &Task::set_name, "Name of the task (diagnostics, controller edits).")
      .def("value", [](const Task& t, nb::handle q, double time) { return t.value(as_q(q), time); },
           "q"_a.none(), "t"_a = 0.0, "Error e(q, t), shape (m,). q: (N, 2) or (2N,) [m]; t [s].")
      .def("jacobian", [](const Task& t, nb::handle q, double time) { return t.jacobian(as_q(q), time); },
           "q"_a.none(), "t"_a = 0.0, "Jacobian de/dq, shape (m, 2N).")
      .def("time_derivative",
           [](const Task& t, nb::handle q, double time) { return t.time_derivative(as_q(q), time); },
           "q"_a.none(), "t"_a = 0.0, "Explicit time derivative de/dt of moving references, shape (m,).")
      .def("__repr__", [](const Task& t) {
        std::ostringstream s;
        s << "<teamstack." << t.kind() << " task";
        if (!t.name().empty()) s << " '" << t.name() << "'";
        s << ", dim " << t.dim() << ">";
        return s.str();
      });

  nb::class_<CircleTask, Task>(m, "Circle", "Keep a robot on a circle, eq. (10): e = ½‖q_i − x_c‖² − ½r² [m²].")
      .def("__init__", [](CircleTask* self, int robot, nb::handle center, double radius, std::string name) {
        new (self) CircleTask(robot, as_path(center, "center"), radius, std::move(name));
      }, "robot"_a, "center"_a.none(), "radius"_a, "name"_a = "")
      .def_prop_ro("radius", &CircleTask::radius, "Radius r [m].")
      .def_prop_ro("center", &CircleTask::center, "Centre x_c (a Path).");
  nb::class_<ObstacleTask, Task>(m, "Obstacle",
                                 "Keep a robot's footprint (radius r about its controlled point) at distance d_s "
                                 "from a point, eq. (11): e = ‖q_i − x_o(t)‖ − r − d_s [m].")
      .def("__init__", [](ObstacleTask* self, int robot, nb::handle obstacle, double ds, std::string name,
                          double radius) {
        new (self) ObstacleTask(robot, as_path(obstacle, "obstacle"), ds, std::move(name), radius);
      }, "robot"_a, "obstacle"_a.none(), "safety_distance"_a, "name"_a = "", "radius"_a = 0.0)
      .def_prop_ro("radius", &ObstacleTask::radius, "Footprint radius r of the robot [m].")
      .def_prop_ro("obstacle", &ObstacleTask::obstacle, "The obstacle x_o (a Path).");
  nb::class_<PairAvoidanceTask, Task>(m, "PairAvoidance",
                                      "Keep two robots apart, footprint to footprint (radii r_i, r_j about the "
                                      "controlled points): e = ‖q_i − q_j‖ − r_i − r_j − d_s [m].")
      .def(nb::init<int, int, double, std::string, double, double>(), "robot_i"_a, "robot_j"_a,
           "safety_distance"_a, "name"_a = "", "radius_i"_a = 0.0, "radius_j"_a = 0.0)
      .def_prop_ro("radius_i", &PairAvoidanceTask::radius_i, "Footprint radius of robot i [m].")
      .def_prop_ro("radius_j", &PairAvoidanceTask::radius_j, "Footprint radius of robot j [m].");
  nb::class_<PairAvoidanceSetTask, Task>(m, "PairAvoidanceSet",
                                         "Keep every pair of a set of robots apart (one task for all its pairs), "
                                         "footprint to footprint; value: the smallest pair error "
                                         "min ‖q_i − q_j‖ − r_i − r_j − d_s [m]. Barrier form only: the controller "
                                         "keeps one row per pair that can bind within the speed limits.")
      .def("__init__", [](PairAvoidanceSetTask* self, std::optional<std::vector<int>> robots, double safety_distance,
                          std::vector<double> radii, std::string name) {
        new (self) PairAvoidanceSetTask(as_robots(robots), safety_distance, std::move(radii), std::move(name));
      }, "robots"_a = nb::none(), "safety_distance"_a = 0.0, "radii"_a = std::vector<double>{}, "name"_a = "")
      .def_prop_ro("radii", &PairAvoidanceSetTask::radii, "Footprint radius of each robot of the set [m].");
  nb::class_<GoalTask, Task>(m, "Goal", "Reach a target, eq. (12): e = q_i − x_d(t) [m].")
      .def("__init__", [](GoalTask* self, int robot, nb::handle target, std::string name) {
        new (self) GoalTask(robot, as_path(target, "target"), std::move(name));
      }, "robot"_a, "target"_a.none(), "name"_a = "")
      .def_prop_ro("target", &GoalTask::target, "Target x_d (a Path).");
  nb::class_<MeanTask, Task>(m, "Mean", "Centroid of the robots, eqs. (13)-(14): e = (1/N)Σq_i − x_m^d [m].")
      .def("__init__", [](MeanTask* self, nb::handle target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) MeanTask(as_path(target, "target"), as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "");
  nb::class_<VarianceTask, Task>(m, "Variance", "Per-axis spread of the robots, eqs. (15)-(16) [m²].")
      .def("__init__", [](VarianceTask* self, nb::handle target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) VarianceTask(as_point(target, "target"), as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "")
      .def_prop_ro("target", &VarianceTask::target, "Target variances (σ_x², σ_y²) [m²].");
  nb::class_<AdjacentDistanceTask, Task>(m, "AdjacentDistance",
                                         "Sum of squared cyclic neighbour distances, eqs. (17)-(18) [m²].")
      .def("__init__", [](AdjacentDistanceTask* self, double target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) AdjacentDistanceTask(target, as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "")
      .def_prop_ro("target", &AdjacentDistanceTask::target, "Target sum of squared neighbour distances [m²].");
  nb::class_<PyCallbackTask, Task>(m, "CallbackTask", nb::type_slots(callback_slots),
                                   "A task computed by user callables (see teamstack.tasks.Custom).")
      .def("__init__", [](PyCallbackTask* self, int dim, nb::object value, nb::object jac, nb::object dt,
                          std::optional<std::vector<int>> robots, std::string name, std::string kind) {
        new (self) PyCallbackTask(dim, std::move(value), std::move(jac), std::move(dt), as_robots(robots),
                                  std::move(name), std::move(kind));
      }, "dim"_a, "value"_a, "jacobian"_a.none(), "time_derivative"_a = nb::none(), "robots"_a = nb::none(),
         "name"_a = "", "kind"_a = "custom");

  m.def("regular_polygon_variance", &regular_polygon_variance, "radius"_a,
        "Variance target (R²/2, R²/2) of a regular polygon of radius R [m²].");
  m.def("regular_polygon_adjacent_distance", &regular_polygon_adjacent_distance, "num_robots"_a, "radius"_a,
        "Adjacent-distance target 2N R² sin²(π/N) of a regular N-gon [m²].");
}

}  // namespace teamstack_py
