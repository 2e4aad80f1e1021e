"""Closed loop with the estimator in the loop: the WholeBodyController running the
paper's kinesthetic skill (CoM > hand-base > base damping > posture) on the simulated
robot standing on flat ground, fed (a) the true state and true terrain normals, (b)
only the estimator's output from the sensor bundle (default sensor noise and biases).

Measured on the simulated plant, as in tests/test_closed_loop_standing.py: the
horizontal distance between the robot's CoM and the centroid of the wheel contact
points, and the base tilt, every 10 ms for 2 s (the standing test runs 10 s; 2 s keeps
this pair of runs near a minute: both have settled by then).

Checks: with the estimator the standing balance criteria still hold (CoM within 1 cm
of the centroid, tilt under 5 deg, for the whole run), and the CoM error differs from
the true-state run's by less than 5 mm at every sample (the issue's figure). The
remaining difference (~2.5 mm once settled) is the accelerometer bias of the default
SensorConfig (0.02, -0.015 m/s^2: ~0.1 deg of tilt no estimator can see) times the
CoM height.
"""

import math

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.controller import WholeBodyController, paper_skills
from dreamer_drake.estimator import Estimator
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import BASE_BODY, WHEEL_JOINTS
from dreamer_drake.robot.simulated_robot import SimulatedRobot

pytestmark = pytest.mark.slow

DURATION = 2.0
SAMPLE = 0.01
COM_TOL = 0.01  # m, the standing test's
TILT_TOL = 5.0  # deg
DIFF_TOL = 0.005  # m, the issue's


def run_standing(source):
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot())
    model = ControlModel()
    ctrl = builder.AddSystem(WholeBodyController(model))
    est = None
    if source == "estimator":
        est = builder.AddSystem(Estimator(model))
        builder.Connect(robot.GetOutputPort("sensor_bundle"), est.get_input_port())
        builder.Connect(est.GetOutputPort("estimated_state"),
                        ctrl.GetInputPort("estimated_state"))
        builder.Connect(est.GetOutputPort("terrain_normals"),
                        ctrl.GetInputPort("terrain_normals"))
    else:
        builder.Connect(robot.GetOutputPort("true_state"), ctrl.GetInputPort("estimated_state"))
        builder.Connect(robot.GetOutputPort("true_terrain_normals"),
                        ctrl.GetInputPort("terrain_normals"))
    builder.Connect(ctrl.GetOutputPort("motor_torques"), robot.GetInputPort("motor_torques"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    ctrl.GetInputPort("skill").FixValue(ctrl.GetMyContextFromRoot(ctx),
                                        paper_skills.kinesthetic_skill())
    rctx = robot.GetMyMutableContextFromRoot(ctx)
    robot.SetStanding(rctx, joints={"right_j3": math.pi / 2})
    plant, inst = robot.plant, robot.sim.model_instance
    pctx = robot.GetSubsystemContext(plant, rctx)
    wheels = [plant.GetJointByName(n, inst).child_body() for n in WHEEL_JOINTS]
    base = plant.GetBodyByName(BASE_BODY, inst)
    radius = robot.sim.wheel_radius
    sim = Simulator(diagram, ctx)
    out = {"t": [], "com": [], "tilt": []}
    for k in range(int(round(DURATION / SAMPLE)) + 1):
        if k:
            sim.AdvanceTo(k * SAMPLE)
        com = plant.CalcCenterOfMassPositionInWorld(pctx, [inst])
        centroid = np.mean([plant.EvalBodyPoseInWorld(pctx, w).translation()
                            - [0.0, 0.0, radius] for w in wheels], axis=0)
        R = plant.EvalBodyPoseInWorld(pctx, base).rotation().matrix()
        out["t"].append(k * SAMPLE)
        out["com"].append(float(np.linalg.norm(com[:2] - centroid[:2])))
        out["tilt"].append(math.degrees(math.acos(min(1.0, R[2, 2]))))
    out = {k: np.array(v) for k, v in out.items()}
    if est is not None:
        out["status"] = est.GetOutputPort("estimator_status").Eval(est.GetMyContextFromRoot(ctx))
    return out


@pytest.fixture(scope="module")
def runs():
    return run_standing("true_state"), run_standing("estimator")


def test_standing_balance_with_the_estimator(runs):
    true, est = runs
    diff = np.abs(est["com"] - true["com"])
    settled = est["t"] >= 1.5
    print(f"CoM-centroid distance: true state max {true['com'].max() * 1000:.2f} mm, "
          f"settled {true['com'][settled].mean() * 1000:.2f} mm; estimator max "
          f"{est['com'].max() * 1000:.2f} mm, settled {est['com'][settled].mean() * 1000:.2f} mm; "
          f"difference max {diff.max() * 1000:.2f} mm (t = {est['t'][diff.argmax()]:.2f} s); "
          f"tilt max {est['tilt'].max():.3f} deg; estimator {est['status']}")
    assert est["com"].max() < COM_TOL
    assert est["tilt"].max() < TILT_TOL
    assert diff.max() < DIFF_TOL
    assert est["status"].valid and est["status"].faults == {}
