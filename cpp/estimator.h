// The estimator's tick (dreamer_drake/estimator/core.py, EstimatorCore._Step): sensor
// checks, start-up and calibration, the attitude filter, the odometry through the
// wheels' constraint rows, the accelerometer-aided velocity and, with a map
// (estimator_map.h), the map's normals and the terrain-aided position. The state is the
// reference's state vector (core.py's _Layout), read and written in place.
#pragma once

#include <Eigen/Dense>
#include <array>
#include <optional>
#include <string>
#include <vector>

#include "estimator_map.h"

namespace dreamer::estimator {

using Vec = Eigen::VectorXd;
using Vec9 = Eigen::Matrix<double, 9, 1>;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using Vec6 = Eigen::Matrix<double, 6, 1>;

constexpr double kGravity = 9.81;

// Offsets of the state vector's fields (core.py _Layout.FIELDS order).
struct Layout {
  int q, v, normals, bias, v_odo_prev, slip_time, vel_acc_bias, tilt_error_lp, acc_lp,
      acc_f, acc_bias, enc_q, enc_v, enc_since, imu_last, imu_repeat, init_count, init_acc,
      init_gyro, started, initialized, corner_motion, size;
};

// Offsets of the sensor bundle's blocks (robot/sensor_bundle.py).
struct BundleLayout {
  int encoder_positions, encoder_velocities, measured_torques, gyro, accelerometer;
};

// The wheels' kinematics on the control model: each wheel a revolute child of the
// floating base, its centre p_BC and axle a_B (unit) fixed in the base frame.
struct WheelGeometry {
  std::array<Vec3, 3> p_BC, a_B;
  Vec3 radius;
};

struct Model {
  Layout L{};
  BundleLayout B{};
  int nq = 0, nv = 0;
  int quat = 0, pos = 4, base_v = 0;  // q[quat..+4] (w, x, y, z), q[pos..+3]; v[base_v..+6]
  std::vector<int> enc_q, enc_v;      // per encoder joint: its q and v index
  Vec vlim;                            // per encoder joint: the velocity limit
  std::array<int, 3> wheels{}, wheel_motors{}, wheel_v{};  // encoder, motor, v index
  int q_thorax = 0, q_hip = 0, v_thorax = 0, v_hip = 0;
  WheelGeometry geometry;
};

struct Config {
  double dt = 1e-3;
  int init_samples = 200;
  bool init_from_accelerometer = true, calibrate_gyro_bias = true, calibrate_accel_bias = true;
  bool level_start = false;  // without a map: calibrate on level ground
  double yaw_bias_tau = 3.0, yaw_bias_max_rate = 0.05, yaw_bias_max_speed = 0.02;
  double wheel_deflection = 0.0, terrain_position_gain = 0.0, rolling_creep = 0.0;
  double velocity_fusion_gain = 0.0, velocity_fusion_bias_gain = 0.0;
  double velocity_fusion_gate = 0.05, velocity_fusion_max_slip = 0.3;
  double velocity_fusion_tilt_gate = 0.02;
  bool angular_velocity_gyro = true;  // "gyro" (true) or "constraints"
  int imu_frozen_ticks = 10;
  double gyro_max = 35.0, accel_min = 2.0, accel_max = 160.0;
  double encoder_margin = 3.0, encoder_floor = 2e-3, encoder_max_speed = 50.0;
  MapAidConfig map;
};

// EstimatorGains.ToVector() order.
struct Gains {
  double kp, ki, integral_gate, kp_startup, accel_compensation, accel_gate, accel_filter_tau;
};

// Fault kinds, config.py FAULT_KINDS order (bits of TickResult::active).
enum Fault : unsigned {
  kImuNonfinite = 1u << 0, kImuRange = 1u << 1, kImuFrozen = 1u << 2,
  kEncoderNonfinite = 1u << 3, kEncoderJump = 1u << 4, kEncoderVelocity = 1u << 5,
};

struct TickResult {
  unsigned active = 0;
  // Per encoder joint, for the encoder faults' messages.
  std::vector<bool> encoder_nonfinite, encoder_jump, encoder_velocity;
};

// The wheel rows of J_c (3 rolling, then 3 normal) in the base's 6 velocity columns
// (angular, then linear, world frame) and in each wheel's own joint column.
struct WheelRows {
  Mat6 base;          // rows x (wx, wy, wz, vx, vy, vz)
  Vec6 wheel_column;  // row i: its wheel joint's coefficient (0 for the normal rows)
};

Mat3 QuatToMatrix(const Eigen::Vector4d& q);
Eigen::Vector4d MatrixToQuat(const Mat3& R);  // Drake's RotationMatrix::ToQuaternion
Mat3 WheelCentres(const WheelGeometry& g, const Mat3& R_WB, const Vec3& p_WB);
WheelRows CalcWheelRows(const WheelGeometry& g, const Mat3& R_WB, const Vec3& p_WB,
                        const Vec9& normals);

class Tick {
 public:
  Tick(Model model, Config config, std::optional<RampMap> map);
  // One tick on the state s (updated in place). Throws std::runtime_error on a
  // non-finite intermediate the reference would raise on (a singular solve).
  TickResult operator()(Eigen::Ref<Vec> s, const Eigen::Ref<const Vec>& bundle,
                        const Gains& gains, const Eigen::Vector4d& pose) const;
  const Model& model() const { return m_; }

 private:
  bool CheckImu(Eigen::Ref<Vec> s, const Vec3& gyro, const Vec3& acc, TickResult& r) const;
  Eigen::Array<bool, Eigen::Dynamic, 1> CheckEncoders(Eigen::Ref<Vec> s, const Vec& q_in,
                                                      const Vec& v_in, bool check_jumps,
                                                      TickResult& r) const;
  // (v_lin, omega, omega of the constraints) from J_c v = s.
  void Odometry(const Vec& q, const Vec& v, const Vec9& normals,
                const std::optional<Vec3>& omega_world, bool gyro_source, const Vec3& slip,
                Vec3& v_lin, Vec3& omega, Vec3& omega_c) const;
  Vec9 Normals(const Vec& q, const Mat3* centres, const Vec3& motion) const;
  Mat3 Rot(const Vec& q) const;
  Vec3 Pos(const Vec& q) const { return q.segment<3>(m_.pos); }

  Model m_;
  Config c_;
  std::optional<MapAid> map_;
};

}  // namespace dreamer::estimator
