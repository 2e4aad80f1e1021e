"""How fast the simulated robot slides down a ramp while its wheels are held still.

Why: on the 16 deg climbs the estimate of the base ended 5.5 cm up the ramp from the
truth by the time the rear wheels came back to the ramp's foot (session 17), and the
corner rule there (estimator.corner_band) is only as good as that position. The wheel
odometry cannot see a slide of the wheels over the ground. This measures it on the
simulated plant alone: the robot stands on the ramp, the upper body in the slope
posture, each wheel PD-held at its starting angle (estimator.harness.HoldAndDrive), and
the base's drift along x is taken between `settle` and `duration` seconds, with the
wheels' own rim travel (radius times the angle change) beside it: a drift much larger
than the rim travel is the contact sliding, not the wheels rolling.

Measured (session 17, Drake 1.51.1, 16 deg, 1 ms step): 12.3 mm/s down the ramp with
the rims moving under 0.15 mm/s; with a 0.5 ms step 6.3 mm/s. The slide scales with the
time step, the signature of SAP's regularized friction (its slip velocity is the
regularization times the friction impulse, which is force times step) on the light
roller bodies, not of a friction limit: the ramp asks for a friction coefficient of 0.29
against the terrain's 0.8. The real robot is not expected to creep like this.

    python -m dreamer_drake.analysis.ramp_creep [--slope DEG] [--time-step S] ...
"""

import argparse
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.estimator.harness import SLOPE_POSTURE, HoldAndDrive
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import WHEEL_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig, default_plant_config
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot


@dataclass
class RampCreep:
    slope_deg: float
    time_step: float
    drift_mps: float  # base x velocity, mean over the window (negative: down the ramp)
    rim_travel_mps: np.ndarray  # per wheel, radius times the angle change per second


def measure_ramp_creep(slope_deg=16.0, time_step=0.001, x=1.4, settle=1.0,
                       duration=3.0) -> RampCreep:
    """The drift of the held robot standing at ground x on a ramp of slope_deg (the
    ramp's foot at 0.9 m; 0: the flat board), between settle and duration seconds."""
    if not (0.0 < settle < duration):
        raise ValueError(f"need 0 < settle < duration, got settle={settle}, "
                         f"duration={duration}")
    if not (math.isfinite(time_step) and 0.0 < time_step <= 0.002):
        raise ValueError(f"time_step: {time_step} s is out of range (0, 0.002]")
    model = ControlModel()
    plant_config = default_plant_config()
    plant_config.time_step = time_step
    terrain = (TerrainConfig(kind="slope", slope_deg=slope_deg) if slope_deg > 0
               else TerrainConfig())
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig(
        plant=plant_config, terrain=terrain)))
    hold = builder.AddSystem(HoldAndDrive(model, posture=SLOPE_POSTURE))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x, joints=SLOPE_POSTURE)
    simulator = Simulator(diagram, ctx)
    robot_ctx = robot.GetMyContextFromRoot(ctx)
    ix = model.indices
    wheels = ix.q_indices(WHEEL_JOINTS)
    samples = []
    for t in (settle, duration):
        simulator.AdvanceTo(t)
        state = robot.GetOutputPort("true_state").Eval(robot_ctx)
        samples.append((state[ix.base_q[4]], state[wheels].copy()))
    span = duration - settle
    radius = robot.sim.wheel_radius
    return RampCreep(slope_deg, time_step, (samples[1][0] - samples[0][0]) / span,
                     radius * np.abs(samples[1][1] - samples[0][1]) / span)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slope", type=float, nargs="+", default=[16.0],
                        help="ramp angles (deg; 0: the flat board)")
    parser.add_argument("--time-step", type=float, nargs="+", default=[0.001],
                        help="plant time steps (s)")
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args(argv)
    print("slope (deg)  step (ms)  base drift (mm/s)  wheel rim travel (mm/s)")
    for slope in args.slope:
        for h in args.time_step:
            c = measure_ramp_creep(slope, h, duration=args.duration)
            print(f"{slope:10.1f}  {h * 1e3:9.2f}  {c.drift_mps * 1e3:17.2f}  "
                  + " ".join(f"{v * 1e3:.2f}" for v in c.rim_travel_mps), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
