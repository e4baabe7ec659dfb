// Python bindings of the teamstack core (nanobind). Thin: conversion and
// argument names only; the logic lives in cpp/.
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/function.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <chrono>
#include <optional>
#include <sstream>

#include "teamstack/activation.hpp"
#include "teamstack/controller.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/gains.hpp"
#include "teamstack/models.hpp"
#include "teamstack/path.hpp"
#include "teamstack/simulator.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/tasks.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace teamstack;

namespace {

using CArray = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

// Any array-like -> C-contiguous float64 array (numpy does the conversion of lists etc.).
CArray as_array(nb::handle h, const char* what) {
  if (h.is_none()) throw_invalid(std::string(what) + ": expected an array, got None");
  try {
    return nb::cast<CArray>(h);
  } catch (const nb::cast_error&) {
  }
  nb::object np = nb::module_::import_("numpy");
  nb::object a;
  try {
    a = np.attr("ascontiguousarray")(h, "dtype"_a = "float64");
  } catch (const nb::python_error&) {
    throw_invalid(std::string(what) + ": expected an array of numbers, got " +
                  nb::cast<std::string>(nb::str(nb::handle(h.type()).attr("__name__"))));
  }
  return nb::cast<CArray>(a);
}

// Configuration q of shape (N, 2) or (2N,) -> 2N vector.
Eigen::VectorXd as_q(nb::handle h, const char* what = "q") {
  CArray a = as_array(h, what);
  std::ostringstream s;
  if (a.ndim() == 2 && a.shape(1) == 2 && a.shape(0) >= 1) {
  } else if (a.ndim() == 1 && a.shape(0) >= 2 && a.shape(0) % 2 == 0) {
  } else {
    s << what << ": expected shape (N, 2) or (2N,) with N >= 1, got (";
    for (size_t i = 0; i < a.ndim(); ++i) s << (i ? ", " : "") << a.shape(i);
    s << (a.ndim() == 1 ? ",)" : ")");
    throw_shape(s.str());
  }
  Eigen::VectorXd q = Eigen::Map<const Eigen::VectorXd>(a.data(), static_cast<Eigen::Index>(a.size()));
  require_finite(q, what);
  return q;
}

Eigen::Vector2d as_point(nb::handle h, const char* what) {
  CArray a = as_array(h, what);
  if (a.size() != 2 || a.ndim() > 1) {
    std::ostringstream s;
    s << what << ": expected a 2-vector (x, y), got an array of " << a.size() << " values";
    throw_shape(s.str());
  }
  Eigen::Vector2d p(a.data()[0], a.data()[1]);
  require_finite(p, what);
  return p;
}

Eigen::MatrixXd as_matrix(nb::handle h, const char* what) {
  CArray a = as_array(h, what);
  if (a.ndim() != 2) {
    std::ostringstream s;
    s << what << ": expected a 2-D array (m, n), got " << a.ndim() << " dimension(s)";
    throw_shape(s.str());
  }
  using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  Eigen::MatrixXd M = Eigen::Map<const RowMat>(a.data(), a.shape(0), a.shape(1));
  return M;
}

Eigen::VectorXd as_vector(nb::handle h, const char* what) {
  CArray a = as_array(h, what);
  if (a.ndim() > 1) {
    std::ostringstream s;
    s << what << ": expected a 1-D array, got " << a.ndim() << " dimensions";
    throw_shape(s.str());
  }
  return Eigen::Map<const Eigen::VectorXd>(a.data(), static_cast<Eigen::Index>(a.size()));
}

Path as_path(nb::handle h, const char* what) {
  if (nb::isinstance<Path>(h)) return nb::cast<Path>(h);
  return Path::fixed(as_point(h, what));
}

std::vector<int> as_robots(const std::optional<std::vector<int>>& r) {
  if (!r) return {};
  if (r->empty()) throw_invalid("robots: expected a non-empty list of robot indices (or None for all robots)");
  return *r;
}

nb::object vectorize(nb::handle t, double (*f)(const Gain&, double), const Gain& g) {
  if (PyFloat_Check(t.ptr()) || PyLong_Check(t.ptr())) return nb::float_(f(g, nb::cast<double>(t)));
  CArray a = as_array(t, "t");
  double* out = new double[a.size()];
  for (size_t i = 0; i < a.size(); ++i) out[i] = f(g, a.data()[i]);
  nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
  std::vector<size_t> shape(a.ndim());
  for (size_t i = 0; i < a.ndim(); ++i) shape[i] = a.shape(i);
  return nb::cast(nb::ndarray<nb::numpy, double>(out, a.ndim(), shape.data(), owner));
}

struct ConstantGain : Gain {
  explicit ConstantGain(double alpha) : Gain(Gain::constant(alpha)) {}
};
struct TBGGain : Gain {
  TBGGain(double t0, double tf, double alpha0, double delta) : Gain(Gain::tbg(t0, tf, alpha0, delta)) {}
};

const char* error_class(ErrorKind k) {
  switch (k) {
    case ErrorKind::InvalidArgument: return "InvalidArgumentError";
    case ErrorKind::Shape: return "ShapeError";
    case ErrorKind::RobotIndex: return "RobotIndexError";
    case ErrorKind::UnknownTask: return "UnknownTaskError";
    case ErrorKind::TransitionLimit: return "TransitionLimitError";
    case ErrorKind::Numerical: return "NumericalError";
  }
  return "TeamstackError";
}

// A CallbackTask whose callables are Python objects. It keeps them as members so the
// garbage collector can see (tp_traverse) and break (tp_clear) reference cycles
// through them; the std::function hooks call them through `this`.
struct PyCallbackTask : CallbackTask {
  nb::object value_obj, jacobian_obj, dt_obj;

  PyCallbackTask(int dim, nb::object value, nb::object jac, nb::object dt, std::vector<int> robots,
                 std::string name, std::string kind)
      : CallbackTask(dim, vector_hook(&PyCallbackTask::value_obj), matrix_hook(),
                     dt.is_none() ? nullptr : vector_hook(&PyCallbackTask::dt_obj), std::move(robots),
                     std::move(name), std::move(kind)) {
    if (!PyCallable_Check(value.ptr())) throw_invalid("value: expected a callable value(q, t)");
    if (!PyCallable_Check(jac.ptr())) throw_invalid("jacobian: expected a callable jacobian(q, t)");
    if (!dt.is_none() && !PyCallable_Check(dt.ptr()))
      throw_invalid("time_derivative: expected a callable time_derivative(q, t) or None");
    value_obj = std::move(value);
    jacobian_obj = std::move(jac);
    dt_obj = std::move(dt);
  }

 private:
  static nb::object call(const nb::object& fn, const Eigen::VectorXd& q, double t) {
    if (!fn.is_valid()) throw_invalid("custom task: its callables were released");
    return fn(q, t);
  }
  VectorFn vector_hook(nb::object PyCallbackTask::*member) {
    return [this, member](const Eigen::VectorXd& q, double t) {
      nb::object r = call(this->*member, q, t);
      try {
        return nb::cast<Eigen::VectorXd>(r);
      } catch (const std::exception&) {
        throw_shape("custom task '" + name() + "': a callable returned a value that is not a 1-D array of numbers");
      }
    };
  }
  MatrixFn matrix_hook() {
    return [this](const Eigen::VectorXd& q, double t) {
      nb::object r = call(jacobian_obj, q, t);
      try {
        return nb::cast<Eigen::MatrixXd>(r);
      } catch (const std::exception&) {
        throw_shape("custom task '" + name() + "': jacobian(q, t) returned a value that is not a 2-D array of numbers");
      }
    };
  }
};

int callback_traverse(PyObject* self, visitproc visit, void* arg) {
  Py_VISIT(Py_TYPE(self));
  if (!nb::inst_ready(self)) return 0;
  auto* t = nb::inst_ptr<PyCallbackTask>(self);
  Py_VISIT(t->value_obj.ptr());
  Py_VISIT(t->jacobian_obj.ptr());
  Py_VISIT(t->dt_obj.ptr());
  return 0;
}

int callback_clear(PyObject* self) {
  auto* t = nb::inst_ptr<PyCallbackTask>(self);
  t->value_obj.reset();
  t->jacobian_obj.reset();
  t->dt_obj.reset();
  return 0;
}

// The controller holds its tasks through shared_ptr; tasks defined in Python (Custom)
// may refer back to it, so the collector must see those references.
int controller_traverse(PyObject* self, visitproc visit, void* arg) {
  Py_VISIT(Py_TYPE(self));
  if (!nb::inst_ready(self)) return 0;
  const auto* c = nb::inst_ptr<Controller>(self);
  int rc = 0;
  c->for_each_task([&](const TaskPtr& task) {
    if (rc) return;
    nb::object h = nb::find(task.get());  // the task's Python instance, if it has one
    if (h.is_valid()) rc = visit(h.ptr(), arg);
  });
  return rc;
}

int controller_clear(PyObject* self) {
  if (nb::inst_ready(self)) nb::inst_ptr<Controller>(self)->clear_tasks();
  return 0;
}

PyType_Slot controller_slots[] = {{Py_tp_traverse, reinterpret_cast<void*>(controller_traverse)},
                                  {Py_tp_clear, reinterpret_cast<void*>(controller_clear)},
                                  {0, nullptr}};

PyType_Slot callback_slots[] = {{Py_tp_traverse, reinterpret_cast<void*>(callback_traverse)},
                                {Py_tp_clear, reinterpret_cast<void*>(callback_clear)},
                                {0, nullptr}};

TaskOptions make_options(const Gain* gain, const std::string& policy, std::optional<double> start,
                         std::optional<double> end, const std::string& shape, double duration,
                         std::optional<double> activation_distance, double hysteresis,
                         std::vector<std::string> yield_to = {},
                         std::optional<double> rejoin_time = std::nullopt) {
  TaskOptions o;
  o.yield_to = std::move(yield_to);
  if (rejoin_time) o.rejoin_time = *rejoin_time;
  if (gain) o.gain = *gain;
  o.policy = parse_policy(policy);
  if (start) o.start = *start;
  if (end) o.end = *end;
  if ((start || end) && o.policy == Policy::Always) o.policy = Policy::Window;
  if (shape == "abrupt") {
    o.duration = 0.0;
  } else {
    o.shape = parse_shape(shape);
    o.duration = duration;
  }
  if (activation_distance) o.activation_distance = *activation_distance;
  o.hysteresis = hysteresis;
  return o;
}

TransitionShape shape_arg(const std::string& s) {
  return s == "abrupt" ? TransitionShape::Cosine : parse_shape(s);
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "teamstack C++ core: tasks, gains and the hierarchical solver";

  nb::register_exception_translator([](const std::exception_ptr& p, void*) {
    try {
      std::rethrow_exception(p);
    } catch (const Error& e) {
      nb::object cls = nb::module_::import_("teamstack.errors").attr(error_class(e.kind()));
      PyErr_SetString(cls.ptr(), e.what());
    }
  });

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
      .def("velocity", &Path::velocity, "t"_a, "Velocity at time t [m/s], shape (2,).")
      .def_prop_ro("is_static", &Path::is_static);

  // ------------------------------------------------------------ tasks
  nb::class_<Task>(m, "Task",
                   "A task function e(q, t) of dimension m over some robots, with its analytic Jacobian.")
      .def_prop_ro("dim", &Task::dim, "Task dimension m.")
      .def_prop_ro("kind", &Task::kind)
      .def_prop_ro("robots", [](const Task& t) -> nb::object {
        if (t.acts_on_all()) return nb::none();
        return nb::cast(t.robots());
      }, "Robot indices the task acts on (None: all robots of the team).")
      .def_prop_rw("name", &Task::name, &Task::set_name)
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
      .def_prop_ro("radius", &CircleTask::radius)
      .def_prop_ro("center", &CircleTask::center);
  nb::class_<ObstacleTask, Task>(m, "Obstacle",
                                 "Keep a robot at distance d_s from a point, eq. (11): e = ‖q_i − x_o(t)‖ − d_s [m].")
      .def("__init__", [](ObstacleTask* self, int robot, nb::handle obstacle, double ds, std::string name) {
        new (self) ObstacleTask(robot, as_path(obstacle, "obstacle"), ds, std::move(name));
      }, "robot"_a, "obstacle"_a.none(), "safety_distance"_a, "name"_a = "")
      .def_prop_ro("safety_distance", &ObstacleTask::safety_distance)
      .def_prop_ro("obstacle", &ObstacleTask::obstacle);
  nb::class_<PairAvoidanceTask, Task>(m, "PairAvoidance", "Keep two robots apart: e = ‖q_i − q_j‖ − d_s [m].")
      .def(nb::init<int, int, double, std::string>(), "robot_i"_a, "robot_j"_a, "safety_distance"_a, "name"_a = "")
      .def_prop_ro("safety_distance", &PairAvoidanceTask::safety_distance);
  nb::class_<GoalTask, Task>(m, "Goal", "Reach a target, eq. (12): e = q_i − x_d(t) [m].")
      .def("__init__", [](GoalTask* self, int robot, nb::handle target, std::string name) {
        new (self) GoalTask(robot, as_path(target, "target"), std::move(name));
      }, "robot"_a, "target"_a.none(), "name"_a = "")
      .def_prop_ro("target", &GoalTask::target);
  nb::class_<MeanTask, Task>(m, "Mean", "Centroid of the robots, eqs. (13)-(14): e = (1/N)Σq_i − x_m^d [m].")
      .def("__init__", [](MeanTask* self, nb::handle target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) MeanTask(as_path(target, "target"), as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "");
  nb::class_<VarianceTask, Task>(m, "Variance", "Per-axis spread of the robots, eqs. (15)-(16) [m²].")
      .def("__init__", [](VarianceTask* self, nb::handle target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) VarianceTask(as_point(target, "target"), as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "")
      .def_prop_ro("target", &VarianceTask::target);
  nb::class_<AdjacentDistanceTask, Task>(m, "AdjacentDistance",
                                         "Sum of squared cyclic neighbour distances, eqs. (17)-(18) [m²].")
      .def("__init__", [](AdjacentDistanceTask* self, double target, std::optional<std::vector<int>> robots, std::string name) {
        new (self) AdjacentDistanceTask(target, as_robots(robots), std::move(name));
      }, "target"_a.none(), "robots"_a = nb::none(), "name"_a = "")
      .def_prop_ro("target", &AdjacentDistanceTask::target);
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

  // ------------------------------------------------------------ gains
  nb::class_<Gain>(m, "Gain", "Task gain: ė* = −α(t) e.")
      .def_prop_ro("is_tbg", &Gain::is_tbg)
      .def("alpha", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.alpha(t); }, g); },
           "t"_a, "α(t) [1/s]; t a float or an array [s].")
      .def("zeta", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.zeta(t); }, g); },
           "t"_a, "Time base ζ(t) in [0, 1].")
      .def("zeta_dot", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.zeta_dot(t); }, g); },
           "t"_a, "dζ/dt [1/s].")
      .def("error_ratio", [](const Gain& g, nb::handle t) { return vectorize(t, [](const Gain& g, double t) { return g.error_ratio(t); }, g); },
           "t"_a, "e(t)/e(t0) under ė = −α(t) e (closed form, eq. 29).")
      .def_prop_ro("residual_ratio", &Gain::residual_ratio, "e(tf)/e(t0) = e^{−α0 T} δ/(1+δ) (TBG; 0 for constant).")
      .def_prop_ro("peak_alpha", &Gain::peak_alpha, "Largest α(t) [1/s].")
      .def("shifted", &Gain::shifted, "dt"_a, "The same gain with its window moved by dt [s].");
  nb::class_<ConstantGain, Gain>(m, "Constant", "Constant gain α > 0 [1/s] (exponential convergence, eq. 5).")
      .def(nb::init<double>(), "alpha"_a)
      .def_prop_ro("value", [](const ConstantGain& g) { return g.alpha_constant(); })
      .def("__repr__", [](const ConstantGain& g) { return "Constant(alpha=" + std::to_string(g.alpha_constant()) + ")"; });
  nb::class_<TBGGain, Gain>(m, "TBG",
                            "Terminal-attractor gain (eq. 19) converging at tf: α(t) = α0 + ζ̇/(1 − ζ + δ).")
      .def(nb::init<double, double, double, double>(), "t0"_a, "tf"_a, "alpha0"_a = 0.0, "delta"_a = 0.01)
      .def_prop_ro("t0", &Gain::t0)
      .def_prop_ro("tf", &Gain::tf)
      .def_prop_ro("alpha0", &Gain::alpha0)
      .def_prop_ro("delta", &Gain::delta)
      .def("__repr__", [](const TBGGain& g) {
        std::ostringstream s;
        s << "TBG(t0=" << g.t0() << ", tf=" << g.tf() << ", alpha0=" << g.alpha0() << ", delta=" << g.delta() << ")";
        return s.str();
      });

  // ------------------------------------------------------------ solver
  nb::class_<Level>(m, "Level", "One priority level: Jacobian J (m, n), desired rate ė* (m,), damping λ >= 0.")
      .def("__init__", [](Level* self, nb::handle J, nb::handle rate, double damping) {
        Eigen::MatrixXd Jm = as_matrix(J, "jacobian");
        new (self) Level(std::move(Jm), as_vector(rate, "rate"), damping);
      }, "jacobian"_a.none(), "rate"_a.none(), "damping"_a = 0.0)
      .def_ro("jacobian", &Level::jacobian)
      .def_ro("rate", &Level::rate)
      .def_ro("damping", &Level::damping)
      .def("__repr__", [](const Level& L) {
        return "Level(rows=" + std::to_string(L.jacobian.rows()) + ", cols=" + std::to_string(L.jacobian.cols()) +
               ", damping=" + std::to_string(L.damping) + ")";
      });
  nb::class_<LevelReport>(m, "LevelReport", "Per-level outcome of a hierarchy solve.")
      .def_ro("rows", &LevelReport::rows)
      .def_ro("rank", &LevelReport::rank, "Rank of J_k Q_{k−1}.")
      .def_ro("residual", &LevelReport::residual, "‖J_k q̇ − ė*_k‖ at the final q̇.")
      .def("__repr__", [](const LevelReport& r) {
        std::ostringstream s;
        s << "LevelReport(rows=" << r.rows << ", rank=" << r.rank << ", residual=" << r.residual << ")";
        return s.str();
      });
  nb::class_<HierarchyResult>(m, "HierarchyResult", "Solution of a hierarchy: .qdot (n,) and .levels.")
      .def_ro("qdot", &HierarchyResult::qdot)
      .def_ro("levels", &HierarchyResult::levels);
  m.def("solve_hierarchy",
        [](const std::vector<Level>& levels, double rank_tolerance, double absolute_tolerance) {
          SolverOptions o;
          o.rank_tolerance = rank_tolerance;
          o.absolute_tolerance = absolute_tolerance;
          require_nonnegative(rank_tolerance, "rank_tolerance");
          require_nonnegative(absolute_tolerance, "absolute_tolerance");
          return solve_hierarchy(levels, o);
        },
        "levels"_a, "rank_tolerance"_a = 1e-10, "absolute_tolerance"_a = 1e-12,
        "Solve the strict hierarchy of eqs. (8)-(9); levels[0] has the highest priority.");

  m.def("_bench_solve",
        [](const std::vector<Level>& levels, int repeats, int batch) {
          HierarchySolver solver;
          HierarchyResult res = solver.solve(levels);
          std::vector<double> per_call(static_cast<size_t>(repeats));
          for (int r = 0; r < repeats; ++r) {
            const auto a = std::chrono::steady_clock::now();
            for (int b = 0; b < batch; ++b) solver.solve_unchecked(levels, res);
            const auto z = std::chrono::steady_clock::now();
            per_call[r] = std::chrono::duration<double, std::nano>(z - a).count() / batch;
          }
          return per_call;
        },
        "levels"_a, "repeats"_a = 50, "batch"_a = 1000,
        "Benchmark helper: time solve_hierarchy in a C++ loop; returns ns per call for each batch.");

  // ------------------------------------------------------------ controller
  nb::class_<StepDiagnostics>(m, "StepDiagnostics", "What the last control step did.")
      .def_ro("t", &StepDiagnostics::t)
      .def_ro("n_transition", &StepDiagnostics::n_transition, "Tasks in transition (and active triggers), |U|.")
      .def_ro("groups", &StepDiagnostics::groups, "Independent robot groups solved.")
      .def_ro("restricted_solves", &StepDiagnostics::restricted_solves, "Strict subsets of U solved: 2^|U| − 1.")
      .def_ro("solve_count", &StepDiagnostics::solve_count, "Hierarchy solves run in the step.")
      .def_ro("factorizations", &StepDiagnostics::factorizations, "Level factorizations computed (shared by subsets).")
      .def_ro("levels", &StepDiagnostics::levels, "Per level: rows, rank, residual of the full solve.");
  nb::class_<EntryStatus>(m, "TaskStatus", "State of one task of the stack at the last step.")
      .def_ro("name", &EntryStatus::name)
      .def_ro("kind", &EntryStatus::kind)
      .def_ro("level", &EntryStatus::level)
      .def_ro("activation", &EntryStatus::activation)
      .def_ro("alpha", &EntryStatus::alpha, "α(t) of its gain [1/s].")
      .def_ro("error_norm", &EntryStatus::error_norm)
      .def_ro("in_transition", &EntryStatus::in_transition)
      .def_ro("leaving", &EntryStatus::leaving)
      .def_ro("activations", &EntryStatus::activations)
      .def_ro("deactivations", &EntryStatus::deactivations)
      .def("__repr__", [](const EntryStatus& s) {
        std::ostringstream o;
        o << "TaskStatus('" << s.name << "', level=" << s.level << ", activation=" << s.activation
          << ", error=" << s.error_norm << ")";
        return o.str();
      });

  nb::class_<Controller>(m, "Controller", nb::type_slots(controller_slots),
                         "Online hierarchical controller of a team: a stack of tasks on priority levels "
                         "(level 0 highest) with gains, activation policies and smooth transitions.")
      .def("__init__", [](Controller* self, int num_robots, int transition_cap, double rank_tolerance,
                          double absolute_tolerance, bool split_groups, const std::string& path) {
        ControllerOptions o;
        o.transition_cap = transition_cap;
        o.split_groups = split_groups;
        if (path == "auto") o.path = ControllerOptions::Path::Auto;
        else if (path == "dense") o.path = ControllerOptions::Path::Dense;
        else if (path == "structured") o.path = ControllerOptions::Path::Structured;
        else throw_invalid("path: expected 'auto', 'dense' or 'structured', got '" + path + "'");
        require_nonnegative(rank_tolerance, "rank_tolerance");
        require_nonnegative(absolute_tolerance, "absolute_tolerance");
        o.solver.rank_tolerance = rank_tolerance;
        o.solver.absolute_tolerance = absolute_tolerance;
        new (self) Controller(num_robots, o);
      }, "num_robots"_a, "transition_cap"_a = 12, "rank_tolerance"_a = 1e-10, "absolute_tolerance"_a = 1e-12,
         "split_groups"_a = true, "path"_a = "auto")
      .def_prop_ro("split_groups", [](const Controller& c) { return c.options().split_groups; })
      .def_prop_ro("path", [](const Controller& c) {
        switch (c.options().path) {
          case ControllerOptions::Path::Dense: return "dense";
          case ControllerOptions::Path::Structured: return "structured";
          default: return "auto";
        }
      })
      .def_prop_ro("num_robots", &Controller::num_robots)
      .def_prop_ro("num_levels", &Controller::num_levels)
      .def_prop_ro("transition_cap", [](const Controller& c) { return c.options().transition_cap; })
      .def("add_level", [](Controller& c, double damping, std::optional<int> index) {
        return c.add_level(damping, index ? *index : -1);
      }, "damping"_a = 0.0, "index"_a = nb::none(),
         "Add a priority level (at the bottom, or at `index`); returns its index.")
      .def("set_damping", &Controller::set_damping, "level"_a, "damping"_a)
      .def("damping", &Controller::damping, "level"_a)
      .def("add_task",
           [](Controller& c, std::shared_ptr<Task> task, int level, const Gain* gain, const std::string& policy,
              std::optional<double> start, std::optional<double> end, const std::string& shape, double duration,
              std::optional<double> activation_distance, double hysteresis, std::vector<std::string> yield_to,
              std::optional<double> rejoin_time) {
             c.add_task(std::move(task), level,
                        make_options(gain, policy, start, end, shape, duration, activation_distance, hysteresis,
                                     std::move(yield_to), rejoin_time));
           },
           "task"_a, "level"_a, "gain"_a = nb::none(), "policy"_a = "always", "start"_a = nb::none(),
           "end"_a = nb::none(), "shape"_a = "cosine", "duration"_a = 0.0, "activation_distance"_a = nb::none(),
           "hysteresis"_a = 1e-3, "yield_to"_a = std::vector<std::string>{}, "rejoin_time"_a = nb::none(),
           "Add a task before running. policy: 'always', 'window' (start/end [s]), 'early' or 'paper' "
           "(state triggers for obstacle / pair tasks). shape: 'cosine', 'quintic' or 'abrupt'; duration [s]. "
           "yield_to: names of trigger tasks this task gives way to while they are switched on; "
           "rejoin_time [s]: when it comes back its gain becomes a TBG converging that long after.")
      .def("insert",
           [](Controller& c, std::shared_ptr<Task> task, int level, double t, const Gain* gain, double duration,
              const std::string& shape, bool new_level, const std::string& policy,
              std::optional<double> activation_distance, double hysteresis) {
             c.insert(std::move(task), level, t,
                      make_options(gain, policy, std::nullopt, std::nullopt, shape, duration, activation_distance,
                                   hysteresis),
                      new_level);
           },
           "task"_a, "level"_a, "t"_a, "gain"_a = nb::none(), "duration"_a = 0.0, "shape"_a = "cosine",
           "new_level"_a = false, "policy"_a = "always", "activation_distance"_a = nb::none(),
           "hysteresis"_a = 1e-3,
           "Insert a task while running at time t [s]; its activation ramps 0 → 1 over `duration` [s]. "
           "With new_level=True a new level is created at index `level`.")
      .def("remove", [](Controller& c, const std::string& name, double t, double duration, const std::string& shape) {
        c.remove(name, t, shape == "abrupt" ? 0.0 : duration, shape_arg(shape));
      }, "name"_a, "t"_a, "duration"_a = 0.0, "shape"_a = "cosine",
         "Remove a task at time t [s]; its activation ramps to 0 over `duration` [s].")
      .def("swap", [](Controller& c, const std::string& a, const std::string& b, double t, double duration,
                      const std::string& shape) {
        c.swap(a, b, t, shape == "abrupt" ? 0.0 : duration, shape_arg(shape));
      }, "a"_a, "b"_a, "t"_a, "duration"_a = 0.0, "shape"_a = "cosine",
         "Swap the priorities of two tasks over `duration` [s] (the higher one moves just below the other).")
      .def("has_task", &Controller::has_task, "name"_a)
      .def_prop_ro("task_names", &Controller::task_names)
      .def("step", [](Controller& c, double t, nb::handle positions) {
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
        double* out = new double[2 * n];
        nb::capsule owner(out, [](void* p) noexcept { delete[] static_cast<double*>(p); });
        c.step(t, a.data(), out);  // on error the capsule frees `out`
        size_t shape[2] = {static_cast<size_t>(n), 2};
        return nb::ndarray<nb::numpy, double, nb::ndim<2>>(out, 2, shape, owner);
      }, "t"_a, "positions"_a.none(),
         "One control step: measured positions (N, 2) [m] at time t [s] -> commanded velocities (N, 2) [m/s].")
      .def_prop_ro("diagnostics", &Controller::diagnostics, nb::rv_policy::copy)
      .def("status", &Controller::status, "Per-task state at the last step, in priority order.")
      .def("error", &Controller::error, "name"_a, "Error vector of a task at the last step.")
      .def("reset", &Controller::reset, "Restart activations and triggers as before the first step.")
      .def("_bench_step", [](Controller& c, double t0, double dt, nb::handle positions, int repeats, int batch) {
        Eigen::VectorXd q = as_q(positions, "positions");
        Eigen::VectorXd out(q.size());
        std::vector<double> per_call(static_cast<size_t>(repeats));
        double t = t0;
        for (int r = 0; r < repeats; ++r) {
          const auto a = std::chrono::steady_clock::now();
          for (int b = 0; b < batch; ++b) {
            c.step(t, q.data(), out.data());
          }
          const auto z = std::chrono::steady_clock::now();
          per_call[r] = std::chrono::duration<double, std::nano>(z - a).count() / batch;
          t += dt;
        }
        return per_call;
      }, "t"_a, "dt"_a, "positions"_a.none(), "repeats"_a = 50, "batch"_a = 1000,
         "Benchmark helper: time step() in a C++ loop at fixed positions; ns per call per batch.");

  // ------------------------------------------------------------ robots and simulation
  nb::class_<RobotParams>(m, "RobotParams",
                          "Robot model: 'single_integrator' or 'unicycle' (differential drive driven at the "
                          "point B at `lookahead` b ahead of the axle).")
      .def("__init__", [](RobotParams* self, const std::string& model, double lookahead, double axle_length,
                          double wheel_diameter, std::optional<double> max_wheel_speed, double tau) {
        new (self) RobotParams();
        if (model == "single_integrator") self->model = RobotModel::SingleIntegrator;
        else if (model == "unicycle") self->model = RobotModel::Unicycle;
        else throw_invalid("model: expected 'single_integrator' or 'unicycle', got '" + model + "'");
        self->lookahead = lookahead;
        self->axle_length = axle_length;
        self->wheel_diameter = wheel_diameter;
        if (max_wheel_speed) self->max_wheel_speed = *max_wheel_speed;
        self->wheel_time_constant = tau;
        self->validate();
      }, "model"_a = "single_integrator", "lookahead"_a = 0.1, "axle_length"_a = 0.258, "wheel_diameter"_a = 0.078,
         "max_wheel_speed"_a = nb::none(), "wheel_time_constant"_a = 0.0)
      .def_static("preset", &RobotParams::preset, "name"_a, "'create1' or 'create2' (iRobot Create 1 / 2).")
      .def_prop_ro("model", [](const RobotParams& p) {
        return p.model == RobotModel::Unicycle ? "unicycle" : "single_integrator";
      })
      .def_rw("lookahead", &RobotParams::lookahead)
      .def_rw("axle_length", &RobotParams::axle_length)
      .def_rw("wheel_diameter", &RobotParams::wheel_diameter)
      .def_rw("max_wheel_speed", &RobotParams::max_wheel_speed)
      .def_rw("wheel_time_constant", &RobotParams::wheel_time_constant);
  m.def("wheel_speeds", [](const RobotParams& p, double theta, nb::handle u) {
    return wheel_speeds(p, theta, as_point(u, "u"));
  }, "params"_a, "theta"_a, "u"_a.none(), "Saturated wheel speeds (v_R, v_L) [m/s] for a velocity u of B.");
  m.def("controlled_point", [](const RobotParams& p, const Eigen::Vector3d& pose) { return controlled_point(p, pose); },
        "params"_a, "pose"_a);

  m.def("_simulate",
        [](Controller& c, const std::vector<RobotParams>& robots, nb::handle poses, double duration, double dt,
           double control_period, const std::string& integrator, nb::object progress) {
          SimulationOptions o;
          o.duration = duration;
          o.dt = dt;
          o.control_period = control_period;
          if (integrator == "rk4") o.integrator = Integrator::RK4;
          else if (integrator == "euler") o.integrator = Integrator::Euler;
          else throw_invalid("integrator: expected 'rk4' or 'euler', got '" + integrator + "'");
          Simulator sim(c, robots, as_matrix(poses, "poses"), o);
          std::function<bool(double)> cb;
          if (!progress.is_none())
            cb = [&progress](double f) {
              nb::object r = progress(f);
              return r.is_none() || nb::cast<bool>(r);
            };
          SimulationLog log = sim.run(cb);
          auto arr = [](std::vector<double>& v, std::vector<size_t> shape) {
            auto* data = new std::vector<double>(std::move(v));
            nb::capsule owner(data, [](void* p) noexcept { delete static_cast<std::vector<double>*>(p); });
            return nb::ndarray<nb::numpy, double>(data->data(), shape.size(), shape.data(), owner);
          };
          const size_t K = log.K, N = log.N, T = log.T, E = log.E;
          std::vector<double> sc(log.solve_count.begin(), log.solve_count.end());
          nb::dict d;
          d["t"] = arr(log.t, {K});
          d["q"] = arr(log.q, {K, N, 2});
          d["qdot"] = arr(log.qdot, {K, N, 2});
          d["pose"] = arr(log.pose, {K, N, 3});
          d["activation"] = arr(log.activation, {K, T});
          d["alpha"] = arr(log.alpha, {K, T});
          d["error"] = arr(log.error, {K, E});
          d["step_wall_time"] = arr(log.step_wall_time, {K});
          d["solve_count"] = arr(sc, {K});
          d["task_names"] = log.task_names;
          d["task_dims"] = log.task_dims;
          return d;
        },
        "controller"_a, "robots"_a, "poses"_a.none(), "duration"_a, "dt"_a = 1e-3, "control_period"_a = 1e-3,
        "integrator"_a = "rk4", "progress"_a = nb::none(),
        "Closed-loop simulation in C++ (see teamstack.simulate for the scenario-level entry point).");
}
