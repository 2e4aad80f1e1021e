// The last steps of a controller tick, outside the hierarchy (docs/design.md section 4):
// the joint-limit guard and the traction control on top, the priority torque limiter
// (guard first, then the held rows, then the levels), the operator's motor switches,
// the final clip, and the wheel loads the model predicts for the torque sent.
#pragma once

#include <optional>
#include <vector>

#include "linalg.h"

namespace dreamer {

struct JointLimitGuardConfig {
  bool enabled = false;
  double margin = 0.05, omega = 20.0, velocity_fraction = 2.0, velocity_gain = 0.0;
  std::vector<int> motor, q, v;  // per guarded joint
  Vec lower, upper, velocity_limit;
};

struct TickFinishConfig {
  Vec limits;                         // (nu) the motors' effort limits
  std::vector<int> wheel_v, wheel_motor;  // per wheel
  double slip_deadband = 0.1;         // traction_control.SLIP_DEADBAND
  JointLimitGuardConfig guard;
};

struct TickFinishInput {
  const VecRef* q;
  const VecRef* v;
  const MatRef* A;
  const MatRef* J_c;
  std::vector<int> rolling_row, normal_row;  // per wheel, -1: the row is off
  const MatRef* L;
  const VecRef* l0;
  const std::vector<Vec>* level_torques;
  const Vec* saturation_torque;  // nullptr: none
  const Vec* tau_hierarchy;
  double slip_damping = 0.5, wheel_damping = 2.0;
  bool apply_limits = true, base_enabled = true, upper_body_enabled = true;
};

struct TickFinishOutput {
  Vec tau;
  Vec alphas;  // per level (1: not limited)
  bool clipped = false, saturated = false;
  std::vector<int> guarded;  // motors the guard or the traction control acted on
  Vec slip, loads;           // per wheel, NaN where the row is off
};

TickFinishOutput FinishTick(const TickFinishConfig& config, const TickFinishInput& in);

}  // namespace dreamer
