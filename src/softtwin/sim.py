"""Simulation API: a gripper instance, single runs and Monte Carlo batches, and their results.

Shape convention (as python-control's time responses): fingers or pumps first, time last;
Monte Carlo arrays are (samples, fingers).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.engine.rollout import GripperState, advance
from softtwin.model.command import check_speed, plan_grasp, profile_inputs
from softtwin.model.params import GripperArrays
from softtwin.model.softening import softening_factor
from softtwin.model.transfer import final_angle_linear, transfer_coefficients
from softtwin.model.uncertainty import sampled_parameters, standard_draws

__all__ = [
    "Gripper",
    "RunResult",
    "MonteCarloResult",
    "simulate",
    "monte_carlo",
    "transfer_function",
]

ProgressFn = Callable[[int, int], None]


class Gripper:
    """One physical gripper: its config and the softening it has accumulated.

    The count of completed load-unload cycles is state of the instance: every
    :meth:`simulate` adds the cycles its fingers complete, and it persists until :meth:`reset`.
    :meth:`monte_carlo` evaluates hypothetical trials on the gripper as it is and does not age it.
    """

    def __init__(self, config: str | GripperConfig):
        self.config = load_config(config)
        self.arrays = GripperArrays.from_config(self.config)
        self.reset()

    def reset(self) -> None:
        """A fresh gripper: no cycles, full stiffness."""
        self._cycles = np.zeros(self.arrays.n_fingers, dtype=np.int64)
        self._n_eff = np.zeros(self.arrays.n_fingers)

    @property
    def cycles(self) -> np.ndarray:
        """Completed load-unload cycles per finger (int, copy)."""
        return self._cycles.copy()

    @property
    def effective_cycles(self) -> np.ndarray:
        """Cycles that count towards softening per finger (lower than ``cycles`` after rests)."""
        return self._n_eff.copy()

    @property
    def softening(self) -> np.ndarray:
        """Stiffness factor s(N) per finger, in (1 - d_inf, 1]."""
        return softening_factor(self._n_eff, self.arrays.d_inf, self.arrays.n_c)

    def _state(self, n: int) -> GripperState:
        return GripperState.initial(n, self.arrays, n_eff=self._n_eff, cycles=self._cycles)

    def simulate(
        self,
        *,
        target=None,
        speed: float | None = None,
        duration: float | None = None,
        dt: float | None = None,
        seed=None,
        nominal: bool = False,
        motor_speed=None,
        release: bool = False,
        backend: str = "numba",
    ) -> RunResult:
        """Run one trial and age the gripper by the cycles it completes.

        Parameters
        ----------
        target
            Grasp target angle, rad: one value or one per finger. Default: the config's.
        speed
            Motor speed of the grasp command, rad/s, in (0, max_speed]. Required unless
            ``motor_speed`` is given.
        duration
            Simulated time, s. Default: until settled (after the release too, with ``release``).
        dt
            Output step, s. Default: the config's.
        seed
            Seed of the trial's parameter draws (an int or a SeedSequence): the trial is sample
            0 of :func:`monte_carlo` with that seed. None draws fresh entropy, as numpy does.
        nominal
            Run the nominal twin (every parameter at its nominal value) instead of a sampled
            trial; ``seed`` must then be None.
        motor_speed
            Instead of a grasp command, a motor-speed profile (pumps, steps) in rad/s held over
            each step of ``dt`` (zero-order hold).
        release
            After the grasp has settled, run the motor back to zero travel at ``-speed``.
        backend
            "numba" (compiled kernel) or "numpy" (reference implementation).
        """
        cfg, a = self.config, self.arrays
        dt = _check_dt(cfg.dt if dt is None else dt)
        if motor_speed is not None:
            if target is not None or speed is not None or release:
                raise ConfigError("motor_speed: give either a profile or target/speed, not both")
            w, goal = profile_inputs(a, motor_speed)
            tgt, spd = None, None
        else:
            if speed is None:
                raise ConfigError("speed: required (rad/s) unless motor_speed is given")
            plan = plan_grasp(
                a,
                cfg.default_target if target is None else target,
                speed,
                dt,
                duration,
                release,
                self.softening,
            )
            w, goal, tgt, spd = plan.w_cmd, plan.goal, plan.target, plan.speed
        seed = _resolve_seed(seed, nominal)
        xi = _draws(seed, 0, 1, a.n_fingers)
        state = self._state(1)
        th, p, ws, spread = advance(
            a, xi, state, w[None], goal[None], dt, cfg.substeps, record=True, backend=backend
        )
        self._cycles = state.cycles[0].copy()
        self._n_eff = state.n_eff[0].copy()
        n_t = w.shape[1]
        t = dt * np.arange(n_t + 1)
        theta = np.concatenate([th[0], state.theta[0][:, None]], axis=1)
        pressure = np.concatenate([p[0], state.pressure[0][:, None]], axis=1)
        motor = np.concatenate([ws[0], ws[0][:, -1:]], axis=1)
        return RunResult(
            t=t,
            theta=theta,
            pressure=pressure,
            motor_speed=motor,
            target=tgt,
            speed=spd,
            seed=seed,
            cycles=self.cycles,
            softening=self.softening,
            max_spread=float(max(spread[0], state.spread[0])),
            config_name=cfg.name,
        )

    def monte_carlo(
        self,
        *,
        target=None,
        speed: float | None = None,
        samples: int = 1000,
        seed=None,
        nominal: bool = False,
        duration: float | None = None,
        dt: float | None = None,
        trajectories: bool = False,
        chunk_size: int = 65536,
        progress: ProgressFn | None = None,
        backend: str = "numba",
    ) -> MonteCarloResult:
        """Run ``samples`` sampled trials of a grasp command (paper Sec. II-C).

        Memory is O(samples) unless ``trajectories`` is set. Sample k's draws depend only on
        ``seed`` and k, not on ``samples``, ``chunk_size`` or the thread count. The gripper is
        not aged. ``progress(done, total)`` is called after each chunk.
        """
        cfg, a = self.config, self.arrays
        seed = _resolve_seed(seed, nominal)
        if speed is None:
            raise ConfigError("speed: required (rad/s)")
        samples = _check_count(samples, "samples")
        chunk_size = _check_count(chunk_size, "chunk_size")
        dt = _check_dt(cfg.dt if dt is None else dt)
        speed = check_speed(a, float(speed))
        plan = plan_grasp(
            a,
            cfg.default_target if target is None else target,
            speed,
            dt,
            duration,
            False,
            self.softening,
        )
        n_f = a.n_fingers
        final = np.empty((samples, n_f))
        spread = np.zeros(samples)
        xi_all = np.empty((samples, n_f, 2))
        traj = np.empty((samples, n_f, plan.w_cmd.shape[1] + 1)) if trajectories else None
        for lo in range(0, samples, chunk_size):
            hi = min(samples, lo + chunk_size)
            xi = _draws(seed, lo, hi, n_f)
            state = self._state(hi - lo)
            th, _, _, _ = advance(
                a,
                xi,
                state,
                plan.w_cmd[None],
                plan.goal[None],
                dt,
                cfg.substeps,
                record=trajectories,
                max_spread=spread[lo:hi],
                backend=backend,
            )
            np.maximum(spread[lo:hi], state.spread, out=spread[lo:hi])
            final[lo:hi] = state.theta
            xi_all[lo:hi] = xi
            if traj is not None:
                traj[lo:hi, :, :-1] = th
                traj[lo:hi, :, -1] = state.theta
            if progress is not None:
                progress(hi, samples)
        zl, zu, wn = sampled_parameters(a, xi_all, speed)
        fvt = None
        if a.is_linear and np.all(a.inv_tau_leak == 0):
            p_final = (a.B * plan.travel)[a.pump_of]
            fvt = plan.target - final_angle_linear(a, p_final, wn, self.softening)
        return MonteCarloResult(
            target=plan.target,
            speed=speed,
            samples=samples,
            seed=seed,
            final_theta=final,
            steady_state_error=plan.target - final,
            steady_state_error_fvt=fvt,
            max_spread=spread,
            zeta_load=zl,
            zeta_unload=zu,
            wn=wn,
            duration=plan.w_cmd.shape[1] * dt,
            dt=dt,
            trajectories=traj,
            config_name=cfg.name,
        )


@dataclass
class RunResult:
    """One simulated run. Arrays are (fingers or pumps, n_steps); ``t`` is (n_steps,) in s.

    ``motor_speed[:, k]`` is the mean motor speed over [t_k, t_k+1) (zero-order hold; the last
    column repeats the one before).
    """

    t: np.ndarray
    theta: np.ndarray  # rad
    pressure: np.ndarray  # kPa
    motor_speed: np.ndarray  # rad/s
    target: np.ndarray | None
    speed: float | None
    seed: object
    cycles: np.ndarray
    softening: np.ndarray
    max_spread: float  # rad
    config_name: str = ""

    @property
    def steady_state_error(self) -> np.ndarray | None:
        """target - final angle per finger, rad (None for a speed profile)."""
        return None if self.target is None else self.target - self.theta[:, -1]

    def plot(self, ax=None):
        """Angles (deg) and motor command against time; returns the figure."""
        from softtwin.plotting.runs import plot_run

        return plot_run(self, ax=ax)

    def to_dict(self) -> dict:
        return {
            "config": self.config_name,
            "t": self.t.tolist(),
            "theta": self.theta.tolist(),
            "pressure": self.pressure.tolist(),
            "motor_speed": self.motor_speed.tolist(),
            "target": None if self.target is None else self.target.tolist(),
            "speed": self.speed,
            "cycles": self.cycles.tolist(),
            "max_spread": self.max_spread,
        }


@dataclass
class MonteCarloResult:
    """Summaries of a Monte Carlo batch; arrays (samples, fingers) unless noted."""

    target: np.ndarray  # (fingers,) rad
    speed: float  # rad/s
    samples: int
    seed: object
    final_theta: np.ndarray  # rad, at the end of the settling window
    steady_state_error: np.ndarray  # rad, target - final_theta
    steady_state_error_fvt: np.ndarray | None  # rad, final value theorem (linear, no leak)
    max_spread: np.ndarray  # (samples,) rad, max over time of max_i theta_i - min_i theta_i
    zeta_load: np.ndarray  # sampled
    zeta_unload: np.ndarray  # sampled
    wn: np.ndarray  # sampled, rad/s
    duration: float  # s
    dt: float  # s
    trajectories: np.ndarray | None = None  # (samples, fingers, n_steps) rad, when asked for
    config_name: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def sigma_ess(self) -> np.ndarray:
        """Standard deviation of the steady-state error per finger (ddof=1), rad."""
        return self.steady_state_error.std(axis=0, ddof=1)

    @property
    def mean_ess(self) -> np.ndarray:
        """Mean steady-state error per finger, rad."""
        return self.steady_state_error.mean(axis=0)

    def spread_deg(self) -> dict[str, float]:
        """Median, 90th percentile and max of the max finger spread, degrees."""
        d = np.degrees(self.max_spread)
        return {
            "median": float(np.median(d)),
            "p90": float(np.percentile(d, 90)),
            "max": float(d.max()),
        }

    def summary(self) -> dict:
        """The headline numbers, JSON-ready."""
        return {
            "config": self.config_name,
            "speed": self.speed,
            "target": self.target.tolist(),
            "samples": self.samples,
            "seed": self.seed if isinstance(self.seed, (int, type(None))) else str(self.seed),
            "sigma_ess": self.sigma_ess.tolist(),
            "mean_ess": self.mean_ess.tolist(),
            "spread_deg": self.spread_deg(),
            "duration": self.duration,
            "dt": self.dt,
        }


def _resolve_seed(seed, nominal: bool):
    """The seed the draws come from: None for the nominal twin; for ``seed=None`` a fresh
    SeedSequence, made once so that every chunk shares it and the result can be rerun."""
    if not isinstance(nominal, bool):
        raise ConfigError(f"nominal = {nominal!r}: allowed True or False")
    if nominal:
        if seed is not None:
            raise ConfigError(f"seed = {seed!r}: the nominal twin draws nothing; give no seed")
        return None
    return np.random.SeedSequence() if seed is None else seed


def _draws(seed, lo: int, hi: int, n_f: int) -> np.ndarray:
    """Standard normal draws of samples lo..hi-1, or zeros for the nominal twin (seed None)."""
    if seed is None:
        return np.zeros((hi - lo, n_f, 2))
    return standard_draws(seed, lo, hi, n_f)


def _check_dt(dt) -> float:
    if not np.isfinite(dt) or dt <= 0 or dt > 0.1:
        raise ConfigError(f"dt = {dt}: allowed 0 < dt <= 0.1 s")
    return float(dt)


def _check_count(n, name: str) -> int:
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ConfigError(f"{name} = {n!r}: allowed a whole number >= 1")
    return int(n)


def _gripper(cfg) -> Gripper:
    return cfg if isinstance(cfg, Gripper) else Gripper(cfg)


def simulate(cfg, **kwargs) -> RunResult:
    """Run one trial; ``cfg`` is a preset name, a path, a config or a :class:`Gripper`.

    A config gives a fresh gripper each call; pass a :class:`Gripper` to let softening
    accumulate across runs. See :meth:`Gripper.simulate` for the arguments.
    """
    return _gripper(cfg).simulate(**kwargs)


def monte_carlo(cfg, **kwargs) -> MonteCarloResult:
    """Monte Carlo batch of a grasp command; see :meth:`Gripper.monte_carlo`."""
    return _gripper(cfg).monte_carlo(**kwargs)


def transfer_function(cfg, *, finger: int = 0, direction: str = "load"):
    """(num, den) of theta_i(s) / Omega(s) for the nominal finger (paper eq. 7).

    Descending powers of s with den[0] == 1; ``direction`` "load" (zeta_load, the default) or
    "unload".
    """
    a = cfg.arrays if isinstance(cfg, Gripper) else GripperArrays.from_config(load_config(cfg))
    if not isinstance(finger, (int, np.integer)) or not 0 <= finger < a.n_fingers:
        raise ConfigError(f"finger = {finger!r}: allowed 0..{a.n_fingers - 1}")
    if direction not in ("load", "unload"):
        raise ConfigError(f"direction = {direction!r}: allowed 'load' or 'unload'")
    zeta = a.zeta_load[finger] if direction == "load" else a.zeta_unload[finger]
    return transfer_coefficients(a, finger, zeta, a.wn_nom[finger])
