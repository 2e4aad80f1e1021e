"""Constraint rows (docs/design.md section 3) against finite differences of the kinematics
they describe, at random states on flat and sloped terrain.

Finite differences move the state along q(t) = normalize(q + t N(q) v) (N(q) =
plant.MapVelocityToQDot, the quaternion renormalized), central differences with step
H. Quaternion renormalization changes q by O(t^2) symmetrically in +-t, so the central
difference keeps its O(H^2) truncation error. With |v| ~ 1 rad/s, lengths ~1 m and
H = 1e-5 s: truncation ~H^2 * |d3p/dt3| ~ 1e-10, round-off ~1e-16 / H ~ 1e-11, both
four orders below the 1e-6 relative tolerance the issue asks for, so a genuinely
wrong row (an error of a few percent of a term) fails by orders of magnitude.
"""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import WHEEL_JOINTS

H = 1e-5  # s, central-difference step
REL_TOL = 1e-6  # the tolerance, relative to the size of the compared quantity
SLOPE = math.radians(16.0)
N_STATES = 8  # random states per terrain case


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture
def cset(model):
    return MakeDreamerConstraints(model)


def tilted(azimuth, angle=SLOPE):
    """Unit normal tilted by `angle` from +z towards the ground direction `azimuth`."""
    return np.array([math.sin(angle) * math.cos(azimuth),
                     math.sin(angle) * math.sin(azimuth), math.cos(angle)])


def terrain_cases():
    flat = np.tile([0.0, 0.0, 1.0], (3, 1))
    slope = np.tile(tilted(math.radians(200.0)), (3, 1))  # a ramp rising along ~+x
    per_wheel = np.array([tilted(0.3), tilted(2.5), tilted(-1.9, math.radians(8.0))])
    return {"flat": flat, "slope16": slope, "per_wheel": per_wheel}


def random_state(model, rng, tilt=0.25, vscale=1.0):
    """Joints uniform in their limits (wheels in [-pi, pi]), base with roll/pitch up to
    `tilt` rad, any yaw, anywhere near the origin; v uniform in [-vscale, vscale]."""
    plant = model.plant
    q = model.DefaultPositions()
    for j in model.indices.joints.values():
        lo, hi = (j.lower, j.upper) if np.isfinite(j.lower) else (-math.pi, math.pi)
        q[j.q] = rng.uniform(lo, hi)
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    rpy = RollPitchYaw(rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt),
                       rng.uniform(-math.pi, math.pi))
    plant.SetFreeBodyPose(ctx, model.base_body, RigidTransform(rpy, rng.uniform(-1, 1, 3)))
    return plant.GetPositions(ctx), rng.uniform(-vscale, vscale, model.nv)


def advance(model, ctx, q, v, t):
    """q(t) = q + t N(q) v with the base quaternion renormalized."""
    plant = model.plant
    plant.SetPositions(ctx, q)
    qdot = plant.MapVelocityToQDot(ctx, v)
    qt = q + t * qdot
    iq = model.indices.base_q[:4]
    qt[iq] /= np.linalg.norm(qt[iq])
    return qt


def central_difference(model, q, v, f):
    """d/dt f(context at q(t)) at t = 0, f evaluated with the state's v set."""
    plant = model.plant
    ctx = plant.CreateDefaultContext()
    values = []
    for t in (H, -H):
        qt = advance(model, ctx, q, v, t)
        plant.SetPositions(ctx, qt)
        plant.SetVelocities(ctx, v)
        values.append(np.asarray(f(ctx), float))
    return (values[0] - values[1]) / (2 * H)


def set_state(model, q, v):
    ctx = model.plant.CreateDefaultContext()
    model.plant.SetPositions(ctx, q)
    model.plant.SetVelocities(ctx, v)
    return ctx


def row(stack, name):
    return stack.names.index(name)


@pytest.mark.parametrize("terrain", list(terrain_cases()))
def test_rolling_rows_match_contact_point_velocity(model, cset, terrain):
    normals = terrain_cases()[terrain]
    rng = np.random.default_rng(10)
    plant = model.plant
    for _ in range(N_STATES):
        q, v = random_state(model, rng)
        ctx = set_state(model, q, v)
        stack = cset.Calc(ctx, normals)
        for i, wheel in enumerate(WHEEL_JOINTS):
            k = stack.kinematics.wheel(i)
            body = model.wheel_bodies[i]
            # The wheel's material point that coincides with the contact point now.
            p_F = plant.EvalBodyPoseInWorld(ctx, body).inverse() @ k.contact
            v_m = central_difference(
                model, q, v, lambda c: plant.EvalBodyPoseInWorld(c, body) @ p_F)
            expected = k.rolling_dir @ v_m
            got = stack.J[row(stack, f"{wheel}_rolling")] @ v
            assert abs(got - expected) <= REL_TOL * np.linalg.norm(v_m), (terrain, wheel)
            # The row is also the Jacobian the kinematics reports.
            np.testing.assert_allclose(k.J_contact @ v, v_m, atol=REL_TOL * np.linalg.norm(v_m))


@pytest.mark.parametrize("terrain", list(terrain_cases()))
def test_normal_rows_match_wheel_centre_velocity(model, cset, terrain):
    normals = terrain_cases()[terrain]
    rng = np.random.default_rng(11)
    plant = model.plant
    for _ in range(N_STATES):
        q, v = random_state(model, rng)
        ctx = set_state(model, q, v)
        stack = cset.Calc(ctx, normals)
        for i, wheel in enumerate(WHEEL_JOINTS):
            body = model.wheel_bodies[i]
            v_C = central_difference(
                model, q, v, lambda c: plant.EvalBodyPoseInWorld(c, body).translation())
            expected = normals[i] @ v_C
            got = stack.J[row(stack, f"{wheel}_normal")] @ v
            assert abs(got - expected) <= REL_TOL * np.linalg.norm(v_C), (terrain, wheel)


def test_wire_row(model, cset):
    rng = np.random.default_rng(12)
    q, v = random_state(model, rng)
    stack = cset.Calc(set_state(model, q, v), terrain_cases()["flat"])
    hip, thorax = (model.indices.joints[n].v for n in ("hip_pitch", "thorax_pitch"))
    expected = np.zeros(model.nv)
    expected[hip], expected[thorax] = 1.0, -1.0
    np.testing.assert_array_equal(stack.J[row(stack, "wire")], expected)
    assert stack.Jdot_v[row(stack, "wire")] == 0.0


@pytest.mark.parametrize("terrain", list(terrain_cases()))
def test_jdot_v_matches_finite_difference_of_J_v(model, cset, terrain):
    """J̇v = d/dt (J(q(t)) v) at fixed v (the terrain normals are fixed)."""
    normals = terrain_cases()[terrain]
    rng = np.random.default_rng(13)
    for _ in range(N_STATES):
        # Larger velocities make the quadratic J̇v terms dominate over round-off.
        q, v = random_state(model, rng, vscale=2.0)
        stack = cset.Calc(set_state(model, q, v), normals)
        fd = central_difference(model, q, v, lambda c: cset.Calc(c, normals).J @ v)
        # Scale: the largest J̇v component, at least 1 m/s^2 (|v| ~ 2 and lengths
        # ~1 m make the terms O(1..10) m/s^2; FD error ~1e-9 of that).
        scale = max(1.0, np.max(np.abs(stack.Jdot_v)))
        err = np.abs(stack.Jdot_v - fd)
        assert np.max(err) <= REL_TOL * scale, (terrain, dict(zip(stack.names, err)))


def test_jdot_v_is_not_trivially_zero(model, cset):
    """Guard for the test above: at a generic state the rolling and normal J̇v terms
    are O(1) m/s^2, so agreement to 1e-6 is not agreement of two zeros."""
    rng = np.random.default_rng(14)
    q, v = random_state(model, rng, vscale=2.0)
    stack = cset.Calc(set_state(model, q, v), terrain_cases()["per_wheel"])
    wheel_rows = [i for i, n in enumerate(stack.names) if n != "wire"]
    assert np.min(np.abs(stack.Jdot_v[wheel_rows])) > 1e-3


def test_switch_wheel_rows_off_and_on(model, cset):
    rng = np.random.default_rng(15)
    q, v = random_state(model, rng)
    ctx = set_state(model, q, v)
    normals = terrain_cases()["per_wheel"]
    full = cset.Calc(ctx, normals)
    assert full.J.shape == (7, 19) and full.Jdot_v.shape == (7,)
    assert full.names == ["wire", "wheel_0_rolling", "wheel_1_rolling", "wheel_2_rolling",
                          "wheel_0_normal", "wheel_1_normal", "wheel_2_normal"]
    cset.SetActive("wheel_1_rolling", False)
    cset.SetActive("wheel_1_normal", False)
    assert not cset.IsActive("wheel_1_rolling") and cset.IsActive("wheel_0_normal")
    off = cset.Calc(ctx, normals)
    keep = [n for n in full.names if not n.startswith("wheel_1")]
    assert off.names == keep
    sel = [full.names.index(n) for n in keep]
    assert off.J.shape == (5, 19)
    np.testing.assert_array_equal(off.J, full.J[sel])
    np.testing.assert_array_equal(off.Jdot_v, full.Jdot_v[sel])
    assert cset.active_names() == keep
    cset.SetActive("wheel_1_rolling", True)
    cset.SetActive("wheel_1_normal", True)
    on = cset.Calc(ctx, normals)
    assert on.names == full.names
    np.testing.assert_array_equal(on.J, full.J)
    np.testing.assert_array_equal(on.Jdot_v, full.Jdot_v)
    # Everything off: an empty stack of the right width.
    for n in cset.names:
        cset.SetActive(n, False)
    empty = cset.Calc(ctx, normals)
    assert empty.J.shape == (0, 19) and empty.Jdot_v.shape == (0,)
    with pytest.raises(KeyError, match="wheel_7"):
        cset.SetActive("wheel_7_normal", False)


def test_contact_geometry_standing_on_flat_ground(model, cset):
    plant = model.plant
    normals = terrain_cases()["flat"]
    R = 0.101  # data sheet wheel radius (m)
    rng = np.random.default_rng(16)
    poses = [RigidTransform()] + [
        RigidTransform(RotationMatrix.MakeZRotation(rng.uniform(-math.pi, math.pi)),
                       [rng.uniform(-2, 2), rng.uniform(-2, 2), 0.0]) for _ in range(3)]
    for pose in poses:
        q = model.DefaultPositions(base_pose=pose)
        # Wheel angles must not matter: the wheel is a circle.
        for w in WHEEL_JOINTS:
            q[model.indices.joints[w].q] = rng.uniform(-math.pi, math.pi)
        ctx = set_state(model, q, np.zeros(model.nv))
        stack = cset.Calc(ctx, normals)
        for i in range(3):
            k = stack.kinematics.wheel(i)
            # Pure geometry, exact to round-off (1e-12 m).
            assert abs(k.contact[2]) < 1e-12
            np.testing.assert_allclose(k.contact[:2], k.centre[:2], atol=1e-12)
            assert k.centre[2] == pytest.approx(R, abs=1e-12)
            # Axle radial and horizontal, rolling direction horizontal and tangential.
            radial = k.centre[:2] - pose.translation()[:2]
            radial /= np.linalg.norm(radial)
            np.testing.assert_allclose(k.axle[:2], radial, atol=1e-12)
            assert abs(k.axle[2]) < 1e-12
            assert abs(k.rolling_dir @ k.axle) < 1e-12 and abs(k.rolling_dir[2]) < 1e-12
            assert np.linalg.norm(k.centre[:2] - pose.translation()[:2]) == pytest.approx(
                0.24, abs=1e-12)
        # At rest every row's J̇v vanishes.
        np.testing.assert_allclose(stack.Jdot_v, 0, atol=1e-15)


def test_contact_geometry_on_tilted_plane(model, cset):
    """Robot standing on a 16 deg plane through the origin (base aligned with it): the
    contacts are on the plane, one radius below the centres along the normal."""
    R_slope = RotationMatrix.MakeYRotation(-SLOPE)  # rises along +x
    n = R_slope.matrix()[:, 2]
    pose = RigidTransform(R_slope @ RotationMatrix.MakeZRotation(0.7), [0, 0, 0])
    ctx = set_state(model, model.DefaultPositions(base_pose=pose), np.zeros(model.nv))
    stack = cset.Calc(ctx, np.tile(n, (3, 1)))
    for i in range(3):
        k = stack.kinematics.wheel(i)
        assert abs(n @ k.contact) < 1e-12
        np.testing.assert_allclose(k.contact, k.centre - 0.101 * n, atol=1e-12)
