"""Figures of system identification: a trial's fit, the fitted softening, the spread table.

:mod:`softtwin.sysid.report` renders them into the identification report. Every function
returns the figure and never calls ``plt.show()``.
"""

from __future__ import annotations

import numpy as np

from softtwin.plotting.runs import new_axes, new_panels
from softtwin.plotting.style import speed_label

__all__ = ["plot_fitted_softening", "plot_replay", "plot_spread", "plot_trial"]


def plot_trial(tf):
    """Measured (dots) against simulated (lines) angles of one trial, and the residuals.

    Parameters
    ----------
    tf : softtwin.sysid.identify.TrialFit
        The fit of one trial: time (s), measured and simulated angles (rad) of its fingers.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_panels(2, 1, figsize=(8.0, 5.5), sharex=True)
    ax, res = axes[:, 0]
    step = max(1, tf.t.size // 600)
    for a, f in enumerate(tf.fingers):
        line = ax.plot(
            tf.t,
            np.degrees(tf.simulated[a]),
            lw=1.2,
            label=f"finger {f} simulated (fit {tf.fit_percent[f]:.1f}%)",
        )[0]
        ax.plot(
            tf.t[::step],
            np.degrees(tf.measured[a][::step]),
            ".",
            ms=2.5,
            color=line.get_color(),
            alpha=0.6,
            label=f"finger {f} measured",
        )
        res.plot(tf.t, np.degrees(tf.measured[a] - tf.simulated[a]), lw=0.8, color=line.get_color())
    ax.set_ylabel("bending angle (deg)")
    if np.isfinite(tf.speed):
        ax.set_title(f"{tf.label} ({tf.role}), inflation at {speed_label(tf.speed)} rad/s")
    else:
        ax.set_title(f"{tf.label} ({tf.role}), driven by the logged pressure")
    ax.legend(fontsize=7, loc="best")
    res.axhline(0.0, color="k", lw=0.6)
    res.set_ylabel("residual (deg)")
    res.set_xlabel("time (s)")
    return fig


def plot_replay(replay):
    """Measured (dots) against replayed (lines) angles of one trial of ``softtwin validate``.

    Parameters
    ----------
    replay : softtwin.sysid.validate.Replay
        One replayed trial: time (s), measured and replayed angles (rad) of its fingers.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from types import SimpleNamespace

    view = SimpleNamespace(
        label=replay.label,
        role=f"replay of the logged {replay.input}",
        fingers=replay.fingers,
        t=replay.t,
        measured=replay.measured,
        simulated=replay.simulated,
        fit_percent=dict(zip(replay.fingers, replay.fit)),
        speed=float("nan"),
    )
    fig = plot_trial(view)
    fig.axes[0].set_title(f"{replay.label}: replay of the logged {replay.input}")
    return fig


def plot_fitted_softening(soft):
    """Per-cycle stiffness estimated from the holds of a cyclic run against the fitted law.

    The law s(N_eff) is scaled by the run's own stiffness (wn_run / wn)^2, since the run is one
    sampled trial.

    Parameters
    ----------
    soft : softtwin.sysid.softening_fit.SofteningFit
        The fitted softening: its per-cycle estimates (``cycles``) and the fitted ``d_inf``
        and ``N_c``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, ax = new_axes(figsize=(7.0, 4.0))
    fingers = sorted({c["finger"] for c in soft.cycles})
    for f in fingers:
        cs = [c for c in soft.cycles if c["finger"] == f]
        line = ax.plot(
            [c["cycle"] for c in cs],
            [c["stiffness"] for c in cs],
            "o",
            ms=3,
            label=f"finger {f}: hold estimate",
        )[0]
        if all("model_run" in c for c in cs):
            ax.plot(
                [c["cycle"] for c in cs],
                [c["model_run"] for c in cs],
                "-",
                lw=1.2,
                color=line.get_color(),
                label=f"finger {f}: fitted s(N_eff) (wn_run / wn)^2",
            )
    ax.set_xlabel("completed cycles")
    ax.set_ylabel("stiffness factor s")
    ax.set_title(f"softening: d_inf = {soft.d_inf:.4g}, N_c = {soft.n_c:.4g}")
    ax.legend(fontsize=7)
    return fig


def plot_spread(table):
    """The fitted speed-to-spread table with its 95% intervals, one panel per spread.

    sigma_zeta has no unit and sigma_wn is in rad/s, so each has its own panel and axis.

    Parameters
    ----------
    table : softtwin.sysid.spread.SpreadTable
        The fitted table: speeds (rad/s), ``sigma_zeta`` and ``sigma_wn`` (rad/s) with their
        intervals.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_panels(1, 2, figsize=(10.0, 4.0))
    speeds = np.asarray(table.speeds, float)
    for ax, name, unit, vals, ci, color in (
        (axes[0, 0], "sigma_zeta", "", table.sigma_zeta, table.sigma_zeta_ci, "C0"),
        (axes[0, 1], "sigma_wn", "rad/s", table.sigma_wn, table.sigma_wn_ci, "C1"),
    ):
        vals, ci = np.asarray(vals, float), np.asarray(ci, float)
        err = np.abs(np.stack([vals - ci[:, 0], ci[:, 1] - vals]))
        ax.errorbar(
            speeds,
            vals,
            yerr=np.nan_to_num(err),
            marker="o",
            capsize=3,
            color=color,
            label=f"{name}, 95% chi-square interval",
        )
        ax.set_xticks(speeds, [speed_label(v) for v in speeds])
        ax.set_xlabel("motor speed (rad/s)")
        ax.set_ylabel(f"{name} ({unit})" if unit else f"{name} (no unit)")
        ax.set_ylim(bottom=0)
        ax.legend(fontsize=8)
    fig.suptitle("speed-to-spread table (95% chi-square intervals)")
    return fig
