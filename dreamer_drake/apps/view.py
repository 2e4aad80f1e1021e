"""`dreamer-drake view`: the simulated Dreamer standing on a terrain, drawn in Meshcat.

Nothing is simulated: the diagram (simulated plant + MeshcatVisualizer) is built, the
robot's standing pose is set in the context and published once with the camera on
the robot, and the process then keeps the Meshcat server alive until Ctrl-C (or until
--duration seconds have passed).
"""

import math
import sys
import time

from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.errors import UsageError
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer, SimulatedPlantConfig
from dreamer_drake.model.terrain import TERRAIN_KINDS, TerrainConfig
from dreamer_drake.scenario.meshcat_overlay import CameraFollower

# The pose shown: upright torso, right elbow bent 90 deg.
VIEW_JOINTS = {"right_j3": math.pi / 2}

# Command-line option of each TerrainConfig field the view exposes (for error messages).
_OPTION_OF_FIELD = {"kind": "--terrain", "slope_deg": "--slope-deg"}


def build_view_diagram(terrain_config: TerrainConfig, meshcat: Meshcat):
    """Diagram with the simulated robot on `terrain_config` and a MeshcatVisualizer
    (illustration geometry), and a context holding the standing pose.
    Returns (diagram, context, simulated_plant)."""
    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder, SimulatedPlantConfig(terrain=terrain_config))
    MeshcatVisualizer.AddToBuilder(builder, sim.scene_graph, meshcat,
                                   MeshcatVisualizerParams(role=Role.kIllustration))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = sim.plant.GetMyMutableContextFromRoot(context)
    sim.plant.SetPositions(plant_context, sim.StandingPositions(joints=VIEW_JOINTS))
    return diagram, context, sim


def run_view(terrain_config: TerrainConfig, port: int | None = None,
             duration: float | None = None) -> None:
    """Publishes the standing robot to Meshcat, prints `Meshcat: <url>` on stdout, then
    waits until Ctrl-C or, if given, until `duration` seconds have passed."""
    terrain_config.Validate()
    meshcat = Meshcat(port)
    diagram, context, _ = build_view_diagram(terrain_config, meshcat)
    diagram.ForcedPublish(context)
    # The camera on the robot, as in a scenario's run.
    meshcat.SetCameraPose(*CameraFollower.pose_for([0.0, 0.0, 0.0]))
    print(f"Meshcat: {meshcat.web_url()}", flush=True)
    deadline = None if duration is None else time.monotonic() + duration
    try:
        while deadline is None or time.monotonic() < deadline:
            time.sleep(0.1 if deadline is None else max(0.0, min(0.1, deadline - time.monotonic())))
    except KeyboardInterrupt:
        print("stopped", file=sys.stderr, flush=True)


# --- command line (registered in dreamer_drake/cli.py) ---

def add_arguments(parser) -> None:
    defaults = TerrainConfig()
    parser.add_argument("--terrain", default=defaults.kind, metavar="KIND",
                        help=f"terrain: {' | '.join(TERRAIN_KINDS)} (default: %(default)s)")
    parser.add_argument("--slope-deg", type=float, default=defaults.slope_deg, metavar="X",
                        help="ramp angle of the 'slope' terrain in degrees "
                             "(default: %(default)s)")
    parser.add_argument("--port", type=int, default=None, metavar="N",
                        help="Meshcat port (default: the first free one from 7000)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="exit after S seconds (default: run until Ctrl-C)")


def terrain_config_from_args(args) -> TerrainConfig:
    """The TerrainConfig of the options; its Validate() errors are re-worded to name the
    command-line option."""
    config = TerrainConfig(kind=args.terrain, slope_deg=args.slope_deg)
    try:
        config.Validate(where="terrain")
    except ValueError as e:
        field, _, rest = str(e).partition(": ")
        option = _OPTION_OF_FIELD.get(field.removeprefix("terrain."))
        raise UsageError(f"{option}: {rest}" if option else str(e)) from None
    return config


def main(args) -> int:
    config = terrain_config_from_args(args)
    if args.duration is not None and not args.duration >= 0:
        raise UsageError(f"--duration: {args.duration} is out of range [0, inf) s")
    if args.port is not None and not (args.port == 0 or 1024 <= args.port <= 65535):
        raise UsageError(f"--port: {args.port} is out of range: 0 (any free port) "
                         "or [1024, 65535]")
    run_view(config, port=args.port, duration=args.duration)
    return 0
