"""Model error (scenario.model_error, sensors.encoder_bias, terrain.friction) reaches the
simulated plant of a scenario's diagram and leaves the controller's model nominal."""

import numpy as np
import pytest
from pydrake.geometry import Role
from pydrake.systems.analysis import Simulator

from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS, WHEEL_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE
from dreamer_drake.robot.simulated_robot import SimulatedRobot
from dreamer_drake.scenario.run import build
from dreamer_drake.scenario.scenario import Scenario, apply_overrides

PERTURBED = [
    "model_error.mass=0.05",
    "model_error.link_mass={thorax_link: 0.10}",
    "model_error.link_com_offset={hip_link: [0.01, 0.0, -0.02]}",
    "model_error.wheel_radius=0.003",
    "model_error.motor_torque=0.1",
    "model_error.joint_motor_torque={hip_pitch: -0.2}",
    "sensors.encoder_bias={right_j3: 0.02}",
    "terrain.friction=0.6",
]


@pytest.fixture(scope="module")
def built():
    scenario = apply_overrides(Scenario(), PERTURBED)
    diagram, parts = build(scenario)
    return scenario, diagram, parts, SimulatedRobot(SimulatedPlantConfig()), ControlModel()


def _body(plant, instance, name):
    return plant.GetBodyByName(name, instance)


def test_masses_and_centres_of_mass_reach_the_plant_not_the_control_model(built):
    _, _, parts, nominal, fresh = built
    sim, model = parts["robot"].sim, parts["model"]
    for link, scale in (("base_link", 1.05), ("thorax_link", 1.15), ("hand", 1.05)):
        m_sim = _body(sim.plant, sim.model_instance, link).default_mass()
        m_nom = _body(nominal.sim.plant, nominal.sim.model_instance, link).default_mass()
        m_ctl = _body(model.plant, model.model_instance, link).default_mass()
        assert m_sim == pytest.approx(scale * m_nom, rel=1e-12), link
        assert m_ctl == _body(fresh.plant, fresh.model_instance, link).default_mass(), link
        assert m_ctl != pytest.approx(m_sim, rel=1e-3), link
    # The inertia scales with the mass (about the link origin, the CoM unchanged).
    I_sim = _body(sim.plant, sim.model_instance, "thorax_link").default_rotational_inertia()
    I_nom = _body(nominal.sim.plant, nominal.sim.model_instance,
                  "thorax_link").default_rotational_inertia()
    np.testing.assert_allclose(I_sim.CopyToFullMatrix3(), 1.15 * I_nom.CopyToFullMatrix3(),
                               rtol=1e-12)
    c_sim = _body(sim.plant, sim.model_instance, "hip_link").default_com()
    c_nom = _body(nominal.sim.plant, nominal.sim.model_instance, "hip_link").default_com()
    c_ctl = _body(model.plant, model.model_instance, "hip_link").default_com()
    np.testing.assert_allclose(c_sim - c_nom, [0.01, 0.0, -0.02], atol=1e-12)
    np.testing.assert_array_equal(c_ctl, _body(fresh.plant, fresh.model_instance,
                                               "hip_link").default_com())
    total_sim = sum(sim.plant.get_body(b).default_mass()
                    for b in sim.plant.GetBodyIndices(sim.model_instance))
    total_ctl = sum(model.plant.get_body(b).default_mass()
                    for b in model.plant.GetBodyIndices(model.model_instance))
    assert total_sim > 1.04 * total_ctl


def test_wheel_radius_moves_the_plant_rollers_not_the_controller_kinematics(built):
    scenario, _, parts, nominal, fresh = built
    sim, model = parts["robot"].sim, parts["model"]
    assert sim.wheel_radius == pytest.approx(nominal.sim.wheel_radius + 0.003, abs=1e-12)
    np.testing.assert_array_equal(model.wheel_radius, fresh.wheel_radius)
    # The roller centres sit wheel radius - roller radius from the axle.
    plant, ctx = sim.plant, sim.plant.CreateDefaultContext()
    wheel = plant.GetJointByName(WHEEL_JOINTS[0], sim.model_instance).child_body()
    X_W = plant.EvalBodyPoseInWorld(ctx, wheel)
    X_R = plant.EvalBodyPoseInWorld(ctx, sim.rollers[0][0])
    rho = np.linalg.norm((X_W.inverse() @ X_R).translation()[:2])
    assert rho == pytest.approx(sim.wheel_radius - scenario.rollers.radius, abs=1e-12)


def test_motor_torque_error_scales_the_plant_actuation_and_the_encoder_bias_reads(built):
    _, diagram, parts, _, _ = built
    robot = parts["robot"]
    context = diagram.CreateDefaultContext()
    robot_ctx = robot.GetMyMutableContextFromRoot(context)
    robot.SetStanding(robot_ctx)
    tau = np.linspace(0.5, 1.6, len(ACTUATED_JOINTS))  # under every motor's limit
    assert np.all(tau < robot.sim.indices.effort_limits)
    # Feed the robot alone: a fresh context of it with the motor command fixed.
    alone = robot.CreateDefaultContext()
    robot.SetStanding(alone)
    robot.GetInputPort("motor_torques").FixValue(alone, tau)
    sim = robot.sim
    plant_ctx = robot.GetSubsystemContext(sim.plant, alone)
    u = sim.plant.get_actuation_input_port(sim.model_instance).Eval(plant_ctx)
    scale = np.full(len(ACTUATED_JOINTS), 1.1)
    scale[ACTUATED_JOINTS.index("hip_pitch")] = 0.9
    np.testing.assert_allclose(u[sim.indices.u_order], scale * tau, rtol=1e-12)
    # The encoders: the bias on right_j3 only (to the quantization step).
    simulator = Simulator(robot, alone)
    simulator.Initialize()
    bundle = robot.GetOutputPort("sensor_bundle").Eval(alone)
    q_true = sim.plant.GetPositions(plant_ctx)[sim.indices.q_indices(ENCODER_JOINTS)]
    err = bundle[SENSOR_BUNDLE.encoder_positions] - q_true
    k = ENCODER_JOINTS.index("right_j3")
    assert err[k] == pytest.approx(0.02, abs=1e-4)
    assert np.max(np.abs(np.delete(err, k))) < 1e-4
    # The measured torques report the command (the motor limits' output).
    np.testing.assert_allclose(bundle[SENSOR_BUNDLE.measured_torques], tau, atol=0.05)


def test_terrain_friction_reaches_the_plant_contacts(built):
    _, diagram, parts, _, _ = built
    sim = parts["robot"].sim
    plant, inspector = sim.plant, sim.scene_graph.model_inspector()
    rollers = {b.index() for wheel in sim.rollers for b in wheel}
    robot = set(plant.GetBodyIndices(sim.model_instance))
    seen = {"terrain": set(), "rollers": set()}
    for g in inspector.GetAllGeometryIds(Role.kProximity):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(g)).index()
        mu = inspector.GetProximityProperties(g).GetProperty(
            "material", "coulomb_friction").static_friction()
        if body in rollers:
            seen["rollers"].add(mu)
        elif body not in robot:
            seen["terrain"].add(mu)
    assert seen == {"terrain": {0.6}, "rollers": {0.6}}


@pytest.mark.parametrize("override, message", [
    ("model_error.mass=-1.5", "scenario.model_error.mass: -1.5 is out of range"),
    ("model_error.link_mass={thorax: 0.1}", "model_error.link_mass.thorax: no link 'thorax'"),
    ("model_error.link_com_offset={hip_link: [0.1, 0]}",
     "model_error.link_com_offset.hip_link: must be 3 finite numbers"),
    ("model_error.wheel_radius=0.05", "model_error.wheel_radius: 0.05 m is out of range"),
    ("model_error.joint_motor_torque={wheel_9: 0.1}",
     "model_error.joint_motor_torque.wheel_9: 'wheel_9' is not an actuated joint"),
    ("sensors.encoder_bias={elbow: 0.1}", "sensors.encoder_bias.elbow: no encoder on 'elbow'"),
])
def test_bad_model_error_is_a_one_line_error_naming_the_field(override, message):
    with pytest.raises(ValueError) as e:
        apply_overrides(Scenario(), [override])
    assert message in str(e.value) and "\n" not in str(e.value)
