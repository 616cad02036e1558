"""The paper's figures, drawn from the data :mod:`softtwin.reproduce` computes.

Each function takes plain results (no computing here) and returns a matplotlib figure; library
code never calls ``plt.show()``. Angles of single fingers are in rad where the paper states its
uncertainty in rad (Figs. 3 and 4), in degrees where it compares fingers (Fig. 5).
"""

from __future__ import annotations

import numpy as np

from softtwin.plotting.runs import new_axes, new_figure, new_panels
from softtwin.plotting.style import (
    MOTOR_STYLE,
    finger_color,
    merge_legends,
    source_label,
    speed_label,
)

__all__ = [
    "LOOP_KINDS",
    "coordination_bins",
    "loop_area",
    "plot_coordination",
    "plot_hysteresis",
    "plot_lag_and_hysteresis",
    "plot_monte_carlo_fan",
    "plot_q_learning",
    "plot_softening_over_grasps",
    "plot_speed_uncertainty",
]


#: Space between panels (fraction of a panel's width) where a panel has a right-hand twin axis:
#: the constrained layout leaves too little room between its label and the next panel's.
_TWIN_WSPACE = 0.08


#: What the (pressure, angle) loop of :func:`plot_hysteresis` is, by the tier that drew it.
LOOP_KINDS = {
    "lag": "viscous lag (damping switch)",
    "hysteresis": "hysteresis and lag",
}


def loop_area(pressure, theta) -> float:
    """Area of a closed (pressure, angle) loop, rad kPa: |integral of theta dp| (trapezoids).

    Parameters
    ----------
    pressure : array_like
        Pressure along the loop, kPa.
    theta : array_like
        Angle along the loop, rad.

    Returns
    -------
    float
        The enclosed area, rad kPa.

    Examples
    --------
    >>> loop_area([0.0, 1.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.0, 0.0])
    1.0
    """
    p, th = np.asarray(pressure, dtype=float), np.asarray(theta, dtype=float)
    return abs(float(np.sum(0.5 * (th[1:] + th[:-1]) * np.diff(p))))


def plot_hysteresis(
    run, finger: int = 0, zeta_load=None, zeta_unload=None, loops=(), loop_kind: str = "lag"
):
    """Fig. 3: one finger inflated then deflated.

    Three panels: the run in time with the motor command; the loading and the unloading
    response overlaid from the start of each motion (normalised to the held angle), where the
    different damping ratios show; and the (pressure, angle) loop, each run's loop area in its
    legend entry. On the paper tier the loop is viscous lag of the damping switch (the paper's
    "hysteresis"): its area shrinks with the speed and the loop closes as the motion slows,
    which the labels say.

    Parameters
    ----------
    run : softtwin.sim.RunResult
        A run of ``simulate(..., release=True)``: inflate, hold, deflate.
    finger : int, optional
        The finger drawn.
    zeta_load, zeta_unload : float, optional
        Damping ratios named in the legend (none when None).
    loops : sequence of softtwin.sim.RunResult, optional
        More such runs (other speeds) whose (pressure, angle) loops are drawn too.
    loop_kind : str, optional
        What the loop is, for the labels: "lag" (the paper tier: the damping switch only) or
        "hysteresis" (a tier with a rate-independent hysteresis element).

    Returns
    -------
    matplotlib.figure.Figure

    Raises
    ------
    ValueError
        If ``loop_kind`` is not one of :data:`LOOP_KINDS`.
    """
    if loop_kind not in LOOP_KINDS:
        raise ValueError(f"loop_kind = {loop_kind!r}: allowed {', '.join(map(repr, LOOP_KINDS))}")
    fig, axes = new_panels(1, 3, figsize=(15.0, 4.8))
    fig.get_layout_engine().set(wspace=_TWIN_WSPACE)
    ax_t, ax_n, ax_loop = axes[0]
    j = _run_pump(run, finger)
    t, th, w = run.t, run.theta[finger], run.motor_speed[j]
    k_rel = _release_index(w)
    load, unload = slice(0, k_rel + 1), slice(k_rel, None)
    zl = "" if zeta_load is None else f", zeta = {zeta_load:g}"
    zu = "" if zeta_unload is None else f", zeta = {zeta_unload:g}"
    ax_t.plot(t[load], th[load], color="tab:red", label=f"inflation (loading{zl})")
    ax_t.plot(t[unload], th[unload], color="tab:blue", label=f"deflation (unloading{zu})")
    ax_t.set_xlabel("time (s)")
    ax_t.set_ylabel(f"finger {finger} bending angle (rad)")
    ax_t.set_title("Inflate, hold, deflate")
    ax_t.set_ylim(-0.05 * th.max(), th.max() * 1.35)
    ax2 = ax_t.twinx()
    ax2.step(t, w, where="post", label="motor command", **MOTOR_STYLE)
    ax2.set_ylabel("motor speed (rad/s)")
    vmax = float(np.abs(w).max()) or 1.0
    ax2.set_ylim(-1.6 * vmax, 1.6 * vmax)
    merge_legends(ax_t, ax2, loc="upper right", fontsize=8)
    held = th[k_rel] if th[k_rel] != 0 else 1.0
    tau = t[: t.size - k_rel]
    ax_n.plot(t[load], th[load] / held, color="tab:red", label=f"loading{zl}")
    ax_n.plot(tau, (th[k_rel] - th[unload]) / held, color="tab:blue", label=f"unloading{zu}")
    ax_n.axhline(1.0, color="k", ls=":", lw=0.8)
    ax_n.set_xlim(0, min(t[k_rel], tau[-1]))
    ax_n.set_xlabel("time since the motion started (s)")
    ax_n.set_ylabel("response / held angle")
    ax_n.set_title("Loading and unloading responses overlaid")
    ax_n.legend(loc="lower right", fontsize=8)
    styles = ("-", "--", "-.", ":")
    for n, r in enumerate((run, *loops)):
        jr = _run_pump(r, finger)
        kr = _release_index(r.motor_speed[jr])
        pr, tr = r.pressure[jr], r.theta[finger]
        lab = "" if r.speed is None else f" at {speed_label(r.speed)} rad/s"
        area = f": loop {loop_area(pr, tr):.3g} rad kPa"
        ls = styles[n % len(styles)]
        ax_loop.plot(pr[: kr + 1], tr[: kr + 1], color="tab:red", ls=ls, label=f"loading{lab}")
        ax_loop.plot(pr[kr:], tr[kr:], color="tab:blue", ls=ls, label=f"unloading{area}")
        for seg, color in ((slice(0, kr + 1), "tab:red"), (slice(kr, None), "tab:blue")):
            pp, tt = pr[seg], tr[seg]
            m = int(np.argmin(np.abs(tt - 0.5 * tr[kr])))
            if 0 < m < len(pp) - 1:
                arrow = {"arrowstyle": "-|>", "color": color, "lw": 1.2}
                ax_loop.annotate(
                    "", xy=(pp[m + 1], tt[m + 1]), xytext=(pp[m - 1], tt[m - 1]), arrowprops=arrow
                )
    ax_loop.set_xlabel("pump pressure (kPa)")
    ax_loop.set_ylabel(f"finger {finger} bending angle (rad)")
    what = LOOP_KINDS[loop_kind]
    closes = ",\nnot hysteresis: the loop closes as the speed falls" if loop_kind == "lag" else ""
    ax_loop.set_title(f"Angle against pressure: {what}{closes}", fontsize=10)
    # below the axes: inside, any corner covers a branch of one of the loops
    ax_loop.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2, fontsize=8)
    speed = "" if run.speed is None else f" at {speed_label(run.speed)} rad/s"
    fig.suptitle(
        f"{source_label(run.config_name)}: finger {finger} inflated then deflated{speed} "
        f"(cf. paper Fig. 3, its hysteresis loop)"
    )
    return fig


def plot_lag_and_hysteresis(lag_runs, hysteresis_runs, finger: int = 0):
    """Two tiers' (pressure, angle) loops from fast to quasi-static rates, and their areas.

    Three panels: the loops of the tier without a rate-independent element (the paper tier:
    viscous lag of the damping switch), one line per speed; the loops of the tier with one (the
    physical tier: Bouc-Wen hysteresis, plus lag); and the loop area against the motor speed on
    log axes, where the lag's area falls in proportion to the speed and the hysteresis keeps a
    positive area as the speed falls.

    Parameters
    ----------
    lag_runs, hysteresis_runs : sequence of softtwin.sim.RunResult
        Runs of ``simulate(..., release=True, nominal=True)`` of each tier, at decreasing (or
        any) speeds; each run's ``speed`` (rad/s) labels it.
    finger : int, optional
        The finger drawn.

    Returns
    -------
    matplotlib.figure.Figure
    """
    import matplotlib

    fig, axes = new_panels(1, 3, figsize=(15.0, 4.8))
    ax_lag, ax_hys, ax_area = axes[0]
    cmap = matplotlib.colormaps["viridis"]
    tiers = (
        (ax_lag, lag_runs, "viscous lag (damping switch)", "o-", "tab:blue"),
        (ax_hys, hysteresis_runs, "hysteresis and lag", "s-", "tab:red"),
    )
    for ax, runs, what, marker, color in tiers:
        speeds, areas = [], []
        for n, r in enumerate(runs):
            j = _run_pump(r, finger)
            pr, tr = r.pressure[j], r.theta[finger]
            c = cmap(n / max(len(runs) - 1, 1))
            ax.plot(pr, tr, color=c, lw=1.2, label=f"{speed_label(r.speed)} rad/s")
            speeds.append(r.speed)
            areas.append(loop_area(pr, tr))
        name = source_label(runs[0].config_name) if runs else ""
        ax.set_xlabel("pump pressure (kPa)")
        ax.set_ylabel(f"finger {finger} bending angle (rad)")
        ax.set_title(f"{name}:\n{what}", fontsize=10)
        ax.legend(loc="upper left", fontsize=8, title="motor speed", title_fontsize=8)
        ax_area.loglog(speeds, areas, marker, color=color, label=f"{name}: {what}")
    ax_area.set_xlabel("motor speed (rad/s)")
    ax_area.set_ylabel("loop area (rad kPa)")
    ax_area.set_title(
        "Loop area: lag closes as the speed falls,\nhysteresis keeps a loop", fontsize=10
    )
    ax_area.legend(loc="lower right", fontsize=8)
    ax_area.grid(True, which="both", alpha=0.3)
    fig.suptitle(
        f"Inflate, hold, deflate at fast to quasi-static speeds (nominal finger {finger}): "
        "what is lag and what is hysteresis"
    )
    return fig


def _run_pump(run, finger: int) -> int:
    """The pump row of ``run`` driving ``finger`` (the only one for one-pump grippers)."""
    return 0 if run.pressure.shape[0] == 1 else min(finger, run.pressure.shape[0] - 1)


def _release_index(w) -> int:
    neg = np.flatnonzero(np.asarray(w) < 0)
    return int(neg[0]) if neg.size else len(w) - 1


def _mean_band(ax, t, traj, color, label):
    """The mean of the trajectories (rows of ``traj``) and a band of two standard deviations."""
    mean = traj.mean(axis=0)
    sd = traj.std(axis=0, ddof=1)
    ax.fill_between(
        t, mean - 2 * sd, mean + 2 * sd, color=color, alpha=0.25, label=f"{label}: mean +/- 2 sigma"
    )
    ax.plot(t, mean, color=color, lw=2.0, label=f"{label}: mean")


def plot_monte_carlo_fan(mc, finger: int = 0, n_lines: int = 60, sigma_batch=None):
    """Fig. 4a: a fan of sampled step responses of one finger, their mean and 2-sigma band.

    The title gives sigma(e_ss) with the number of trials it is estimated from: of ``mc``, or
    of ``sigma_batch`` when given (a larger batch at the same speed, so the title shows the
    number a summary reports from that batch rather than the noisier one of the drawn trials).

    Parameters
    ----------
    mc : softtwin.sim.MonteCarloResult
        A batch run with ``trajectories=True``; angles in rad.
    finger : int, optional
        The finger drawn.
    n_lines : int, optional
        How many sampled trials are drawn as lines.
    sigma_batch : softtwin.sim.MonteCarloResult, optional
        A batch at the speed of ``mc`` whose sigma(e_ss) (rad) the title gives.

    Raises
    ------
    ValueError
        If ``sigma_batch`` ran at another speed than ``mc``.

    Returns
    -------
    matplotlib.figure.Figure
    """
    ref = mc if sigma_batch is None else sigma_batch
    if ref.speed != mc.speed:
        raise ValueError(
            f"sigma_batch: ran at {ref.speed} rad/s; allowed only the speed of mc, {mc.speed} rad/s"
        )
    fig, ax = new_axes(figsize=(7.5, 4.5))
    traj = mc.trajectories[:, finger, :]
    t = mc.dt * np.arange(traj.shape[1])
    fan_label = f"sampled trials (first {min(n_lines, len(traj))})"
    for k, tr in enumerate(traj[:n_lines]):
        ax.plot(t, tr, color="tab:blue", lw=0.5, alpha=0.3, label=fan_label if k == 0 else None)
    mean, sd = traj.mean(axis=0), traj.std(axis=0, ddof=1)
    ax.fill_between(
        t,
        mean - 2 * sd,
        mean + 2 * sd,
        color="tab:orange",
        alpha=0.3,
        label=f"mean +/- 2 sigma of {mc.samples} trials",
    )
    ax.plot(t, mean, color="tab:red", lw=2.0, label=f"mean of {mc.samples} trials")
    ax.axhline(mc.target[finger], color="k", ls=":", lw=1.0, label="target")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(f"finger {finger} bending angle (rad)")
    ax.set_title(
        f"{source_label(mc.config_name)}: Monte Carlo at {speed_label(mc.speed)} rad/s\n"
        f"sigma(e_ss) = {ref.sigma_ess[finger]:.3f} rad over {ref.samples} trials "
        "(cf. paper Fig. 4a)"
    )
    ax.legend(loc="lower right", fontsize=8)
    return fig


def plot_speed_uncertainty(
    mc_high, mc_low, speeds, sigma, low_speed=None, finger: int = 0, paper_levels=(0.1, 0.05)
):
    """Fig. 4b: high- and low-speed responses with their spread; sigma(e_ss) against speed.

    Parameters
    ----------
    mc_high, mc_low : softtwin.sim.MonteCarloResult
        Batch runs at a high and a low speed, with ``trajectories=True``.
    speeds : array_like
        Motor speeds, rad/s, shape (K,).
    sigma : array_like
        Standard deviation of the steady-state error at each speed, rad, shape (K, F).
    low_speed : float, optional
        A speed marked by a vertical line, rad/s.
    finger : int, optional
        The finger whose responses are drawn.
    paper_levels : sequence of float, optional
        The paper's uncertainty levels, rad, drawn as dotted lines.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_panels(1, 2, figsize=(12.0, 4.5))
    ax_r, ax_s = axes[0]
    for mc, color in ((mc_low, "tab:red"), (mc_high, "tab:blue")):
        traj = mc.trajectories[:, finger, :]
        t = mc.dt * np.arange(traj.shape[1])
        _mean_band(ax_r, t, traj, color, f"{speed_label(mc.speed)} rad/s")
    ax_r.axhline(mc_high.target[finger], color="k", ls=":", lw=1.0, label="target")
    ax_r.set_xlabel("time (s)")
    ax_r.set_ylabel(f"finger {finger} bending angle (rad)")
    ax_r.set_title(f"High and low speed, finger {finger} ({mc_high.samples} trials each)")
    ax_r.legend(loc="lower right", fontsize=8)
    speeds = np.asarray(speeds, float)
    sigma = np.asarray(sigma, float)
    order = np.argsort(speeds)
    for i in range(sigma.shape[1]):
        ax_s.plot(speeds[order], sigma[order, i], "o-", color=finger_color(i), label=f"finger {i}")
    if low_speed is not None:
        ax_s.axvline(low_speed, color="0.7", lw=0.8)
    for level in paper_levels:
        ax_s.axhline(level, color="0.4", ls=":", lw=1.0)
    ax_s.plot([], [], color="0.4", ls=":", label="paper: ~0.1 (low), ~0.05 (high) rad")
    ax_s.set_xticks(speeds[order])
    ax_s.set_xticklabels([speed_label(v) for v in speeds[order]], rotation=45, fontsize=8)
    ax_s.set_xlabel("motor speed (rad/s)")
    ax_s.set_ylabel("sigma of steady-state error (rad)")
    ax_s.set_ylim(bottom=0)
    ax_s.set_title("Uncertainty against speed")
    ax_s.legend(fontsize=8)
    fig.suptitle(f"{source_label(mc_high.config_name)}: speed and uncertainty (cf. paper Fig. 4b)")
    return fig


def plot_q_learning(result):
    """Q-learning: mean reward and greedy speed per episode; the final value of each speed.

    Parameters
    ----------
    result : softtwin.agents.qlearning.QLearningResult
        The result of :func:`softtwin.agents.qlearning.train_speed_selection`.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_panels(1, 3, figsize=(14.0, 4.2))
    fig.get_layout_engine().set(wspace=_TWIN_WSPACE)
    ax_r, ax_g, ax_q = axes[0]
    ep = np.arange(1, result.episode_reward.size + 1)
    ax_r.plot(ep, result.episode_reward, "o-", color="tab:blue", label="mean reward per step")
    ax_r.set_xlabel("episode")
    ax_r.set_ylabel("reward = -sigma(e_ss) (rad)")
    ax_r.set_title("Reward per episode")
    ax2 = ax_r.twinx()
    ax2.plot(ep, result.epsilon_per_episode, color="0.5", ls="--", lw=1.0, label="epsilon")
    ax2.set_ylabel("exploration rate epsilon")
    ax2.set_ylim(0, 1.05)
    merge_legends(ax_r, ax2, loc="best", fontsize=8)
    speeds = np.asarray(result.speeds, float)
    ax_g.plot(
        ep,
        speeds[result.greedy_per_episode],
        "s-",
        color="tab:green",
        label="greedy (learned) speed",
    )
    ax_g.set_yticks(speeds)
    ax_g.set_yticklabels([speed_label(v) for v in speeds])
    ax_g.set_ylim(speeds.min() - 0.3, speeds.max() + 0.3)
    ax_g.set_xlabel("episode")
    ax_g.set_ylabel("motor speed (rad/s)")
    ax_g.set_title("Greedy speed after each episode")
    ax_g.legend(loc="lower right")
    values = result.action_values
    x = np.arange(speeds.size)
    delta = np.nan_to_num(values - result.agent.q_init, nan=0.0)
    colors = ["tab:green" if k == result.best_action else "tab:gray" for k in x]
    ax_q.bar(x, delta, color=colors)
    from matplotlib.patches import Patch

    learned = Patch(color="tab:green", label=f"learned: {speed_label(result.best_speed)} rad/s")
    ax_q.axhline(0, color="k", lw=0.8)
    ax_q.set_xticks(x)
    ticks = [f"{speed_label(v)}\nn={n}" for v, n in zip(speeds, result.visits_per_action)]
    ax_q.set_xticklabels(ticks, fontsize=8)
    ax_q.set_xlabel("motor speed (rad/s); n = visits")
    ax_q.set_ylabel(f"Q - q_init   (q_init = {result.agent.q_init:.3f})")
    ax_q.set_title("Final Q-value per speed")
    ax_q.legend(handles=[learned], loc="best", fontsize=8)
    fig.suptitle(
        f"Q-learning of the motor speed: {result.episode_reward.size} episodes, "
        f"alpha = {result.agent.alpha:g}, gamma = {result.agent.gamma:g}"
    )
    return fig


def plot_coordination(run_high, run_low, spread_high_deg, spread_low_deg, limits=(5.0, 10.0)):
    """Fig. 5: the fingers on one pump at a high and a low speed, and their differences.

    Both fingers at each speed on one seeded trial with the motor command (gray dashed), the
    finger difference, and the Monte Carlo distribution of the maximum finger difference at both
    speeds.

    Parameters
    ----------
    run_high, run_low : softtwin.sim.RunResult
        One seeded trial at the high and at the low speed.
    spread_high_deg, spread_low_deg : array_like
        Maximum finger difference of each Monte Carlo trial at the two speeds, deg.
    limits : tuple of float, optional
        The paper's bounds on the difference at the high and the low speed, deg.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig = new_figure(figsize=(15.0, 6.5))
    fig.get_layout_engine().set(wspace=_TWIN_WSPACE)
    grid = fig.add_gridspec(2, 3, height_ratios=(2.0, 1.0))
    for col, run in enumerate((run_high, run_low)):
        ax = fig.add_subplot(grid[0, col])
        axd = fig.add_subplot(grid[1, col], sharex=ax)
        for i, th in enumerate(run.theta):
            ax.plot(run.t, np.degrees(th), color=finger_color(i), label=f"finger {i}")
        ax.axhline(np.degrees(run.target.mean()), color="k", ls=":", lw=0.8, label="target")
        ax.set_ylabel("bending angle (deg)")
        ax.set_title(f"{speed_label(run.speed)} rad/s, seed {run.seed}")
        ax.tick_params(labelbottom=False)  # the difference panel below gives the time
        ax2 = ax.twinx()
        ax2.step(run.t, run.motor_speed[0], where="post", label="motor command", **MOTOR_STYLE)
        ax2.set_ylabel("motor speed (rad/s)")
        ax2.set_ylim(0, max(1e-9, float(run.motor_speed.max())) * 1.15)
        merge_legends(ax, ax2, loc="center right", fontsize=8)
        diff = np.degrees(run.theta.max(axis=0) - run.theta.min(axis=0))
        axd.plot(run.t, diff, color="tab:purple", label=f"max {diff.max():.1f} deg")
        side = "below" if col == 0 else "above"
        axd.axhline(
            limits[col], color="0.4", ls=":", lw=1.0, label=f"paper: {side} {limits[col]:g} deg"
        )
        axd.set_ylim(0, max(float(diff.max()), limits[col]) * 1.3)
        axd.set_xlabel("time (s)")
        axd.set_ylabel("finger difference (deg)")
        axd.legend(loc="upper right", fontsize=8)
    axh = fig.add_subplot(grid[:, 2])
    hi, lo = np.asarray(spread_high_deg), np.asarray(spread_low_deg)
    bins = coordination_bins(hi, lo, limits)
    for data, run, color in ((hi, run_high, "tab:blue"), (lo, run_low, "tab:red")):
        axh.hist(
            data,
            bins=bins,
            alpha=0.6,
            color=color,
            label=f"{speed_label(run.speed)} rad/s: median {np.median(data):.1f} deg",
        )
    for lim in limits:
        axh.axvline(lim, color="0.4", ls=":", lw=1.0)
        axh.annotate(
            f"{lim:g} deg",
            (lim, 1.0),
            xycoords=("data", "axes fraction"),
            xytext=(3, -12),
            textcoords="offset points",
            fontsize=8,
            color="0.3",
        )
    axh.set_xlabel("maximum finger difference over the grasp (deg)")
    axh.set_ylabel("Monte Carlo trials")
    axh.set_title(f"Distribution over {hi.size} trials per speed")
    axh.legend(fontsize=8)
    fig.suptitle(
        f"{source_label(run_high.config_name)}: coordination of the fingers on one pump "
        "(cf. paper Fig. 5)"
    )
    return fig


def coordination_bins(spread_high_deg, spread_low_deg, limits=(5.0, 10.0), n_bins: int = 40):
    """Edges of the histogram of :func:`plot_coordination`: from 0 to past every trial.

    Parameters
    ----------
    spread_high_deg, spread_low_deg : array_like
        Maximum finger difference of each Monte Carlo trial at the two speeds, deg.
    limits : tuple of float, optional
        The paper's bounds, deg; the range reaches 1.2 times the larger one, so both show.
    n_bins : int, optional
        Number of bins.

    Returns
    -------
    numpy.ndarray
        ``n_bins + 1`` increasing edges, deg; the last is at least the largest trial (numpy's
        last bin holds its right edge, so every trial is counted).
    """
    data = np.concatenate([np.ravel(spread_high_deg), np.ravel(spread_low_deg)])
    low = min(0.0, float(data.min())) if data.size else 0.0
    top = max(float(data.max()) if data.size else 0.0, 1.2 * max(limits))
    return np.linspace(low, top, n_bins + 1)


def plot_softening_over_grasps(
    grasp, final_angle, ess, softening, speed: float, config_name: str = ""
):
    """Softening over repeated grasps of one gripper: steady-state angle and error per finger,
    with the stiffness factor s(N) of finger 0.

    Parameters
    ----------
    grasp : array_like
        Grasp numbers, shape (N,).
    final_angle : numpy.ndarray
        Steady-state angle of each finger after each grasp, rad, shape (N, F).
    ess : numpy.ndarray
        Steady-state error (target - angle), rad, shape (N, F).
    softening : numpy.ndarray
        Stiffness factor s of each finger before each grasp, shape (N, F).
    speed : float
        Motor speed of the grasps, rad/s.
    config_name : str, optional
        Name of the gripper, put in the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    fig, axes = new_panels(1, 2, figsize=(12.0, 4.2))
    fig.get_layout_engine().set(wspace=_TWIN_WSPACE)
    ax_a, ax_e = axes[0]
    grasp = np.asarray(grasp)
    for i in range(final_angle.shape[1]):
        ax_a.plot(grasp, final_angle[:, i], color=finger_color(i), label=f"finger {i}")
        ax_e.plot(grasp, ess[:, i], color=finger_color(i), label=f"finger {i}")
    ax_a.set_xlabel("grasp number")
    ax_a.set_ylabel("steady-state angle (rad)")
    ax_a.set_title("Steady-state angle")
    ax2 = ax_a.twinx()
    ax2.plot(
        grasp,
        softening[:, 0],
        color="0.5",
        ls="--",
        lw=1.0,
        label="stiffness factor s(N), finger 0",
    )
    ax2.set_ylabel("stiffness factor s(N)")
    merge_legends(ax_a, ax2, loc="center right", fontsize=8)
    ax_e.axhline(0.0, color="k", lw=0.8)
    ax_e.set_xlabel("grasp number")
    ax_e.set_ylabel("steady-state error e_ss (rad)")
    ax_e.set_title("Steady-state error = target - angle")
    ax_e.legend(fontsize=8)
    fig.suptitle(
        f"{source_label(config_name)}: softening (Mullins effect) over {grasp.size} grasps at "
        f"{speed_label(speed)} rad/s, one gripper"
    )
    return fig
