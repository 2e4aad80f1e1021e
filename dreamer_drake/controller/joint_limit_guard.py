"""Joint-limit guard: a repelling torque on a motor whose joint comes within `margin` of
a position limit, added on top of the task hierarchy (the tasks do not know the joint
range; a task that reaches beyond it would otherwise drive the joint into the plant's
hard stop, whose impact shakes the base: measured on upper_body_compliance.yaml, the
right arm's j2 met its 85 deg stop while the hand reached the first table point, the
torques jumped to 45 N m and the wheels slipped).

Inside the zone (depth d = how far past limit - margin, 0 <= d) the joint gets
    tau_j = -M_jj (omega^2 d + 2 omega (d / margin) qd),
pointing away from the limit: a spring of natural frequency omega on the joint's own
inertia M_jj (the mass matrix diagonal), zero at the zone's edge (so the torque is
continuous in q), and a damper that grows from 0 at the edge to critical at the limit.
At the limit with the default figures the spring alone is omega^2 margin = 40 rad/s^2.
An optional speed damper acts beyond a multiple of the rated speed (off by default).
The wheels (continuous) and the thorax (passive, on the wire) are not guarded.
"""

from dataclasses import dataclass

import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS


@dataclass
class JointLimitGuardConfig:
    # On or off (off by default). The guard acts outside the task hierarchy, first in
    # priority: where a skill legitimately holds joints at their stops (the
    # kinesthetic climb leans the hip against its limit for 21 of 55 s, the elbow and
    # wrist too), its torque fights the CoM level: measured on the 7 deg three-climb
    # run (true state), the robot fell at 45.8 s with it and climbed without (CoM
    # error 2.4 cm). Turn it on where a task can drive a joint into its stop fast
    # (upper_body_compliance.yaml) and where the balance leans into the stops on a
    # moving platform (balance_tilt*.yaml: at +-11 deg it falls without it;
    # docs/experiments.md).
    enabled: bool = False
    # Width of the zone before each position limit where the guard acts (rad).
    margin: float = 0.1
    # Natural frequency of the guard's spring on the joint's inertia (rad/s).
    omega: float = 20.0
    # Speed guard: beyond velocity_fraction times the joint's velocity limit (the
    # motor's rated speed, from the URDF) the joint gets a damper of rate velocity_gain
    # (1/s) on the excess, -M_jj velocity_gain (|qd| - limit) sign(qd); 0: off, the
    # default. It catches a runaway (a self-motion spinning a joint at 17 rad/s,
    # measured), but the simulated motors have no speed limit and the paper's hand
    # steps exceed the rated speeds: at 1 x they settled in 0.97 s instead of 0.58 s,
    # at 3 x the Kd 10 step overshot 10.8 % instead of 16.3 % (tests/
    # test_closed_loop_standing.py). On hardware set it to the drives' real limits.
    velocity_fraction: float = 2.0
    velocity_gain: float = 0.0

    def Validate(self, where="joint_limit_guard") -> None:
        if not (np.isfinite(self.margin) and self.margin > 0):
            raise ValueError(f"{where}.margin: must be > 0 rad, got {self.margin}")
        if not (np.isfinite(self.omega) and self.omega >= 0):
            raise ValueError(f"{where}.omega: must be >= 0 rad/s, got {self.omega}")


class JointLimitGuard:
    def __init__(self, model, config: JointLimitGuardConfig | None = None):
        self.config = config or JointLimitGuardConfig()
        self.config.Validate()
        self.model = model
        idx = model.indices
        guarded = [(k, idx.joints[name]) for k, name in enumerate(ACTUATED_JOINTS)
                   if name not in WHEEL_JOINTS
                   and np.isfinite(idx.joints[name].lower) and np.isfinite(idx.joints[name].upper)]
        self._u = np.array([k for k, _ in guarded], int)  # motor-torque indices
        self._q = np.array([j.q for _, j in guarded], int)
        self._v = np.array([j.v for _, j in guarded], int)
        self._lower = np.array([j.lower for _, j in guarded])
        self._upper = np.array([j.upper for _, j in guarded])
        self._vmax = np.array([j.velocity_limit for _, j in guarded])

    def Depths(self, q) -> np.ndarray:
        """Signed zone depth per guarded joint: > 0 past upper - margin, < 0 past lower +
        margin (rad), else 0."""
        m = self.config.margin
        qj = np.asarray(q, float)[self._q]
        up = np.maximum(qj - (self._upper - m), 0.0)
        down = np.maximum((self._lower + m) - qj, 0.0)
        return up - down

    def Torque(self, q, v, mass_matrix) -> np.ndarray:
        """Guard torque (ACTUATED_JOINTS order, zero outside the zones); mass_matrix:
        the plant's (nv x nv), or its diagonal."""
        tau = np.zeros(len(ACTUATED_JOINTS))
        c = self.config
        if not c.enabled:
            return tau
        d = self.Depths(q)
        qd = np.asarray(v, float)[self._v]
        excess = np.maximum(np.abs(qd) - c.velocity_fraction * self._vmax, 0.0) * np.sign(qd) \
            if c.velocity_gain > 0 else np.zeros_like(qd)
        active = (d != 0.0) | (excess != 0.0)
        if not np.any(active):
            return tau
        M = np.asarray(mass_matrix, float)
        m_jj = (np.diag(M) if M.ndim == 2 else M)[self._v]
        damping = 2.0 * c.omega * np.abs(d) / c.margin
        tau[self._u] = -m_jj * (c.omega ** 2 * d + damping * qd + c.velocity_gain * excess)
        return tau
