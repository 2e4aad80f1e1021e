"""The simulated Dreamer: dreamer.urdf + passive omni rollers + the hip-thorax wire as a
coupler constraint, on a discrete MultibodyPlant with the SAP solver, on a terrain."""

from dataclasses import dataclass, field
import math
import xml.etree.ElementTree as ET

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet, Role
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlant, MultibodyPlantConfig
from pydrake.multibody.tree import JointActuatorIndex, PdControllerGains
from pydrake.systems.framework import BasicVector, LeafSystem

from dreamer_drake.model.control_model import standing_positions
from dreamer_drake.model.model_error import ModelErrorConfig
from dreamer_drake.model.omni_rollers import AddOmniRollers, OmniRollerConfig, hub_inertia
from dreamer_drake.model.paths import dreamer_urdf_path
from dreamer_drake.model.robot_indices import BASE_BODY, WHEEL_JOINTS, WIRE, RobotIndices
from dreamer_drake.model.terrain import AddTerrain, Terrain, TerrainConfig
from dreamer_drake.model.urdf_facts import read_wheels


def default_plant_config() -> MultibodyPlantConfig:
    # sap_near_rigid_threshold = 0 (Drake's default is 1.0): with 1.0, SAP treats the
    # roller contacts (light 10 g roller bodies) as near-rigid and regularizes them to
    # an effective stiffness of ~2e4 N/m (measured), 10x below the rollers' configured
    # 2e5: each wheel sank 12.5 mm with 3 rollers touching, the effective rolling
    # radius fell by 11 % (base twist 11 % below the wheel kinematics,
    # tests/test_omni_wheels.py), and the normal contact forces lagged the rigid model
    # by ~30 ms (tests/test_constrained_dynamics.py). With 0 the configured stiffness
    # holds (1.1 mm sink under 230 N per wheel, one roller touching).
    return MultibodyPlantConfig(time_step=0.001, discrete_contact_approximation="sap",
                                contact_model="point", sap_near_rigid_threshold=0.0)


@dataclass
class SimulatedPlantConfig:
    # Drake's plant settings; SAP is required by the wire's coupler constraint.
    plant: MultibodyPlantConfig = field(default_factory=default_plant_config)
    rollers: OmniRollerConfig = field(default_factory=OmniRollerConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    # How the simulated robot differs from dreamer.urdf (none by default).
    model_error: ModelErrorConfig = field(default_factory=ModelErrorConfig)


@dataclass
class SimulatedPlant:
    plant: object
    scene_graph: object
    model_instance: object
    indices: RobotIndices
    terrain: Terrain
    wheel_radius: float
    rollers: list  # per wheel, the roller bodies

    def StandingPositions(self, x=0.0, y=0.0, yaw=0.0, joints=None) -> np.ndarray:
        """q with the robot standing on the terrain at ground point (x, y), heading yaw."""
        return standing_positions(self.plant, self.model_instance, self.indices,
                                  self.terrain_pose(x, y, yaw), joints)

    def terrain_pose(self, x, y, yaw) -> RigidTransform:
        n = self.terrain.normal(x, y)
        z = self.terrain.height(x, y)
        tilt = math.atan2(-n[0], n[2])  # ramp rising along +x
        R = RotationMatrix.MakeYRotation(-tilt) @ RotationMatrix.MakeZRotation(yaw)
        return RigidTransform(R, [x, y, z])


def _sim_urdf_text(urdf_path, rollers: OmniRollerConfig) -> tuple[str, float]:
    """dreamer.urdf with each wheel link's inertial reduced to the hub's (the rollers
    carry the rest), so the simulated robot has the same mass as the control model."""
    wheels = read_wheels(urdf_path)
    tree = ET.parse(urdf_path)
    links = {link.get("name"): link for link in tree.getroot().findall("link")}
    radius = None
    for name, w in wheels.items():
        rollers.Validate(w.radius, where=f"rollers (wheel {name})")
        m_h, I_h = hub_inertia(w.mass, w.inertia_diag, rollers, w.radius,
                               where=f"rollers (wheel {name})")
        inertial = links[w.link].find("inertial")
        inertial.find("mass").set("value", repr(m_h))
        inertia = inertial.find("inertia")
        for key, value in zip(("ixx", "iyy", "izz"), I_h):
            inertia.set(key, repr(float(value)))
        radius = w.radius
    return ET.tostring(tree.getroot(), encoding="unicode"), radius


class TiltTrajectory(LeafSystem):
    """Desired [angle, rate] of the tilting platform: s(t) (c + a sin(2 pi (t - t0) / T)),
    with s a smoothstep from 0 to 1 over the first period (no jump in angle or rate),
    swinging between +A and -B: a = (A + B) / 2, c = (A - B) / 2 (B = A: symmetric)."""

    def __init__(self, amplitude_rad, period_s, start_s, negative_amplitude_rad=None):
        super().__init__()
        B = amplitude_rad if negative_amplitude_rad is None else negative_amplitude_rad
        self._a, self._c = 0.5 * (amplitude_rad + B), 0.5 * (amplitude_rad - B)
        self._T, self._t0 = period_s, start_s
        self.DeclareVectorOutputPort("desired_state", 2, self._calc)

    def angle(self, t):
        return self.state_at(t)[0]

    def state_at(self, t):
        tau = (t - self._t0) / self._T
        if tau <= 0:
            return np.zeros(2)
        w = 2 * math.pi / self._T
        if tau < 1:
            s, ds = 3 * tau ** 2 - 2 * tau ** 3, (6 * tau - 6 * tau ** 2) / self._T
        else:
            s, ds = 1.0, 0.0
        ph = w * (t - self._t0)
        a, c = self._a, self._c
        y = c + a * math.sin(ph)
        return np.array([s * y, ds * y + s * a * w * math.cos(ph)])

    def _calc(self, context, output):
        output.SetFromVector(self.state_at(context.get_time()))


def _SetPdGains(plant, instance, pd_gains: dict) -> None:
    # (GetJointActuatorIndices(instance) is empty before Finalize.)
    actuators = {}
    for i in range(plant.num_actuators()):
        a = plant.get_joint_actuator(JointActuatorIndex(i))
        if a.model_instance() == instance:
            actuators[a.joint().name()] = a
    for name, (kp, kd) in pd_gains.items():
        if name not in actuators:
            raise ValueError(f"pd_gains: '{name}' is not an actuated joint; "
                             f"allowed {sorted(actuators)}")
        actuators[name].set_controller_gains(PdControllerGains(p=kp, d=kd))


def AddSimulatedDreamer(builder, config: SimulatedPlantConfig | None = None,
                        urdf_path=None, *, pd_gains: dict | None = None) -> SimulatedPlant:
    """Adds plant + scene graph with Dreamer, rollers, wire and terrain to `builder`.

    pd_gains (optional): {actuated joint name: (kp, kd)} of SAP's implicit PD on that
    joint's motor (set before Finalize, as Drake requires). The caller then feeds
    plant.get_desired_state_input_port(model_instance) (desired q then v, in the
    plant's actuator order, RobotIndices.u_order); left unconnected, the PD is disarmed.
    """
    config = config or SimulatedPlantConfig()
    config.terrain.Validate()
    if config.plant.discrete_contact_approximation != "sap" or not config.plant.time_step > 0:
        raise ValueError("plant: the wire's coupler constraint needs a discrete plant "
                         "(time_step > 0) with discrete_contact_approximation 'sap'; got "
                         f"time_step={config.plant.time_step}, "
                         f"discrete_contact_approximation='{config.plant.discrete_contact_approximation}'")
    urdf_path = urdf_path or dreamer_urdf_path()
    plant, scene_graph = AddMultibodyPlant(config.plant, builder)
    text, wheel_radius = _sim_urdf_text(urdf_path, config.rollers)
    text = config.model_error.ApplyToUrdf(text)
    if config.model_error.wheel_radius:
        wheel_radius += config.model_error.wheel_radius
        config.rollers.Validate(wheel_radius, where="rollers (with model_error.wheel_radius)")
    (instance,) = Parser(plant).AddModelsFromString(text, "urdf")
    rollers = [AddOmniRollers(plant, plant.GetJointByName(n, instance).child_body(),
                              wheel_radius, config.rollers, config.terrain.friction)
               for n in WHEEL_JOINTS]
    _SetPdGains(plant, instance, pd_gains or {})
    hip, thorax = (plant.GetJointByName(n, instance) for n in WIRE)
    plant.AddCouplerConstraint(joint0=hip, joint1=thorax, gear_ratio=1.0, offset=0.0)
    terrain = AddTerrain(plant, config.terrain)
    plant.Finalize()
    # The robot's own geometries never collide with each other (the rollers overlap
    # one another and the base column by design).
    robot = plant.CollectRegisteredGeometries(
        [plant.get_body(b) for b in plant.GetBodyIndices(instance)])
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(robot))
    if terrain.tilt_instance is not None:
        t = config.terrain.tilt
        trajectory = builder.AddSystem(TiltTrajectory(
            math.radians(t.amplitude_deg), t.period_s, t.start_s,
            None if t.negative_amplitude_deg is None else math.radians(t.negative_amplitude_deg)))
        trajectory.set_name("tilt_trajectory")
        builder.Connect(trajectory.get_output_port(),
                        plant.get_desired_state_input_port(terrain.tilt_instance))
        terrain.tilt_trajectory = trajectory
    indices = RobotIndices.FromPlant(plant, instance)
    return SimulatedPlant(plant, scene_graph, instance, indices, terrain, wheel_radius, rollers)
