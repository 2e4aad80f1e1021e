"""The package's layers, lowest first: the one statement of which part may import which.

A module may import from its own subpackage and from the layers below its own; never
from a layer above, nor from another part of its own layer. The data flow reads
upwards: the models, the constraints and dynamics on them, the tasks; the sensors feed
the estimator, the tasks feed the controller, which makes the torques; the skills
drive the controller and the controller system joins the three; scenarios run it
against the simulated robot (directly or through the LCM link of `hardware`, which
knows nothing above it); sweeps and benchmarks run scenarios; the commands sit on top.
tests/test_layering.py checks every import of the source against it."""

LAYERS = (
    # errors and error messages, 3-vector helpers, the compiled core, this file
    ("errors", "vec3", "_core", "layers"),
    # the control model and the simulated plant, the terrain, the joint indices
    ("model",),
    # the wheels' contact and rolling constraints; the constrained dynamics
    ("constraints", "dynamics"),
    # the operational tasks; the sensors and the simulated robot
    ("tasks", "robot"),
    # the whole-body controller; the state estimator; the LCM link to the robot
    ("controller", "estimator", "hardware"),
    # skills from YAML and the skill state machine
    ("skills",),
    # the controller system: the skill state machine, the estimator and the controller
    ("system",),
    # scenarios and their runs (direct and over the LCM loopback); offline analyses
    ("scenario", "analysis"),
    # many perturbed runs on Dask; the timing benchmarks
    ("sweep", "benchmarks"),
    # the subcommands, one module each
    ("apps",),
    # the console script
    ("cli",),
)
