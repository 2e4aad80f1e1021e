// Python bindings of the compiled whole-body control core (dreamer_drake._core).
// Array arguments are numpy float64 arrays (C order maps without a copy).
#include <nanobind/eigen/dense.h>
#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/optional.h>
#include <nanobind/stl/tuple.h>
#include <nanobind/stl/vector.h>

#include <optional>

#include "constrained_dynamics.h"
#include "hierarchy.h"
#include "tick_finish.h"
#include "wheel_contact.h"

namespace nb = nanobind;
using namespace nb::literals;

void BindEstimator(nb::module_& m);  // estimator_bindings.cpp
using dreamer::Mat;
using dreamer::MatRef;
using dreamer::Vec;
using dreamer::VecRef;

namespace {

// A numpy array that takes over an Eigen object's storage: ~2.5 us cheaper per array
// than the Eigen type caster's copy, which matters at a dozen arrays a tick.
template <typename Derived>
nb::object ToNumpy(Derived&& x) {
  using Plain = typename std::decay_t<Derived>::PlainObject;
  auto* held = new Plain(std::forward<Derived>(x));
  nb::capsule owner(held, [](void* p) noexcept { delete static_cast<Plain*>(p); });
  if constexpr (Plain::ColsAtCompileTime == 1) {
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<1>>(
        held->data(), {static_cast<size_t>(held->size())}, owner));
  } else {
    static_assert(Plain::IsRowMajor, "matrices cross as C-ordered arrays");
    return nb::cast(nb::ndarray<nb::numpy, double, nb::ndim<2>>(
        held->data(), {static_cast<size_t>(held->rows()), static_cast<size_t>(held->cols())},
        owner));
  }
}

nb::tuple CalcDynamics(const MatRef& A, const VecRef& b, const VecRef& g, const MatRef& U,
                       const MatRef& J_c, const VecRef& Jdot_c_v) {
  dreamer::ConstrainedDynamics d = dreamer::CalcConstrainedDynamics(A, b, g, U, J_c, Jdot_c_v);
  if (!d.mass_matrix_ok) return nb::make_tuple(false);
  return nb::make_tuple(true, ToNumpy(std::move(d.A_inv)), ToNumpy(std::move(d.Lambda_c)),
                        ToNumpy(std::move(d.Jbar_c)), ToNumpy(std::move(d.N_c)),
                        d.constraint_rank, ToNumpy(std::move(d.phi_star)),
                        ToNumpy(std::move(d.phi_star_pinv)), d.phi_star_rank,
                        ToNumpy(std::move(d.UNbar)), ToNumpy(std::move(d.qdd0)),
                        ToNumpy(std::move(d.L)), ToNumpy(std::move(d.l0)));
}

dreamer::LevelInput TaskLevel(Mat J, Vec Jdot_v, Vec u, Vec e, Vec yields, Vec mask,
                              double threshold) {
  dreamer::LevelInput in;
  in.J = std::move(J);
  in.Jdot_v = std::move(Jdot_v);
  in.u = std::move(u);
  in.e = std::move(e);
  in.yields = std::move(yields);
  in.mask = std::move(mask);
  in.threshold = threshold;
  return in;
}

dreamer::LevelInput PostureLevel(Mat J, Vec Jdot_v, Vec yields, Vec mask, double threshold,
                                 int law, Vec eps, Vec eps_dot, Vec xdd_goal, double kp,
                                 double kd, std::optional<Mat> S,
                                 std::optional<dreamer::ProjectorHistory> history,
                                 double filter_tau) {
  dreamer::LevelInput in;
  in.J = std::move(J);
  in.Jdot_v = std::move(Jdot_v);
  in.yields = std::move(yields);
  in.mask = std::move(mask);
  in.threshold = threshold;
  if (law < 0 || law > 2) throw nb::value_error("posture law must be 0, 1 or 2");
  in.posture = static_cast<dreamer::PostureLaw>(law);
  in.eps = std::move(eps);
  in.eps_dot = std::move(eps_dot);
  in.xdd_goal = std::move(xdd_goal);
  in.kp = kp;
  in.kd = kd;
  if (S) in.S = std::move(*S);
  if (in.posture == dreamer::PostureLaw::kProjection && in.S.rows() != in.J.rows())
    throw nb::value_error("the projection law needs S with one row per posture joint");
  if (history) in.history = std::move(*history);
  in.filter_tau = filter_tau;
  return in;
}

dreamer::HierarchyOutput Hierarchy(const MatRef& phi, const MatRef& phi_pinv,
                                   const MatRef& UNbar, const VecRef& qdd0,
                                   std::optional<Vec> qdd_ext,
                                   const std::vector<dreamer::LevelInput>& levels,
                                   std::optional<Mat> G_sat, std::optional<Vec> r_sat,
                                   const std::vector<int>& held_level,
                                   const std::vector<int>& held_motor, const Vec& held_value,
                                   double t) {
  const Eigen::Index nu = phi.rows(), nv = UNbar.rows();
  if (phi.cols() != nu || phi_pinv.rows() != nu || phi_pinv.cols() != nu ||
      UNbar.cols() != nu || qdd0.size() != nv)
    throw nb::value_error("phi*, phi*^+, UNbar and qdd0 sizes do not agree");
  for (const auto& l : levels) {
    const Eigen::Index d = l.J.rows();
    if (l.J.cols() != nv || l.Jdot_v.size() != d || l.yields.size() != d || l.mask.size() != d)
      throw nb::value_error("a level's J, J̇v, yields and mask sizes do not agree");
    if (l.posture == dreamer::PostureLaw::kNone && (l.u.size() != d || l.e.size() != d))
      throw nb::value_error("a level's command has the wrong size");
    if (l.posture != dreamer::PostureLaw::kNone &&
        (l.eps.size() != d || l.eps_dot.size() != d || l.xdd_goal.size() != d))
      throw nb::value_error("a posture level's error has the wrong size");
  }
  if (G_sat.has_value() != r_sat.has_value() ||
      (G_sat && (G_sat->cols() != nu || G_sat->rows() != r_sat->size())))
    throw nb::value_error("held rows G and r do not agree");
  if (held_level.size() != held_motor.size() ||
      static_cast<Eigen::Index>(held_level.size()) != held_value.size())
    throw nb::value_error("held motors: level, motor and value lists differ in length");
  for (int m : held_motor)
    if (m < 0 || m >= nu) throw nb::value_error("held motor index out of range");
  if (qdd_ext && qdd_ext->size() != nv) throw nb::value_error("qdd_ext has the wrong size");
  return dreamer::RunHierarchy(phi, phi_pinv, UNbar, qdd0, qdd_ext ? &*qdd_ext : nullptr,
                               levels, G_sat ? &*G_sat : nullptr, r_sat ? &*r_sat : nullptr,
                               held_level, held_motor, held_value, t);
}

nb::tuple Limit(const std::vector<Vec>& level_torques, const Vec& limits) {
  for (const auto& v : level_torques)
    if (v.size() != limits.size()) throw nb::value_error("a level torque has the wrong size");
  dreamer::LimitResult r = dreamer::LimitByPriority(level_torques, limits);
  return nb::make_tuple(ToNumpy(std::move(r.tau)), ToNumpy(std::move(r.alphas)), r.clipped);
}

nb::tuple WheelContact(const MatRef& R_WF, const VecRef& p_WC, const MatRef& J_spatial,
                       const VecRef& bias_spatial, const VecRef& omega, const VecRef& normal,
                       const VecRef& v, double radius) {
  if (R_WF.rows() != 3 || R_WF.cols() != 3 || p_WC.size() != 3 || J_spatial.rows() != 6 ||
      J_spatial.cols() != v.size() || bias_spatial.size() != 6 || omega.size() != 3 ||
      normal.size() != 3)
    throw nb::value_error("wheel contact: argument sizes do not agree");
  dreamer::WheelContact k = dreamer::CalcWheelContact(R_WF, p_WC, J_spatial, bias_spatial,
                                                      omega, normal, v, radius);
  if (!k.error.empty()) throw nb::value_error(k.error.c_str());
  return nb::make_tuple(ToNumpy(Vec(k.centre)), ToNumpy(Vec(k.axle)), ToNumpy(Vec(k.normal)),
                        ToNumpy(Vec(k.contact)), ToNumpy(Vec(k.rolling_dir)),
                        ToNumpy(std::move(k.J_centre)), ToNumpy(std::move(k.J_contact)),
                        ToNumpy(Vec(k.bias_centre)), k.rolling_Jdot_v, k.normal_Jdot_v);
}

nb::tuple ContactRowsOf(const MatRef& X0, const MatRef& X1, const MatRef& X2,
                        const MatRef& J0, const MatRef& J1, const MatRef& J2, const VecRef& b0,
                        const VecRef& b1, const VecRef& b2, const VecRef& w0, const VecRef& w1,
                        const VecRef& w2, const MatRef& normals, const VecRef& v,
                        const VecRef& radii, const VecRef& wire_row,
                        const std::vector<bool>& active) {
  const MatRef X[3] = {X0, X1, X2};
  const MatRef J[3] = {J0, J1, J2};
  const VecRef b[3] = {b0, b1, b2};
  const VecRef w[3] = {w0, w1, w2};
  for (int i = 0; i < 3; ++i)
    if (X[i].rows() != 3 || X[i].cols() != 4 || J[i].rows() != 6 || J[i].cols() != v.size() ||
        b[i].size() != 6 || w[i].size() != 3)
      throw nb::value_error("contact rows: a wheel's argument sizes do not agree");
  if (normals.rows() != 3 || normals.cols() != 3 || radii.size() != 3 ||
      wire_row.size() != v.size() || active.size() != 7)
    throw nb::value_error("contact rows: argument sizes do not agree");
  dreamer::ContactRows r = dreamer::CalcContactRows(X, J, b, w, normals, v, radii, wire_row,
                                                    active);
  if (!r.error.empty()) throw nb::value_error(r.error.c_str());
  return nb::make_tuple(ToNumpy(std::move(r.J)), ToNumpy(std::move(r.Jdot_v)),
                        ToNumpy(std::move(r.geometry)), ToNumpy(std::move(r.J_centres)),
                        ToNumpy(std::move(r.J_contacts)), ToNumpy(std::move(r.bias_centres)),
                        ToNumpy(std::move(r.rolling_Jdot_v)),
                        ToNumpy(std::move(r.normal_Jdot_v)));
}

dreamer::TickFinishConfig MakeFinishConfig(
    const Vec& limits, std::vector<int> wheel_v, std::vector<int> wheel_motor,
    double slip_deadband, bool guard_enabled, double margin, double omega,
    double velocity_fraction, double velocity_gain, std::vector<int> guard_motor,
    std::vector<int> guard_q, std::vector<int> guard_v, const Vec& lower, const Vec& upper,
    const Vec& velocity_limit) {
  if (wheel_v.size() != 3 || wheel_motor.size() != 3)
    throw nb::value_error("tick finish: three wheels expected");
  const size_t n = guard_motor.size();
  if (guard_q.size() != n || guard_v.size() != n || static_cast<size_t>(lower.size()) != n ||
      static_cast<size_t>(upper.size()) != n || static_cast<size_t>(velocity_limit.size()) != n)
    throw nb::value_error("tick finish: the guarded joints' arrays differ in length");
  dreamer::TickFinishConfig c;
  c.limits = limits;
  c.wheel_v = std::move(wheel_v);
  c.wheel_motor = std::move(wheel_motor);
  c.slip_deadband = slip_deadband;
  c.guard.enabled = guard_enabled;
  c.guard.margin = margin;
  c.guard.omega = omega;
  c.guard.velocity_fraction = velocity_fraction;
  c.guard.velocity_gain = velocity_gain;
  c.guard.motor = std::move(guard_motor);
  c.guard.q = std::move(guard_q);
  c.guard.v = std::move(guard_v);
  c.guard.lower = lower;
  c.guard.upper = upper;
  c.guard.velocity_limit = velocity_limit;
  return c;
}

nb::tuple Finish(const dreamer::TickFinishConfig& config, const VecRef& q, const VecRef& v,
                 const MatRef& A, const MatRef& J_c, std::vector<int> rolling_row,
                 std::vector<int> normal_row, const MatRef& L, const VecRef& l0,
                 const std::vector<Vec>& level_torques, std::optional<Vec> saturation_torque,
                 const Vec& tau_hierarchy, double slip_damping, double wheel_damping,
                 bool apply_limits, bool base_enabled, bool upper_body_enabled) {
  const Eigen::Index nu = config.limits.size();
  if (rolling_row.size() != 3 || normal_row.size() != 3 || tau_hierarchy.size() != nu ||
      A.rows() != v.size() || J_c.cols() != v.size() || L.cols() != nu ||
      L.rows() != l0.size() || L.rows() != J_c.rows())
    throw nb::value_error("tick finish: argument sizes do not agree");
  for (const auto& t : level_torques)
    if (t.size() != nu) throw nb::value_error("tick finish: a level torque has the wrong size");
  for (int r : rolling_row) if (r >= J_c.rows()) throw nb::value_error("bad rolling row");
  for (int r : normal_row) if (r >= J_c.rows()) throw nb::value_error("bad normal row");
  dreamer::TickFinishInput in;
  in.q = &q;
  in.v = &v;
  in.A = &A;
  in.J_c = &J_c;
  in.rolling_row = std::move(rolling_row);
  in.normal_row = std::move(normal_row);
  in.L = &L;
  in.l0 = &l0;
  in.level_torques = &level_torques;
  in.saturation_torque = saturation_torque ? &*saturation_torque : nullptr;
  in.tau_hierarchy = &tau_hierarchy;
  in.slip_damping = slip_damping;
  in.wheel_damping = wheel_damping;
  in.apply_limits = apply_limits;
  in.base_enabled = base_enabled;
  in.upper_body_enabled = upper_body_enabled;
  dreamer::TickFinishOutput o = dreamer::FinishTick(config, in);
  return nb::make_tuple(ToNumpy(std::move(o.tau)), ToNumpy(std::move(o.alphas)), o.clipped,
                        o.saturated, o.guarded, ToNumpy(std::move(o.slip)),
                        ToNumpy(std::move(o.loads)));
}

nb::tuple RelativePointOf(const MatRef& X34_B, const VecRef& p_H, const MatRef& J_H,
                          const MatRef& J_B, const VecRef& a_H, const VecRef& A_B,
                          const VecRef& v) {
  if (X34_B.rows() != 3 || X34_B.cols() != 4 || p_H.size() != 3 || J_H.rows() != 3 ||
      J_H.cols() != v.size() || J_B.rows() != 6 || J_B.cols() != v.size() ||
      a_H.size() != 3 || A_B.size() != 6)
    throw nb::value_error("relative point: argument sizes do not agree");
  dreamer::RelativePoint r = dreamer::CalcRelativePoint(X34_B, p_H, J_H, J_B, a_H, A_B, v);
  return nb::make_tuple(ToNumpy(std::move(r.x)), ToNumpy(std::move(r.xd)),
                        ToNumpy(std::move(r.J)), ToNumpy(std::move(r.Jdot_v)));
}

}  // namespace

NB_MODULE(_core, m) {
  m.doc() = "The compiled whole-body control core (docs/design.md section 4.1).";
  BindEstimator(m);

  nb::class_<dreamer::ProjectorHistory>(m, "ProjectorHistory")
      .def(nb::init<>())
      .def_ro("t", &dreamer::ProjectorHistory::t)
      .def_ro("rank", &dreamer::ProjectorHistory::rank)
      .def_prop_ro("P", [](const dreamer::ProjectorHistory& h) -> std::optional<Mat> {
        return h.has_P ? std::optional<Mat>(h.P) : std::nullopt; })
      .def_prop_ro("P_dot", [](const dreamer::ProjectorHistory& h) -> std::optional<Mat> {
        return h.has_P ? std::optional<Mat>(h.P_dot) : std::nullopt; })
      .def_prop_ro("P_ddot", [](const dreamer::ProjectorHistory& h) -> std::optional<Mat> {
        return h.has_P ? std::optional<Mat>(h.P_ddot) : std::nullopt; })
      .def("__copy__", [](const dreamer::ProjectorHistory& h) { return h; })
      .def("__deepcopy__", [](const dreamer::ProjectorHistory& h, nb::handle) { return h; });

  nb::class_<dreamer::LevelInput>(m, "LevelInput");

  nb::class_<dreamer::LevelOutput>(m, "LevelOutput")
      .def_prop_ro("tau", [](const dreamer::LevelOutput& o) { return ToNumpy(Vec(o.tau)); })
      .def_prop_ro("u", [](const dreamer::LevelOutput& o) { return ToNumpy(Vec(o.u)); })
      .def_ro("error_norm", &dreamer::LevelOutput::error_norm)
      .def_ro("rank", &dreamer::LevelOutput::rank)
      .def_ro("sigma_min", &dreamer::LevelOutput::sigma_min)
      .def_ro("feasible", &dreamer::LevelOutput::feasible)
      .def_ro("history", &dreamer::LevelOutput::history);

  nb::class_<dreamer::HierarchyOutput>(m, "HierarchyOutput")
      .def_prop_ro("tau", [](const dreamer::HierarchyOutput& o) { return ToNumpy(Vec(o.tau)); })
      .def_ro("has_saturation", &dreamer::HierarchyOutput::has_saturation)
      .def_prop_ro("saturation_torque", [](const dreamer::HierarchyOutput& o) {
        return ToNumpy(Vec(o.saturation_torque)); })
      .def_ro("levels", &dreamer::HierarchyOutput::levels);

  m.def("constrained_dynamics", &CalcDynamics, "A"_a, "b"_a, "g"_a, "U"_a, "J_c"_a,
        "Jdot_c_v"_a,
        "(ok, A_inv, Lambda_c, Jbar_c, N_c, rank_c, phi*, phi*^+, rank_phi, UNbar, qdd0, L, "
        "l0); ok False (alone) when A is not positive definite.");
  m.def("task_level", &TaskLevel, "J"_a, "Jdot_v"_a, "u"_a, "e"_a, "yields"_a, "mask"_a,
        "threshold"_a);
  m.def("posture_level", &PostureLevel, "J"_a, "Jdot_v"_a, "yields"_a, "mask"_a,
        "threshold"_a, "law"_a, "eps"_a, "eps_dot"_a, "xdd_goal"_a, "kp"_a, "kd"_a,
        "S"_a.none(), "history"_a.none(), "filter_tau"_a);
  m.def("hierarchy", &Hierarchy, "phi"_a, "phi_pinv"_a, "UNbar"_a, "qdd0"_a,
        "qdd_ext"_a.none(), "levels"_a, "G_sat"_a.none(), "r_sat"_a.none(), "held_level"_a,
        "held_motor"_a, "held_value"_a, "t"_a);
  m.def("wheel_contact", &WheelContact, "R_WF"_a, "p_WC"_a, "J_spatial"_a, "bias_spatial"_a,
        "omega"_a, "normal"_a, "v"_a, "radius"_a,
        "(centre, axle, normal, contact, rolling_dir, J_centre, J_contact, bias_centre, "
        "rolling_Jdot_v, normal_Jdot_v) of one wheel; ValueError on degenerate geometry.");
  m.def("contact_rows", &ContactRowsOf, "X0"_a, "X1"_a, "X2"_a, "J0"_a, "J1"_a, "J2"_a,
        "b0"_a, "b1"_a, "b2"_a, "w0"_a, "w1"_a, "w2"_a, "normals"_a, "v"_a, "radii"_a,
        "wire_row"_a, "active"_a,
        "(J_c, Jdot_c_v, geometry (3 x 15: C a n c u), J_centres (9 x nv), J_contacts, "
        "bias_centres (3 x 3), rolling_Jdot_v, normal_Jdot_v) of the paper's 7 rows.");
  nb::class_<dreamer::TickFinishConfig>(m, "TickFinishConfig");
  m.def("tick_finish_config", &MakeFinishConfig, "limits"_a, "wheel_v"_a, "wheel_motor"_a,
        "slip_deadband"_a, "guard_enabled"_a, "margin"_a, "omega"_a, "velocity_fraction"_a,
        "velocity_gain"_a, "guard_motor"_a, "guard_q"_a, "guard_v"_a, "lower"_a, "upper"_a,
        "velocity_limit"_a);
  m.def("finish_tick", &Finish, "config"_a, "q"_a, "v"_a, "A"_a, "J_c"_a, "rolling_row"_a,
        "normal_row"_a, "L"_a, "l0"_a, "level_torques"_a, "saturation_torque"_a.none(),
        "tau_hierarchy"_a, "slip_damping"_a, "wheel_damping"_a, "apply_limits"_a,
        "base_enabled"_a, "upper_body_enabled"_a,
        "(tau, alphas, clipped, saturated, guarded motors, slip, loads): the guard, the "
        "traction control, the limiter, the motor switches, the clip, the wheel loads.");
  m.def("relative_point", &RelativePointOf, "X34_B"_a, "p_H"_a, "J_H"_a, "J_B"_a, "a_H"_a,
        "A_B"_a, "v"_a,
        "(x, xd, J, Jdot_v) of a point relative to a body frame, in that frame "
        "(tasks/hand_base_task.py's kinematics).");
  m.def("limit_by_priority", &Limit, "level_torques"_a, "limits"_a,
        "(tau, alphas, clipped): controller/torque_limits.py's limiter.");
}
