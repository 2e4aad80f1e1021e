"""Paper-style plots of a run: CoM error, hand tracking, base motion, torques."""

# The Figure API (no pyplot): no GUI backend is needed, and the importing process's
# backend is left alone (matplotlib.use("Agg") here switched a notebook's inline
# backend off).
from matplotlib.figure import Figure
import numpy as np

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS
from dreamer_drake.scenario.metrics_probe import SIGNAL


class RunFigure(Figure):
    """A Figure that a notebook shows inline as the value of a cell (no pyplot backend
    needed: IPython displays any object with _repr_png_)."""

    def _repr_png_(self) -> bytes:
        import io
        buffer = io.BytesIO()
        self.savefig(buffer, format="png", dpi=80)
        return buffer.getvalue()


def plot_run(result, scenario, path=None) -> Figure:
    """The figure of a run, saved as PNG to `path` if given; shown inline as a
    notebook cell's value."""
    t, y, S = result.times, result.signals, SIGNAL
    fig = RunFigure(figsize=(9, 11))
    ax = fig.subplots(4, 1, sharex=True)
    ax[0].plot(t, 100 * (y[S["com_x"]] - y[S["centroid_x"]]), label="x")
    ax[0].plot(t, 100 * (y[S["com_y"]] - y[S["centroid_y"]]), label="y")
    ax[0].set_ylabel("CoM - support centroid (cm)")
    ax[0].legend()
    for k, axis in enumerate("xyz"):
        line, = ax[1].plot(t, y[S[f"hand_{axis}"]], label=f"hand {axis}")
        if np.any(np.isfinite(y[S[f"hand_goal_{axis}"]])):
            ax[1].plot(t, y[S[f"hand_goal_{axis}"]], "--", color=line.get_color())
    ax[1].set_ylabel("hand position (m)")
    ax[1].legend(fontsize=8)
    ax[2].plot(t, y[S["base_x"]], label="base x")
    ax[2].plot(t, y[S["base_y"]], label="base y")
    ax[2].plot(t, np.hypot(y[S["base_vx"]], y[S["base_vy"]]), label="speed (m/s)")
    ax[2].plot(t, y[S["tilt_deg"]] / 10, label="tilt / 10 (deg)")
    ax[2].legend(fontsize=8)
    for k, name in enumerate(ACTUATED_JOINTS):
        ax[3].plot(t, result.torques[k], lw=0.8, label=name)
    ax[3].set_ylabel("motor torque (N m)")
    ax[3].set_xlabel("time (s)")
    ax[3].legend(fontsize=6, ncol=4)
    fig.suptitle(scenario.name or "scenario")
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
    return fig
