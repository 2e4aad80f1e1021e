"""Planar base motion (3): the base's world x, y and yaw. With kp = 0 it is a pure
damping of the base's rolling (goal velocity 0, or a goal trajectory to drive along).
Not in the paper's hierarchy: we put it below the hand so that the base does not coast
forever on frictionless simulated wheels after a push (the real wheels' friction does
that on the robot)."""

import math

import numpy as np

from dreamer_drake.tasks.task import Task, TaskKinematics


class BaseTask(Task):
    dim = 3
    # yaw_compensation (0..1, compliant tasks only): the fraction of the levels above's
    # feedback torques' effect on the base's yaw that the wheels cancel. A person
    # pulling the right hand, 0.22 m off the base's centre line, turns a fully
    # compliant base (up to 1 rad on the ramp, measured); with 1 the heading is stiff
    # to that reaction while x and y stay compliant.
    # xy_compensation (0..1, compliant tasks only): the same for x and y. With the
    # person's force in the model (hand_force_observer.py) the hand's pull reaches the
    # base through the model, and the levels above's feedback (the CoM and hand levels
    # using the base's pitch where the wheels stand on two planes, at a ramp's foot)
    # need not move it: measured, with 0 the base level's 1.8 m/s^2 up the ramp came
    # out as 0.3 and the base stalled at the foot of the 16 deg ramp.
    # heading_kp (1/s^2): a stiffness on the yaw alone, towards the goal's yaw, added to
    # the level's feedback (so x and y may stay compliant, kp 0, with the heading held;
    # not under the feedback's max_acceleration).
    extra_parameters = {"yaw_compensation": 0.0, "xy_compensation": 0.0, "heading_kp": 0.0}
    # 1/kg, 1/(kg m^2): in the null space of the levels above the base's inverse
    # inertia is ~1e-2; weaker directions (the base against a world-fixed hand near
    # its reach) are inverted with a cap (see WholeBodyControl).
    default_svd_threshold = 1e-3

    def __init__(self, name="base", *, goal=(0.0, 0.0, 0.0), compliant: bool = True,
                 **kwargs):
        # compliant: the level compensates gravity, drift and the levels above's
        # compensation of them in the base's directions, but not the levels above's
        # feedback torques, so their reaction (a person pulling the hand against the
        # hand task) moves the base instead of the wheels holding it. Priorities are
        # unchanged: the level's torque still lies in the null space of those above.
        self.compensates_higher_levels = not compliant
        self._J = None
        super().__init__(name, goal=goal, **kwargs)

    def SetParameter(self, key, value) -> None:
        if key in ("yaw_compensation", "xy_compensation") and not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"task '{self.name}': parameter {key} must be in "
                             f"[0, 1], got {value}")
        super().SetParameter(key, value)

    def CompensationMask(self) -> np.ndarray:
        if self.compensates_higher_levels:
            return np.ones(3)
        xy = self._params["xy_compensation"]
        return np.array([xy, xy, self._params["yaw_compensation"]])

    def Kinematics(self, tick):
        m = tick.model
        if self._J is None:
            bv = m.indices.base_v  # [wx wy wz vx vy vz] in world
            self._J = np.zeros((3, m.nv))
            self._J[0, bv[3]] = self._J[1, bv[4]] = self._J[2, bv[2]] = 1.0
        X = m.plant.EvalBodyPoseInWorld(tick.context, m.base_body)
        R = X.rotation().matrix()
        yaw = math.atan2(R[1, 0], R[0, 0])
        p = X.translation()
        return TaskKinematics(np.array([p[0], p[1], yaw]), self._J @ tick.v, self._J,
                              np.zeros(3))

    def HeadingHold(self, yaw_error: float) -> float:
        """The heading hold's yaw acceleration for a (wrapped) yaw error."""
        return self._params["heading_kp"] * yaw_error

    def Command(self, tick, kin):
        u, e = super().Command(tick, kin)
        if self._params["heading_kp"] > 0.0:
            u = u.copy()
            u[2] += self.HeadingHold(e[2])
        return u, e

    def Error(self, x, x_goal):
        e = x_goal - x
        e[2] = math.remainder(e[2], 2 * math.pi)
        return e
