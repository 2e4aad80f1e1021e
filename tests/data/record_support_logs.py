"""Records tests/data/support_logs.npz and support_truth.npz (tests/test_support_geometry.py):
the simulated robot driven open loop by estimator.harness.HoldAndDrive, its sensor
bundle at the sensor rate (1 kHz, default sensor noise) and the plant's true terrain
normals (SimulatedRobot's true_terrain_normals) every 10 ms.

  flat     flat floor: 0.4 s at rest, ahead at 0.3 m/s, a left turn
  ramp16   16 deg ramp: from x = 0.62 (the foot at 0.9) up at 0.25 m/s until all
           three wheels are on the ramp, a stop, back down until all are on the board
  ramp7    the same on the 7 deg ramp
  tilt     tilt platform: at rest while it tilts 6 deg back and forth (period 1.5 s)
  lift     flat floor: at rest, the front wheel lifted 1 s by an upward force on it

Run:  python tests/data/record_support_logs.py   (a few minutes)
"""

from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.primitives import VectorLogSink

from dreamer_drake.estimator.harness import (
    HOLD_POSTURE, SLOPE_POSTURE, DrivePath, HoldAndDrive, base_twist_to_wheel_speeds,
    save_sensor_logs)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import TerrainConfig, TiltPlatformConfig
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE_SIZE
from dreamer_drake.robot.simulated_robot import SimulatedRobot

PERIOD = 1e-3
TRUTH_PERIOD = 0.01
RAMP_X0 = 0.62
UP_DOWN = DrivePath(segments=[(2.4, 0.0, 0.25, 0.0), (0.6, 0.0, 0.0, 0.0),
                              (2.6, 0.0, -0.25, 0.0), (0.4, 0.0, 0.0, 0.0)],
                    rest=0.4, blend=0.3)
LIFT = (0.8, 1.8, 260.0)  # the front wheel's upward force (start s, end s, N)

LOGS = {
    "flat": dict(terrain=TerrainConfig(kind="flat"), x0=0.0, posture=HOLD_POSTURE,
                 path=DrivePath(segments=[(0.7, 0.0, 0.3, 0.0), (0.9, 0.6, 0.25, 0.0)],
                                rest=0.4, blend=0.3)),
    "ramp16": dict(terrain=TerrainConfig(kind="slope", slope_deg=16.0), x0=RAMP_X0,
                   posture=SLOPE_POSTURE, path=UP_DOWN),
    "ramp7": dict(terrain=TerrainConfig(kind="slope", slope_deg=7.0), x0=RAMP_X0,
                  posture=SLOPE_POSTURE, path=UP_DOWN),
    "tilt": dict(terrain=TerrainConfig(kind="tilt", tilt=TiltPlatformConfig(
                     amplitude_deg=6.0, period_s=1.5, start_s=0.4)),
                 x0=0.0, posture=HOLD_POSTURE,
                 path=DrivePath(segments=[(1.6, 0.0, 0.0, 0.0)], rest=0.4)),
    "lift": dict(terrain=TerrainConfig(kind="flat"), x0=0.0, posture=HOLD_POSTURE,
                 path=DrivePath(segments=[(2.2, 0.0, 0.0, 0.0)], rest=0.4), lift=LIFT),
}


class WheelLift(LeafSystem):
    """An upward force on one wheel's body between two times."""

    def __init__(self, body, start, end, force):
        super().__init__()
        self._body, self._start, self._end, self._force = body, start, end, force
        self.DeclareAbstractOutputPort(
            "forces", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]),
            self._Calc)

    def _Calc(self, context, output):
        f = ExternallyAppliedSpatialForce()
        f.body_index = self._body.index()
        f.p_BoBq_B = np.zeros(3)
        up = self._force if self._start <= context.get_time() < self._end else 0.0
        f.F_Bq_W = SpatialForce(np.zeros(3), np.array([0.0, 0.0, up]))
        output.set_value([f])


def record(terrain, x0, posture, path, lift=None):
    """((n, 46) sensor bundles at every sensor sample, (m, 9) true normals every 10 ms)."""
    model = ControlModel()
    W = base_twist_to_wheel_speeds(model)
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig(terrain=terrain)))
    hold = builder.AddSystem(HoldAndDrive(model, wheel_speeds=lambda t: W @ path.twist(t),
                                          posture=posture))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    if lift is not None:
        body = robot.plant.GetJointByName("wheel_0", robot.sim.model_instance).child_body()
        push = builder.AddSystem(WheelLift(body, *lift))
        builder.Connect(push.get_output_port(), robot.GetInputPort("external_forces"))
    log = builder.AddSystem(VectorLogSink(SENSOR_BUNDLE_SIZE, PERIOD))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), log.get_input_port())
    truth = builder.AddSystem(VectorLogSink(9, TRUTH_PERIOD))
    builder.Connect(robot.GetOutputPort("true_terrain_normals"), truth.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x0, joints=posture)
    Simulator(diagram, ctx).AdvanceTo(path.duration - 0.5 * PERIOD)
    return log.FindLog(ctx).data().T.copy(), truth.FindLog(ctx).data().T.astype(np.float32)


def main():
    bundles, truths = {}, {}
    for name, spec in LOGS.items():
        bundles[name], truths[name] = record(**spec)
        print(name, bundles[name].shape, flush=True)
    here = Path(__file__).parent
    save_sensor_logs(here / "support_logs.npz", bundles)
    np.savez_compressed(here / "support_truth.npz", **truths)


if __name__ == "__main__":
    main()
