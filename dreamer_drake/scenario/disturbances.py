"""Disturbances on the simulated robot: a simulated person (a spring-damper pulling the
hand towards a target moving along a path) and pushes (a force at a point of a body
for a while). Output: ExternallyAppliedSpatialForce list for the plant."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePolynomial


@dataclass
class PersonConfig:
    # A person holding the hand: F = k (target - p_hand) + c (v_target - v_hand), capped
    # at max_force. The damping acts on the hand's velocity relative to the target's: a
    # person walking the robot up a ramp moves their hand with the target (until session
    # 8 it damped the hand's world velocity, holding the robot back by c v, 15 N at 0.25
    # m/s, all the way up).
    enabled: bool = False
    stiffness: float = 300.0  # N/m
    damping: float = 40.0  # N s/m
    max_force: float = 80.0  # N
    # The target's path: waypoints [t, x, y, z] (s, m, world); linear between them,
    # held after the last. Empty: the target starts and stays at the hand.
    waypoints: list[list[float]] = field(default_factory=list)
    # The target is the hand's position at `start_time` plus the waypoint offsets, if
    # `relative` (then waypoints give displacements [t, dx, dy, dz]).
    relative: bool = True
    start_time: float = 0.0


@dataclass
class PushConfig:
    # Body pushed, force (N, world), point of application in the body frame (m).
    body: str = "thorax_link"
    force: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    point: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    start_time: float = 1.0
    duration: float = 0.2


@dataclass
class DisturbancesConfig:
    person: PersonConfig = field(default_factory=PersonConfig)
    pushes: list[PushConfig] = field(default_factory=list)


class Disturbances(LeafSystem):
    def __init__(self, sim, config: DisturbancesConfig):
        super().__init__()
        self._sim = sim
        self._plant = sim.plant
        self._ctx = sim.plant.CreateDefaultContext()
        self._config = config
        self._hand_body = sim.plant.GetFrameByName("hand", sim.model_instance).body()
        self._hand_frame = sim.plant.GetFrameByName("hand", sim.model_instance)
        self._pushes = []
        for k, p in enumerate(config.pushes):
            try:
                body = sim.plant.GetBodyByName(p.body, sim.model_instance)
            except RuntimeError:
                raise ValueError(f"disturbances.pushes[{k}].body: no body '{p.body}' in the robot") from None
            if len(p.force) != 3 or len(p.point) != 3 or not p.duration > 0:
                raise ValueError(f"disturbances.pushes[{k}]: force and point need 3 values, "
                                 "duration > 0")
            self._pushes.append((body, np.array(p.force, float), np.array(p.point, float), p))
        person = config.person
        self._path = None
        if person.enabled and person.waypoints:
            W = np.asarray(person.waypoints, float)
            if W.ndim != 2 or W.shape[1] != 4 or np.any(np.diff(W[:, 0]) <= 0):
                raise ValueError("disturbances.person.waypoints: rows [t, x, y, z] with "
                                 "increasing t")
            if W.shape[0] == 1:
                W = np.vstack([W, W + [1.0, 0, 0, 0]])
            self._path = PiecewisePolynomial.FirstOrderHold(W[:, 0], W[:, 1:].T)
            self._path_rate = self._path.derivative(1)
            self._path_end = W[-1, 0]
        self._x = self.DeclareVectorInputPort("plant_state", sim.plant.num_multibody_states())
        self._anchor = self.DeclareAbstractState(AbstractValue.Make(np.full(3, np.nan)))
        if person.enabled:
            self.DeclarePeriodicUnrestrictedUpdateEvent(1e-3, 0.0, self._Latch)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._Calc)
        self.DeclareVectorOutputPort("person_force", 3, self._CalcPersonForce)
        self.DeclareVectorOutputPort("person_target", 3, self._CalcTarget)

    def _hand(self, context):
        self._plant.SetPositionsAndVelocities(self._ctx, self._x.Eval(context))
        p = self._plant.CalcPointsPositions(self._ctx, self._hand_frame, np.zeros(3),
                                            self._plant.world_frame()).reshape(3)
        V = self._plant.EvalBodySpatialVelocityInWorld(self._ctx, self._hand_body)
        X = self._plant.EvalBodyPoseInWorld(self._ctx, self._hand_body)
        v = V.translational() + np.cross(V.rotational(), p - X.translation())
        return p, v

    def _Latch(self, context, state):
        anchor = context.get_abstract_state(self._anchor).get_value()
        if np.isnan(anchor[0]) and context.get_time() >= self._config.person.start_time:
            state.get_mutable_abstract_state(self._anchor).set_value(self._hand(context)[0])

    def _target(self, context):
        """(position, velocity) of the person's target, None before it is set."""
        person = self._config.person
        anchor = context.get_abstract_state(self._anchor).get_value()
        if not person.enabled or np.isnan(anchor[0]):
            return None
        if self._path is None:
            return anchor, np.zeros(3)
        t = context.get_time()
        # value() holds the ends; the rate is zero outside the path (it would be the
        # end segments' slope).
        moving = self._path.start_time() <= t < self._path_end
        rate = self._path_rate.value(t).reshape(3) if moving else np.zeros(3)
        offset = self._path.value(min(t, self._path_end)).reshape(3)
        return (anchor + offset if person.relative else offset), rate

    def _person_force(self, context):
        target = self._target(context)
        if target is None:
            return np.zeros(3), None
        target, target_v = target
        p, v = self._hand(context)
        person = self._config.person
        f = person.stiffness * (target - p) + person.damping * (target_v - v)
        n = np.linalg.norm(f)
        if n > person.max_force:
            f *= person.max_force / n
        return f, p

    def _CalcPersonForce(self, context, output):
        output.SetFromVector(self._person_force(context)[0])

    def _CalcTarget(self, context, output):
        target = self._target(context)
        output.SetFromVector(np.full(3, np.nan) if target is None else target[0])

    def _Calc(self, context, output):
        t = context.get_time()
        forces = []
        f, p = self._person_force(context)
        if p is not None:
            X = self._plant.EvalBodyPoseInWorld(self._ctx, self._hand_body)
            e = ExternallyAppliedSpatialForce()
            e.body_index = self._hand_body.index()
            e.p_BoBq_B = X.inverse().multiply(p)
            e.F_Bq_W = SpatialForce(np.zeros(3), f)
            forces.append(e)
        for body, force, point, cfg in self._pushes:
            if cfg.start_time <= t < cfg.start_time + cfg.duration:
                e = ExternallyAppliedSpatialForce()
                e.body_index = body.index()
                e.p_BoBq_B = point
                e.F_Bq_W = SpatialForce(np.zeros(3), force)
                forces.append(e)
        output.set_value(forces)
