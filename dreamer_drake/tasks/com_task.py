"""Horizontal centre of mass (2).

By default (relative=True) the task coordinate is the CoM's horizontal position
relative to the support centroid (the centre of the three wheel contact points):
x = CoM_xy - centroid_xy, goal 0 = the paper's balance goal. Rolling the whole robot
moves both equally, so the task is held by the upper body and leaves the base's
translation to the levels below (a base-damping task, or the person pulling the hand).
The centroid's velocity is that of the mean of the wheel centres (exact while the axles
are parallel to the terrain plane, where each contact point keeps a fixed offset
-R n from its wheel centre).

With relative=False the coordinate is the CoM's world x, y (absolute goal).

slope_offset c (m, run-time parameter, 0 = off, the paper's goal): on a slope the goal
is moved downhill by c tan(slope) (from the mean of the wheels' terrain normals n:
c n_xy / n_z; with slope_from_contacts 1, n is the normal of the plane through the
three contact points, which differs from the mean at a ramp's foot). Why: facing uphill, the centroid itself is at the edge of what the
upper body can reach with the hand held in the base frame (1.4 cm short of it at
7 deg, 3.4 cm at 10 deg: analysis/tilt_limits.py min_centroid_offset), so a CoM level
chasing it leans the torso into the hip's stop and folds the arm into its stops; a
goal c tan(slope) downhill keeps the posture inside the joint range and the support
margin large (at 16 deg with c = 0.14 m: 4.1 cm of the 12 cm to the rear edge).

external_force_offset k (0..1, run-time parameter, 0 = off, the paper's goal; our
addition): with an estimated force F on the hand (TickData.hand_force, from
dynamics/hand_force_observer.py), the goal is moved so that the centre of pressure,
not the CoM, lands where the goal says. Standing still, gravity m g at the CoM c and F
at the hand p_h balance the wheels' normal forces about the centroid O:
    CoP - O = (m g (c - O)_xy + (p_h - O)_z F_xy - (p_h - O)_xy F_z) / (m g - F_z)
(horizontal; exact where the contact points are at O's height), so the CoP at goal g
needs c - O = g (1 - F_z / m g) + ((p_h - O)_xy F_z - (p_h - O)_z F_xy) / m g: a
person pulling the hand forward with 70 N, 1.2 m above the contacts, moves the CoM
goal 12 cm back.
Why: a person's pull a metre up moves the CoP as much as the CoM does; with the
centroid as the goal the torso leans into the hip's stop against it. No scenario uses
it: the full-length climbs fall with it (docs/experiments.md, "Options no scenario turns
on").
The shift is capped at MAX_FORCE_OFFSET.
"""

import math

import numpy as np
from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake.tasks.task import Task, TaskKinematics


class ComTask(Task):
    dim = 2
    default_svd_threshold = 1e-5  # 1/kg: the CoM's inverse inertia is ~1/20 .. 1/70
    extra_parameters = {"slope_offset": 0.0, "external_force_offset": 0.0,
                        "slope_from_contacts": 0.0}
    # The largest goal shift for the external force (m): about the support triangle's
    # inradius (12 cm), beyond which no CoM holds the robot up anyway.
    MAX_FORCE_OFFSET = 0.15

    def __init__(self, name="com", *, goal=(0.0, 0.0), relative: bool = True, **kwargs):
        self.relative = bool(relative)
        super().__init__(name, goal=goal, **kwargs)

    def Kinematics(self, tick):
        plant, ctx, W = tick.model.plant, tick.context, tick.model.world_frame
        instances = [tick.model.model_instance]
        p = plant.CalcCenterOfMassPositionInWorld(ctx, instances)[:2]
        if tick.mass_matrix is not None and tick.bias_term is not None:
            J, bias = com_rows_from_momentum(tick.model, tick.mass_matrix, tick.bias_term)
        else:
            J = plant.CalcJacobianCenterOfMassTranslationalVelocity(
                ctx, instances, JacobianWrtVariable.kV, W, W)[:2]
            bias = plant.CalcBiasCenterOfMassTranslationalAcceleration(
                ctx, instances, JacobianWrtVariable.kV, W, W)[:2]
        if self.relative:
            wheels = [tick.contacts.wheel(i) for i in range(3)]
            p = p - support_centroid(tick.contacts)[:2]
            J = J - sum(w.J_centre[:2] for w in wheels) / 3.0
            bias = bias - sum(w.bias_centre[:2] for w in wheels) / 3.0
        return TaskKinematics(p, J @ tick.v, J, bias)

    def SlopeOffset(self, tick) -> np.ndarray:
        """The goal's shift downhill on a slope, c tan(slope) (world x, y)."""
        c = self._params["slope_offset"]
        if c <= 0 or not self.relative:
            return np.zeros(2)
        if self._params["slope_from_contacts"] > 0:
            n = contact_plane_normal(tick.contacts)
        else:
            n = np.mean(tick.contacts.normals, axis=0)
        if not n[2] > math.cos(math.radians(60.0)):
            return np.zeros(2)  # not a terrain a wheel stands on
        return c * n[:2] / n[2]

    def SetParameter(self, key, value) -> None:
        if key == "slope_from_contacts" and float(value) not in (0.0, 1.0):
            raise ValueError(f"task '{self.name}': parameter {key} must be 0 or 1, got {value}")
        if key == "external_force_offset" and not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"task '{self.name}': parameter {key} must be in [0, 1], "
                             f"got {value}")
        super().SetParameter(key, value)

    def ForceOffset(self, tick, goal_xy) -> np.ndarray:
        """The goal's shift for the estimated hand force (world x, y; see above)."""
        k = self._params["external_force_offset"]
        F = np.asarray(tick.hand_force, float)
        if k <= 0 or not self.relative or not np.all(np.isfinite(F)) or not np.any(F):
            return np.zeros(2)
        plant, ctx = tick.model.plant, tick.context
        mg = -plant.CalcTotalMass(ctx, [tick.model.model_instance]) * \
            plant.gravity_field().gravity_vector()[2]
        if not mg - F[2] > 0.2 * mg:
            return np.zeros(2)  # the person carries the robot: no balance to shift
        r = plant.CalcPointsPositions(ctx, tick.model.hand_frame, np.zeros(3),
                                      tick.model.world_frame).reshape(3) \
            - support_centroid(tick.contacts)
        shift = k * (-goal_xy * F[2] + r[:2] * F[2] - r[2] * F[:2]) / mg
        n = float(np.linalg.norm(shift))
        return shift if n <= self.MAX_FORCE_OFFSET else shift * (self.MAX_FORCE_OFFSET / n)

    def Command(self, tick, kin):
        goal = self.GoalAt(tick)
        g = goal.position(tick.t) + self.SlopeOffset(tick)
        e = self.Error(kin.x, g + self.ForceOffset(tick, g))
        return self.Feedback(e, goal.velocity(tick.t) - kin.xd, goal.acceleration(tick.t)), e


def com_rows_from_momentum(model, mass_matrix, bias_term):
    """(J_com, J̇_com v), horizontal rows, from the tick's M(q) and C(q, v) v: the floating
    base's translational velocity is v_WB in world, so its rows of the generalized
    momentum M v are the robot's linear momentum m v_com, and its entries of C v are the
    net force that gives v̇ = 0, m (J̇_com v). Exact for a robot that is the plant's only
    massive instance (the control model), and two Drake calls (~40 us) cheaper."""
    rows = model.indices.base_v[3:5]
    m = model.total_mass
    return mass_matrix[rows] / m, bias_term[rows] / m


def contact_plane_normal(contacts) -> np.ndarray:
    """Upward unit normal of the plane through the three wheel contact points (world).
    On one slope it is the slope's normal; at a ramp's foot, the front wheel on the ramp
    and the rear ones on the board, it is tilted as the base is (12 deg there on the 16
    deg ramp) where the mean of the wheels' normals says a third of the ramp."""
    c = [contacts.wheel(i).contact for i in range(3)]
    n = np.cross(c[1] - c[0], c[2] - c[0])
    n = n / np.linalg.norm(n)
    return n if n[2] > 0 else -n


def support_centroid(contacts, wheels=(0, 1, 2)) -> np.ndarray:
    """Centre of the wheel contact points (world)."""
    return sum(contacts.wheel(i).contact for i in wheels) / len(wheels)
