#include "teamstack/errors.hpp"

#include <cmath>
#include <cstdint>
#include <cstring>
#include <sstream>

namespace teamstack {

namespace {

// True when none of the n values has all exponent bits set (±inf, NaN): integer operations
// without an early exit, which the compiler vectorizes (on the high 32 bits, which hold the
// exponent: 32-bit compares are in every x86-64's SSE2, 64-bit ones are not).
bool all_finite(const double* p, Eigen::Index n) {
  constexpr std::uint32_t kExponent = 0x7FF00000u;
  std::uint32_t bad = 0;
  for (Eigen::Index i = 0; i < n; ++i) {
    std::uint64_t bits;
    std::memcpy(&bits, p + i, sizeof bits);
    bad |= static_cast<std::uint32_t>((static_cast<std::uint32_t>(bits >> 32) & kExponent) == kExponent);
  }
  return bad == 0;
}

}  // namespace

void throw_invalid(const std::string& message) { throw Error(ErrorKind::InvalidArgument, message); }
void throw_shape(const std::string& message) { throw Error(ErrorKind::Shape, message); }

void require_finite(const Eigen::Ref<const Eigen::MatrixXd>& a, const char* what) {
  bool finite = true;
  for (Eigen::Index j = 0; j < a.cols(); ++j) finite = finite && all_finite(a.data() + j * a.outerStride(), a.rows());
  if (finite) return;  // else the loop below finds the entry for the message
  for (Eigen::Index j = 0; j < a.cols(); ++j)
    for (Eigen::Index i = 0; i < a.rows(); ++i)
      if (!std::isfinite(a(i, j))) {
        std::ostringstream s;
        s << what << ": expected finite values, got " << a(i, j) << " at index ";
        if (a.cols() == 1) s << i; else s << "(" << i << ", " << j << ")";
        throw_invalid(s.str());
      }
}

void require_finite(double v, const char* what) {
  if (!std::isfinite(v)) {
    std::ostringstream s;
    s << what << ": expected a finite number, got " << v;
    throw_invalid(s.str());
  }
}

void require_positive(double v, const char* what) {
  require_finite(v, what);
  if (!(v > 0.0)) {
    std::ostringstream s;
    s << what << ": expected a value > 0, got " << v;
    throw_invalid(s.str());
  }
}

void require_nonnegative(double v, const char* what) {
  require_finite(v, what);
  if (!(v >= 0.0)) {
    std::ostringstream s;
    s << what << ": expected a value >= 0, got " << v;
    throw_invalid(s.str());
  }
}

}  // namespace teamstack
