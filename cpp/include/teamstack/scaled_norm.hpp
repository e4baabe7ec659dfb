// The Euclidean norm of residuals, slacks and errors, accumulated with the scaling of
// LAPACK's nrm2 (‖x‖ = scale·sqrt(Σ (x_i/scale)²), scale = max |x_i|): its squares neither
// overflow nor underflow, so ‖x‖ is finite whenever it is representable (entries near
// 1e300 give a norm near 1e300, not inf; entries near 1e-200 do not vanish). A NaN entry
// gives NaN, an infinite one inf.
#pragma once

#include <cmath>

namespace teamstack {

class ScaledNorm {
 public:
  void add(double x) {
    const double a = std::abs(x);
    if (a == 0.0) return;
    if (a > scale_) {
      const double r = scale_ / a;
      ssq_ = 1.0 + ssq_ * r * r;
      scale_ = a;
    } else if (a == scale_) {
      ssq_ += 1.0;  // also a second inf (inf/inf would be NaN)
    } else {
      const double r = a / scale_;  // NaN falls here and propagates
      ssq_ += r * r;
    }
  }
  double value() const { return scale_ * std::sqrt(ssq_); }

 private:
  double scale_ = 0.0, ssq_ = 0.0;
};

/// ‖x‖ of n values, scaled as ScaledNorm.
inline double scaled_norm(const double* x, int n) {
  ScaledNorm s;
  for (int i = 0; i < n; ++i) s.add(x[i]);
  return s.value();
}

}  // namespace teamstack
