"""`dreamer-drake benchmark`: per-tick cost of the controller (and, when present, the
estimator), printed as a table and optionally written as JSON. Figures are machine
dependent: run on a quiet machine, compare ratios measured in one run."""

import dataclasses
from importlib.metadata import version
import json
import math
from pathlib import Path
import platform
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from dreamer_drake.benchmarks.estimator import benchmark_estimator
from dreamer_drake.controller import ControllerMemory, Level, Skill, WholeBodyControl
from dreamer_drake.dynamics.constrained_dynamics import BACKENDS
from dreamer_drake.controller.contact_force_level import ContactForceLevelConfig
from dreamer_drake.controller.inequality_qp import InequalityQp, InequalityQpConfig
from dreamer_drake.controller.joint_limit_level import JointLimitLevelConfig
from dreamer_drake.controller.paper_skills import (
    NOMINAL_HAND_BASE, base_damping_task, com_task, nominal_posture, posture_task)
from dreamer_drake.dynamics.hand_force_observer import HandForceObserverConfig
from dreamer_drake.estimator.harness import odometry_figures
from dreamer_drake.model import ControlModel
from dreamer_drake.model.omni_rollers import OmniRollerConfig
from dreamer_drake.model.paths import dreamer_urdf_path
from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS
from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.model.terrain import Terrain, TerrainConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot
from dreamer_drake.scenario.loop_profile import CATEGORIES, LoopProfile
from dreamer_drake.scenario.run import make_robot, make_skills, run
from dreamer_drake.scenario.scenario import load_scenario
from dreamer_drake.tasks import HandBaseTask, HandOrientationTask, JointTask

FLAT = np.tile([0.0, 0.0, 1.0], 3)


def _states(model, n, seed=0):
    """n states near the nominal pose (random joint offsets and velocities)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        joints = {"right_j3": np.pi / 2 + rng.uniform(-0.3, 0.3),
                  "right_j0": rng.uniform(-0.2, 0.5), "hip_pitch": rng.uniform(-0.1, 0.3),
                  "waist_yaw": rng.uniform(-0.3, 0.3)}
        q = model.DefaultPositions(joints=joints)
        v = rng.normal(scale=0.2, size=model.nv)
        out.append((q, v))
    return out


def _states_in_range(model, n, seed=0):
    """n states with the upper-body joints anywhere in their range (thorax = hip), so
    that joints are near their limits: the joint-limit level's cost."""
    rng = np.random.default_rng(seed)
    idx = model.indices.joints
    out = []
    for _ in range(n):
        joints = {name: rng.uniform(idx[name].lower, idx[name].upper)
                  for name in UPPER_BODY_JOINTS}
        joints["thorax_pitch"] = joints["hip_pitch"]
        out.append((model.DefaultPositions(joints=joints), rng.normal(scale=0.5, size=model.nv)))
    return out


def _joint_limit_level_figures(model, ticks):
    """Tick time with the joint-limit level off and on, on the same states in range."""
    states = _states_in_range(model, 50)
    result, on = _off_on_figures(model, states, ticks,
                                 joint_limits=JointLimitLevelConfig(enabled=True))
    passes = [on.Compute(q, v, FLAT, paper_skill(), 0.0).status.passes for q, v in states]
    result.update(states_saturated_fraction=float(np.mean(np.array(passes) > 1)),
                  passes_mean=float(np.mean(passes)))
    return result


def _contact_force_level_figures(model, ticks):
    """Tick time with the contact-force level off and on (least load 50 N, friction
    0.6), on the same states in range (on many of them the plain hierarchy leaves a
    wheel light or pulled on)."""
    states = _states_in_range(model, 50)
    config = ContactForceLevelConfig(enabled=True, min_normal_force=50.0, friction=0.6)
    result, on = _off_on_figures(model, states, ticks, contact_forces=config)
    held = [len(on.Compute(q, v, FLAT, paper_skill(), 0.0).status.contact_bounds_held)
            for q, v in states]
    passes = [on.Compute(q, v, FLAT, paper_skill(), 0.0).status.passes for q, v in states]
    result.update(states_held_fraction=float(np.mean(np.array(held) > 0)),
                  passes_mean=float(np.mean(passes)))
    return result


def _inequality_qp_figures(model, ticks):
    """Tick time with the inequality QP off and on (least load 50 N, friction 0.6,
    the joint limits), on the same states in range, and the stages it solved."""
    states = _states_in_range(model, 50)
    config = InequalityQpConfig(enabled=True, min_normal_force=50.0, friction=0.6)
    result, on = _off_on_figures(model, states, ticks, inequality_qp=config)
    stages = [on.Compute(q, v, FLAT, paper_skill(), 0.0).status.qp_stages for q, v in states]
    result.update(states_solved_fraction=float(np.mean(np.array(stages) > 0)),
                  stages_mean=float(np.mean(stages)))
    return result


def _qp_solver_figures(model, n_states):
    """The inequality QP's solve (InequalityQp.Solve, every stage) per tick, DAQP and
    Clarabel on the same problems in one run, alternating: the problems the
    slope_16deg.yaml controller options build on states in range where the
    hierarchy's torque breaks a bound."""
    scenario = _slope_16deg_scenario()
    skill = make_skills(scenario)["kinesthetic_steep"]
    control = WholeBodyControl(model, inequality_qp=scenario.inequality_qp,
                               hand_force_observer=scenario.hand_force_observer)
    problems = []
    solve = control.inequality_qp.Solve

    def record(*args):
        problems.append(args)
        return solve(*args)

    control.inequality_qp.Solve = record
    for q, v in _states_in_range(model, n_states, seed=2):
        control.Compute(q, v, FLAT, skill, 20.0, ControllerMemory())
    qps = {name: InequalityQp(model, control.limits,
                              dataclasses.replace(scenario.inequality_qp, solver=name))
           for name in ("daqp", "clarabel")}
    times = {name: [] for name in qps}
    for _ in range(2):  # the first pass warms both up
        for name in times:
            times[name].clear()
        for p in problems:
            for name, qp in qps.items():
                t0 = time.perf_counter()
                qp.Solve(*p)
                times[name].append(time.perf_counter() - t0)
    out = {"problems": len(problems), "states": n_states,
           "stages_mean": float(np.mean([1 + len(p[1]) for p in problems]))}
    for name, t in times.items():
        us = np.array(t) * 1e6
        out[f"{name}_median_us"] = float(np.median(us))
        out[f"{name}_p99_us"] = float(np.percentile(us, 99))
    out["speedup_median"] = out["clarabel_median_us"] / out["daqp_median_us"]
    return out


def _hand_force_observer_figures(model, ticks):
    """Tick time with the hand force observer off and on (paper skill): on nominal
    states, and on states with the hip and the elbow at their upper limits (the hard-
    stop torques' non-negative least squares runs every tick)."""
    config = HandForceObserverConfig(enabled=True)
    result = _off_on_figures(model, _states(model, 50), ticks, hand_force_observer=config)[0]
    idx = model.indices.joints
    at_stops = []
    for q, v in _states(model, 50, seed=1):
        q = q.copy()
        for name in ("hip_pitch", "thorax_pitch", "right_j3"):
            q[idx[name].q] = idx[name].upper
        at_stops.append((q, v))
    stops = _off_on_figures(model, at_stops, ticks, hand_force_observer=config)[0]
    result.update({f"{k}_at_stops": val for k, val in stops.items()})
    return result


def _off_on_figures(model, states, ticks, **option):
    """(figures, controller with the option on): the paper skill's tick time on the
    same states without and with one WholeBodyControl option."""
    on = WholeBodyControl(model, **option)
    us_off, _ = _time_ticks(WholeBodyControl(model), paper_skill(), states, ticks)
    us_on, _ = _time_ticks(on, paper_skill(), states, ticks)
    return {"median_us_off": float(np.median(us_off)), "median_us_on": float(np.median(us_on)),
            "p99_us_on": float(np.percentile(us_on, 99))}, on


def _time_ticks(control, skill, states, ticks):
    memory = ControllerMemory()
    times, breakdown = [], []
    control.timing = {}
    for k in range(ticks):
        q, v = states[k % len(states)]
        t0 = time.perf_counter()
        control.Compute(q, v, FLAT, skill, 1e-3 * k, memory)
        times.append(time.perf_counter() - t0)
        breakdown.append(dict(control.timing))
    control.timing = None
    us = np.array(times[ticks // 10:]) * 1e6  # drop warm-up
    return us, breakdown[ticks // 10:]


def paper_skill():
    """The paper's three-level skill: CoM > hand relative to base > posture."""
    return Skill("paper", [Level([com_task()]),
                           Level([HandBaseTask(kp=100.0, kd=20.0, goal=NOMINAL_HAND_BASE)]),
                           Level([posture_task()])])


def skill_with_levels(n: int) -> Skill:
    """1..6 levels: CoM, hand-base, base, hand orientation, waist joint, posture."""
    pool = [lambda: com_task(), lambda: HandBaseTask(kp=100.0, kd=20.0, goal=NOMINAL_HAND_BASE),
            lambda: base_damping_task(),
            lambda: HandOrientationTask(kp=50.0, kd=14.0, goal=np.eye(3)),
            lambda: JointTask("waist", "waist_yaw", kp=20.0, kd=9.0, goal=[0.0])]
    levels = [Level([make()]) for make in pool[:n - 1]] + [Level([posture_task()])]
    return Skill(f"levels_{n}", levels)


def two_arm_urdf_text() -> str:
    """dreamer.urdf with a mirrored left arm (joints left_j0..6), for the 26-DoF scaling
    figure. Its joints are in the model but not motors of U (cost is what is measured)."""
    tree = ET.parse(dreamer_urdf_path())
    root = tree.getroot()
    arm_links = {"right_shoulder_link", "right_abductor_link", "right_upper_arm_link",
                 "right_elbow_link", "right_forearm_link", "right_wrist_pitch_link",
                 "right_wrist_yaw_link", "hand"}
    new = []
    for el in list(root):
        if el.tag == "link" and el.get("name") in arm_links:
            c = ET.fromstring(ET.tostring(el))
            c.set("name", "left_" + el.get("name"))
            new.append(c)
        if el.tag == "joint" and el.find("child").get("link") in arm_links:
            c = ET.fromstring(ET.tostring(el))
            c.set("name", el.get("name").replace("right_", "left_").replace("hand_mount", "left_hand_mount"))
            parent = c.find("parent")
            if parent.get("link") != "thorax_link":
                parent.set("link", "left_" + parent.get("link"))
            c.find("child").set("link", "left_" + c.find("child").get("link"))
            origin = c.find("origin")
            xyz = [float(x) for x in origin.get("xyz").split()]
            origin.set("xyz", f"{xyz[0]} {-xyz[1]} {xyz[2]}")
            new.append(c)
    for c in new:
        root.append(c)
    return ET.tostring(root, encoding="unicode")


def plant_realtime_factor(roller_count: int, sim_seconds: float = 1.0) -> float:
    """Real-time factor of the simulated plant alone: the robot standing on flat
    ground with zero motor torques (it sags onto its joint limits), SAP at 1 ms."""
    builder = DiagramBuilder()
    robot = builder.AddSystem(SimulatedRobot(SimulatedPlantConfig(
        rollers=OmniRollerConfig(count=roller_count))))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    robot_ctx = robot.GetMyMutableContextFromRoot(context)
    robot.GetInputPort("motor_torques").FixValue(robot_ctx, np.zeros(12))
    robot.SetStanding(robot_ctx)
    simulator = Simulator(diagram, context)
    simulator.Initialize()
    t0 = time.perf_counter()
    simulator.AdvanceTo(sim_seconds)
    return sim_seconds / (time.perf_counter() - t0)


def plant_replay_wall(scenario, times, torques, sim_seconds: float) -> float:
    """Wall time (s) of the scenario's simulated plant alone, from its initial pose,
    driven open loop by a closed-loop run's logged motor torques (times (N,), torques
    (12, N); a zero-order hold at the log period): the plant's share of that run,
    estimated. The simulated robot's Python systems that are not the plant (its sensor
    sampler) are timed (LoopProfile) and their time left out."""
    with LoopProfile() as profile:
        builder = DiagramBuilder()
        robot = builder.AddSystem(make_robot(scenario))
        if len(times) >= 2:
            source = builder.AddSystem(TrajectorySource(
                PiecewisePolynomial.ZeroOrderHold(np.asarray(times), np.asarray(torques))))
            builder.Connect(source.get_output_port(), robot.GetInputPort("motor_torques"))
        diagram = builder.Build()
        context = diagram.CreateDefaultContext()
        robot_ctx = robot.GetMyMutableContextFromRoot(context)
        if len(times) < 2:
            robot.GetInputPort("motor_torques").FixValue(robot_ctx, np.zeros(12))
        pose = scenario.initial_pose
        robot.SetStanding(robot_ctx, x=pose.x, y=pose.y, yaw=math.radians(pose.yaw_deg),
                          joints={k: math.radians(v) for k, v in pose.joints_deg.items()})
        simulator = Simulator(diagram, context)
        simulator.Initialize()
        t0 = time.perf_counter()
        for c in profile.seconds:  # the run only
            profile.seconds[c] = 0.0
        simulator.AdvanceTo(sim_seconds)
        wall = time.perf_counter() - t0
    return wall - sum(v for c, v in profile.seconds.items() if c != "plant")


def scenario_figures(seconds: float = 2.0, meshcat: bool = True, names=None) -> dict:
    """Per scenario of diagrams/ (or those in `names`), over its first `seconds` of
    simulated time: the real-time factor with Meshcat off (and on, a Meshcat server in
    this process, no browser), and the share of wall time per system from a second,
    profiled run (scenario/loop_profile.py; the plant's share from the plant alone
    replaying that run's torques, plant_replay_wall)."""
    out = {}
    mc = None
    if meshcat:
        mc = Meshcat()
    for path in sorted((Path(__file__).resolve().parents[2] / "diagrams").glob("*.yaml")):
        if names and path.stem not in names:
            continue
        scenario = load_scenario(path)
        T = min(seconds, scenario.duration)
        row = {"sim_seconds": T}
        r = run(scenario=scenario, duration=T, progress=False)
        row["realtime_factor"] = r.metrics["realtime_factor"]
        with LoopProfile() as profile:
            rp = run(scenario=scenario, duration=T, progress=False)
        wall = rp.metrics["wall_time_s"]
        plant_wall = plant_replay_wall(scenario, rp.times, rp.torques, T)
        row["profiled_realtime_factor"] = rp.metrics["realtime_factor"]
        row["plant_alone_realtime_factor"] = T / plant_wall if plant_wall > 0 else None
        row["shares"] = profile.shares(wall, plant_wall)
        row["calls_per_tick"] = {c: n * 1e-3 / T for c, n in profile.calls.items()}
        if mc is not None:
            row["realtime_factor_meshcat"] = run(scenario=scenario, meshcat=mc, duration=T,
                                                 progress=False).metrics["realtime_factor"]
            mc.Delete()
        out[path.stem] = row
    return out


def run_scenario_benchmark(seconds: float = 2.0, json_path=None, meshcat: bool = True,
                           names=None) -> dict:
    """`dreamer-drake benchmark --scenarios`: scenario_figures, printed as a table and
    written as JSON to json_path ("-": standard output, instead of the table)."""
    result = {"machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                         f"Python {platform.python_version()}",
              "drake_version": _drake_version(),
              "scenarios": scenario_figures(seconds, meshcat=meshcat, names=names)}
    if json_path == "-":
        json.dump(result, sys.stdout, indent=2)
        print()
        return result
    _print_scenarios(result)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(result, f, indent=2)
    return result


def _print_scenarios(r):
    print(f"machine: {r['machine']}, drake {r['drake_version']}")
    cols = list(CATEGORIES) + ["deepcopy"]
    print(f"{'scenario':28s} {'x real':>6s} {'Meshcat':>7s}  " +
          " ".join(f"{c[:8]:>8s}" for c in cols) + "   (share of wall time, %)")
    for name, row in r["scenarios"].items():
        mc = row.get("realtime_factor_meshcat")
        print(f"{name:28s} {row['realtime_factor']:6.2f} "
              f"{'' if mc is None else f'{mc:7.2f}':>7s}  " +
              " ".join(f"{100 * row['shares'].get(c, 0.0):8.1f}" for c in cols))


def _time_backends(model, skill, states, ticks, **options):
    """Tick times (us) of the compiled and the reference backend on the same states,
    alternating tick by tick so that both see the same machine load."""
    controls = {b: WholeBodyControl(model, backend=b, **options) for b in BACKENDS}
    memories = {b: ControllerMemory() for b in BACKENDS}
    times = {b: [] for b in BACKENDS}
    for k in range(ticks):
        q, v = states[k % len(states)]
        for b in BACKENDS:
            t0 = time.perf_counter()
            controls[b].Compute(q, v, FLAT, skill, 1e-3 * k, memories[b])
            times[b].append(time.perf_counter() - t0)
    return {b: np.array(x[ticks // 10:]) * 1e6 for b, x in times.items()}


def _both(model, skill, states, ticks, **options) -> dict:
    us = _time_backends(model, skill, states, ticks, **options)
    c, r = us["compiled"], us["reference"]
    return {"median_us": float(np.median(c)), "p99_us": float(np.percentile(c, 99)),
            "reference_median_us": float(np.median(r)),
            "reference_p99_us": float(np.percentile(r, 99)),
            "speedup": float(np.median(r) / np.median(c))}


class _TimedPlant:
    """A MultibodyPlant stand-in that times every call made through it (the pydrake
    calls of a tick); attribute reads pass through."""

    def __init__(self, plant):
        self._plant, self.seconds = plant, 0.0

    def __getattr__(self, name):
        attr = getattr(self._plant, name)
        if not callable(attr):
            return attr

        def timed(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return attr(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0
        return timed


def _pydrake_share(model, skill, states, ticks) -> float:
    """The fraction of the compiled tick spent inside pydrake calls (the plant's
    kinematics and dynamics): the floor a compiled core leaves. The timing wrapper's own
    cost counts in the tick, so the share is a slight underestimate."""
    control = WholeBodyControl(model)
    memory = ControllerMemory()
    plant = model.plant
    timed = _TimedPlant(plant)
    model.plant = timed
    try:
        total = 0.0
        for k in range(ticks):
            q, v = states[k % len(states)]
            t0 = time.perf_counter()
            control.Compute(q, v, FLAT, skill, 1e-3 * k, memory)
            total += time.perf_counter() - t0
    finally:
        model.plant = plant
    return timed.seconds / total


def _slope_16deg_scenario():
    return load_scenario(Path(__file__).resolve().parents[2] / "diagrams" / "slope_16deg.yaml")


def slope_16deg_controller_options() -> dict:
    """The controller options of diagrams/slope_16deg.yaml (inequality QP, hand force
    observer), as WholeBodyControl keyword arguments."""
    scenario = _slope_16deg_scenario()
    return dict(inequality_qp=scenario.inequality_qp,
                hand_force_observer=scenario.hand_force_observer)


def _qp_states(model, n, options):
    """n states with the joints anywhere in their range on which the inequality QP
    runs (its stages are solved: the hierarchy's torque breaks a bound)."""
    probe = WholeBodyControl(model, backend="reference", **options)
    out = []
    for q, v in _states_in_range(model, 8 * n, seed=5):
        if probe.Compute(q, v, FLAT, paper_skill(), 0.0).status.qp_stages > 0:
            out.append((q, v))
            if len(out) == n:
                break
    return out


def run_benchmark(ticks: int = 2000, json_path=None, quick: bool = False) -> dict:
    ticks = 300 if quick else ticks
    model = ControlModel()
    control = WholeBodyControl(model)
    states = _states(model, 50)
    us, breakdown = _time_ticks(control, paper_skill(), states, ticks)
    paper = _both(model, paper_skill(), states, ticks)
    few = max(200, ticks // 4)
    options = slope_16deg_controller_options()
    qp = _both(model, paper_skill(), _qp_states(model, 20 if quick else 50, options), few,
               **options)
    result = {
        "machine": f"{platform.node()} {platform.processor() or platform.machine()}, "
                   f"Python {platform.python_version()}",
        "drake_version": _drake_version(),
        "ticks": len(us),
        "controller_tick_median_us": float(np.median(us)),
        "controller_tick_p99_us": float(np.percentile(us, 99)),
        "controller_tick_reference_median_us": paper["reference_median_us"],
        "controller_tick_reference_p99_us": paper["reference_p99_us"],
        "speedup_vs_reference": paper["speedup"],
        "controller_tick_qp_median_us": qp["median_us"],
        "controller_tick_qp_p99_us": qp["p99_us"],
        "controller_tick_qp_reference_median_us": qp["reference_median_us"],
        "speedup_vs_reference_qp": qp["speedup"],
        "pydrake_share": _pydrake_share(model, paper_skill(), states, few),
        "breakdown_median_us": {
            key: float(np.median([b[key] for b in breakdown]) * 1e6)
            for key in ("model_and_constraints", "constrained_dynamics", "hierarchy",
                        "torque_limits")},
        "scaling_levels": {str(n): _both(model, skill_with_levels(n), states, few)
                           for n in range(1, 7)},
    }
    model26 = ControlModel(urdf_text=two_arm_urdf_text())
    result["scaling_dofs"] = {"19": {k: paper[k] for k in ("median_us", "reference_median_us")},
                              str(model26.nv): _both(model26, paper_skill(),
                                                     _states(model26, 50), few)}
    result["joint_limit_level"] = _joint_limit_level_figures(model, max(200, ticks // 4))
    result["contact_force_level"] = _contact_force_level_figures(model, max(200, ticks // 4))
    result["inequality_qp"] = _inequality_qp_figures(model, max(200, ticks // 4))
    result["inequality_qp_solvers"] = _qp_solver_figures(model, 60 if quick else 250)
    result["hand_force_observer"] = _hand_force_observer_figures(model, max(200, ticks // 4))
    result["plant_realtime_factor_by_roller_count"] = {
        str(n): float(plant_realtime_factor(n, 0.3 if quick else 1.0)) for n in (6, 10, 14)}
    try:
        # Both backends in the same run: the speed-up is their ratio of medians.
        for prefix, terrain in (("estimator", None),
                                ("estimator_with_map", Terrain(TerrainConfig(kind="flat")))):
            for backend, name in (("compiled", prefix), ("reference", prefix + "_reference")):
                est = benchmark_estimator(ticks=300 if quick else 2000, terrain=terrain,
                                          backend=backend)
                result.update({k.replace("estimator_tick", name + "_tick"): v
                               for k, v in est.items() if k.startswith("estimator_tick")})
            result[prefix + "_speedup_vs_reference"] = \
                result[prefix + "_reference_tick_median_us"] / result[prefix + "_tick_median_us"]
        result.update(odometry_figures())
    except ImportError as e:  # the estimator package is part of the install
        result["estimator_error"] = str(e)
    _print(result)
    if json_path:
        with open(json_path, "w") as f:
            json.dump(result, f, indent=2)
    return result


def _drake_version():
    try:
        return version("drake")
    except Exception:  # an unusual install: not fatal for a benchmark
        return "unknown"


def _print(r):
    print(f"machine: {r['machine']}, drake {r['drake_version']}")
    print(f"controller tick (paper skill CoM > hand-base > posture, 19 DoF): "
          f"median {r['controller_tick_median_us']:.0f} us, p99 {r['controller_tick_p99_us']:.0f} us")
    for k, val in r["breakdown_median_us"].items():
        print(f"  {k:28s} {val:8.1f} us")
    print(f"  reference backend: median {r['controller_tick_reference_median_us']:.0f} us; "
          f"speed-up x{r['speedup_vs_reference']:.1f}; in pydrake calls: "
          f"{100 * r['pydrake_share']:.0f} % of the compiled tick")
    print(f"controller tick, slope_16deg options (inequality QP, hand force observer), "
          f"states where the QP runs: median {r['controller_tick_qp_median_us']:.0f} us, "
          f"p99 {r['controller_tick_qp_p99_us']:.0f} us; reference "
          f"{r['controller_tick_qp_reference_median_us']:.0f} us; speed-up "
          f"x{r['speedup_vs_reference_qp']:.1f}")
    print("levels  compiled median/p99 us  reference median us  speed-up")
    for n, row in r["scaling_levels"].items():
        print(f"  {n:5s} {row['median_us']:9.0f} {row['p99_us']:7.0f} "
              f"{row['reference_median_us']:14.0f} {row['reference_median_us'] / row['median_us']:9.1f}")
    for n, row in r["scaling_dofs"].items():
        print(f"  {n} DoF: median {row['median_us']:.0f} us "
              f"(reference {row['reference_median_us']:.0f} us)")
    jl = r.get("joint_limit_level")
    if jl:
        print(f"joint-limit level (paper skill, joints anywhere in range, "
              f"{100 * jl['states_saturated_fraction']:.0f} % of the states saturate a joint, "
              f"{jl['passes_mean']:.2f} passes on average): median {jl['median_us_off']:.0f} us "
              f"off, {jl['median_us_on']:.0f} us on (p99 {jl['p99_us_on']:.0f})")
    cf = r.get("contact_force_level")
    if cf:
        print(f"contact-force level (paper skill, joints anywhere in range, least load 50 N, "
              f"friction 0.6; {100 * cf['states_held_fraction']:.0f} % of the states hold a "
              f"bound, {cf['passes_mean']:.2f} passes on average): median "
              f"{cf['median_us_off']:.0f} us off, {cf['median_us_on']:.0f} us on "
              f"(p99 {cf['p99_us_on']:.0f})")
    qp = r.get("inequality_qp")
    if qp:
        print(f"inequality QP (paper skill, joints anywhere in range, least load 50 N, "
              f"friction 0.6, joint limits; solved on {100 * qp['states_solved_fraction']:.0f} "
              f"% of the states, {qp['stages_mean']:.2f} stages on average): median "
              f"{qp['median_us_off']:.0f} us off, {qp['median_us_on']:.0f} us on "
              f"(p99 {qp['p99_us_on']:.0f})")
    qs = r.get("inequality_qp_solvers")
    if qs:
        print(f"inequality QP solve per tick (slope_16deg options, {qs['problems']} "
              f"problems, {qs['stages_mean']:.1f} stages on average; same run): DAQP median "
              f"{qs['daqp_median_us']:.0f} us, p99 {qs['daqp_p99_us']:.0f} us; Clarabel median "
              f"{qs['clarabel_median_us']:.0f} us, p99 {qs['clarabel_p99_us']:.0f} us "
              f"(x{qs['speedup_median']:.1f})")
    ho = r.get("hand_force_observer")
    if ho:
        print(f"hand force observer (paper skill): median {ho['median_us_off']:.0f} us off, "
              f"{ho['median_us_on']:.0f} us on (p99 {ho['p99_us_on']:.0f}); hip and elbow at "
              f"their stops: {ho['median_us_off_at_stops']:.0f} / "
              f"{ho['median_us_on_at_stops']:.0f} us (p99 {ho['p99_us_on_at_stops']:.0f})")
    for n, rtf in r["plant_realtime_factor_by_roller_count"].items():
        print(f"simulated plant, {n} rollers per wheel, zero torques: real-time x{rtf:.2f}")
    for key in ("estimator_tick_median_us", "estimator_tick_p99_us",
                "estimator_reference_tick_median_us", "estimator_speedup_vs_reference",
                "estimator_with_map_tick_median_us", "estimator_with_map_tick_p99_us",
                "estimator_with_map_reference_tick_median_us",
                "estimator_with_map_speedup_vs_reference",
                "odometry_position_error_pct", "odometry_heading_error_deg"):
        if key in r:
            print(f"{key}: {r[key]:.3g}")
