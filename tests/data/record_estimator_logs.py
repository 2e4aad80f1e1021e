"""Records the sensor logs of tests/data/estimator_logs.npz (tests/test_compiled_estimator.py):
the simulated robot driven open loop by estimator.harness.HoldAndDrive, its sensor
bundle logged at the sensor rate (1 kHz), default sensor noise.

  flat   flat floor: 0.4 s at rest, then driving ahead and turning left
  ramp   16 deg ramp: from x = 0.62 (the foot at 0.9) driving up at 0.3 m/s until
         all three wheels are on the ramp (the front wheel slips at the foot)
  tilt   tilt platform: at rest while it tilts 6 deg back and forth (period 1.5 s)

Run:  python tests/data/record_estimator_logs.py   (about a minute)
"""

from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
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
RAMP_X0 = 0.62

LOGS = {
    "flat": dict(terrain=TerrainConfig(kind="flat"), x0=0.0, posture=HOLD_POSTURE,
                 path=DrivePath(segments=[(0.7, 0.0, 0.3, 0.0), (0.9, 0.6, 0.25, 0.0)],
                                rest=0.4, blend=0.3)),
    "ramp": dict(terrain=TerrainConfig(kind="slope", slope_deg=16.0), x0=RAMP_X0,
                 posture=SLOPE_POSTURE,
                 path=DrivePath(segments=[(1.8, 0.0, 0.3, 0.0)], rest=0.4, blend=0.3)),
    "tilt": dict(terrain=TerrainConfig(kind="tilt", tilt=TiltPlatformConfig(
                     amplitude_deg=6.0, period_s=1.5, start_s=0.4)),
                 x0=0.0, posture=HOLD_POSTURE,
                 path=DrivePath(segments=[(1.6, 0.0, 0.0, 0.0)], rest=0.4)),
}


def record(terrain, x0, posture, path) -> np.ndarray:
    """(n, 46): the sensor bundle at every sensor sample of `path`."""
    model = ControlModel()
    W = base_twist_to_wheel_speeds(model)
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig(terrain=terrain)))
    hold = builder.AddSystem(HoldAndDrive(model, wheel_speeds=lambda t: W @ path.twist(t),
                                          posture=posture))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    log = builder.AddSystem(VectorLogSink(SENSOR_BUNDLE_SIZE, PERIOD))
    builder.Connect(robot.GetOutputPort("sensor_bundle"), log.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x0, joints=posture)
    Simulator(diagram, ctx).AdvanceTo(path.duration - 0.5 * PERIOD)
    return log.FindLog(ctx).data().T.copy()


def main():
    logs = {name: record(**spec) for name, spec in LOGS.items()}
    out = Path(__file__).with_name("estimator_logs.npz")
    save_sensor_logs(out, logs)
    print(out, out.stat().st_size, "bytes;", {k: v.shape for k, v in logs.items()})


if __name__ == "__main__":
    main()
