"""TODO-DOC"""

from __future__ import annotations

import numpy as np


def _figure(nrows: int = 1, figsize=(8.0, 5.0)):
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, layout="constrained")
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0]
    return fig, axes


def plot_trial(tf):
    """Measured (dots) against simulated (lines) angles, and the residuals; returns the figure."""
    fig, (ax, res) = _figure(2, (8.0, 5.5))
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
    ax.set_title(f"{tf.label} ({tf.role}), inflation at {tf.speed:.3f} rad/s")
    ax.legend(fontsize=7, loc="best")
    res.axhline(0.0, color="k", lw=0.6)
    res.set_ylabel("residual (deg)")
    res.set_xlabel("time (s)")
    return fig


def plot_softening(soft):
    """Per-cycle stiffness from the holds against the fitted law s(N_eff), scaled by the run's
    own stiffness (wn_run / wn)^2 (the run is one sampled trial)."""
    fig, (ax,) = _figure(1, (7.0, 4.0))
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
    """The fitted speed-to-spread table with its intervals."""
    fig, (ax,) = _figure(1, (7.0, 4.0))
    for name, vals, ci in (
        ("sigma_zeta", table.sigma_zeta, table.sigma_zeta_ci),
        ("sigma_wn (rad/s)", table.sigma_wn, table.sigma_wn_ci),
    ):
        err = np.abs(np.stack([vals - ci[:, 0], ci[:, 1] - vals]))
        ax.errorbar(table.speeds, vals, yerr=np.nan_to_num(err), marker="o", capsize=3, label=name)
    ax.set_xlabel("motor speed (rad/s)")
    ax.set_ylabel("spread (standard deviation)")
    ax.set_title("speed-to-spread table (95% chi-square intervals)")
    ax.legend(fontsize=8)
    return fig


def _png(fig) -> bytes:
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()
