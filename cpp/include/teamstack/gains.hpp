// Task gains: the desired task rate is ė* = −α(t) e.
//  - constant: α(t) = α (exponential convergence, eq. 5);
//  - TBG terminal attractor (eq. 19): α(t) = α0 + ζ̇(t) / (1 − ζ(t) + δ) with the
//    quintic time base ζ(s) = 10s³ − 15s⁴ + 6s⁵, s = (t − t0)/(tf − t0) (docs/design.md#gains).
// Under ė = −α(t)e the error follows e(t) = e(t0) e^{−α0(t−t0)} (1 − ζ(t) + δ)/(1 + δ)
// (eq. 29), so e(tf) = e(t0) e^{−α0 T} δ/(1 + δ) whatever e(t0).
#pragma once

#include "teamstack/defaults.hpp"

namespace teamstack {

class Gain {
 public:
  enum class Kind { Constant, TBG };

  /// Constant gain α > 0 [1/s].
  static Gain constant(double alpha);
  /// TBG gain over [t0, tf] [s], α0 >= 0 [1/s], δ > 0.
  static Gain tbg(double t0, double tf, double alpha0 = defaults::alpha0, double delta = defaults::delta);

  Gain() = default;  // constant, α = 1
  Kind kind() const { return kind_; }
  bool is_tbg() const { return kind_ == Kind::TBG; }

  double alpha(double t) const;
  /// Time base ζ(t) in [0, 1] (0 for constant gains).
  double zeta(double t) const;
  /// dζ/dt [1/s].
  double zeta_dot(double t) const;

  double t0() const { return t0_; }
  double tf() const { return tf_; }
  double alpha0() const { return alpha0_; }
  double delta() const { return delta_; }
  /// Constant gain value (α0 for TBG).
  double alpha_constant() const { return alpha0_; }

  /// e(t)/e(t0) under ė = −α(t) e (eq. 29 for TBG, e^{−α (t−t0)} for constant, with t0 = 0).
  double error_ratio(double t) const;
  /// e(tf)/e(t0) = e^{−α0 T} δ/(1 + δ) (TBG only; 0 for constant gains).
  double residual_ratio() const;
  /// Largest α(t) over the window (TBG) or α (constant) [1/s].
  double peak_alpha() const;
  /// The same gain with its window moved by dt seconds.
  Gain shifted(double dt) const;

 private:
  double remaining(double t) const;  ///< 1 − ζ(t), computed without cancellation
  Kind kind_ = Kind::Constant;
  double t0_ = 0.0, tf_ = 0.0, alpha0_ = 1.0, delta_ = 0.0;
};

/// Quintic smoothstep 10s³ − 15s⁴ + 6s⁵ clamped to [0, 1], and its derivative in s.
double quintic(double s);
double quintic_derivative(double s);

}  // namespace teamstack
