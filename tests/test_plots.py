"""The run's figures on synthetic logs (no simulation): plot_experiment's panels for a
hand-tracking, a slope and a tilting-platform scenario (the hand's path in its plane
against the goal, the tracking error, the CoM against the support, the tilt), each
axis labelled with its unit, pushes, skill changes and events marked; plot_run's
timeline marks; where `--plot` puts the experiment's figure."""

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from dreamer_drake.scenario.metrics_probe import SIGNAL, SIGNALS
from dreamer_drake.scenario.plots import (experiment_plot_path, goal_plane, plot_experiment,
                                          plot_run)
from dreamer_drake.scenario.scenario import DIAGRAMS, load_scenario

T = np.linspace(0.0, 8.0, 401)
SQUARE = np.array([[0.3265, -0.2164, 1.0146], [0.3265, -0.0664, 1.0146],
                   [0.3265, -0.0664, 1.1646], [0.3265, -0.2164, 1.1646]])


def square_goal(t, side_time=1.5):
    """The hand_rectangle goal: the square's sides, one per side_time."""
    k = np.minimum((t // side_time).astype(int), 7)
    s = (t % side_time) / side_time
    a, b = SQUARE[k % 4], SQUARE[(k + 1) % 4]
    return (a + s[:, None] * (b - a)).T


def synthetic_result(hand_goal=True, tilt=None, transitions=()):
    y = np.zeros((len(SIGNALS), len(T)))
    S = SIGNAL
    y[S["com_x"]] = 0.02 * np.sin(T)
    y[S["com_y"]] = 0.01 * np.cos(T)
    y[S["base_x"]] = 0.5 + 0.05 * T
    y[S["base_vx"]] = 0.05
    y[S["tilt_deg"]] = np.full_like(T, 7.0) if tilt is None else tilt
    for name in ("hand_base_x", "hand_base_y", "hand_base_z", "hand_base_goal_x",
                 "hand_base_goal_y", "hand_base_goal_z", "hand_force_x", "hand_force_y",
                 "hand_force_z"):
        y[S[name]] = np.nan
    if hand_goal:
        goal = square_goal(T)
        y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]] = goal
        y[[S["hand_x"], S["hand_y"], S["hand_z"]]] = goal + 0.002 * np.sin(5 * T)
    else:
        y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]] = np.nan
        y[[S["hand_x"], S["hand_y"], S["hand_z"]]] = 0.4
    return SimpleNamespace(times=T, signals=y, torques=np.zeros((12, len(T))),
                           fsm_transitions=list(transitions))


def span_x(patch):
    """The (start, end) along x of an axvspan (a Rectangle, or a Polygon in older
    matplotlib)."""
    if hasattr(patch, "get_width"):
        return patch.get_x(), patch.get_x() + patch.get_width()
    xs = [x for x, _ in patch.get_xy()]
    return min(xs), max(xs)


def vlines_at(ax, x):
    return [l for l in ax.get_lines()
            if len(l.get_xdata()) == 2 and np.allclose(l.get_xdata(), x)]


def test_hand_rectangle_figure_has_the_hand_path_in_its_plane():
    scenario = load_scenario(DIAGRAMS / "hand_rectangle.yaml")
    result = synthetic_result(transitions=[(0.5, "hold", "rectangle", "enable_upper_body")])
    fig = plot_experiment(result, scenario)
    plane = fig.axes[0]
    assert (plane.get_xlabel(), plane.get_ylabel()) == ("hand y (cm, world)",
                                                       "hand z (cm, world)")
    goal, hand = [l for l in plane.get_lines() if l.get_label() in ("goal", "hand")]
    assert goal.get_label() == "goal" and hand.get_label() == "hand"
    # In cm: the square's 15 cm sides.
    assert np.ptp(goal.get_xdata()) == pytest.approx(15.0, abs=0.1)
    assert np.ptp(goal.get_ydata()) == pytest.approx(15.0, abs=0.1)
    assert "Fig. 5" in fig._suptitle.get_text()
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert "hand tracking\nerror (mm)" in ylabels
    assert "CoM - support\ncentroid (cm)" in ylabels
    assert "base tilt (deg)" in ylabels
    err = fig.axes[ylabels.index("hand tracking\nerror (mm)")]
    (line,) = [l for l in err.get_lines() if l.get_label() == "hand - goal (world)"]
    assert 0.5 < np.max(line.get_ydata()) < 4.0, "the 2 mm error shown in mm"
    # The skill change and the hand_rectangle's own events marked on the time panels.
    for ax in fig.axes[1:]:
        assert vlines_at(ax, 0.5), ax.get_ylabel()


def test_slope_figure_marks_pushes_events_and_the_ramp():
    scenario = load_scenario(DIAGRAMS / "slope_7deg.yaml")
    scenario.disturbances.pushes = load_scenario(DIAGRAMS / "balance_push.yaml").disturbances.pushes
    fig = plot_experiment(synthetic_result(hand_goal=False), scenario)
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert not any("(cm, world)" in a.get_xlabel() for a in fig.axes), "no goal: no plane"
    assert ylabels == ["hand tracking\nerror (mm)", "CoM - support\ncentroid (cm)",
                       "base tilt (deg)"], ylabels
    assert fig.axes[-1].get_xlabel() == "time (s)"
    tilt = fig.axes[-1]
    assert any(l.get_label() == "ramp 7 deg" for l in tilt.get_lines())
    assert "Fig. 6" in fig._suptitle.get_text()
    push = scenario.disturbances.pushes[0]
    for ax in fig.axes:
        spans = [p for p in ax.patches if np.allclose(
            span_x(p), [push.start_time, push.start_time + push.duration])]
        assert spans, f"push not shaded on {ax.get_ylabel()!r}"
        # slope_7deg's events: enable_upper_body at 8 s (the log's end) marked,
        # enable_base at 10 s (after it) not.
        assert vlines_at(ax, 8.0) and not vlines_at(ax, 10.0), ax.get_ylabel()
    texts = [t.get_text() for t in fig.axes[-1].texts]
    assert texts == ["enable_upper_body"], texts


def test_events_within_the_run_are_marked_and_named():
    scenario = load_scenario(DIAGRAMS / "balance_push.yaml")
    fig = plot_experiment(synthetic_result(hand_goal=False), scenario)
    texts = [t.get_text() for t in fig.axes[-1].texts]
    assert texts.count("enable_upper_body") == 1 and texts.count("enable_base") == 1, texts
    for ax in fig.axes:
        assert vlines_at(ax, 0.3), ax.get_ylabel()


def test_tilting_platform_figure_has_com_against_tilt():
    scenario = load_scenario(DIAGRAMS / "balance_tilt.yaml")
    result = synthetic_result(hand_goal=False, tilt=6 * np.sin(T))
    fig = plot_experiment(result, scenario)
    insets = [c for a in fig.axes for c in a.child_axes]
    assert [(i.get_xlabel(), i.get_ylabel()) for i in insets] == [("tilt (deg)", "CoM (cm)")]
    assert "Fig. 4" in fig._suptitle.get_text()


def test_goal_plane():
    assert goal_plane(square_goal(T)) == (1, 2)
    assert goal_plane(square_goal(np.linspace(0, 1.4, 50))) == (1, 2), "first side only"
    assert goal_plane(np.full((3, 20), 0.5)) is None, "a fixed goal"
    assert goal_plane(np.full((3, 20), np.nan)) is None


def test_plot_run_marks_pushes_and_skill_changes(tmp_path):
    scenario = load_scenario(DIAGRAMS / "balance_push.yaml")
    result = synthetic_result(transitions=[(0.3, "hold", "balance", "enable_upper_body")])
    fig = plot_run(result, scenario, tmp_path / "run.png")
    assert (tmp_path / "run.png").read_bytes()[:4] == b"\x89PNG"
    main = [a for a in fig.axes if a.get_ylabel() != "base tilt (deg)"]
    assert [a.get_ylabel() for a in main] == [
        "CoM - support\ncentroid (cm)", "hand error (mm)", "base position (m)",
        "base speed (m/s)", "motor torque (N m)"]
    for ax in main:
        assert vlines_at(ax, 0.3), ax.get_ylabel()
        assert ax.patches, ax.get_ylabel()


def test_experiment_plot_path():
    assert experiment_plot_path("out/run.png") == Path("out/run_experiment.png")
    assert experiment_plot_path("run") == Path("run_experiment.png")


def test_a_force_on_the_hand_gets_its_panel():
    scenario = load_scenario(DIAGRAMS / "slope_7deg.yaml")
    result = synthetic_result(hand_goal=False)
    result.signals[SIGNAL["person_force_x"]] = 40.0 * np.clip(T - 2.0, 0.0, 1.0)
    fig = plot_experiment(result, scenario)
    ylabels = [a.get_ylabel() for a in fig.axes]
    assert ylabels == ["hand tracking\nerror (mm)", "force on the\nhand (N)",
                       "CoM - support\ncentroid (cm)", "base tilt (deg)"], ylabels
    (line,) = fig.axes[1].get_lines()[:1]
    assert line.get_label() == "the person's (true)"
    assert np.max(line.get_ydata()) == pytest.approx(40.0)


def test_only_what_happened_within_the_run_is_marked():
    """A run shortened to 4 s of upper_body_compliance (pushes at 2.8, 6.8, 14.8 s): one
    push shaded, the time axis ends with the log."""
    scenario = load_scenario(DIAGRAMS / "upper_body_compliance.yaml")
    result = synthetic_result()
    keep = T <= 4.0
    result.times, result.signals = T[keep], result.signals[:, keep]
    result.torques = result.torques[:, keep]
    experiment, main = plot_experiment(result, scenario), plot_run(result, scenario)
    # The experiment's panels below the hand's plane; the main figure's but its tilt
    # (a twin of the speed panel).
    panels = experiment.axes[1:] + [a for a in main.axes if a.get_ylabel() != "base tilt (deg)"]
    assert len(panels) == 3 + 5
    for ax in panels:
        assert len(ax.patches) == 1, ax.get_ylabel()
        assert ax.get_xlim()[1] < 4.5, (ax.get_ylabel(), ax.get_xlim())
