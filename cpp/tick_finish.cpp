#include "tick_finish.h"

#include <cmath>
#include <limits>

#include "hierarchy.h"

namespace dreamer {
namespace {
constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

double Sign(double x) { return (x > 0) - (x < 0); }

// controller/joint_limit_guard.py: a critically damped spring out of each joint's zone
// within `margin` of a limit, and a damper on a speed over velocity_fraction x its limit.
Vec GuardTorque(const JointLimitGuardConfig& c, const VecRef& q, const VecRef& v,
                const MatRef& A, Eigen::Index nu) {
  Vec tau = Vec::Zero(nu);
  if (!c.enabled) return tau;
  for (size_t j = 0; j < c.motor.size(); ++j) {
    const double qj = q(c.q[j]), qd = v(c.v[j]);
    const double up = std::max(qj - (c.upper(j) - c.margin), 0.0);
    const double down = std::max((c.lower(j) + c.margin) - qj, 0.0);
    const double d = up - down;
    const double excess = c.velocity_gain > 0
        ? std::max(std::abs(qd) - c.velocity_fraction * c.velocity_limit(j), 0.0) * Sign(qd)
        : 0.0;
    if (d == 0.0 && excess == 0.0) continue;
    const double m_jj = A(c.v[j], c.v[j]);
    const double damping = 2.0 * c.omega * std::abs(d) / c.margin;
    tau(c.motor[j]) = -m_jj * (c.omega * c.omega * d + damping * qd + c.velocity_gain * excess);
  }
  return tau;
}
}  // namespace

TickFinishOutput FinishTick(const TickFinishConfig& config, const TickFinishInput& in) {
  const Eigen::Index nu = config.limits.size();
  const VecRef& v = *in.v;
  TickFinishOutput out;
  // Traction control (controller/traction_control.py): a damper on each wheel's slip.
  out.slip = Vec::Constant(3, kNaN);
  Vec guard = GuardTorque(config.guard, *in.q, v, *in.A, nu);
  for (int i = 0; i < 3; ++i) {
    const int row = in.rolling_row[i];
    if (row < 0) continue;
    const double c = (*in.J_c)(row, config.wheel_v[i]);
    if (std::abs(c) > 1e-9) out.slip(i) = in.J_c->row(row).dot(v) / c;
  }
  if (in.slip_damping > 0) {
    for (int i = 0; i < 3; ++i) {
      const double s = std::isfinite(out.slip(i)) ? out.slip(i) : 0.0;
      const double excess = Sign(s) * std::max(std::abs(s) - config.slip_deadband, 0.0);
      guard(config.wheel_motor[i]) += -in.slip_damping * excess;
    }
  }
  for (Eigen::Index k = 0; k < nu; ++k)
    if (guard(k) != 0.0) out.guarded.push_back(static_cast<int>(k));
  Vec tau = *in.tau_hierarchy;
  const size_t n_levels = in.level_torques->size();
  out.alphas = Vec::Ones(static_cast<Eigen::Index>(n_levels));
  if (!out.guarded.empty()) tau += guard;
  if (in.apply_limits) {
    std::vector<Vec> all;
    if (!out.guarded.empty()) all.push_back(guard);
    if (in.saturation_torque != nullptr) all.push_back(*in.saturation_torque);
    all.insert(all.end(), in.level_torques->begin(), in.level_torques->end());
    LimitResult r = LimitByPriority(all, config.limits);
    tau = r.tau;
    out.alphas = r.alphas.tail(static_cast<Eigen::Index>(n_levels));
    out.saturated = (out.alphas.array() < 1.0).any();
    out.clipped = r.clipped;
  }
  if (!in.base_enabled)
    for (int i = 0; i < 3; ++i)
      tau(config.wheel_motor[i]) = -in.wheel_damping * v(config.wheel_v[i]);
  if (!in.upper_body_enabled)
    for (Eigen::Index k = 0; k < nu; ++k) {
      bool wheel = false;
      for (int w : config.wheel_motor) wheel |= (w == k);
      if (!wheel) tau(k) = 0.0;
    }
  if (in.apply_limits) tau = tau.cwiseMax(-config.limits).cwiseMin(config.limits);
  out.loads = Vec::Constant(3, kNaN);
  for (int i = 0; i < 3; ++i) {
    const int row = in.normal_row[i];
    if (row >= 0) out.loads(i) = -(in.L->row(row).dot(tau) + (*in.l0)(row));
  }
  out.tau = std::move(tau);
  return out;
}

}  // namespace dreamer
