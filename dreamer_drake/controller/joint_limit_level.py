"""Joint position limits inside the task hierarchy: an acceleration bound per joint,
enforced as a top level by saturating the joints that the hierarchy would drive past it
(saturation in the null space, after Flacco, De Luca and Khatib 2012, here in torque
form and with a per-tick active set).

Why: the tasks do not know the joint range. A CoM task whose goal needs more lean than
the hip has (a steep ramp, a tilted platform) drives the hip into its hard stop; there
the model still predicts that the hip moves, so the hierarchy keeps asking the stopped
joint for the CoM acceleration and the joints that could still help (the arm) are never
given it (measured: the 7 deg climb folded the arm into its stops; the balance on the
tilting platform put the posture 1.7 rad off). The repelling guard
(joint_limit_guard.py) keeps the joint off the stop, but from outside the hierarchy: its
torque fights the tasks instead of redistributing them.

The bound: each limited joint may accelerate towards its limit at most as much as a
critically damped approach to a point `margin` inside it allows,

    qdd_max = omega^2 (q_max - margin - q) - 2 omega qd,
    qdd_min = omega^2 (q_min + margin - q) - 2 omega qd,

which is far out of the way (~400 rad/s^2 a radian away with omega 20) except near the
limit or approaching it fast.

Per tick: run the hierarchy; where the model's predicted acceleration of a joint
(constrained dynamics under the hierarchy's torque) is past its bound, prescribe that
joint's acceleration at the bound in a level above all the skill's levels, and run the
hierarchy again (the tasks are then realised by the other joints, in the null space of
the saturated ones); repeat until no joint is past its bound or `max_passes` is reached.
The active set starts empty every tick, so a joint is released the tick its tasks no
longer push it to the limit (an active set carried from tick to tick chatters).

Limited joints: the waist, the hip (the thorax follows it on the wire, with the same
range) and the arm; not the wheels (continuous).
"""

from dataclasses import dataclass

import numpy as np

from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS


@dataclass
class JointLimitLevelConfig:
    # On or off (off by default: on the scenarios that lean into their stops, the
    # tilting platform and the steep climbs, it did not help yet; docs/experiments.md).
    enabled: bool = False
    # The bound holds each joint this far inside its position limit (rad), so that the
    # plant's hard stop (whose force the model does not know) is not met.
    margin: float = 0.03
    # Natural frequency of the critically damped approach to the bound (rad/s).
    omega: float = 20.0
    # Hierarchy passes per tick at most (the first without any joint saturated). A
    # joint still past its bound after the last pass is left to the hard stop.
    max_passes: int = 4

    def Validate(self, where="joint_limits") -> None:
        if not (np.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"{where}.margin: must be >= 0 rad, got {self.margin}")
        if not (np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f"{where}.omega: must be > 0 rad/s, got {self.omega}")
        if not (isinstance(self.max_passes, int) and self.max_passes >= 1):
            raise ValueError(f"{where}.max_passes: must be an integer >= 1, "
                             f"got {self.max_passes!r}")


class JointLimitLevel:
    """Acceleration bounds of the limited joints and the check of a predicted qdd."""

    # Predicted accelerations within this of the bound are not a violation (rad/s^2):
    # a saturated joint's prediction meets its bound to rounding.
    TOLERANCE = 1e-6

    def __init__(self, model, config: JointLimitLevelConfig | None = None):
        self.config = config or JointLimitLevelConfig()
        self.config.Validate()
        joints = [model.indices.joints[n] for n in UPPER_BODY_JOINTS]
        self.names = tuple(UPPER_BODY_JOINTS)
        self.q_idx = np.array([j.q for j in joints])
        self.v_idx = np.array([j.v for j in joints])
        self.lower = np.array([j.lower for j in joints])
        self.upper = np.array([j.upper for j in joints])
        if np.any(self.upper - self.lower <= 2 * self.config.margin):
            raise ValueError("joint_limits.margin: leaves no range for a joint, "
                             f"{self.config.margin} rad")

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def Bounds(self, q, v):
        """(qdd_min, qdd_max) of the limited joints at the state."""
        w, d = self.config.omega, self.config.margin
        qj, vj = q[self.q_idx], v[self.v_idx]
        hi = w * w * (self.upper - d - qj) - 2.0 * w * vj
        lo = w * w * (self.lower + d - qj) - 2.0 * w * vj
        return lo, hi

    def Violations(self, qdd, bounds, saturated: dict) -> dict:
        """{k: bound} of the limited joints (index k in self.names) not yet saturated
        whose predicted acceleration qdd (nv) is past their bound."""
        lo, hi = bounds
        a = qdd[self.v_idx]
        out = {}
        for k in np.flatnonzero((a > hi + self.TOLERANCE) | (a < lo - self.TOLERANCE)):
            k = int(k)
            if k not in saturated:
                out[k] = float(hi[k] if a[k] > hi[k] else lo[k])
        return out

    def Rows(self, nv: int, saturated: dict):
        """(J, qdd) of the saturated joints' level: J selects their velocities."""
        keys = sorted(saturated)
        J = np.zeros((len(keys), nv))
        J[np.arange(len(keys)), self.v_idx[keys]] = 1.0
        return J, np.array([saturated[k] for k in keys])
