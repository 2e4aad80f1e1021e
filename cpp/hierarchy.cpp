#include "hierarchy.h"

#include <algorithm>
#include <cmath>
#include <map>

namespace dreamer {
namespace {

// posture_law.ProjectorHistory.Update: the filters advanced to (t, P), or reset when
// the rank changes or time does not advance.
void UpdateHistory(ProjectorHistory* h, double t, const Mat& P, int rank, double filter_tau) {
  if (!h->has_P || rank != h->rank || !(t > h->t)) {
    h->t = t;
    h->rank = rank;
    h->P = P;
    h->P_dot = Mat::Zero(P.rows(), P.cols());
    h->P_ddot = Mat::Zero(P.rows(), P.cols());
    h->has_P = true;
    return;
  }
  const double dt = t - h->t;
  const double beta = dt / (dt + filter_tau);
  Mat P_dot = (1 - beta) * h->P_dot + beta * (P - h->P) / dt;
  Mat P_ddot = (1 - beta) * h->P_ddot + beta * (P_dot - h->P_dot) / dt;
  h->t = t;
  h->P = P;
  h->P_dot = std::move(P_dot);
  h->P_ddot = std::move(P_ddot);
}

// The weighted posture command (paper eqs. 33-39 in the parallel-transport basis).
Vec WeightedPostureCommand(const Mat& P, const Mat* P_dot, const Mat* P_ddot, const Vec& eps,
                           const Vec& eps_dot, const Vec& xdd_goal, double kp, double kv) {
  Vec u = P * (xdd_goal - kp * eps - kv * eps_dot);
  if (P_dot != nullptr) {
    const Mat PPd = P * *P_dot;
    u -= kv * (PPd * eps) + 2.0 * (PPd * eps_dot) +
         P * ((*P_ddot + *P_dot * *P_dot) * eps);
  }
  return u;
}

}  // namespace

HierarchyOutput RunHierarchy(const MatRef& phi, const MatRef& phi_pinv, const MatRef& UNbar,
                             const VecRef& qdd0, const Vec* qdd_ext,
                             const std::vector<LevelInput>& levels, const Mat* G_sat,
                             const Vec* r_sat, const std::vector<int>& held_level,
                             const std::vector<int>& held_motor, const Vec& held_value,
                             double t) {
  const Eigen::Index nu = phi.rows();
  HierarchyOutput out;
  Mat N = Mat::Identity(nu, nu);
  Vec tau = Vec::Zero(nu);
  // The part of tau that only cancels drift: what a compliant level compensates.
  Vec tau_bias = Vec::Zero(nu);
  if (G_sat != nullptr && G_sat->rows() > 0) {
    const Mat& G = *G_sat;
    const Mat Lambda = PinvPsd(G * phi * G.transpose()).pinv;
    tau = G.transpose() * (Lambda * *r_sat);
    tau_bias = tau;
    out.has_saturation = true;
    out.saturation_torque = tau;
    N -= (phi * G.transpose() * Lambda) * G;
  }
  // Held motors by level, each level's motors in ascending order.
  std::map<int, std::map<int, double>> held;
  for (size_t i = 0; i < held_level.size(); ++i)
    held[held_level[i]][held_motor[i]] = held_value(static_cast<Eigen::Index>(i));

  out.levels.reserve(levels.size());
  for (size_t k = 0; k < levels.size(); ++k) {
    const LevelInput& in = levels[k];
    LevelOutput lo;
    Vec tau_hold;
    auto hk = held.find(static_cast<int>(k));
    if (hk != held.end()) {
      const Eigen::Index nm = static_cast<Eigen::Index>(hk->second.size());
      Mat G_m(nm, nu);
      Vec r_m(nm);
      Eigen::Index row = 0;
      for (const auto& [motor, value] : hk->second) {
        G_m.row(row) = phi_pinv.row(motor);
        r_m(row++) = value;
      }
      const Mat J_m = G_m * N;
      const Mat Lambda_m = PinvPsd(J_m * phi * J_m.transpose()).pinv;
      tau_hold = J_m.transpose() * (Lambda_m * (r_m - G_m * (phi * tau)));
      tau += tau_hold;
      tau_bias += tau_hold;
      N -= (phi * J_m.transpose() * Lambda_m) * J_m;
    }
    const Mat& J = in.J;
    const Eigen::Index dim = J.rows();
    Vec a = J * qdd0 + in.Jdot_v;
    if (qdd_ext != nullptr && (in.yields.array() != 0.0).any())
      a -= in.yields.cwiseProduct(J * *qdd_ext);
    const Mat G = J * UNbar;
    const Mat J_star = G * N;
    Vec s;
    Mat Uw;
    EighDescending(J_star * phi * J_star.transpose(), &s, &Uw);
    // Singular values under s0 inverted as s / s0^2: exact over s0, continuous through
    // it and bounded by 1 / s0 (a direction near a singularity neither blows up nor
    // switches off in one tick).
    const double s0 = in.threshold;
    Vec inv(dim);
    int rank = 0;
    for (Eigen::Index i = 0; i < dim; ++i) {
      if (s(i) >= s0) {
        inv(i) = 1.0 / std::max(s(i), s0);
        ++rank;
      } else {
        inv(i) = std::max(s(i), 0.0) / (s0 * s0);
      }
    }
    const Mat Lambda = Uw * inv.asDiagonal() * Uw.transpose();
    const Vec Gphi_bias = G * (phi * tau_bias);
    const Vec bias_correction = a + Gphi_bias;
    Vec correction;
    if ((in.mask.array() == 1.0).all()) {
      correction = a + G * (phi * tau);
    } else if ((in.mask.array() > 0.0).any()) {
      correction = bias_correction + in.mask.cwiseProduct(G * (phi * (tau - tau_bias)));
    } else {
      correction = bias_correction;
    }
    tau_bias -= J_star.transpose() * (Lambda * bias_correction);
    Vec u, tau_k;
    if (in.posture == PostureLaw::kProjection) {
      const Vec pd = -in.kp * in.eps - in.kd * in.eps_dot;
      tau_k = J_star.transpose() * (Lambda * (in.xdd_goal - correction)) +
              N.transpose() * (in.S.transpose() * pd);
      u = pd + in.xdd_goal;
      lo.error_norm = in.eps.norm();
    } else if (in.posture != PostureLaw::kNone) {
      // U_r: the controllable directions, over the task's threshold.
      std::vector<Eigen::Index> cols;
      for (Eigen::Index i = 0; i < dim; ++i)
        if (s(i) > s0) cols.push_back(i);
      Mat U_r(dim, static_cast<Eigen::Index>(cols.size()));
      for (size_t c = 0; c < cols.size(); ++c) U_r.col(c) = Uw.col(cols[c]);
      const Mat P = U_r * U_r.transpose();
      if (in.posture == PostureLaw::kWeighted) {
        lo.history = in.history;
        UpdateHistory(&lo.history, t, P, static_cast<int>(cols.size()), in.filter_tau);
        u = WeightedPostureCommand(P, &lo.history.P_dot, &lo.history.P_ddot, in.eps,
                                   in.eps_dot, in.xdd_goal, in.kp, in.kd);
      } else {
        u = WeightedPostureCommand(P, nullptr, nullptr, in.eps, in.eps_dot, in.xdd_goal,
                                   in.kp, in.kd);
      }
      tau_k = J_star.transpose() * (Lambda * (u - correction));
      lo.error_norm = in.eps.norm();
    } else {
      u = in.u;
      tau_k = J_star.transpose() * (Lambda * (u - correction));
      lo.error_norm = in.e.norm();
    }
    tau += tau_k;
    const Vec xdd = G * (phi * tau) + a;
    lo.rank = rank;
    lo.sigma_min = dim > 0 ? s(dim - 1) : 0.0;
    lo.feasible = rank == dim && (xdd - u).norm() <= kFeasibleRtol * (u.norm() + 1e-3);
    lo.tau = tau_hold.size() ? Vec(tau_hold + tau_k) : tau_k;
    lo.u = std::move(u);
    N -= (phi * J_star.transpose() * Lambda) * J_star;
    out.levels.push_back(std::move(lo));
  }
  out.tau = tau;
  return out;
}

namespace {
// torque_limits.WITHIN_TOLERANCE: a motor held exactly at its limit is within it.
constexpr double kWithinTolerance = 1e-6;

// Largest alpha in [0, 1] with |base + alpha step| <= limits (base within them). A step
// under kWithinTolerance is left out: a level in the null space of a motor held at its
// limit puts rounding-level torque on it, which must not scale the level.
double MaxScale(const Vec& base, const Vec& step, const Vec& limits) {
  double alpha = 1.0;
  for (Eigen::Index i = 0; i < base.size(); ++i) {
    const double b = base(i), s = step(i), lim = limits(i);
    if (std::abs(s) <= kWithinTolerance) continue;
    if (s > 0 && b + s > lim) {
      alpha = std::min(alpha, (lim - b) / s);
    } else if (s < 0 && b + s < -lim) {
      alpha = std::min(alpha, (-lim - b) / s);
    }
  }
  return std::max(0.0, alpha);
}

bool Within(const Vec& x, const Vec& limits) {
  return (x.cwiseAbs().array() <= limits.array() + kWithinTolerance).all();
}
}  // namespace

LimitResult LimitByPriority(const std::vector<Vec>& level_torques, const Vec& limits) {
  const size_t n = level_torques.size();
  LimitResult r;
  r.alphas = Vec::Ones(static_cast<Eigen::Index>(n));
  if (n == 0) {
    r.tau = Vec::Zero(limits.size());
    return r;
  }
  std::vector<Vec> prefix(n);
  prefix[0] = level_torques[0];
  for (size_t k = 1; k < n; ++k) prefix[k] = prefix[k - 1] + level_torques[k];
  if (Within(prefix[n - 1], limits)) {
    r.tau = prefix[n - 1];
    return r;
  }
  size_t k = n - 1;
  while (k > 0 && !Within(prefix[k - 1], limits)) {
    r.alphas(static_cast<Eigen::Index>(k)) = 0.0;
    --k;
  }
  if (k == 0 && !Within(level_torques[0], limits)) {
    for (size_t j = 1; j < n; ++j) r.alphas(static_cast<Eigen::Index>(j)) = 0.0;
    double scale = std::numeric_limits<double>::infinity();
    for (Eigen::Index i = 0; i < limits.size(); ++i)
      scale = std::min(scale, limits(i) / std::max(std::abs(level_torques[0](i)), 1e-300));
    r.alphas(0) = std::min(1.0, scale);
    r.tau = level_torques[0].cwiseMax(-limits).cwiseMin(limits);
    r.clipped = true;
    return r;
  }
  const Vec base = k > 0 ? prefix[k - 1] : Vec::Zero(limits.size());
  const double alpha = MaxScale(base, level_torques[k], limits);
  r.alphas(static_cast<Eigen::Index>(k)) = alpha;
  for (size_t j = k + 1; j < n; ++j) r.alphas(static_cast<Eigen::Index>(j)) = 0.0;
  r.tau = base + alpha * level_torques[k];
  return r;
}

}  // namespace dreamer
