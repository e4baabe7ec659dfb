// Pieces shared by the solver's paths (solver_active_set.cpp, solver_fast_path.cpp).
#pragma once

#include <algorithm>
#include <cmath>
#include <vector>

#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"
#include "workspace.hpp"

namespace teamstack {
namespace solver_detail {

using detail::grow;

inline double scale_of(double bound) { return std::max(1.0, std::abs(bound)); }

/// The violation of a value v against [lo, hi] (0 inside).
inline double violation(double v, double lo, double hi) {
  if (v > hi) return v - hi;
  if (v < lo) return v - lo;
  return 0.0;
}

/// Fills rep.residual (‖violation‖ at the final q̇) and rep.active (the inequality rows at or
/// beyond a bound, by the slack tolerance rule) from the level's row values; row_value(i)
/// returns J_i q̇. The one definition of both, used by every path.
template <class RowValue>
void report_at_solution(const Level& L, double slack_tolerance, RowValue row_value, LevelReport& rep) {
  const int m = static_cast<int>(L.jacobian.rows());
  rep.rows = m;
  rep.active.clear();
  ScaledNorm s2;
  for (int i = 0; i < m; ++i) {
    const double v = row_value(i), lo = L.lo(i), hi = L.hi(i);
    s2.add(violation(v, lo, hi));
    if (lo != hi && (v >= hi - slack_tolerance * scale_of(hi) || v <= lo + slack_tolerance * scale_of(lo)))
      rep.active.push_back(i);
  }
  rep.residual = s2.value();
}

}  // namespace solver_detail
}  // namespace teamstack
