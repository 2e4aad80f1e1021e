"""Meshcat overlay of a running scenario: the CoM and its goal (the support centroid)
projected on the ground, the support triangle, the hand goal and the hand's trail, and
the controller's estimate of the force on the hand (hand_force_observer.py, when on)."""

import numpy as np
from pydrake.geometry import Cylinder, Rgba, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import LeafSystem

from dreamer_drake.constraints import MakeDreamerConstraints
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


def AddMeshcatOverlay(builder, meshcat, probe, controller):
    model = probe._model
    overlay = builder.AddNamedSystem("meshcat_overlay", MeshcatOverlay(meshcat, model))
    builder.Connect(probe.get_output_port(), overlay.get_input_port())
    robot = builder.GetSubsystemByName("simulated_robot")
    tri = builder.AddNamedSystem("support_triangle", SupportTriangle(meshcat, model))
    builder.Connect(robot.GetOutputPort("true_state"), tri.GetInputPort("true_state"))
    builder.Connect(robot.GetOutputPort("true_terrain_normals"),
                    tri.GetInputPort("true_terrain_normals"))
    builder.AddNamedSystem("gain_sliders", GainSliders(meshcat, controller.fsm))
    return overlay


class GainSliders(LeafSystem):
    """Meshcat sliders for the main gains; a moved slider sets that parameter in every
    skill of the state machine that has the task (SkillFSM.SetParameter), so it acts
    on the running diagram from the next controller tick."""

    SLIDERS = (("com.kp", 0.0, 100.0), ("com.kd", 0.0, 40.0),
               ("hand_base.kp", 0.0, 400.0), ("hand_base.kd", 0.0, 60.0),
               ("hand.kp", 0.0, 400.0), ("posture.kp", 0.0, 200.0),
               ("base.kd", 0.0, 30.0))

    def __init__(self, meshcat, fsm, period=0.1):
        super().__init__()
        self._meshcat, self._fsm = meshcat, fsm
        self._sliders = []
        params = fsm.Parameters()
        for key, lo, hi in self.SLIDERS:
            values = [v for k, v in params.items() if k.split(".", 1)[1] == key]
            if not values:
                continue
            meshcat.AddSlider(key, lo, hi, (hi - lo) / 200.0, float(values[0]))
            self._sliders.append([key, float(values[0])])
        self.DeclarePeriodicPublishEvent(period, 0.0, self._Poll)

    def _Poll(self, context):
        for entry in self._sliders:
            key, last = entry
            value = self._meshcat.GetSliderValue(key)
            if value != last:
                entry[1] = value
                for full in self._fsm.Parameters():
                    if full.split(".", 1)[1] == key:
                        self._fsm.SetParameter(full, value)
