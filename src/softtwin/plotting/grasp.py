"""Figures of grasps: success rate against speed, a grasp drawn in the plane, its traces.

Matplotlib is imported lazily through :func:`softtwin.plotting.runs.new_axes` (Agg canvas, no
global backend change); every function returns the figure and never calls ``plt.show()``.
"""

from __future__ import annotations

import math

import numpy as np

from softtwin.contact.geometry import arc_point_np, arc_tangent_np
from softtwin.contact.objects import Cylinder
from softtwin.contact.params import LAYOUT_COLUMNS
from softtwin.plotting.runs import new_axes
from softtwin.plotting.style import merge_legends, source_label, speed_label

__all__ = [
    "plot_outcomes",
    "plot_grasp",
    "plot_grasp_traces",
    "plot_success_vs_speed",
]

_BASE_X = LAYOUT_COLUMNS.index("bx")
_BASE_Y = LAYOUT_COLUMNS.index("by")
_LENGTH = LAYOUT_COLUMNS.index("length")


def plot_success_vs_speed(sweep, ax=None):
    """Success rate (with its Wilson 95% interval) against the closing motor speed.

    Parameters
    ----------
    sweep : softtwin.grasp.SuccessSweep
        The result of :func:`softtwin.grasp.success_vs_speed`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(ax)
    v = np.asarray(sweep.speeds)
    rate = np.asarray(sweep.success_rate)
    lo, hi = np.asarray(sweep.ci_low), np.asarray(sweep.ci_high)
    ax.fill_between(v, lo, hi, color="C0", alpha=0.2, lw=0, label="Wilson 95% interval")
    ax.errorbar(
        v,
        rate,
        yerr=[np.maximum(rate - lo, 0), np.maximum(hi - rate, 0)],
        fmt="o-",
        color="C0",
        capsize=3,
        label="predicted success rate",
    )
    ax.set_xticks(v)
    ax.set_xticklabels([speed_label(x) for x in v])
    ax.set_xlabel("closing motor speed (rad/s)")
    ax.set_ylabel("grasp success rate")
    ax.set_ylim(-0.02, 1.02)
    obj = sweep.object
    what = f"{obj.get('kind', 'object')}"
    if "radius" in obj:
        what += f" r = {1e3 * obj['radius']:.0f} mm"
    what += f", {1e3 * obj.get('mass', 0):.0f} g, mu = {obj.get('mu', 0):.2g}"
    ax.set_title(f"{source_label(sweep.config_name)}: {what}, {sweep.samples} samples per speed")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    return fig


def _finger_outline(row, theta, n=60):
    """Outline (2, 2n) of a finger band of half-thickness w around its centre line."""
    bx, by, dx, dy, nx, ny, _sig, length, w = row
    s = np.linspace(0.0, length, n)
    x, y = arc_point_np(bx, by, dx, dy, nx, ny, length, theta, s)
    tx, ty = arc_tangent_np(dx, dy, nx, ny, length, theta, s)
    ox, oy = -ty * w, tx * w
    return np.concatenate([x + ox, (x - ox)[::-1]]), np.concatenate([y + oy, (y - oy)[::-1]])


def plot_grasp(run, ax=None, time: float | None = None):
    """The fingers (bands around their arcs), the palm and the object, seen in the grasp plane.

    The title gives the height the object rose.

    Parameters
    ----------
    run : softtwin.grasp.GraspRun
        The result of :func:`softtwin.grasp.grasp_run`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.
    time : float, optional
        The moment drawn, s (the sample nearest to it); the end of the hold when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.patches import Circle, Polygon

    fig, ax = new_axes(ax, figsize=(5.0, 5.0))
    k = len(run.t) - 1 if time is None else int(np.argmin(np.abs(run.t - time)))
    for i, row in enumerate(run.layout):
        xs, ys = _finger_outline(row, run.theta[i, k])
        ax.add_patch(
            Polygon(
                np.c_[xs, ys],
                closed=True,
                fc=f"C{i}",
                ec="k",
                lw=0.8,
                alpha=0.8,
                label=f"finger {i}: {np.degrees(run.theta[i, k]):.0f} deg, {run.force[i, k]:.2f} N",
            )
        )
    ox, oy, oz, zb = run.object[:, k]
    shape = run.shape
    if isinstance(shape, Cylinder):
        patch = Circle((ox, oy), shape.radius, fc="0.75", ec="k", lw=1.0)
    else:
        ca, sa = math.cos(shape.angle), math.sin(shape.angle)
        hx, hy = shape.width / 2, shape.depth / 2
        corners = [
            (ox + ca * a - sa * b, oy + sa * a + ca * b)
            for a, b in ((hx, hy), (-hx, hy), (-hx, -hy), (hx, -hy))
        ]
        patch = Polygon(corners, closed=True, fc="0.75", ec="k", lw=1.0)
    ax.add_patch(patch)
    reach = float(np.max(run.layout[:, _LENGTH])) * 1.1
    xmid = float(np.mean(run.layout[:, _BASE_X]))
    if run.palm_y is not None:
        ax.axhline(run.palm_y, color="k", lw=2.0)
        ax.axhspan(run.palm_y - 0.1 * reach, run.palm_y, color="0.85", zorder=0)
    ax.set_xlim(xmid - reach, xmid + reach)
    ax.set_ylim(
        float(np.min(run.layout[:, _BASE_Y])) - 0.15 * reach,
        float(np.min(run.layout[:, _BASE_Y])) + 1.3 * reach,
    )
    ax.set_aspect("equal")
    from matplotlib.ticker import MaxNLocator

    # five ticks at most: the labels of a narrow, equal-aspect axes run into each other
    ax.xaxis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{source_label(run.config_name)}: t = {run.t[k]:.2f} s, {run.outcome}\n"
        f"object {1e3 * oz:.1f} mm up (gripper {1e3 * zb:.1f} mm)",
        fontsize=9,
    )
    ax.legend(loc="upper right", fontsize=7)
    return fig


def plot_grasp_traces(run, ax=None):
    """Finger angles (deg), normal forces (N) and the object's and gripper's heights (cm).

    Parameters
    ----------
    run : softtwin.grasp.GraspRun
        The result of :func:`softtwin.grasp.grasp_run`.
    ax : matplotlib.axes.Axes, optional
        Axes to draw into; a new figure when None.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(ax, figsize=(7.0, 4.0))
    for i, th in enumerate(run.theta):
        ax.plot(run.t, np.degrees(th), color=f"C{i}", label=f"finger {i} angle")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("bending angle (deg)")
    for t_mark, name in ((run.t_close, "lift"), (run.t_lift, "hold")):
        ax.axvline(t_mark, color="0.5", ls=":", lw=1)
        ax.text(t_mark, ax.get_ylim()[1], f" {name}", va="top", fontsize=8, color="0.4")
    ax2 = ax.twinx()
    for i, fn in enumerate(run.force):
        ax2.plot(run.t, fn, color=f"C{i}", ls="--", lw=1, label=f"finger {i} force (N)")
    ax2.plot(run.t, 1e2 * run.object[2], color="k", lw=1.2, label="object height (cm)")
    ax2.plot(run.t, 1e2 * run.object[3], color="0.5", lw=1, ls="-.", label="gripper height (cm)")
    ax2.set_ylabel("force (N), height (cm)")
    merge_legends(ax, ax2, loc="center right", fontsize=7)
    ax.set_title(
        f"{source_label(run.config_name)}: grasp at {speed_label(run.speed)} rad/s: {run.outcome}"
    )
    return fig


def plot_outcomes(result, ax=None):
    """Bar chart of how many sampled grasps ended in each outcome (held or a failure mode).

    Parameters
    ----------
    result : softtwin.grasp.GraspResult
        The prediction: its ``successes`` and its ``failures``, a count per failure mode.
    ax : matplotlib.axes.Axes, optional
        Draw into these axes; default a new figure.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(ax)
    modes = list(result.failures)
    ax.bar(
        ["success", *modes],
        [result.successes, *(result.failures[m] for m in modes)],
        color=["C2"] + ["C3"] * len(modes),
    )
    ax.set_ylabel("samples")
    lo, hi = result.ci
    ax.set_title(
        f"{source_label(result.config_name)}: success {result.success_rate:.1%} "
        f"[{lo:.1%}, {hi:.1%}] at {speed_label(result.speed)} rad/s, {result.samples} samples"
    )
    return fig
