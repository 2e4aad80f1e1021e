"""The 19-DoF control model against the data sheet (shared MODEL_DATA.md).

The expected figures below are typed in from the data sheet (degrees, N m, kg), not
read from dreamer.urdf, so that a wrong URDF value makes a test fail.
"""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.common.eigen_geometry import Quaternion

from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS

# Data sheet: joint limits (deg), axis in the parent joint frame, effort (N m).
SHEET_LIMITS_DEG = {
    "waist_yaw": (-90.0, 90.0),
    "hip_pitch": (-21.0, 50.0),
    "thorax_pitch": (-21.0, 50.0),
    "right_j0": (-80.0, 200.0),
    "right_j1": (-24.0, 150.0),
    "right_j2": (-85.0, 85.0),
    "right_j3": (-0.3, 132.8),
    "right_j4": (-49.4, 229.4),
    "right_j5": (-58.8, 58.8),
    "right_j6": (-60.0, 60.0),
}
SHEET_AXES = {
    "waist_yaw": (0, 0, 1),
    "hip_pitch": (0, 1, 0),
    "thorax_pitch": (0, 1, 0),
    "right_j0": (0, -1, 0),
    "right_j1": (-1, 0, 0),
    "right_j2": (0, 0, -1),
    "right_j3": (0, -1, 0),
    "right_j4": (0, 0, -1),
    "right_j5": (0, -1, 0),
    "right_j6": (-1, 0, 0),
}
SHEET_ARM_EFFORT = {
    "right_j0": 40.0, "right_j1": 40.0, "right_j2": 20.0, "right_j3": 20.0,
    "right_j4": 4.0, "right_j5": 8.0, "right_j6": 8.0,
}
# The sheet's conservative hardware velocity limits (deg/s), which dreamer.urdf says
# it uses for arm and torso.
SHEET_VELOCITY_DEG_S = {
    "waist_yaw": 25.0, "hip_pitch": 10.0, "thorax_pitch": 10.0,
    "right_j0": 30.0, "right_j1": 30.0, "right_j2": 50.0, "right_j3": 50.0,
    "right_j4": 150.0, "right_j5": 40.0, "right_j6": 40.0,
}
# Link masses (kg) the sheet gives for the child link of each joint.
SHEET_LINK_MASS = {
    "waist_yaw": 4.411, "hip_pitch": 4.934, "thorax_pitch": 6.534,
    "right_j0": 2.031, "right_j1": 0.566, "right_j2": 2.296, "right_j3": 0.223,
    "right_j4": 1.468, "right_j5": 0.278, "right_j6": 0.093,
}
SHEET_TOTAL_MASS = 70.0  # kg
HAND_OFFSET = 0.044  # m beyond the wrist along the forearm


@pytest.fixture(scope="module")
def model():
    return ControlModel()


def random_state(model, rng, small_tilt=0.3):
    """q with every 1-DoF joint uniform in its limits (wheels in [-pi, pi]), a random
    base orientation and position; v uniform in [-1, 1]."""
    plant = model.plant
    q = model.DefaultPositions()
    for name, j in model.indices.joints.items():
        lo, hi = j.lower, j.upper
        if not np.isfinite(lo):
            lo, hi = -math.pi, math.pi
        q[j.q] = rng.uniform(lo, hi)
    rpy = RollPitchYaw(rng.uniform(-small_tilt, small_tilt),
                       rng.uniform(-small_tilt, small_tilt), rng.uniform(-math.pi, math.pi))
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    plant.SetFreeBodyPose(ctx, model.base_body,
                          RigidTransform(rpy, rng.uniform(-1, 1, 3)))
    return plant.GetPositions(ctx), rng.uniform(-1, 1, model.nv)


def test_dimensions(model):
    assert model.nv == 19
    assert model.nq == 20
    assert model.plant.num_actuators() == 12
    assert model.plant.num_actuated_dofs() == 12
    assert model.U.shape == (12, 19)
    # Floating base: 7 positions, 6 velocities, and every other DoF is a named joint.
    assert len(model.indices.base_q) == 7 and len(model.indices.base_v) == 6
    assert len(ENCODER_JOINTS) + 6 == model.nv


def test_total_mass(model):
    m = model.plant.CalcTotalMass(model.context)
    # The sheet asks for "near 70 kg"; 10 % is the brief's bound.
    assert abs(m - SHEET_TOTAL_MASS) <= 0.10 * SHEET_TOTAL_MASS, m


def test_link_masses(model):
    plant = model.plant
    for joint_name, mass in SHEET_LINK_MASS.items():
        body = plant.GetJointByName(joint_name).child_body()
        # Sheet figures are given to 1 g; the URDF copies them exactly.
        assert body.default_mass() == pytest.approx(mass, abs=1e-6), joint_name
    assert plant.GetBodyByName("base_link").default_mass() == pytest.approx(32.7, abs=1e-6)


def test_mass_matrix_spd(model):
    rng = np.random.default_rng(0)
    plant, ctx = model.plant, model.plant.CreateDefaultContext()
    for _ in range(20):
        q, v = random_state(model, rng)
        plant.SetPositions(ctx, q)
        plant.SetVelocities(ctx, v)
        M = plant.CalcMassMatrix(ctx)
        # Symmetry to round-off: entries are O(70) kg m^2 at most, 1e-12 relative.
        assert np.max(np.abs(M - M.T)) <= 1e-12 * np.max(np.abs(M))
        w = np.linalg.eigvalsh(0.5 * (M + M.T))
        # Positive definite: the smallest eigenvalue (the lightest link's rotor-free
        # inertia, ~1e-5 kg m^2 for the wrist) must be well above round-off of the
        # largest (~1e2 * 1e-16).
        assert w[0] > 1e-8 * w[-1], (w[0], w[-1])
        np.linalg.cholesky(M)


def test_joint_limits_match_sheet(model):
    plant = model.plant
    for name, (lo_deg, hi_deg) in SHEET_LIMITS_DEG.items():
        j = plant.GetJointByName(name)
        lo, hi = math.degrees(j.position_lower_limits()[0]), math.degrees(j.position_upper_limits()[0])
        # URDF values are radians to ~16 digits: 1e-6 deg is far below any typo.
        assert lo == pytest.approx(lo_deg, abs=1e-6), name
        assert hi == pytest.approx(hi_deg, abs=1e-6), name
        # And the indices module reads the same limits.
        assert model.indices.joints[name].lower == j.position_lower_limits()[0]
        assert model.indices.joints[name].upper == j.position_upper_limits()[0]
    for name in ("wheel_0", "wheel_1", "wheel_2"):
        j = plant.GetJointByName(name)
        assert np.isinf(j.position_lower_limits()[0]) and np.isinf(j.position_upper_limits()[0])


def test_joint_axes_match_sheet(model):
    plant = model.plant
    for name, axis in SHEET_AXES.items():
        np.testing.assert_allclose(plant.GetJointByName(name).revolute_axis(), axis,
                                   atol=1e-12, err_msg=name)


def test_velocity_limits_match_sheet(model):
    plant = model.plant
    for name, deg_s in SHEET_VELOCITY_DEG_S.items():
        j = plant.GetJointByName(name)
        assert math.degrees(j.velocity_upper_limits()[0]) == pytest.approx(deg_s, abs=1e-6)
        assert math.degrees(j.velocity_lower_limits()[0]) == pytest.approx(-deg_s, abs=1e-6)


def test_actuators(model):
    plant = model.plant
    actuators = [plant.get_joint_actuator(a) for a in plant.GetJointActuatorIndices()]
    assert len(actuators) == 12
    assert sorted(a.joint().name() for a in actuators) == sorted(ACTUATED_JOINTS)
    by_joint = {a.joint().name(): a for a in actuators}
    for name in ACTUATED_JOINTS:
        assert by_joint[name].name() == f"{name}_motor"
        assert by_joint[name].effort_limit() > 0
    for name, effort in SHEET_ARM_EFFORT.items():
        assert by_joint[name].effort_limit() == pytest.approx(effort, abs=1e-9), name
    # The wire drives the thorax: it has no motor.
    assert "thorax_pitch" not in by_joint
    # RobotIndices' effort limits follow ACTUATED_JOINTS order.
    np.testing.assert_array_equal(
        model.indices.effort_limits, [by_joint[n].effort_limit() for n in ACTUATED_JOINTS])


def test_actuation_matrix_selects_actuated_velocities(model):
    plant, U, idx = model.plant, model.U, model.indices
    # Exactly one 1 per row, at the v index of that motor's joint (read from the
    # joint itself, not from RobotIndices).
    assert set(np.unique(U)) <= {0.0, 1.0}
    np.testing.assert_array_equal(U.sum(axis=1), np.ones(12))
    for row, name in enumerate(ACTUATED_JOINTS):
        assert U[row, plant.GetJointByName(name).velocity_start()] == 1.0
    unactuated = list(idx.base_v) + [plant.GetJointByName("thorax_pitch").velocity_start()]
    assert not U[:, unactuated].any()
    # Drake's actuation matrix B (nv x nu) maps the plant's u to generalized forces;
    # U^T must equal B with its columns reordered into ACTUATED_JOINTS order.
    B = plant.MakeActuationMatrix()
    assert B.shape == (19, 12)
    np.testing.assert_array_equal(U.T, B[:, idx.u_order])
    # And the reordering helper gives the same generalized force.
    tau = np.random.default_rng(1).normal(size=12)
    np.testing.assert_allclose(B @ idx.motor_torques_to_plant_u(tau), U.T @ tau, atol=0)


def test_hand_frame(model):
    plant, ctx = model.plant, model.plant.CreateDefaultContext()
    hand = plant.GetFrameByName("hand")
    wrist = plant.GetJointByName("right_j6").child_body().body_frame()
    # In the wrist frame: 0.044 m along -z (the forearm runs from the wrist towards
    # the elbow along +z of the forearm frame, so "beyond the wrist" is -z).
    X_WrH = hand.CalcPose(ctx, wrist)
    np.testing.assert_allclose(X_WrH.translation(), [0, 0, -HAND_OFFSET], atol=1e-12)
    # At the zero posture the arm hangs down: the hand is 0.044 m straight below the
    # wrist, and on the line elbow -> wrist extended.
    p_hand = hand.CalcPoseInWorld(ctx).translation()
    p_wrist = wrist.CalcPoseInWorld(ctx).translation()
    np.testing.assert_allclose(p_hand - p_wrist, [0, 0, -HAND_OFFSET], atol=1e-12)
    # At random arm angles with the wrist pitch/yaw at zero, the hand stays on the
    # forearm's line, 0.044 m beyond the wrist.
    rng = np.random.default_rng(2)
    elbow = plant.GetJointByName("right_j3").frame_on_child()
    for _ in range(5):
        q, _ = random_state(model, rng)
        for n in ("right_j5", "right_j6"):
            q[model.indices.joints[n].q] = 0.0
        plant.SetPositions(ctx, q)
        p_h = hand.CalcPoseInWorld(ctx).translation()
        p_w = wrist.CalcPoseInWorld(ctx).translation()
        p_e = elbow.CalcPoseInWorld(ctx).translation()
        d = (p_w - p_e) / np.linalg.norm(p_w - p_e)
        np.testing.assert_allclose(p_h, p_w + HAND_OFFSET * d, atol=1e-9)


def test_standing_pose_heights(model):
    """The sheet's resulting heights: waist/hip axis ~0.92 m, thorax axis ~1.06 m,
    shoulder ~1.29 m (the sheet rounds to 1 cm; 1.5 cm allowed)."""
    plant, ctx = model.plant, model.plant.CreateDefaultContext()
    plant.SetPositions(ctx, model.DefaultPositions())
    z = lambda joint: plant.GetJointByName(joint).frame_on_child().CalcPoseInWorld(
        ctx).translation()[2]
    assert z("hip_pitch") == pytest.approx(0.92, abs=0.015)
    assert z("thorax_pitch") == pytest.approx(1.06, abs=0.015)
    assert z("right_j0") == pytest.approx(1.29, abs=0.015)
