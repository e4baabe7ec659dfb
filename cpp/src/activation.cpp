#include "teamstack/activation.hpp"

#include <algorithm>
#include <cmath>

#include "teamstack/errors.hpp"
#include "teamstack/gains.hpp"

namespace teamstack {

double transition_shape(TransitionShape shape, double s) {
  if (s <= 0.0) return 0.0;
  if (s >= 1.0) return 1.0;
  if (shape == TransitionShape::Cosine) return 0.5 * (1.0 - std::cos(M_PI * s));
  return quintic(s);
}

TransitionShape parse_shape(const std::string& name) {
  if (name == "cosine") return TransitionShape::Cosine;
  if (name == "quintic") return TransitionShape::Quintic;
  throw_invalid("shape: expected 'cosine' or 'quintic', got '" + name + "'");
}

std::string shape_name(TransitionShape shape) {
  return shape == TransitionShape::Cosine ? "cosine" : "quintic";
}

double Activation::at(double t) const {
  if (length_ <= 0.0 || t >= t_start_ + length_) return to_;
  if (t <= t_start_) return from_;
  return from_ + (to_ - from_) * transition_shape(shape_, (t - t_start_) / length_);
}

void Activation::ramp(double t, double target, double duration, TransitionShape shape) {
  require_finite(t, "t");
  require_nonnegative(duration, "duration");
  const double a = at(t);
  from_ = a;
  to_ = std::clamp(target, 0.0, 1.0);
  t_start_ = t;
  length_ = duration * std::abs(to_ - a);
  shape_ = shape;
}

}  // namespace teamstack
