// The terrain map's part of the estimator (dreamer_drake/estimator/terrain_map.py):
// the per-wheel normals from the map, the corner band at the ramp's foot, the
// terrain-aided position and its search, the level calibration's plane. Without a map
// none of this runs; the estimator's tick takes the map as an optional pointer.
#pragma once

#include <Eigen/Dense>

namespace dreamer::estimator {

using Vec2 = Eigen::Vector2d;
using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

// Which way a wheel crosses the ramp's foot (model/terrain.py).
constexpr int kLeaving = 1, kArriving = -1, kNeither = 0;
constexpr double kCornerMinSpeed = 0.01;  // m/s, model/terrain.py CORNER_MIN_SPEED

int CornerMotion(int was, double travel_x);

// The paper's boards as model/terrain.py's Terrain describes them: flat at z = 0 but for
// a ramp of angle `angle` (rad; 0: flat everywhere) rising along +x from x = foot_x,
// `length` along its slope, `width` across (centred on y = 0).
struct RampMap {
  double foot_x = 0.9, angle = 0.0, length = 1.2, width = 1.2;

  double Height(double x, double y) const;
  Vec3 Normal(double x, double y) const;
  // Terrain.wheel_normal with lead 0 and rolling_x 1 (a plain wheel of `radius`).
  Vec3 WheelNormal(double x, double y, double radius, bool leaving, bool arriving,
                   double corner_band, double sink) const;
  bool InCornerBand(double x, double y, double radius, double corner_band,
                    double sink) const;

 private:
  bool OnRampStrip(double x_lo, double x, double y) const;
  double FirstTouch(double radius, double sink) const;
  double LeavingTouch(double radius, double sink) const;
};

struct MapAidConfig {
  double corner_band = 0.0, wheel_deflection = 0.0, calibration_max_tilt_deg = 2.0;
  double terrain_position_step = 0.005, terrain_position_min_slope = 0.05;
  double terrain_position_max = 0.05, terrain_position_search = 0.0;
  double terrain_position_search_gate = 0.02;
};

class MapAid {
 public:
  MapAid(const RampMap& map, const MapAidConfig& config, const Vec3& radius)
      : map_(map), c_(config), radius_(radius) {}

  bool IsLevel(double x, double y) const;
  // The base orientation on the plane of the wheels' normals (9) with the heading of R.
  static Mat3 Orientation(const Mat3& R, const Eigen::Matrix<double, 9, 1>& normals);
  // centres: (3, 3), one wheel centre a row; motion: per wheel, CornerMotion's answer.
  Eigen::Matrix<double, 9, 1> Normals(const Mat3& centres, const Vec3& motion) const;
  Vec3 Corner(const Vec3& p_base, const Mat3& centres, const Vec3& omega, const Vec3& v_base,
              const Vec3& was) const;
  // Horizontal position correction (m) from the filter's base z axis.
  Vec2 PositionError(const Vec3& z, const Mat3& centres) const;

 private:
  Vec3 PlaneNormal(const Eigen::Matrix<double, 3, 2>& xy) const;
  Vec2 LimitedShift(const Vec2& d) const;
  Vec2 Search(const Eigen::Matrix<double, 3, 2>& xy, const Vec3& z, const Vec3& n0) const;

  RampMap map_;
  MapAidConfig c_;
  Vec3 radius_;
};

}  // namespace dreamer::estimator
