"""Disturbances on the simulated robot: a simulated person (a spring-damper pulling the
hand towards a target moving along a path) and pushes (a force at a point of a body
for a while). Output: ExternallyAppliedSpatialForce list for the plant."""

from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.polynomial import Polynomial
from pydrake.systems.framework import LeafSystem
from pydrake.trajectories import PiecewisePolynomial


@dataclass
class PersonConfig:
    # A person holding the hand: F = k (target - p_hand) + c (v_target - v_hand), capped
    # at max_force. The damping acts on the hand's velocity relative to the target's: a
    # person walking the robot up a ramp moves their hand with the target (a damper on
    # the hand's world velocity would hold the robot back by c v all the way up).
    enabled: bool = False
    stiffness: float = 300.0  # N/m
    damping: float = 40.0  # N s/m
    max_force: float = 80.0  # N
    # The target's path: waypoints [t, x, y, z] (s, m, world), held after the last.
    # Empty: the target starts and stays at the hand.
    waypoints: list[list[float]] = field(default_factory=list)
    # Between waypoints: "linear" (constant speed; the velocity jumps at each waypoint,
    # a reversal in no time) or "min_jerk" (a human reaching movement, Flash and Hogan
    # 1985: s = 10 tau^3 - 15 tau^4 + 6 tau^5, at rest at each waypoint, peak speed 1.875
    # x the segment's mean).
    profile: str = "linear"
    # A person who waits for the robot: the target's progress along the path slows
    # when it leads the hand (along the path's current segment) by more than half this
    # distance and stops at it (m; .inf: the path runs on the clock whatever the robot
    # does, the target running away from a stalled robot and the spring's force
    # growing to max_force).
    max_lead: float = float("inf")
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
    # When the force starts (s) and how long it lasts (s).
    start_time: float = 1.0
    duration: float = 0.2


@dataclass
class DisturbancesConfig:
    # A simulated person pulling the hand (off unless it has waypoints).
    person: PersonConfig = field(default_factory=PersonConfig)
    # Forces on bodies for a while (pushes).
    pushes: list[PushConfig] = field(default_factory=list)


def _min_jerk_path(W) -> PiecewisePolynomial:
    """Waypoints W (rows [t, x, y, z]) joined by minimum-jerk segments: each the quintic
    with zero velocity and acceleration at both ends (a Hermite quintic with those end
    conditions is exactly the minimum-jerk movement)."""
    breaks, x = W[:, 0], W[:, 1:]
    polys = []
    for i in range(len(breaks) - 1):
        T = breaks[i + 1] - breaks[i]
        d = x[i + 1] - x[i]
        # x(t) = x_i + d (10 u^3 - 15 u^4 + 6 u^5), u = (t - t_i) / T, as a polynomial in
        # (t - t_i): coefficients of powers 0..5.
        polys.append(np.array([[Polynomial([x[i][k], 0.0, 0.0, 10 * d[k] / T**3,
                                            -15 * d[k] / T**4, 6 * d[k] / T**5])]
                               for k in range(3)]))
    return PiecewisePolynomial(polys, list(breaks))


class _Held:
    """A read-only array in abstract state: a new one replaces it, none is modified,
    so Drake's copies of the state share it (__deepcopy__ returns it)."""

    __slots__ = ("value",)

    def __init__(self, value):
        v = np.array(value, float)
        v.flags.writeable = False
        self.value = v

    def __deepcopy__(self, memo):
        return self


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
            if person.profile == "linear":
                self._path = PiecewisePolynomial.FirstOrderHold(W[:, 0], W[:, 1:].T)
            elif person.profile == "min_jerk":
                self._path = _min_jerk_path(W)
            else:
                raise ValueError(f"disturbances.person.profile: '{person.profile}' is not "
                                 "one of 'linear', 'min_jerk'")
            self._waypoints = W
            self._path_rate = self._path.derivative(1)
            self._path_end = W[-1, 0]
        self._x = self.DeclareVectorInputPort("plant_state", sim.plant.num_multibody_states())
        self._anchor = self.DeclareAbstractState(AbstractValue.Make(_Held(np.full(3, np.nan))))
        if not person.max_lead > 0:
            raise ValueError(f"disturbances.person.max_lead: {person.max_lead} must be > 0")
        # The path's own time (it lags the clock while the person waits) and the time
        # it was last updated.
        self._path_clock = self.DeclareAbstractState(AbstractValue.Make(_Held(np.full(2, np.nan))))
        # The hand's (p, v) for the last plant state it was computed from (a pure
        # cache: several outputs and the update ask for it at the same state).
        self._hand_cache = (None, None)
        if person.enabled:
            self.DeclarePeriodicUnrestrictedUpdateEvent(1e-3, 0.0, self._Latch)
        self.DeclareAbstractOutputPort(
            "spatial_forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._Calc)
        self.DeclareVectorOutputPort("person_force", 3, self._CalcPersonForce)
        self.DeclareVectorOutputPort("person_target", 3, self._CalcTarget)

    def _hand(self, context):
        """(position, velocity) of the hand point in world (read-only arrays)."""
        x = self._x.Eval(context)
        x_cached, pv = self._hand_cache
        if x_cached is not None and np.array_equal(x, x_cached):
            return pv
        self._plant.SetPositionsAndVelocities(self._ctx, x)
        p = self._plant.CalcPointsPositions(self._ctx, self._hand_frame, np.zeros(3),
                                            self._plant.world_frame()).reshape(3)
        V = self._plant.EvalBodySpatialVelocityInWorld(self._ctx, self._hand_body)
        X = self._plant.EvalBodyPoseInWorld(self._ctx, self._hand_body)
        v = V.translational() + np.cross(V.rotational(), p - X.translation())
        p.flags.writeable = False
        v.flags.writeable = False
        self._hand_cache = (np.array(x), (p, v))
        return p, v

    def _Latch(self, context, state):
        t = context.get_time()
        anchor = context.get_abstract_state(self._anchor).get_value().value
        if np.isnan(anchor[0]) and t >= self._config.person.start_time:
            state.get_mutable_abstract_state(self._anchor).set_value(
                _Held(self._hand(context)[0]))
        if self._path is None:
            return
        state.get_mutable_abstract_state(self._path_clock).set_value(
            _Held((self._clock(context), t)))

    def _clock(self, context):
        """The path's time now: the clock's before the path starts, then advancing at
        the pace the target's lead allows since the last update (forward Euler)."""
        t = context.get_time()
        if not np.isfinite(self._config.person.max_lead):
            return t  # exactly the clock (a sum of steps would differ by rounding)
        clock, t_update = context.get_abstract_state(self._path_clock).get_value().value
        if np.isnan(clock) or clock < self._path.start_time():
            return t
        return clock + (t - t_update) * self._pace(context, clock)

    def _pace(self, context, clock):
        """The path's rate (0..1): 1 while the target leads the hand by up to half of
        max_lead, falling linearly to 0 at max_lead."""
        lead_max = self._config.person.max_lead
        anchor = context.get_abstract_state(self._anchor).get_value().value
        if not np.isfinite(lead_max) or np.isnan(anchor[0]):
            return 1.0
        # The lead is along the segment the target is on: a hand ahead of the target
        # (it overshot, or the path has just reversed) never holds the person back.
        k = int(np.clip(np.searchsorted(self._waypoints[:, 0], clock, side="right") - 1,
                        0, len(self._waypoints) - 2))
        direction = self._waypoints[k + 1, 1:] - self._waypoints[k, 1:]
        n = np.linalg.norm(direction)
        if n == 0.0:
            return 1.0
        target = self._path_point(anchor, clock)
        lead = float((target - self._hand(context)[0]) @ direction) / n
        return float(np.clip(2.0 - 2.0 * lead / lead_max, 0.0, 1.0))

    def _path_point(self, anchor, clock):
        offset = self._path.value(min(clock, self._path_end)).reshape(3)
        return anchor + offset if self._config.person.relative else offset

    def _target(self, context):
        """(position, velocity) of the person's target, None before it is set."""
        person = self._config.person
        anchor = context.get_abstract_state(self._anchor).get_value().value
        if not person.enabled or np.isnan(anchor[0]):
            return None
        if self._path is None:
            return anchor, np.zeros(3)
        clock = self._clock(context)
        # value() holds the ends; the rate is zero outside the path (it would be the
        # end segments' slope).
        moving = self._path.start_time() <= clock < self._path_end
        rate = np.zeros(3)
        if moving:
            rate = self._path_rate.value(clock).reshape(3) * self._pace(context, clock)
        return self._path_point(anchor, clock), rate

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
