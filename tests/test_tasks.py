"""Task library (docs/design.md section 4): every task's J and J̇v against central finite
differences of its own coordinates, and the run-time parameters and feedback law.

Finite differences move the state along q(t) = normalize(q + t N(q) v) (N(q) =
plant.MapVelocityToQDot, the base quaternion renormalized), central differences with
step H at fixed v:
  J v   = d/dt x(q(t))          (for the hand orientation: the hand's angular velocity,
                                  from R(t) R(-t)^T, since its x is an error rotation)
  J̇ v   = d/dt (J(q(t)) v)
With |v| ~ 1-2 rad/s, lengths ~1 m and H = 1e-5 s the central difference's truncation
error is ~H^2 |d3x/dt3| ~ 1e-9 and its round-off ~1e-16 / H ~ 1e-11, three orders
below the REL_TOL = 1e-6 relative tolerance, so a genuinely wrong term (even 0.1% of
one) fails by orders of magnitude.

The relative CoM task (CoM_xy minus the support centroid) takes the centroid's
velocity to be the mean wheel-centre velocity. That is exact when each contact point
keeps its offset -R n from its wheel centre, i.e. the axles stay parallel to the
terrain plane: the base on the terrain plane (normals = the base's z axis) and turning
only about that normal (what the three wheel-normal constraints enforce). Its J is
checked there; its J̇v (the derivative of its own J v) holds at any state.
"""

import math

import numpy as np
import pytest
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.trajectories import PiecewisePolynomial

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.controller import Level, Skill
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.tasks import (
    BaseHeadingTask, BaseTask, ComTask, Goal, HandBaseTask, HandOrientationTask, HandPositionTask,
    JointTask, PostureTask, TaskKinematics, TickData)

H = 1e-5  # s, central-difference step (see the module docstring)
REL_TOL = 1e-6  # relative to the size of the compared quantity
N_STATES = 8  # random states per task
TILT = 0.05  # rad: "near level", roll and pitch of the base up to ~3 deg
FLAT = np.tile([0.0, 0.0, 1.0], 3)


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def cset(model):
    return MakeDreamerConstraints(model)


def random_state(model, rng, tilt=TILT, vscale=1.0):
    """Joints uniform within their limits (wheels in [-pi, pi]), thorax = hip (the
    wire), base near level (roll, pitch up to `tilt`), any yaw, near the origin;
    v uniform in [-vscale, vscale]."""
    plant = model.plant
    q = model.DefaultPositions()
    for j in model.indices.joints.values():
        lo, hi = (j.lower, j.upper) if np.isfinite(j.lower) else (-math.pi, math.pi)
        q[j.q] = rng.uniform(lo, hi)
    q[model.indices.joints["thorax_pitch"].q] = q[model.indices.joints["hip_pitch"].q]
    ctx = plant.CreateDefaultContext()
    plant.SetPositions(ctx, q)
    rpy = RollPitchYaw(rng.uniform(-tilt, tilt), rng.uniform(-tilt, tilt),
                       rng.uniform(-math.pi, math.pi))
    plant.SetFreeBodyPose(ctx, model.base_body,
                          RigidTransform(rpy, np.r_[rng.uniform(-1, 1, 2), 0.0]))
    return plant.GetPositions(ctx), rng.uniform(-vscale, vscale, model.nv)


def base_z(model, q):
    ctx = model.plant.CreateDefaultContext()
    model.plant.SetPositions(ctx, q)
    return model.plant.EvalBodyPoseInWorld(ctx, model.base_body).rotation().matrix()[:, 2]


def turn_only_about(model, v, n):
    """v with the base's angular velocity (world) projected onto the axis n."""
    v = v.copy()
    w = model.indices.base_v[:3]
    v[w] = (v[w] @ n) * n
    return v


def advance(model, ctx, q, v, t):
    """q(t) = q + t N(q) v with the base quaternion renormalized."""
    plant = model.plant
    plant.SetPositions(ctx, q)
    qt = q + t * plant.MapVelocityToQDot(ctx, v)
    iq = model.indices.base_q[:4]
    qt[iq] /= np.linalg.norm(qt[iq])
    return qt


def context_at(model, q, v):
    ctx = model.plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    return ctx


def central_difference(model, q, v, f):
    """d/dt f(context at (q(t), v)) at t = 0."""
    values = []
    for t in (H, -H):
        ctx = model.plant.CreateDefaultContext()
        model.SetState(advance(model, ctx, q, v, t), v, ctx)
        values.append(np.asarray(f(ctx), float))
    return (values[0] - values[1]) / (2 * H)


def kinematics(model, cset, task, ctx, normals, t=0.0):
    v = model.plant.GetVelocities(ctx)
    rows = cset.Calc(ctx, normals)
    return task.Kinematics(TickData(model, ctx, t, v, rows.kinematics))


def task_cases():
    """name -> (task factory, state options). 'level': base exactly level (the planar
    base task's yaw rate is the world z angular velocity only there); 'plane': normals
    = base z axis and the base turning only about it (the relative CoM, see above)."""
    ub = len(UPPER_BODY_JOINTS)
    return {
        "com_relative": (lambda: ComTask(kp=1.0, kd=1.0), "plane"),
        "com_world": (lambda: ComTask(kp=1.0, kd=1.0, relative=False), "any"),
        "hand": (lambda: HandPositionTask(kp=1.0, kd=1.0, goal=np.zeros(3)), "any"),
        "hand_base": (lambda: HandBaseTask(kp=1.0, kd=1.0, goal=np.zeros(3)), "any"),
        "posture": (lambda: PostureTask(kp=1.0, kd=1.0, goal=np.zeros(ub)), "any"),
        "joint": (lambda: JointTask("elbow", "right_j3", kp=1.0, kd=1.0, goal=[0.0]), "any"),
        "base": (lambda: BaseTask(kp=1.0, kd=1.0), "level"),
        "base_heading": (lambda: BaseHeadingTask(kp=1.0, kd=1.0), "level"),
    }


def state_for(model, rng, kind, vscale=1.0):
    q, v = random_state(model, rng, tilt=0.0 if kind == "level" else TILT, vscale=vscale)
    normals = FLAT
    if kind == "plane":
        n = base_z(model, q)
        normals = np.tile(n, 3)
        v = turn_only_about(model, v, n)
    return q, v, normals


@pytest.mark.parametrize("name", list(task_cases()))
def test_jacobian_matches_finite_difference(model, cset, name):
    factory, kind = task_cases()[name]
    task = factory()
    rng = np.random.default_rng(100 + len(name))
    for _ in range(N_STATES):
        q, v, normals = state_for(model, rng, kind)
        kin = kinematics(model, cset, task, context_at(model, q, v), normals)
        assert kin.J.shape == (task.dim, model.nv) and kin.x.shape == (task.dim,)
        np.testing.assert_allclose(kin.xd, kin.J @ v, rtol=0, atol=1e-12)
        fd = central_difference(model, q, v,
                                lambda c: kinematics(model, cset, task, c, normals).x)
        err = np.linalg.norm(kin.J @ v - fd)
        # Wheels in [-pi, pi] are not in any task; scale at least 0.01 (m/s or rad/s).
        assert err <= REL_TOL * max(np.linalg.norm(fd), 1e-2), (name, err, fd)


def test_hand_orientation_jacobian_is_hand_angular_velocity(model, cset):
    task = HandOrientationTask(kp=1.0, kd=1.0, goal=np.eye(3))
    rng = np.random.default_rng(7)
    H_frame = model.hand_frame
    for _ in range(N_STATES):
        q, v = random_state(model, rng)
        kin = kinematics(model, cset, task, context_at(model, q, v), FLAT)
        R = []
        for t in (H, -H):
            ctx = model.plant.CreateDefaultContext()
            model.SetState(advance(model, ctx, q, v, t), v, ctx)
            R.append(model.plant.CalcRelativeRotationMatrix(ctx, model.world_frame, H_frame))
        aa = (R[0] @ R[1].inverse()).ToAngleAxis()  # exp([w] 2H)
        omega = aa.angle() * aa.axis() / (2 * H)
        err = np.linalg.norm(kin.J @ v - omega)
        assert err <= REL_TOL * max(np.linalg.norm(omega), 1e-2), (err, omega)


def test_hand_orientation_error_coordinates(model, cset):
    """x = -(rotation vector of R_goal R_WH^T), so e = -x points from the hand to the
    goal: a goal rotated by theta about the world axis k from the hand gives x = -theta k."""
    rng = np.random.default_rng(8)
    q, v = random_state(model, rng)
    ctx = context_at(model, q, v)
    R_WH = model.plant.CalcRelativeRotationMatrix(ctx, model.world_frame, model.hand_frame)
    k = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    theta = 0.3
    from pydrake.common.eigen_geometry import AngleAxis
    goal = RotationMatrix(AngleAxis(theta, k)) @ R_WH
    task = HandOrientationTask(kp=1.0, kd=1.0, goal=goal.matrix())
    kin = kinematics(model, cset, task, ctx, FLAT)
    np.testing.assert_allclose(kin.x, -theta * k, atol=1e-12)
    # The same goal as a quaternion wxyz.
    task.SetParameter("goal", goal.ToQuaternion().wxyz())
    np.testing.assert_allclose(kinematics(model, cset, task, ctx, FLAT).x, -theta * k, atol=1e-12)
    with pytest.raises(ValueError, match="zero quaternion"):
        task.SetParameter("goal", np.zeros(4))


ALL_JDOT = list(task_cases()) + ["hand_orientation"]


@pytest.mark.parametrize("name", ALL_JDOT)
def test_jdot_v_matches_finite_difference(model, cset, name):
    """J̇v = d/dt (J(q(t)) v) at fixed v and fixed terrain normals (any state near
    level, including the relative CoM: the derivative of its own J)."""
    if name == "hand_orientation":
        factory, kind = (lambda: HandOrientationTask(kp=1.0, kd=1.0, goal=np.eye(3))), "any"
    else:
        factory, _ = task_cases()[name]
        kind = "level" if name in ("base", "base_heading") else "any"
    task = factory()
    rng = np.random.default_rng(200 + len(name))
    for _ in range(N_STATES):
        # Larger velocities make the quadratic J̇v terms dominate over round-off.
        q, v, normals = state_for(model, rng, kind, vscale=2.0)
        kin = kinematics(model, cset, task, context_at(model, q, v), normals)
        fd = central_difference(model, q, v,
                                lambda c: kinematics(model, cset, task, c, normals).J @ v)
        err = np.linalg.norm(kin.Jdot_v - fd)
        # |v| ~ 2, lengths ~1 m: the terms are O(1) m/s^2 (zero for the joint tasks);
        # floor 1 m/s^2 as the scale of a term.
        assert err <= REL_TOL * max(np.linalg.norm(fd), 1.0), (name, err, kin.Jdot_v, fd)


@pytest.mark.parametrize("name", ["com_relative", "com_world", "hand", "hand_base"])
def test_jdot_v_is_not_trivially_zero(model, cset, name):
    """Guard for the test above: at a generic state these J̇v are O(0.1..10) m/s^2, so
    agreement to 1e-6 is not agreement of two zeros (nor of two constants)."""
    task = task_cases()[name][0]()
    rng = np.random.default_rng(300)
    q, v, normals = state_for(model, rng, "any", vscale=2.0)
    kin = kinematics(model, cset, task, context_at(model, q, v), normals)
    assert np.linalg.norm(kin.Jdot_v) > 1e-2, (name, kin.Jdot_v)


def test_relative_com_centroid_velocity_is_approximate_off_plane(model, cset):
    """Documents why the relative CoM's J is checked on the terrain plane: tipping the
    base about a horizontal axis moves the contact points relative to the wheel centres,
    which the mean-wheel-centre velocity ignores (an error of order R |w_horizontal|)."""
    task = ComTask(kp=1.0, kd=1.0)
    rng = np.random.default_rng(301)
    q, v = random_state(model, rng)
    v[model.indices.base_v[:3]] = [1.0, -1.0, 0.0]
    kin = kinematics(model, cset, task, context_at(model, q, v), FLAT)
    fd = central_difference(model, q, v, lambda c: kinematics(model, cset, task, c, FLAT).x)
    assert np.linalg.norm(kin.J @ v - fd) > 1e-3


# ---- run-time parameters ---------------------------------------------------------

def test_set_parameter_by_name():
    task = HandBaseTask(kp=100.0, kd=20.0, goal=[0.3, -0.2, 1.0])
    task.SetParameter("kp", 50.0)
    task.SetParameter("kd", 7.0)
    task.SetParameter("max_velocity", 0.5)
    task.SetParameter("max_acceleration", 3.0)
    task.SetParameter("svd_threshold", 2e-3)
    task.SetParameter("goal", [0.4, -0.1, 0.9])
    p = task.Parameters()
    assert (p["kp"], p["kd"], p["max_velocity"], p["max_acceleration"], p["svd_threshold"]) \
        == (50.0, 7.0, 0.5, 3.0, 2e-3)
    assert task.kp == 50.0 and task.kd == 7.0 and task.svd_threshold == 2e-3
    np.testing.assert_array_equal(p["goal"].position(0.0), [0.4, -0.1, 0.9])
    # Through the skill, as 'task.param'.
    skill = Skill("s", [Level([ComTask(kp=25.0, kd=10.0)]), Level([task])])
    skill.SetParameter("hand_base.kp", 80.0)
    skill.SetParameter("com.goal", [0.01, -0.02])
    assert skill.task("hand_base").kp == 80.0
    np.testing.assert_array_equal(skill.task("com").goal.position(3.0), [0.01, -0.02])
    assert skill.Parameters()["hand_base.kp"] == 80.0
    # The new gain is the one the feedback uses (saturations switched off again).
    skill.SetParameter("hand_base.max_velocity", math.inf)
    skill.SetParameter("hand_base.max_acceleration", math.inf)
    kin = TaskKinematics(np.array([0.4, -0.1, 0.8]), np.zeros(3), None, None)
    u, e = task.Command(TickData(None, None, 0.0, None, None), kin)
    np.testing.assert_allclose(u, 80.0 * np.array([0.0, 0.0, 0.1]), rtol=1e-12)


def test_unknown_parameter_is_a_key_error_naming_it():
    task = ComTask(kp=25.0, kd=10.0)
    with pytest.raises(KeyError, match="kq"):
        task.SetParameter("kq", 1.0)
    skill = Skill("s", [Level([task])])
    with pytest.raises(KeyError, match="max_vel"):
        skill.SetParameter("com.max_vel", 1.0)
    with pytest.raises(KeyError, match="elbow"):
        skill.SetParameter("elbow.kp", 1.0)
    with pytest.raises(KeyError, match="kp"):
        skill.SetParameter("kp", 1.0)  # not 'task.param'


@pytest.mark.parametrize("key", ["kp", "kd", "max_velocity", "max_acceleration", "svd_threshold"])
def test_negative_or_nan_parameter_is_a_value_error(key):
    task = ComTask(kp=25.0, kd=10.0)
    before = task.Parameters()[key]
    with pytest.raises(ValueError, match=key):
        task.SetParameter(key, -1.0)
    with pytest.raises(ValueError, match=key):
        task.SetParameter(key, float("nan"))
    assert task.Parameters()[key] == before  # a rejected value is not stored


def test_negative_gain_in_constructor_is_a_value_error():
    with pytest.raises(ValueError, match="kp"):
        HandPositionTask(kp=-1.0, kd=1.0, goal=np.zeros(3))
    with pytest.raises(ValueError, match="kd"):
        PostureTask(kp=1.0, kd=-2.0, goal=np.zeros(len(UPPER_BODY_JOINTS)))
    with pytest.raises(ValueError, match="kp"):
        ComTask(kp=math.inf, kd=1.0)


def test_goal_of_the_wrong_size_or_not_finite_is_a_value_error():
    task = HandPositionTask(kp=1.0, kd=1.0, goal=np.zeros(3))
    with pytest.raises(ValueError, match="3"):
        task.SetParameter("goal", [0.0, 1.0])
    with pytest.raises(ValueError):
        task.SetParameter("goal", [0.0, math.nan, 1.0])
    traj = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.zeros((2, 2)))
    with pytest.raises(ValueError, match="trajectory"):
        task.SetParameter("goal", traj)


def test_trajectory_goal_gives_velocity_and_acceleration():
    """A goal x_g(t) = p0 + v0 t + a t^2 / 2 as a cubic Hermite PiecewisePolynomial (exact
    for a quadratic): the goal's velocity and acceleration are v0 + a t and a, and the
    command is u = a + Kp (x_g - x) + Kd (xd_g - xd) (no saturation)."""
    p0, v0, a = np.array([0.3, -0.2, 1.0]), np.array([0.1, 0.0, -0.05]), np.array([0.4, -0.3, 0.2])
    breaks = [0.0, 1.0, 2.0]
    pos = np.column_stack([p0 + v0 * t + 0.5 * a * t * t for t in breaks])
    vel = np.column_stack([v0 + a * t for t in breaks])
    traj = PiecewisePolynomial.CubicHermite(breaks, pos, vel)
    task = HandPositionTask(kp=100.0, kd=20.0, goal=traj)
    assert task.goal.is_trajectory
    for t in (0.25, 1.0, 1.7):
        np.testing.assert_allclose(task.goal.position(t), p0 + v0 * t + 0.5 * a * t * t, atol=1e-12)
        np.testing.assert_allclose(task.goal.velocity(t), v0 + a * t, atol=1e-12)
        np.testing.assert_allclose(task.goal.acceleration(t), a, atol=1e-11)
        x, xd = np.array([0.2, 0.1, 0.9]), np.array([0.05, -0.1, 0.2])
        u, e = task.Command(TickData(None, None, t, None, None), TaskKinematics(x, xd, None, None))
        xg = p0 + v0 * t + 0.5 * a * t * t
        np.testing.assert_allclose(e, xg - x, atol=1e-12)
        np.testing.assert_allclose(u, a + 100.0 * (xg - x) + 20.0 * (v0 + a * t - xd), atol=1e-10)
    # A constant goal has zero velocity and acceleration.
    g = Goal([1.0, 2.0], 2)
    assert not g.is_trajectory
    np.testing.assert_array_equal(g.velocity(5.0), [0.0, 0.0])
    np.testing.assert_array_equal(g.acceleration(5.0), [0.0, 0.0])


def test_velocity_saturation_clips_the_velocity_demand_per_axis():
    """u = Kd (clip(Kp/Kd e, +-v_max) + ė) + ẍ_g, the clip per axis."""
    task = ComTask(kp=25.0, kd=10.0, max_velocity=0.1)
    e, e_dot = np.array([0.5, -0.001]), np.array([0.02, 0.0])
    u = task.Feedback(e, e_dot, np.zeros(2))
    # x: demand 1.25 m/s clipped to 0.1; y: demand -0.0025 m/s unclipped.
    np.testing.assert_allclose(u, [10.0 * (0.1 + 0.02), 25.0 * -0.001], rtol=1e-12)
    # Below the limit it is the plain PD.
    e = np.array([0.003, -0.002])
    np.testing.assert_allclose(task.Feedback(e, e_dot, np.zeros(2)), 25.0 * e + 10.0 * e_dot,
                               rtol=1e-12)
    # The clip is symmetric and acts on e only, not on the measured velocity.
    u = task.Feedback(np.array([-2.0, 2.0]), np.array([-0.5, 0.0]), np.zeros(2))
    np.testing.assert_allclose(u, [10.0 * (-0.1 - 0.5), 10.0 * 0.1], rtol=1e-12)


def test_acceleration_saturation_clips_the_norm():
    """|u| <= a_max with the direction kept; the feed-forward is inside the clip."""
    task = ComTask(kp=25.0, kd=10.0, max_acceleration=1.0)
    e, e_dot, ff = np.array([0.1, 0.05]), np.array([0.0, 0.01]), np.array([0.2, 0.0])
    raw = 25.0 * e + 10.0 * e_dot + ff
    u = task.Feedback(e, e_dot, ff)
    assert np.linalg.norm(raw) > 1.0
    np.testing.assert_allclose(np.linalg.norm(u), 1.0, rtol=1e-12)
    np.testing.assert_allclose(u / np.linalg.norm(u), raw / np.linalg.norm(raw), rtol=1e-12)
    small = task.Feedback(e / 100, e_dot / 100, np.zeros(2))
    np.testing.assert_allclose(small, 25.0 * e / 100 + 10.0 * e_dot / 100, rtol=1e-12)
    # Both saturations: the velocity clip first, then the norm.
    both = ComTask(kp=25.0, kd=10.0, max_velocity=0.1, max_acceleration=1.0)
    u = both.Feedback(np.array([0.5, 0.0]), np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(u, [1.0, 0.0], rtol=1e-12)  # 10 * 0.1 = 1.0, at the limit
    u = both.Feedback(np.array([0.5, 0.5]), np.zeros(2), np.zeros(2))
    np.testing.assert_allclose(u, [1.0 / math.sqrt(2)] * 2, rtol=1e-12)


# --------------------------------------------------------------------------------------
# The base following the hand (kinesthetic skill)

def test_follow_hand_velocity_goal_law():
    from dreamer_drake.tasks import BaseFollowHandTask
    hand = HandBaseTask(kp=1.0, kd=1.0, goal=np.zeros(3))
    task = BaseFollowHandTask(kp=5.0, kd=4.0, max_velocity=0.5, hand_task=hand)
    assert task.Parameters()["deadband"] == 0.01
    # Inside the dead band: no motion.
    np.testing.assert_array_equal(task.VelocityGoal(np.array([0.006, -0.008])), 0.0)
    # Beyond it: kp times the excess, along the displacement (0.05 m at 30 deg).
    d = 0.05 * np.array([math.cos(0.5), math.sin(0.5)])
    np.testing.assert_allclose(task.VelocityGoal(d), 5.0 * 0.04 * d / 0.05, rtol=1e-12)
    # Speed limit on the norm (0.3 m: 1.45 m/s asked).
    v = task.VelocityGoal(np.array([0.0, -0.3]))
    np.testing.assert_allclose(v, [0.0, -0.5], atol=1e-12)
    task.SetParameter("deadband", 0.0)
    np.testing.assert_allclose(task.VelocityGoal(np.array([0.02, 0.0])), [0.1, 0.0])
    with pytest.raises(ValueError, match="hand_base task"):
        BaseFollowHandTask(kp=1.0, kd=1.0, hand_task=ComTask(kp=1.0, kd=1.0))


def test_follow_hand_force_law():
    """With force_gain > 0 the base follows the estimated hand force, not the hand's
    displacement: zero inside the force dead band, force_gain times the excess along
    the force beyond it, the speed limit on the norm."""
    from dreamer_drake.tasks import BaseFollowHandTask
    hand = HandBaseTask(kp=1.0, kd=1.0, goal=np.zeros(3))
    task = BaseFollowHandTask(kp=5.0, kd=4.0, max_velocity=0.35, hand_task=hand)
    task.SetParameter("force_gain", 0.015)
    task.SetParameter("force_deadband", 4.0)
    far = np.array([0.3, 0.0])  # a hand displacement that alone would ask 0.35 m/s
    np.testing.assert_array_equal(task.VelocityGoal(far, np.array([2.0, -3.0, 9.0])), 0.0)
    F = np.array([-12.0 * math.cos(0.4), -12.0 * math.sin(0.4), 30.0])
    np.testing.assert_allclose(task.VelocityGoal(far, F),
                               0.015 * 8.0 * F[:2] / 12.0, rtol=1e-12)
    np.testing.assert_allclose(task.VelocityGoal(far, np.array([0.0, 100.0, 0.0])),
                               [0.0, 0.35], atol=1e-12)
    task.SetParameter("force_gain", 0.0)  # off again: the displacement law
    np.testing.assert_allclose(task.VelocityGoal(far, F), [0.35, 0.0], atol=1e-12)


def test_follow_hand_displacement_is_the_hand_base_error_in_world_axes(model, cset):
    """At a random state with the base yawed, the displacement equals the hand's
    position relative to the base, from the plant's own frames, minus the hand task's
    goal rotated by the base's orientation (planar part)."""
    from dreamer_drake.tasks import BaseFollowHandTask
    rng = np.random.default_rng(7)
    q, v = random_state(model, rng, tilt=0.0)
    ctx = model.plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    goal = np.array([0.3, -0.2, 1.0])
    hand = HandBaseTask(kp=1.0, kd=1.0, goal=goal)
    task = BaseFollowHandTask(kp=5.0, kd=4.0, hand_task=hand)
    rows = cset.Calc(ctx, FLAT)
    d = task.HandDisplacement(TickData(model, ctx, 0.0, v, rows.kinematics))
    X_WH = model.plant.CalcRelativeTransform(ctx, model.world_frame, model.hand_frame)
    X_WB = model.plant.EvalBodyPoseInWorld(ctx, model.base_body)
    expected = X_WH.translation() - X_WB.translation() - X_WB.rotation().matrix() @ goal
    np.testing.assert_allclose(d, expected[:2], atol=1e-12)


def test_follow_hand_from_yaml_needs_a_hand_base_task_above():
    from dreamer_drake.skills.skill_config import SkillConfig, TaskConfig, make_skill
    hand = TaskConfig(type="hand_base", name="grip", kp=100, kd=20, goal=[0.3, -0.2, 1.0])
    follow = TaskConfig(type="base_follow_hand", follow="grip", kp=5, kd=4, deadband=0.02)
    skill = make_skill(SkillConfig(name="guide", levels=[[hand], [follow]]))
    task = skill.task("base_follow_hand")
    assert task.hand_task is skill.task("grip") and task.Parameters()["deadband"] == 0.02
    with pytest.raises(ValueError, match=r"levels\[0\]\[0\].*follow: 'grip'"):
        make_skill(SkillConfig(name="guide", levels=[[follow], [hand]]))


def test_yaw_compensation_from_yaml():
    from dreamer_drake.skills.skill_config import SkillConfig, TaskConfig, make_skill
    hand = TaskConfig(type="hand_base", name="grip", kp=100, kd=20, goal=[0.3, -0.2, 1.0])
    follow = TaskConfig(type="base_follow_hand", follow="grip", kp=5, kd=4,
                        yaw_compensation=1.0)
    skill = make_skill(SkillConfig(name="guide", levels=[[hand], [follow]]))
    assert list(skill.task("base_follow_hand").CompensationMask()) == [0.0, 0.0, 1.0]
    base = make_skill(SkillConfig(name="b", levels=[[TaskConfig(type="base", kd=2.0,
                                                                 yaw_compensation=0.5)]]))
    assert list(base.task("base").CompensationMask()) == [0.0, 0.0, 0.5]
    assert list(make_skill(SkillConfig(name="c", levels=[[TaskConfig(type="base", kd=2.0)]]))
                .task("base").CompensationMask()) == [0.0, 0.0, 0.0]  # off by default
    with pytest.raises(ValueError, match=r"levels\[0\]\[0\].*yaw_compensation must be in"):
        make_skill(SkillConfig(name="d", levels=[[TaskConfig(type="base", kd=2.0,
                                                              yaw_compensation=2.0)]]))


def test_base_heading_error_wraps_and_builds_from_yaml():
    from dreamer_drake.skills.skill_config import SkillConfig, TaskConfig, make_skill
    task = BaseHeadingTask(kp=20.0, kd=9.0, goal=[3.1])
    # Goal 3.1 rad, heading -3.1 rad: 0.083 rad the short way round, not 6.2.
    assert task.Error(np.array([-3.1]), np.array([3.1]))[0] == pytest.approx(6.2 - 2 * math.pi)
    skill = make_skill(SkillConfig(name="h", levels=[[TaskConfig(type="base_heading", kp=20,
                                                                 kd=9, goal=[0.5])]]))
    assert skill.task("base_heading").goal.position(0.0)[0] == 0.5


@pytest.mark.parametrize("kind", ["base_follow_hand", "base"])
def test_base_levels_hold_the_goal_heading(model, cset, kind):
    """The yaw row of the command is heading_kp (goal yaw - yaw) - kd yaw rate, the
    yaw read from the plant's base pose (here the random state's, any yaw): for the
    base following the hand and for the plain base level with kp 0 (x, y compliant,
    the tilt balance)."""
    from dreamer_drake.tasks import BaseFollowHandTask
    rng = np.random.default_rng(3)
    q, v = random_state(model, rng, tilt=0.0)
    ctx = model.plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    if kind == "base":
        task = BaseTask(kp=0.0, kd=4.0, goal=(0.0, 0.0, 0.3))
    else:
        hand = HandBaseTask(kp=1.0, kd=1.0, goal=np.zeros(3))
        task = BaseFollowHandTask(kp=5.0, kd=4.0, hand_task=hand, goal=(0.0, 0.0, 0.3))
    assert task.Parameters()["heading_kp"] == 0.0  # off by default
    tick = TickData(model, ctx, 0.0, v, cset.Calc(ctx, FLAT).kinematics)
    kin = task.Kinematics(tick)
    u_off, _ = task.Command(tick, kin)
    task.SetParameter("heading_kp", 4.0)
    R = model.plant.EvalBodyPoseInWorld(ctx, model.base_body).rotation().matrix()
    yaw = math.atan2(R[1, 0], R[0, 0])
    w_z = model.plant.EvalBodySpatialVelocityInWorld(ctx, model.base_body).rotational()[2]
    u, _ = task.Command(tick, kin)
    assert u[2] == pytest.approx(4.0 * math.remainder(0.3 - yaw, 2 * math.pi) - 4.0 * w_z,
                                 rel=1e-9, abs=1e-12)
    np.testing.assert_allclose(u[:2], u_off[:2], rtol=0, atol=1e-12)  # x, y untouched
    task.SetParameter("heading_kp", 0.0)
    assert task.Command(tick, kin)[0][2] == pytest.approx(-4.0 * w_z, rel=1e-9, abs=1e-12)


def test_com_slope_offset_moves_the_goal_downhill(model, cset):
    """ComTask slope_offset c: on a ramp rising along +x at angle a (wheel normals
    (-sin a, 0, cos a)) the error is taken against the goal moved by c tan(a) towards
    -x (downhill); on flat ground, and with c = 0 (the default), nothing moves."""
    from dreamer_drake.tasks import ComTask
    rng = np.random.default_rng(8)
    q, v = random_state(model, rng, tilt=0.0)
    ctx = model.plant.CreateDefaultContext()
    model.SetState(q, v, ctx)
    a = math.radians(8.0)
    ramp = np.tile([-math.sin(a), 0.0, math.cos(a)], 3)
    task = ComTask(kp=25.0, kd=10.0)
    assert task.Parameters()["slope_offset"] == 0.0
    errors = {}
    for c in (0.0, 0.14):
        task.SetParameter("slope_offset", c)
        for name, normals in (("flat", FLAT), ("ramp", ramp)):
            tick = TickData(model, ctx, 0.0, v, cset.Calc(ctx, normals).kinematics)
            kin = task.Kinematics(tick)
            errors[c, name] = (task.Command(tick, kin)[1], kin.x)
    for name in ("flat", "ramp"):
        e0, x0 = errors[0.0, name]
        np.testing.assert_allclose(e0, -x0, atol=1e-12)  # the goal is the centroid
    np.testing.assert_allclose(errors[0.14, "flat"][0], errors[0.0, "flat"][0], atol=1e-12)
    shift = errors[0.14, "ramp"][0] - errors[0.0, "ramp"][0]
    np.testing.assert_allclose(shift, [-0.14 * math.tan(a), 0.0], atol=1e-12)


def test_com_slope_from_the_contact_plane(model, cset):
    """slope_from_contacts 1: the slope is the plane through the three contact points.
    With the base lying on a plane and each wheel's normal that plane's (base z), the
    contact points lie in it and the goal shift is the mean normal's, c n_xy / n_z.
    With the same tilted base but every wheel given the level normal (0, 0, 1), the
    mean normal says level and moves nothing; the contact points still lie in a plane
    whose normal is that of the base tilted (checked against the points' own
    cross product), and the shift follows it."""
    from dreamer_drake.tasks import ComTask
    from dreamer_drake.tasks.com_task import contact_plane_normal
    rng = np.random.default_rng(11)
    task = ComTask(kp=25.0, kd=10.0)
    task.SetParameter("slope_offset", 0.3)
    for _ in range(3):
        q, v = random_state(model, rng, tilt=math.radians(10.0))
        ctx = model.plant.CreateDefaultContext()
        model.SetState(q, v, ctx)
        n_base = base_z(model, q)
        shifts = {}
        for plane in (0.0, 1.0):
            task.SetParameter("slope_from_contacts", plane)
            for name, normals in (("base", np.tile(n_base, 3)), ("level", FLAT)):
                tick = TickData(model, ctx, 0.0, v, cset.Calc(ctx, normals).kinematics)
                shifts[plane, name] = task.SlopeOffset(tick)
                if plane and name == "level":
                    c = [tick.contacts.wheel(i).contact for i in range(3)]
                    n = contact_plane_normal(tick.contacts)
                    assert abs(n @ (c[1] - c[0])) < 1e-12 and abs(n @ (c[2] - c[0])) < 1e-12
                    expected = 0.3 * n[:2] / n[2]
        np.testing.assert_allclose(shifts[1.0, "base"], shifts[0.0, "base"], atol=1e-9)
        np.testing.assert_allclose(shifts[1.0, "base"], 0.3 * n_base[:2] / n_base[2], atol=1e-9)
        np.testing.assert_allclose(shifts[0.0, "level"], 0.0, atol=1e-12)
        np.testing.assert_allclose(shifts[1.0, "level"], expected, atol=1e-12)
        assert np.linalg.norm(shifts[1.0, "level"]) > 0.01
    with pytest.raises(ValueError, match="slope_from_contacts"):
        task.SetParameter("slope_from_contacts", 0.5)


@pytest.mark.parametrize("F", [(70.0, 0.0, 0.0), (60.0, -25.0, 30.0), (-40.0, 15.0, -50.0)])
def test_com_external_force_offset_puts_the_centre_of_pressure_on_the_goal(model, F):
    """ComTask external_force_offset 1: the goal shift for a force F on the hand is the
    CoM displacement that keeps the centre of pressure where the goal is. Checked
    against an independent static solve of the multibody model (Drake's gravity, the
    constraint rows, J_h^T F; tests/test_hand_force_observer.static_hold): its three
    wheel normal forces' CoP relative to the centroid equals m g / (m g - F_z) times
    the CoM's offset minus the shift; so a CoM at centroid + shift stands with its CoP
    on the centroid. Also: the shift is linear in the fraction k, zero at k = 0, capped
    at MAX_FORCE_OFFSET, and k outside [0, 1] is refused."""
    from dreamer_drake.tasks import ComTask
    from test_hand_force_observer import static_hold
    F = np.array(F)
    q = model.DefaultPositions(joints={"right_j3": math.pi / 2, "right_j0": 0.4})
    tau, lam, rows = static_hold(model, q, FLAT, F)
    normals = -lam[4:7]  # wire, 3 rolling, 3 normal rows; compressive < 0
    assert np.all(normals > 0)
    contacts = [rows.kinematics.wheel(i).contact for i in range(3)]
    O = sum(contacts) / 3.0
    cop = sum(n * c for n, c in zip(normals, contacts)) / normals.sum()
    plant, ctx = model.plant, model.context
    mg = 9.81 * plant.CalcTotalMass(ctx, [model.model_instance])
    c = plant.CalcCenterOfMassPositionInWorld(ctx, [model.model_instance])
    task = ComTask(kp=25.0, kd=10.0)
    assert task.Parameters()["external_force_offset"] == 0.0
    tick = TickData(model, ctx, 0.0, np.zeros(model.nv), rows.kinematics, F)
    np.testing.assert_array_equal(task.ForceOffset(tick, np.zeros(2)), 0.0)
    task.SetParameter("external_force_offset", 1.0)
    shift = task.ForceOffset(tick, np.zeros(2))
    print(f"\nF {F}: CoP - O {np.round((cop - O)[:2], 4)}, CoM - O {np.round((c - O)[:2], 4)}, "
          f"shift {np.round(shift, 4)}")
    assert np.linalg.norm(shift) > 0.03  # the test can tell
    np.testing.assert_allclose((cop - O)[:2], mg / (mg - F[2]) * ((c - O)[:2] - shift),
                               atol=1e-6)
    task.SetParameter("external_force_offset", 0.5)
    np.testing.assert_allclose(task.ForceOffset(tick, np.zeros(2)), 0.5 * shift, atol=1e-12)
    big = TickData(model, ctx, 0.0, np.zeros(model.nv), rows.kinematics,
                   F * [20.0, 20.0, 1.0])
    task.SetParameter("external_force_offset", 1.0)
    assert np.linalg.norm(task.ForceOffset(big, np.zeros(2))) == pytest.approx(
        ComTask.MAX_FORCE_OFFSET)
    # A person carrying most of the robot's weight: no balance to shift.
    lift = TickData(model, ctx, 0.0, np.zeros(model.nv), rows.kinematics,
                    np.array([F[0], F[1], 0.9 * mg]))
    np.testing.assert_array_equal(task.ForceOffset(lift, np.zeros(2)), 0.0)
    with pytest.raises(ValueError, match="external_force_offset"):
        task.SetParameter("external_force_offset", 1.5)
