// A dense dot product in four partial sums (internal).
#pragma once

namespace teamstack {
namespace detail {

/// Σ a_j b_j over j < n in four partial sums: independent chains (no loop-carried dependency
/// on one accumulator), which the compiler keeps in vector registers. The sums are added as
/// (s0 + s1) + (s2 + s3), so a result does not depend on which caller computed it.
inline double dot4(const double* a, const double* b, int n) {
  double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0;
  int j = 0;
  for (; j + 4 <= n; j += 4) {
    s0 += a[j] * b[j];
    s1 += a[j + 1] * b[j + 1];
    s2 += a[j + 2] * b[j + 2];
    s3 += a[j + 3] * b[j + 3];
  }
  for (; j < n; ++j) s0 += a[j] * b[j];
  return (s0 + s1) + (s2 + s3);
}

}  // namespace detail
}  // namespace teamstack
