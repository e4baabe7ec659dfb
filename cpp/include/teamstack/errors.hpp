// Error types of the teamstack core. Each maps to a Python exception class of
// the same role (teamstack.errors); messages name the argument and what was
// expected.
#pragma once

#include <stdexcept>
#include <string>

#include <Eigen/Core>

namespace teamstack {

enum class ErrorKind {
  InvalidArgument,   // wrong value or range           -> InvalidArgumentError
  Shape,             // wrong array shape              -> ShapeError
  RobotIndex,        // robot index out of range       -> RobotIndexError
  UnknownTask,       // stack edit on an unknown task  -> UnknownTaskError
  TransitionLimit,   // too many tasks in transition   -> TransitionLimitError
  Numerical,         // non-finite result              -> NumericalError
};

class Error : public std::runtime_error {
 public:
  Error(ErrorKind kind, const std::string& message)
      : std::runtime_error(message), kind_(kind) {}
  ErrorKind kind() const noexcept { return kind_; }

 private:
  ErrorKind kind_;
};

[[noreturn]] void throw_invalid(const std::string& message);
[[noreturn]] void throw_shape(const std::string& message);

/// Checks that every entry is finite; `what` names the argument.
void require_finite(const Eigen::Ref<const Eigen::MatrixXd>& a, const char* what);
void require_finite(double v, const char* what);
/// Checks v > 0 (strict) or v >= 0.
void require_positive(double v, const char* what);
void require_nonnegative(double v, const char* what);

}  // namespace teamstack
