// API edges of the core (no Python): values that are refused where they enter (NaN for
// an optional option, a "whole team" task on a team too small for it, a gain window that
// overflows or collapses, waypoint times too close for a finite velocity), and norms that
// stay finite for residuals near 1e300 (the scaling of LAPACK's nrm2). Also run under
// AddressSanitizer/UBSan by scripts/test.sh.
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <memory>
#include <string>

#include "teamstack/controller.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/gains.hpp"
#include "teamstack/path.hpp"
#include "teamstack/scaled_norm.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/tasks.hpp"

#include "check.hpp"

using namespace teamstack;

static const double kNaN = std::numeric_limits<double>::quiet_NaN();
static const double kInf = std::numeric_limits<double>::infinity();

// True when f throws an InvalidArgument error whose message contains every word.
static bool refused(const std::function<void()>& f, std::initializer_list<const char*> words) {
  try {
    f();
  } catch (const Error& e) {
    if (e.kind() != ErrorKind::InvalidArgument) {
      std::printf("  wrong kind: %s\n", e.what());
      return false;
    }
    for (const char* w : words)
      if (std::string(e.what()).find(w) == std::string::npos) {
        std::printf("  '%s' not in: %s\n", w, e.what());
        return false;
      }
    return true;
  }
  return false;
}

static bool accepted(const std::function<void()>& f) {
  try {
    f();
    return true;
  } catch (const Error& e) {
    std::printf("  refused: %s\n", e.what());
    return false;
  }
}

static char g_msg[256];
static const char* msg(const char* fmt, double v) {
  std::snprintf(g_msg, sizeof g_msg, fmt, v);
  return g_msg;
}

// ---------------------------------------------------------------- options of add_task

static void add_pair_task(double activation_distance, Policy policy, double safety = 0.3) {
  Controller c(2);
  c.add_level();
  TaskOptions o;
  o.policy = policy;
  o.activation_distance = activation_distance;
  c.add_task(std::make_shared<PairAvoidanceTask>(0, 1, safety, "apart"), 1, o);
}

static void add_rejoining_task(double rejoin_time) {
  Controller c(2);
  c.add_level();
  TaskOptions trig;
  trig.policy = Policy::Early;
  c.add_task(std::make_shared<PairAvoidanceTask>(0, 1, 0.3, "apart"), 1, trig);
  TaskOptions o;
  o.yield_to = {"apart"};
  o.rejoin_time = rejoin_time;
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 1.0}), "reach"), 1, o);
}

static void test_optional_options() {
  // NaN is a value, not "unset": refused like inf and negatives
  for (double v : {kNaN, kInf, -kInf, -1.0}) {
    CHECK(refused([v] { add_pair_task(v, Policy::Early); }, {"activation_distance"}),
          msg("activation_distance = %g refused", v));
    CHECK(refused([v] { add_rejoining_task(v); }, {"rejoin_time"}), msg("rejoin_time = %g refused", v));
  }
  CHECK(refused([] { add_rejoining_task(0.0); }, {"rejoin_time", "> 0"}), "rejoin_time = 0 refused");
  // a rejoin window so short that the TBG's α overflows
  CHECK(refused([] { add_rejoining_task(1e-320); }, {"rejoin_time"}), "rejoin_time = 1e-320 refused");
  CHECK(accepted([] { add_rejoining_task(4.0); }), "rejoin_time = 4 accepted");
  // the early policy switches on before d_s: d_a <= d_s would never switch on (or only inside)
  CHECK(refused([] { add_pair_task(0.3, Policy::Early); }, {"activation_distance", "> safety_distance"}),
        "early: activation_distance = d_s refused");
  CHECK(refused([] { add_pair_task(5e-324, Policy::Early); }, {"activation_distance"}),
        "early: subnormal activation_distance refused");
  CHECK(accepted([] { add_pair_task(0.45, Policy::Early); }), "early: activation_distance > d_s accepted");
  CHECK(accepted([] { add_pair_task(0.3, Policy::Paper); }), "paper: activation_distance = d_s accepted");
  CHECK(refused([] { add_pair_task(0.2, Policy::Paper); }, {"activation_distance", ">= safety_distance"}),
        "paper: activation_distance < d_s refused");
  // unset: the defaults
  CHECK(accepted([] {
          Controller c(2);
          c.add_level();
          TaskOptions o;
          o.policy = Policy::Early;
          c.add_task(std::make_shared<PairAvoidanceTask>(0, 1, 0.3, "apart"), 1, o);
        }),
        "unset activation_distance accepted");
  // a NaN window edge was read as "no window"
  for (int which = 0; which < 2; ++which)
    CHECK(refused(
              [which] {
                Controller c(1);
                c.add_level();
                TaskOptions o;
                (which ? o.end : o.start) = kNaN;
                c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 1.0}), "reach"), 1, o);
              },
              {which ? "end" : "start", "nan"}),
          which ? "end = nan refused" : "start = nan refused");
}

// ---------------------------------------------------------------- tasks over the whole team

static void test_whole_team_minimum() {
  auto add = [](int team, TaskPtr task) {
    Controller c(team);
    c.add_level();
    c.add_task(std::move(task), 1, {});
    const Eigen::VectorXd v = c.step(0.0, Eigen::VectorXd::LinSpaced(2 * team, 0.0, 1.0));
    if (!v.allFinite()) throw Error(ErrorKind::Numerical, "not finite");
  };
  CHECK(refused([&] { add(1, std::make_shared<VarianceTask>(Eigen::Vector2d(1.0, 1.0))); },
                {"robots", "at least 2", "team of 1"}),
        "variance over all robots of a one-robot team refused");
  CHECK(refused([&] { add(1, std::make_shared<AdjacentDistanceTask>(1.0)); }, {"robots", "at least 2", "team of 1"}),
        "adjacent_distance over all robots of a one-robot team refused");
  CHECK(accepted([&] { add(2, std::make_shared<VarianceTask>(Eigen::Vector2d(1.0, 1.0))); }),
        "variance over all robots of two accepted");
  CHECK(accepted([&] { add(2, std::make_shared<AdjacentDistanceTask>(1.0)); }),
        "adjacent_distance over all robots of two accepted");
  // a pair set over all robots of one robot has no pair (it wrote past its Jacobian)
  CHECK(refused([&] { add(1, std::make_shared<PairAvoidanceSetTask>(std::vector<int>{}, 0.3)); },
                {"robots", "at least 2", "team of 1"}),
        "pair-avoidance set over all robots of a one-robot team refused");
  CHECK(refused([] { (void)PairAvoidanceSetTask({}, 0.3).value(Eigen::Vector2d(0.0, 0.0), 0.0); }, {"at least 2"}),
        "pair-avoidance set evaluated on one robot refused");
  CHECK(accepted([&] { add(1, std::make_shared<MeanTask>(Path::fixed({1.0, 0.0}))); }),
        "mean over all robots of a one-robot team accepted");
  // the same check where a task is evaluated on its own
  CHECK(refused([] { (void)VarianceTask(Eigen::Vector2d(1.0, 1.0)).value(Eigen::Vector2d(0.0, 0.0), 0.0); },
                {"at least 2"}),
        "variance evaluated on one robot refused");
  CHECK(VarianceTask(Eigen::Vector2d(1, 1)).min_robots() == 2 && AdjacentDistanceTask(1.0).min_robots() == 2 &&
            MeanTask(Path::fixed({0, 0})).min_robots() == 1,
        "min_robots per kind");
}

// ---------------------------------------------------------------- gains

static void test_gain_windows() {
  const Gain g = Gain::tbg(0.0, 1.0, 0.1, 0.01);
  for (double dt : {kNaN, kInf, -kInf})
    CHECK(refused([&] { (void)g.shifted(dt); }, {"dt"}), msg("shifted(%g) refused", dt));
  CHECK(refused([] { (void)Gain::constant(2.0).shifted(kNaN); }, {"dt"}), "constant gain: shifted(nan) refused");
  // a shift by 1e17 s rounds [0, 1] to an empty window (t0 + dt == tf + dt)
  CHECK(refused([&] { (void)g.shifted(1e17); }, {"dt", "window"}), "shift that collapses the window refused");
  CHECK(refused([&] { (void)g.shifted(1.7e308); }, {"dt"}), "shift that overflows the window refused");
  const Gain s = g.shifted(2.5);
  CHECK(s.t0() == 2.5 && s.tf() == 3.5 && s.alpha0() == 0.1 && s.delta() == 0.01, "shifted(2.5) moves the window");
  // tf − t0 overflows: refused (not NaN peak_alpha and residual_ratio)
  CHECK(refused([] { (void)Gain::tbg(-1e308, 1e308); }, {"tf", "overflow"}), "TBG(-1e308, 1e308) refused");
  // a window so short that α overflows (peak ~ 3.42/(T δ^(1/3)))
  CHECK(refused([] { (void)Gain::tbg(0.0, 1e-310); }, {"tf", "alpha"}), "TBG(0, 1e-310) refused");
  const Gain wide = Gain::tbg(-1e308, 0.0, 0.0, 0.01);  // T = 1e308 is finite
  CHECK(std::isfinite(wide.peak_alpha()) && std::isfinite(wide.residual_ratio()),
        "TBG(-1e308, 0): finite peak_alpha and residual_ratio");
  // e(t)/e(t0) at a t where t − t0 overflows: α0 = 0 has no exponential part (was 0·inf = NaN)
  const double r = wide.error_ratio(1e308);
  CHECK(std::abs(r - 0.01 / 1.01) <= 1e-15, msg("error_ratio(1e308) = δ/(1+δ), got %g", r));
  // δ = 1e-30: 1 − ζ near tf is ~δ; computed as 1 − ζ(t) it cancelled to round-off. The peak
  // tends to 10·5^(−2/3)/(T δ^(1/3)) as δ → 0 (relative correction ~δ^(1/3) = 1e-10).
  const Gain sharp = Gain::tbg(0.0, 1.0, 0.0, 1e-30);
  const double limit = 10.0 * std::pow(5.0, -2.0 / 3.0) / std::cbrt(1e-30);
  CHECK(std::abs(sharp.peak_alpha() - limit) <= 1e-6 * limit, msg("δ = 1e-30: peak_alpha, got %g", sharp.peak_alpha()));
  {  // near tf: α(1 − u) = 30 s²u² / (q(u) + δ), q(u) = 10u³ − 15u⁴ + 6u⁵ (1 − q(s) = q(u))
    const double u = 1e-9, su = 1.0 - u;
    const double want = 30.0 * su * su * u * u / (u * u * u * (10.0 - 15.0 * u + 6.0 * u * u) + 1e-30);
    CHECK(std::abs(sharp.alpha(1.0 - u) - want) <= 1e-6 * want, msg("δ = 1e-30: α(1 − 1e-9), got %g", sharp.alpha(1.0 - u)));
  }
  const Gain tiny = Gain::tbg(0.0, 1e-300);
  CHECK(std::isfinite(tiny.peak_alpha()) && tiny.peak_alpha() > 1e300, "TBG(0, 1e-300): finite, huge peak");
}

// ---------------------------------------------------------------- paths

static void test_waypoint_times() {
  Eigen::MatrixX2d p(2, 2);
  p << 0.0, 0.0, 1.0, 1.0;
  CHECK(refused([&] { (void)Path::waypoints(p, Eigen::Vector2d(0.0, 1e-320)); }, {"times", "finite velocity"}),
        "waypoints 1e-320 s apart for 1 m refused");
  CHECK(refused([&] { (void)Path::waypoints(p, Eigen::Vector2d(0.0, 1e-309)); }, {"times"}),
        "waypoints 1e-309 s apart refused (1/1e-309 overflows)");
  CHECK(refused([&] { (void)Path::waypoints(p, Eigen::Vector2d(-1e308, 1e308)); }, {"times"}),
        "waypoint times whose difference overflows refused");
  Eigen::MatrixX2d far(2, 2);
  far << -1e308, 0.0, 1e308, 0.0;
  CHECK(refused([&] { (void)Path::waypoints(far, Eigen::Vector2d(0.0, 1.0)); }, {"waypoints", "overflow"}),
        "waypoints whose difference overflows refused");
  // a short interval with a proportionate distance is fine: velocity finite, exact
  Eigen::MatrixX2d close(2, 2);
  close << 0.0, 0.0, 1e-300, 2e-300;
  const Path q = Path::waypoints(close, Eigen::Vector2d(0.0, 1e-300));
  const Eigen::Vector2d v = q.velocity(0.0);
  CHECK(std::abs(v[0] - 1.0) < 1e-12 && std::abs(v[1] - 2.0) < 1e-12, "1e-300 m in 1e-300 s: velocity (1, 2)");
  // standing still over a subnormal interval has velocity 0
  Eigen::MatrixX2d still(2, 2);
  still << 1.0, 1.0, 1.0, 1.0;
  const Path z = Path::waypoints(still, Eigen::Vector2d(0.0, 1e-320));
  CHECK(z.velocity(0.0).isZero(0.0) && z.position(5e-321).allFinite(), "still over a subnormal interval");
}

// ---------------------------------------------------------------- scaled norms

static void test_scaled_norm() {
  // closed forms: ‖(a, a)‖ = √2 a at any scale, where a² over- or underflows
  for (double a : {1e300, 1e-300, 1.0, DBL_MAX / 2, 5e-324}) {
    const double x[2] = {a, -a};
    const double n = scaled_norm(x, 2);
    CHECK(std::abs(n - std::sqrt(2.0) * a) <= 4e-16 * std::sqrt(2.0) * a || (a == 5e-324 && n > 0.0),
          msg("scaled_norm(a, -a) = sqrt(2) a for a = %g", a));
  }
  // against std::hypot (scaled by construction) on mixed magnitudes
  const double mixed[5] = {3e200, -4e200, 1e-100, 0.0, 12e199};
  const double ref = std::hypot(std::hypot(3e200, 4e200), 12e199);
  CHECK(std::abs(scaled_norm(mixed, 5) - ref) <= 1e-15 * ref, "mixed magnitudes: agrees with hypot");
  const double with_inf[3] = {1.0, kInf, kInf};
  CHECK(std::isinf(scaled_norm(with_inf, 3)), "an infinite entry gives inf (not NaN)");
  const double with_nan[3] = {1.0, kNaN, 2.0};
  CHECK(std::isnan(scaled_norm(with_nan, 3)), "a NaN entry gives NaN");
  CHECK(scaled_norm(with_nan, 0) == 0.0, "empty: 0");
}

static void test_solver_residuals() {
  // Two conflicting rows: the least-squares q̇_x is their mean 0; each row misses by a,
  // so the residual is √2 a. With a = 1e300 the squares overflowed (residual inf).
  for (double a : {1e300, 1e-200, 1.0}) {
    Eigen::MatrixXd J(2, 2);
    J << 1.0, 0.0, 1.0, 0.0;
    const HierarchyResult r = solve_hierarchy({Level(J, Eigen::Vector2d(a, -a))});
    const double want = std::sqrt(2.0) * a;
    CHECK(r.qdot.allFinite() && std::abs(r.qdot[0]) <= 1e-15 * a && r.qdot[1] == 0.0,
          msg("conflicting rows: qdot = 0 for a = %g", a));
    CHECK(std::abs(r.levels[0].residual - want) <= 1e-14 * want, msg("equality level: residual sqrt(2) a, a = %g", a));
    // the same rows as bounds: x >= a and x <= -a; the active-set path's residual and slack
    const HierarchyResult b =
        solve_hierarchy({Level::bounds(J, Eigen::Vector2d(a, -kInf), Eigen::Vector2d(kInf, -a))});
    CHECK(b.qdot.allFinite(), msg("bounded level: finite qdot, a = %g", a));
    CHECK(std::abs(b.levels[0].residual - want) <= 1e-12 * want, msg("bounded level: residual sqrt(2) a, a = %g", a));
    CHECK(std::abs(b.levels[0].slack_norm - want) <= 1e-12 * want,
          msg("bounded level: slack_norm sqrt(2) a, a = %g", a));
  }
}

static void test_controller_residuals() {
  // Two goals of robot 0 at ±a on the x axis, on one level: the desired x rates are
  // −α(0 ∓ a) = ±a, the solution is x' = 0 and each row misses by a: residual √2 a; each
  // task's error norm is a.
  const double a = 1e300;
  Controller c(1);
  c.add_level();
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({a, 0.0}), "east"), 1, {});
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({-a, 0.0}), "west"), 1, {});
  const Eigen::VectorXd v = c.step(0.0, Eigen::Vector2d(0.0, 0.0));
  CHECK(v.allFinite() && std::abs(v[0]) <= 1e-15 * a, "controller: finite q̇ = 0");
  const double res = c.diagnostics().levels[0].residual;
  CHECK(std::abs(res - std::sqrt(2.0) * a) <= 1e-14 * a, msg("controller: level residual sqrt(2)·1e300, got %g", res));
  for (const EntryStatus& s : c.status())
    CHECK(std::abs(s.error_norm - a) <= 1e-15 * a, "controller: error_norm 1e300 (not inf)");
}

static void test_overflowing_task_named() {
  // finite positions and parameters whose error overflows: |p − c|² − r² = −1e400
  Controller c(1);
  c.add_level();
  c.add_task(std::make_shared<CircleTask>(0, Path::fixed({0.0, 0.0}), 1e200, "huge_circle"), 1, {});
  bool named = false;
  try {
    c.step(0.0, Eigen::Vector2d(0.0, 0.0));
  } catch (const Error& e) {
    named = e.kind() == ErrorKind::Numerical && std::string(e.what()).find("huge_circle") != std::string::npos;
  }
  CHECK(named, "a task whose error overflows is named in a NumericalError");
}

int main() {
  test_overflowing_task_named();
  test_optional_options();
  test_whole_team_minimum();
  test_gain_windows();
  test_waypoint_times();
  test_scaled_norm();
  test_solver_residuals();
  test_controller_residuals();
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
