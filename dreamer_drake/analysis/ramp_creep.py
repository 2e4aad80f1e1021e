"""How fast the simulated robot slides down a ramp while its wheels are held still.

Why: on the 16 deg climbs the estimate of the base ended 5.5 cm up the ramp from the
truth by the time the rear wheels came back to the ramp's foot, and the
corner rule there (estimator.corner_band) is only as good as that position. The wheel
odometry cannot see a slide of the wheels over the ground. This measures it on the
simulated plant alone: the robot stands on the ramp, the upper body in the slope
posture, each wheel PD-held at its starting angle (estimator.harness.HoldAndDrive), and
the base's drift along x is taken between `settle` and `duration` seconds, with the
wheels' own rim travel (radius times the angle change) beside it: a drift much larger
than the rim travel is the contact sliding, not the wheels rolling.

The slide scales with sin(slope) and with the time step (figures in
docs/experiments.md and tests/test_omni_wheels.py), the signature of SAP's regularized friction (its slip velocity is the
regularization times the friction impulse, which is force times step) on the light
roller bodies, not of a friction limit: the ramp asks for a friction coefficient of 0.29
against the terrain's 0.8. The real robot is not expected to creep like this.

The creep coefficient (estimator.rolling_creep): per wheel, the slip of its contact
along its rolling direction (the constraint model's rolling row times the true
velocity, which is zero for rolling) over its traction (measured torque over radius),
averaged over the window: k = -slip R / tau. Held still it is the same on 7 and 16
deg; driven along the ramp (--speed) it is lower and depends on the direction. A linear
slip law is this creep's first approximation, within about 25 % while driving;
slope_16deg.yaml and slope_max.yaml use 0.8e-4, the mean of the driven fits
(docs/experiments.md, "Slope climbing at 16 deg").

    python -m dreamer_drake.analysis.ramp_creep [--slope DEG] [--time-step S]
        [--speed M/S ...] [--duration S]
"""

import argparse
import math
from dataclasses import dataclass

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import VectorLogSink

from dreamer_drake.constraints import MakeDreamerConstraints
from dreamer_drake.estimator.harness import (
    SLOPE_POSTURE, DrivePath, HoldAndDrive, base_twist_to_wheel_speeds)
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, WHEEL_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig, default_plant_config
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot


@dataclass
class RampCreep:
    slope_deg: float
    time_step: float
    drift_mps: float  # base x velocity, mean over the window (negative: down the ramp)
    rim_travel_mps: np.ndarray  # per wheel, radius times the angle change per second
    slip_mps: np.ndarray  # per wheel, the contact's mean slip along its rolling direction
    wheel_torque: np.ndarray  # per wheel, the mean motor torque (N m)
    # per wheel, -slip R / tau (m/s per N); nan where the wheel's torque is under
    # MIN_TORQUE (no traction to compare with)
    creep_coefficient: np.ndarray


MIN_TORQUE = 1.0  # N m
SAMPLE = 0.01  # s, the log's period


def measure_ramp_creep(slope_deg=16.0, time_step=0.001, x=1.4, settle=1.0,
                       duration=3.0, speed=0.0) -> RampCreep:
    """The drift of the held robot standing at ground x on a ramp of slope_deg (the
    ramp's foot at 0.9 m; 0: the flat board), between settle and duration seconds.
    speed (m/s, along the ramp, + up): the wheels driven at it instead of held (the
    travel centred on x); the drift is then the base's x velocity less the commanded
    speed's."""
    if not (0.0 < settle < duration):
        raise ValueError(f"need 0 < settle < duration, got settle={settle}, "
                         f"duration={duration}")
    if speed != 0.0 and settle < 1.0:
        raise ValueError(f"settle: {settle} s is too short for a driven run (the wheels "
                         "start at 0.5 s and reach the speed at 1.0 s)")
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
    # Set down at rest first: accelerating while the rollers settle tips it over.
    path = DrivePath(segments=[(duration, 0.0, speed, 0.0)], blend=0.5, rest=0.5)
    W = base_twist_to_wheel_speeds(model)
    cos_a = math.cos(math.radians(slope_deg))
    x = x - 0.5 * speed * cos_a * (duration - path.rest)
    hold = builder.AddSystem(HoldAndDrive(model, wheel_speeds=lambda t: W @ path.twist(t),
                                          posture=SLOPE_POSTURE))
    builder.Connect(robot.GetOutputPort("true_state"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), robot.GetInputPort("motor_torques"))
    state_log = builder.AddSystem(VectorLogSink(model.nq + model.nv, SAMPLE))
    torque_log = builder.AddSystem(VectorLogSink(len(ACTUATED_JOINTS), SAMPLE))
    builder.Connect(robot.GetOutputPort("true_state"), state_log.get_input_port())
    builder.Connect(hold.get_output_port(), torque_log.get_input_port())
    normal_log = builder.AddSystem(VectorLogSink(9, SAMPLE))
    builder.Connect(robot.GetOutputPort("true_terrain_normals"), normal_log.get_input_port())
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    robot.SetStanding(robot.GetMyMutableContextFromRoot(ctx), x=x, joints=SLOPE_POSTURE)
    Simulator(diagram, ctx).AdvanceTo(duration)
    times = state_log.FindLog(ctx).sample_times()
    window = np.flatnonzero(times >= settle - 1e-9)
    X = state_log.FindLog(ctx).data()[:, window]
    normals = normal_log.FindLog(ctx).data()[:, window]
    tau = torque_log.FindLog(ctx).data()[[ACTUATED_JOINTS.index(w) for w in WHEEL_JOINTS]]
    tau = tau[:, window].mean(axis=1)
    ix = model.indices
    wheels = ix.q_indices(WHEEL_JOINTS)
    span = times[window[-1]] - times[window[0]]
    radius = robot.sim.wheel_radius
    # The slip: the rolling rows (the terrain's normal under each true wheel) times the
    # true velocity.
    constraints = MakeDreamerConstraints(model)
    rows = [constraints.names.index(f"{w}_rolling") for w in WHEEL_JOINTS]
    ctx_model = model.plant.CreateDefaultContext()
    slips = []
    for k in range(X.shape[1]):
        model.plant.SetPositions(ctx_model, X[:model.nq, k])
        model.plant.SetVelocities(ctx_model, X[model.nq:, k])
        slips.append(constraints.Calc(ctx_model, normals[:, k]).J[rows] @ X[model.nq:, k])
    slip = np.mean(slips, axis=0)
    loaded = np.abs(tau) >= MIN_TORQUE
    coefficient = np.full(3, np.nan)
    coefficient[loaded] = -slip[loaded] * radius / tau[loaded]
    drift = (X[ix.base_q[4], -1] - X[ix.base_q[4], 0]) / span - speed * cos_a
    return RampCreep(slope_deg, time_step, drift,
                     radius * np.abs(X[wheels, -1] - X[wheels, 0]) / span, slip, tau,
                     coefficient)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--slope", type=float, nargs="+", default=[16.0],
                        help="ramp angles (deg; 0: the flat board)")
    parser.add_argument("--time-step", type=float, nargs="+", default=[0.001],
                        help="plant time steps (s)")
    parser.add_argument("--speed", type=float, nargs="+", default=[0.0],
                        help="wheels driven at this speed along the ramp (m/s, + up; "
                             "0: held)")
    parser.add_argument("--duration", type=float, default=3.0)
    args = parser.parse_args(argv)
    print("slope (deg)  step (ms)  speed (m/s)  base drift (mm/s)  wheel rim travel (mm/s)  "
          "creep coefficient per wheel (1e-4 m/s per N; -: unloaded)")
    for slope in args.slope:
        for h in args.time_step:
            for v in args.speed:
                c = measure_ramp_creep(slope, h, duration=args.duration, speed=v)
                print(f"{slope:10.1f}  {h * 1e3:9.2f}  {v:11.2f}  {c.drift_mps * 1e3:17.2f}  "
                      + " ".join(f"{r * 1e3:.2f}" for r in c.rim_travel_mps) + "  "
                      + " ".join("-" if not np.isfinite(k) else f"{k * 1e4:.3f}"
                                 for k in c.creep_coefficient), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
