"""``softtwin reproduce``: the paper's results, with figures, from one call.

:func:`reproduce` runs seven experiments on a gripper config (the paper preset by default), one
function each, in this order:

============================= ===================== ====================================
function                      summary.json entry    figures
============================= ===================== ====================================
:func:`run_hysteresis`        ``hysteresis``        ``hysteresis.png`` (Fig. 3)
:func:`run_monte_carlo`       ``monte_carlo``       ``monte_carlo.png`` (Fig. 4a)
:func:`run_speed_uncertainty` ``speed_uncertainty`` ``speed_uncertainty.png`` (Fig. 4b)
:func:`run_q_learning`        ``q_learning``        ``q_learning.png`` (Sec. III-B)
:func:`run_coordination`      ``coordination``      ``coordination.png`` (Fig. 5)
:func:`run_softening`         ``softening``         ``softening.png``
:func:`run_grasp`             ``grasp``             ``grasp_success.png``, ``grasp.png``
============================= ===================== ====================================

Each returns an :class:`Experiment` (its numbers and its figures); :func:`reproduce` writes one
PNG per figure and ``summary.json`` into an output folder, and returns the summary.

Beside the paper's experiments, :func:`lag_and_hysteresis` (``softtwin reproduce --tiers``)
compares the paper tier's loop, viscous lag that closes as the speed falls, with the physical
tier's rate-independent hysteresis (``lag_and_hysteresis.png`` and ``lag_and_hysteresis.json``;
never part of ``summary.json``). Every
random draw derives from one ``seed``:

- every Monte Carlo batch uses ``seed`` itself (common random numbers: the same sampled
  fingers at every speed, so differences between speeds come from the speed alone);
- the two coordination trials are ``simulate(cfg, speed=v, seed=seed)``, i.e. sample 0 of
  those batches;
- the Q-learning is :func:`softtwin.agents.train_speed_selection` with ``seed``;
- the softening run is one :class:`softtwin.Gripper` grasping ``grasps`` times with
  ``simulate(..., seed=seed, release=True)``: the same sampled gripper every time, ageing;
- the grasp experiment (the paper's outlook) is :func:`softtwin.grasp.success_vs_speed` of
  :data:`GRASP_OBJECT` at the search speeds with ``grasp_samples`` and ``seed``, and the grasp
  drawn is the nominal gripper's at the learned speed.

So each number in the summary can be recomputed with one library call (see docs/reproduce.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softtwin.checks import output_folder, whole_number
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.io import write_json_atomic
from softtwin.sim import Gripper, monte_carlo, simulate

__all__ = [
    "GRASP_OBJECT",
    "LOW_SPEED",
    "OUTPUT_FILES",
    "PAPER",
    "Experiment",
    "LOOP_SPEEDS",
    "TIER_FILES",
    "format_headline",
    "headline_rows",
    "lag_and_hysteresis",
    "reproduce",
    "run_coordination",
    "run_grasp",
    "run_hysteresis",
    "run_lag_and_hysteresis",
    "run_monte_carlo",
    "run_q_learning",
    "run_softening",
    "run_speed_uncertainty",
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

#: Motor speeds of the lag-and-hysteresis loops, rad/s: the paper's fastest and slowest search
#: speeds, then quasi-static ones (each a quarter of the one before).
LOOP_SPEEDS = (2 * math.pi, math.pi / 3, math.pi / 12, math.pi / 48, math.pi / 192)

#: Files :func:`lag_and_hysteresis` writes.
TIER_FILES = ("lag_and_hysteresis.png", "lag_and_hysteresis.json")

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

#: Grasps of the softening experiment per unit of progress.
_GRASPS_PER_UNIT = 20


@dataclass
class Experiment:
    """What one experiment found: its summary numbers and its figures.

    Parameters
    ----------
    numbers : dict
        JSON-ready numbers, the experiment's entry in ``summary.json`` (angles in rad unless a
        key says deg, speeds in rad/s, pressures in kPa).
    figures : dict of str to matplotlib.figure.Figure
        Output file name (one of :data:`OUTPUT_FILES`) to its figure, not yet saved.
    results : dict, optional
        Library results a later experiment reuses (Monte Carlo batches, the Q-learning
        result), by name; not written.
    """

    numbers: dict
    figures: dict = field(default_factory=dict)
    results: dict = field(default_factory=dict, repr=False)

    def to_dict(self) -> dict:
        """Return the experiment's numbers (its ``summary.json`` entry)."""
        return self.numbers


def _done(progress: ProgressFn | None, done: int, total: int) -> None:
    if progress is not None:
        progress(done, total)


def _release_index(run) -> int:
    """Index of the first step of the release (the last step of a run without one)."""
    neg = np.flatnonzero(run.motor_speed[0] < 0)
    return int(neg[0]) if neg.size else run.t.size - 1


def run_hysteresis(
    cfg: GripperConfig, *, speeds: Sequence[float], progress: ProgressFn | None = None
) -> Experiment:
    """Fig. 3: the nominal finger 0 inflated, held and deflated at the fastest search speed.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    speeds : sequence of float
        The search speeds, rad/s: the loop is run at the fastest and, for comparison, at the
        slowest.
    progress : callable, optional
        ``progress(done, total)`` after each unit of work (one unit).

    Returns
    -------
    Experiment
        Numbers of the fast loop (peak, held and final angle in rad, overshoot, peak
        pressure in kPa, loop area in rad kPa) and of the slow one under ``slow``;
        ``hysteresis.png``.
    """
    from softtwin.plotting import paper as figs

    hyst = simulate(cfg, speed=float(np.max(speeds)), release=True, nominal=True)
    hyst_slow = simulate(cfg, speed=float(np.min(speeds)), release=True, nominal=True)
    f0 = cfg.fingers[0]
    kind = "lag" if cfg.physical is None else "hysteresis"
    figure = figs.plot_hysteresis(
        hyst, 0, f0.zeta_load, f0.zeta_unload, loops=(hyst_slow,), loop_kind=kind
    )
    numbers = _hysteresis_numbers(hyst, 0, f0.zeta_load, f0.zeta_unload)
    numbers["slow"] = _hysteresis_numbers(hyst_slow, 0, f0.zeta_load, f0.zeta_unload)
    _done(progress, 1, 1)
    return Experiment(numbers, {"hysteresis.png": figure})


def run_lag_and_hysteresis(
    lag: str | Path | GripperConfig = "paper",
    hysteresis: str | Path | GripperConfig = "pneumatic",
    *,
    speeds: Sequence[float] = LOOP_SPEEDS,
    progress: ProgressFn | None = None,
) -> Experiment:
    """The nominal finger 0 of two configs inflated, held and deflated at each speed.

    Parameters
    ----------
    lag : str, Path or GripperConfig, optional
        The config whose loop is lag only (default: the paper tier).
    hysteresis : str, Path or GripperConfig, optional
        The config with a rate-independent hysteresis element (default: the physical tier's
        ``pneumatic`` preset).
    speeds : sequence of float, optional
        Motor speeds, rad/s, each in (0, max_speed] of both configs.
    progress : callable, optional
        ``progress(done, total)`` after each run.

    Returns
    -------
    Experiment
        Numbers: the speeds (rad/s) and, per config (``lag``, ``hysteresis``), its name, the
        loop area at each speed (rad kPa, angle against pump pressure) and the angle left after
        the release (rad); ``lag_and_hysteresis.png``.
    """
    from softtwin.plotting import paper as figs

    configs = {"lag": load_config(lag), "hysteresis": load_config(hysteresis)}
    speeds = [float(v) for v in speeds]
    if not speeds:
        raise ConfigError("speeds: give at least one speed, rad/s")
    runs: dict[str, list] = {}
    numbers: dict = {"speeds": speeds}
    done, total = 0, 2 * len(speeds)
    for key, cfg in configs.items():
        runs[key] = []
        for v in speeds:
            runs[key].append(simulate(cfg, speed=v, release=True, nominal=True))
            done += 1
            _done(progress, done, total)
        numbers[key] = {
            "config": cfg.name,
            "physical": cfg.physical is not None,
            "loop_area_rad_kpa": [figs.loop_area(r.pressure[0], r.theta[0]) for r in runs[key]],
            "final_angle": [float(r.theta[0, -1]) for r in runs[key]],
        }
    figure = figs.plot_lag_and_hysteresis(runs["lag"], runs["hysteresis"])
    return Experiment(numbers, {"lag_and_hysteresis.png": figure}, {"runs": runs})


def lag_and_hysteresis(
    out: str | Path = "out",
    lag: str | Path | GripperConfig = "paper",
    hysteresis: str | Path | GripperConfig = "pneumatic",
    *,
    speeds: Sequence[float] = LOOP_SPEEDS,
    progress: ProgressFn | None = None,
) -> dict:
    """Write :func:`run_lag_and_hysteresis`'s figure and numbers into ``out``; return the numbers.

    Parameters
    ----------
    out : str or Path, optional
        Output folder (created with its parents); only :data:`TIER_FILES` are written there.
    lag : str, Path or GripperConfig, optional
        The config whose loop is lag only.
    hysteresis : str, Path or GripperConfig, optional
        The config with a rate-independent hysteresis element.
    speeds : sequence of float, optional
        Motor speeds, rad/s.
    progress : callable, optional
        ``progress(done, total)`` after each run.

    Returns
    -------
    dict
        The numbers written to ``lag_and_hysteresis.json``.
    """
    from softtwin.plotting.runs import save_figure

    exp = run_lag_and_hysteresis(lag, hysteresis, speeds=speeds, progress=progress)
    folder = _make_folder(out)
    save_figure(exp.figures["lag_and_hysteresis.png"], folder / "lag_and_hysteresis.png")
    write_json_atomic(folder / "lag_and_hysteresis.json", exp.numbers)
    return exp.numbers


def run_monte_carlo(
    cfg: GripperConfig,
    *,
    speeds: Sequence[float],
    samples: int,
    seed: int,
    progress: ProgressFn | None = None,
) -> Experiment:
    """Fig. 4a: a fan of sampled step responses at the slowest search speed.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    speeds : sequence of float
        The search speeds, rad/s: the fan is drawn at the slowest; a second batch at the
        fastest is kept for :func:`run_speed_uncertainty`.
    samples : int
        Trials of each batch (with stored trajectories).
    seed : int
        Seed of both batches.
    progress : callable, optional
        ``progress(done, total)`` after each unit of work (one unit).

    Returns
    -------
    Experiment
        sigma(e_ss) and mean e_ss per finger (rad) of these trials, finger 0's final angle,
        its mean and 2 sigma (rad); ``monte_carlo.png`` (titled with the sigma(e_ss) of these
        trials; :func:`reproduce` titles it with the speed sweep's, over ``samples``); the
        batches as ``results["fan"]`` (slowest speed) and ``results["fan_high"]`` (fastest).
    """
    from softtwin.plotting import paper as figs

    v_fan = float(np.min(speeds))
    v_high = float(np.max(speeds))
    fan = monte_carlo(cfg, speed=v_fan, samples=samples, seed=seed, trajectories=True)
    fan_high = monte_carlo(cfg, speed=v_high, samples=samples, seed=seed, trajectories=True)
    figure = figs.plot_monte_carlo_fan(fan, 0)
    numbers = {
        "speed": v_fan,
        "samples": samples,
        "seed": seed,
        "finger": 0,
        "sigma_ess": fan.sigma_ess.tolist(),
        "mean_ess": fan.mean_ess.tolist(),
        "final_theta_mean": fan.final_theta.mean(axis=0).tolist(),
        "final_theta_2sigma": (2 * fan.final_theta.std(axis=0, ddof=1)).tolist(),
    }
    _done(progress, 1, 1)
    return Experiment(numbers, {"monte_carlo.png": figure}, {"fan": fan, "fan_high": fan_high})


def run_speed_uncertainty(
    cfg: GripperConfig,
    *,
    speeds: Sequence[float],
    samples: int,
    seed: int,
    fan,
    fan_high,
    low_speed: float = LOW_SPEED,
    progress: ProgressFn | None = None,
) -> Experiment:
    """Fig. 4b: sigma(e_ss) per finger against speed, the search speeds and ``low_speed``.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    speeds : sequence of float
        The search speeds, rad/s.
    samples : int
        Trials of the Monte Carlo batch at each speed.
    seed : int
        Seed of every batch (common random numbers).
    fan, fan_high : MonteCarloResult
        Batches with trajectories at the slowest and the fastest search speed
        (:func:`run_monte_carlo`), drawn as the responses beside the curve.
    low_speed : float, optional
        The paper's low speed added to the sweep, rad/s.
    progress : callable, optional
        ``progress(done, total)`` after each speed's batch.

    Returns
    -------
    Experiment
        The sweep's speeds (rad/s, increasing) and their labels, sigma(e_ss) and mean e_ss
        per speed and finger (rad); ``speed_uncertainty.png``; the batches by speed as
        ``results["batches"]``.
    """
    from softtwin.plotting import paper as figs
    from softtwin.plotting.style import speed_label

    sweep = sorted({*map(float, speeds), low_speed})
    batches = {}
    for k, v in enumerate(sweep):
        batches[v] = monte_carlo(cfg, speed=v, samples=samples, seed=seed)
        _done(progress, k + 1, len(sweep))
    sigma = np.array([batches[v].sigma_ess for v in sweep])
    figure = figs.plot_speed_uncertainty(fan_high, fan, sweep, sigma, low_speed=low_speed)
    numbers = {
        "speeds": sweep,
        "speed_labels": [speed_label(v) for v in sweep],
        "samples": samples,
        "seed": seed,
        "sigma_ess": sigma.tolist(),
        "sigma_ess_mean": sigma.mean(axis=1).tolist(),
        "mean_ess": [batches[v].mean_ess.tolist() for v in sweep],
    }
    return Experiment(numbers, {"speed_uncertainty.png": figure}, {"batches": batches})


def run_q_learning(
    cfg: GripperConfig,
    *,
    speeds: Sequence[float],
    episodes: int,
    seed: int,
    samples: int,
    progress: ProgressFn | None = None,
) -> Experiment:
    """The Q-learning of the speed of least uncertainty (paper Sec. III-B).

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    speeds : sequence of float
        The speeds of the actions, rad/s.
    episodes : int
        Q-learning episodes.
    seed : int
        Seed of the environment and the exploration.
    samples : int
        Monte Carlo trials per step.
    progress : callable, optional
        ``progress(done, total)`` after each episode.

    Returns
    -------
    Experiment
        The result's :meth:`~softtwin.agents.qlearning.QLearningResult.to_dict` (learned
        speed in rad/s, Q-table, visits, rewards per episode) with the seed, the samples per
        step and the learned speed's label; ``q_learning.png``; the result as
        ``results["q"]``.
    """
    from softtwin.agents.qlearning import train_speed_selection
    from softtwin.plotting import paper as figs
    from softtwin.plotting.style import speed_label

    q = train_speed_selection(
        cfg, episodes, seed, speeds=speeds, samples=samples, progress=progress
    )
    figure = figs.plot_q_learning(q)
    numbers = q.to_dict()
    numbers.update(
        {
            "seed": seed,
            "samples_per_step": samples,
            "best_speed_label": speed_label(q.best_speed),
        }
    )
    return Experiment(numbers, {"q_learning.png": figure}, {"q": q})


def run_coordination(
    cfg: GripperConfig,
    *,
    high_speed: float,
    low_speed: float,
    seed: int,
    spread_high: np.ndarray,
    spread_low: np.ndarray,
    progress: ProgressFn | None = None,
) -> Experiment:
    """Fig. 5: one seeded trial at a high and a low speed, and the Monte Carlo spread.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    high_speed, low_speed : float
        The two speeds, rad/s.
    seed : int
        Seed of the two trials (sample 0 of the Monte Carlo batches of that seed).
    spread_high, spread_low : ndarray
        The largest finger difference of each Monte Carlo trial at the two speeds, rad
        (``MonteCarloResult.max_spread``).
    progress : callable, optional
        ``progress(done, total)`` after each unit of work (one unit).

    Returns
    -------
    Experiment
        Per speed, under ``high`` and ``low``: the trial's largest and final finger
        difference, the nominal twin's largest, and the Monte Carlo median, 90th percentile,
        largest, fraction below 5 and above 10 (all in deg); ``coordination.png``.
    """
    from softtwin.plotting import paper as figs

    run_high = simulate(cfg, speed=high_speed, seed=seed)
    run_low = simulate(cfg, speed=low_speed, seed=seed)
    d_high = np.degrees(spread_high)
    d_low = np.degrees(spread_low)
    figure = figs.plot_coordination(run_high, run_low, d_high, d_low)
    nominal_high = simulate(cfg, speed=high_speed, nominal=True)
    nominal_low = simulate(cfg, speed=low_speed, nominal=True)
    numbers = {
        "seed": seed,
        "high": _coordination_numbers(run_high, d_high, nominal_high),
        "low": _coordination_numbers(run_low, d_low, nominal_low),
    }
    _done(progress, 1, 1)
    return Experiment(numbers, {"coordination.png": figure})


def run_softening(
    cfg: GripperConfig,
    *,
    speed: float,
    grasps: int,
    seed: int,
    progress: ProgressFn | None = None,
) -> Experiment:
    """Softening over repeated grasps of one ageing gripper.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper.
    speed : float
        Motor speed of every grasp, rad/s (the learned speed in :func:`reproduce`).
    grasps : int
        Grasp-release cycles.
    seed : int
        Seed of the gripper's parameter draw, the same at every grasp.
    progress : callable, optional
        ``progress(done, total)`` after every 20 grasps, and at the end.

    Returns
    -------
    Experiment
        The steady-state angle (rad, read just before the release), e_ss (rad) and the
        softening factor of the first and the last grasp per finger, the drift of e_ss and
        the cycles done; ``softening.png``.
    """
    from softtwin.plotting import paper as figs

    units = max(1, grasps // _GRASPS_PER_UNIT)
    gripper = Gripper(cfg)
    n_f = cfg.n_fingers
    angle = np.empty((grasps, n_f))
    ess = np.empty((grasps, n_f))
    soft = np.empty((grasps, n_f))
    for k in range(grasps):
        soft[k] = gripper.softening
        run = gripper.simulate(speed=speed, seed=seed, release=True)
        angle[k] = run.theta[:, _release_index(run)]
        ess[k] = run.target - angle[k]
        if (k + 1) % _GRASPS_PER_UNIT == 0:
            _done(progress, (k + 1) // _GRASPS_PER_UNIT, units)
    _done(progress, units, units)
    figure = figs.plot_softening_over_grasps(
        np.arange(1, grasps + 1), angle, ess, soft, speed, cfg.name
    )
    numbers = {
        "speed": speed,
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
    return Experiment(numbers, {"softening.png": figure})


def run_grasp(
    cfg: GripperConfig,
    *,
    speeds: Sequence[float],
    drawn_speed: float,
    samples: int,
    seed: int,
    progress: ProgressFn | None = None,
) -> Experiment:
    """Grasp success of :data:`GRASP_OBJECT` against speed (the paper's outlook), and one grasp.

    Parameters
    ----------
    cfg : GripperConfig
        The gripper; :data:`GRASP_OBJECT` must fit between its fingers.
    speeds : sequence of float
        The closing speeds, rad/s.
    drawn_speed : float
        Speed of the nominal gripper's grasp that is drawn, rad/s (the learned speed in
        :func:`reproduce`).
    samples : int
        Sampled grippers per speed.
    seed : int
        Seed of the grippers' draws (the same grippers at every speed).
    progress : callable, optional
        ``progress(done, total)`` after each speed, and after the drawn grasp.

    Returns
    -------
    Experiment
        The sweep's :meth:`~softtwin.grasp.SuccessSweep.to_dict` (success rate with its
        Wilson 95% interval and failure counts per speed) and the drawn grasp's outcome
        under ``drawn``; ``grasp_success.png`` and ``grasp.png``.
    """
    from softtwin.grasp import grasp_run, success_vs_speed
    from softtwin.plotting.grasp import plot_grasp, plot_success_vs_speed

    total = len(speeds) + 1
    gsweep = success_vs_speed(
        cfg,
        obj=GRASP_OBJECT,
        speeds=speeds,
        samples=samples,
        seed=seed,
        progress=None if progress is None else lambda k, n: progress(k, total),
    )
    figures = {"grasp_success.png": plot_success_vs_speed(gsweep)}
    grun = grasp_run(cfg, obj=GRASP_OBJECT, speed=drawn_speed, nominal=True)
    figures["grasp.png"] = plot_grasp(grun)
    _done(progress, total, total)
    numbers = {
        **gsweep.to_dict(),
        "drawn": {"speed": drawn_speed, "outcome": grun.outcome, "gripper": "nominal"},
    }
    return Experiment(numbers, figures)


class _Progress:
    """One ``progress(done, total)`` over experiments that each count their own units."""

    def __init__(self, total: int, progress: ProgressFn | None):
        self.total = total
        self.progress = progress
        self.start = 0

    def part(self, units: int) -> ProgressFn:
        """The progress callback of the next experiment, which has ``units`` units of work."""
        start = self.start
        self.start += units

        def report(done: int, _total: int) -> None:
            if self.progress is not None:
                self.progress(min(start + done, self.total), self.total)

        return report


def _make_folder(out: str | Path) -> Path:
    """The output folder, created (with its parents) if missing; refuses an existing file."""
    out = Path(out)
    if out.exists():
        output_folder(out, "out")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"out {out}: cannot create the folder ({err.strerror})") from None
    return out


def reproduce(
    config: str | Path | GripperConfig = "paper",
    out: str | Path = "out",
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
    config : str, Path or GripperConfig, optional
        Preset name, path to a .toml, or a config.
    out : str or Path, optional
        Output folder (created, with its parents, if missing). Only the files in
        :data:`OUTPUT_FILES` are written there, each replaced atomically, and only once every
        argument is valid.
    samples : int, optional
        Trials of each Monte Carlo batch of the speed sweep (and so of the spread
        distributions of the coordination figure), at least 2.
    seed : int, optional
        The one seed every draw derives from (see the module docstring), at least 0.
    episodes : int, optional
        Q-learning episodes (paper: 10), at least 1.
    speeds : sequence of float, optional
        Speeds of the search, rad/s; default the config's uncertainty-table speeds (paper:
        pi/3 .. 2pi). The sweep adds :data:`LOW_SPEED`.
    fan_samples : int, optional
        Trials with stored trajectories for the fan and band figures (at least 2, at most
        ``samples``).
    grasps : int, optional
        Repeated grasps of the softening experiment, at least 1.
    q_samples : int, optional
        Monte Carlo trials per Q-learning step, at least 2.
    grasp_samples : int, optional
        Sampled grippers per speed of the grasp-success experiment; 0 skips it (its two
        figures are then not written).
    progress : callable, optional
        ``progress(done, total)`` after each unit of work.

    Returns
    -------
    dict
        The summary written to ``summary.json``: the arguments, one entry per experiment
        (:class:`Experiment` numbers; ``grasp`` None when skipped), the files written, the
        wall time of each experiment (``timing_s``, s) and the headline table
        (:func:`headline_rows`).

    Raises
    ------
    ConfigError
        If an argument is not allowed, the grasp object does not fit this config's fingers
        (unless ``grasp_samples`` is 0), or ``out`` is a file or cannot be created; nothing
        is written then.
    """
    t_start = time.perf_counter()
    cfg = load_config(config)
    samples = whole_number(samples, "samples", low=2)
    seed = whole_number(seed, "seed", low=0)
    episodes = whole_number(episodes, "episodes", low=1)
    fan_samples = min(whole_number(fan_samples, "fan_samples", low=2), samples)
    grasps = whole_number(grasps, "grasps", low=1)
    q_samples = whole_number(q_samples, "q_samples", low=2)
    grasp_samples = whole_number(grasp_samples, "grasp_samples", low=0)
    from softtwin.envs.speed_selection import SpeedSelectionEnv

    # validates the speeds against the config, and gives the default list
    search_speeds = SpeedSelectionEnv(cfg, speeds=speeds, samples=q_samples).speeds
    if grasp_samples:  # the object must fit this config's fingers: refused before any work
        _check_grasp(cfg)
    out = _make_folder(out)
    v_high = float(search_speeds.max())
    v_low = LOW_SPEED
    n_sweep = len({*map(float, search_speeds), v_low})
    soft_units = max(1, grasps // _GRASPS_PER_UNIT)
    n_grasp = len(search_speeds) + 1 if grasp_samples else 0
    ticks = _Progress(2 + n_sweep + episodes + 1 + soft_units + n_grasp + 1, progress)
    timing: dict[str, float] = {}

    def timed(key: str, experiment: Callable[..., Experiment], units: int, **kw) -> Experiment:
        t0 = time.perf_counter()
        result = experiment(cfg, progress=ticks.part(units), **kw)
        timing[key] = time.perf_counter() - t0
        return result

    hyst = timed("hysteresis", run_hysteresis, 1, speeds=search_speeds)
    fan = timed(
        "monte_carlo", run_monte_carlo, 1, speeds=search_speeds, samples=fan_samples, seed=seed
    )
    sweep = timed(
        "speed_uncertainty",
        run_speed_uncertainty,
        n_sweep,
        speeds=search_speeds,
        samples=samples,
        seed=seed,
        fan=fan.results["fan"],
        fan_high=fan.results["fan_high"],
        low_speed=v_low,
    )
    q = timed(
        "q_learning",
        run_q_learning,
        episodes,
        speeds=search_speeds,
        episodes=episodes,
        seed=seed,
        samples=q_samples,
    )
    batches = sweep.results["batches"]
    from softtwin.plotting import paper as figs

    # The fan's first trials are the sweep batch's (same seed); its title gives sigma(e_ss) of
    # the whole batch, the number the headline reports, not the noisier one of the drawn trials.
    fan.figures["monte_carlo.png"] = figs.plot_monte_carlo_fan(
        fan.results["fan"], 0, sigma_batch=batches[fan.numbers["speed"]]
    )
    coord = timed(
        "coordination",
        run_coordination,
        1,
        high_speed=v_high,
        low_speed=v_low,
        seed=seed,
        spread_high=batches[v_high].max_spread,
        spread_low=batches[v_low].max_spread,
    )
    learned = q.results["q"].best_speed
    soft = timed("softening", run_softening, soft_units, speed=learned, grasps=grasps, seed=seed)
    experiments = [hyst, fan, sweep, q, coord, soft]
    grasp = None
    if grasp_samples:
        grasp = timed(
            "grasp",
            run_grasp,
            n_grasp,
            speeds=search_speeds,
            drawn_speed=learned,
            samples=grasp_samples,
            seed=seed,
        )
        experiments.append(grasp)

    from softtwin.plotting.runs import save_figure

    t0 = time.perf_counter()
    figures = {name: fig for e in experiments for name, fig in e.figures.items()}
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
        "hysteresis": hyst.numbers,
        "monte_carlo": fan.numbers,
        "speed_uncertainty": sweep.numbers,
        "q_learning": q.numbers,
        "coordination": coord.numbers,
        "softening": soft.numbers,
        "grasp": None if grasp is None else grasp.numbers,
        "files": [f for f in OUTPUT_FILES if f in figures or f == "summary.json"],
        "timing_s": {k: round(v, 3) for k, v in timing.items()},
    }
    summary["headline"] = headline_rows(summary)
    write_json_atomic(out / "summary.json", summary)
    ticks.part(1)(1, 1)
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
    """Return the compact table of headline numbers beside the paper's.

    Parameters
    ----------
    summary : dict
        The summary of :func:`reproduce` (without its ``headline``).

    Returns
    -------
    list of dict
        Rows with the keys ``quantity``, ``paper`` and ``softtwin``, all text.
    """
    from softtwin.plotting.style import speed_label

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
    """Return the rows of :func:`headline_rows` as a plain-text table (also valid Markdown).

    Parameters
    ----------
    rows : list of dict
        The rows, each with ``quantity``, ``paper`` and ``softtwin``.

    Returns
    -------
    str
    """
    head = ("quantity", "paper", "softtwin")
    widths = [max(len(h), *(len(r[h]) for r in rows)) for h in head]
    line = "| " + " | ".join(h.ljust(w) for h, w in zip(head, widths)) + " |"
    rule = "|" + "|".join("-" * (w + 2) for w in widths) + "|"
    body = ["| " + " | ".join(r[h].ljust(w) for h, w in zip(head, widths)) + " |" for r in rows]
    return "\n".join([line, rule, *body])
