"""Figures and their files: new figures and axes, a run's figure, saving as PNG.

Matplotlib is imported when a figure is first made, and only its Agg canvas is used (no global
backend change). Library code never calls ``plt.show()``; every function returns the figure.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from softtwin.io import atomic_write
from softtwin.plotting.style import MOTOR_STYLE, merge_legends, source_label, speed_label

__all__ = [
    "new_axes",
    "new_figure",
    "new_panels",
    "plot_run",
    "plot_steady_state_errors",
    "png_bytes",
    "save_figure",
]


def new_figure(figsize=(7.0, 4.0)):
    """A new figure with a constrained layout, on matplotlib's Agg canvas.

    Parameters
    ----------
    figsize : tuple of float, optional
        Width and height, inches.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    return Figure(figsize=figsize, layout="constrained")


def new_axes(ax=None, figsize=(7.0, 4.0)):
    """The figure of the given axes, or a new figure with one axes.

    Parameters
    ----------
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure is made when None.
    figsize : tuple of float, optional
        Width and height of a new figure, inches.

    Returns
    -------
    fig : matplotlib.figure.Figure
    ax : matplotlib.axes.Axes
    """
    if ax is not None:
        return ax.figure, ax
    fig = new_figure(figsize)
    return fig, fig.add_subplot()


def new_panels(n_rows: int, n_cols: int, figsize=(12.0, 4.0), **kw):
    """A new figure with a grid of axes.

    Parameters
    ----------
    n_rows, n_cols : int
        Rows and columns of the grid.
    figsize : tuple of float, optional
        Width and height, inches.
    **kw
        Passed to :meth:`matplotlib.figure.Figure.subplots` (``sharex``, ``height_ratios``).

    Returns
    -------
    fig : matplotlib.figure.Figure
    axes : numpy.ndarray of matplotlib.axes.Axes
        Shape (n_rows, n_cols), also for one row or one column.
    """
    fig = new_figure(figsize)
    return fig, fig.subplots(n_rows, n_cols, squeeze=False, **kw)


def plot_run(run, ax=None):
    """Finger angles (deg) against time, with the motor command (gray dashed, right axis).

    Parameters
    ----------
    run : softtwin.sim.RunResult
        The run to draw.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(ax)
    for i, th in enumerate(run.theta):
        ax.plot(run.t, np.degrees(th), label=f"finger {i}")
    if run.target is not None:
        for tgt in np.unique(run.target):
            ax.axhline(np.degrees(tgt), color="k", lw=0.8, ls=":", label="target")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bending angle (deg)")
    title = source_label(run.config_name)
    if run.speed is not None:
        title += f": grasp at {speed_label(run.speed)} rad/s"
    ax.set_title(title)
    ax2 = ax.twinx()
    for j, w in enumerate(run.motor_speed):
        ax2.step(run.t, w, where="post", label="motor command" if j == 0 else None, **MOTOR_STYLE)
    ax2.set_ylabel("motor speed (rad/s)")
    merge_legends(ax, ax2, loc="lower right", fontsize=8)
    return fig


def png_bytes(fig, dpi: int = 120) -> bytes:
    """The figure as PNG data.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to render.
    dpi : int, optional
        Resolution, dots per inch.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def save_figure(fig, path: str | Path, dpi: int = 120) -> Path:
    """Save a figure as PNG atomically: a reader never sees a half-written file.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure to save.
    path : str or Path
        Where to write it; its folder must exist.
    dpi : int, optional
        Resolution, dots per inch.

    Returns
    -------
    Path
        ``path``.
    """
    return atomic_write(path, lambda fh: fig.savefig(fh, format="png", dpi=dpi))


def plot_steady_state_errors(mc, ax=None):
    """Histogram of each finger's steady-state error over the trials of a Monte Carlo batch.

    Parameters
    ----------
    mc : softtwin.MonteCarloResult
        The batch; its ``steady_state_error`` is (samples, fingers) in rad.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(ax)
    for i in range(mc.steady_state_error.shape[1]):
        ax.hist(
            mc.steady_state_error[:, i],
            bins=40,
            alpha=0.5,
            label=f"finger {i}: sigma = {mc.sigma_ess[i]:.3g} rad"
            if mc.samples > 1
            else f"finger {i}",
        )
    ax.set_xlabel("steady-state error (rad)")
    ax.set_ylabel("trials")
    ax.set_title(
        f"{source_label(mc.config_name)}: {mc.samples} trials at {speed_label(mc.speed)} rad/s"
    )
    ax.legend(fontsize=8)
    return fig
