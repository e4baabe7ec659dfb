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
  // The window's length T = tf − t0 enters every formula (s = (t − t0)/T, ζ̇ = ζ'(s)/T,
  // e^{−α0 T}): it must be a finite number, not an overflow of two finite times.
  if (!std::isfinite(tf - t0)) {
    std::ostringstream s;
    s << "tf: expected a window tf - t0 that is a finite number of seconds, got t0 = " << t0 << ", tf = " << tf
      << " (tf - t0 overflows)";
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
  // α peaks near ~3.42/(T δ^{1/3}): a window too short for its δ overflows it
  const double peak = g.peak_alpha();
  if (!std::isfinite(peak)) {
    std::ostringstream s;
    s << "tf: expected a window tf - t0 long enough for alpha to stay finite with delta = " << delta
      << ", got tf - t0 = " << tf - t0 << " s (alpha would overflow)";
    throw_invalid(s.str());
  }
  return g;
}

double Gain::zeta(double t) const {
  if (kind_ != Kind::TBG) return 0.0;
  return quintic((t - t0_) / (tf_ - t0_));
}

// 1 − ζ(t) = ζ evaluated on the time left, (tf − t)/T (the quintic is symmetric:
// q(1 − s) = 1 − q(s)): no cancellation near tf, where 1 − ζ is as small as δ, so α and
// the error ratio stay accurate (and positive) for any δ > 0.
double Gain::remaining(double t) const {
  if (kind_ != Kind::TBG) return 1.0;
  return quintic((tf_ - t) / (tf_ - t0_));
}

double Gain::zeta_dot(double t) const {
  if (kind_ != Kind::TBG) return 0.0;
  const double T = tf_ - t0_;
  return quintic_derivative((t - t0_) / T) / T;
}

double Gain::alpha(double t) const {
  if (kind_ != Kind::TBG) return alpha0_;
  return alpha0_ + zeta_dot(t) / (remaining(t) + delta_);
}

double Gain::error_ratio(double t) const {
  if (kind_ != Kind::TBG) return std::exp(-alpha0_ * std::max(t, 0.0));
  // α0 = 0: no exponential part (also when t − t0 overflows, where 0·∞ would be NaN)
  const double decay = alpha0_ == 0.0 ? 1.0 : std::exp(-alpha0_ * (t - t0_));
  return decay * (remaining(t) + delta_) / (1.0 + delta_);
}

double Gain::residual_ratio() const {
  if (kind_ != Kind::TBG) return 0.0;
  return std::exp(-alpha0_ * (tf_ - t0_)) * delta_ / (1.0 + delta_);
}

double Gain::peak_alpha() const {
  if (kind_ != Kind::TBG) return alpha0_;
  // α(t) = α0 + φ(s)/T with φ(s) = ζ'(s)/(1 − ζ(s) + δ) on the normalized time s, which is
  // unimodal on [0, 1]: golden-section search on φ (free of T and t0, so neither a tiny
  // window nor a far-away one degrades it), then one division by T.
  auto phi = [&](double s) { return quintic_derivative(s) / (quintic(1.0 - s) + delta_); };
  double a = 0.0, b = 1.0;
  const double r = 0.5 * (std::sqrt(5.0) - 1.0);
  double c = b - r * (b - a), d = a + r * (b - a);
  for (int i = 0; i < 100; ++i) {
    if (phi(c) > phi(d)) b = d; else a = c;
    c = b - r * (b - a);
    d = a + r * (b - a);
  }
  return alpha0_ + phi(0.5 * (a + b)) / (tf_ - t0_);
}

Gain Gain::shifted(double dt) const {
  require_finite(dt, "dt");
  if (kind_ != Kind::TBG) return *this;
  const double t0 = t0_ + dt, tf = tf_ + dt;
  if (!std::isfinite(t0) || !std::isfinite(tf) || !(tf > t0)) {
    std::ostringstream s;
    s << "dt: expected a shift that keeps the window [t0, tf] = [" << t0_ << ", " << tf_
      << "] finite and non-empty, got dt = " << dt << " (window [" << t0 << ", " << tf << "])";
    throw_invalid(s.str());
  }
  return tbg(t0, tf, alpha0_, delta_);
}

}  // namespace teamstack
