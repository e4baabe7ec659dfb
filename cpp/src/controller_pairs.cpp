// Controller: the rows of a pair-avoidance set (docs/design.md#crowds). Each pair (i, j) is
// the barrier row u·(q̇_i − q̇_j) ≥ −γ e_ij, e_ij = ‖q_i − q_j‖ − r_i − r_j − d_s, u the unit
// vector from j to i. With speed bounds s_i, s_j the row's left side is at least
// −(s_i + s_j) for every command within the limits, so a row whose bound is below that
// cannot bind and is left out (the same test as drop_barriers()); it can bind only when
//   ‖q_i − q_j‖ < D = r_i + r_j + d_s + (s_i + s_j)/γ,
// so the candidate pairs are those in neighbouring cells of a grid of cell size max D.
#include <algorithm>
#include <cmath>
#include <limits>

#include "controller_internal.hpp"
#include "teamstack/tasks.hpp"

namespace teamstack {

void Controller::pair_rows(Entry& en, const double* q) {
  const PairAvoidanceSetTask& T = *en.pairs;
  const int k = en.k;
  const double gamma = en.opt.gamma, ds = T.safety_distance();
  const int idx = static_cast<int>(&en - entries_.data());
  // speed bounds; pruning needs all of them finite
  pspeed_.resize(static_cast<size_t>(k));
  bool bounded = drop_barriers_;
  double smax = 0.0;
  for (int j = 0; j < k; ++j) {
    const double s = speed_bound_of(T.robot(j));
    pspeed_[static_cast<size_t>(j)] = s;
    if (!std::isfinite(s)) bounded = false;
    smax = std::max(smax, s);
  }
  const double reach = bounded ? 2.0 * T.max_radius() + ds + (2.0 * smax * (1.0 + 1e-9) + 1e-12) / gamma
                               : std::numeric_limits<double>::infinity();
  const bool ramp = en.a < 1.0;
  double best = std::numeric_limits<double>::infinity();
  long long kept = 0;
  auto consider = [&](int i, int j) {
    const double* qi = q + 2 * T.robot(i);
    const double* qj = q + 2 * T.robot(j);
    const double dx = qi[0] - qj[0], dy = qi[1] - qj[1];
    const double d = std::hypot(dx, dy);
    const double e = d - T.radius(i) - T.radius(j) - ds;
    best = std::min(best, e);
    const double b = -gamma * e;
    if (bounded && b <= -(pspeed_[static_cast<size_t>(i)] + pspeed_[static_cast<size_t>(j)]) * (1.0 + 1e-9) - 1e-12)
      return;  // cannot bind within the limits
    double ux = 1.0, uy = 0.0;
    if (d > 1e-12) {
      ux = dx / d;
      uy = dy / d;
    }
    double lower = b;
    if (ramp) {  // from what the previous command satisfied to the real bound
      const int a = T.robot(i), c = T.robot(j);
      const double jq = ux * (prev_qdot_[2 * static_cast<size_t>(a)] - prev_qdot_[2 * static_cast<size_t>(c)]) +
                        uy * (prev_qdot_[2 * static_cast<size_t>(a) + 1] - prev_qdot_[2 * static_cast<size_t>(c) + 1]);
      lower = en.a * b + (1.0 - en.a) * std::min(b, have_prev_ ? jq : b);
    }
    prows_.push_back(PairRow{idx, en.level, T.robot(i), T.robot(j), ux, uy, lower});
    ++kept;
  };
  auto all_pairs = [&]() {
    for (int i = 0; i < k; ++i)
      for (int j = i + 1; j < k; ++j) consider(i, j);
  };
  const bool active = en.a > 0.0;
  if (!active) {
    // not in the stack: only its value (for status and triggers)
    const size_t mark = prows_.size();
    all_pairs();
    prows_.resize(mark);
    kept = 0;
  } else if (!std::isfinite(reach)) {
    all_pairs();
  } else {
    grid_.resize(static_cast<size_t>(k));
    for (int j = 0; j < k; ++j) {
      const double* qj = q + 2 * T.robot(j);
      grid_[static_cast<size_t>(j)] = GridItem{static_cast<long long>(std::floor(qj[0] / reach)),
                                               static_cast<long long>(std::floor(qj[1] / reach)), j};
    }
    auto less = [](const GridItem& x, const GridItem& y) {
      return x.cx != y.cx ? x.cx < y.cx : x.cy != y.cy ? x.cy < y.cy : x.j < y.j;
    };
    std::sort(grid_.begin(), grid_.end(), less);
    for (const GridItem& gi : grid_) {
      // the cell itself and the four cells after it in (cx, cy) order: each pair once
      const long long nb[5][2] = {{0, 0}, {0, 1}, {1, -1}, {1, 0}, {1, 1}};
      for (const auto& o : nb) {
        const GridItem lo{gi.cx + o[0], gi.cy + o[1], o[0] == 0 && o[1] == 0 ? gi.j + 1 : -1};
        auto it = std::lower_bound(grid_.begin(), grid_.end(), lo, less);
        for (; it != grid_.end() && it->cx == lo.cx && it->cy == lo.cy; ++it) {
          const int i = std::min(gi.j, it->j), j = std::max(gi.j, it->j);
          consider(i, j);
        }
      }
    }
    // the closest pair is among the candidates when it is closer than one cell
    if (!(best + 2.0 * T.max_radius() + ds < reach)) {
      const size_t mark = prows_.size();
      const long long keep = kept;
      best = std::numeric_limits<double>::infinity();
      all_pairs();
      prows_.resize(mark);
      kept = keep;
    }
  }
  e_[static_cast<size_t>(en.off_e)] = k > 1 ? best : 0.0;
  et_[static_cast<size_t>(en.off_e)] = 0.0;
  rate_[static_cast<size_t>(en.off_e)] = -gamma * e_[static_cast<size_t>(en.off_e)];
  std::fill(J_.begin() + en.off_J, J_.begin() + en.off_J + 2 * k, 0.0);
  if (active) pair_dropped_ += static_cast<int>(static_cast<long long>(k) * (k - 1) / 2 - kept);
}

// Sorts the kept rows by (group, level, entry) and records each group's range.
void Controller::order_pair_rows() {
  prow_order_.resize(prows_.size());
  for (size_t i = 0; i < prows_.size(); ++i) prow_order_[i] = static_cast<int>(i);
  std::sort(prow_order_.begin(), prow_order_.end(), [&](int x, int y) {
    const PairRow &a = prows_[static_cast<size_t>(x)], &b = prows_[static_cast<size_t>(y)];
    const int ga = robot_group_[static_cast<size_t>(a.a)], gb = robot_group_[static_cast<size_t>(b.a)];
    if (ga != gb) return ga < gb;
    if (a.level != b.level) return a.level < b.level;
    return x < y;
  });
  for (int g = 0; g < n_groups_; ++g) groups_[static_cast<size_t>(g)].prow_begin = groups_[static_cast<size_t>(g)].prow_end = 0;
  size_t i = 0;
  while (i < prow_order_.size()) {
    const int g = robot_group_[static_cast<size_t>(prows_[static_cast<size_t>(prow_order_[i])].a)];
    size_t j = i;
    while (j < prow_order_.size() && robot_group_[static_cast<size_t>(prows_[static_cast<size_t>(prow_order_[j])].a)] == g) ++j;
    groups_[static_cast<size_t>(g)].prow_begin = static_cast<int>(i);
    groups_[static_cast<size_t>(g)].prow_end = static_cast<int>(j);
    i = j;
  }
}

}  // namespace teamstack
