"""The one place that maps Dreamer's joint and actuator names to indices in q, v, u.

Everything is read off a finalized MultibodyPlant, never assumed: Drake orders the
floating base, the wheels and the joints as it parses them, and the simulated plant
(which has rollers) has a different layout from the control plant. Both build their
own RobotIndices from the same names.
"""

from dataclasses import dataclass, field

import numpy as np

WHEEL_JOINTS = ("wheel_0", "wheel_1", "wheel_2")
TORSO_JOINTS = ("waist_yaw", "hip_pitch", "thorax_pitch")
ARM_JOINTS = tuple(f"right_j{i}" for i in range(7))
# The 12 motors, in the order of the motor-torque vector tau_control everywhere in
# the package (controller output, LCM command, torque limits).
ACTUATED_JOINTS = WHEEL_JOINTS + ("waist_yaw", "hip_pitch") + ARM_JOINTS
# The paper's upper-body posture x_p: waist, hip and arm (thorax follows the wire).
UPPER_BODY_JOINTS = ("waist_yaw", "hip_pitch") + ARM_JOINTS
# Every 1-DoF joint of the robot, the order of the encoder part of the sensor bundle.
ENCODER_JOINTS = WHEEL_JOINTS + TORSO_JOINTS + ARM_JOINTS
BASE_BODY = "base_link"
HAND_FRAME = "hand"
WIRE = ("hip_pitch", "thorax_pitch")  # q_hip = q_thorax


@dataclass(frozen=True)
class JointIndex:
    name: str
    q: int  # index in the plant's positions
    v: int  # index in the plant's velocities
    lower: float
    upper: float
    velocity_limit: float


@dataclass(frozen=True)
class RobotIndices:
    """Indices of Dreamer's joints and actuators in one plant (q, v and u)."""

    nq: int
    nv: int
    nu: int
    joints: dict = field(repr=False)  # name -> JointIndex (1-DoF joints of Dreamer)
    base_q: np.ndarray = field(repr=False)  # 7: quaternion wxyz then position
    base_v: np.ndarray = field(repr=False)  # 6: angular then translational, in world
    actuator_u: dict = field(repr=False)  # joint name -> index in the plant's u
    effort_limits: np.ndarray = field(repr=False)  # (12,), in ACTUATED_JOINTS order

    @staticmethod
    def FromPlant(plant, model_instance) -> "RobotIndices":
        joints = {}
        for name in ENCODER_JOINTS:
            j = plant.GetJointByName(name, model_instance)
            joints[name] = JointIndex(
                name, j.position_start(), j.velocity_start(),
                float(j.position_lower_limits()[0]), float(j.position_upper_limits()[0]),
                float(j.velocity_upper_limits()[0]))
        base = plant.GetBodyByName(BASE_BODY, model_instance)
        is_floating = getattr(base, "is_floating_base_body", None) or base.is_floating
        if not is_floating():
            raise ValueError(f"{BASE_BODY} must be a floating body")
        base_q = base.floating_positions_start() + np.arange(7)
        base_v = base.floating_velocities_start_in_v() + np.arange(6)
        # u indices are positions in this model instance's actuation input port.
        instance_actuators = [plant.get_joint_actuator(a)
                              for a in plant.GetJointActuatorIndices(model_instance)]
        actuator_u = {}
        limits = []
        for name in ACTUATED_JOINTS:
            joint = plant.GetJointByName(name, model_instance)
            found = [k for k, a in enumerate(instance_actuators)
                     if a.joint().index() == joint.index()]
            if len(found) != 1:
                raise ValueError(f"joint {name} must have exactly one actuator, has {len(found)}")
            actuator_u[name] = found[0]
            limits.append(instance_actuators[found[0]].effort_limit())
        for name in set(ENCODER_JOINTS) - set(ACTUATED_JOINTS):
            joint = plant.GetJointByName(name, model_instance)
            if any(plant.get_joint_actuator(a).joint().index() == joint.index()
                   for a in plant.GetJointActuatorIndices(model_instance)):
                raise ValueError(f"joint {name} must not be actuated")
        return RobotIndices(plant.num_positions(), plant.num_velocities(),
                            len(instance_actuators), joints, base_q, base_v,
                            actuator_u, np.array(limits))

    def v_indices(self, names) -> np.ndarray:
        return np.array([self.joints[n].v for n in names], dtype=int)

    def q_indices(self, names) -> np.ndarray:
        return np.array([self.joints[n].q for n in names], dtype=int)

    @property
    def actuated_v(self) -> np.ndarray:
        """v index of each motor's joint, in ACTUATED_JOINTS order."""
        return self.v_indices(ACTUATED_JOINTS)

    @property
    def u_order(self) -> np.ndarray:
        """Plant-u index of each motor, in ACTUATED_JOINTS order."""
        return np.array([self.actuator_u[n] for n in ACTUATED_JOINTS], dtype=int)

    def actuation_matrix(self) -> np.ndarray:
        """U (12 x nv): selects the motor joints' velocities, so qd_motors = U v and the
        generalized force of the motors is U^T tau_control (paper section 3)."""
        U = np.zeros((len(ACTUATED_JOINTS), self.nv))
        U[np.arange(len(ACTUATED_JOINTS)), self.actuated_v] = 1.0
        return U

    def motor_torques_to_plant_u(self, tau_control: np.ndarray) -> np.ndarray:
        """Reorder tau_control (ACTUATED_JOINTS order) into the plant's actuation vector."""
        u = np.zeros(self.nu)
        u[self.u_order] = tau_control
        return u
