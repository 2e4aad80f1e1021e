// Python bindings of the estimator's tick (dreamer_drake._core.EstimatorTick), built
// by dreamer_drake/estimator/compiled.py from an EstimatorCore.
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <stdexcept>
#include <string>
#include <vector>

#include "estimator.h"

namespace nb = nanobind;
using namespace nb::literals;
namespace est = dreamer::estimator;

namespace {

double Get(const nb::dict& d, const char* key) {
  if (!d.contains(key)) throw nb::key_error(key);
  return nb::cast<double>(d[key]);
}

est::Config MakeConfig(const nb::dict& d) {
  est::Config c;
  c.dt = Get(d, "period");
  c.init_samples = static_cast<int>(Get(d, "init_samples"));
  c.init_from_accelerometer = Get(d, "init_from_accelerometer") != 0;
  c.calibrate_gyro_bias = Get(d, "calibrate_gyro_bias") != 0;
  c.calibrate_accel_bias = Get(d, "calibrate_accel_bias") != 0;
  c.level_start = Get(d, "level_start") != 0;
  c.yaw_bias_tau = Get(d, "yaw_bias_tau");
  c.yaw_bias_max_rate = Get(d, "yaw_bias_max_rate");
  c.yaw_bias_max_speed = Get(d, "yaw_bias_max_speed");
  c.wheel_deflection = Get(d, "wheel_deflection");
  c.terrain_position_gain = Get(d, "terrain_position_gain");
  c.rolling_creep = Get(d, "rolling_creep");
  c.velocity_fusion_gain = Get(d, "velocity_fusion_gain");
  c.velocity_fusion_bias_gain = Get(d, "velocity_fusion_bias_gain");
  c.velocity_fusion_gate = Get(d, "velocity_fusion_gate");
  c.velocity_fusion_max_slip = Get(d, "velocity_fusion_max_slip");
  c.velocity_fusion_tilt_gate = Get(d, "velocity_fusion_tilt_gate");
  c.angular_velocity_gyro = Get(d, "angular_velocity_gyro") != 0;
  c.imu_frozen_ticks = static_cast<int>(Get(d, "imu_frozen_ticks"));
  c.gyro_max = Get(d, "gyro_max");
  c.accel_min = Get(d, "accel_min");
  c.accel_max = Get(d, "accel_max");
  c.encoder_margin = Get(d, "encoder_margin");
  c.encoder_floor = Get(d, "encoder_floor");
  c.encoder_max_speed = Get(d, "encoder_max_speed");
  c.map.corner_band = Get(d, "corner_band");
  c.map.wheel_deflection = c.wheel_deflection;
  c.map.calibration_max_tilt_deg = Get(d, "calibration_max_tilt_deg");
  c.map.terrain_position_step = Get(d, "terrain_position_step");
  c.map.terrain_position_min_slope = Get(d, "terrain_position_min_slope");
  c.map.terrain_position_max = Get(d, "terrain_position_max");
  c.map.terrain_position_search = Get(d, "terrain_position_search");
  c.map.terrain_position_search_gate = Get(d, "terrain_position_search_gate");
  return c;
}

template <int N>
std::array<int, N> Ints(const std::vector<int>& x, const char* what) {
  if (static_cast<int>(x.size()) != N) throw nb::value_error(what);
  std::array<int, N> out;
  for (int i = 0; i < N; ++i) out[i] = x[i];
  return out;
}

est::Model MakeModel(const std::vector<int>& layout, const std::vector<int>& bundle,
                     const nb::dict& idx, const Eigen::Matrix3d& p_BC,
                     const Eigen::Matrix3d& a_B, const Eigen::Vector3d& radius,
                     const Eigen::VectorXd& vlim) {
  est::Model m;
  if (layout.size() != 23) throw nb::value_error("layout: 22 field offsets and the size");
  int* L = &m.L.q;
  for (int i = 0; i < 23; ++i) L[i] = layout[i];
  if (bundle.size() != 5) throw nb::value_error("bundle layout: 5 block offsets");
  m.B = {bundle[0], bundle[1], bundle[2], bundle[3], bundle[4]};
  auto I = [&](const char* key) { return static_cast<int>(Get(idx, key)); };
  m.nq = I("nq");
  m.nv = I("nv");
  m.quat = I("quat");
  m.pos = I("pos");
  m.base_v = I("base_v");
  m.q_thorax = I("q_thorax");
  m.q_hip = I("q_hip");
  m.v_thorax = I("v_thorax");
  m.v_hip = I("v_hip");
  m.enc_q = nb::cast<std::vector<int>>(idx["enc_q"]);
  m.enc_v = nb::cast<std::vector<int>>(idx["enc_v"]);
  m.wheels = Ints<3>(nb::cast<std::vector<int>>(idx["wheels"]), "wheels: 3");
  m.wheel_motors = Ints<3>(nb::cast<std::vector<int>>(idx["wheel_motors"]), "wheel_motors: 3");
  m.wheel_v = Ints<3>(nb::cast<std::vector<int>>(idx["wheel_v"]), "wheel_v: 3");
  m.vlim = vlim;
  for (int i = 0; i < 3; ++i) {
    m.geometry.p_BC[i] = p_BC.row(i).transpose();
    m.geometry.a_B[i] = a_B.row(i).transpose();
  }
  m.geometry.radius = radius;
  return m;
}

}  // namespace

void BindEstimator(nb::module_& m) {
  // An EstimatorCore lives as long as its Drake system, which pydrake may keep alive
  // past the interpreter's finalization: not a reference-counting error.
  nb::set_leak_warnings(false);
  nb::class_<est::Tick>(m, "EstimatorTick",
                        "The estimator's tick (EstimatorCore's compiled backend).")
      .def(
          "__init__",
          [](est::Tick* self, const std::vector<int>& layout, const std::vector<int>& bundle,
             const nb::dict& indices, const Eigen::Matrix3d& p_BC, const Eigen::Matrix3d& a_B,
             const Eigen::Vector3d& radius, const Eigen::VectorXd& vlim,
             const nb::dict& config, std::optional<Eigen::Vector4d> ramp) {
            std::optional<est::RampMap> map;
            if (ramp) map = est::RampMap{(*ramp)[0], (*ramp)[1], (*ramp)[2], (*ramp)[3]};
            new (self) est::Tick(MakeModel(layout, bundle, indices, p_BC, a_B, radius, vlim),
                                 MakeConfig(config), map);
          },
          "layout"_a, "bundle_layout"_a, "indices"_a, "p_BC"_a, "a_B"_a, "radius"_a,
          "velocity_limits"_a, "config"_a, "ramp"_a.none(),
          "layout: the state's field offsets (core._Layout.FIELDS order) and its size; "
          "bundle_layout: the offsets of encoder positions, velocities, measured torques, "
          "gyro, accelerometer; p_BC, a_B: the wheel centres and axles in the base frame "
          "(rows); ramp: None (no map) or (foot_x, angle, length, width) of the boards.")
      .def(
          "__call__",
          [](const est::Tick& tick, const Eigen::VectorXd& s, const Eigen::VectorXd& bundle,
             const Eigen::VectorXd& gains, const Eigen::Vector4d& pose) {
            if (s.size() != tick.model().L.size) throw nb::value_error("state size");
            if (gains.size() != 7) throw nb::value_error("gains: 7 values");
            const est::Gains g{gains[0], gains[1], gains[2], gains[3],
                               gains[4], gains[5], gains[6]};
            Eigen::VectorXd out = s;
            const est::TickResult r = tick(out, bundle, g, pose);
            nb::object masks = nb::none();
            if (r.active & (est::kEncoderNonfinite | est::kEncoderJump | est::kEncoderVelocity))
              masks = nb::make_tuple(r.encoder_nonfinite, r.encoder_jump, r.encoder_velocity);
            return nb::make_tuple(std::move(out), r.active, masks);
          },
          "s"_a, "bundle"_a, "gains"_a, "pose"_a,
          "(next state, fault bits in FAULT_KINDS order, None or the per-joint masks of "
          "the encoder faults (nonfinite, jump, velocity)).")
      .def_static(
          "wheel_rows",
          [](const Eigen::Matrix3d& p_BC, const Eigen::Matrix3d& a_B, const Eigen::Vector3d& radius,
             const Eigen::Vector4d& quat, const Eigen::Vector3d& p_WB,
             const Eigen::Matrix<double, 9, 1>& normals) {
            est::WheelGeometry g;
            for (int i = 0; i < 3; ++i) {
              g.p_BC[i] = p_BC.row(i).transpose();
              g.a_B[i] = a_B.row(i).transpose();
            }
            g.radius = radius;
            const Eigen::Matrix3d R = est::QuatToMatrix(quat);
            const est::WheelRows rows = est::CalcWheelRows(g, R, p_WB, normals);
            return nb::make_tuple(Eigen::MatrixXd(rows.base), Eigen::VectorXd(rows.wheel_column),
                                  Eigen::MatrixXd(est::WheelCentres(g, R, p_WB)));
          },
          "p_BC"_a, "a_B"_a, "radius"_a, "quat"_a, "p_WB"_a, "normals"_a,
          "(the wheel rows' base columns (6, 6), their wheel-joint coefficients (6), the "
          "wheel centres (3, 3)) at the base pose (quat, p_WB): the kinematics the tick uses.");
}
