"""Scenario metrics from the probe's logged true signals."""

import math
from typing import NamedTuple

import numpy as np

from dreamer_drake.scenario.metrics_probe import SIGNAL


class MetricInfo(NamedTuple):
    unit: str  # the unit it is shown in (the JSON holds SI: the name's suffix)
    scale: float  # SI value * scale = the shown value
    meaning: str


# Every metric of a run: its display unit and its meaning (docs/skills.md lists them).
METRIC_INFO = {
    "fell": MetricInfo("", 1, "the robot fell (base tilt over 45 deg, or a body other than "
                              "the wheels touched the ground); the run stopped there"),
    "fell_time_s": MetricInfo("s", 1, "when it fell (none: it did not)"),
    "sim_time_s": MetricInfo("s", 1, "simulated time run"),
    "wall_time_s": MetricInfo("s", 1, "wall-clock time the run took"),
    "realtime_factor": MetricInfo("x", 1, "simulated time per wall-clock time"),
    "com_error_max_m": MetricInfo("cm", 100, "largest horizontal distance of the true "
                                             "CoM from the support triangle's centroid"),
    "com_error_rms_m": MetricInfo("cm", 100, "RMS of that distance"),
    "hand_error_max_m": MetricInfo("mm", 1000, "largest distance of the hand from its goal "
                                               "(world), while a hand task has a goal"),
    "hand_error_rms_m": MetricInfo("mm", 1000, "RMS of that distance"),
    "hand_base_error_max_m": MetricInfo("mm", 1000, "largest distance of the hand from its "
                                                    "goal in the base frame (hand_base task)"),
    "posture_error_final_rad": MetricInfo("rad", 1, "the posture task's error norm at the "
                                                    "end (its 9 joints)"),
    "distance_climbed_m": MetricInfo("m", 1, "furthest the base got along the ramp past "
                                             "its foot (none: no ramp)"),
    "base_speed_max_mps": MetricInfo("m/s", 1, "largest horizontal speed of the base"),
    "wheel_slip_max_mps": MetricInfo("m/s", 1, "largest slip speed of a wheel's contact "
                                               "(a one-sample spike at the ramp's foot)"),
    "wheel_slip_fraction": MetricInfo("%", 100, "share of the time a wheel slips over "
                                                "5 cm/s"),
    "torque_saturation_fraction": MetricInfo("%", 100, "share of the time a motor torque is "
                                                       "at its limit"),
    "contact_bound_fraction": MetricInfo("%", 100, "share of the time the contact-force "
                                                   "level holds a wheel's load or traction"),
    "tilt_max_deg": MetricInfo("deg", 1, "largest tilt of the base from vertical"),
    "push_responses": MetricInfo("", 1, "per push while the hand has a goal: the hand's "
                                        "deviation before it (m), its peak (m), and the "
                                        "time from the push's end until back within 5 mm "
                                        "(s; none: not back within 1.5 s)"),
}


def _rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else None


def _max(x):
    x = x[np.isfinite(x)]
    return float(np.max(x)) if x.size else None


RETURN_BAND_M = 0.005  # "back" = the hand within 5 mm of its goal
RESPONSE_WINDOW_S = 1.5  # a push's response is looked at until this long after it


def push_responses(scenario, t, hand_err) -> list:
    """Per push of the scenario, while the hand has a goal: the hand's deviation from
    its goal before the push (the mean over the 0.5 s before), its peak from the push's
    start until RESPONSE_WINDOW_S after its end (or the next push), and the time from the push's end until it is
    first back within RETURN_BAND_M after that peak (None: not in that window; the
    tracking of a moving goal may leave the band again later)."""
    pushes = sorted(scenario.disturbances.pushes, key=lambda p: p.start_time)
    out = []
    for k, push in enumerate(pushes):
        start, end = push.start_time, push.start_time + push.duration
        stop = end + RESPONSE_WINDOW_S
        if k + 1 < len(pushes):
            stop = min(stop, pushes[k + 1].start_time)
        before = (t >= start - 0.5) & (t < start) & np.isfinite(hand_err)
        window = (t >= start) & (t < stop) & np.isfinite(hand_err)
        if not window.any():
            continue
        tw, ew = t[window], hand_err[window]
        k_peak = int(np.argmax(ew))
        inside = np.nonzero((ew <= RETURN_BAND_M) & (tw >= max(end, tw[k_peak])))[0]
        if ew[k_peak] <= RETURN_BAND_M:
            back = 0.0
        elif inside.size:
            back = max(0.0, float(tw[inside[0]] - end))
        else:
            back = None
        out.append({"body": push.body, "start_time_s": start,
                    "deviation_before_m": float(np.mean(hand_err[before])) if before.any() else None,
                    "peak_deviation_m": float(np.max(ew)),
                    "return_time_s": back})
    return out


def compute_metrics(scenario, terrain, t, y, tau, *, sim_time, wall_time, fell, fell_time,
                    torque_limits, settle_time: float = 0.0) -> dict:
    """Metrics over the log (t: (N,), y: signals x N). Errors that need a goal (hand)
    are computed only where the goal is defined."""
    S = SIGNAL
    m = {"fell": bool(fell), "fell_time_s": fell_time, "sim_time_s": float(sim_time),
         "wall_time_s": float(wall_time),
         "realtime_factor": float(sim_time / wall_time) if wall_time > 0 else None}
    com_err = np.hypot(y[S["com_x"]] - y[S["centroid_x"]], y[S["com_y"]] - y[S["centroid_y"]])
    active = t >= settle_time
    m["com_error_max_m"] = _max(com_err[active])
    m["com_error_rms_m"] = _rms(com_err[active])
    hand = y[[S["hand_x"], S["hand_y"], S["hand_z"]]]
    goal = y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]]
    hand_err = np.linalg.norm(hand - goal, axis=0)
    m["hand_error_max_m"] = _max(hand_err)
    m["hand_error_rms_m"] = _rms(hand_err)
    hb = y[[S["hand_base_x"], S["hand_base_y"], S["hand_base_z"]]]
    hb_goal = y[[S["hand_base_goal_x"], S["hand_base_goal_y"], S["hand_base_goal_z"]]]
    m["hand_base_error_max_m"] = _max(np.linalg.norm(hb - hb_goal, axis=0))
    post = y[S["posture_error"]]
    post = post[np.isfinite(post)]
    m["posture_error_final_rad"] = float(post[-1]) if post.size else None
    if terrain.ramp_angle() > 0:
        m["distance_climbed_m"] = float(max(terrain.distance_along_ramp(x)
                                            for x in y[S["base_x"]]))
    else:
        m["distance_climbed_m"] = None
    m["base_speed_max_mps"] = _max(np.hypot(y[S["base_vx"]], y[S["base_vy"]]))
    m["wheel_slip_max_mps"] = _max(y[S["wheel_slip"]])
    # The maximum is a spike of one sample where a wheel rolls over the ramp's foot;
    # the fraction of time with a wheel slipping over 5 cm/s says how much it slips.
    slip = y[S["wheel_slip"]]
    slip = slip[np.isfinite(slip)]
    m["wheel_slip_fraction"] = float(np.mean(slip > 0.05)) if slip.size else None
    sat = y[S["saturated"]]
    m["torque_saturation_fraction"] = float(np.mean(sat[np.isfinite(sat)])) if sat.size else None
    held = y[S["contact_bounds_held"]]
    held = held[np.isfinite(held)]
    # How often the contact-force level acted (0 while it is off).
    m["contact_bound_fraction"] = float(np.mean(held > 0)) if held.size else None
    m["tilt_max_deg"] = _max(y[S["tilt_deg"]])
    m["push_responses"] = push_responses(scenario, t, hand_err)
    if scenario.metrics:
        keep = set(scenario.metrics) | {"fell", "sim_time_s", "wall_time_s", "realtime_factor"}
        m = {k: v for k, v in m.items() if k in keep or k == "fell_time_s"}
    return m
