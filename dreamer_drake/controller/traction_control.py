"""Traction control: a damper on each wheel's slip, outside the task hierarchy.

The hierarchy's model assumes the wheels roll (the rolling rows of J_c, J_roll v = 0),
so nothing in it sees a wheel that spins on its rollers: a wheel unloaded where the
ramp meets the floor keeps its torque and, with an estimate whose base velocity does
not come from the wheels alone, nothing slows it down (measured on the 7 deg climb with
the accelerometer-aided velocity: wheel 0 spun up to 1850 rad/s under 5-11 N m).

Wheel i's slip is its rolling row applied to the state, s_i = J_roll,i v (m/s at the
contact, along the rolling direction; 0 for a state that satisfies the constraint,
e.g. a base velocity taken from the wheels alone). The term
    tau_i = -slip_damping dz(s_i / (dJ_roll,i / d qd_i)),
is a damper on the wheel-speed equivalent of the slip (rad/s, dz a dead band of
SLIP_DEADBAND): it acts only where the state says the wheel is not rolling, in the
direction that makes it roll again.
"""

import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS


# Slip ignored (rad/s of wheel speed, 1 cm/s at the rim): an estimate's base velocity
# and its wheels' speeds disagree by a few mm/s without any slip (the accelerometer-
# aided velocity), and a state that satisfies the constraint exactly gives no torque.
SLIP_DEADBAND = 0.1


class TractionControl:
    def __init__(self, model):
        self._wheel_v = model.indices.v_indices(WHEEL_JOINTS)
        self._motor = np.array([ACTUATED_JOINTS.index(w) for w in WHEEL_JOINTS])
        self._row_names = [f"{w}_rolling" for w in WHEEL_JOINTS]

    def Slip(self, rows, v) -> np.ndarray:
        """Per wheel (WHEEL_JOINTS order) the wheel-speed equivalent of the slip (rad/s);
        NaN for a wheel whose rolling row is not active."""
        out = np.full(len(WHEEL_JOINTS), np.nan)
        for i, name in enumerate(self._row_names):
            if name in rows.names:
                row = rows.J[rows.names.index(name)]
                c = row[self._wheel_v[i]]
                if abs(c) > 1e-9:
                    out[i] = float(row @ v) / c
        return out

    def Torque(self, slip, slip_damping: float) -> np.ndarray:
        """Motor torques (ACTUATED_JOINTS order) for the wheels' slip (Slip()); only the
        wheels' entries nonzero, and exactly zero for a slip under SLIP_DEADBAND."""
        tau = np.zeros(len(ACTUATED_JOINTS))
        if slip_damping > 0:
            slip = np.where(np.isfinite(slip), slip, 0.0)
            excess = np.sign(slip) * np.maximum(np.abs(slip) - SLIP_DEADBAND, 0.0)
            tau[self._motor] = -slip_damping * excess
        return tau
