"""Figures of sweep results: one varied parameter against a summary, or a heat map of two.

Every varied field of the table is kept apart: a line plot draws one line per value of the
others, a heat map refuses a table where a third field varies. A point's mean is over its
seeds only, with a Student t interval (its half-width ``t(0.975, n - 1) s / sqrt(n)`` over
``n`` seeds).
"""

from __future__ import annotations

import numpy as np

from softtwin.config import ConfigError
from softtwin.plotting.runs import new_axes
from softtwin.plotting.style import is_speed, speed_label

__all__ = ["UNITS", "axis_label", "plot_sweep", "sweep_lines", "varied_fields"]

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


def varied_fields(df) -> list[str]:
    """The varied fields of a results table: its columns between ``seed`` and ``status``.

    Parameters
    ----------
    df : pandas.DataFrame
        The results table of :func:`softtwin.sweep.run_sweep` (docs/sweep.md gives its column
        order: ``point``, ``point_id``, ``seed``, the varied fields, ``status``, ...).

    Returns
    -------
    list of str
        The varied fields in table order; empty for a table without ``seed`` and ``status``.
    """
    cols = list(df.columns)
    if "seed" not in cols or "status" not in cols:
        return []
    return cols[cols.index("seed") + 1 : cols.index("status")]


def _interval(group, y: str):
    """Mean, 95% interval and kind of interval over the rows of one point (its seeds)."""
    from scipy import stats

    vals = group[y].to_numpy(dtype=float)
    mean = float(np.mean(vals))
    if y == "success_rate" and len(vals) == 1 and {"ci_low", "ci_high"} <= set(group):
        return mean, float(group["ci_low"].iloc[0]), float(group["ci_high"].iloc[0]), "Wilson"
    if len(vals) < 2:
        return mean, mean, mean, "one seed"
    half = float(stats.t.ppf(0.975, len(vals) - 1)) * float(np.std(vals, ddof=1))
    half /= np.sqrt(len(vals))
    return mean, mean - half, mean + half, "t"


def _value_label(name: str, v) -> str:
    """A value of field ``name`` for a tick or a legend: speeds as multiples of pi."""
    if is_speed(name) and isinstance(v, (int, float, np.number)):
        return speed_label(float(v))
    return f"{v:.3g}" if isinstance(v, (float, np.floating)) else str(v)


def sweep_lines(df, x: str, y: str) -> list[dict]:
    """The data of :func:`plot_sweep`'s line plot: one line per value of the other varied fields.

    Parameters
    ----------
    df : pandas.DataFrame
        The results table; only rows of status ``ok`` count.
    x : str
        The varied parameter on the x axis.
    y : str
        The summary column.

    Returns
    -------
    list of dict
        One per combination of the other varied fields' values, in sorted order, each with
        ``fixed`` (field to value), ``label``, ``x``, ``mean``, ``low``, ``high`` (lists over the
        sorted values of ``x``), ``n`` (seeds per x value) and ``interval`` (per x value:
        ``"t"``, a Student t 95% interval over the seeds; ``"Wilson"``, the Wilson 95% interval of
        one seed's ``success_rate``; ``"one seed"``, none).
    """
    ok = df[df["status"] == "ok"] if "status" in df.columns else df
    others = [f for f in varied_fields(df) if f != x]
    groups = ok.groupby(others, sort=True, dropna=False) if others else [((), ok)]
    lines = []
    for key, part in groups:
        key = key if isinstance(key, tuple) else (key,)
        fixed = dict(zip(others, key))
        line = {"fixed": fixed, "x": [], "mean": [], "low": [], "high": [], "n": [], "interval": []}
        for value, group in part.groupby(x, sort=True):
            m, a, b, kind = _interval(group, y)
            for name, item in zip(
                ("x", "mean", "low", "high", "n", "interval"), (value, m, a, b, len(group), kind)
            ):
                line[name].append(item)
        line["label"] = ", ".join(f"{k} = {_value_label(k, v)}" for k, v in fixed.items())
        lines.append(line)
    return lines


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
        The summary column drawn: its mean over the seeds of each point with a Student t 95%
        interval (the Wilson interval of ``success_rate`` for a single seed), one line per
        value of the other varied fields (:func:`sweep_lines`).
    x2 : str, optional
        A second varied parameter: draws a heat map of the mean of ``y`` over the seeds of
        each (``x``, ``x2``) point.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ConfigError
        If a column is not in the table, no point succeeded, or a heat map is asked of a table
        where a field other than ``x`` and ``x2`` varies.
    """
    ok = df[df["status"] == "ok"]
    for name in (x, y) + ((x2,) if x2 else ()):
        if name not in df.columns:
            raise ConfigError(
                f"column {name!r} is not in the results; have: {', '.join(df.columns)}"
            )
    if ok.empty:
        raise ConfigError("no successful points to plot")
    if x2 is not None:
        extra = [f for f in varied_fields(ok) if f not in (x, x2) and ok[f].nunique() > 1]
        if extra:
            raise ConfigError(
                f"x2 = {x2!r}: a heat map of {x!r} and {x2!r} would average over {extra[0]!r}, "
                f"which varies too; allowed only when no other field varies (or plot one "
                f"parameter, which draws a line per value of the others)"
            )
    fig, ax = new_axes(ax)
    if x2 is None:
        lines = sweep_lines(ok, x, y)
        kinds = sorted({k for line in lines for k in line["interval"] if k != "one seed"})
        what = {"t": "Student t 95% interval over seeds", "Wilson": "Wilson 95% interval"}
        for line in lines:
            m = np.asarray(line["mean"])
            err = [m - np.asarray(line["low"]), np.asarray(line["high"]) - m]
            ax.errorbar(line["x"], m, yerr=err, marker="o", capsize=3, label=line["label"] or y)
        xs = sorted({v for line in lines for v in line["x"]})
        if is_speed(x):
            ax.set_xticks(xs, [_value_label(x, v) for v in xs])
        ax.set_xlabel(axis_label(x))
        ax.set_ylabel(axis_label(y))
        ax.legend(fontsize=8)
        seeds = sorted({n for line in lines for n in line["n"]})
        per = "/".join(map(str, seeds))
        bars = f"mean of {per} seed{'s' if seeds != [1] else ''}"
        if kinds:
            bars += ", " + " or ".join(what[k] for k in kinds)
        ax.set_title(f"{y} against {x}\n({bars})", fontsize=10)
    else:
        table = ok.pivot_table(index=x2, columns=x, values=y, aggfunc="mean")
        mesh = ax.imshow(table.to_numpy(), origin="lower", aspect="auto", cmap="viridis")
        ax.set_xticks(range(table.shape[1]), [_value_label(x, v) for v in table.columns])
        ax.set_yticks(range(table.shape[0]), [_value_label(x2, v) for v in table.index])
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
