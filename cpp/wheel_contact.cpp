#include "wheel_contact.h"

#include <cmath>

namespace dreamer {
namespace {
using V3 = Eigen::Vector3d;

bool Unit(const V3& x, V3* unit, double* norm) {
  *norm = x.norm();
  if (!(*norm > 1e-9)) return false;
  *unit = x / *norm;
  return true;
}

Mat Skew(const V3& r) {
  Mat S(3, 3);
  S << 0, -r.z(), r.y(), r.z(), 0, -r.x(), -r.y(), r.x(), 0;
  return S;
}
}  // namespace

WheelContact CalcWheelContact(const MatRef& R_WF, const VecRef& p_WC, const MatRef& J_spatial,
                              const VecRef& bias_spatial, const VecRef& omega_in,
                              const VecRef& normal, const VecRef& v, double radius) {
  WheelContact k;
  const V3 C = p_WC.head<3>();
  const V3 a = R_WF.col(2);
  const V3 omega = omega_in.head<3>();
  V3 n, c_hat, u;
  double n_norm, s_norm, w_norm;
  if (!Unit(normal.head<3>(), &n, &n_norm)) {
    k.error = "degenerate wheel contact geometry: terrain normal has zero length";
    return k;
  }
  const V3 s = n - n.dot(a) * a;
  if (!Unit(s, &c_hat, &s_norm)) {
    k.error = "degenerate wheel contact geometry: normal projected on the wheel plane "
              "(axle parallel to the normal) has zero length";
    return k;
  }
  const V3 w = a.cross(n);
  if (!Unit(w, &u, &w_norm)) {
    k.error = "degenerate wheel contact geometry: axle x normal has zero length";
    return k;
  }
  const V3 r = -radius * c_hat;
  const V3 c = C + r;
  k.J_centre = J_spatial.bottomRows(3);
  k.J_contact = k.J_centre - Skew(r) * J_spatial.topRows(3);
  const V3 alpha_b = bias_spatial.head<3>();
  const V3 a_b = bias_spatial.tail<3>();
  const V3 v_m = k.J_contact * v;
  const V3 a_dot = omega.cross(a);
  const V3 s_dot = -n.dot(a_dot) * a - n.dot(a) * a_dot;
  const V3 c_hat_dot = (s_dot - c_hat * c_hat.dot(s_dot)) / s_norm;
  const V3 w_dot = a_dot.cross(n);
  const V3 u_dot = (w_dot - u * u.dot(w_dot)) / w_norm;
  // The contact point's bias less its centripetal term: a_b + alpha_b x r.
  const V3 acc = a_b + alpha_b.cross(r) - radius * omega.cross(c_hat_dot);
  k.centre = C;
  k.axle = a;
  k.normal = n;
  k.contact = c;
  k.rolling_dir = u;
  k.bias_centre = a_b;
  k.rolling_Jdot_v = u_dot.dot(v_m) + u.dot(acc);
  k.normal_Jdot_v = n.dot(a_b);
  return k;
}

}  // namespace dreamer

namespace dreamer {

ContactRows CalcContactRows(const MatRef* X34, const MatRef* J_spatial, const VecRef* bias,
                            const VecRef* omega, const MatRef& normals, const VecRef& v,
                            const VecRef& radii, const VecRef& wire_row,
                            const std::vector<bool>& active) {
  const Eigen::Index nv = v.size();
  ContactRows out;
  out.geometry.resize(3, 15);
  out.J_centres.resize(9, nv);
  out.J_contacts.resize(9, nv);
  out.bias_centres.resize(3, 3);
  out.rolling_Jdot_v.resize(3);
  out.normal_Jdot_v.resize(3);
  Mat rolling(3, nv), normal(3, nv);
  for (int i = 0; i < 3; ++i) {
    const Mat R = X34[i].leftCols(3);
    const Vec p = X34[i].col(3);
    const Vec n = normals.row(i).transpose();
    WheelContact k = CalcWheelContact(R, p, J_spatial[i], bias[i], omega[i], n, v, radii(i));
    if (!k.error.empty()) {
      out.error = k.error;
      return out;
    }
    out.geometry.row(i) << k.centre.transpose(), k.axle.transpose(), k.normal.transpose(),
        k.contact.transpose(), k.rolling_dir.transpose();
    out.J_centres.middleRows(3 * i, 3) = k.J_centre;
    out.J_contacts.middleRows(3 * i, 3) = k.J_contact;
    out.bias_centres.row(i) = k.bias_centre.transpose();
    out.rolling_Jdot_v(i) = k.rolling_Jdot_v;
    out.normal_Jdot_v(i) = k.normal_Jdot_v;
    rolling.row(i) = k.rolling_dir.transpose() * k.J_contact;
    normal.row(i) = k.normal.transpose() * k.J_centre;
  }
  Eigen::Index m = 0;
  for (bool a : active) m += a;
  out.J.resize(m, nv);
  out.Jdot_v.resize(m);
  Eigen::Index r = 0;
  for (int row = 0; row < 7; ++row) {
    if (!active[row]) continue;
    if (row == 0) {
      out.J.row(r) = wire_row.transpose();
      out.Jdot_v(r) = 0.0;
    } else if (row <= 3) {
      out.J.row(r) = rolling.row(row - 1);
      out.Jdot_v(r) = out.rolling_Jdot_v(row - 1);
    } else {
      out.J.row(r) = normal.row(row - 4);
      out.Jdot_v(r) = out.normal_Jdot_v(row - 4);
    }
    ++r;
  }
  return out;
}

}  // namespace dreamer

namespace dreamer {

RelativePoint CalcRelativePoint(const MatRef& X34_B, const VecRef& p_H, const MatRef& J_H,
                                const MatRef& J_B, const VecRef& a_H, const VecRef& A_B,
                                const VecRef& v) {
  using V3 = Eigen::Vector3d;
  const Eigen::Matrix3d R = X34_B.leftCols(3);
  const V3 dp = p_H.head<3>() - V3(X34_B.col(3));
  const Mat J_w = J_B.topRows(3), J_v = J_B.bottomRows(3);
  const V3 w = J_w * v;
  const V3 dv = J_H * v - J_v * v;
  const V3 rel = dv - w.cross(dp);
  const V3 alpha_b = A_B.head<3>(), a_B = A_B.tail<3>();
  Mat S(3, 3);
  S << 0, -dp.z(), dp.y(), dp.z(), 0, -dp.x(), -dp.y(), dp.x(), 0;
  RelativePoint out;
  out.x = R.transpose() * dp;
  out.xd = R.transpose() * rel;
  out.J = R.transpose() * (J_H - J_v + S * J_w);
  out.Jdot_v = R.transpose() * (a_H.head<3>() - a_B - alpha_b.cross(dp) - w.cross(dv) -
                                w.cross(rel));
  return out;
}

}  // namespace dreamer
