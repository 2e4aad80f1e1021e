"""Paper-style plots of a run: CoM error, hand tracking, base motion, torques."""

# The Figure API (no pyplot): no GUI backend is needed, and the importing process's
# backend is left alone (matplotlib.use("Agg") here switched a notebook's inline
# backend off).
import io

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
    # Pushes shaded, skill changes as vertical lines, on every panel.
    for push in scenario.disturbances.pushes:
        for a in ax:
            a.axvspan(push.start_time, push.start_time + push.duration, color="0.85", zorder=0)
    for when, before, after, reason in getattr(result, "fsm_transitions", []):
        for a in ax:
            a.axvline(when, color="0.4", lw=0.8, ls=":")
        ax[0].annotate(after, (when, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                       rotation=90, va="top", ha="right")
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
