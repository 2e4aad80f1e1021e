"""`dreamer-drake scenarios [NAME]`: the scenarios of diagrams/ with their one-line
descriptions; with NAME, what that one runs: terrain, skills with their levels, events,
disturbances, duration, and where the robot, its hand and the terrain's features start."""

import math

from dreamer_drake.apps.scenario_arg import scenario_path
from dreamer_drake.controller.paper_skills import NOMINAL_HAND_BASE
from dreamer_drake.errors import UsageError, did_you_mean
from dreamer_drake.scenario.run import make_skills
from dreamer_drake.scenario.scenario import (
    DIAGRAMS, InitialPoseConfig, load_scenario, scenario_names)


def add_arguments(parser):
    parser.add_argument("name", nargs="?", metavar="NAME",
                        help="a scenario's name (a file of diagrams/ without .yaml) or file")


def _num(v) -> str:
    return f"{v:g}"


def describe(scenario, name: str) -> str:
    """The text `scenarios NAME` prints for a loaded scenario."""
    s = scenario
    out = [f"{name}: {s.description or s.name}", "",
           f"duration {_num(s.duration)} s, controller every {_num(1000 * s.controller_period)} ms, "
           f"state from the {'estimator (sensors)' if s.state_source == 'estimator' else 'true state'}"]
    terrain = s.terrain
    if terrain.kind == "slope":
        foot = terrain.flat_board_length / 2
        out.append(f"terrain: a {_num(terrain.slope_deg)} deg ramp, friction "
                   f"{_num(terrain.friction)}; the flat board from x = {_num(-foot)} m, the "
                   f"ramp's foot at x = {_num(foot)} m, the ramp {_num(terrain.ramp_length)} m "
                   f"long along its slope (its top {terrain.ramp_length * math.sin(math.radians(terrain.slope_deg)):.3f} m up)")
    elif terrain.kind == "tilt":
        tilt = terrain.tilt
        neg = tilt.amplitude_deg if tilt.negative_amplitude_deg is None \
            else tilt.negative_amplitude_deg
        out.append(f"terrain: a platform tilting +{_num(tilt.amplitude_deg)} / -{_num(neg)} deg "
                   f"every {_num(tilt.period_s)} s from {_num(tilt.start_s)} s, friction "
                   f"{_num(terrain.friction)}")
    else:
        out.append(f"terrain: flat, friction {_num(terrain.friction)}")
    pose = s.initial_pose
    out.append(f"robot: the base at x {_num(pose.x)} m, y {_num(pose.y)} m, heading "
               f"{_num(pose.yaw_deg)} deg; joints " +
               ", ".join(f"{k} {_num(v)} deg" for k, v in pose.joints_deg.items()) +
               " (the others 0)")
    if pose.joints_deg == InitialPoseConfig().joints_deg:
        hx, hy, hz = NOMINAL_HAND_BASE
        c, sn = math.cos(math.radians(pose.yaw_deg)), math.sin(math.radians(pose.yaw_deg))
        where = f"hand: at ({hx}, {hy}, {hz}) m in the base frame"
        if terrain.kind == "flat":
            where += (f", ({_num(round(pose.x + c * hx - sn * hy, 4))}, "
                      f"{_num(round(pose.y + sn * hx + c * hy, 4))}, {hz}) m in the world")
        out.append(where)
    out.append(f"motors at start: upper body {'on' if s.upper_body_enabled else 'off'}, base "
               f"{'on' if s.base_enabled else 'off'}")
    skills = make_skills(s)
    started = [s.initial_skill] + [e.skill for e in s.events if e.kind == "start_skill"]
    out += ["", f"skills (the first at start{', then by events' if len(started) > 1 else ''}):"]
    for skill_name in dict.fromkeys(started):
        skill = skills[skill_name]
        own = any(c.name == skill_name for c in s.skills)
        out.append(f"  {skill_name}{' (defined in the file)' if own else ' (built in)'}, "
                   f"posture law {skill.posture_law}:")
        for k, level in enumerate(skill.levels):
            tasks = "; ".join(f"{t.name} kp {_num(t.kp)} kd {_num(t.kd)}" for t in level.tasks)
            out.append(f"    {k}: {tasks}")
    if s.skill_parameters:
        out.append("  parameters set: " + ", ".join(f"{k} {_num(v)}" for k, v in
                                                    s.skill_parameters.items()))
    out += ["", "events:" if s.events else "events: none"]
    for e in sorted(s.events, key=lambda e: e.time):
        out.append(f"  {e.time:6.2f} s  {e.kind}{' ' + e.skill if e.skill else ''}")
    d = s.disturbances
    person = d.person
    if person.waypoints:
        w = person.waypoints
        out.append(f"person pulling the hand: {len(w)} waypoints from {_num(w[0][0])} s to "
                   f"{_num(w[-1][0])} s, stiffness {_num(person.stiffness)} N/m, at most "
                   f"{_num(person.max_force)} N")
    for p in d.pushes:
        out.append(f"push: {p.body}, force {[_num(f) for f in p.force]} N at "
                   f"{_num(p.start_time)} s for {_num(p.duration)} s".replace("'", ""))
    on = [n for n in ("joint_limits", "contact_forces", "torque_limits", "inequality_qp",
                      "hand_force_observer") if getattr(s, n).enabled]
    if on:
        out.append("options on: " + ", ".join(on))
    return "\n".join(out)


def main(args) -> int:
    if args.name is None:
        names = scenario_names()
        width = max(len(n) for n in names)
        for name in names:
            try:
                description = load_scenario(DIAGRAMS / f"{name}.yaml").description
            except ValueError as e:
                description = f"(does not load: {e})"
            print(f"{name.ljust(width)}  {description}")
        print(f"\n`dreamer-drake scenarios NAME` shows one; `dreamer-drake simulate NAME` runs it.")
        return 0
    path = scenario_path(args.name)
    if not path.is_file():
        names = scenario_names()
        raise UsageError(f"no scenario '{args.name}'{did_you_mean(args.name, names)}; "
                         f"have {names}")
    try:
        scenario = load_scenario(path)
        print(describe(scenario, path.stem))
    except (ValueError, KeyError) as e:
        raise UsageError(str(e)) from None
    return 0
