"""Motor torque limits inside the task hierarchy: a motor that level k drives past its
limit is held at the limit for level k and the levels below it, and the hierarchy runs
again (saturation in the null space, after Flacco, De Luca and Khatib 2012, here on the
torques), in the per-tick active set of the joint-limit and contact-force levels
(whole_body_control.py, _ActiveSet). The levels above k keep their torque.

Why: the torque limiter (torque_limits.py) keeps the priorities by scaling whole
levels, so one motor over its limit takes a level's torque on every motor with it.
Held at its limit, the motor's torque is fixed and level k and those below are
realised, as far as they can be, by the other motors; the limiter then rarely acts.

The row of motor j: e_j^T tau = +-limit_j, in the hierarchy's torque-space form
G phi* tau = r with G = e_j^T phi*^-1 (phi* invertible with all constraints on; where
it is singular, phi*^+ holds the row up to the torques the constraints absorb). It is
inserted into the hierarchy just above level k as a level of its own (Algorithm 1 with
J* = G N*_k), so the levels above are untouched.

A motor already past its limit in the held rows above the skill's levels (joint
limits, contact bounds) is left to the torque limiter.
"""

from dataclasses import dataclass

import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS


@dataclass
class TorqueLimitLevelConfig:
    # On or off (off by default; docs/experiments.md, "Options no scenario turns on",
    # has what it measured).
    enabled: bool = False
    # Hierarchy passes per tick at most (the first without any motor held). A motor
    # still past its limit after the last pass is left to the torque limiter.
    max_passes: int = 4

    def Validate(self, where="torque_limits") -> None:
        if not (isinstance(self.max_passes, int) and self.max_passes >= 1):
            raise ValueError(f"{where}.max_passes: must be an integer >= 1, "
                             f"got {self.max_passes!r}")


class TorqueLimitLevel:
    """The motors' torque bounds and the check of the hierarchy's torque."""

    # Torques within this of the limit are not a violation (N m).
    TOLERANCE = 1e-6

    def __init__(self, limits: np.ndarray, config: TorqueLimitLevelConfig | None = None):
        self.config = config or TorqueLimitLevelConfig()
        self.config.Validate()
        self.limits = np.asarray(limits, float)

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def Violations(self, prefix, level_torques, held: dict) -> dict:
        """{motor: (k, the limit with the torque's sign)} of the motors not yet held that
        level k is the first to drive past their limit: the cumulative torque of the
        held rows above the skill (prefix, or None) and the levels down to k."""
        total = np.zeros_like(self.limits) if prefix is None else np.asarray(prefix, float)
        out = {}
        ok = np.abs(total) <= self.limits + self.TOLERANCE
        for k, tau_k in enumerate(level_torques):
            total = total + tau_k
            over = ok & (np.abs(total) > self.limits + self.TOLERANCE)
            for j in np.flatnonzero(over):
                j = int(j)
                if j not in held and j not in out:
                    out[j] = (k, float(np.sign(total[j]) * self.limits[j]))
        return out

    @staticmethod
    def ByLevel(held: dict) -> dict:
        """{level k: {motor: limit}} of the held motors."""
        out = {}
        for j, (k, value) in held.items():
            out.setdefault(k, {})[j] = value
        return out

    @staticmethod
    def Rows(dyn, motors: dict):
        """(G, r) of held motors {motor: limit} in the torque-space form."""
        keys = sorted(motors)
        return dyn.phi_star_pinv[keys], np.array([motors[j] for j in keys])

    @staticmethod
    def Names(held: dict) -> tuple:
        return tuple(ACTUATED_JOINTS[j] for j in sorted(held))
