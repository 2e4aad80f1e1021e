"""The simulated robot: a Diagram with the same ports as the hardware interface.

  in   motor_torques      12, ACTUATED_JOINTS order; saturated at the motor limits
                          before the plant's actuation input
  in   external_forces    AbstractValue[list[ExternallyAppliedSpatialForce]] (pushes,
                          a person pulling the hand); optional, default none
  out  true_state         the true q, v in the control model's layout (for tests and
                          metrics; the controller reads sensors, not this)
  out  true_terrain_normals  9, the true terrain normal under each wheel
  out  plant_state        the full simulated plant state (rollers included)
  out  query_object, contact_results   for visualization and metrics
  out  sensor_bundle      46, what the controller side reads (sensor_bundle.py): base
                          IMU, encoders, applied torques, motor enable; sampled at the
                          sensor rate with the noise of the SensorConfig (sensors.py)
"""

import numpy as np
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import MatrixGain, Saturation

from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer, SimulatedPlantConfig
from dreamer_drake.model.state_map import PlantToControlState, motor_to_actuation_matrix
from dreamer_drake.robot.sensors import AddSimulatedSensors, SensorConfig


class TrueTerrainNormals(LeafSystem):
    """The terrain normal under each wheel, from the terrain model and the plant state
    (Terrain.wheel_normal: at the ramp's foot, the ramp's from the wheel's first touch)."""

    def __init__(self, sim, roller_radius: float):
        super().__init__()
        self._sim = sim
        self._plant = sim.plant
        self._ctx = sim.plant.CreateDefaultContext()
        self._x = self.DeclareVectorInputPort("plant_state", sim.plant.num_multibody_states())
        self._wheels = [sim.plant.GetJointByName(n, sim.model_instance).child_body()
                        for n in WHEEL_JOINTS]
        self.DeclareVectorOutputPort("terrain_normals", 9, self._Calc)
        # The rollers' contact spheres and how far their centres sit off the axle.
        self._roller_radius = roller_radius
        self._lead = sim.wheel_radius - roller_radius

    def _Calc(self, context, output):
        terrain = self._sim.terrain
        self._plant.SetPositionsAndVelocities(self._ctx, self._x.Eval(context))
        if terrain.tilt_joint is not None:
            R = self._plant.EvalBodyPoseInWorld(self._ctx, terrain.tilt_joint.child_body())
            n = R.rotation().matrix()[:, 2]
            output.SetFromVector(np.tile(n, 3))
            return
        out = []
        for body in self._wheels:
            X = self._plant.EvalBodyPoseInWorld(self._ctx, body)
            p = X.translation()
            # The axle is the wheel frame's z (dreamer.urdf); the wheel rolls along the
            # horizontal perpendicular to it, u = axle x z.
            axle = X.rotation().matrix()[:, 2]
            u = np.array([axle[1], -axle[0]])
            n = float(np.linalg.norm(u))
            rolling_x = abs(u[0]) / n if n > 1e-9 else 0.0
            out.append(terrain.wheel_normal(p[0], p[1], self._roller_radius, self._lead,
                                            rolling_x))
        output.SetFromVector(np.concatenate(out))


class SimulatedRobot(Diagram):
    def __init__(self, config: SimulatedPlantConfig | None = None,
                 sensor_config: SensorConfig | None = None):
        super().__init__()
        builder = DiagramBuilder()
        self.config = config or SimulatedPlantConfig()
        self.sensor_config = sensor_config or SensorConfig()
        self.sim = AddSimulatedDreamer(builder, self.config)
        plant, instance = self.sim.plant, self.sim.model_instance
        self.plant = plant
        limits = self.sim.indices.effort_limits
        sat = builder.AddNamedSystem("motor_limits", Saturation(-limits, limits))
        # The motors' torque error (model_error.motor_torque) acts after the limits:
        # the measured torques (the sensor bundle) read the limits' output.
        to_u = builder.AddNamedSystem("motor_to_actuation", MatrixGain(
            motor_to_actuation_matrix(self.sim.indices)
            @ np.diag(self.config.model_error.motor_torque_scales())))
        builder.Connect(sat.get_output_port(), to_u.get_input_port())
        builder.Connect(to_u.get_output_port(), plant.get_actuation_input_port(instance))
        builder.ExportInput(sat.get_input_port(), "motor_torques")
        builder.ExportInput(plant.get_applied_spatial_force_input_port(), "external_forces")
        self.control_model_indices = ControlModel().indices
        state_map = builder.AddNamedSystem("true_state_map", PlantToControlState(
            self.sim.indices, self.control_model_indices))
        builder.Connect(plant.get_state_output_port(), state_map.get_input_port())
        builder.ExportOutput(state_map.get_output_port(), "true_state")
        normals = builder.AddNamedSystem("true_terrain_normals", TrueTerrainNormals(
            self.sim, self.config.rollers.radius))
        builder.Connect(plant.get_state_output_port(), normals.get_input_port())
        builder.ExportOutput(normals.get_output_port(), "true_terrain_normals")
        builder.ExportOutput(plant.get_state_output_port(), "plant_state")
        builder.ExportOutput(self.sim.scene_graph.get_query_output_port(), "query_object")
        builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
        self.sensors = AddSimulatedSensors(builder, self.sim, sat.get_output_port(),
                                           self.sensor_config)
        builder.ExportOutput(self.sensors.sampler.get_output_port(), "sensor_bundle")
        builder.BuildInto(self)
        self.set_name("simulated_robot")

    def SetStanding(self, robot_context, x=0.0, y=0.0, yaw=0.0, joints=None):
        """Puts the robot at rest, standing on the terrain at (x, y) with heading yaw
        (robot_context: this diagram's context)."""
        ctx = self.GetMutableSubsystemContext(self.plant, robot_context)
        self.plant.SetPositions(ctx, self.sim.StandingPositions(x, y, yaw, joints))
        self.plant.SetVelocities(ctx, np.zeros(self.plant.num_velocities()))
