"""The controller system: SkillFSM + Estimator + WholeBodyController in one Diagram.

Ports (identical against the simulated robot and the hardware interface):
  in   sensor_bundle     (robot/sensor_bundle.py layout)
  in   operator_events   AbstractValue[list[OperatorEvent]]
  out  motor_torques     12, ACTUATED_JOINTS order
  out  task_status       AbstractValue[ControlStatus]   (telemetry)
  out  fsm_state         AbstractValue[FsmState]        (telemetry)
  out  estimated_state   q, v of the control model      (telemetry)
  out  skill             AbstractValue[Skill], the skill being run (telemetry)

With state_source="true_state" (tests, and to isolate the estimator's effect) the
estimator is left out and two more inputs appear: true_state and true_terrain_normals.
"""

from pydrake.systems.framework import Diagram, DiagramBuilder

from dreamer_drake.controller.whole_body_controller import WholeBodyController
from dreamer_drake.estimator import Estimator
from dreamer_drake.skills.skill_fsm import SafetyConfig, SkillFSM

STATE_SOURCES = ("estimator", "true_state")
# WholeBodyControl settings reachable by name ('controller.<name>').
CONTROLLER_PARAMETERS = ("wheel_damping", "projector_filter_tau", "apply_torque_limits",
                         "slip_damping")


class ControllerSystem(Diagram):
    def __init__(self, model, skills: dict, *, initial_skill="hold", period=1e-3,
                 safety: SafetyConfig | None = None, state_source="estimator",
                 estimator_config=None, upper_body_enabled=False, base_enabled=False,
                 initial_pose=None, terrain_map=None, joint_limit_guard=None,
                 joint_limits=None, contact_forces=None, torque_limits=None, inequality_qp=None,
                 hand_force_observer=None, backend="compiled"):
        super().__init__()
        if state_source not in STATE_SOURCES:
            raise ValueError(f"state_source '{state_source}' unknown, allowed {list(STATE_SOURCES)}")
        b = DiagramBuilder()
        self.model = model
        self.controller = b.AddNamedSystem("whole_body_controller",
                                           WholeBodyController(
                                               model, period,
                                               joint_limit_guard=joint_limit_guard,
                                               joint_limits=joint_limits,
                                               contact_forces=contact_forces,
                                               torque_limits=torque_limits,
                                               inequality_qp=inequality_qp,
                                               hand_force_observer=hand_force_observer,
                                               backend=backend))
        self.fsm = b.AddNamedSystem("skill_fsm", SkillFSM(
            skills, initial_skill=initial_skill, period=period, safety=safety,
            upper_body_enabled=upper_body_enabled, base_enabled=base_enabled, nq=model.nq))
        c, f = self.controller, self.fsm
        if state_source == "estimator":
            self.estimator = b.AddNamedSystem("estimator", Estimator(
                model, config=estimator_config, initial_pose=initial_pose,
                terrain=terrain_map, backend=backend))
            est = self.estimator
            b.ExportInput(est.GetInputPort("sensor_bundle"), "sensor_bundle")
            state_port = est.GetOutputPort("estimated_state")
            normals_port = est.GetOutputPort("terrain_normals")
            b.ExportOutput(est.GetOutputPort("estimator_status"), "estimator_status")
        else:
            self.estimator = None
            b.ExportInput(c.GetInputPort("estimated_state"), "true_state")
            b.ConnectInput("true_state", f.GetInputPort("estimated_state"))
            b.ExportInput(c.GetInputPort("terrain_normals"), "true_terrain_normals")
            state_port = normals_port = None
        if state_port is not None:
            b.Connect(state_port, c.GetInputPort("estimated_state"))
            b.Connect(state_port, f.GetInputPort("estimated_state"))
            b.Connect(normals_port, c.GetInputPort("terrain_normals"))
            b.ExportOutput(state_port, "estimated_state")
        b.Connect(f.GetOutputPort("skill"), c.GetInputPort("skill"))
        b.Connect(c.GetOutputPort("task_status"), f.GetInputPort("task_status"))
        b.ExportInput(f.GetInputPort("operator_events"), "operator_events")
        b.ExportOutput(c.GetOutputPort("motor_torques"), "motor_torques")
        b.ExportOutput(c.GetOutputPort("task_status"), "task_status")
        b.ExportOutput(f.GetOutputPort("fsm_state"), "fsm_state")
        b.ExportOutput(f.GetOutputPort("skill"), "skill")
        b.BuildInto(self)
        self.set_name("controller_system")

    def Parameters(self) -> dict:
        """Every run-time parameter by name: 'skill.task.param', 'skill.posture_law'
        (the state machine's skills) and 'controller.<setting>'."""
        out = self.fsm.Parameters()
        control = self.controller.control
        out.update({f"controller.{k}": getattr(control, k) for k in CONTROLLER_PARAMETERS})
        return out

    def SetParameter(self, key: str, value) -> None:
        """Set a parameter of Parameters() while running (from the next tick)."""
        if key.startswith("controller."):
            name = key.split(".", 1)[1]
            if name not in CONTROLLER_PARAMETERS:
                raise KeyError(f"unknown controller parameter '{name}'; parameters are "
                               f"{list(CONTROLLER_PARAMETERS)}")
            if name == "apply_torque_limits":
                value = bool(value)
            else:
                value = float(value)
                if not value >= 0:
                    raise ValueError(f"controller.{name} must be >= 0, got {value}")
            setattr(self.controller.control, name, value)
            return
        self.fsm.SetParameter(key, value)
