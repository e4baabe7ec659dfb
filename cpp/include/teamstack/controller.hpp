// The online controller: a team of N robots, a stack of tasks on strict priority
// levels with their gains and activation policies, and smooth insertion, removal
// and priority swaps (intermediate desired values, docs/design.md#transitions, #switching).
//
// step(t, q) evaluates every task, advances activations and triggers, and solves
//   S(A ∪ W) for every W ⊆ U   (A: fully active tasks, U: tasks in transition and
//                               active state-triggered tasks)
// in order of |W|, each task k ∈ W with the intermediate desired value
//   ė'_k(W) = a_k ė_k + (1 − a_k) J_k S(W ∖ {k}),
// sharing the level factorizations of common priority prefixes between subsets.
// Robots coupled by no active task are solved as independent groups, each with its
// own subsets, on the dense or the structured path (ControllerOptions).
#pragma once

#include <limits>
#include <memory>
#include <optional>
#include <string>
#include <unordered_set>
#include <vector>

#include "teamstack/activation.hpp"
#include "teamstack/defaults.hpp"
#include "teamstack/gains.hpp"
#include "teamstack/limits.hpp"
#include "teamstack/models.hpp"
#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/task.hpp"

namespace teamstack {

class PairAvoidanceSetTask;

enum class Policy {
  Always,  ///< active from the start (or from its insertion)
  Window,  ///< active on [start, end): ramps up at start, down at end
  Early,   ///< state trigger, unilateral: ė ≥ −α e, on when d < d_a and the rest approaches too fast
  Paper,   ///< state trigger as in the paper: on when e < 0 (inside d_s), regulates e → 0
};
Policy parse_policy(const std::string& name);
std::string policy_name(Policy p);

struct TaskOptions {
  Gain gain = Gain::constant(1.0);
  Policy policy = Policy::Always;
  double start = -std::numeric_limits<double>::infinity();  ///< Window policy [s]
  double end = std::numeric_limits<double>::infinity();     ///< Window policy [s]
  TransitionShape shape = TransitionShape::Cosine;
  double duration = 0.0;  ///< transition duration [s]; 0 = abrupt
  /// Early policy: switch-on distance d_a [m] (error e < d_a − d_s); unset = d_s +
  /// defaults::early_margin. When set it must be finite and > d_s (early) or >= d_s (paper);
  /// NaN is refused, not taken as unset.
  std::optional<double> activation_distance;
  /// Triggers switch off only when the rest of the stack beats the bound by this margin
  /// [task units/s] (hysteresis against chattering).
  double hysteresis = defaults::hysteresis;
  /// Names of state-triggered tasks this task gives way to: while any of them is
  /// switched on, this task ramps out (over `duration`), and back in once all are off.
  std::vector<std::string> yield_to;
  /// When a task that gave way comes back at time t, its gain becomes a TBG over
  /// [t, t + rejoin_time] (keeping α0 and δ of its gain): it converges again at a
  /// prescribed time. Unset: keep the original gain. When set it must be finite, > 0 and
  /// long enough for that TBG's α to stay finite (NaN is refused, not taken as unset).
  std::optional<double> rejoin_time;
  /// Barrier form: the task is the always-present inequality ė ≥ −γ e on each row (e ≥ 0
  /// is the safe set), J q̇ ≥ −γ e − ∂e/∂t, instead of the equality ė = −α e. It never
  /// switches, so the command stays continuous. With a window (or insert/remove) the bound
  /// ramps from what the current motion satisfies to −γ e − ∂e/∂t. Not with state triggers.
  bool barrier = false;
  double gamma = defaults::barrier_gamma;  ///< barrier rate γ [1/s] (> 0)
};

struct ControllerOptions {
  int transition_cap = defaults::transition_cap;  ///< most coupled tasks in transition at once (2^cap solves per step)
  /// Solve independent groups of robots (coupled only through active tasks) separately;
  /// exact, and transitions then cost 2^n_tr only within a group. Off: one dense hierarchy.
  bool split_groups = true;
  /// How each group's hierarchy is factored. Dense: a null-space basis over all the group's
  /// columns (O(n²) per level). Structured: the row space of the levels above, kept as
  /// blocks on the supports of the rows, so local tasks stay local and global tasks are a
  /// few dense rows (about linear in N). Auto: structured for groups of more than 8 robots.
  enum class Path { Auto, Dense, Structured } path = Path::Auto;
  /// Structured path: a component of at least this many rows (each row touching a few
  /// robots, e.g. a chain or crowd of pair tasks) keeps its row space as the
  /// sparse rows and an LDLᵀ factor of their Gram matrix, and a level below it of
  /// single-robot rows that fix every column of the component is solved through the sparse
  /// KKT system instead of densely (docs/design.md#structure). Same answer; 0: never.
  int sparse_rows = 32;
  SolverOptions solver;
  /// Throws InvalidArgument naming the option unless every option is in range (called by
  /// the Controller constructor).
  void validate() const;
};
ControllerOptions::Path parse_path(const std::string& name);  ///< 'auto', 'dense' or 'structured'
std::string path_name(ControllerOptions::Path path);

/// The options as the controller applies them (add_task and insert call it): a task with a
/// finite start or end and the 'always' policy gets the 'window' policy; the abrupt shape
/// has no duration.
TaskOptions normalized(TaskOptions options);

/// Per-step diagnostics of one stack entry.
struct EntryStatus {
  std::string name;
  std::string kind;
  int level = 1;             ///< priority level, numbered from 1 (highest)
  double activation = 0.0;
  double alpha = 0.0;        ///< α(t) of its gain
  double error_norm = 0.0;   ///< ‖e(q, t)‖
  bool in_transition = false;
  bool leaving = false;      ///< being removed (or the old copy of a swapped task)
  int activations = 0;       ///< number of switch-on events so far (triggers and windows)
  int deactivations = 0;
};

struct StepDiagnostics {
  double t = 0.0;
  int n_transition = 0;        ///< |U| summed over groups
  int groups = 0;              ///< independent robot groups solved
  int restricted_solves = 0;   ///< strict subsets W ⊊ U solved: Σ_groups 2^|U_g| − 1
  int solve_count = 0;         ///< hierarchy solves actually run this step
  int factorizations = 0;      ///< level factorizations computed (shared across subsets)
  std::vector<LevelReport> levels;
  /// The limits on top of the hierarchy (summed over groups): [0] speed and wheel rows,
  /// [1] acceleration rows. A nonzero slack_norm means they could not all hold (least
  /// violation; only the acceleration level can be infeasible).
  LevelReport limit_levels[2];
  int barrier_rows = 0;          ///< barrier rows in the full solves
  int dropped_barrier_rows = 0;  ///< barrier rows left out: they provably cannot bind within the limits
  int capped_levels = 0;         ///< levels that stopped at the active-set iteration cap
  /// Groups solved as one strictly convex QP (limits, barrier levels, then one full-rank
  /// equality level: docs/design.md#crowds) and groups of that form that fell back to the
  /// lexicographic solver (dependent active rows, infeasible limits or barriers, cap).
  int fast_groups = 0;
  int fast_fallbacks = 0;
  /// Of fast_groups: groups whose rows could not all hold, solved by the least-violation step
  /// (each level's certified least violation, its bounds relaxed to it, then the block QP:
  /// docs/design.md#crowds); their slack is in levels / limit_levels as the lexicographic
  /// solver reports it.
  int least_violation = 0;
  std::string fast_fallback_reason;  ///< why the last fallback of this step happened ("" if none)
  /// Structured path (docs/design.md#structure): components factored this step as sparse rows
  /// with the LDLᵀ of their Gram matrix, and levels' components solved through the KKT system
  /// below them (every column fixed).
  int sparse_components = 0;
  int kkt_components = 0;
};

class Controller {
 public:
  explicit Controller(int num_robots, ControllerOptions options = {});

  int num_robots() const { return n_robots_; }
  int num_levels() const { return static_cast<int>(levels_.size()); }
  const ControllerOptions& options() const { return options_; }

  // Priority levels are numbered from 1 (level 1 = highest priority) in every argument and
  // result of this class; level 0 or below is refused.
  //
  // Edits of the stack (add_level, set_damping, add_task, insert, remove, swap, reset,
  // clear_tasks) and step() itself are refused while a step is running, i.e. from a task's
  // callback (a Python tasks.Custom): they throw Error(InvalidArgument) and leave the stack
  // as it was. Edit between steps instead (e.g. decide in the callback, edit after step()).

  /// Appends a priority level at the bottom; returns its number (1 for the first).
  int add_level(double damping = 0.0);
  /// Creates a new level numbered `level` (1 .. num_levels() + 1), pushing the levels from
  /// there one number down; returns `level`.
  int add_level(double damping, int level);
  void set_damping(int level, double damping);
  double damping(int level) const;

  /// Adds a task before running (its activation follows its policy from the first step).
  void add_task(TaskPtr task, int level, const TaskOptions& options);
  /// Inserts a task at time t on a level: its activation ramps 0 → 1 over options.duration.
  /// With new_level, a new level numbered `level` is created (pushing the others down).
  void insert(TaskPtr task, int level, double t, const TaskOptions& options, bool new_level = false);
  /// Removes a task at time t: its activation ramps to 0 over `duration`, then it leaves.
  void remove(const std::string& name, double t, double duration,
              TransitionShape shape = TransitionShape::Cosine);
  /// Swaps the priorities of tasks a and b at time t over `duration`: the higher one is
  /// removed from its level while a copy is inserted on a new level just below the other.
  void swap(const std::string& a, const std::string& b, double t, double duration,
            TransitionShape shape = TransitionShape::Cosine);
  bool has_task(const std::string& name) const;
  std::vector<std::string> task_names() const;

  /// One control step: measured positions q (2N) [m] at time t [s] -> commanded q̇ (2N) [m/s].
  /// headings (N, optional) [rad]: θ of the unicycles with a model (their wheel-limit rows).
  void step(double t, const double* q, double* qdot, const double* headings = nullptr);

  /// Limits of robot `robot` (−1: every robot) on top of the hierarchy: no task overrides them.
  void set_limits(int robot, const RobotLimits& limits);
  const RobotLimits& limits(int robot) const;
  /// The robot model of `robot` (−1: every robot): a unicycle's wheel limit gives exact rows
  /// at its heading (passed to step()) when its limits have `wheels`.
  void set_robot_model(int robot, const RobotParams& params);
  /// Drop barrier rows that provably cannot bind within the speed limits (exact; default on).
  void set_drop_inactive_barriers(bool on) { drop_barriers_ = on; }
  /// Solve a group whose stack is limits, barrier levels and one full-column-rank equality
  /// level of single-robot tasks as one strictly convex QP (exact; default on). Off: always
  /// the lexicographic solver.
  void set_fast_constrained(bool on) { fast_constrained_ = on; }
  /// When such a group's rows cannot all hold, answer by the least-violation step (exact;
  /// default on). Off: the lexicographic solver answers those steps.
  void set_fast_least_violation(bool on) { fast_least_violation_ = on; }
  /// Whether a step is running (task callbacks run inside it; edits are refused then).
  bool in_step() const { return in_step_; }
  Eigen::VectorXd step(double t, const Eigen::Ref<const Eigen::VectorXd>& q);

  const StepDiagnostics& diagnostics() const { return diag_; }
  std::vector<EntryStatus> status() const;
  /// Error vector of an entry at the last step.
  Eigen::VectorXd error(const std::string& name) const;

  /// Restarts every activation and trigger as before the first step.
  void reset();
  /// Calls fn on every task object held by the stack (e.g. for a garbage collector).
  template <class Fn>
  void for_each_task(Fn&& fn) const {
    for (const auto& en : entries_) fn(en.task);
  }
  /// Drops every task (the levels stay).
  void clear_tasks();

  // Index access to the stack entries in insertion order (for logging); indices change
  // only when the stack changes, which bumps stack_version().
  int num_entries() const { return static_cast<int>(entries_.size()); }
  int stack_version() const {
    ensure_layout();
    return version_;
  }
  /// Index of the entry of task `name` (the one in the stack; while a removal ramps it out, the
  /// leaving one), or -1.
  int entry_index(const std::string& name) const {
    const int i = find_index(name);
    if (i >= 0) return i;
    for (size_t k = entries_.size(); k-- > 0;)
      if (entries_[k].name == name) return static_cast<int>(k);
    return -1;
  }
  const std::string& entry_name(int i) const { return entries_[static_cast<size_t>(i)].name; }
  int entry_dim(int i) const { return entries_[static_cast<size_t>(i)].task->dim(); }
  double entry_activation(int i) const { return entries_[static_cast<size_t>(i)].a; }
  double entry_alpha(int i) const { return entries_[static_cast<size_t>(i)].alpha; }
  /// The gain entry i uses now (after a rejoin: the TBG of its rejoin window).
  const Gain& entry_gain(int i) const { return entries_[static_cast<size_t>(i)].opt.gain; }
  const double* entry_error(int i) const {
    ensure_layout();
    return e_.data() + entries_[static_cast<size_t>(i)].off_e;
  }

 private:
  struct Entry {
    TaskPtr task;
    std::string name;
    TaskOptions opt;
    Activation act;
    int level = 0;          // 0-based index into levels_ (the API numbers levels from 1)
    int order = 0;          // insertion order: ties within a level
    bool leaving = false;   // ramps to 0 then is erased
    bool started = false;   // window policy: ramp-up issued
    bool ended = false;     // window policy: ramp-down issued
    bool trigger_on = false;
    bool yielded = false;   // currently given way to a yield_to trigger
    bool rejoining = false; // ramped out because of a yield: restart its TBG when back
    std::vector<int> yield_idx;  // entries of opt.yield_to (resolved by layout())
    int activations = 0, deactivations = 0;
    bool dropped = false;   // barrier that provably cannot bind this step: left out
    const PairAvoidanceSetTask* pairs = nullptr;  // a pair set: rows per pair (pair_rows())
    // evaluation (offsets into the controller's buffers)
    int m = 0, k = 0, off_e = 0, off_J = 0;
    double a = 0.0, alpha = 0.0;
    bool member = false;    // in U (subset enumeration)
    int bit = -1;           // its bit in its group's subset mask
    int group = -1;         // robot group of an active entry
    Activation initial;
  };
  struct LevelInfo {
    double damping = 0.0;
  };

  int n_robots_;
  ControllerOptions options_;
  std::vector<LevelInfo> levels_;
  std::vector<Entry> entries_;
  int next_order_ = 0;
  std::unordered_set<std::string> names_;  // names of the tasks in the stack (not leaving)
  int version_ = 0;
  bool dirty_ = true;  // the layout (offsets, order) must be rebuilt before use
  bool started_ = false;
  bool in_step_ = false;  // step() is running: edits (from task callbacks) are refused
  double last_t_ = -std::numeric_limits<double>::infinity();
  StepDiagnostics diag_;

  // Structured factorization of one level given the levels above (its parent chain):
  // the level's rows projected on the complement of the row space above, split into
  // components of connected support, each factored on its own columns.
  struct SparseComp;  // a sparse component's factors (controller_structured.cpp)
  struct StructuredNode {
    struct Comp {
      std::vector<int> rows;   // indices into the level's rows
      std::vector<int> cols;   // group columns (sorted)
      int stamp = -1;          // dedupe marker for candidate lookups
      LevelFactor F;
      // Dense: F on its own columns. Sparse: its rows and the LDLᵀ of their Gram matrix.
      // Fixed: single-robot rows that, with the Sparse component above on the same columns,
      // fix every column (solved through the KKT system).
      enum class Kind : unsigned char { Dense, Sparse, Fixed } kind = Kind::Dense;
      int rank = 0;
      std::shared_ptr<SparseComp> sp;
    };
    const StructuredNode* parent = nullptr;
    int m = 0, rank = 0, ncomp = 0;
    std::vector<Comp> comps;               // first ncomp used
    std::vector<int> robot_start, robot_list;  // robot -> local comps (with rank > 0)
    std::vector<int> dense;                // comps spanning every robot of the group
  };

  // A group of robots coupled by active tasks, solved as its own hierarchy.
  struct Group {
    int n = 0;                       // columns: 2 x robots of the group
    bool has_active = false;         // has fully active (non-U) entries
    bool constrained = false;        // has limit or barrier rows: solved as a lexicographic problem
    std::vector<int> robots;         // team indices of its robots, in local order
    std::vector<int> entries;        // active entries, by priority
    std::vector<int> members;        // entries in U, by priority
    std::vector<int> level_prefix;   // per level: U members on levels <= l
    std::vector<int> node_offset;    // per level: offset into factors
    std::vector<LevelFactor> factors;
    std::vector<char> factored;
    std::vector<double> sol;         // 2^|U| x n subset solutions (group columns)
    bool structured = false;
    std::vector<StructuredNode> snodes;  // structured path: one per factor-cache node
    std::vector<int> masks;          // subsets by popcount
    int masks_u = -1;
    int prow_begin = 0, prow_end = 0;  // its pair-set rows: prow_order_[begin, end), by level
    bool prepared = false;           // level_prefix .. masks laid out for the current grouping
    int nodes = 0;                   // factor-cache nodes (entries of factored)
  };
  // One kept row of a pair set: u·(q̇_a − q̇_b) ≥ lower (team robots a, b).
  struct PairRow {
    int entry, level, a, b;
    double ux, uy, lower;
  };
  std::vector<PairRow> prows_;
  std::vector<int> prow_order_;
  struct GridItem {
    long long cx, cy;
    int j;
  };
  std::vector<GridItem> grid_;
  std::vector<double> pspeed_;
  int pair_dropped_ = 0;
  void pair_rows(Entry& en, const double* q);
  void order_pair_rows();

  // workspace (grown on shape changes only)
  std::vector<double> e_, J_, et_, rate_;
  // limits (per robot) and the constrained path
  std::vector<RobotLimits> limits_;
  std::vector<RobotParams> models_;
  std::vector<char> has_model_, limited_;
  std::vector<char> limit_rows_;  // per robot: has_limit_rows() (set_limits, set_robot_model)
  bool any_limit_rows_ = false;
  bool any_barrier_ = false, any_pairs_ = false;  // of the entries (layout())
  // What the grouping of the last build_groups() depended on: the layout and limits it saw,
  // per entry in_stack | member << 1, and whether there were pair rows. Unchanged: reused.
  std::vector<unsigned char> group_key_;
  int group_key_version_ = -1, group_key_limits_ = -1, limits_version_ = 0;
  bool group_key_prows_ = true;
  bool same_grouping();
  void refresh_limit_rows();
  std::vector<double> theta_, prev_qdot_;
  bool have_prev_ = false, drop_barriers_ = true;
  double prev_t_ = 0.0, step_dt_ = 0.0;
  std::vector<double> lim_a_, lim_lo_, lim_hi_;
  struct Constrained {
    HierarchySolver solver;
    std::vector<Level> levels;
    HierarchyResult result;
    std::vector<int> signature;  // rows per level of the last full solve (warm start key)
  };
  std::vector<Constrained> csolve_;  // per group index
  struct FastPath;                   // the block QP of a group (controller_fast.cpp)
  std::vector<std::shared_ptr<FastPath>> fast_;  // per group index
  bool fast_constrained_ = true;
  bool fast_least_violation_ = true;
  bool solve_fast(Group& g, int gi, double* out);
  std::vector<int> sorted_;          // entry indices by (level, order)
  std::vector<Group> groups_;
  int n_groups_ = 0;
  std::vector<int> parent_, group_of_, robot_group_, local_of_;
  std::vector<double> Jlevel_, rhs_, des_, jq_;
  std::vector<ScaledNorm> level_norm_;  // per-level residual of the step
  // structured path workspace
  std::vector<double> sw_;                    // scatter values (group columns), kept zero
  std::vector<int> smark_, spos_, sroot_;     // column marks / positions, robot union-find
  std::vector<std::vector<int>> prow_cols_;   // projected rows of the level being factored
  std::vector<std::vector<double>> prow_vals_;
  std::vector<int> srow_comp_, sroot_comp_;
  std::vector<double> sx_, sb_, prow_norm_;
  int sstamp_ = 0;
  std::vector<int> srow_fix_, sfix_robot_, sx_idx_;     // sparse path: per level row / robot, its Fixed candidate
  struct FixCandidate {
    StructuredNode* node;
    int comp;
    bool ok;
  };
  std::vector<FixCandidate> sfix_;
  bool sfix_off_ = false;
  int sn_ = 0;                                // columns of the group being factored                     // retry of a node without Fixed components
  void mark_fixed_rows(Group& g, const StructuredNode* parent, size_t s0, size_t s1, int mask, double damping);
  bool factor_sparse(StructuredNode::Comp& comp, int n, double damping);
  bool factor_fixed(StructuredNode::Comp& comp, int n, double damping);
  void project_sparse(StructuredNode::Comp& comp, std::vector<int>& sup);
  void solve_sparse(StructuredNode::Comp& comp, const double* b, double* out);

  Entry& find(const std::string& name);
  const Entry& find(const std::string& name) const;
  int find_index(const std::string& name) const;
  void check_task(const TaskPtr& task, const std::string& name) const;
  /// 1-based level number of the API -> index into levels_ (allow_end: num_levels() + 1 too).
  int level_index(int level, bool allow_end) const;
  int insert_level(double damping, int index);
  void check_yields(const std::string& name, const TaskOptions& o) const;
  void refuse_in_step(const char* what) const;
  Entry& push_entry(TaskPtr task, const std::string& name, const TaskOptions& options, int level);
  void layout();
  void ensure_layout() const;
  void update_activations(double t);
  void update_triggers(double t, const double* qdot);
  void evaluate_tasks(double t, const double* q);
  void build_groups();
  void prepare_group(Group& g, double t);
  void solve_group(Group& g, double* qdot, int gi);
  int find_root(int r);
  void task_J_local(const Entry& en, const double* v, double* out) const;
  void task_J_times(const Entry& en, const double* v, double* out) const;
  void solve_subset(Group& g, int mask, double* out);
  bool constrained(const Group& g) const;
  void solve_subset_constrained(Group& g, int gi, int mask, double* out);
  void drop_barriers();
  bool has_limit_rows(int robot) const;
  /// Limit rows of one robot for one pass (0: speed and wheel rows; 1: acceleration rows
  /// around the previous command), shared by the constrained paths: the pass's limits, model
  /// and previous command (false when the pass has no rows for this robot), its row capacity,
  /// and its rows (a: 2 per row, lo, hi; the buffers grow as needed; returns the count).
  bool limit_pass(int robot, int pass, RobotLimits& l, const RobotParams*& model, const double*& prev) const;
  int limit_pass_capacity(int robot, int pass) const;
  int limit_pass_rows(int robot, int pass, std::vector<double>& a, std::vector<double>& lo,
                      std::vector<double>& hi) const;
  double speed_bound_of(int robot) const;
  /// In this step's stack: active and not a dropped barrier.
  static bool in_stack(const Entry& en) { return en.a > 0.0 && !en.dropped; }
  void assemble_dense_level(const Group& g, size_t s0, size_t s1, int mask, int m);
  void level_rhs(const Group& g, size_t s0, size_t s1, int mask, int m, bool full, const double* qdot);
  void factor_structured(Group& g, StructuredNode& node, const StructuredNode* parent, size_t s0, size_t s1,
                         int mask, double damping);
  int project_level_rows(Group& g, const StructuredNode* parent, size_t s0, size_t s1, int mask);
  void split_components(StructuredNode& node, int nrob);
  bool factor_components(StructuredNode& node, double damping);
  void index_components(StructuredNode& node, int n);
  void solve_structured(StructuredNode& node, const double* b, double* out);
  void desired(const Group& g, const Entry& en, int mask, double* out) const;
  static bool in_transition(const Entry& en, double t);
  int count_transitions(double t) const;
};

}  // namespace teamstack
