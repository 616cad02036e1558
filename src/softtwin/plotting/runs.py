"""Figures of runs and Monte Carlo batches (matplotlib, imported lazily, Agg backend).

Library code never calls ``plt.show()``; every function returns the figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from softtwin.io import atomic_write

__all__ = ["plot_run", "save_figure", "new_axes"]


def new_axes(ax=None, figsize=(7.0, 4.0)):
    """(fig, ax): the given axes' figure, or a new figure."""
    if ax is not None:
        return ax.figure, ax
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    return fig, fig.add_subplot()


def plot_run(run, ax=None):
    """Finger angles (deg) against time, with the motor command (gray dashed, right axis)."""
    fig, ax = new_axes(ax)
    for i, th in enumerate(run.theta):
        ax.plot(run.t, np.degrees(th), label=f"finger {i}")
    if run.target is not None:
        for tgt in np.unique(run.target):
            ax.axhline(np.degrees(tgt), color="k", lw=0.8, ls=":", label="target")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bending angle (deg)")
    title = f"{run.config_name}: " if run.config_name else ""
    if run.speed is not None:
        title += f"grasp at {run.speed:.3f} rad/s"
    ax.set_title(title or "run")
    ax2 = ax.twinx()
    for j, w in enumerate(run.motor_speed):
        ax2.step(
            run.t,
            w,
            where="post",
            color="0.5",
            ls="--",
            lw=1.0,
            label="motor command" if j == 0 else None,
        )
    ax2.set_ylabel("motor speed (rad/s)")
    lines, labels = ax.get_legend_handles_labels()
    l2, lb2 = ax2.get_legend_handles_labels()
    ax.legend(lines + l2, labels + lb2, loc="lower right", fontsize=8)
    return fig


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Save a figure as PNG atomically."""
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))
