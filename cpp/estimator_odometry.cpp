// The wheels' kinematics and the odometry (dreamer_drake/estimator/odometry.py).
#include <cmath>

#include "estimator.h"

namespace dreamer::estimator {

Mat3 QuatToMatrix(const Eigen::Vector4d& q) {
  const double w = q[0], x = q[1], y = q[2], z = q[3];
  Mat3 R;
  R << 1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
      2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
      2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y);
  return R;
}

Eigen::Vector4d MatrixToQuat(const Mat3& M) {
  // Drake's RotationMatrix::ToQuaternion: the largest of the trace and the diagonal
  // picks the branch; the result canonical (w >= 0) and normalized.
  double w, x, y, z;
  const double trace = M.trace();
  if (trace >= M(0, 0) && trace >= M(1, 1) && trace >= M(2, 2)) {
    w = 1 + trace;
    x = M(2, 1) - M(1, 2);
    y = M(0, 2) - M(2, 0);
    z = M(1, 0) - M(0, 1);
  } else if (M(0, 0) >= M(1, 1) && M(0, 0) >= M(2, 2)) {
    w = M(2, 1) - M(1, 2);
    x = 1 - (trace - 2 * M(0, 0));
    y = M(0, 1) + M(1, 0);
    z = M(0, 2) + M(2, 0);
  } else if (M(1, 1) >= M(2, 2)) {
    w = M(0, 2) - M(2, 0);
    x = M(0, 1) + M(1, 0);
    y = 1 - (trace - 2 * M(1, 1));
    z = M(1, 2) + M(2, 1);
  } else {
    w = M(1, 0) - M(0, 1);
    x = M(0, 2) + M(2, 0);
    y = M(1, 2) + M(2, 1);
    z = 1 - (trace - 2 * M(2, 2));
  }
  Eigen::Vector4d q(w, x, y, z);
  const double canonical = w < 0 ? -1.0 : 1.0;
  return q * (canonical / q.norm());
}

Mat3 WheelCentres(const WheelGeometry& g, const Mat3& R_WB, const Vec3& p_WB) {
  Mat3 out;
  for (int i = 0; i < 3; ++i) out.row(i) = (p_WB + R_WB * g.p_BC[i]).transpose();
  return out;
}

WheelRows CalcWheelRows(const WheelGeometry& g, const Mat3& R_WB, const Vec3& p_WB,
                        const Vec9& normals) {
  WheelRows rows;
  for (int i = 0; i < 3; ++i) {
    const Vec3 a = R_WB * g.a_B[i];
    const Vec3 C = p_WB + R_WB * g.p_BC[i];
    Vec3 n = normals.segment<3>(3 * i);
    n = n / std::sqrt(n.dot(n));
    const Vec3 sn = n - n.dot(a) * a;
    const Vec3 c_hat = sn / std::sqrt(sn.dot(sn));
    Vec3 u = a.cross(n);
    u /= std::sqrt(u.dot(u));
    const Vec3 r_Cc = -g.radius[i] * c_hat;  // from the centre to the contact point
    const Vec3 r_c = C - p_WB + r_Cc;          // from the base origin to it
    // v_point = v_B + w_B x r + qd_wheel a x (point - C).
    rows.base.row(i) << r_c.cross(u).transpose(), u.transpose();
    rows.wheel_column[i] = u.dot(a.cross(r_Cc));
    rows.base.row(3 + i) << (C - p_WB).cross(n).transpose(), n.transpose();
    rows.wheel_column[3 + i] = 0.0;
  }
  return rows;
}

void Tick::Odometry(const Vec& q, const Vec& v, const Vec9& normals,
                    const std::optional<Vec3>& omega_world, bool gyro_source,
                    const Vec3& slip, Vec3& v_lin, Vec3& omega, Vec3& omega_c) const {
  const WheelRows J = CalcWheelRows(m_.geometry, Rot(q), Pos(q), normals);
  Vec6 rhs;
  for (int i = 0; i < 3; ++i) {
    rhs[i] = -(J.wheel_column[i] * v[m_.wheel_v[i]]) + slip[i];
    rhs[3 + i] = 0.0;  // the normal rows: no wheel term
  }
  const Vec6 twist = J.base.partialPivLu().solve(rhs);
  omega_c = twist.head<3>();
  if (gyro_source) {
    // Least squares by the normal equations (A is 6 x 3 and well conditioned).
    const Eigen::Matrix<double, 6, 3> A = J.base.rightCols<3>();
    const Mat3 AtA = A.transpose() * A;
    const Vec3 b = A.transpose() * (rhs - J.base.leftCols<3>() * *omega_world);
    v_lin = AtA.partialPivLu().solve(b);
    omega = *omega_world;
  } else {
    v_lin = twist.tail<3>();
    omega = twist.head<3>();
  }
}

}  // namespace dreamer::estimator
