"""The Scenario: one YAML file that fully describes a runnable closed-loop diagram.
Loaded with Drake's yaml_load_typed (unknown keys are errors); every field has a
commented default here and a row in diagrams/README.md."""

import dataclasses
from dataclasses import dataclass, field
import difflib
import math
from pathlib import Path
import re
import typing

import yaml

from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.multibody.plant import MultibodyPlantConfig

from dreamer_drake.model.model_error import ModelErrorConfig
from dreamer_drake.model.omni_rollers import OmniRollerConfig
from dreamer_drake.model.simulated_plant import default_plant_config
from dreamer_drake.model.terrain import TerrainConfig
from dreamer_drake.controller.joint_limit_guard import JointLimitGuardConfig
from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevelConfig
from dreamer_drake.controller.inequality_qp import InequalityQpConfig
from dreamer_drake.dynamics.constrained_dynamics import BACKENDS
from dreamer_drake.controller.torque_limit_level import TorqueLimitLevelConfig
from dreamer_drake.dynamics.hand_force_observer import HandForceObserverConfig
from dreamer_drake.errors import did_you_mean, with_suggestion
from dreamer_drake.estimator.estimator import EstimatorConfig
from dreamer_drake.robot.sensors import SensorConfig
from dreamer_drake.scenario.disturbances import DisturbancesConfig
from dreamer_drake.skills.operator_events import OperatorEvent
from dreamer_drake.skills.skill_config import SkillConfig
from dreamer_drake.skills.skill_fsm import SafetyConfig

METRIC_NAMES = ("fell", "sim_time_s", "wall_time_s", "realtime_factor", "com_error_max_m",
                "com_error_rms_m", "hand_error_max_m", "hand_error_rms_m",
                "hand_base_error_max_m", "posture_error_final_rad", "distance_climbed_m",
                "base_speed_max_mps", "wheel_slip_max_mps", "wheel_slip_fraction",
                "torque_saturation_fraction", "contact_bound_fraction", "push_responses")


@dataclass
class InitialPoseConfig:
    # Ground-plane position (m) and heading (deg) of the base; it stands on the terrain.
    x: float = 0.0
    y: float = 0.0
    yaw_deg: float = 0.0
    # Joint angles (deg) by name; unnamed joints 0, thorax follows the hip (the wire).
    joints_deg: dict[str, float] = field(default_factory=lambda: {"right_j3": 90.0})


@dataclass
class Scenario:
    # Free text.
    name: str = ""
    description: str = ""
    # Simulated time (s).
    duration: float = 10.0
    # Controller period (s): the whole-body controller, state machine and estimator.
    controller_period: float = 0.001
    # The implementation of the controller's and the estimator's ticks: "compiled" (the
    # C++ core) or "reference" (the numpy code it is tested against; slower, same
    # torques and estimates to rounding).
    backend: str = "compiled"
    # Where the controller's state comes from: "estimator" (sensors) or "true_state".
    state_source: str = "estimator"
    # The simulated plant: Drake's settings (SAP, 1 ms), the omni rollers, the terrain.
    plant: MultibodyPlantConfig = field(default_factory=default_plant_config)
    rollers: OmniRollerConfig = field(default_factory=OmniRollerConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    # How the simulated robot differs from the controller's model (dreamer.urdf):
    # masses, centres of mass, wheel radius, motor torques. None by default.
    model_error: ModelErrorConfig = field(default_factory=ModelErrorConfig)
    # The simulated IMU and encoders (noise, bias, rates), and the estimator.
    sensors: SensorConfig = field(default_factory=SensorConfig)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    # Give the estimator the static terrain's map (per-wheel normals on the boards);
    # False: it takes the base's plane under every wheel.
    estimator_terrain_map: bool = True
    # Where the robot starts (the base on the ground plane) and its joint angles.
    initial_pose: InitialPoseConfig = field(default_factory=InitialPoseConfig)
    # Extra skills (added to the built-in hold, safe, balance, kinesthetic, kinesthetic_steep,
    # hand_tracking; a skill of the same name replaces the built-in one).
    skills: list[SkillConfig] = field(default_factory=list)
    # Run-time parameters of the skills set before the run, 'skill.task.param': value
    # (the names of ControllerSystem.Parameters(), e.g. kinesthetic.com.slope_offset).
    skill_parameters: dict[str, float] = field(default_factory=dict)
    # The skill requested at start, and the motor switches at start.
    initial_skill: str = "hold"
    upper_body_enabled: bool = False
    base_enabled: bool = False
    # Operator events over time (enable_upper_body, enable_base, start_skill, ...).
    events: list[OperatorEvent] = field(default_factory=list)
    # The state machine's safety triggers (tilt, infeasible levels) that start the safe
    # skill.
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    # The controller's joint-limit guard (repelling torque near the position limits;
    # optional speed damper).
    joint_limit_guard: JointLimitGuardConfig = field(default_factory=JointLimitGuardConfig)
    # The joint position limits inside the hierarchy (saturation in the null space;
    # controller/joint_limit_level.py). Off by default.
    joint_limits: JointLimitLevelConfig = field(default_factory=JointLimitLevelConfig)
    # Unilateral wheel contacts inside the hierarchy: each wheel's load held at a least
    # value, its traction in a friction cone (controller/contact_force_level.py). Off
    # by default.
    contact_forces: ContactForceLevelConfig = field(default_factory=ContactForceLevelConfig)
    # The motors' torque limits inside the hierarchy: a motor driven past its limit held
    # at it, the levels redistributed on the others (controller/torque_limit_level.py).
    # Off by default.
    torque_limits: TorqueLimitLevelConfig = field(default_factory=TorqueLimitLevelConfig)
    # The torque limits, the wheels' least load and friction cone and the joint limits
    # together as inequalities of a lexicographic QP on the hierarchy's torque
    # (controller/inequality_qp.py). Off by default.
    inequality_qp: InequalityQpConfig = field(default_factory=InequalityQpConfig)
    # The external force at the hand estimated from the model's dynamics and put into
    # the controller's model (dynamics/hand_force_observer.py). Off by default.
    hand_force_observer: HandForceObserverConfig = field(
        default_factory=HandForceObserverConfig)
    # Forces on the simulated robot: a person pulling the hand, pushes.
    disturbances: DisturbancesConfig = field(default_factory=DisturbancesConfig)
    # Metrics to report (empty: all that apply); names from METRIC_NAMES.
    metrics: list[str] = field(default_factory=list)
    # Sampling period of the logged signals (s).
    log_period: float = 0.01
    # Stop early when the robot falls (base tilt over 45 deg, or a body other than the
    # wheels touches the ground).
    stop_on_fall: bool = True

    def Validate(self, where: str = "scenario") -> None:
        if not self.duration > 0:
            raise ValueError(f"{where}.duration: must be > 0 s, got {self.duration}")
        if not (1e-4 <= self.controller_period <= 0.05):
            raise ValueError(f"{where}.controller_period: {self.controller_period} s is out of "
                             "range [0.0001, 0.05] s")
        if self.backend not in BACKENDS:
            raise ValueError(f"{where}.backend: '{self.backend}' unknown, allowed "
                             f"{list(BACKENDS)}")
        if self.state_source not in ("estimator", "true_state"):
            raise ValueError(f"{where}.state_source: '{self.state_source}' unknown, allowed "
                             "['estimator', 'true_state']")
        if not self.log_period > 0:
            raise ValueError(f"{where}.log_period: must be > 0 s, got {self.log_period}")
        _validate_plant(self.plant, f"{where}.plant")
        self.terrain.Validate(f"{where}.terrain")
        self.model_error.Validate(f"{where}.model_error")
        self.sensors.Validate(f"{where}.sensors")
        self.estimator.Validate(f"{where}.estimator")
        self.joint_limit_guard.Validate(f"{where}.joint_limit_guard")
        self.joint_limits.Validate(f"{where}.joint_limits")
        self.contact_forces.Validate(f"{where}.contact_forces")
        self.torque_limits.Validate(f"{where}.torque_limits")
        self.inequality_qp.Validate(f"{where}.inequality_qp")
        self.hand_force_observer.Validate(f"{where}.hand_force_observer")
        unknown = [m for m in self.metrics if m not in METRIC_NAMES]
        if unknown:
            raise ValueError(f"{where}.metrics: unknown {unknown}, allowed {list(METRIC_NAMES)}")
        for k, e in enumerate(self.events):
            e.Validate(f"{where}.events[{k}]")
        for name, value in self.initial_pose.joints_deg.items():
            if not math.isfinite(value):
                raise ValueError(f"{where}.initial_pose.joints_deg.{name}: not finite")


# MultibodyPlantConfig's enumerations (Drake checks them only when the plant is built).
PLANT_CONTACT_MODELS = ("point", "hydroelastic", "hydroelastic_with_fallback")
PLANT_SURFACE_REPRESENTATIONS = ("polygon", "triangle")


def _validate_plant(plant, where: str) -> None:
    if not plant.time_step > 0:
        raise ValueError(f"{where}.time_step: must be > 0 s (the wire's coupler constraint "
                         f"needs a discrete plant), got {plant.time_step}")
    if plant.discrete_contact_approximation != "sap":
        raise ValueError(f"{where}.discrete_contact_approximation: "
                         f"'{plant.discrete_contact_approximation}' unknown, allowed ['sap'] "
                         "(the wire's coupler constraint needs SAP)")
    if plant.contact_model not in PLANT_CONTACT_MODELS:
        raise ValueError(f"{where}.contact_model: '{plant.contact_model}' unknown, allowed "
                         f"{list(PLANT_CONTACT_MODELS)}")
    if plant.contact_surface_representation not in PLANT_SURFACE_REPRESENTATIONS:
        raise ValueError(f"{where}.contact_surface_representation: "
                         f"'{plant.contact_surface_representation}' unknown, allowed "
                         f"{list(PLANT_SURFACE_REPRESENTATIONS)}")


def _fields_of(schema):
    """(names, type hints) of a dataclass or a pydrake (pybind) config class, else None."""
    if dataclasses.is_dataclass(schema):
        return [f.name for f in dataclasses.fields(schema)], typing.get_type_hints(schema)
    if hasattr(schema, "__fields__"):
        return [f.name for f in schema.__fields__], {f.name: f.type for f in schema.__fields__}
    return None


def _find_bad_field(schema, data, where: str):
    """The first field of the raw YAML mapping `data` that does not load into `schema`,
    as 'where.field: why (allowed ...)', or None. Drake's yaml_load_typed names neither
    the section of an unknown key nor the field of a wrong-typed scalar."""
    names_hints = _fields_of(schema)
    if names_hints is None or not isinstance(data, dict):
        return None
    names, hints = names_hints
    for key, value in data.items():
        if key not in names:
            return (f"{where}.{key}: unknown field{did_you_mean(key, names)}; the fields of "
                    f"{where} are {names}")
        try:
            yaml_load_typed(schema=schema, data=yaml.safe_dump({key: value}))
        except (RuntimeError, ValueError, TypeError) as e:
            # Drake's own message names Python types ("<class 'bool'>"): ours says the
            # YAML a user writes.
            return _narrow(hints.get(key), value, f"{where}.{key}") or (
                f"{where}.{key}: expected {_type_name(hints.get(key))}, got {value!r}")
    return None


def _narrow(schema, value, where: str):
    args = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) is typing.Union and len(args) == 1:
        schema = args[0]  # Optional[T]
    if isinstance(value, dict):
        return _find_bad_field(schema, value, where)
    if typing.get_origin(schema) is list and isinstance(value, list) and args:
        for k, item in enumerate(value):
            found = _narrow(args[0], item, f"{where}[{k}]")
            if found:
                return found
    return None


def _type_name(schema) -> str:
    args = [a for a in typing.get_args(schema) if a is not type(None)]
    if typing.get_origin(schema) is typing.Union and len(args) == 1:
        return _type_name(args[0])  # Optional[T]: T or nothing (null)
    if schema is bool:
        return "true or false"
    if schema is int:
        return "an integer"
    if schema is float:
        return "float (a number)"
    return getattr(schema, "__name__", str(schema)).replace("typing.", "")


def _explain(data, error) -> str:
    """A located message for a yaml_load_typed failure on the raw mapping `data`."""
    if data is not None and not isinstance(data, dict):
        return (f"the file holds a YAML {type(data).__name__}, not a mapping of scenario "
                "fields (name: value lines)")
    try:
        return _find_bad_field(Scenario, data, "scenario") or str(error)
    except Exception:  # the locator must never hide the original error
        return str(error)


def load_scenario(path) -> Scenario:
    """Loads and validates a scenario file; errors name the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"scenario file not found: {path}{_similar_scenario(path)}")
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except (RuntimeError, ValueError, TypeError, yaml.YAMLError) as e:
        try:
            data = yaml.safe_load(path.read_text())
        except yaml.YAMLError:
            data = None
        message = " ".join(_explain(data, e).split())  # one line (YAML syntax errors)
        raise ValueError(f"{path}: {message}") from None
    try:
        scenario.Validate()
    except ValueError as e:
        raise ValueError(f"{path}: {with_suggestion(str(e))}") from None
    return scenario


DIAGRAMS = Path(__file__).resolve().parents[2] / "diagrams"


def scenario_names() -> list:
    """The names of the scenarios in diagrams/ (the file names without .yaml)."""
    return sorted(p.stem for p in DIAGRAMS.glob("*.yaml"))


def _similar_scenario(path: Path) -> str:
    """'; did you mean diagrams/x.yaml?' for a missing scenario file whose name is close
    to a file beside it or to a scenario of diagrams/, else ''."""
    stem = path.name.removesuffix(".yaml")
    for folder in (path.parent, DIAGRAMS):
        if not folder.is_dir():
            continue
        names = sorted(p.stem for p in folder.glob("*.yaml"))
        close = difflib.get_close_matches(stem, names, n=1, cutoff=0.6)
        if close:
            found = folder / f"{close[0]}.yaml"
            try:
                found = found.relative_to(Path.cwd())
            except ValueError:
                pass
            return f"; did you mean {found}?"
    return ""


def _path_parts(item: str, key: str) -> list:
    """'disturbances.pushes[0].force' -> ['disturbances', 'pushes', 0, 'force']."""
    parts = []
    for name in key.split("."):
        m = re.fullmatch(r"([^\[\]]+)((?:\[\d+\])*)", name)
        if not m:
            raise ValueError(f"--set {item}: '{name}' is not a field name or name[index]")
        parts.append(m.group(1))
        parts += [int(k) for k in re.findall(r"\[(\d+)\]", m.group(2))]
    return parts


def apply_overrides(scenario: Scenario, overrides: list[str]) -> Scenario:
    """`--set key=value` overrides, e.g. terrain.slope_deg=16, duration=5 or
    disturbances.pushes[0].duration=0.3 (an item of a list by its index); the value is
    parsed as YAML and the whole scenario is re-validated."""
    data = yaml.safe_load(yaml_dump_typed(scenario))
    for item in overrides:
        if "=" not in item:
            raise ValueError(f"--set {item}: expected key=value")
        key, value = item.split("=", 1)
        node = data
        parts = _path_parts(item, key)
        for before, p in zip([None] + parts, parts[:-1]):
            if isinstance(p, int):
                if not isinstance(node, list) or p >= len(node):
                    size = len(node) if isinstance(node, list) else 0
                    raise ValueError(f"--set {item}: '{before}' has no item [{p}] "
                                     f"({size} items)")
            elif not isinstance(node, dict) or p not in node:
                hint = did_you_mean(p, node) if isinstance(node, dict) else ""
                raise ValueError(f"--set {item}: no field '{p}' in the scenario{hint}")
            node = node[p]
        last = parts[-1]
        if isinstance(last, int):
            if not isinstance(node, list) or last >= len(node):
                raise ValueError(f"--set {item}: no item [{last}] to set")
        elif not isinstance(node, dict):
            raise ValueError(f"--set {item}: '{parts[-2]}' is not a section")
        node[last] = yaml.safe_load(value)
    try:
        result = yaml_load_typed(schema=Scenario, data=yaml.safe_dump(data))
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"--set: {_explain(data, e)}") from None
    try:
        result.Validate()
    except ValueError as e:
        raise ValueError(with_suggestion(str(e))) from None
    return result
