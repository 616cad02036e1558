"""``softtwin reproduce``: the paper's results, with figures, from one call.

:func:`reproduce` runs six experiments on a gripper config (the paper preset by default), writes
one PNG per figure and ``summary.json`` into an output folder, and returns the summary. Every
random draw derives from one ``seed``:

- every Monte Carlo batch uses ``seed`` itself (common random numbers: the same sampled
  fingers at every speed, so differences between speeds come from the speed alone);
- the two coordination trials are ``simulate(cfg, speed=v, seed=seed)``, i.e. sample 0 of
  those batches;
- the Q-learning is :func:`softtwin.agents.train_speed_selection` with ``seed``;
- the softening run is one :class:`softtwin.Gripper` grasping ``grasps`` times with
  ``simulate(..., seed=seed, release=True)``: the same sampled gripper every time, ageing;
- the grasp experiment (the paper's outlook) is
  :func:`softtwin.contact.success_vs_speed` of :data:`GRASP_OBJECT` at the search speeds with
  ``grasp_samples`` and ``seed``, and the grasp drawn is the nominal gripper's at the learned
  speed.

So each number in the summary can be recomputed with one library call (see docs/reproduce.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.io import write_json_atomic
from softtwin.sim import Gripper, monte_carlo, simulate

__all__ = [
    "LOW_SPEED",
    "OUTPUT_FILES",
    "PAPER",
    "reproduce",
    "check_out_dir",
    "headline_rows",
    "format_headline",
]

#: The paper's low speed of Fig. 5b, rad/s.
LOW_SPEED = math.pi / 12

#: Files :func:`reproduce` writes, and the only files it ever touches in the output folder.
OUTPUT_FILES = (
    "hysteresis.png",
    "monte_carlo.png",
    "speed_uncertainty.png",
    "q_learning.png",
    "coordination.png",
    "softening.png",
    "grasp_success.png",
    "grasp.png",
    "summary.json",
)

#: The object of the grasp experiment: a 60 mm cylinder near what the paper's fingers can hold
#: (about 70 g with mu = 0.5), where the speed's effect on the parameter spread shows.
GRASP_OBJECT = {"kind": "cylinder", "radius": 0.03, "mass": 0.065, "mu": 0.5}

#: What the paper reports, for the headline table.
PAPER = {
    "sigma_low": "about 0.1 rad",
    "sigma_high": "about 0.05 rad",
    "learned_speed": "5pi/3 or 2pi",
    "diff_high": "below 5 deg (transient)",
    "diff_low": "above 10 deg possible",
    "softening": "not quantified (future work)",
    "grasp": "not modelled (future work)",
}

ProgressFn = Callable[[int, int], None]


def check_out_dir(out_dir: str | Path) -> Path:
    """The output folder, created if missing; refuses a path that is an existing file."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is an existing file, expected a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"--out {out}: cannot create the folder ({err.strerror})") from None
    return out


def _whole(n, name: str, low: int) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < low:
        raise ConfigError(f"{name} = {n!r}: allowed a whole number >= {low}")
    return int(n)


def reproduce(
    config: str | Path | GripperConfig = "paper",
    out_dir: str | Path = "out",
    *,
    samples: int = 2000,
    seed: int = 0,
    episodes: int = 10,
    speeds=None,
    fan_samples: int = 200,
    grasps: int = 200,
    q_samples: int = 128,
    grasp_samples: int = 200,
    progress: ProgressFn | None = None,
) -> dict:
    """Run the paper's experiments, write the figures and ``summary.json``; return the summary.

    Parameters
    ----------
    config
        Preset name, path to a .toml, or a config.
    out_dir
        Output folder (created if missing). Only the files in :data:`OUTPUT_FILES` are
        written there, each replaced atomically.
    samples
        Trials of each Monte Carlo batch of the speed sweep (and so of the spread
        distributions of the coordination figure).
    seed
        The one seed every draw derives from (see the module docstring).
    episodes
        Q-learning episodes (paper: 10).
    speeds
        Speeds of the search, rad/s; default the config's uncertainty-table speeds (paper:
        pi/3 .. 2pi). The sweep adds pi/12.
    fan_samples
        Trials with stored trajectories for the fan and band figures (at most ``samples``).
    grasps
        Repeated grasps of the softening experiment.
    q_samples
        Monte Carlo trials per Q-learning step.
    grasp_samples
        Sampled grippers per speed of the grasp-success experiment; 0 skips it (its two
        figures are then not written).
    progress
        ``progress(done, total)`` after each unit of work.
    """
    t_start = time.perf_counter()
    cfg = load_config(config)
    samples = _whole(samples, "samples", 2)
    seed = _whole(seed, "seed", 0)
    episodes = _whole(episodes, "episodes", 1)
    fan_samples = min(_whole(fan_samples, "fan_samples", 2), samples)
    grasps = _whole(grasps, "grasps", 1)
    q_samples = _whole(q_samples, "q_samples", 2)
    grasp_samples = _whole(grasp_samples, "grasp_samples", 0)
    from softtwin.envs.speed_selection import SpeedSelectionEnv

    # validates the speeds against the config, and gives the default list
    search_speeds = SpeedSelectionEnv(cfg, speeds=speeds, samples=q_samples).speeds
    if grasp_samples:  # the object must fit this config's fingers: refused before any work
        _check_grasp(cfg)
    out = check_out_dir(out_dir)  # the folder is made only once every argument is valid
    v_high = float(search_speeds.max())
    v_low = LOW_SPEED
    sweep = sorted({*map(float, search_speeds), v_low})
    grasp_units = max(1, grasps // 20)
    n_grasp = len(search_speeds) + 1 if grasp_samples else 0
    total = 2 + len(sweep) + episodes + 1 + grasp_units + n_grasp + 1
    done = [0]

    def tick(n: int = 1) -> None:
        done[0] += n
        if progress is not None:
            progress(min(done[0], total), total)

    timing: dict[str, float] = {}
    figures = {}
    from softtwin.plotting import paper as figs
    from softtwin.plotting.runs import save_figure

    # 1. hysteresis (Fig. 3): nominal finger, inflate then deflate at the high speed (and the
    #    loop at the slowest search speed too)
    t0 = time.perf_counter()
    hyst = simulate(cfg, speed=v_high, release=True, nominal=True)
    hyst_slow = simulate(cfg, speed=float(search_speeds.min()), release=True, nominal=True)
    f0 = cfg.fingers[0]
    figures["hysteresis.png"] = figs.plot_hysteresis(
        hyst, 0, f0.zeta_load, f0.zeta_unload, loops=(hyst_slow,)
    )
    hyst_summary = _hysteresis_numbers(hyst, 0, f0.zeta_load, f0.zeta_unload)
    hyst_summary["slow"] = _hysteresis_numbers(hyst_slow, 0, f0.zeta_load, f0.zeta_unload)
    timing["hysteresis"] = time.perf_counter() - t0
    tick()

    # 2. Monte Carlo fan (Fig. 4a) at the slowest search speed, and the high-speed band
    t0 = time.perf_counter()
    v_fan = float(search_speeds.min())
    fan = monte_carlo(cfg, speed=v_fan, samples=fan_samples, seed=seed, trajectories=True)
    fan_high = monte_carlo(cfg, speed=v_high, samples=fan_samples, seed=seed, trajectories=True)
    figures["monte_carlo.png"] = figs.plot_monte_carlo_fan(fan, 0)
    fan_summary = {
        "speed": v_fan,
        "samples": fan_samples,
        "seed": seed,
        "finger": 0,
        "sigma_ess": fan.sigma_ess.tolist(),
        "mean_ess": fan.mean_ess.tolist(),
        "final_theta_mean": fan.final_theta.mean(axis=0).tolist(),
        "final_theta_2sigma": (2 * fan.final_theta.std(axis=0, ddof=1)).tolist(),
    }
    timing["monte_carlo"] = time.perf_counter() - t0
    tick()

    # 3. speed and uncertainty (Fig. 4b): sigma(e_ss) per finger at every speed and pi/12
    t0 = time.perf_counter()
    batches = {}
    for v in sweep:
        batches[v] = monte_carlo(cfg, speed=v, samples=samples, seed=seed)
        tick()
    sigma = np.array([batches[v].sigma_ess for v in sweep])
    figures["speed_uncertainty.png"] = figs.plot_speed_uncertainty(
        fan_high, fan, sweep, sigma, low_speed=v_low
    )
    sweep_summary = {
        "speeds": sweep,
        "speed_labels": [figs.speed_label(v) for v in sweep],
        "samples": samples,
        "seed": seed,
        "sigma_ess": sigma.tolist(),
        "sigma_ess_mean": sigma.mean(axis=1).tolist(),
        "mean_ess": [batches[v].mean_ess.tolist() for v in sweep],
    }
    timing["speed_uncertainty"] = time.perf_counter() - t0

    # 4. Q-learning of the speed
    t0 = time.perf_counter()
    from softtwin.agents.qlearning import train_speed_selection

    q = train_speed_selection(
        cfg, episodes, seed, speeds=search_speeds, samples=q_samples, progress=lambda k, n: tick()
    )
    figures["q_learning.png"] = figs.plot_q_learning(q)
    q_summary = q.to_dict()
    q_summary.update(
        {
            "seed": seed,
            "samples_per_step": q_samples,
            "best_speed_label": figs.speed_label(q.best_speed),
        }
    )
    timing["q_learning"] = time.perf_counter() - t0

    # 5. coordination (Fig. 5): one seeded trial at each speed, and the spread distributions
    t0 = time.perf_counter()
    run_high = simulate(cfg, speed=v_high, seed=seed)
    run_low = simulate(cfg, speed=v_low, seed=seed)
    d_high = np.degrees(batches[v_high].max_spread)
    d_low = np.degrees(batches[v_low].max_spread)
    figures["coordination.png"] = figs.plot_coordination(run_high, run_low, d_high, d_low)
    coord_summary = {
        "seed": seed,
        "high": _coordination_numbers(run_high, d_high, simulate(cfg, speed=v_high, nominal=True)),
        "low": _coordination_numbers(run_low, d_low, simulate(cfg, speed=v_low, nominal=True)),
    }
    timing["coordination"] = time.perf_counter() - t0
    tick()

    # 6. softening over repeated grasps at the learned speed, one ageing gripper
    t0 = time.perf_counter()
    v_soft = q.best_speed
    gripper = Gripper(cfg)
    n_f = cfg.n_fingers
    angle = np.empty((grasps, n_f))
    ess = np.empty((grasps, n_f))
    soft = np.empty((grasps, n_f))
    for k in range(grasps):
        soft[k] = gripper.softening
        run = gripper.simulate(speed=v_soft, seed=seed, release=True)
        angle[k] = steady_state_angle(run)
        ess[k] = run.target - angle[k]
        if (k + 1) % 20 == 0:
            tick()
    tick(max(0, grasp_units - grasps // 20))
    figures["softening.png"] = figs.plot_softening(
        np.arange(1, grasps + 1), angle, ess, soft, v_soft, cfg.name
    )
    soft_summary = {
        "speed": v_soft,
        "grasps": grasps,
        "seed": seed,
        "steady_state_angle_first": angle[0].tolist(),
        "steady_state_angle_last": angle[-1].tolist(),
        "ess_first": ess[0].tolist(),
        "ess_last": ess[-1].tolist(),
        "ess_drift": (ess[-1] - ess[0]).tolist(),
        "softening_first": soft[0].tolist(),
        "softening_last": gripper.softening.tolist(),
        "cycles": gripper.cycles.tolist(),
    }
    timing["softening"] = time.perf_counter() - t0

    # 7. grasp success against speed (the paper's outlook), and one grasp drawn at its hold
    grasp_summary = None
    if grasp_samples:
        t0 = time.perf_counter()
        from softtwin.grasp import grasp_run, success_vs_speed
        from softtwin.plotting.grasp import plot_grasp, plot_success_vs_speed

        gsweep = success_vs_speed(
            cfg,
            obj=GRASP_OBJECT,
            speeds=search_speeds,
            samples=grasp_samples,
            seed=seed,
            progress=lambda k, n: tick(),
        )
        figures["grasp_success.png"] = plot_success_vs_speed(gsweep)
        grun = grasp_run(cfg, obj=GRASP_OBJECT, speed=v_soft, nominal=True)
        figures["grasp.png"] = plot_grasp(grun)
        tick()
        grasp_summary = {
            **gsweep.to_dict(),
            "drawn": {"speed": v_soft, "outcome": grun.outcome, "gripper": "nominal"},
        }
        timing["grasp"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    for name, fig in figures.items():
        save_figure(fig, out / name)
    timing["figures"] = time.perf_counter() - t0
    timing["total"] = time.perf_counter() - t_start

    summary = {
        "config": cfg.name,
        "seed": seed,
        "samples": samples,
        "episodes": episodes,
        "search_speeds": [float(v) for v in search_speeds],
        "high_speed": v_high,
        "low_speed": v_low,
        "hysteresis": hyst_summary,
        "monte_carlo": fan_summary,
        "speed_uncertainty": sweep_summary,
        "q_learning": q_summary,
        "coordination": coord_summary,
        "softening": soft_summary,
        "grasp": grasp_summary,
        "files": [f for f in OUTPUT_FILES if f in figures or f == "summary.json"],
        "timing_s": {k: round(v, 3) for k, v in timing.items()},
    }
    summary["headline"] = headline_rows(summary)
    write_json_atomic(out / "summary.json", summary)
    tick()
    return summary


def _check_grasp(cfg: GripperConfig) -> None:
    """Refuse, before any work, a config whose fingers cannot take :data:`GRASP_OBJECT`."""
    from softtwin.contact.objects import make_object
    from softtwin.contact.params import contact_arrays

    try:
        contact_arrays(cfg, make_object(GRASP_OBJECT))
    except ConfigError as err:
        raise ConfigError(
            f"grasp_samples: the grasp experiment cannot run on {cfg.name}: {err} "
            f"(grasp_samples = 0 skips it)"
        ) from None


def steady_state_angle(run) -> np.ndarray:
    """Angle per finger just before the release starts (the end of the run without one)."""
    neg = np.flatnonzero(run.motor_speed[0] < 0)
    k = int(neg[0]) if neg.size else run.t.size - 1
    return run.theta[:, k].copy()


def _hysteresis_numbers(run, finger, zeta_load, zeta_unload) -> dict:
    th, p = run.theta[finger], run.pressure[0 if run.pressure.shape[0] == 1 else finger]
    k = int(np.flatnonzero(run.motor_speed[0] < 0)[0])
    held = th[k]
    area = float(np.sum(0.5 * (th[1:] + th[:-1]) * np.diff(p)))  # closed loop: integral theta dp
    return {
        "speed": run.speed,
        "finger": finger,
        "zeta_load": zeta_load,
        "zeta_unload": zeta_unload,
        "peak_angle_loading": float(th[: k + 1].max()),
        "held_angle": float(held),
        "overshoot_loading": float(th[: k + 1].max() - held),
        "undershoot_unloading": max(0.0, float(-th[k:].min())),
        "final_angle": float(th[-1]),
        "peak_pressure_kpa": float(p.max()),
        "loop_area_rad_kpa": abs(area),
    }


def _coordination_numbers(run, spread_deg, nominal) -> dict:
    diff = np.degrees(run.theta.max(axis=0) - run.theta.min(axis=0))
    return {
        "speed": run.speed,
        "trial_max_diff_deg": float(diff.max()),
        "trial_final_diff_deg": float(diff[-1]),
        "nominal_max_diff_deg": float(np.degrees(nominal.max_spread)),
        "mc_max_diff_deg": {
            "median": float(np.median(spread_deg)),
            "p90": float(np.percentile(spread_deg, 90)),
            "max": float(spread_deg.max()),
            "fraction_below_5": float(np.mean(spread_deg < 5.0)),
            "fraction_above_10": float(np.mean(spread_deg > 10.0)),
        },
    }


def headline_rows(summary: dict) -> list[dict]:
    """The compact table of headline numbers beside the paper's."""
    from softtwin.plotting.paper import speed_label

    sw = summary["speed_uncertainty"]
    speeds = sw["speeds"]
    sig = sw["sigma_ess"]
    search = summary["search_speeds"]
    k_lo, k_hi = speeds.index(min(search)), speeds.index(max(search))
    co, q, so = summary["coordination"], summary["q_learning"], summary["softening"]
    hi, lo = co["high"], co["low"]

    def fingers(values, fmt="{:.3f}"):
        return " / ".join(fmt.format(v) for v in values)

    rows = [
        {
            "quantity": f"sigma(e_ss) at {speed_label(speeds[k_lo])} rad/s, per finger (rad)",
            "paper": PAPER["sigma_low"],
            "softtwin": fingers(sig[k_lo]),
        },
        {
            "quantity": f"sigma(e_ss) at {speed_label(speeds[k_hi])} rad/s, per finger (rad)",
            "paper": PAPER["sigma_high"],
            "softtwin": fingers(sig[k_hi]),
        },
        {
            "quantity": f"learned speed ({q['episodes']} episodes, seed {summary['seed']})",
            "paper": PAPER["learned_speed"],
            "softtwin": f"{speed_label(q['best_speed'])} rad/s",
        },
        {
            "quantity": f"max finger difference at {speed_label(hi['speed'])} rad/s (deg)",
            "paper": PAPER["diff_high"],
            "softtwin": f"trial {hi['trial_max_diff_deg']:.1f} (nominal "
            f"{hi['nominal_max_diff_deg']:.1f}); MC median "
            f"{hi['mc_max_diff_deg']['median']:.1f}, "
            f"p90 {hi['mc_max_diff_deg']['p90']:.1f}",
        },
        {
            "quantity": f"max finger difference at {speed_label(lo['speed'])} rad/s (deg)",
            "paper": PAPER["diff_low"],
            "softtwin": f"trial {lo['trial_max_diff_deg']:.1f} (nominal "
            f"{lo['nominal_max_diff_deg']:.2f}); MC p90 "
            f"{lo['mc_max_diff_deg']['p90']:.1f}, "
            f"{100 * lo['mc_max_diff_deg']['fraction_above_10']:.0f}% above 10",
        },
        {
            "quantity": f"e_ss drift over {so['grasps']} grasps at {speed_label(so['speed'])} "
            "rad/s, per finger (rad)",
            "paper": PAPER["softening"],
            "softtwin": fingers(so["ess_drift"], "{:+.3f}"),
        },
    ]
    g = summary.get("grasp")
    if g:
        obj = g["object"]
        ends = (int(np.argmin(g["speeds"])), int(np.argmax(g["speeds"])))
        rates = "; ".join(
            f"{speed_label(g['speeds'][k])}: {g['success_rate'][k]:.2f} "
            f"({g['ci_low'][k]:.2f}..{g['ci_high'][k]:.2f})"
            for k in ends
        )
        rows.append(
            {
                "quantity": f"grasp success, {1000 * obj['mass']:.0f} g cylinder of "
                f"{2000 * obj['radius']:.0f} mm, mu {obj['mu']} "
                f"({g['samples']} grippers per speed, 95% interval)",
                "paper": PAPER["grasp"],
                "softtwin": rates,
            }
        )
    return rows


def format_headline(rows: list[dict]) -> str:
    """Plain-text table of :func:`headline_rows` (also valid Markdown)."""
    head = ("quantity", "paper", "softtwin")
    widths = [max(len(h), *(len(r[h]) for r in rows)) for h in head]
    line = "| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |"
    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(r[h].ljust(w) for h, w in zip(head, widths)) + " |" for r in rows]
    return "\n".join([line, rule, *body])
