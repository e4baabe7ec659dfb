// The controller's hot path allocates nothing once its workspace has grown to the
// stack's shape: every call to the global operator new is counted here.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>

#include <cmath>

#include "../src/sparse_ldlt.hpp"
#include "teamstack/controller.hpp"
#include "teamstack/models.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/sparse_qp.hpp"
#include "teamstack/tasks.hpp"

#include "alloc_counter.hpp"

using namespace teamstack;

static int count_step_allocations(Controller& c, const Eigen::VectorXd& q, double t0, double t1) {
  Eigen::VectorXd qdot(q.size());
  const long start = g_allocations.load();
  c.step(t0, q.data(), qdot.data());  // warm-up: the workspace grows to the stack's shape
  c.step(t0 + 1e-3, q.data(), qdot.data());
  const long before = g_allocations.load();
  if (before == start) {
    std::printf("the allocation counter saw nothing during warm-up: it does not work\n");
    return -1;
  }
  for (int k = 0; k < 100; ++k) c.step(t0 + 2e-3 + (t1 - t0) * k / 100.0, q.data(), qdot.data());
  return static_cast<int>(g_allocations.load() - before);
}

int main() {
  int failures = 0;
  // Experiment-1-like stack (3 robots, groups of one robot), two tasks mid-transition.
  {
    Controller c(3);
    for (int l = 0; l < 3; ++l) c.add_level(l == 0 ? 0.0 : 1e-3);
    c.add_task(std::make_shared<ObstacleTask>(0, Path::fixed({-1.0, -0.7}), 0.25, "avoid"), 1, TaskOptions{});
    for (int i = 0; i < 3; ++i) {
      TaskOptions o;
      o.gain = Gain::tbg(0.0, 20.0, 0.0, 0.01);
      c.add_task(std::make_shared<CircleTask>(i, Path::fixed({0.0, 0.0}), 0.9, "circle" + std::to_string(i)), 2, o);
    }
    Eigen::VectorXd q(6);
    q << -1.4, -1.0, 1.3, -1.0, 0.3, 1.2;
    TaskOptions ins;
    ins.duration = 10.0;
    ins.gain = Gain::tbg(1.0, 10.0, 0.0, 0.01);
    c.insert(std::make_shared<GoalTask>(2, Path::fixed({0.6, 0.6}), "goal2"), 3, 1.0, ins);
    c.insert(std::make_shared<GoalTask>(1, Path::fixed({-0.6, 0.6}), "goal1"), 3, 1.0, ins);
    const int n = count_step_allocations(c, q, 2.0, 3.0);
    std::printf("exp1-like stack, 2 tasks in transition: %d allocations in 100 steps\n", n);
    failures += n != 0;
  }
  // A coupled group on the structured path (20 robots, global tasks), one task in transition.
  {
    const int N = 20;
    Controller c(N);
    for (int l = 0; l < 4; ++l) c.add_level(1e-3);
    Eigen::VectorXd q(2 * N);
    for (int i = 0; i < N; ++i) {
      q[2 * i] = std::cos(0.3 * i) * (1.0 + 0.05 * i);
      q[2 * i + 1] = std::sin(0.3 * i) * (1.0 + 0.03 * i);
      c.add_task(std::make_shared<ObstacleTask>(i, Path::fixed({0.1 * i, -0.2}), 0.1, "obst" + std::to_string(i)),
                 1, TaskOptions{});
    }
    c.add_task(std::make_shared<VarianceTask>(Eigen::Vector2d(0.5, 0.5), std::vector<int>{}, "var"), 2, TaskOptions{});
    c.add_task(std::make_shared<AdjacentDistanceTask>(3.0, std::vector<int>{}, "adj"), 3, TaskOptions{});
    TaskOptions ins;
    ins.duration = 10.0;
    c.insert(std::make_shared<MeanTask>(Path::fixed({0.2, 0.1}), std::vector<int>{}, "mean"), 4, 0.0, ins);
    const int n = count_step_allocations(c, q, 1.0, 2.0);
    std::printf("structured group of %d robots, 1 task in transition: %d allocations in 100 steps\n", N, n);
    failures += n != 0;
  }
  // The solver with inequality levels (speed-limit rows over barrier-like rows over goals),
  // bounds moving from one solve to the next: warm, it allocates nothing.
  {
    const int N = 4, n = 2 * N, sides = 8;
    std::vector<Level> levels(3);
    levels[0] = Level::bounds(Eigen::MatrixXd::Zero(N * sides, n), Eigen::VectorXd(),
                              Eigen::VectorXd::Constant(N * sides, 0.5));
    for (int i = 0; i < N; ++i)
      for (int s = 0; s < sides; ++s) {
        levels[0].jacobian(i * sides + s, 2 * i) = std::cos(2 * M_PI * s / sides);
        levels[0].jacobian(i * sides + s, 2 * i + 1) = std::sin(2 * M_PI * s / sides);
      }
    levels[1] = Level::bounds(Eigen::MatrixXd::Random(N - 1, n), Eigen::VectorXd::Constant(N - 1, -0.1),
                              Eigen::VectorXd());
    levels[2] = Level(Eigen::MatrixXd::Identity(n, n), Eigen::VectorXd::Constant(n, 2.0));
    for (const bool fast : {true, false}) {
      SolverOptions o;
      o.fast_path = fast;
      HierarchySolver solver(o);
      HierarchyResult res = solver.solve(levels);
      for (int k = 0; k < 3; ++k) solver.solve_unchecked(levels, res);
      const long before = g_allocations.load();
      for (int k = 0; k < 100; ++k) {
        levels[1].lower.setConstant(-0.1 + 0.01 * (k % 10));
        levels[2].rate.setConstant(2.0 - 0.03 * (k % 7));
        solver.solve_unchecked(levels, res);
      }
      const long a = g_allocations.load() - before;
      std::printf("HierarchySolver with inequality levels (%s path, used: %d): %ld allocations in 100 solves\n",
                  fast ? "fast" : "general", static_cast<int>(res.fast_path), a);
      failures += a != 0 || res.fast_path != fast;
    }
  }
  // SparseQP on its own (crowd-like rows: pairs of robots), bounds and targets moving.
  {
    const int N = 6, n = 2 * N;
    SparseRows A;
    A.clear(n);
    std::vector<double> lo, hi;
    for (int i = 0; i < N; ++i)
      for (int j = i + 1; j < N; ++j) {
        const int idx[4] = {2 * i, 2 * i + 1, 2 * j, 2 * j + 1};
        const double c = std::cos(i + 2.0 * j), s = std::sin(i + 2.0 * j);
        const double val[4] = {c, s, -c, -s};
        A.push_row(idx, val, 4);
        lo.push_back(-0.2);
        hi.push_back(std::numeric_limits<double>::infinity());
      }
    SparseQP qp;
    qp.set_identity_objective(n);
    std::vector<double> t(n), x(n);
    SparseQPReport rep;
    auto solve = [&](int k) {
      for (int l = 0; l < n; ++l) t[static_cast<size_t>(l)] = std::sin(0.3 * l + 0.01 * k) * 2.0;
      for (double& v : lo) v = -0.2 + 0.001 * (k % 5);
      qp.solve(A, lo.data(), hi.data(), t.data(), x.data(), rep);
    };
    for (int k = 0; k < 5; ++k) solve(k);
    const long before = g_allocations.load();
    for (int k = 0; k < 100; ++k) solve(k);
    const long a = g_allocations.load() - before;
    std::printf("SparseQP: %ld allocations in 100 solves (last: %d iterations, %zu rows held)\n", a, rep.iterations,
                rep.rows.size());
    failures += a != 0;
  }
  // The crowd path (block QP, docs/design.md#crowds): a PairAvoidanceSet in barrier form, Create
  // wheel and acceleration limits, a goal per robot (bench/bench_crowd.py's crowd), 36 robots on
  // a jittered grid each heading for the opposite point, so they jam in the middle. Each step
  // with active rows refactors the base of the block QP's working set (its first subproblem is
  // factored, later ones often too). The closed loop's states are recorded, the controller is
  // run through them once to warm, then through the same states again: nothing allocated.
  // Second, the same crowd driven harder (goal gain 4) under a tighter acceleration limit (0.5 m/s²), so
  // that robots closing in cannot stop in time: the barrier rows cannot all hold and those steps
  // take the least-violation step (its proximal steps' block QPs, their factor reuse, the
  // certificate, the block QP on the relaxed bounds); replayed the same way, nothing allocated.
  auto crowd = [&](double gain, double max_acceleration, bool jam) {
    const int N = 36, steps = 120;
    const double dt = 0.033;
    Controller c(N);
    c.add_level(0.0);
    c.add_level(0.0);
    const RobotParams rp = RobotParams::preset("create2");
    c.set_robot_model(-1, rp);
    RobotLimits lim;
    lim.max_acceleration = max_acceleration;
    c.set_limits(-1, lim);
    TaskOptions bo;
    bo.barrier = true;
    bo.gamma = 2.0;
    c.add_task(std::make_shared<PairAvoidanceSetTask>(std::vector<int>{}, 0.05, std::vector<double>{rp.footprint_radius()},
                                                      "apart"),
               1, bo);
    Eigen::VectorXd q(2 * N), th(N);
    for (int i = 0; i < N; ++i) {
      q[2 * i] = 0.6 * (i % 6 - 2.5) + 0.05 * std::sin(1.7 * i);
      q[2 * i + 1] = 0.6 * (i / 6 - 2.5) + 0.05 * std::cos(2.3 * i);
    }
    for (int i = 0; i < N; ++i) {
      TaskOptions go;
      go.gain = Gain::constant(gain);
      c.add_task(std::make_shared<GoalTask>(i, Path::fixed({-q[2 * i], -q[2 * i + 1]}), "g" + std::to_string(i)), 2, go);
      th[i] = std::atan2(-2.0 * q[2 * i + 1], -2.0 * q[2 * i]);
    }
    const Eigen::VectorXd goal = -q;
    std::vector<Eigen::VectorXd> qs, ths;
    Eigen::VectorXd u(2 * N);
    int fast = 0, fallbacks = 0, at_limit = 0, barrier_rows = 0, least = 0;  // at_limit: commands held back
    for (int k = 0; k < steps; ++k) {  // the closed loop: the states to replay
      qs.push_back(q);
      ths.push_back(th);
      c.step(dt * k, q.data(), u.data(), th.data());
      const StepDiagnostics& d = c.diagnostics();
      fast += d.fast_groups;
      fallbacks += d.fast_fallbacks;
      barrier_rows += d.barrier_rows;
      least += d.least_violation;
      for (int i = 0; i < N; ++i) {
        // held back by a limit or barrier row (the goal alone asks for q̇ = goal − q): the block
        // QP has active rows, so its warm working set is factored
        if (std::hypot(u[2 * i], u[2 * i + 1]) < 0.5 * std::hypot(goal[2 * i] - q[2 * i], goal[2 * i + 1] - q[2 * i + 1])) ++at_limit;
        if (std::hypot(u[2 * i], u[2 * i + 1]) > 1e-3) th[i] = std::atan2(u[2 * i + 1], u[2 * i]);
      }
      q += dt * u;
    }
    auto run = [&] {
      for (int k = 0; k < steps; ++k) c.step(dt * k, qs[static_cast<size_t>(k)].data(), u.data(), ths[static_cast<size_t>(k)].data());
    };
    run();  // warm
    const long before = g_allocations.load();
    run();
    const long a = g_allocations.load() - before;
    std::printf("crowd of %d robots%s (block QP: %d fast groups, %d fallbacks, %d least-violation steps, %d barrier "
                "rows, %d commands held back by active rows in %d steps): %ld allocations replaying the %d steps\n",
                N, jam ? " in a jam" : "", fast, fallbacks, least, barrier_rows, at_limit, steps, a, steps);
    if (!jam) {
      failures += a != 0 || fast < steps || at_limit == 0 || barrier_rows == 0;
    } else {
      // The block QP, its factor reuse, the controller's driver and LeastViolation (its face's
      // limit included: cpp/src/face_system.hpp) allocate nothing here, and the jam's steps took
      // the least-violation step on the fast path without a fallback.
      failures += a != 0 || least == 0 || fallbacks != 0 || fast < steps;
    }
  };
  crowd(1.0, 1.0, false);
  crowd(4.0, 0.5, true);
  // The sparse LDLᵀ on its own: 50 random patterns of different sizes ordered, factored and
  // solved once to grow the buffers, then the same again, largest first: nothing allocated.
  {
    detail::SparseLDLT f;
    std::vector<Eigen::Triplet<double>> t;
    std::vector<int> start, idx, order, pos;
    std::vector<double> b, x;
    t.reserve(4096);
    start.reserve(1024);
    idx.reserve(4096);
    auto run = [&](int n, int seed) {
      unsigned s = static_cast<unsigned>(seed) * 2654435761u + 1u;
      auto rnd = [&] { return s = s * 1664525u + 1013904223u; };
      t.clear();
      start.assign(1, 0);
      idx.clear();
      for (int i = 0; i < n; ++i) {
        double diag = 1.0;
        for (int e = 0; e < 3; ++e) {
          const int j = static_cast<int>(rnd() % static_cast<unsigned>(n));
          if (j == i) continue;
          t.emplace_back(i, j, -0.25);
          diag += 0.25;
          idx.push_back(i);
          idx.push_back(j);
          start.push_back(static_cast<int>(idx.size()));
        }
        t.emplace_back(i, i, diag + 1.0);  // diagonally dominant: SPD (the mirror entries add up)
      }
      order.resize(static_cast<size_t>(n));
      pos.resize(static_cast<size_t>(n));
      b.assign(static_cast<size_t>(n), 1.0);
      x.resize(static_cast<size_t>(n));
      f.minimum_degree(n, static_cast<int>(start.size()) - 1, start.data(), idx.data(), order.data());
      for (int k = 0; k < n; ++k) pos[static_cast<size_t>(order[static_cast<size_t>(k)])] = k;
      const bool ok = f.factor(n, t.data(), t.size(), pos.data());
      f.solve(b.data(), x.data());
      return ok && f.dropped() == 0;
    };
    bool ok = true;
    for (int k = 0; k < 50; ++k) ok = run(100 + 6 * k, k) && ok;  // the buffers grow to the largest
    const long before = g_allocations.load();
    for (int k = 49; k >= 0; --k) ok = run(100 + 6 * k, k) && ok;
    const long a = g_allocations.load() - before;
    std::printf("SparseLDLT: %ld allocations in 50 orderings, factorizations and solves\n", a);
    failures += a != 0 || !ok;
  }
  std::printf("%d failures\n", failures);
  return failures == 0 ? 0 : 1;
}
