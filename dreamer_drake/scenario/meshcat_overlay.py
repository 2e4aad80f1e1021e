"""Meshcat overlay of a running scenario: the CoM and its goal (the support centroid)
projected on the ground, the support triangle, the hand goal and the hand's trail, and
the controller's estimate of the force on the hand (hand_force_observer.py, when on)."""

import math

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller.skill import Skill
from dreamer_drake.scenario.metrics_probe import SIGNAL


class MeshcatOverlay(LeafSystem):
    # The estimated hand force is drawn from the hand at this length per newton (m/N).
    FORCE_SCALE = 0.005

    def __init__(self, meshcat, model, period=0.05):
        super().__init__()
        self._meshcat = meshcat
        self._signals = self.DeclareVectorInputPort("signals", len(SIGNAL))
        self._trail = []
        meshcat.SetObject("overlay/com", Sphere(0.025), Rgba(0.9, 0.1, 0.1, 1))
        meshcat.SetObject("overlay/com_goal", Cylinder(0.03, 0.004), Rgba(0.1, 0.8, 0.1, 0.8))
        meshcat.SetObject("overlay/hand_goal", Sphere(0.02), Rgba(0.1, 0.3, 0.9, 0.8))
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Publish)

    def _Publish(self, context):
        y = self._signals.Eval(context)
        if not np.isfinite(y[SIGNAL["com_x"]]):
            return
        S = SIGNAL
        z = 0.005
        self._meshcat.SetTransform("overlay/com", RigidTransform([y[S["com_x"]], y[S["com_y"]], z]))
        self._meshcat.SetTransform("overlay/com_goal",
                                   RigidTransform([y[S["centroid_x"]], y[S["centroid_y"]], z]))
        goal = y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]]
        if np.all(np.isfinite(goal)):
            self._meshcat.SetTransform("overlay/hand_goal", RigidTransform(goal))
        hand = y[[S["hand_x"], S["hand_y"], S["hand_z"]]]
        force = y[[S["hand_force_x"], S["hand_force_y"], S["hand_force_z"]]]
        if np.all(np.isfinite(force)) and np.all(np.isfinite(hand)):
            pts = np.array([hand, hand + self.FORCE_SCALE * force]).T
            self._meshcat.SetLine("overlay/hand_force", pts, 4.0, Rgba(0.8, 0.1, 0.8, 1))
        self._trail.append(hand)
        self._trail = self._trail[-200:]
        if len(self._trail) > 1:
            pts = np.array(self._trail).T
            self._meshcat.SetLine("overlay/hand_trail", pts, 2.0, Rgba(0.9, 0.6, 0.1, 1))


class SupportTriangle(LeafSystem):
    """Draws the triangle of the three wheel contacts (from the true state)."""

    def __init__(self, meshcat, model, period=0.05):
        super().__init__()
        self._meshcat, self._model = meshcat, model
        self._ctx = model.plant.CreateDefaultContext()
        self._cs = MakeDreamerConstraints(model)
        self._x = self.DeclareVectorInputPort("true_state", model.nq + model.nv)
        self._n = self.DeclareVectorInputPort("true_terrain_normals", 9)
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Publish)

    def _Publish(self, context):
        x = self._x.Eval(context)
        if not np.all(np.isfinite(x)):
            return
        m = self._model
        m.plant.SetPositions(self._ctx, x[:m.nq])
        m.plant.SetVelocities(self._ctx, x[m.nq:])
        kin = self._cs.Calc(self._ctx, self._n.Eval(context).reshape(3, 3)).kinematics
        pts = np.array([kin.wheel(i).contact for i in (0, 1, 2, 0)]).T + [[0], [0], [0.003]]
        self._meshcat.SetLine("overlay/support_triangle", pts, 3.0, Rgba(0.1, 0.8, 0.1, 1))


class CameraFollower(LeafSystem):
    """Keeps Meshcat's camera on the robot: it looks at the base (TARGET_ABOVE_BASE
    above it) from CAMERA_OFFSET, and both move with the base, checked every `period`
    (a low rate: the page is not flooded). The camera moves only once the base has
    gone MOVE_THRESHOLD from where it was last framed, so the view of a robot standing
    still can be turned and zoomed by hand."""

    # From the robot's right, a little ahead and above: the ramp's profile, the hand,
    # the CoM and the support triangle all in view.
    CAMERA_OFFSET = np.array([0.9, -2.8, 0.7])
    TARGET_ABOVE_BASE = 0.7
    MOVE_THRESHOLD = 0.03

    def __init__(self, meshcat, period=0.25):
        super().__init__()
        self._meshcat = meshcat
        self._signals = self.DeclareVectorInputPort("signals", len(SIGNAL))
        self._framed = None
        self.path = []  # the base positions framed
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Publish)

    @classmethod
    def pose_for(cls, base):
        """(camera, target) in the world for a base at `base` (x, y, z)."""
        target = np.asarray(base, dtype=float) + [0.0, 0.0, cls.TARGET_ABOVE_BASE]
        return target + cls.CAMERA_OFFSET, target

    def _Publish(self, context):
        y = self._signals.Eval(context)
        base = y[[SIGNAL["base_x"], SIGNAL["base_y"], SIGNAL["base_z"]]]
        if not np.all(np.isfinite(base)):
            return
        self.path.append(base)
        if self._framed is not None and \
                np.linalg.norm(base - self._framed) < self.MOVE_THRESHOLD:
            return
        self._framed = base
        self._meshcat.SetCameraPose(*self.pose_for(base))

    def FrameWholePath(self):
        """The camera on the middle of the path the base travelled, backed off so the
        whole of it is in view (for the replay, which shows the run at once)."""
        if not self.path:
            return
        path = np.array(self.path)
        lo, hi = path.min(axis=0), path.max(axis=0)
        camera, target = self.pose_for((lo + hi) / 2)
        span = float(np.linalg.norm(hi - lo))
        offset = camera - target
        scale = max(1.0, 0.5 + span / np.linalg.norm(offset))
        self._meshcat.SetCameraPose(target + scale * offset, target)


def AddMeshcatOverlay(builder, meshcat, probe, controller):
    model = probe._model
    overlay = builder.AddNamedSystem("meshcat_overlay", MeshcatOverlay(meshcat, model))
    builder.Connect(probe.get_output_port(), overlay.get_input_port())
    camera = builder.AddNamedSystem("camera_follower", CameraFollower(meshcat))
    builder.Connect(probe.get_output_port(), camera.get_input_port())
    robot = builder.GetSubsystemByName("simulated_robot")
    tri = builder.AddNamedSystem("support_triangle", SupportTriangle(meshcat, model))
    builder.Connect(robot.GetOutputPort("true_state"), tri.GetInputPort("true_state"))
    builder.Connect(robot.GetOutputPort("true_terrain_normals"),
                    tri.GetInputPort("true_terrain_normals"))
    sliders = builder.AddNamedSystem("gain_sliders", GainSliders(meshcat, controller.fsm))
    builder.Connect(controller.GetOutputPort("skill"), sliders.GetInputPort("skill"))
    return overlay


def slider_range(key: str, value: float) -> tuple:
    """(min, max) of a gain's slider: from 0 to four times the skill's value, at least
    to 50 (a stiffness, kp) or 20 (a damping, kd)."""
    floor = 50.0 if key.endswith(".kp") else 20.0
    return 0.0, float(max(floor, math.ceil(4.0 * value / 10.0) * 10.0))


class GainSliders(LeafSystem):
    """Meshcat sliders for the running skill's gains (every task's kp and kd), showing
    that skill's values; on a skill change the sliders are replaced by the new skill's.
    A moved slider sets that parameter of the running skill (SkillFSM.SetParameter), so
    it acts on the running diagram from the next controller tick. Input `skill`: the
    state machine's running skill (its name is what counts)."""

    STEP = 0.1

    def __init__(self, meshcat, fsm, period=0.1):
        super().__init__()
        self._meshcat, self._fsm = meshcat, fsm
        self._skill_in = self.DeclareAbstractInputPort(
            "skill", AbstractValue.Make(Skill("none")))
        # Each skill's slider ranges, from its values when the diagram is built (a
        # range stays put when its value is moved).
        self._ranges = {name: {k: slider_range(k, v) for k, v in skill.Parameters().items()
                               if k.endswith((".kp", ".kd"))}
                        for name, skill in fsm.skills.items()}
        self.skill = None  # the skill whose sliders are shown
        self._sliders = {}  # slider name -> last value seen
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Poll)

    def _Show(self, name):
        for key in self._sliders:
            self._meshcat.DeleteSlider(key, strict=False)
        self._sliders = {}
        self.skill = name
        values = self._fsm.skills[name].Parameters() if name in self._fsm.skills else {}
        for key, (lo, hi) in self._ranges.get(name, {}).items():
            # AddSlider rounds the value to the step; what it returns is what the page
            # shows, and only a move away from it sets the gain.
            self._sliders[key] = self._meshcat.AddSlider(key, lo, hi, self.STEP,
                                                         float(values[key]))

    def _Poll(self, context):
        name = self._skill_in.Eval(context).name
        if name != self.skill:
            self._Show(name)
            return
        for key, last in self._sliders.items():
            value = self._meshcat.GetSliderValue(key)
            if value != last:
                self._sliders[key] = value
                self._fsm.SetParameter(f"{name}.{key}", value)
