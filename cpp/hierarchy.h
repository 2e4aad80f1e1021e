// One pass of Algorithm 1 of Sentis, Petersen and Philippsen (2013) over a skill's
// levels (docs/design.md, "The prioritized hierarchy"), with the two posture laws and
// the rows held above the levels by the active set. For level k (task Jacobian J_k,
// drift a_k = J_k qdd0 + J̇_k v):
//   G_k = J_k UNbar,  J*_k = G_k N*_k,  Lambda*_k = (J*_k phi* J*_k^T)^+ (thresholded),
//   tau_k = J*_k^T Lambda*_k (u_k - a_k - G_k phi* tau_{<k}),
//   N*_{k+1} = N*_k - phi* J*_k^T Lambda*_k J*_k.
#pragma once

#include <string>
#include <vector>

#include "linalg.h"

namespace dreamer {

// How a posture level makes its command (controller/posture_law.py).
enum class PostureLaw { kNone = -1, kWeighted = 0, kWeightedStatic = 1, kProjection = 2 };

// Filtered P, P', P'' of one posture level across ticks (posture_law.ProjectorHistory).
struct ProjectorHistory {
  double t = std::numeric_limits<double>::quiet_NaN();
  int rank = -1;
  bool has_P = false;
  Mat P, P_dot, P_ddot;
};

struct LevelInput {
  Mat J;           // (dim, nv), the level's tasks stacked
  Vec Jdot_v;      // (dim)
  Vec u;           // commanded acceleration (non-posture levels)
  Vec e;           // position error (non-posture levels; its norm goes to the status)
  Vec yields;      // per row, 1: leave the external force's effect uncancelled
  Vec mask;        // per row, the fraction of the higher levels' feedback cancelled
  double threshold = 1e-4;  // s0: the largest of the level's tasks' thresholds
  // Posture levels only.
  PostureLaw posture = PostureLaw::kNone;
  Vec eps, eps_dot, xdd_goal;  // x - x_goal, its rate, the goal's acceleration
  double kp = 0.0, kd = 0.0;
  Mat S;                       // (dim, nu) posture joint -> motor (projection law)
  ProjectorHistory history;    // the weighted law's filters as the tick found them
  double filter_tau = 0.05;
};

struct LevelOutput {
  Vec tau;       // the level's torque (with its held motors' torque)
  Vec u;         // its command
  double error_norm = 0.0;
  int rank = 0;
  double sigma_min = 0.0;
  bool feasible = true;
  ProjectorHistory history;  // posture levels with the weighted law: updated
};

struct HierarchyOutput {
  Vec tau;
  bool has_saturation = false;
  Vec saturation_torque;
  std::vector<LevelOutput> levels;
};

// Rows held above the skill (joint limits, contact bounds): G phi* tau = r.
// held_level[i], held_motor[i], held_value[i]: motor held_motor[i] held at held_value[i]
// just above level held_level[i] (its row is phi*^+'s row of the motor).
HierarchyOutput RunHierarchy(const MatRef& phi, const MatRef& phi_pinv, const MatRef& UNbar,
                             const VecRef& qdd0, const Vec* qdd_ext,
                             const std::vector<LevelInput>& levels, const Mat* G_sat,
                             const Vec* r_sat, const std::vector<int>& held_level,
                             const std::vector<int>& held_motor, const Vec& held_value,
                             double t);

// The torque limiter that keeps the priorities (controller/torque_limits.py).
struct LimitResult {
  Vec tau;
  Vec alphas;
  bool clipped = false;
};
LimitResult LimitByPriority(const std::vector<Vec>& level_torques, const Vec& limits);

// A level is feasible when nothing was truncated and |xdd_pred - u| <= this (|u| + 1e-3).
constexpr double kFeasibleRtol = 1e-3;

}  // namespace dreamer
