// The controller's hot path allocates nothing once its workspace has grown to the
// stack's shape: every call to the global operator new is counted here.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <memory>
#include <new>

#include <cmath>

#include "teamstack/controller.hpp"
#include "teamstack/solver.hpp"
#include "teamstack/sparse_qp.hpp"
#include "teamstack/tasks.hpp"

static std::atomic<long> g_allocations{0};

// The replacements below pair malloc with free. GCC's -Wmismatched-new-delete sees,
// after inlining std::vector's deallocation into main, a free() of memory that came
// from "operator new" and flags it, although both operators are the replaced ones.
#if defined(__GNUC__) && !defined(__clang__) && __GNUC__ >= 11
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif

void* operator new(std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) {
  ++g_allocations;
  if (void* p = std::malloc(size ? size : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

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
  std::printf("%d failures\n", failures);
  return failures == 0 ? 0 : 1;
}
