#include "estimator_map.h"

#include <cmath>
#include <limits>

namespace dreamer::estimator {

int CornerMotion(int was, double travel_x) {
  if (travel_x < -kCornerMinSpeed) return kLeaving;
  if (travel_x > kCornerMinSpeed) return kArriving;
  return was;
}

namespace {
Vec3 Board() { return Vec3(0.0, 0.0, 1.0); }
}  // namespace

bool RampMap::OnRampStrip(double x_lo, double x, double y) const {
  const double x_top = foot_x + length * std::cos(angle);
  return angle > 0 && x_lo <= x && x <= x_top && std::abs(y) <= 0.5 * width;
}

double RampMap::Height(double x, double y) const {
  return OnRampStrip(foot_x, x, y) ? (x - foot_x) * std::tan(angle) : 0.0;
}

Vec3 RampMap::Normal(double x, double y) const {
  return OnRampStrip(foot_x, x, y) ? Vec3(-std::sin(angle), 0.0, std::cos(angle)) : Board();
}

double RampMap::FirstTouch(double radius, double sink) const {
  // A plain wheel (lead 0, rolling_x 1): Terrain._first_touch.
  return foot_x + ((radius - sink) * std::cos(angle) - radius) / std::sin(angle);
}

double RampMap::LeavingTouch(double radius, double sink) const {
  return FirstTouch(radius, 0.0) + sink / std::sin(angle);
}

Vec3 RampMap::WheelNormal(double x, double y, double radius, bool leaving, bool arriving,
                          double corner_band, double sink) const {
  if (angle > 0 && std::abs(y) <= 0.5 * width) {
    const Vec3 ramp(-std::sin(angle), 0.0, std::cos(angle));
    const double start = FirstTouch(radius, sink);
    const double x_top = foot_x + length * std::cos(angle);
    if (arriving && corner_band > 0 && start - corner_band <= x && x < start) return ramp;
    if (start <= x && x <= x_top) {
      if (leaving && corner_band > 0 && x < LeavingTouch(radius, sink) + corner_band)
        return Board();
      return ramp;
    }
  }
  return Normal(x, y);
}

bool RampMap::InCornerBand(double x, double y, double radius, double corner_band,
                           double sink) const {
  if (angle <= 0 || std::abs(y) > 0.5 * width || corner_band <= 0) return false;
  return FirstTouch(radius, sink) - corner_band <= x &&
         x < LeavingTouch(radius, sink) + corner_band;
}

bool MapAid::IsLevel(double x, double y) const {
  const Vec3 n = map_.Normal(x, y);
  const double tilt = std::acos(std::min(1.0, std::abs(n.z()) / n.norm())) * (180.0 / M_PI);
  return tilt <= c_.calibration_max_tilt_deg;
}

Mat3 MapAid::Orientation(const Mat3& R, const Eigen::Matrix<double, 9, 1>& normals) {
  Vec3 n = (normals.segment<3>(0) + normals.segment<3>(3) + normals.segment<3>(6)) / 3.0;
  n /= n.norm();
  Vec3 x = R.col(0);
  x = x - x.dot(n) * n;
  x /= x.norm();
  Mat3 out;
  out << x, n.cross(x), n;
  return out;
}

Eigen::Matrix<double, 9, 1> MapAid::Normals(const Mat3& centres, const Vec3& motion) const {
  Eigen::Matrix<double, 9, 1> out;
  for (int i = 0; i < 3; ++i) {
    const int crossing = static_cast<int>(std::nearbyint(motion[i]));
    const Vec3 n = map_.WheelNormal(centres(i, 0), centres(i, 1), radius_[i],
                                    crossing == kLeaving, crossing == kArriving,
                                    c_.corner_band, c_.wheel_deflection);
    out.segment<3>(3 * i) = n / n.norm();
  }
  return out;
}

Vec3 MapAid::Corner(const Vec3& p_base, const Mat3& centres, const Vec3& omega,
                    const Vec3& v_base, const Vec3& was) const {
  Vec3 out;
  for (int i = 0; i < 3; ++i) {
    const Vec3 c = centres.row(i).transpose();
    const bool inside = map_.InCornerBand(c.x(), c.y(), radius_[i], c_.corner_band,
                                          c_.wheel_deflection);
    const int held = inside ? static_cast<int>(std::nearbyint(was[i])) : kNeither;
    const double travel = v_base.x() + omega.cross(c - p_base).x();
    out[i] = CornerMotion(held, travel);
  }
  return out;
}

Vec3 MapAid::PlaneNormal(const Eigen::Matrix<double, 3, 2>& xy) const {
  Mat3 P;
  for (int i = 0; i < 3; ++i) {
    const double x = xy(i, 0), y = xy(i, 1);
    const double nz = map_.Normal(x, y).z();
    P.row(i) << x, y, map_.Height(x, y) + radius_[i] / nz;
  }
  Vec3 n = (P.row(1) - P.row(0)).transpose().cross((P.row(2) - P.row(0)).transpose());
  n = n / n.norm();
  return n.z() > 0 ? n : Vec3(-n);
}

Vec2 MapAid::LimitedShift(const Vec2& d) const {
  const double norm = d.norm();
  return norm > c_.terrain_position_max ? Vec2(d * (c_.terrain_position_max / norm)) : d;
}

Vec2 MapAid::PositionError(const Vec3& z, const Mat3& centres) const {
  const Eigen::Matrix<double, 3, 2> xy = centres.leftCols<2>();
  const Vec3 n0 = PlaneNormal(xy);
  const double h = c_.terrain_position_step;
  Eigen::Matrix2d D;
  for (int k = 0; k < 2; ++k) {
    Eigen::Matrix<double, 3, 2> shifted = xy;
    shifted.col(k).array() += h;
    D.col(k) = (PlaneNormal(shifted) - n0).head<2>() / h;
  }
  if (D.norm() < c_.terrain_position_min_slope) return Search(xy, z, n0);
  const Vec2 r = (z - n0).head<2>();
  // numpy.linalg.lstsq with rcond 1e-3: singular values under 1e-3 of the largest
  // are dropped.
  Eigen::JacobiSVD<Eigen::Matrix2d> svd(D, Eigen::ComputeFullU | Eigen::ComputeFullV);
  const Vec2 sv = svd.singularValues();
  Vec2 y = svd.matrixU().transpose() * r;
  for (int k = 0; k < 2; ++k) y[k] = sv[k] > 1e-3 * sv[0] ? y[k] / sv[k] : 0.0;
  return LimitedShift(svd.matrixV() * y);
}

Vec2 MapAid::Search(const Eigen::Matrix<double, 3, 2>& xy, const Vec3& z,
                    const Vec3& n0) const {
  const double gate = c_.terrain_position_search_gate;
  if (c_.terrain_position_search <= 0 || (z - n0).head<2>().norm() <= gate)
    return Vec2::Zero();
  const double step = 2.0 * c_.terrain_position_step;
  const int k = std::max(1, static_cast<int>(std::ceil(c_.terrain_position_search / step)));
  Vec2 best = Vec2::Zero();
  double best_fit = std::numeric_limits<double>::infinity();
  for (int axis = 0; axis < 2; ++axis) {
    for (int j = -k; j <= k; ++j) {
      if (j == 0) continue;
      Vec2 d = Vec2::Zero();
      d[axis] = j * step;
      Eigen::Matrix<double, 3, 2> shifted = xy;
      shifted.rowwise() += d.transpose();
      const double fit = (z - PlaneNormal(shifted)).head<2>().norm();
      // The nearer of two equal fits (a tilt seen at both ends of a ramp).
      if (fit < best_fit - 1e-9 ||
          (std::abs(fit - best_fit) <= 1e-9 && std::abs(j) * step < best.norm())) {
        best = d;
        best_fit = fit;
      }
    }
  }
  return best_fit > 0.5 * gate ? Vec2::Zero() : LimitedShift(best);
}

}  // namespace dreamer::estimator
