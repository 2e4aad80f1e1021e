"""Physics of the simulated omni wheels (passive rollers, SAP) against the constraint
model: driven at set wheel speeds, the simulated base moves with the twist that the
rolling and normal constraints (J_c v = 0) predict from those wheel speeds."""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import BASE_BODY, ENCODER_JOINTS, WHEEL_JOINTS
from dreamer_drake.model.omni_rollers import OmniRollerConfig
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer

FLAT = np.tile([0.0, 0.0, 1.0], (3, 1))
BASE_RADIUS = 0.24  # m, wheel centres from the base centre: scales yaw rate to m/s
WHEEL_RADIUS = ControlModel().wheel_radius[0]
# Velocity servo of the wheels: SAP's implicit PD with kp = 0 (pure damping towards
# the desired speed). 50 N m s/rad makes a 0.1 rad/s error cost 5 N m, above the
# roller-to-roller bump torques, so the wheels hold their set speeds within ~1 %.
WHEEL_KD = 50.0
SETTLE_S = 0.5  # transient: the base reaches the set twist within ~0.2 s
MEASURE_S = 1.0  # averaging window, ~3 wheel turns at the speeds below
SAMPLES = 200
# Tolerance of the issue: 5 % of the twist (translation and yaw * BASE_RADIUS, both in
# m/s). Measured with the default 10 rollers of r = 0.09 m: <= 1.3 % per component; the
# rest is the roller envelope (the rolling radius oscillates between R and R - 0.5 mm)
# and the jerk of the base over the roller-to-roller bumps.
TOL = 0.05

# Desired base twists (vx, vy in the base frame in m/s, yaw rate in rad/s): speeds of
# the paper's slope test (up to 0.35 m/s).
CASES = {
    "forward": (0.3, 0.0, 0.0),  # along wheel 0's axle: wheel 0 must not turn
    "sideways": (0.0, 0.3, 0.0),
    "yaw": (0.0, 0.0, 1.0),
    "mixed": (0.2, -0.15, 0.6),
    # along wheel 1's axle (yawed +120 deg): wheel 1 must not turn
    "along_wheel_1": (0.3 * math.cos(2 * math.pi / 3), 0.3 * math.sin(2 * math.pi / 3), 0.0),
}


@pytest.fixture(scope="module")
def kinematics():
    """Constraint rows of the control model standing level (the wheel kinematics do
    not depend on the base position, heading or upper-body posture)."""
    model = ControlModel()
    model.SetState(model.DefaultPositions(), np.zeros(model.nv))
    st = MakeDreamerConstraints(model).Calc(model.context, FLAT)
    return model, st.J


def base_twist_from_wheels(model, J, w):
    """Solve J_c v = 0 for the base twist given wheel speeds w and zero other joint
    speeds. Returns (vx, vy, yaw rate) in the base frame (= world at the level pose)."""
    bv, wv = model.indices.base_v, model.indices.v_indices(WHEEL_JOINTS)
    vb, *_ = np.linalg.lstsq(J[:, bv], -J[:, wv] @ w, rcond=None)
    # The system is consistent: 7 rows (the wire's is 0 = 0), 6 unknowns.
    assert np.linalg.norm(J[:, bv] @ vb + J[:, wv] @ w) < 1e-12 * max(1, np.linalg.norm(w))
    wx, wy, wz, vx, vy, vz = vb
    assert max(abs(wx), abs(wy), abs(vz)) < 1e-12 * max(1, np.linalg.norm(w))
    return np.array([vx, vy, wz])


def wheel_speeds_for(model, J, twist):
    """The wheel speeds whose rolling rows give the base twist (vx, vy, wz)."""
    vx, vy, wz = twist
    bv, wv = model.indices.base_v, model.indices.v_indices(WHEEL_JOINTS)
    rolling = [1, 2, 3]
    vb = np.array([0, 0, wz, vx, vy, 0.0])
    return np.linalg.solve(J[np.ix_(rolling, wv)], -J[rolling][:, bv] @ vb)


def standing_with_upper_body_locked(diagram, sim):
    """(root context, plant context): the robot standing, motor torques zero, the upper
    body held rigidly (Joint.Lock: waist, hip, arm; the thorax follows the locked hip
    through the wire), so only the wheels move the robot."""
    plant = sim.plant
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pc, sim.StandingPositions())
    plant.get_actuation_input_port(sim.model_instance).FixValue(pc, np.zeros(12))
    for n in ENCODER_JOINTS:
        if n not in WHEEL_JOINTS and n != "thorax_pitch":
            plant.GetJointByName(n, sim.model_instance).Lock(pc)
    return ctx, pc


def run(model, J, twist):
    w_set = wheel_speeds_for(model, J, twist)
    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder, pd_gains={n: (0.0, WHEEL_KD) for n in WHEEL_JOINTS})
    plant, idx = sim.plant, sim.indices
    # Desired state of the instance's 12 actuators: positions, then velocities.
    xd = np.zeros(24)
    xd[12 + np.array([idx.actuator_u[n] for n in WHEEL_JOINTS])] = w_set
    source = builder.AddSystem(ConstantVectorSource(xd))
    builder.Connect(source.get_output_port(),
                    plant.get_desired_state_input_port(sim.model_instance))
    diagram = builder.Build()
    ctx, pc = standing_with_upper_body_locked(diagram, sim)
    simulator = Simulator(diagram, ctx)
    simulator.AdvanceTo(SETTLE_S)
    base = plant.GetBodyByName(BASE_BODY, sim.model_instance)
    wq = idx.q_indices(WHEEL_JOINTS)
    wheel_q0 = plant.GetPositions(pc)[wq].copy()
    samples = []
    for k in range(1, SAMPLES + 1):
        simulator.AdvanceTo(SETTLE_S + MEASURE_S * k / SAMPLES)
        R = plant.EvalBodyPoseInWorld(pc, base).rotation().matrix()
        V = plant.EvalBodySpatialVelocityInWorld(pc, base)
        v_B, w_B = R.T @ V.translational(), R.T @ V.rotational()
        samples.append([v_B[0], v_B[1], w_B[2]])
    wheel_mean = (plant.GetPositions(pc)[wq] - wheel_q0) / MEASURE_S
    return w_set, wheel_mean, np.mean(samples, axis=0)


def twist_error(measured, predicted):
    """Component errors over the twist's size, yaw scaled by BASE_RADIUS to m/s."""
    s = np.array([1.0, 1.0, BASE_RADIUS])
    return (measured - predicted) * s / np.linalg.norm(predicted * s)


@pytest.mark.parametrize("case", list(CASES))
def test_base_twist_matches_constraint_model(kinematics, case):
    model, J = kinematics
    twist = np.array(CASES[case])
    w_set, w_mean, measured = run(model, J, twist)
    # The servo holds the set speeds (else the comparison below would be vacuous):
    # within 3 % of the largest set speed (measured ~1 %).
    assert np.max(np.abs(w_mean - w_set)) <= 0.03 * np.max(np.abs(w_set)), (w_set, w_mean)
    predicted = base_twist_from_wheels(model, J, w_mean)
    err = twist_error(measured, predicted)
    print(f"\n{case}: wheels set {np.round(w_set, 3)} measured {np.round(w_mean, 3)} rad/s; "
          f"twist (vx, vy, wz) sim {np.round(measured, 4)} model {np.round(predicted, 4)}; "
          f"error {np.round(100 * err, 2)} %")
    assert np.max(np.abs(err)) <= TOL, (case, measured, predicted, err)


@pytest.mark.parametrize("case, wheel", [("forward", 0), ("along_wheel_1", 1)])
def test_motion_along_an_axle_with_that_wheel_still(kinematics, case, wheel):
    """Sideways motion along a wheel's axle happens with that wheel not turning: the
    rollers let it slide."""
    model, J = kinematics
    w_set, w_mean, measured = run(model, J, np.array(CASES[case]))
    assert abs(w_set[wheel]) < 1e-12  # the kinematics commands it still ...
    others = [i for i in range(3) if i != wheel]
    # ... it stays still (under 1 % of the other wheels' speeds; measured <= 0.2 %) ...
    assert abs(w_mean[wheel]) <= 0.01 * np.min(np.abs(w_mean[others])), w_mean
    # ... while the base moves along that wheel's axle (radial direction at
    # wheel * 120 deg) at the set 0.3 m/s, within 5 %.
    phi = 2 * math.pi * wheel / 3
    axle = np.array([math.cos(phi), math.sin(phi)])
    speed = measured[:2] @ axle
    assert speed == pytest.approx(0.3, rel=TOL), measured
    # and not across it (within 5 % of the speed).
    assert abs(measured[:2] @ np.array([-axle[1], axle[0]])) <= TOL * 0.3, measured


# A person pushing the standing robot (wheel motors off, upper body rigid) feels the
# roller-to-roller bumps: rolling over one takes a horizontal force of up to
# load * bump_force_ratio per wheel (3.4 % of the weight with the default rollers; 14 %
# with 18 small rim rollers, where a 46 N push was needed and the kinesthetic scenarios
# could not move the base). Required: it rolls under 5 % of its weight.
START_FORCE_OVER_WEIGHT = 0.05
PUSH_RAMP_N_PER_S = 10.0


def start_force(direction_deg):
    from pydrake.multibody.math import SpatialForce
    from pydrake.multibody.plant import ExternallyAppliedSpatialForce
    from pydrake.common.value import AbstractValue
    from pydrake.systems.framework import LeafSystem

    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder)
    plant = sim.plant
    base = plant.GetBodyByName(BASE_BODY, sim.model_instance)
    d = math.radians(direction_deg)
    direction = np.array([math.cos(d), math.sin(d), 0.0])

    class Push(LeafSystem):
        def __init__(self):
            super().__init__()
            self.DeclareAbstractOutputPort(
                "push", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self.calc)

        def calc(self, context, output):
            f = ExternallyAppliedSpatialForce()
            f.body_index = base.index()
            f.p_BoBq_B = np.array([0.0, 0.0, 0.3])  # at the base column, 0.3 m up
            force = PUSH_RAMP_N_PER_S * max(0.0, context.get_time() - 0.3)
            f.F_Bq_W = SpatialForce(np.zeros(3), force * direction)
            output.set_value([f])

    push = builder.AddSystem(Push())
    builder.Connect(push.get_output_port(), plant.get_applied_spatial_force_input_port())
    diagram = builder.Build()
    ctx, pc = standing_with_upper_body_locked(diagram, sim)
    weight = -plant.CalcTotalMass(pc) * plant.gravity_field().gravity_vector()[2]
    simulator = Simulator(diagram, ctx)
    t = 0.3
    while t < 0.3 + 0.2 * weight / PUSH_RAMP_N_PER_S:  # up to 20 % of the weight
        t += 0.01
        simulator.AdvanceTo(t)
        v = plant.CalcCenterOfMassTranslationalVelocityInWorld(pc)
        if v @ direction > 0.02:  # the CoM rolling at 2 cm/s
            return PUSH_RAMP_N_PER_S * (t - 0.3), weight
    return math.inf, weight


@pytest.mark.parametrize("direction_deg", [0.0, 90.0, 210.0])
def test_standing_robot_rolls_under_a_small_push(direction_deg):
    force, weight = start_force(direction_deg)
    print(f"\npush towards {direction_deg} deg: rolls at {force:.1f} N (weight "
          f"{weight:.0f} N; bump bound of the rollers "
          f"{OmniRollerConfig().bump_force_ratio(WHEEL_RADIUS) * weight:.1f} N)")
    assert force <= START_FORCE_OVER_WEIGHT * weight, (force, weight)


@pytest.mark.slow
def test_held_on_a_ramp_the_simulated_robot_slides_with_the_time_step():
    """analysis.ramp_creep: the robot with its wheels PD-held still. On the flat board
    it stays put; on the 16 deg ramp it slides down (12.3 mm/s at 1 ms, the figure
    behind the estimate's 5.5 cm drift on the 16 deg climbs) while
    its rims barely turn, and the slide halves with the plant's time step: SAP's
    regularized friction, not a friction limit (the ramp asks for 0.29 of the
    terrain's 0.8). A Drake whose contact solver stops creeping fails this, and the
    account of the 16 deg falls in docs/experiments.md must then be measured again."""
    from dreamer_drake.analysis.ramp_creep import measure_ramp_creep
    flat = measure_ramp_creep(0.0, 0.001, x=0.45, settle=0.5, duration=1.5)
    coarse = measure_ramp_creep(16.0, 0.001, settle=0.5, duration=1.5)
    fine = measure_ramp_creep(16.0, 0.0005, settle=0.5, duration=1.5)
    print(f"\nheld still, base drift: flat {flat.drift_mps * 1e3:+.2f} mm/s; 16 deg "
          f"{coarse.drift_mps * 1e3:+.2f} mm/s at 1 ms (rims {coarse.rim_travel_mps * 1e3} "
          f"mm/s), {fine.drift_mps * 1e3:+.2f} mm/s at 0.5 ms")
    assert abs(flat.drift_mps) < 2e-4
    assert coarse.drift_mps < -0.005  # down the ramp
    assert np.all(coarse.rim_travel_mps < 0.1 * abs(coarse.drift_mps))  # sliding
    assert 0.4 <= fine.drift_mps / coarse.drift_mps <= 0.6
    # The creep coefficient (estimator.rolling_creep): the slip along each loaded
    # wheel's rolling direction is in proportion to its traction, with one coefficient
    # for the wheels (1.0e-4 m/s per N at 1 ms, measured), halving with the step.
    print(f"creep coefficient (m/s per N): {coarse.creep_coefficient} at 1 ms, "
          f"{fine.creep_coefficient} at 0.5 ms; wheel torques {coarse.wheel_torque} N m")
    loaded = np.isfinite(coarse.creep_coefficient)
    assert loaded.sum() >= 2  # the two rear wheels hold the robot
    k = coarse.creep_coefficient[loaded]
    assert np.all(k > 0) and k.max() <= 1.1 * k.min()
    assert 0.4 <= np.nanmean(fine.creep_coefficient) / k.mean() <= 0.6
    assert np.all(np.isnan(flat.creep_coefficient))  # no traction on the board
