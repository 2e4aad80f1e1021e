// The estimator's tick (dreamer_drake/estimator/core.py EstimatorCore._Step and the
// step modules it calls: checks, calibration, attitude, fusion).
#include "estimator.h"

#include <cmath>
#include <stdexcept>

namespace dreamer::estimator {

namespace {

using Vec4 = Eigen::Vector4d;

Vec4 QuatMultiply(const Vec4& a, const Vec4& b) {
  const double w1 = a[0], x1 = a[1], y1 = a[2], z1 = a[3];
  const double w2 = b[0], x2 = b[1], y2 = b[2], z2 = b[3];
  return Vec4(w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
              w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2);
}

// Unit quaternion of the rotation w dt (body frame).
Vec4 QuatExp(const Vec3& w, double dt) {
  const double angle = std::sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]) * dt;
  if (angle < 1e-12) return Vec4(1.0, 0.5 * w[0] * dt, 0.5 * w[1] * dt, 0.5 * w[2] * dt);
  const double s = std::sin(0.5 * angle) / (angle / dt);
  return Vec4(std::cos(0.5 * angle), s * w[0], s * w[1], s * w[2]);
}

Vec4 DeadReckon(const Vec4& quat, const Vec3& omega_body, double dt) {
  const Vec4 q = QuatMultiply(quat, QuatExp(omega_body, dt));
  return q / q.norm();
}

Vec4 HeadingQuat(double yaw) {
  return Vec4(std::cos(0.5 * yaw), 0.0, 0.0, std::sin(0.5 * yaw));
}

// Drake's RollPitchYaw(roll, pitch, yaw).ToQuaternion().
Vec4 RollPitchYawQuat(double roll, double pitch, double yaw) {
  const double c0 = std::cos(roll / 2), s0 = std::sin(roll / 2);
  const double c1 = std::cos(pitch / 2), s1 = std::sin(pitch / 2);
  const double c2 = std::cos(yaw / 2), s2 = std::sin(yaw / 2);
  const double c1_c2 = c1 * c2, s1_s2 = s1 * s2, c1_s2 = c1 * s2, s1_c2 = s1 * c2;
  return Vec4(c0 * c1_c2 + s0 * s1_s2, s0 * c1_c2 - c0 * s1_s2, c0 * s1_c2 + s0 * c1_s2,
              c0 * c1_s2 - s0 * s1_c2);
}

template <int N>
Eigen::Matrix<double, N, 1> Seg(const Eigen::Ref<Vec>& s, int start) {
  return s.segment<N>(start);
}

}  // namespace

Tick::Tick(Model model, Config config, std::optional<RampMap> map)
    : m_(std::move(model)), c_(config) {
  if (map) map_.emplace(*map, c_.map, m_.geometry.radius);
  const int n_enc = static_cast<int>(m_.enc_q.size());
  if (static_cast<int>(m_.enc_v.size()) != n_enc || m_.vlim.size() != n_enc)
    throw std::invalid_argument("estimator model: encoder index lists differ in length");
}

Mat3 Tick::Rot(const Vec& q) const { return QuatToMatrix(q.segment<4>(m_.quat)); }

Vec9 Tick::Normals(const Vec& q, const Mat3* centres, const Vec3& motion) const {
  if (!map_) {
    const Vec3 z = Rot(q).col(2);
    Vec9 out;
    out << z, z, z;
    return out;
  }
  const Mat3 c = centres ? *centres : WheelCentres(m_.geometry, Rot(q), Pos(q));
  return map_->Normals(c, motion);
}

bool Tick::CheckImu(Eigen::Ref<Vec> s, const Vec3& gyro, const Vec3& acc,
                    TickResult& r) const {
  const Layout& L = m_.L;
  Eigen::Matrix<double, 6, 1> sample;
  sample << gyro, acc;
  const bool same = (sample.array() == s.segment<6>(L.imu_last).array()).all();
  s[L.imu_repeat] = same ? s[L.imu_repeat] + 1 : 0.0;
  s.segment<6>(L.imu_last) = sample;
  if (!sample.allFinite()) {
    r.active |= kImuNonfinite;
    return false;
  }
  const double a = acc.norm();
  if (gyro.norm() > c_.gyro_max || !(c_.accel_min <= a && a <= c_.accel_max)) {
    r.active |= kImuRange;
    return false;
  }
  if (c_.imu_frozen_ticks > 0 && s[L.imu_repeat] > c_.imu_frozen_ticks) {
    r.active |= kImuFrozen;
    return false;
  }
  return true;
}

Eigen::Array<bool, Eigen::Dynamic, 1> Tick::CheckEncoders(Eigen::Ref<Vec> s, const Vec& q_in,
                                                          const Vec& v_in, bool check_jumps,
                                                          TickResult& r) const {
  const Layout& L = m_.L;
  const int n = static_cast<int>(q_in.size());
  Eigen::Array<bool, Eigen::Dynamic, 1> ok(n);
  r.encoder_nonfinite.assign(n, false);
  r.encoder_jump.assign(n, false);
  r.encoder_velocity.assign(n, false);
  for (int i = 0; i < n; ++i) {
    const double q_good = s[L.enc_q + i], v_good = s[L.enc_v + i], since = s[L.enc_since + i];
    const bool finite = std::isfinite(q_in[i]) && std::isfinite(v_in[i]);
    const double v_max = std::max(c_.encoder_margin * m_.vlim[i] + c_.encoder_floor / c_.dt,
                                  c_.encoder_max_speed);
    bool fast = finite && !(std::abs(v_in[i]) <= v_max);
    // The joint may have moved at its rated speed or at the speed reported (now or at
    // its last good sample), with the margin.
    const double speed = std::max(m_.vlim[i], std::max(fast ? 0.0 : std::abs(v_in[i]),
                                                       std::abs(v_good)));
    const double jump_limit =
        c_.encoder_margin * speed * c_.dt * (1.0 + since) + c_.encoder_floor;
    const bool jump = check_jumps && finite && !(std::abs(q_in[i] - q_good) <= jump_limit);
    fast = fast && !jump;
    ok[i] = finite && !jump && !fast;
    r.encoder_nonfinite[i] = !finite;
    r.encoder_jump[i] = jump;
    r.encoder_velocity[i] = fast;
    if (!finite) r.active |= kEncoderNonfinite;
    if (jump) r.active |= kEncoderJump;
    if (fast) r.active |= kEncoderVelocity;
    s[L.enc_q + i] = ok[i] ? q_in[i] : q_good;
    s[L.enc_v + i] = ok[i] ? v_in[i] : v_good;
    s[L.enc_since + i] = ok[i] ? 0.0 : since + 1.0;
  }
  return ok;
}

TickResult Tick::operator()(Eigen::Ref<Vec> s, const Eigen::Ref<const Vec>& bundle,
                            const Gains& gains, const Eigen::Vector4d& pose) const {
  const Layout& L = m_.L;
  const BundleLayout& B = m_.B;
  const double dt = c_.dt;
  const int n_enc = static_cast<int>(m_.enc_q.size());
  TickResult r;

  // Checks.
  const Vec3 gyro = bundle.segment<3>(B.gyro);
  Vec3 acc = bundle.segment<3>(B.accelerometer);
  const bool imu_ok = CheckImu(s, gyro, acc, r);
  acc = acc - Seg<3>(s, L.acc_bias);  // zero until calibrated
  const auto enc_ok = CheckEncoders(s, bundle.segment(B.encoder_positions, n_enc),
                                    bundle.segment(B.encoder_velocities, n_enc),
                                    s[L.initialized] > 0.5, r);
  bool wheels_ok = true;
  for (int w : m_.wheels) wheels_ok = wheels_ok && enc_ok[w];
  Vec3 slip = Vec3::Zero();
  if (c_.rolling_creep != 0) {
    for (int i = 0; i < 3; ++i) {
      double tau = bundle[B.measured_torques + m_.wheel_motors[i]];
      if (!std::isfinite(tau)) tau = 0.0;
      slip[i] = -c_.rolling_creep * tau / m_.geometry.radius[i];
    }
  }
  Vec q = s.segment(L.q, m_.nq);
  Vec v = s.segment(L.v, m_.nv);
  for (int i = 0; i < n_enc; ++i) {
    q[m_.enc_q[i]] = s[L.enc_q + i];
    v[m_.enc_v[i]] = s[L.enc_v + i];
  }
  q[m_.q_thorax] = q[m_.q_hip];  // the wire
  v[m_.v_thorax] = v[m_.v_hip];
  const double x0 = pose[0], y0 = pose[1], z0 = pose[2], yaw0 = pose[3];
  const bool map_tilt = s[L.initialized] < 0.5 && c_.calibrate_accel_bias &&
                        (map_ ? map_->IsLevel(x0, y0) : c_.level_start);
  const bool gated = imu_ok && std::abs(acc.norm() - kGravity) <= gains.accel_gate;

  // Start-up: the first pose.
  if (s[L.started] < 0.5) {
    if (!gated) {
      q.segment<4>(m_.quat) = HeadingQuat(yaw0);
      q.segment<3>(m_.pos) << x0, y0, z0;
      v.segment<6>(m_.base_v).setZero();
      s.segment(L.q, m_.nq) = q;
      s.segment(L.v, m_.nv) = v;
      s.segment<9>(L.normals) = Normals(q, nullptr, Vec3::Zero());
      return r;
    }
    q.segment<3>(m_.pos) << x0, y0, z0 - c_.wheel_deflection;
    if (map_tilt) {
      q.segment<4>(m_.quat) = HeadingQuat(yaw0);
      q.segment<4>(m_.quat) =
          MatrixToQuat(MapAid::Orientation(Rot(q), Normals(q, nullptr, Vec3::Zero())));
    } else {
      double roll = 0.0, pitch = 0.0;
      if (c_.init_from_accelerometer) {
        roll = std::atan2(acc[1], acc[2]);
        pitch = std::atan2(-acc[0], std::hypot(acc[1], acc[2]));
      }
      q.segment<4>(m_.quat) = RollPitchYawQuat(roll, pitch, yaw0);
    }
    s.segment<3>(L.acc_f) = acc;
    s[L.started] = 1.0;
    s.segment<9>(L.normals) = Normals(q, nullptr, Vec3::Zero());
  }
  const bool startup = s[L.initialized] < 0.5;
  double kp = gains.kp, ki = gains.ki;
  if (startup) {
    ki = 0.0;
    if (map_tilt)
      kp = 0.0;
    else if (c_.init_from_accelerometer)
      kp = std::max(kp, gains.kp_startup);
  }

  // Attitude (Mahony).
  double tilt_error = 0.0;
  Mat3 R = Rot(q);
  std::optional<Vec3> omega_world;
  if (imu_ok) {
    const Vec3 w = gyro - Seg<3>(s, L.bias);
    const double alpha = dt / (gains.accel_filter_tau + dt);
    const Vec3 f0 = Seg<3>(s, L.acc_f);
    Vec3 f = f0 - dt * w.cross(f0);
    f = f + alpha * (acc - f);
    s.segment<3>(L.acc_f) = f;
    const Vec3 a_ref = Vec3(0.0, 0.0, kGravity) + gains.accel_compensation * Seg<3>(s, L.acc_lp);
    const double a_ref_norm = a_ref.norm();
    Vec3 w_c = w;
    if (std::abs(f.norm() - a_ref_norm) <= gains.accel_gate) {
      const Vec3 e = f.cross(R.transpose() * a_ref) / (a_ref_norm * a_ref_norm);
      w_c += kp * e;
      tilt_error = e.norm();
      if (tilt_error < gains.integral_gate) s.segment<3>(L.bias) -= ki * e * dt;
    }
    Vec4 quat = QuatMultiply(q.segment<4>(m_.quat), QuatExp(w_c, dt));
    quat /= quat.norm();
    q.segment<4>(m_.quat) = quat;
    R = QuatToMatrix(quat);
    omega_world = R * w;
  }

  // Calibration over the start-up window.
  const Vec9 normals_last = s.segment<9>(L.normals);
  if (startup && wheels_ok) {
    Vec3 v_lin, omega, omega_c;
    Odometry(q, v, normals_last, std::nullopt, false, slip, v_lin, omega, omega_c);
    if (gated) {
      s[L.init_count] += 1;
      s.segment<3>(L.init_acc) += acc;
      s.segment<3>(L.init_gyro) += gyro - R.transpose() * omega_c;
    }
    const double n = s[L.init_count];
    if (n >= c_.init_samples) {
      const Vec3 init_acc = Seg<3>(s, L.init_acc);
      Vec3 g_dir = init_acc / init_acc.norm();
      if (map_tilt) {
        R = MapAid::Orientation(Rot(q), normals_last);
        q.segment<4>(m_.quat) = MatrixToQuat(R);
        const Vec3 g_ref = R.transpose() * Vec3(0.0, 0.0, kGravity);
        s.segment<3>(L.acc_bias) = init_acc / n - g_ref;
        s.segment<3>(L.acc_f) = g_ref;
        g_dir = g_ref / kGravity;
      }
      const Vec3 mean = Seg<3>(s, L.init_gyro) / n;
      s.segment<3>(L.bias) =
          c_.calibrate_gyro_bias ? Vec3(mean.dot(g_dir) * g_dir) : Vec3::Zero();
      s[L.initialized] = 1.0;
    }
  }

  // Odometry, fusion, position.
  bool have_centres = false;
  Mat3 centres;
  if (wheels_ok) {
    const bool gyro_source = c_.angular_velocity_gyro && imu_ok;
    Vec3 v_lin, omega, omega_c;
    Odometry(q, v, normals_last, omega_world, gyro_source, slip, v_lin, omega, omega_c);
    if (imu_ok && !startup && c_.yaw_bias_tau > 0 && omega_c.norm() < c_.yaw_bias_max_rate &&
        v_lin.norm() < c_.yaw_bias_max_speed) {
      const Vec3 up = R.row(2).transpose();
      const double rr = (gyro - R.transpose() * omega_c - Seg<3>(s, L.bias)).dot(up);
      s.segment<3>(L.bias) += (dt / c_.yaw_bias_tau) * rr * up;
    }
    if (!imu_ok)
      q.segment<4>(m_.quat) = DeadReckon(q.segment<4>(m_.quat), R.transpose() * omega, dt);
    if (!gyro_source) omega_world = omega;
    v.segment<3>(m_.base_v) = *omega_world;
    const bool was_slipping = s[L.slip_time] > 0.0;
    s[L.tilt_error_lp] += (dt / 0.5) * (tilt_error - s[L.tilt_error_lp]);
    Vec3 v_hat = v_lin;
    std::optional<Vec3> a_imu;
    if (imu_ok && !startup && c_.velocity_fusion_gain > 0 &&
        s[L.tilt_error_lp] < c_.velocity_fusion_tilt_gate) {
      // The accelerometer-aided velocity.
      const Vec3 a = R * (acc - Seg<3>(s, L.vel_acc_bias)) - Vec3(0.0, 0.0, kGravity);
      a_imu = a;
      const Vec3 v_pred = Seg<3>(s, L.v + m_.base_v + 3) + dt * a;
      const Vec3 rv = v_lin - v_pred;
      if (rv.norm() <= c_.velocity_fusion_gate) {
        s[L.slip_time] = 0.0;
        s.segment<3>(L.vel_acc_bias) -=
            (dt * c_.velocity_fusion_bias_gain) * (R.transpose() * rv);
        v_hat = v_pred + (dt * c_.velocity_fusion_gain) * rv;
      } else {
        s[L.slip_time] += dt;
        if (s[L.slip_time] > c_.velocity_fusion_max_slip) {
          s[L.slip_time] = 0.0;
          v_hat = v_lin;
        } else {
          v_hat = v_pred;  // the odometry rejected: the accelerometer alone
        }
      }
    } else {
      s[L.slip_time] = 0.0;
    }
    v.segment<3>(m_.base_v + 3) = v_hat;
    q.segment<3>(m_.pos) = q.segment<3>(m_.pos) + v_hat * dt;
    Vec3 a_raw;
    if (a_imu && (was_slipping || s[L.slip_time] > 0.0))
      a_raw = *a_imu;
    else
      a_raw = (v_lin - Seg<3>(s, L.v_odo_prev)) / dt;
    s.segment<3>(L.v_odo_prev) = v_lin;
    if (startup && gated) s.segment<3>(L.init_acc) -= R.transpose() * a_raw;
    const double alpha = dt / (gains.accel_filter_tau + dt);
    s.segment<3>(L.acc_lp) += alpha * (a_raw - Seg<3>(s, L.acc_lp));
    if (c_.terrain_position_gain > 0 && imu_ok && !startup && map_) {
      centres = WheelCentres(m_.geometry, Rot(q), Pos(q));
      have_centres = true;
      const Vec2 shift =
          dt * c_.terrain_position_gain * map_->PositionError(Rot(q).col(2), centres);
      q.segment<2>(m_.pos) += shift;
      centres.leftCols<2>().rowwise() += shift.transpose();
    }
  } else if (omega_world) {
    v.segment<3>(m_.base_v) = *omega_world;  // linear part: the last good one, p held
  }
  s.segment(L.q, m_.nq) = q;
  s.segment(L.v, m_.nv) = v;
  if (c_.map.corner_band > 0 && map_) {
    if (!have_centres) {
      centres = WheelCentres(m_.geometry, Rot(q), Pos(q));
      have_centres = true;
    }
    s.segment<3>(L.corner_motion) =
        map_->Corner(Pos(q), centres, v.segment<3>(m_.base_v), v.segment<3>(m_.base_v + 3),
                     Seg<3>(s, L.corner_motion));
  }
  s.segment<9>(L.normals) =
      Normals(q, have_centres ? &centres : nullptr, Seg<3>(s, L.corner_motion));
  return r;
}

}  // namespace dreamer::estimator
