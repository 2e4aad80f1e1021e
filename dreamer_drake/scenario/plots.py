"""Plots of a run: plot_run, the main signals (CoM error, hand tracking, base motion,
torques); plot_experiment, the figures the scenario's paper counterpart shows (the
hand's path in its plane against the goal, the tracking error, the CoM against the
support, the tilt). Both mark pushes, skill changes and operator events."""

# The Figure API (no pyplot): no GUI backend is needed, and the importing process's
# backend is left alone (matplotlib.use("Agg") here switched a notebook's inline
# backend off).
import io
from pathlib import Path

from matplotlib.figure import Figure
import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.scenario.metrics_probe import SIGNAL


class RunFigure(Figure):
    """A Figure that a notebook shows inline as the value of a cell (no pyplot backend
    needed: IPython displays any object with _repr_png_)."""

    def _repr_png_(self) -> bytes:
        buffer = io.BytesIO()
        self.savefig(buffer, format="png", dpi=80)
        return buffer.getvalue()


def plot_run(result, scenario, path=None) -> Figure:
    """The figure of a run, saved as PNG to `path` if given; shown inline as a
    notebook cell's value."""
    t, y, S = result.times, result.signals, SIGNAL
    fig = RunFigure(figsize=(9, 13))
    ax = fig.subplots(5, 1, sharex=True)
    ax[0].plot(t, 100 * (y[S["com_x"]] - y[S["centroid_x"]]), label="x")
    ax[0].plot(t, 100 * (y[S["com_y"]] - y[S["centroid_y"]]), label="y")
    ax[0].set_ylabel("CoM - support\ncentroid (cm)")
    ax[0].legend(fontsize=8)
    # The tracking error on its own axis (mm): on the position's metre axis a
    # millimetre error does not show.
    hand = y[[S["hand_x"], S["hand_y"], S["hand_z"]]]
    goal = y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]]
    hb = y[[S["hand_base_x"], S["hand_base_y"], S["hand_base_z"]]]
    hb_goal = y[[S["hand_base_goal_x"], S["hand_base_goal_y"], S["hand_base_goal_z"]]]
    shown = False
    for err, label in ((np.linalg.norm(hand - goal, axis=0), "hand - goal (world)"),
                       (np.linalg.norm(hb - hb_goal, axis=0), "hand - goal (base frame)")):
        if np.any(np.isfinite(err)):
            ax[1].plot(t, 1000 * err, label=label)
            shown = True
    if shown:
        ax[1].legend(fontsize=8)
    ax[1].set_ylabel("hand error (mm)")
    ax[2].plot(t, y[S["base_x"]], label="base x")
    ax[2].plot(t, y[S["base_y"]], label="base y")
    ax[2].set_ylabel("base position (m)")
    ax[2].legend(fontsize=8, loc="upper left")
    ax[3].plot(t, np.hypot(y[S["base_vx"]], y[S["base_vy"]]), label="base speed")
    ax[3].set_ylabel("base speed (m/s)")
    tilt = ax[3].twinx()
    tilt.plot(t, y[S["tilt_deg"]], color="tab:red", label="tilt")
    tilt.set_ylabel("base tilt (deg)", color="tab:red")
    for k, name in enumerate(ACTUATED_JOINTS):
        ax[4].plot(t, result.torques[k], lw=0.8, label=name)
    ax[4].set_ylabel("motor torque (N m)")
    ax[4].set_xlabel("time (s)")
    ax[4].legend(fontsize=6, ncol=4)
    mark_timeline(ax, result, scenario, events=False)
    title = scenario.name or "scenario"
    if scenario.disturbances.pushes:
        title += " (pushes shaded, skill changes dotted)"
    elif getattr(result, "fsm_transitions", []):
        title += " (skill changes dotted)"
    fig.suptitle(title)
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def mark_timeline(axes, result, scenario, events=True):
    """Pushes shaded, skill changes as dotted lines (named on the first panel) and, if
    `events`, the scheduled operator events as dashed ones, on every time panel."""
    # Only what happened within the log (a shortened run keeps its time axis).
    t_end = result.times[-1] if len(result.times) else 0.0
    for push in scenario.disturbances.pushes:
        if push.start_time > t_end:
            continue
        for a in axes:
            a.axvspan(push.start_time, min(t_end, push.start_time + push.duration),
                      color="0.85", zorder=0)
    for when, before, after, reason in getattr(result, "fsm_transitions", []):
        for a in axes:
            a.axvline(when, color="0.4", lw=0.8, ls=":")
        axes[0].annotate(after, (when, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                         rotation=90, va="top", ha="right")
    if not events:
        return
    for e in scenario.events:
        if e.time > t_end:
            continue
        for a in axes:
            a.axvline(e.time, color="tab:purple", lw=0.7, ls="--", alpha=0.6)
        axes[-1].annotate(e.kind if e.kind != "start_skill" else f"start {e.skill}",
                          (e.time, 0.0), xycoords=("data", "axes fraction"), fontsize=6,
                          rotation=90, va="bottom", ha="left", color="tab:purple")


# The paper's figure each scenario counterparts.
PAPER_FIGURES = {"hand_rectangle": "Fig. 5", "balance_tilt": "Fig. 4",
                 "balance_tilt_no_com": "Fig. 4", "slope_7deg": "Fig. 6",
                 "slope_16deg": "Fig. 9", "slope_max": "Fig. 9",
                 "upper_body_compliance": "Fig. 10"}
AXIS_NAMES = "xyz"


def goal_plane(goal, min_span=0.01):
    """The two axes (indices, ascending) of the plane a goal path moves in: those it
    spans most; a goal moving along one axis only (the first side of a rectangle) is
    shown with the vertical (z, or x when it moves along z). None when the goal moves
    less than `min_span` (m) or is not there."""
    finite = goal[:, np.all(np.isfinite(goal), axis=0)]
    if finite.shape[1] < 2:
        return None
    span = np.ptp(finite, axis=1)
    first, second = (int(k) for k in np.argsort(span)[::-1][:2])
    if span[first] < min_span:
        return None
    if span[second] < min_span:
        second = 2 if first != 2 else 0
    return tuple(sorted((first, second)))


def plot_experiment(result, scenario, path=None) -> Figure:
    """The figures the scenario's paper counterpart shows, one panel each: the hand's
    path in its plane against the goal (when the goal moves in a plane, the paper's
    Fig. 5), the hand's tracking error, the force on the hand (when a person or a push
    on it gives one), the CoM against the support centroid (against the platform's
    tilt on a tilting platform), the base's tilt with the terrain's slope. Saved as
    PNG to `path` if given."""
    t, y, S = result.times, result.signals, SIGNAL
    hand = y[[S["hand_x"], S["hand_y"], S["hand_z"]]]
    goal = y[[S["hand_goal_x"], S["hand_goal_y"], S["hand_goal_z"]]]
    hb = y[[S["hand_base_x"], S["hand_base_y"], S["hand_base_z"]]]
    hb_goal = y[[S["hand_base_goal_x"], S["hand_base_goal_y"], S["hand_base_goal_z"]]]
    errors = [(np.linalg.norm(a - g, axis=0), label)
              for a, g, label in ((hand, goal, "hand - goal (world)"),
                                  (hb, hb_goal, "hand - goal (base frame)"))]
    errors = [(e, label) for e, label in errors if np.any(np.isfinite(e))]
    plane = goal_plane(goal)
    tilting = scenario.terrain.kind == "tilt"
    person = np.linalg.norm(y[[S["person_force_x"], S["person_force_y"], S["person_force_z"]]],
                            axis=0)
    estimate = np.linalg.norm(y[[S["hand_force_x"], S["hand_force_y"], S["hand_force_z"]]],
                              axis=0)
    # The force on the hand (the person's, the controller's estimate of it) when there
    # is one: the kinesthetic climbs and the compliance experiment.
    forces = [(f, label) for f, label in ((person, "the person's (true)"),
                                          (estimate, "the controller's estimate"))
              if np.nanmax(f, initial=0.0) > 1e-6]
    n_time = 4 if forces else 3
    fig = RunFigure(figsize=(9, (11 if plane else 9) + (2 if forces else 0)))
    grid = fig.add_gridspec(n_time + (1 if plane else 0), 1,
                            height_ratios=([2.2] if plane else []) + [1] * n_time)
    row = 0
    if plane:
        a, b = plane
        ax = fig.add_subplot(grid[row])
        row += 1
        ax.plot(100 * goal[a], 100 * goal[b], ls="--", color="k", lw=1.2, label="goal")
        ax.plot(100 * hand[a], 100 * hand[b], color="tab:blue", lw=1.0, label="hand")
        ax.plot(100 * hand[a][:1], 100 * hand[b][:1], "o", color="tab:blue", ms=4)
        ax.set_xlabel(f"hand {AXIS_NAMES[a]} (cm, world)")
        ax.set_ylabel(f"hand {AXIS_NAMES[b]} (cm, world)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"the hand in its {AXIS_NAMES[a]}{AXIS_NAMES[b]} plane "
                     "(start: dot)", fontsize=9)
        ax.legend(fontsize=8)
    time_axes = [fig.add_subplot(grid[row + k]) for k in range(n_time)]
    for a in time_axes[1:]:
        a.sharex(time_axes[0])
    ax_err, ax_com, ax_tilt = time_axes[0], time_axes[-2], time_axes[-1]
    if forces:
        for f, label in forces:
            time_axes[1].plot(t, f, label=label)
        time_axes[1].set_ylabel("force on the\nhand (N)")
        time_axes[1].legend(fontsize=8)
    for err, label in errors:
        ax_err.plot(t, 1000 * err, label=label)
    if errors:
        ax_err.legend(fontsize=8)
    else:
        ax_err.text(0.5, 0.5, "no hand goal in this run", transform=ax_err.transAxes,
                    ha="center", va="center", color="0.4")
    ax_err.set_ylabel("hand tracking\nerror (mm)")
    com_x = 100 * (y[S["com_x"]] - y[S["centroid_x"]])
    com_y = 100 * (y[S["com_y"]] - y[S["centroid_y"]])
    ax_com.plot(t, com_x, label="x")
    ax_com.plot(t, com_y, label="y")
    ax_com.plot(t, np.hypot(com_x, com_y), color="k", lw=0.8, label="distance")
    ax_com.axhline(0.0, color="0.6", lw=0.6)
    ax_com.set_ylabel("CoM - support\ncentroid (cm)")
    ax_com.legend(fontsize=8, ncol=3)
    ax_tilt.plot(t, y[S["tilt_deg"]], color="tab:red", label="base tilt")
    if scenario.terrain.kind == "slope":
        ax_tilt.axhline(scenario.terrain.slope_deg, color="tab:red", ls="--", lw=0.8,
                        label=f"ramp {scenario.terrain.slope_deg:g} deg")
    ax_tilt.set_ylabel("base tilt (deg)")
    ax_tilt.set_xlabel("time (s)")
    ax_tilt.legend(fontsize=8)
    mark_timeline(time_axes, result, scenario)
    name = scenario.name or "scenario"
    figure = PAPER_FIGURES.get(name)
    fig.suptitle(f"{name}: the experiment" + (f" (the paper's {figure})" if figure else ""))
    fig.tight_layout()
    if tilting:
        # The paper's Fig. 4: the CoM's distance from the centroid against the tilt,
        # inset beside the tilt panel.
        inset = ax_tilt.inset_axes([0.72, 0.12, 0.26, 0.8])
        inset.plot(y[S["tilt_deg"]], np.hypot(com_x, com_y), ".", ms=1.5, color="k")
        inset.set_xlabel("tilt (deg)", fontsize=6)
        inset.set_ylabel("CoM (cm)", fontsize=6)
        inset.tick_params(labelsize=6)
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig


def experiment_plot_path(path):
    """Where `--plot PATH` writes the experiment's figure: beside PATH, its name
    followed by _experiment."""
    p = Path(path)
    return p.with_name(f"{p.stem}_experiment{p.suffix or '.png'}")
