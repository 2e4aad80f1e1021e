// Kinematics of an omni wheel's ground contact (docs/design.md section 3), from the
// wheel frame's pose, spatial velocity, spatial Jacobian and bias acceleration at its
// origin (the wheel centre C):
//   s = n - (n.a) a,  ĉ = s / |s|,  c = C - R ĉ,  u = (a x n) / |a x n|,
//   J_c = J_v - [r]x J_w (r = c - C),  bias_c = a_b + alpha_b x r + w x (w x r),
//   d/dt(u^T v_m) = u̇^T v_m + u^T (bias_c - w x (w x r) - R w x ĉ̇),
// with ȧ = w x a, ṡ = -(n.ȧ) a - (n.a) ȧ, ĉ̇ = (I - ĉĉ^T) ṡ / |s|,
// u̇ = (I - uu^T)(ȧ x n) / |a x n|.
#pragma once

#include <string>

#include "linalg.h"

namespace dreamer {

struct WheelContact {
  Eigen::Vector3d centre, axle, normal, contact, rolling_dir, bias_centre;
  Mat J_centre, J_contact;  // (3, nv)
  double rolling_Jdot_v = 0.0, normal_Jdot_v = 0.0;
  std::string error;  // non-empty: degenerate geometry, nothing else set
};

// R_WF, p_WC: the wheel frame's pose; J_spatial (6, nv): rows [w; v] of its origin;
// bias_spatial: [alpha_b; a_b] at its origin (v̇ = 0); omega: its angular velocity.
WheelContact CalcWheelContact(const MatRef& R_WF, const VecRef& p_WC, const MatRef& J_spatial,
                              const VecRef& bias_spatial, const VecRef& omega,
                              const VecRef& normal, const VecRef& v, double radius);

}  // namespace dreamer

namespace dreamer {

// The three wheels' kinematics and the stacked rows of the paper's constraint set:
// the wire (a constant row), then each wheel's rolling row u^T J_contact, then each
// wheel's normal row n^T J_centre, the inactive ones left out.
struct ContactRows {
  Mat J;              // (m, nv)
  Vec Jdot_v;         // (m)
  Mat geometry;       // (3, 15): per wheel C, a, n, c, u
  Mat J_centres;      // (9, nv): per wheel J_centre
  Mat J_contacts;     // (9, nv): per wheel J_contact
  Mat bias_centres;   // (3, 3)
  Vec rolling_Jdot_v, normal_Jdot_v;  // (3)
  std::string error;  // non-empty: a wheel's geometry is degenerate
};

// X34[i]: wheel i's pose [R | p] (3 x 4); active: 7 flags in the rows' order.
ContactRows CalcContactRows(const MatRef* X34, const MatRef* J_spatial, const VecRef* bias,
                            const VecRef* omega, const MatRef& normals, const VecRef& v,
                            const VecRef& radii, const VecRef& wire_row,
                            const std::vector<bool>& active);

}  // namespace dreamer

namespace dreamer {

// A point H relative to a body frame B, in B (tasks/hand_base_task.py): with
// dp = p_H - p_B, dv = v_H - v_B and w, alpha the base's angular velocity and bias:
//   x = R^T dp,  xd = R^T (dv - w x dp),  J = R^T (J_H - J_v + [dp]x J_w),
//   J̇v = R^T (a_H - a_B - alpha x dp - w x dv - w x (dv - w x dp)).
struct RelativePoint {
  Vec x, xd, Jdot_v;
  Mat J;
};
RelativePoint CalcRelativePoint(const MatRef& X34_B, const VecRef& p_H, const MatRef& J_H,
                                const MatRef& J_B, const VecRef& a_H, const VecRef& A_B,
                                const VecRef& v);

}  // namespace dreamer
