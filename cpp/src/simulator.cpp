#include "teamstack/simulator.hpp"

#include <chrono>
#include <cmath>
#include <sstream>

#include "teamstack/errors.hpp"

namespace teamstack {

Integrator parse_integrator(const std::string& name) {
  if (name == "rk4") return Integrator::RK4;
  if (name == "euler") return Integrator::Euler;
  throw_invalid("integrator: expected 'rk4' or 'euler', got '" + name + "'");
}

// State per robot: (x, y, θ, w1, w2) with w the actual wheel speeds (v_R, v_L) of a
// unicycle or the actual velocity of a single integrator (both only evolve with a lag).
static constexpr int kState = 5;

Simulator::Simulator(Controller& controller, std::vector<RobotParams> robots, const Eigen::MatrixXd& poses,
                     SimulationOptions options)
    : ctrl_(controller), robots_(std::move(robots)), poses0_(poses), opt_(options) {
  const int N = controller.num_robots();
  if (static_cast<int>(robots_.size()) != N) {
    std::ostringstream s;
    s << "robots: expected " << N << " robot models (one per robot of the controller), got " << robots_.size();
    throw_shape(s.str());
  }
  if (poses.rows() != N || poses.cols() != 3) {
    std::ostringstream s;
    s << "poses: expected shape (" << N << ", 3), got (" << poses.rows() << ", " << poses.cols() << ")";
    throw_shape(s.str());
  }
  require_finite(poses, "poses");
  for (const auto& r : robots_) r.validate();
  require_positive(opt_.duration, "duration");
  require_positive(opt_.dt, "dt");
  require_positive(opt_.control_period, "control_period");
  const double ratio = opt_.control_period / opt_.dt;
  substeps_ = static_cast<int>(std::llround(ratio));
  if (substeps_ < 1 || std::abs(ratio - substeps_) > 1e-9 * ratio) {
    std::ostringstream s;
    s << "control_period: expected an integer multiple of dt = " << opt_.dt << ", got " << opt_.control_period;
    throw_invalid(s.str());
  }
}

// The wheel lag dw/dt = (c − w)/τ is linear and c is held over the step, so it is
// integrated exactly: w(s) = c + (w₀ − c) e^{−s/τ} (stable for every τ, also τ ≪ dt).
// derivative() gives the pose rates at the state x and the offset s into the step that
// started at x0, with the wheel speeds (or velocity) w(s) of that closed form.
void Simulator::derivative(const Eigen::VectorXd& x, const Eigen::VectorXd& x0, const Eigen::VectorXd& cmd,
                           double s, Eigen::VectorXd& dx) const {
  const int N = static_cast<int>(robots_.size());
  for (int i = 0; i < N; ++i) {
    const RobotParams& p = robots_[static_cast<size_t>(i)];
    const double* xi = x.data() + kState * i;
    const double* x0i = x0.data() + kState * i;
    double* di = dx.data() + kState * i;
    const double c0 = cmd[2 * i], c1 = cmd[2 * i + 1];
    double w0 = c0, w1 = c1;
    if (p.wheel_time_constant > 0.0) {
      const double decay = s > 0.0 ? std::exp(-s / p.wheel_time_constant) : 1.0;
      w0 = c0 + (x0i[3] - c0) * decay;
      w1 = c1 + (x0i[4] - c1) * decay;
    }
    if (p.model == RobotModel::SingleIntegrator) {
      di[0] = w0;
      di[1] = w1;
      di[2] = 0.0;
    } else {
      const double v = 0.5 * (w0 + w1), om = (w0 - w1) / p.axle_length;
      di[0] = v * std::cos(xi[2]);
      di[1] = v * std::sin(xi[2]);
      di[2] = om;
    }
    di[3] = 0.0;  // the lag state is advanced exactly by advance_lag()
    di[4] = 0.0;
  }
}

void Simulator::advance_lag(Eigen::VectorXd& x, const Eigen::VectorXd& cmd, double h) const {
  const int N = static_cast<int>(robots_.size());
  for (int i = 0; i < N; ++i) {
    const RobotParams& p = robots_[static_cast<size_t>(i)];
    if (!(p.wheel_time_constant > 0.0)) continue;
    const double decay = std::exp(-h / p.wheel_time_constant);
    double* xi = x.data() + kState * i;
    xi[3] = cmd[2 * i] + (xi[3] - cmd[2 * i]) * decay;
    xi[4] = cmd[2 * i + 1] + (xi[4] - cmd[2 * i + 1]) * decay;
  }
}

SimulationLog Simulator::run(const std::function<bool(double)>& progress,
                             const std::function<void(double)>& on_tick,
                             const std::vector<std::pair<std::string, int>>& extra_tasks,
                             const std::function<void()>& poll) {
  const int N = ctrl_.num_robots();
  const int n = 2 * N;
  const int K = static_cast<int>(std::floor(opt_.duration / opt_.control_period + 1e-9)) + 1;
  SimulationLog log;
  log.N = N;
  log.T = ctrl_.num_entries();
  for (int j = 0; j < log.T; ++j) {
    log.task_names.push_back(ctrl_.entry_name(j));
    log.task_dims.push_back(ctrl_.entry_dim(j));
    log.E += ctrl_.entry_dim(j);
  }
  for (const auto& [name, dim] : extra_tasks) {
    if (dim < 1) throw_invalid("extra_tasks: task '" + name + "' needs a dimension >= 1");
    bool known = false;
    for (const auto& have : log.task_names) known = known || have == name;
    if (known) continue;
    log.task_names.push_back(name);
    log.task_dims.push_back(dim);
    log.E += dim;
    ++log.T;
  }
  log.gain_windows.assign(static_cast<size_t>(log.T), {});
  log.t.reserve(K);
  log.q.reserve(static_cast<size_t>(K) * n);
  log.qdot.reserve(static_cast<size_t>(K) * n);
  log.pose.reserve(static_cast<size_t>(K) * 3 * N);
  log.activation.reserve(static_cast<size_t>(K) * log.T);
  log.alpha.reserve(static_cast<size_t>(K) * log.T);
  log.error.reserve(static_cast<size_t>(K) * log.E);

  Eigen::VectorXd x = Eigen::VectorXd::Zero(kState * N), cmd = Eigen::VectorXd::Zero(n);
  for (int i = 0; i < N; ++i) x.segment<3>(kState * i) = poses0_.row(i).transpose();
  Eigen::VectorXd k1(x.size()), k2(x.size()), k3(x.size()), k4(x.size()), tmp(x.size());
  Eigen::VectorXd qpts(n), qd(n), heading(N);
  std::vector<int> index(static_cast<size_t>(log.T));
  int version = -1;
  const int report_every = std::max(1, K / 100);
  const auto poll_every = std::chrono::milliseconds(100);
  auto last_poll = std::chrono::steady_clock::now();

  for (int k = 0; k < K; ++k) {
    const double t = k * opt_.control_period;
    if (on_tick) on_tick(t);
    for (int i = 0; i < N; ++i) {
      const auto& p = robots_[static_cast<size_t>(i)];
      qpts.segment<2>(2 * i) = controlled_point(p, x.segment<3>(kState * i));
    }
    const auto a = std::chrono::steady_clock::now();
    for (int i = 0; i < N; ++i) heading[i] = x[kState * i + 2];
    ctrl_.step(t, qpts.data(), qd.data(), heading.data());
    const auto z = std::chrono::steady_clock::now();
    // commands held over the period: wheel speeds (unicycle) or velocity (single integrator)
    int saturated = 0;
    for (int i = 0; i < N; ++i) {
      const auto& p = robots_[static_cast<size_t>(i)];
      const Eigen::Vector2d u = qd.segment<2>(2 * i);
      bool sat = false;
      cmd.segment<2>(2 * i) = p.model == RobotModel::Unicycle ? wheel_speeds(p, x[kState * i + 2], u, &sat) : u;
      saturated += sat;
    }
    log.saturated.push_back(saturated);
    // log
    log.t.push_back(t);
    for (int i = 0; i < n; ++i) {
      log.q.push_back(qpts[i]);
      log.qdot.push_back(qd[i]);
    }
    for (int i = 0; i < N; ++i) {
      log.pose.push_back(x[kState * i]);
      log.pose.push_back(x[kState * i + 1]);
      log.pose.push_back(robots_[static_cast<size_t>(i)].model == RobotModel::Unicycle
                             ? x[kState * i + 2]
                             : std::numeric_limits<double>::quiet_NaN());
    }
    if (ctrl_.stack_version() != version) {
      version = ctrl_.stack_version();
      for (int j = 0; j < log.T; ++j) index[static_cast<size_t>(j)] = ctrl_.entry_index(log.task_names[static_cast<size_t>(j)]);
    }
    for (int j = 0; j < log.T; ++j) {
      const int e = index[static_cast<size_t>(j)];
      log.activation.push_back(e >= 0 ? ctrl_.entry_activation(e) : 0.0);
      log.alpha.push_back(e >= 0 ? ctrl_.entry_alpha(e) : std::numeric_limits<double>::quiet_NaN());
      if (e >= 0) {  // a new TBG window (the first, or a rejoin's)
        const Gain& g = ctrl_.entry_gain(e);
        auto& used = log.gain_windows[static_cast<size_t>(j)];
        if (g.is_tbg() && (used.empty() || used.back()[0] != g.t0() || used.back()[1] != g.tf()))
          used.push_back({g.t0(), g.tf(), g.alpha0(), g.delta()});
      }
      for (int r = 0; r < log.task_dims[static_cast<size_t>(j)]; ++r)
        log.error.push_back(e >= 0 ? ctrl_.entry_error(e)[r] : std::numeric_limits<double>::quiet_NaN());
    }
    log.step_wall_time.push_back(std::chrono::duration<double>(z - a).count());
    log.solve_count.push_back(ctrl_.diagnostics().solve_count);
    log.K = k + 1;
    if (k == K - 1) break;
    // integrate to the next tick
    const double h = opt_.dt;
    for (int s = 0; s < substeps_; ++s) {
      if (opt_.integrator == Integrator::Euler) {
        derivative(x, x, cmd, 0.0, k1);
        x += h * k1;
      } else {
        derivative(x, x, cmd, 0.0, k1);
        tmp = x + 0.5 * h * k1;
        derivative(tmp, x, cmd, 0.5 * h, k2);
        tmp = x + 0.5 * h * k2;
        derivative(tmp, x, cmd, 0.5 * h, k3);
        tmp = x + h * k3;
        derivative(tmp, x, cmd, h, k4);
        x += (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
      }
      advance_lag(x, cmd, h);
    }
    for (int i = 0; i < N; ++i)
      if (!x.segment<kState>(kState * i).allFinite()) {
        std::ostringstream m;
        m << "simulation at t = " << t + opt_.control_period << ": the state of robot " << i
          << " is not finite (its commanded velocity was (" << qd[2 * i] << ", " << qd[2 * i + 1] << ") m/s)";
        throw Error(ErrorKind::Numerical, m.str());
      }
    if (progress && (k + 1) % report_every == 0 && !progress(static_cast<double>(k + 1) / K)) break;
    if (poll && z - last_poll >= poll_every) {
      last_poll = z;
      poll();  // may throw (e.g. Ctrl-C): the run stops, nothing is returned
    }
  }
  return log;
}

}  // namespace teamstack
