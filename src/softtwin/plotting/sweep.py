"""Figures of sweep results: one varied parameter against a summary, or a heat map of two."""

from __future__ import annotations

import numpy as np

from softtwin.config import ConfigError
from softtwin.plotting.runs import new_axes

__all__ = ["UNITS", "axis_label", "plot_sweep"]

#: Units of the command fields and of common summaries, for axis labels.
UNITS = {
    "speed": "rad/s",
    "target": "rad",
    "mass": "kg",
    "radius": "m",
    "width": "m",
    "depth": "m",
    "wn": "rad/s",
    "zeta": "",
    "G": "rad/kPa",
    "stroke": "rad",
    "sigma_ess": "rad",
    "mean_ess": "rad",
    "deg": "deg",
    "best_speed": "rad/s",
    "force_max_median": "N",
}


def axis_label(name: str) -> str:
    """``name`` with its unit when one is known, e.g. ``speed (rad/s)``.

    Parameters
    ----------
    name : str
        A varied parameter (``fingers.0.wn``) or a summary column (``sigma_ess_0``); its unit
        is looked up in :data:`UNITS` by the whole name, its last dotted part, and the name
        without or only with its last ``_`` suffix.

    Returns
    -------
    str
    """
    for key in (name, name.split(".")[-1], name.rsplit("_", 1)[0], name.rsplit("_", 1)[-1]):
        unit = UNITS.get(key)
        if unit:
            return f"{name} ({unit})"
    return name


def _interval(group, y: str):
    """Mean and a 95% interval over the rows of one point value (seeds)."""
    vals = group[y].to_numpy(dtype=float)
    mean = float(np.mean(vals))
    if y == "success_rate" and len(vals) == 1 and {"ci_low", "ci_high"} <= set(group):
        return mean, float(group["ci_low"].iloc[0]), float(group["ci_high"].iloc[0])
    if len(vals) < 2:
        return mean, mean, mean
    half = 1.96 * float(np.std(vals, ddof=1)) / np.sqrt(len(vals))
    return mean, mean - half, mean + half


def plot_sweep(df, x: str, y: str, x2: str | None = None, ax=None):
    """Plot a summary against one varied parameter, or a heat map of it over two.

    Parameters
    ----------
    df : pandas.DataFrame
        The results table of :func:`softtwin.sweep.run_sweep`; only rows of status ``ok`` are
        drawn.
    x : str
        The varied parameter on the x axis.
    y : str
        The summary column drawn: its mean over the seeds of each point with a 95% interval
        (the Wilson interval of ``success_rate`` for a single seed).
    x2 : str, optional
        A second varied parameter: draws a heat map of the mean of ``y`` over ``x`` and ``x2``.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ConfigError
        If a column is not in the table, or no point succeeded.
    """
    ok = df[df["status"] == "ok"]
    for name in (x, y) + ((x2,) if x2 else ()):
        if name not in df.columns:
            raise ConfigError(
                f"column {name!r} is not in the results; have: {', '.join(df.columns)}"
            )
    if ok.empty:
        raise ConfigError("no successful points to plot")
    fig, ax = new_axes(ax)
    if x2 is None:
        xs, means, lo, hi = [], [], [], []
        for value, group in ok.groupby(x, sort=True):
            m, a, b = _interval(group, y)
            xs.append(value)
            means.append(m)
            lo.append(m - a)
            hi.append(b - m)
        ax.errorbar(xs, means, yerr=[lo, hi], marker="o", capsize=3, label=f"{y} (95% interval)")
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(axis_label(y))
        ax.legend()
        ax.set_title(f"{y} against {x}")
    else:
        table = ok.pivot_table(index=x2, columns=x, values=y, aggfunc="mean")
        mesh = ax.imshow(table.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(table.shape[1]), [f"{v:.3g}" for v in table.columns])
        ax.set_yticks(range(table.shape[0]), [f"{v:.3g}" for v in table.index])
        values = table.to_numpy()
        span = np.nanmax(values) - np.nanmin(values)
        for (r, c), v in np.ndenumerate(values):  # the value in each cell
            if np.isfinite(v):
                light = span > 0 and v < np.nanmin(values) + 0.6 * span
                ax.text(
                    c,
                    r,
                    f"{v:.3g}",
                    ha="center",
                    va="center",
                    fontsize=8,
                    color="white" if light else "black",
                )
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(axis_label(x2))
        fig.colorbar(mesh, ax=ax, label=f"mean {axis_label(y)}")
        ax.set_title(f"{y} over {x} and {x2}")
    return fig
