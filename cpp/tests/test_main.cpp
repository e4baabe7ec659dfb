// C++ unit tests of the core (no Python). Each check compares against an
// independent computation: finite differences, closed forms, or a projector
// based reference built on Eigen's SVD.
#include <Eigen/SVD>

#include <cmath>
#include <cstdio>
#include <functional>
#include <limits>
#include <random>
#include <string>

#include "teamstack/controller.hpp"
#include "teamstack/models.hpp"
#include "teamstack/simulator.hpp"
#include "teamstack/errors.hpp"
#include "teamstack/gains.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/tasks.hpp"

#include "check.hpp"

using namespace teamstack;


static Eigen::MatrixXd pinv(const Eigen::MatrixXd& A, double lambda, double rtol = 1e-10) {
  if (A.rows() == 0) return Eigen::MatrixXd::Zero(A.cols(), 0);
  Eigen::JacobiSVD<Eigen::MatrixXd> svd(A, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const auto& s = svd.singularValues();
  Eigen::MatrixXd S = Eigen::MatrixXd::Zero(A.cols(), A.rows());
  const double smax = s.size() ? s[0] : 0.0;
  for (Eigen::Index i = 0; i < s.size(); ++i) {
    if (lambda > 0) S(i, i) = s[i] / (s[i] * s[i] + lambda * lambda);
    else if (s[i] > std::max(1e-12, rtol * smax)) S(i, i) = 1.0 / s[i];
  }
  return svd.matrixV() * S * svd.matrixU().transpose();
}

// Projector form of eqs. (8)-(9), written independently of the solver.
static Eigen::VectorXd reference(const std::vector<Level>& L) {
  const Eigen::Index n = L[0].jacobian.cols();
  Eigen::VectorXd q = Eigen::VectorXd::Zero(n);
  Eigen::MatrixXd Q = Eigen::MatrixXd::Identity(n, n);
  for (const auto& lv : L) {
    const Eigen::MatrixXd Jb = lv.jacobian * Q;
    q += pinv(Jb, lv.damping) * (lv.rate - lv.jacobian * q);
    Q -= pinv(Jb, 0.0) * Jb;
  }
  return q;
}

static void test_solver() {
  std::mt19937 rng(7);
  std::normal_distribution<double> N01;
  auto randm = [&](int r, int c) {
    Eigen::MatrixXd M(r, c);
    for (int i = 0; i < r; ++i)
      for (int j = 0; j < c; ++j) M(i, j) = N01(rng);
    return M;
  };
  auto randv = [&](int r) { return Eigen::VectorXd(randm(r, 1)); };
  for (int trial = 0; trial < 200; ++trial) {
    const int n = 2 + trial % 9;
    std::vector<Level> levels;
    const int p = 1 + trial % 4;
    for (int k = 0; k < p; ++k) {
      const int m = trial % 5 == 0 && k == 1 ? 0 : 1 + (trial + k) % 4;
      Eigen::MatrixXd J = randm(m, n);
      if (trial % 3 == 1 && m >= 2) J.row(m - 1) = 0.5 * J.row(0) - 2.0 * J.row(m - 2);  // rank-deficient
      if (trial % 7 == 2 && k > 0 && levels[0].jacobian.rows() > 0 && m > 0)
        J.row(0) = levels[0].jacobian.row(0);  // conflicting with the top level
      const double lam = trial % 4 == 3 ? 0.05 : 0.0;
      levels.emplace_back(J, randv(m), lam);
    }
    const auto res = solve_hierarchy(levels);
    const Eigen::VectorXd ref = reference(levels);
    const double err = (res.qdot - ref).cwiseAbs().maxCoeff();
    CHECK(err < 1e-9, "solver vs reference, trial " + std::to_string(trial) + " err " + std::to_string(err));
  }
  // A lower level never changes the residual of a higher one (undamped).
  for (int trial = 0; trial < 50; ++trial) {
    std::vector<Level> levels{Level(randm(2, 6), randv(2)), Level(randm(3, 6), randv(3))};
    const auto a = solve_hierarchy(levels);
    levels.emplace_back(randm(4, 6), randv(4));
    const auto b = solve_hierarchy(levels);
    for (int k = 0; k < 2; ++k)
      CHECK(std::abs(a.levels[k].residual - b.levels[k].residual) < 1e-9, "higher residual changed");
  }
  bool threw = false;
  try {
    Level bad(Eigen::MatrixXd::Ones(2, 3), Eigen::VectorXd::Ones(2), -1.0);
  } catch (const Error& e) {
    threw = e.kind() == ErrorKind::InvalidArgument;
  }
  CHECK(threw, "negative damping rejected");
}

// Inequality levels: closed forms and strict priority.
static void test_inequality_levels() {
  const double inf = std::numeric_limits<double>::infinity();
  {  // x <= 0.5 over a goal (1, 1)
    Eigen::MatrixXd A(1, 2);
    A << 1, 0;
    std::vector<Level> L{Level::bounds(A, Eigen::VectorXd(), Eigen::VectorXd::Constant(1, 0.5)),
                         Level(Eigen::MatrixXd::Identity(2, 2), Eigen::Vector2d(1, 1))};
    HierarchyResult r = solve_hierarchy(L);
    CHECK((r.qdot - Eigen::Vector2d(0.5, 1.0)).norm() < 1e-14, "speed limit over goal");
    CHECK(r.levels[0].active.size() == 1 && r.levels[0].active[0] == 0, "active row reported");
    CHECK(std::abs(r.levels[1].slack_norm - 0.5) < 1e-14, "goal slack");
  }
  {  // x >= 1 and x <= 0 on one level: least violation x = 0.5; below, y free
    Eigen::MatrixXd A(2, 2);
    A << 1, 0, 1, 0;
    Eigen::Vector2d lo(1, -inf), hi(inf, 0);
    std::vector<Level> L{Level::bounds(A, lo, hi), Level(Eigen::MatrixXd::Identity(2, 2), Eigen::Vector2d(5, 5))};
    HierarchyResult r = solve_hierarchy(L);
    CHECK((r.qdot - Eigen::Vector2d(0.5, 5.0)).norm() < 1e-14, "infeasible level: least violation");
    CHECK(std::abs(r.levels[0].slack_norm - std::sqrt(0.5)) < 1e-14, "infeasible level: slack");
    CHECK(r.levels[0].rank == 1, "nonzero-slack rows fixed for the levels below");
  }
  {  // equality levels written as bounds give the equality path's answer
    std::srand(5);
    for (int trial = 0; trial < 50; ++trial) {
      std::vector<Level> E, B;
      for (int k = 0; k < 3; ++k) {
        Eigen::MatrixXd J = Eigen::MatrixXd::Random(2, 5);
        Eigen::VectorXd r = Eigen::VectorXd::Random(2);
        const double lam = trial % 3 == 0 ? 0.2 : 0.0;
        E.emplace_back(J, r, lam);
        B.push_back(Level::bounds(J, r, r, lam));
      }
      CHECK((solve_hierarchy(E).qdot - solve_hierarchy(B).qdot).norm() < 1e-12, "equality as bounds");
    }
  }
  {  // rejected bounds
    bool threw = false;
    try {
      Level::bounds(Eigen::MatrixXd::Identity(2, 2), Eigen::Vector2d(1, 0), Eigen::Vector2d(0, 1));
    } catch (const Error&) {
      threw = true;
    }
    CHECK(threw, "lower > upper rejected");
  }
}

static void test_tasks() {
  std::mt19937 rng(3);
  std::uniform_real_distribution<double> U(-2.0, 2.0);
  const int n = 5;
  std::vector<TaskPtr> tasks{
      std::make_shared<CircleTask>(1, Path::fixed({0.3, -0.2}), 1.0),
      std::make_shared<ObstacleTask>(2, Path::constant_velocity({0.1, 0.4}, {0.2, -0.1}), 0.3),
      std::make_shared<PairAvoidanceTask>(0, 3, 0.4),
      std::make_shared<GoalTask>(4, Path::fixed({1.0, 2.0})),
      std::make_shared<MeanTask>(Path::fixed({0.0, 1.0})),
      std::make_shared<VarianceTask>(Eigen::Vector2d(0.5, 0.5), std::vector<int>{0, 2, 4}),
      std::make_shared<AdjacentDistanceTask>(3.0),
  };
  for (int trial = 0; trial < 20; ++trial) {
    Eigen::VectorXd q(2 * n);
    for (int i = 0; i < 2 * n; ++i) q[i] = U(rng);
    const double t = 0.7;
    for (const auto& task : tasks) {
      const Eigen::MatrixXd J = task->jacobian(q, t);
      Eigen::MatrixXd Jfd(task->dim(), 2 * n);
      const double h = 1e-6;
      for (int j = 0; j < 2 * n; ++j) {
        Eigen::VectorXd qp = q, qm = q;
        qp[j] += h;
        qm[j] -= h;
        Jfd.col(j) = (task->value(qp, t) - task->value(qm, t)) / (2 * h);
      }
      CHECK((J - Jfd).cwiseAbs().maxCoeff() < 1e-6, task->kind() + " Jacobian vs finite differences");
      const Eigen::VectorXd dt = (task->value(q, t + h) - task->value(q, t - h)) / (2 * h);
      CHECK((task->time_derivative(q, t) - dt).cwiseAbs().maxCoeff() < 1e-6, task->kind() + " de/dt");
    }
  }
  // Distance metadata through the Task interface: the distance tasks and their d_s, 0 elsewhere.
  for (const auto& task : tasks) {
    const bool distance = task->kind() == "obstacle" || task->kind() == "pair_avoidance";
    CHECK(task->is_distance() == distance, task->kind() + " is_distance");
    const double ds = task->kind() == "obstacle" ? 0.3 : task->kind() == "pair_avoidance" ? 0.4 : 0.0;
    CHECK(task->safety_distance() == ds, task->kind() + " safety_distance");
  }
  // A robot exactly on an obstacle: finite answer.
  ObstacleTask on(0, Path::fixed({1.0, 1.0}), 0.5);
  Eigen::VectorXd q(2);
  q << 1.0, 1.0;
  CHECK(on.jacobian(q, 0).allFinite() && std::abs(on.value(q, 0)[0] + 0.5) < 1e-15, "robot on obstacle");
  // Regular hexagon closed forms.
  Eigen::VectorXd hex(12);
  const double R = 0.8;
  for (int i = 0; i < 6; ++i) {
    hex[2 * i] = 1.0 + R * std::cos(M_PI / 3 * i);
    hex[2 * i + 1] = -2.0 + R * std::sin(M_PI / 3 * i);
  }
  CHECK(std::abs(VarianceTask(regular_polygon_variance(R)).value(hex, 0).norm()) < 1e-12, "hexagon variance");
  CHECK(std::abs(AdjacentDistanceTask(3 * R * R).value(hex, 0)[0]) < 1e-12, "hexagon adjacent = 3R^2");
  CHECK(std::abs(regular_polygon_adjacent_distance(6, R) - 3 * R * R) < 1e-12, "2N R^2 sin^2(pi/N)");
  bool threw = false;
  try {
    GoalTask(7, Path::fixed({0, 0})).value(q, 0);
  } catch (const Error& e) {
    threw = e.kind() == ErrorKind::RobotIndex;
  }
  CHECK(threw, "robot index out of range");
}

static void test_gains() {
  const Gain g = Gain::tbg(1.0, 3.0, 0.05, 0.01);
  // Integrate ė = −α(t) e with RK4 and compare to eq. (29).
  for (double e0 : {1e-3, 1.0, 1e3}) {
    double e = e0, t = 1.0;
    const double h = 1e-4;
    while (t < 3.0 - 1e-12) {
      auto f = [&](double tt, double ee) { return -g.alpha(tt) * ee; };
      const double k1 = f(t, e), k2 = f(t + h / 2, e + h / 2 * k1), k3 = f(t + h / 2, e + h / 2 * k2),
                   k4 = f(t + h, e + h * k3);
      e += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4);
      t += h;
      const double cf = e0 * g.error_ratio(t);
      CHECK(std::abs(e - cf) <= 1e-6 * std::abs(cf), "TBG closed form");
      if (std::abs(e - cf) > 1e-6 * std::abs(cf)) break;
    }
    CHECK(std::abs(e / e0 - std::exp(-0.05 * 2.0) * 0.01 / 1.01) < 1e-8, "TBG residual at tf");
  }
  CHECK(std::abs(g.alpha(1.0) - 0.05) < 1e-15, "alpha(t0) = alpha0");
  // Peak gain: against dense sampling, and the small-δ asymptote 10·5^{−2/3}/(T δ^{1/3}) ≈ 3.42/(T δ^{1/3}).
  double sampled = 0.0;
  for (int i = 0; i <= 200000; ++i) sampled = std::max(sampled, g.alpha(1.0 + 2.0 * i / 200000.0));
  CHECK(std::abs(g.peak_alpha() - sampled) < 1e-6 * sampled, "peak alpha vs sampling");
  const Gain tiny = Gain::tbg(0.0, 2.0, 0.0, 1e-9);
  const double asym = 10.0 * std::pow(5.0, -2.0 / 3.0) / (2.0 * std::cbrt(1e-9));
  CHECK(std::abs(tiny.peak_alpha() - asym) < 1e-2 * asym, "peak alpha asymptote");
  bool threw = false;
  try {
    Gain::tbg(1.0, 1.0, 0.0, 0.01);
  } catch (const Error&) {
    threw = true;
  }
  CHECK(threw, "tf <= t0 rejected");
}

static bool throws_invalid(const std::function<void()>& fn, const std::string& needle) {
  try {
    fn();
  } catch (const Error& e) {
    return e.kind() == ErrorKind::InvalidArgument && std::string(e.what()).find(needle) != std::string::npos;
  }
  return false;
}

// Levels are numbered from 1 (level 1 = highest priority); level 0 is refused.
static void test_level_numbering() {
  Controller c(2);
  CHECK(c.add_level() == 1 && c.add_level(0.1) == 2, "add_level returns 1, 2");
  CHECK(c.add_level(0.2, 1) == 1 && c.num_levels() == 3, "add_level(level = 1) inserts on top");
  CHECK(c.damping(1) == 0.2 && c.damping(2) == 0.0 && c.damping(3) == 0.1, "levels pushed down by one");
  const std::string from1 = "numbered from 1";
  CHECK(throws_invalid([&] { c.add_level(0.0, 0); }, from1), "add_level(level = 0) refused");
  CHECK(throws_invalid([&] { c.damping(0); }, from1), "damping(0) refused");
  CHECK(throws_invalid([&] { c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 0.0}), "g"), 0, {}); },
                       from1), "add_task(level 0) refused");
  CHECK(throws_invalid([&] { c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 0.0}), "g"), 4, {}); },
                       "numbered 1..3"), "add_task(level 4) of 3 refused");
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 0.0}), "top"), 1, {});
  c.add_task(std::make_shared<GoalTask>(1, Path::fixed({1.0, 0.0}), "bottom"), 3, {});
  Eigen::VectorXd q = Eigen::VectorXd::Zero(4);
  c.step(0.0, q);
  const auto st = c.status();
  CHECK(st.size() == 2 && st[0].name == "top" && st[0].level == 1 && st[1].level == 3, "status() levels from 1");
  c.insert(std::make_shared<GoalTask>(1, Path::fixed({0.0, 1.0}), "new"), 1, 0.1, {}, true);
  const auto st2 = c.status();
  CHECK(c.num_levels() == 4 && st2[0].name == "new" && st2[0].level == 1 && st2[1].level == 2 &&
            st2[2].level == 4, "insert(new_level) at level 1 pushes the others down");
}

// Option parsing and validation live in the core (the bindings only convert).
static void test_options() {
  TaskOptions o;
  o.start = 1.0;
  o.shape = parse_shape("abrupt");
  o.duration = 2.0;
  const TaskOptions n = normalized(o);
  CHECK(n.policy == Policy::Window && n.duration == 0.0, "start given -> window policy; abrupt -> no duration");
  CHECK(shape_name(parse_shape("quintic")) == "quintic" && shape_name(TransitionShape::Abrupt) == "abrupt",
        "shape names");
  Activation a(0.0);
  a.ramp(1.0, 1.0, 5.0, TransitionShape::Abrupt);
  CHECK(a.at(1.0) == 1.0, "an abrupt ramp is a jump whatever the duration");
  CHECK(throws_invalid([] { parse_shape("linear"); }, "'cosine', 'quintic' or 'abrupt'"), "unknown shape");
  CHECK(path_name(parse_path("structured")) == "structured", "path names");
  CHECK(throws_invalid([] { parse_path("sparse"); }, "'auto', 'dense' or 'structured'"), "unknown path");
  CHECK(throws_invalid([] { parse_integrator("rk45"); }, "'rk4' or 'euler'"), "unknown integrator");
  CHECK(robot_model_name(parse_robot_model("unicycle")) == "unicycle", "robot model names");
  ControllerOptions co;
  co.solver.rank_tolerance = -1.0;
  CHECK(throws_invalid([&] { Controller c(2, co); }, "rank_tolerance"), "Controller validates its tolerances");
  co.solver.rank_tolerance = 1e-10;
  co.transition_cap = 0;
  CHECK(throws_invalid([&] { Controller c(2, co); }, "transition_cap"), "Controller validates its cap");
  SolverOptions so;
  so.absolute_tolerance = std::nan("");
  CHECK(throws_invalid([&] { HierarchySolver h(so); }, "absolute_tolerance"), "solver validates its tolerances");
  // an abrupt removal counts no transition: with cap 1 and one task ramping, it is accepted
  ControllerOptions cap1;
  cap1.transition_cap = 1;
  Controller c(1, cap1);
  c.add_level();
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({1.0, 0.0}), "a"), 1, {});
  c.add_task(std::make_shared<GoalTask>(0, Path::fixed({0.0, 1.0}), "b"), 1, {});
  c.step(0.0, Eigen::VectorXd::Zero(2));
  c.remove("a", 0.1, 1.0);
  c.remove("b", 0.1, 1.0, TransitionShape::Abrupt);
  CHECK(!c.has_task("a") && !c.has_task("b"), "abrupt removal under a full transition cap");
}

// The structured path's sparse components (docs/design.md#structure) against the dense path:
// a chain of equality pair tasks over goals (sparse chain, goals through the KKT system), with
// a mean below the goals (its row projected off both), a closed ring on a line (rank-deficient:
// sparse on its independent rows, one row dependent), a goal ramping in (subsets without it)
// and damped levels.
static void test_sparse_components() {
  for (int variant = 0; variant < 4; ++variant) {
    const int N = 40;
    auto build = [&](ControllerOptions::Path path) {
      ControllerOptions o;
      o.path = path;
      Controller c(N, o);
      for (int l = 0; l < 3; ++l) c.add_level(variant == 3 && l < 2 ? 0.05 : 0.0);
      TaskOptions t;
      for (int i = 0; i + 1 < N; ++i)
        c.add_task(std::make_shared<PairAvoidanceTask>(i, i + 1, 0.2, "p" + std::to_string(i)), 1, t);
      if (variant == 1) c.add_task(std::make_shared<PairAvoidanceTask>(0, N - 1, 0.2, "ring"), 1, t);
      for (int i = 0; i < N; ++i)
        c.add_task(std::make_shared<GoalTask>(i, Path::fixed({0.3 * i + 0.1 * std::sin(i), 1.0}), "g" + std::to_string(i)),
                   2, t);
      c.add_task(std::make_shared<MeanTask>(Path::fixed({1.0, 2.0}), std::vector<int>{}, "mean"), 3, t);
      if (variant == 2) {
        TaskOptions ins;
        ins.duration = 1.0;
        c.insert(std::make_shared<GoalTask>(7, Path::fixed({-1.0, 0.5}), "late"), 2, 0.5, ins);
      }
      return c;
    };
    Controller sp = build(ControllerOptions::Path::Structured), de = build(ControllerOptions::Path::Dense);
    Eigen::VectorXd q(2 * N);
    for (int i = 0; i < N; ++i) {
      q[2 * i] = 0.3 * i;
      q[2 * i + 1] = variant == 1 ? 0.0 : 0.05 * std::cos(1.7 * i);
    }
    for (double t : {0.0, 0.8, 1.2, 2.0}) {
      const Eigen::VectorXd a = sp.step(t, q), b = de.step(t, q);
      const double err = (a - b).cwiseAbs().maxCoeff() / std::max(1.0, b.cwiseAbs().maxCoeff());
      CHECK(err < 1e-9, "sparse components vs dense path, variant " + std::to_string(variant) + " err " +
                            std::to_string(err));
      for (int l = 0; l < 3; ++l)
        CHECK(sp.diagnostics().levels[l].rank == de.diagnostics().levels[l].rank, "sparse components: ranks");
      CHECK(sp.diagnostics().sparse_components > 0, "sparse component used, also with a dependent row");
      if (variant == 1) CHECK(sp.diagnostics().levels[0].rank == N - 1, "closed ring on a line: one row dependent");
      CHECK(de.diagnostics().sparse_components == 0, "dense path: no sparse component");
    }
  }
}

int main() {
  test_sparse_components();
  test_level_numbering();
  test_options();
  test_solver();
  test_inequality_levels();
  test_tasks();
  test_gains();
  std::printf("%d checks, %d failures\n", g_checks, g_failures);
  return g_failures == 0 ? 0 : 1;
}
