#include "teamstack/gains.hpp"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "teamstack/errors.hpp"

namespace teamstack {

double quintic(double s) {
  if (s <= 0.0) return 0.0;
  if (s >= 1.0) return 1.0;
  return s * s * s * (10.0 + s * (-15.0 + 6.0 * s));
}

double quintic_derivative(double s) {
  if (s <= 0.0 || s >= 1.0) return 0.0;
  const double u = s * (1.0 - s);
  return 30.0 * u * u;
}

Gain Gain::constant(double alpha) {
  require_positive(alpha, "alpha");
  Gain g;
  g.kind_ = Kind::Constant;
  g.alpha0_ = alpha;
  return g;
}

Gain Gain::tbg(double t0, double tf, double alpha0, double delta) {
  require_finite(t0, "t0");
  require_finite(tf, "tf");
  if (!(tf > t0)) {
    std::ostringstream s;
    s << "tf: expected tf > t0 = " << t0 << ", got " << tf;
    throw_invalid(s.str());
  }
  require_nonnegative(alpha0, "alpha0");
  require_positive(delta, "delta");
  Gain g;
  g.kind_ = Kind::TBG;
  g.t0_ = t0;
  g.tf_ = tf;
  g.alpha0_ = alpha0;
  g.delta_ = delta;
  return g;
}

double Gain::zeta(double t) const {
  if (kind_ != Kind::TBG) return 0.0;
  return quintic((t - t0_) / (tf_ - t0_));
}

double Gain::zeta_dot(double t) const {
  if (kind_ != Kind::TBG) return 0.0;
  const double T = tf_ - t0_;
  return quintic_derivative((t - t0_) / T) / T;
}

double Gain::alpha(double t) const {
  if (kind_ != Kind::TBG) return alpha0_;
  return alpha0_ + zeta_dot(t) / (1.0 - zeta(t) + delta_);
}

double Gain::error_ratio(double t) const {
  if (kind_ != Kind::TBG) return std::exp(-alpha0_ * std::max(t, 0.0));
  return std::exp(-alpha0_ * (t - t0_)) * (1.0 - zeta(t) + delta_) / (1.0 + delta_);
}

double Gain::residual_ratio() const {
  if (kind_ != Kind::TBG) return 0.0;
  return std::exp(-alpha0_ * (tf_ - t0_)) * delta_ / (1.0 + delta_);
}

double Gain::peak_alpha() const {
  if (kind_ != Kind::TBG) return alpha0_;
  // α is unimodal on [t0, tf]: golden-section search on the normalized time.
  const double T = tf_ - t0_;
  auto f = [&](double s) { return alpha(t0_ + s * T); };
  double a = 0.0, b = 1.0;
  const double r = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - r * (b - a), d = a + r * (b - a);
  for (int i = 0; i < 100; ++i) {
    if (f(c) > f(d)) b = d; else a = c;
    c = b - r * (b - a);
    d = a + r * (b - a);
  }
  return f(0.5 * (a + b));
}

Gain Gain::shifted(double dt) const {
  Gain g = *this;
  if (kind_ == Kind::TBG) {
    g.t0_ += dt;
    g.tf_ += dt;
  }
  return g;
}

}  // namespace teamstack
