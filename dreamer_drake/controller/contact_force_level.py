"""Unilateral wheel contacts inside the task hierarchy: each wheel's normal force held
at a least compression, and optionally its traction inside the friction cone, enforced
as a top level with a per-tick active set, like the joint position limits
(joint_limit_level.py).

Why: the constrained dynamics (dynamics/constrained_dynamics.py) take each wheel's
normal constraint as bilateral, so the model lets the ground pull on a wheel. At the
kink of the 16 deg ramp it did: the model's front wheel had up to 460 N of adhesion
where the plant's pressed 170-390 N (docs/experiments.md, "Slope climbing at 16 deg"). The hierarchy then planned
a motion that only a ramp pulling on the wheel gives, and in the plant the base stopped.

The force. lambda_c is affine in the motor torques (ConstrainedDynamics.constraint_force_map),
    lambda_c = L tau + l0,   L = Lambda_c J_c A^-1 U^T,
with the model's sign (A qdd + b + g + J_c^T lambda_c = U^T tau): the ground pushes
wheel i along its normal with -lambda_n,i, so compression is lambda_n,i < 0.

The bounds, with the wheel's load N_i = -lambda_n,i and its traction F_i = -lambda_r,i
(the rolling row's force, along the rolling direction; an omni wheel's rollers carry
none along its axle):
    N_i >= min_normal_force,        |F_i| <= friction N_i.
Per tick: run the hierarchy; where its torque puts a wheel past a bound, prescribe the
bound (N_i = min_normal_force, or F_i = sign(F_i) friction N_i: both linear in lambda_c)
in a level above all the skill's levels, and run the hierarchy again. The wheel's load
then comes from the motion (12 motors drive the 12 constrained degrees of freedom, so
no torque changes a wheel's load without changing the motion): the tasks whose motion
needed the adhesion lose that part of it, at their priority.

The motors' limits: the torque limiter (torque_limits.py) gives the held rows first
priority, so rows that alone need more than a motor gives leave nothing for the
skill's levels (measured at the hip's stop on the 16 deg ramp: every level scaled to
0). With within_torque_limits a bound whose rows would need that is let go for the
tick instead, and the bounds held before it stay.

In the hierarchy's torque-space form (whole_body_control.py) a level is a map G with
xdd = G phi* tau + a; the force rows are L tau, so G = L phi*^-1 (phi* is invertible with
all seven constraints on). Where phi* is singular (a constraint switched off), G = L
phi*^+ drops the part of L that acts through torques the constraints absorb without
motion; the rows are then met only up to that part.
"""

from dataclasses import dataclass
import math

import numpy as np

from dreamer_drake.model.robot_indices import WHEEL_JOINTS


@dataclass
class ContactForceLevelConfig:
    # On or off (off by default; docs/experiments.md, "Options no scenario turns on",
    # has what it measured).
    enabled: bool = False
    # The least compression each wheel's normal force is held at (N). The model's
    # wheel loads differ from the plant's by up to ~100 N where both have all wheels
    # down, so a margin above zero keeps the plant's wheels down too.
    min_normal_force: float = 50.0
    # The friction coefficient that bounds each wheel's traction (abs(F_i) <= friction
    # x N_i); take it under the terrain's, the model knows neither the rollers' slip
    # nor the terrain. .inf: the traction is not bounded.
    friction: float = math.inf
    # Hold a bound only where the motors can: a bound whose rows alone need more than
    # the torque limits is let go for the tick (the bounds held before it stay).
    within_torque_limits: bool = True
    # Hierarchy passes per tick at most (the first without any bound held). A bound
    # still violated after the last pass is left as the hierarchy gave it.
    max_passes: int = 4

    def Validate(self, where="contact_forces") -> None:
        if not (np.isfinite(self.min_normal_force) and self.min_normal_force >= 0):
            raise ValueError(f"{where}.min_normal_force: must be >= 0 N, "
                             f"got {self.min_normal_force}")
        if not self.friction > 0:
            raise ValueError(f"{where}.friction: must be > 0 (.inf: unbounded), "
                             f"got {self.friction}")
        if not (isinstance(self.max_passes, int) and self.max_passes >= 1):
            raise ValueError(f"{where}.max_passes: must be an integer >= 1, "
                             f"got {self.max_passes!r}")


class ContactForceLevel:
    """The wheels' force bounds and the check of a predicted lambda_c. A held bound is
    keyed (wheel, "normal") or (wheel, "traction"); its value is the row c^T lambda_c = t
    it prescribes, as (c, t)."""

    # Forces within this of the bound are not a violation (N): a held bound's
    # prediction meets it to rounding.
    TOLERANCE = 1e-6

    def __init__(self, config: ContactForceLevelConfig | None = None):
        self.config = config or ContactForceLevelConfig()
        self.config.Validate()

    @property
    def enabled(self) -> bool:
        return self.config.enabled

    def Violations(self, constraint_forces, names, held: dict) -> dict:
        """{key: (c, t)} of the bounds not yet held that constraint_forces (lambda_c,
        ordered as the constraint rows `names`) violates. A wheel whose normal row is
        off (not in names) has no bound."""
        cfg, lam, out = self.config, constraint_forces, {}
        for wheel, joint in enumerate(WHEEL_JOINTS):
            if f"{joint}_normal" not in names:
                continue
            n = names.index(f"{joint}_normal")
            load = -lam[n]
            if (wheel, "normal") not in held and \
                    load < cfg.min_normal_force - self.TOLERANCE:
                c = np.zeros(len(names))
                c[n] = 1.0
                out[(wheel, "normal")] = (c, -cfg.min_normal_force)
                load = cfg.min_normal_force  # what the held row will give it
            if (not math.isfinite(cfg.friction) or (wheel, "traction") in held
                    or f"{joint}_rolling" not in names):
                continue
            r = names.index(f"{joint}_rolling")
            traction = -lam[r]
            if abs(traction) > cfg.friction * load + self.TOLERANCE:
                # F_i - sign(F_i) friction N_i = 0:  -lambda_r + sign friction lambda_n = 0
                c = np.zeros(len(names))
                c[r] = -1.0
                c[n] = math.copysign(cfg.friction, traction)
                out[(wheel, "traction")] = (c, 0.0)
        return out

    def Rows(self, dyn, held: dict):
        """(G, r) of the held bounds' level in the torque-space form: G phi* tau = r is
        c^T lambda_c(tau) = t for each held bound (c, t)."""
        C = np.array([held[k][0] for k in sorted(held)])
        t = np.array([held[k][1] for k in sorted(held)])
        L, l0 = dyn.constraint_force_map
        return C @ L @ dyn.phi_star_pinv, t - C @ l0

    @staticmethod
    def Names(held: dict) -> tuple:
        """The held bounds as names, e.g. 'wheel_1.normal'."""
        return tuple(f"{WHEEL_JOINTS[w]}.{kind}" for w, kind in sorted(held))
