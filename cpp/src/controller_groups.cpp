// Controller: independent groups of robots (coupled only through active tasks).
#include <algorithm>
#include <cmath>
#include <sstream>

#include "controller_internal.hpp"
#include "teamstack/errors.hpp"

namespace teamstack {

using controller_detail::grow;
using controller_detail::is_trigger;

int Controller::find_root(int r) {
  while (parent_[static_cast<size_t>(r)] != r) {
    parent_[static_cast<size_t>(r)] = parent_[static_cast<size_t>(parent_[static_cast<size_t>(r)])];
    r = parent_[static_cast<size_t>(r)];
  }
  return r;
}

// Whether last step's grouping holds for this step: it depends only on the layout, the
// limits, which entries are in the stack and in U, and the pair rows (none now or then).
// Records this step's key.
bool Controller::same_grouping() {
  bool same = group_key_version_ == version_ && group_key_limits_ == limits_version_ && !group_key_prows_ &&
              prows_.empty() && group_key_.size() == entries_.size();
  group_key_.resize(entries_.size());
  for (size_t i = 0; i < entries_.size(); ++i) {
    const Entry& en = entries_[i];
    const unsigned char key =
        in_stack(en) ? static_cast<unsigned char>(1 | (en.a < 1.0 || is_trigger(en.opt.policy)) << 1) : 0;
    same = same && group_key_[i] == key;
    group_key_[i] = key;
  }
  group_key_version_ = version_;
  group_key_limits_ = limits_version_;
  group_key_prows_ = !prows_.empty();
  return same;
}

// Splits the robots into groups coupled by the active tasks (one group for all robots
// when split_groups is off) and lays out each group's entries, U members and caches.
void Controller::build_groups() {
  if (same_grouping()) return;
  const int N = n_robots_;
  parent_.resize(N);
  robot_group_.resize(N);
  local_of_.resize(N);
  for (int r = 0; r < N; ++r) parent_[static_cast<size_t>(r)] = r;
  for (const PairRow& pr : prows_) {  // pair sets couple only through their kept rows
    const int ra = find_root(pr.a), rb = find_root(pr.b);
    if (ra != rb) parent_[static_cast<size_t>(rb)] = ra;
  }
  for (const auto& en : entries_) {
    if (!in_stack(en) || en.pairs) continue;
    const int r0 = find_root(en.task->robot(0));
    for (int j = 1; j < en.k; ++j) {
      const int rj = find_root(en.task->robot(j));
      if (rj != r0) parent_[static_cast<size_t>(rj)] = r0;
    }
  }
  if (!options_.split_groups)
    for (int r = 1; r < N; ++r) parent_[static_cast<size_t>(find_root(r))] = find_root(0);
  // compact group ids for robots that carry an active task
  group_of_.assign(N, -1);
  int G = 0;
  for (const auto& en : entries_) {
    if (!in_stack(en) || en.pairs) continue;
    const int root = find_root(en.task->robot(0));
    if (group_of_[static_cast<size_t>(root)] < 0) group_of_[static_cast<size_t>(root)] = G++;
  }
  for (const PairRow& pr : prows_) {
    const int root = find_root(pr.a);
    if (group_of_[static_cast<size_t>(root)] < 0) group_of_[static_cast<size_t>(root)] = G++;
  }
  // robots with limits are solved (and held within them) even without a task
  for (int r = 0; r < N && any_limit_rows_; ++r)
    if (has_limit_rows(r)) {
      const int root = find_root(r);
      if (group_of_[static_cast<size_t>(root)] < 0) group_of_[static_cast<size_t>(root)] = G++;
    }
  if (groups_.size() < static_cast<size_t>(G)) groups_.resize(G);
  for (int g = 0; g < G; ++g) {
    groups_[g].n = 0;
    groups_[g].entries.clear();
    groups_[g].members.clear();
    groups_[g].robots.clear();
    groups_[g].has_active = false;
    groups_[g].constrained = false;
    groups_[g].prepared = false;
  }
  for (int r = 0; r < N; ++r) {
    const int root = find_root(r);
    const int g = group_of_[static_cast<size_t>(root)];
    robot_group_[static_cast<size_t>(r)] = g;
    if (g >= 0) {
      local_of_[static_cast<size_t>(r)] = groups_[g].n / 2;
      groups_[g].n += 2;
      groups_[g].robots.push_back(r);
      if (has_limit_rows(r)) groups_[g].constrained = groups_[g].has_active = true;
    }
  }
  for (int idx : sorted_) {
    Entry& en = entries_[idx];
    en.bit = -1;
    en.group = -1;
    if (!in_stack(en) || en.pairs) {  // a pair set's rows are laid out per group by order_pair_rows()
      en.member = false;
      continue;
    }
    Group& g = groups_[static_cast<size_t>(robot_group_[static_cast<size_t>(en.task->robot(0))])];
    en.group = static_cast<int>(&g - groups_.data());
    g.entries.push_back(idx);
    if (en.opt.barrier) g.constrained = true;
    en.member = en.a < 1.0 || is_trigger(en.opt.policy);
    if (en.member) {
      en.bit = static_cast<int>(g.members.size());
      g.members.push_back(idx);
    } else {
      g.has_active = true;
    }
  }
  n_groups_ = G;
  if (prows_.empty()) {
    for (int g = 0; g < G; ++g) groups_[g].prow_begin = groups_[g].prow_end = 0;
    return;
  }
  order_pair_rows();
  for (int g = 0; g < G; ++g)
    if (groups_[g].prow_end > groups_[g].prow_begin) groups_[g].constrained = groups_[g].has_active = true;
}

// Checks the group's transition count against the cap and lays out its factor cache (per
// level, one node per inclusion pattern of the U members on and above it) and its subsets.
void Controller::prepare_group(Group& g, double t) {
  const int p = num_levels();
  const int u = static_cast<int>(g.members.size());
  if (u > options_.transition_cap) {
    std::ostringstream s;
    s << "step at t = " << t << ": " << u << " coupled tasks are in transition (or active triggers) at once; "
      << "the cap is " << options_.transition_cap << " (ControllerOptions.transition_cap)";
    throw Error(ErrorKind::TransitionLimit, s.str());
  }
  if (g.prepared) {  // the same grouping as last step (build_groups()): only the factors are new
    std::fill(g.factored.begin(), g.factored.begin() + g.nodes, 0);
    return;
  }
  g.level_prefix.resize(p);
  g.node_offset.resize(p);
  size_t s = 0;
  int count = 0, offset = 0;
  for (int l = 0; l < p; ++l) {
    for (; s < g.entries.size() && entries_[g.entries[s]].level == l; ++s)
      if (entries_[g.entries[s]].member) ++count;
    g.level_prefix[l] = count;
    g.node_offset[l] = offset;
    offset += 1 << count;
  }
  g.structured = options_.path == ControllerOptions::Path::Structured ||
                 (options_.path == ControllerOptions::Path::Auto && g.n > 16);
  if (g.factors.size() < static_cast<size_t>(offset)) g.factors.resize(offset);
  if (g.structured && g.snodes.size() < static_cast<size_t>(offset)) g.snodes.resize(offset);
  g.factored.assign(offset, 0);
  const int subsets = 1 << u;
  grow(g.sol, static_cast<size_t>(subsets) * g.n);
  if (g.masks_u != u) {
    g.masks.clear();
    for (int c = 0; c <= u; ++c)
      for (int mask = 0; mask < subsets; ++mask)
        if (__builtin_popcount(static_cast<unsigned>(mask)) == c) g.masks.push_back(mask);
    g.masks_u = u;
  }
  g.nodes = offset;
  g.prepared = true;
}

// Solves every subset of the group's U in order of size, copies the full solution back into
// the team's q̇ and adds the group's rows to the per-level residuals.
void Controller::solve_group(Group& g, double* qdot, int gi) {
  const int subsets = 1 << g.members.size();
  for (int mask : g.masks) {
    double* out = g.sol.data() + static_cast<size_t>(mask) * g.n;
    if (mask == 0 && !g.has_active) {
      std::fill(out, out + g.n, 0.0);
      continue;
    }
    if (g.constrained) solve_subset_constrained(g, gi, mask, out);
    else solve_subset(g, mask, out);
    ++diag_.solve_count;
  }
  diag_.restricted_solves += subsets - 1;
  const double* full = g.sol.data() + static_cast<size_t>(subsets - 1) * g.n;
  for (size_t lr = 0; lr < g.robots.size(); ++lr) {
    const int r = g.robots[lr];
    qdot[2 * r] = full[2 * lr];
    qdot[2 * r + 1] = full[2 * lr + 1];
  }
  for (int k = g.prow_begin; k < g.prow_end; ++k) {
    const PairRow& pr = prows_[static_cast<size_t>(prow_order_[static_cast<size_t>(k)])];
    const int a = local_of_[static_cast<size_t>(pr.a)], b = local_of_[static_cast<size_t>(pr.b)];
    const double jq = pr.ux * (full[2 * a] - full[2 * b]) + pr.uy * (full[2 * a + 1] - full[2 * b + 1]);
    const double d = std::min(jq - pr.lower, 0.0);
    level_norm_[pr.level].add(d);
  }
  // residuals of the full solve against the desired values it used (while the group is hot)
  for (int idx : g.entries) {
    const Entry& en = entries_[idx];
    task_J_local(en, full, jq_.data());
    for (int i = 0; i < en.m; ++i) {
      double d = jq_[i] - des_[en.off_e + i];
      if (en.opt.barrier) d = std::min(d, 0.0);  // a barrier row is violated only below its bound
      level_norm_[en.level].add(d);
    }
  }
}

}  // namespace teamstack
