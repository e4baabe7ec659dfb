// Shared pieces of the Python bindings: argument conversion, error classes,
// the Python-callback task and the garbage-collector hooks. Private to bindings/.
#pragma once
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/eigen/dense.h>
#include <nanobind/stl/function.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/shared_ptr.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <optional>
#include <sstream>

#include "teamstack/activation.hpp"
#include "teamstack/controller.hpp"
#include "teamstack/defaults.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/gains.hpp"
#include "teamstack/limits.hpp"
#include "teamstack/models.hpp"
#include "teamstack/path.hpp"
#include "teamstack/simulator.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/tasks.hpp"

namespace nb = nanobind;
using namespace nb::literals;
using namespace teamstack;

namespace teamstack_py {

using CArray = nb::ndarray<const double, nb::c_contig, nb::device::cpu>;

// Any array-like -> C-contiguous float64 array (numpy does the conversion of lists etc.).
inline CArray as_array(nb::handle h, const char* what) {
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
inline Eigen::VectorXd as_q(nb::handle h, const char* what = "q") {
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

inline Eigen::Vector2d as_point(nb::handle h, const char* what) {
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

inline Eigen::MatrixXd as_matrix(nb::handle h, const char* what) {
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

inline Eigen::VectorXd as_vector(nb::handle h, const char* what) {
  CArray a = as_array(h, what);
  if (a.ndim() > 1) {
    std::ostringstream s;
    s << what << ": expected a 1-D array, got " << a.ndim() << " dimensions";
    throw_shape(s.str());
  }
  return Eigen::Map<const Eigen::VectorXd>(a.data(), static_cast<Eigen::Index>(a.size()));
}

inline Path as_path(nb::handle h, const char* what) {
  if (nb::isinstance<Path>(h)) return nb::cast<Path>(h);
  return Path::fixed(as_point(h, what));
}

inline std::vector<int> as_robots(const std::optional<std::vector<int>>& r) {
  if (!r) return {};
  if (r->empty()) throw_invalid("robots: expected a non-empty list of robot indices (or None for all robots)");
  return *r;
}

inline nb::object vectorize(nb::handle t, double (*f)(const Gain&, double), const Gain& g) {
  // a NaN time has no α, ζ or error ratio (±inf are the limits before and after the window)
  if (PyFloat_Check(t.ptr()) || PyLong_Check(t.ptr())) {
    const double v = nb::cast<double>(t);
    if (std::isnan(v)) throw_invalid("t: expected a time [s], got nan");
    return nb::float_(f(g, v));
  }
  CArray a = as_array(t, "t");
  for (size_t i = 0; i < a.size(); ++i)
    if (std::isnan(a.data()[i])) throw_invalid("t: expected times [s], got nan at flat index " + std::to_string(i));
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

inline const char* error_class(ErrorKind k) {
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

inline int callback_traverse(PyObject* self, visitproc visit, void* arg) {
  Py_VISIT(Py_TYPE(self));
  if (!nb::inst_ready(self)) return 0;
  auto* t = nb::inst_ptr<PyCallbackTask>(self);
  Py_VISIT(t->value_obj.ptr());
  Py_VISIT(t->jacobian_obj.ptr());
  Py_VISIT(t->dt_obj.ptr());
  return 0;
}

inline int callback_clear(PyObject* self) {
  auto* t = nb::inst_ptr<PyCallbackTask>(self);
  t->value_obj.reset();
  t->jacobian_obj.reset();
  t->dt_obj.reset();
  return 0;
}

// The controller holds its tasks through shared_ptr; tasks defined in Python (Custom)
// may refer back to it, so the collector must see those references.
inline int controller_traverse(PyObject* self, visitproc visit, void* arg) {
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

inline int controller_clear(PyObject* self) {
  if (nb::inst_ready(self)) nb::inst_ptr<Controller>(self)->clear_tasks();
  return 0;
}

inline PyType_Slot controller_slots[] = {{Py_tp_traverse, reinterpret_cast<void*>(controller_traverse)},
                                  {Py_tp_clear, reinterpret_cast<void*>(controller_clear)},
                                  {0, nullptr}};

inline PyType_Slot callback_slots[] = {{Py_tp_traverse, reinterpret_cast<void*>(callback_traverse)},
                                {Py_tp_clear, reinterpret_cast<void*>(callback_clear)},
                                {0, nullptr}};

inline TaskOptions make_options(const Gain* gain, const std::string& policy, std::optional<double> start,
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
  o.shape = parse_shape(shape);
  o.duration = duration;
  if (activation_distance) o.activation_distance = *activation_distance;
  o.hysteresis = hysteresis;
  return o;
}

}  // namespace teamstack_py
