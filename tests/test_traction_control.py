"""Traction control (controller/traction_control.py): the slip it sees is the wheel's
speed beyond what the base's motion rolls it at, zero for a state that satisfies the
rolling constraints, and its torque opposes the slip beyond the dead band."""

import numpy as np
import pytest

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller.traction_control import SLIP_DEADBAND, TractionControl
from dreamer_drake.estimator.harness import HOLD_POSTURE
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS

FLAT = np.tile([0.0, 0.0, 1.0], 3)


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def rows_at(model, q, v):
    ctx = model.plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    return MakeDreamerConstraints(model).Calc(ctx, FLAT)


def test_slip_is_the_wheel_speed_beyond_rolling(model):
    tc = TractionControl(model)
    q = model.DefaultPositions(joints=HOLD_POSTURE)
    rng = np.random.default_rng(5)
    v = rng.normal(0, 0.3, model.nv)
    rows = rows_at(model, q, v)
    v = v - np.linalg.pinv(rows.J) @ (rows.J @ v)  # a state that rolls
    rows = rows_at(model, q, v)
    assert np.abs(tc.Slip(rows, v)).max() < 1e-9
    assert np.all(tc.Torque(tc.Slip(rows, v), 0.5) == 0.0)
    for i, wheel in enumerate(WHEEL_JOINTS):
        spun = v.copy()
        spun[model.indices.joints[wheel].v] += 4.0  # the wheel spins 4 rad/s faster
        slip = tc.Slip(rows_at(model, q, spun), spun)
        assert slip[i] == pytest.approx(4.0, rel=1e-9)
        assert np.abs(np.delete(slip, i)).max() < 1e-9
        tau = tc.Torque(slip, 0.5)
        k = ACTUATED_JOINTS.index(wheel)
        assert tau[k] == pytest.approx(-0.5 * (4.0 - SLIP_DEADBAND))
        assert np.count_nonzero(tau) == 1
