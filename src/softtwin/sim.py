"""Simulation API: a gripper instance, single runs and Monte Carlo batches, and their results.

Shape convention (as python-control's time responses): fingers or pumps first, time last;
Monte Carlo arrays are (samples, fingers). Every result has ``.plot(ax=None)``, returning the
figure, and ``.to_dict()``, JSON-ready.

Seeds: ``seed=None`` draws fresh entropy (as numpy does) and the result keeps the
:class:`numpy.random.SeedSequence` it drew, so the run can be repeated; ``nominal=True`` asks
for the nominal twin, every parameter at its nominal value.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from softtwin.checks import whole_number, work_budget
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.engine.rollout import INTEGRATORS, GripperState, advance
from softtwin.model.command import check_speed, plan_grasp, profile_inputs
from softtwin.model.params import GripperArrays
from softtwin.model.sensors import STREAM_SENSORS, sense_angle, sense_pressure, sensor_rng
from softtwin.model.softening import softening_factor
from softtwin.model.source import regulator_commands, regulator_pumps, source_arrays
from softtwin.model.transfer import final_angle_linear, transfer_coefficients
from softtwin.model.uncertainty import sampled_parameters, sigma_at, standard_draws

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

    Parameters
    ----------
    config : str or GripperConfig
        A preset name, a path to a TOML file or a validated config.

    Attributes
    ----------
    config : GripperConfig
        The validated config.
    arrays : GripperArrays
        Its parameters as flat arrays (:class:`softtwin.model.params.GripperArrays`).

    Examples
    --------
    >>> g = Gripper("paper")
    >>> run = g.simulate(target=1.0, speed=6.283185307179586, nominal=True)
    >>> bool(g.cycles.sum() == 0)
    True
    """

    def __init__(self, config: str | GripperConfig):
        self.config = load_config(config)
        self.arrays = GripperArrays.from_config(self.config)
        # regulator pumps run through the kernel as loss-free, strokeless syringes
        self._kernel_arrays = source_arrays(self.arrays, regulator_pumps(self.config.pumps))
        self.reset()

    def reset(self) -> None:
        """A fresh gripper: no cycles, full stiffness."""
        self._cycles = np.zeros(self.arrays.n_fingers, dtype=np.int64)
        self._n_eff = np.zeros(self.arrays.n_fingers)
        self._phys_memory = None  # the physical tier's strain memory and cyclic softening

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
            ``motor_speed`` is given. A regulator pump's set point ramps at B * speed kPa/s
            (docs/model.md, "Pressure sources and sensors").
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

        Returns
        -------
        RunResult
            Angles, pressures and motor speeds over time, fingers or pumps first, and what the
            sensors report (``theta_measured``, ``pressure_measured``).

        Raises
        ------
        ConfigError
            If an argument is out of range or the combination is not allowed.
        """
        if self.config.physical is not None:
            return _physical_simulate(
                self, target, speed, duration, dt, seed, nominal, motor_speed, release, backend
            )
        cfg, a = self.config, self._kernel_arrays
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
        n_rec = (a.n_fingers + 2 * a.n_pumps) * w.shape[1]
        work_budget(
            "duration" if duration is not None or motor_speed is not None else "speed",
            steps=w.shape[1],
            fingers=a.n_fingers,
            stored_bytes=16.0 * n_rec,
        )
        seed = _resolve_seed(seed, nominal)
        xi = _draws(seed, 0, 1, a.n_fingers)
        state = self._state(1)
        w, goal, setpoint = regulator_commands(a, cfg.pumps, w, goal, dt)
        gain = _gain_draws(seed, 0, 1, cfg)
        ka, w_in, goal_in = _with_gain(a, w, goal, gain, spd, setpoint is not None)
        th, p, ws, spread = advance(
            ka, xi, state, w_in, goal_in, dt, cfg.substeps, record=True, backend=backend
        )
        _finite_result(theta=th, pressure=p, final=state.theta)
        self._cycles = state.cycles[0].copy()
        self._n_eff = state.n_eff[0].copy()
        n_t = w.shape[1]
        t = dt * np.arange(n_t + 1)
        theta = np.concatenate([th[0], state.theta[0][:, None]], axis=1)
        pressure = np.concatenate([p[0], state.pressure[0][:, None]], axis=1)
        motor = np.concatenate([ws[0], ws[0][:, -1:]], axis=1)
        if gain is not None:  # the draw scaled the pressure the fingers feel, not the pump's
            pressure = pressure / gain[0][:, None]
            motor = motor / gain[0][:, None]
        sensors = cfg.sensors
        rng = sensor_rng(seed)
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
            setpoint=setpoint,
            theta_measured=sense_angle(t, theta, sensors, rng),
            pressure_measured=sense_pressure(pressure, sensors, rng),
            sensors=None if sensors.ideal else sensors.model_dump(),
            gain=None if gain is None else self.arrays.gain * gain[0][a.pump_of],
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
        integrator: str = "rk4",
    ) -> MonteCarloResult:
        """Run ``samples`` sampled trials of a grasp command (paper Sec. II-C).

        Memory is O(samples) unless ``trajectories`` is set. Sample k's draws depend only on
        ``seed`` and k, not on ``samples``, ``chunk_size`` or the thread count. The gripper is
        not aged.

        Parameters
        ----------
        target
            Grasp target angle, rad: one value or one per finger. Default: the config's.
        speed
            Motor speed of the grasp command, rad/s, in (0, max_speed]. Required. A regulator
            pump's set point ramps at B * speed kPa/s.
        samples
            Number of sampled trials, a whole number >= 1.
        seed
            Seed of the parameter draws (an int or a SeedSequence); sample k is the same
            gripper for every call with this seed. None draws fresh entropy, as numpy does (the
            result's ``seed`` holds the SeedSequence used).
        nominal
            Run the nominal twin instead: every trial has the nominal parameters (so the spread
            is zero); ``seed`` must then be None.
        duration
            Simulated time, s. Default: until the slowest sampled finger has settled.
        dt
            Output step, s. Default: the config's.
        trajectories
            Keep every trial's angles over time (``trajectories``, memory O(samples x steps)).
        chunk_size
            Trials per kernel call, a whole number >= 1 (bounds the memory, not the result).
        progress
            Called as ``progress(done, total)`` after each chunk.
        backend
            "numba" (compiled kernel) or "numpy" (reference implementation).
        integrator
            "rk4" (the config's substeps of RK4 per step) or "exact" (one exact zero-order-hold
            step per output step where the gripper is linear, several times faster; RK4 for
            the others; :mod:`softtwin.engine.zoh`).

        Returns
        -------
        MonteCarloResult
            Final angles (as the angle sensors read them), steady-state errors, spreads and the
            sampled parameters, (samples, fingers).

        Raises
        ------
        ConfigError
            If an argument is out of range.
        """
        if self.config.physical is not None:
            return _physical_monte_carlo(
                self, target, speed, samples, seed, nominal, duration, dt, trajectories,
                chunk_size, progress, backend,
            )  # fmt: skip
        cfg, a = self.config, self._kernel_arrays
        seed = _resolve_seed(seed, nominal)
        if integrator not in INTEGRATORS:
            raise ConfigError(f"integrator = {integrator!r}: allowed {', '.join(INTEGRATORS)}")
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
        n_t = plan.w_cmd.shape[1]
        kept = (
            samples * n_f * (8 + (n_t + 1 if trajectories else 0))
            + min(samples, chunk_size) * n_f * 8
        )
        work_budget("samples", steps=n_t, samples=samples, fingers=n_f, stored_bytes=8.0 * kept)
        final = np.empty((samples, n_f))
        spread = np.zeros(samples)
        xi_all = np.empty((samples, n_f, 2))
        traj = np.empty((samples, n_f, plan.w_cmd.shape[1] + 1)) if trajectories else None
        w_cmd, goal, setpoint = regulator_commands(a, cfg.pumps, plan.w_cmd, plan.goal, dt)
        gain_all = np.ones((samples, a.n_pumps))
        sensed = not cfg.sensors.ideal
        final_true = np.empty((samples, n_f)) if sensed else final
        # the angle sensor's reading at the end is the state angle_delay earlier: the run
        # stops at the steps around that time (only with a delay, so ideal runs are untouched)
        cuts, sense_at = _delay_cuts(n_t, dt, cfg.sensors.angle_delay if sensed else 0.0)
        if _gain_draws(seed, 0, 1, cfg) is not None:  # per-sample commands: bound their memory
            chunk_size = min(chunk_size, max(1, 2**21 // (a.n_pumps * n_t)))
        for lo in range(0, samples, chunk_size):
            hi = min(samples, lo + chunk_size)
            xi = _draws(seed, lo, hi, n_f)
            state = self._state(hi - lo)
            gain = _gain_draws(seed, lo, hi, cfg)
            ka, w_in, goal_in = _with_gain(a, w_cmd, goal, gain, speed, setpoint is not None)
            snaps = {0: state.theta.copy()}
            for k0, k1 in zip(cuts[:-1], cuts[1:]):
                th, _, _, _ = advance(
                    ka,
                    xi,
                    state,
                    w_in[..., k0:k1],
                    goal_in[..., k0:k1],
                    dt,
                    cfg.substeps,
                    record=trajectories,
                    max_spread=spread[lo:hi],
                    backend=backend,
                    integrator=integrator,
                )
                snaps[k1] = state.theta.copy() if sensed else state.theta
                if traj is not None:
                    traj[lo:hi, :, k0:k1] = th
            _finite_result(final=state.theta)
            np.maximum(spread[lo:hi], state.spread, out=spread[lo:hi])
            final_true[lo:hi] = state.theta
            if sensed:
                final[lo:hi] = _sensed_final(snaps, sense_at, cfg.sensors, seed, lo, hi)
            xi_all[lo:hi] = xi
            if gain is not None:
                gain_all[lo:hi] = gain
            if traj is not None:
                traj[lo:hi, :, -1] = state.theta
            if progress is not None:
                progress(hi, samples)
        zl, zu, wn = sampled_parameters(a, xi_all, speed)
        fvt = None
        if a.is_linear and np.all(a.inv_tau_leak == 0):
            p_final = (a.B * plan.travel)[a.pump_of] * gain_all[:, a.pump_of]
            if not np.any(gain_all != 1.0):
                p_final = p_final[0]
            fvt = plan.target - final_angle_linear(a, p_final, wn, self.softening)
        has_gain = cfg.uncertainty.sigma_gain > 0 and seed is not None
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
            final_theta_true=final_true if sensed else None,
            gain=a.gain * gain_all[:, a.pump_of] if has_gain else None,
        )


@dataclass
class RunResult:
    """One simulated run: arrays (fingers or pumps, n_steps), time last.

    Attributes
    ----------
    t : ndarray, (n_steps,)
        Time, s, from 0 in steps of ``dt``.
    theta : ndarray, (fingers, n_steps)
        Bending angles, rad.
    pressure : ndarray, (pumps, n_steps)
        Pump pressures, kPa.
    motor_speed : ndarray, (pumps, n_steps)
        ``motor_speed[:, k]`` is the mean motor speed over [t_k, t_k+1), rad/s (zero-order
        hold; the last column repeats the one before).
    target : ndarray, (fingers,) or None
        The grasp target, rad (None for a motor-speed profile).
    speed : float or None
        The grasp command's motor speed, rad/s (None for a profile).
    seed : int, SeedSequence or None
        The seed the trial was drawn from (None: the nominal twin).
    cycles : ndarray, (fingers,) int
        Completed load-unload cycles of the gripper after the run.
    softening : ndarray, (fingers,)
        Stiffness factor s(N) after the run, in (1 - d_inf, 1].
    max_spread : float
        Largest finger spread (max minus min angle) during the run, rad.
    config_name : str
        Name of the config.
    setpoint : ndarray, (pumps, n_steps) or None
        Set point of each pump over [t_k, t_k+1), kPa, when a pump is a regulator (a syringe
        row holds its own pressure); None when every pump is a syringe.
    theta_measured : ndarray, (fingers, n_steps) or None
        The angles the angle sensors report ([sensors]: delay and noise), rad; equal to
        ``theta`` with ideal sensors.
    pressure_measured : ndarray, (pumps, n_steps) or None
        The pressures the pressure sensors report (gain, offset, noise), kPa; equal to
        ``pressure`` with ideal sensors.
    sensors : dict or None
        The sensor model when it is not ideal (the config's [sensors]), else None.
    gain : ndarray, (fingers,) or None
        The sampled static gain G of each finger, rad/kPa, when the config has a between-session
        gain spread (``uncertainty.sigma_gain``) and the run is sampled; else None.
    chamber_pressure : ndarray, (fingers, n_steps) or None
        Each finger's chamber pressure, kPa, on the physical tier (where ``pressure`` is the
        shared line's); None on the paper tier, where the fingers feel the pump's pressure.
    """

    t: np.ndarray
    theta: np.ndarray
    pressure: np.ndarray
    motor_speed: np.ndarray
    target: np.ndarray | None
    speed: float | None
    seed: object
    cycles: np.ndarray
    softening: np.ndarray
    max_spread: float
    config_name: str = ""
    setpoint: np.ndarray | None = None
    theta_measured: np.ndarray | None = None
    pressure_measured: np.ndarray | None = None
    sensors: dict | None = None
    gain: np.ndarray | None = None
    chamber_pressure: np.ndarray | None = None

    @property
    def steady_state_error(self) -> np.ndarray | None:
        """target - final angle per finger, rad (None for a speed profile)."""
        return None if self.target is None else self.target - self.theta[:, -1]

    def plot(self, ax=None):
        """Angles (deg) and motor command against time.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.runs import plot_run

        return plot_run(self, ax=ax)

    def to_dict(self) -> dict:
        """The run as plain lists and numbers, JSON-ready.

        Returns
        -------
        dict
        """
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
            **self._extra_dict(),
        }

    def _extra_dict(self) -> dict:
        """Entries present only when they carry something: regulator set points, what
        non-ideal sensors report, the sampled gains (the paper tier's dict is unchanged)."""
        out: dict = {}
        if self.setpoint is not None:
            out["setpoint"] = self.setpoint.tolist()
        if self.sensors is not None:
            out["sensors"] = dict(self.sensors)
            if self.theta_measured is not None:
                out["theta_measured"] = self.theta_measured.tolist()
            if self.pressure_measured is not None:
                out["pressure_measured"] = self.pressure_measured.tolist()
        if self.gain is not None:
            out["gain"] = self.gain.tolist()
        return out


@dataclass
class MonteCarloResult:
    """Summaries of a Monte Carlo batch; arrays (samples, fingers) unless noted.

    Attributes
    ----------
    target : ndarray, (fingers,)
        The grasp target, rad.
    speed : float
        The grasp command's motor speed, rad/s.
    samples : int
        Number of trials.
    seed : int, SeedSequence or None
        The seed of the draws (None: the nominal twin).
    final_theta : ndarray
        Angles at the end of the settling window, rad, as the angle sensors report them
        ([sensors]: the state ``angle_delay`` earlier, plus noise); the state itself with ideal
        sensors.
    steady_state_error : ndarray
        ``target - final_theta``, rad.
    steady_state_error_fvt : ndarray or None
        The same from the final value theorem, rad (linear fingers without leak; else None).
    max_spread : ndarray, (samples,)
        Largest finger spread over time (max_i theta_i - min_i theta_i), rad.
    zeta_load, zeta_unload : ndarray
        Sampled damping ratios (dimensionless) at the command's speed.
    wn : ndarray
        Sampled natural frequencies, rad/s.
    duration : float
        Simulated time, s.
    dt : float
        Output step, s.
    trajectories : ndarray, (samples, fingers, n_steps), optional
        Every trial's angles over time, rad, when asked for.
    config_name : str
        Name of the config.
    extra : dict
        Further entries callers attach (not part of :meth:`to_dict`).
    final_theta_true : ndarray or None
        The state's angles at the end when the sensors are not ideal, rad; None otherwise
        (``final_theta`` is the state).
    gain : ndarray or None
        The sampled static gain G of each trial and finger, rad/kPa, with a between-session
        spread (``uncertainty.sigma_gain`` > 0, sampled trials); None otherwise.
    """

    target: np.ndarray
    speed: float
    samples: int
    seed: object
    final_theta: np.ndarray
    steady_state_error: np.ndarray
    steady_state_error_fvt: np.ndarray | None
    max_spread: np.ndarray
    zeta_load: np.ndarray
    zeta_unload: np.ndarray
    wn: np.ndarray
    duration: float
    dt: float
    trajectories: np.ndarray | None = None
    config_name: str = ""
    extra: dict = field(default_factory=dict)
    final_theta_true: np.ndarray | None = None
    gain: np.ndarray | None = None

    @property
    def sigma_ess(self) -> np.ndarray:
        """Standard deviation of the steady-state error per finger (ddof=1), rad."""
        return self.steady_state_error.std(axis=0, ddof=1)

    @property
    def mean_ess(self) -> np.ndarray:
        """Mean steady-state error per finger, rad."""
        return self.steady_state_error.mean(axis=0)

    def spread_deg(self) -> dict[str, float]:
        """Median (``median``), 90th percentile (``p90``) and maximum (``max``) of the largest
        finger spread, degrees."""
        d = np.degrees(self.max_spread)
        return {
            "median": float(np.median(d)),
            "p90": float(np.percentile(d, 90)),
            "max": float(d.max()),
        }

    def plot(self, ax=None):
        """Histogram of the steady-state error of each finger.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.runs import plot_steady_state_errors

        return plot_steady_state_errors(self, ax=ax)

    def to_dict(self) -> dict:
        """The headline numbers, JSON-ready (the per-trial arrays are left out).

        Returns
        -------
        dict
            ``config``, ``speed`` (rad/s), ``target`` (rad), ``samples``, ``seed``,
            ``sigma_ess`` (rad, per finger; None for one sample, whose spread is undefined)
            and ``mean_ess`` (rad, per finger), ``spread_deg`` (see
            :meth:`spread_deg`), ``duration`` and ``dt`` (s).
        """
        return {
            "config": self.config_name,
            "speed": self.speed,
            "target": self.target.tolist(),
            "samples": self.samples,
            "seed": self.seed if isinstance(self.seed, (int, type(None))) else str(self.seed),
            "sigma_ess": self.sigma_ess.tolist() if self.samples >= 2 else None,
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


#: Stream id of the between-session gain draws (0: parameters, 2: sensor noise).
STREAM_GAIN = 1
#: Sampled gain factors are kept at or above this fraction of nominal.
GAIN_FLOOR_FRACTION = 0.05


def _gain_draws(seed, lo: int, hi: int, cfg: GripperConfig) -> np.ndarray | None:
    """Relative gain factors g = 1 + sigma_gain xi of samples lo..hi-1, one per pump, or None
    (no spread, or the nominal twin)."""
    sigma = cfg.uncertainty.sigma_gain
    if seed is None or sigma == 0.0:
        return None
    xi = standard_draws(seed, lo, hi, len(cfg.pumps), stream=STREAM_GAIN)[..., 0]
    return np.maximum(1.0 + sigma * xi, GAIN_FLOOR_FRACTION)


def _with_gain(a: GripperArrays, w, goal, gain, speed, regulated: bool):
    """Kernel arrays and inputs (1 or S, P, T) of a batch with per-sample gains.

    The finger feels G g p, which is G times the pressure of a pump driven g times as far: the
    gain draw enters the kernel as a command scaled per sample (and the pressure and stroke
    bounds scaled with it). A scaled command, like a regulator's equivalent motion, does not
    run at the command's speed; for a grasp command (one ``speed``) the spread table is then
    replaced by a flat one at that speed, so every sample's zeta and wn are those at the
    command's speed, as for the paper's syringe. A motor-speed profile (``speed`` None) reads
    the table at the motion's own speed."""
    if gain is None and not regulated:
        return a, w[None], goal[None]
    ka = a
    if speed is not None:
        flat = {}
        for name in ("table_sigma_zeta", "table_sigma_wn"):
            value = float(sigma_at(speed, a.table_speed, getattr(a, name)))
            flat[name] = _frozen([value, value])
        ka = dataclasses.replace(ka, table_speed=_frozen([speed, 2.0 * speed]), **flat)
    if gain is None:
        return ka, w[None], goal[None]
    g = gain[:, :, None]
    top = float(gain.max())
    ka = dataclasses.replace(
        ka,
        max_pressure=_frozen(a.max_pressure * top),
        stroke=_frozen(a.stroke * max(top, 1.0)),
    )
    return ka, w[None] * g, goal[None] * g


def _frozen(values) -> np.ndarray:
    out = np.ascontiguousarray(values, dtype=float)
    out.setflags(write=False)
    return out


def _delay_cuts(n_t: int, dt: float, delay: float):
    """Steps at which a Monte Carlo run stops to keep the state for a delayed final reading:
    (cuts, (k, frac)) with the reading at step k + frac (frac in [0, 1))."""
    if delay <= 0.0:
        return [0, n_t], (n_t, 0.0)
    at = max(n_t - delay / dt, 0.0)
    k = min(int(np.floor(at)), n_t)
    frac = at - k
    cuts = sorted({0, k, min(k + 1, n_t), n_t})
    return cuts, (k, frac)


def _sensed_final(snaps: dict, sense_at, sensors, seed, lo: int, hi: int) -> np.ndarray:
    """The final angles the angle sensors report: the state at step k + frac (linear between
    the two kept states), plus noise from the run's sensor stream."""
    k, frac = sense_at
    out = snaps[k] if frac == 0.0 else (1.0 - frac) * snaps[k] + frac * snaps[k + 1]
    if sensors.angle_noise > 0.0 and seed is not None:
        n_f = out.shape[1]
        out = out + sensors.angle_noise * standard_draws(seed, lo, hi, n_f, STREAM_SENSORS)[..., 0]
    return out


def _check_dt(dt) -> float:
    if isinstance(dt, (bool, str)) or not np.isfinite(dt) or dt <= 0 or dt > 0.1:
        raise ConfigError(f"dt = {dt}: allowed 0 < dt <= 0.1 s")
    return float(dt)


def _finite_result(**arrays) -> None:
    """Refuse a result that holds a NaN or an infinity: the run left the model's domain."""
    for name, values in arrays.items():
        if not np.isfinite(values).all():
            raise ConfigError(
                f"config: the run gave a non-finite {name}; the parameters leave the model's "
                "stable range (lower the stiffness k2, k3 or wn, or the step dt / substeps)"
            )


def _check_count(n, name: str) -> int:
    return whole_number(n, name, low=1)


def _gripper(cfg) -> Gripper:
    return cfg if isinstance(cfg, Gripper) else Gripper(cfg)


def simulate(
    cfg: str | GripperConfig | Gripper,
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
    """Run one trial of a grasp command or a motor-speed profile.

    A config gives a fresh gripper each call; pass a :class:`Gripper` to let softening
    accumulate across runs (:meth:`Gripper.simulate`).

    Parameters
    ----------
    cfg
        A preset name, a path to a TOML file, a :class:`~softtwin.config.GripperConfig` or a
        :class:`Gripper`.
    target
        Grasp target angle, rad: one value or one per finger. Default: the config's.
    speed
        Motor speed of the grasp command, rad/s, in (0, max_speed]. Required unless
        ``motor_speed`` is given. A regulator pump's set point ramps at B * speed kPa/s
        (docs/model.md, "Pressure sources and sensors").
    duration
        Simulated time, s. Default: until settled (after the release too, with ``release``).
    dt
        Output step, s, in (0, 0.1]. Default: the config's.
    seed
        Seed of the trial's parameter draws (an int or a SeedSequence): the trial is sample 0
        of :func:`monte_carlo` with that seed. None draws fresh entropy, as numpy does.
    nominal
        Run the nominal twin (every parameter at its nominal value); ``seed`` must be None.
    motor_speed
        Instead of a grasp command, a motor-speed profile, array (pumps, steps) in rad/s, each
        value held over one step of ``dt`` (zero-order hold).
    release
        After the grasp has settled, run the motor back to zero travel at ``-speed``.
    backend
        "numba" (compiled kernel) or "numpy" (reference implementation).

    Returns
    -------
    RunResult
        Time ``t`` (n_steps,) s; ``theta`` (fingers, n_steps) rad; ``pressure`` and
        ``motor_speed`` (pumps, n_steps) in kPa and rad/s; what the sensors report,
        ``theta_measured`` and ``pressure_measured``, shaped as ``theta`` and ``pressure``.

    Raises
    ------
    ConfigError
        If an argument is out of range or the combination is not allowed.

    Examples
    --------
    >>> run = simulate("paper", target=1.0, speed=6.283185307179586, nominal=True)
    >>> run.theta.shape[0], float(run.t[0])
    (2, 0.0)
    """
    return _gripper(cfg).simulate(
        target=target,
        speed=speed,
        duration=duration,
        dt=dt,
        seed=seed,
        nominal=nominal,
        motor_speed=motor_speed,
        release=release,
        backend=backend,
    )


def monte_carlo(
    cfg: str | GripperConfig | Gripper,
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
    integrator: str = "rk4",
) -> MonteCarloResult:
    """Run ``samples`` sampled trials of a grasp command (paper Sec. II-C).

    The gripper (a fresh one for a config) is not aged. Sample k's draws depend only on
    ``seed`` and k, not on ``samples``, ``chunk_size`` or the thread count.

    Parameters
    ----------
    cfg
        A preset name, a path to a TOML file, a :class:`~softtwin.config.GripperConfig` or a
        :class:`Gripper` (whose softening the trials start from).
    target
        Grasp target angle, rad: one value or one per finger. Default: the config's.
    speed
        Motor speed of the grasp command, rad/s, in (0, max_speed]. Required. A regulator
        pump's set point ramps at B * speed kPa/s.
    samples
        Number of sampled trials, a whole number >= 1.
    seed
        Seed of the parameter draws (an int or a SeedSequence). None draws fresh entropy, as
        numpy does; the result's ``seed`` holds the SeedSequence used.
    nominal
        Every trial the nominal twin (a spread of zero); ``seed`` must then be None.
    duration
        Simulated time, s. Default: until the slowest sampled finger has settled.
    dt
        Output step, s, in (0, 0.1]. Default: the config's.
    trajectories
        Keep every trial's angles over time (memory O(samples x steps)).
    chunk_size
        Trials per kernel call, a whole number >= 1 (bounds the memory, not the result).
    progress
        Called as ``progress(done, total)`` after each chunk.
    backend
        "numba" (compiled kernel) or "numpy" (reference implementation).
    integrator
        "rk4" (the config's substeps of RK4 per step, the default) or "exact" (one exact
        zero-order-hold step per output step where the gripper is linear between events,
        several times faster; RK4 for the others; :mod:`softtwin.engine.zoh`).

    Returns
    -------
    MonteCarloResult
        Final angles (as the angle sensors read them) and steady-state errors (samples,
        fingers) in rad, the largest spread (samples,) in rad and the sampled parameters.

    Raises
    ------
    ConfigError
        If an argument is out of range.

    Examples
    --------
    >>> mc = monte_carlo("paper", speed=6.283185307179586, samples=100, seed=1)
    >>> mc.final_theta.shape
    (100, 2)
    """
    return _gripper(cfg).monte_carlo(
        target=target,
        speed=speed,
        samples=samples,
        seed=seed,
        nominal=nominal,
        duration=duration,
        dt=dt,
        trajectories=trajectories,
        chunk_size=chunk_size,
        progress=progress,
        backend=backend,
        integrator=integrator,
    )


def transfer_function(
    cfg: str | GripperConfig | Gripper, *, finger: int = 0, direction: str = "load"
) -> tuple[np.ndarray, np.ndarray]:
    """Transfer function theta_i(s) / Omega(s) of the nominal finger (paper eq. 7).

    From motor speed Omega (rad/s) to bending angle theta_i (rad), for the linear nominal
    finger at full stiffness (no softening, even for an aged :class:`Gripper`).

    Parameters
    ----------
    cfg
        A preset name, a path, a :class:`~softtwin.config.GripperConfig` or a :class:`Gripper`.
    finger
        Index of the finger, 0 .. fingers - 1.
    direction
        "load" (zeta_load, the default) or "unload" (zeta_unload).

    Returns
    -------
    num, den : ndarray
        Coefficients in descending powers of s, with ``den[0] == 1``.

    Raises
    ------
    ConfigError
        If ``finger`` or ``direction`` is not allowed.

    Examples
    --------
    >>> num, den = transfer_function("paper")
    >>> float(den[0])
    1.0
    """
    a = cfg.arrays if isinstance(cfg, Gripper) else GripperArrays.from_config(load_config(cfg))
    if not isinstance(finger, (int, np.integer)) or not 0 <= finger < a.n_fingers:
        raise ConfigError(f"finger = {finger!r}: allowed 0..{a.n_fingers - 1}")
    if direction not in ("load", "unload"):
        raise ConfigError(f"direction = {direction!r}: allowed 'load' or 'unload'")
    zeta = a.zeta_load[finger] if direction == "load" else a.zeta_unload[finger]
    return transfer_coefficients(a, finger, zeta, a.wn_nom[finger])


# --- the physical tier (docs/model.md, "Physical tier") ---------------------------------------


def _physical_arrays(g: Gripper):
    from softtwin.model.mechanics import PhysicalArrays

    cached = g.__dict__.get("_phys_arrays")
    if cached is None:
        cached = g.__dict__["_phys_arrays"] = PhysicalArrays.from_config(g.config)
    return cached


def _physical_start(g: Gripper, pa, n: int):
    """A fresh batch at rest carrying the gripper's strain memory and cyclic softening."""
    from softtwin.engine.physical import PhysicalState

    state = PhysicalState.initial(n, pa)
    memory = g.__dict__.get("_phys_memory")
    if memory is not None:
        state.finger[..., 5:7] = memory
    return state


def _physical_softening(pa, memory) -> np.ndarray:
    from softtwin.model.material import mullins_factor

    if memory is None:
        return np.ones(pa.n_fingers)
    return mullins_factor(
        memory[:, 0], memory[:, 1], pa.col("mullins_first"), pa.col("mullins_strain")
    )


def _physical_simulate(
    g: Gripper, target, speed, duration, dt, seed, nominal, motor_speed, release, backend
) -> RunResult:
    """:meth:`Gripper.simulate` on the physical tier; the gripper keeps its strain memory."""
    from softtwin.engine.physical import physical_advance
    from softtwin.model.mechanics import (
        physical_profile_inputs,
        physical_substeps,
        plan_physical_grasp,
    )

    cfg = g.config
    pa = _physical_arrays(g)
    dt = _check_dt(cfg.dt if dt is None else dt)
    if motor_speed is not None:
        if target is not None or speed is not None or release:
            raise ConfigError("motor_speed: give either a profile or target/speed, not both")
        profile_inputs(g.arrays, motor_speed)  # the paper tier's checks: shape, finite, max_speed
        u, goal = physical_profile_inputs(pa, motor_speed, dt)
        tgt, spd = None, None
    else:
        if speed is None:
            raise ConfigError("speed: required (rad/s) unless motor_speed is given")
        plan = plan_physical_grasp(
            cfg, pa, cfg.default_target if target is None else target, speed, dt, duration,
            release, g.__dict__.get("_phys_memory"),
        )  # fmt: skip
        u, goal, tgt, spd = plan.w_cmd, plan.goal, plan.target, plan.speed
    n_rec = (2 * pa.n_fingers + 2 * pa.n_pumps) * u.shape[1]
    work_budget(
        "duration" if duration is not None or motor_speed is not None else "speed",
        steps=u.shape[1],
        fingers=pa.n_fingers,
        stored_bytes=16.0 * n_rec,
    )
    seed = _resolve_seed(seed, nominal)
    xi = _draws(seed, 0, 1, pa.n_fingers)
    state = _physical_start(g, pa, 1)
    n_sub = physical_substeps(pa, dt, cfg.substeps)
    gain = _gain_draws(seed, 0, 1, cfg)
    th, pc, pl, x_rec = physical_advance(
        pa, xi, state, u[None], goal[None], dt, n_sub, record=True, backend=backend,
        gain=None if gain is None else gain[:, pa.pump_of],
    )  # fmt: skip
    _finite_result(theta=th, pressure=pl, final=state.theta)
    g.__dict__["_phys_memory"] = state.finger[0, :, 5:7].copy()
    t = dt * np.arange(u.shape[1] + 1)
    theta = np.concatenate([th[0], state.theta[0][:, None]], axis=1)
    pressure = np.concatenate([pl[0], state.pump[0, :, 1][:, None]], axis=1)
    # the motor's mean speed over each step, from the travel (regulators: 0)
    x = np.concatenate([x_rec[0], state.pump[0, :, 0][:, None]], axis=1)
    motor = np.zeros_like(pressure)
    motor[:, :-1] = np.diff(x, axis=1) / dt
    motor[:, -1] = motor[:, -2] if motor.shape[1] > 1 else 0.0
    chamber = np.concatenate([pc[0], state.finger[0, :, 0][:, None]], axis=1)
    regulator = pa.col("regulator") != 0
    setpoint = None
    if regulator.any():  # a regulator row's set point, a syringe row's own line pressure
        setpoint = pressure.copy()
        held = np.clip(u, 0.0, pa.col("max_pressure")[:, None])
        setpoint[regulator, :-1] = held[regulator]
        setpoint[regulator, -1] = held[regulator, -1]
    sensors = cfg.sensors
    rng = sensor_rng(seed)
    return RunResult(
        t=t,
        theta=theta,
        pressure=pressure,
        motor_speed=motor,
        target=tgt,
        speed=spd,
        seed=seed,
        cycles=g.cycles,
        softening=_physical_softening(pa, g.__dict__["_phys_memory"]),
        max_spread=float(state.spread[0]),
        config_name=cfg.name,
        setpoint=setpoint,
        theta_measured=sense_angle(t, theta, sensors, rng),
        pressure_measured=sense_pressure(pressure, sensors, rng),
        sensors=None if sensors.ideal else sensors.model_dump(),
        gain=None if gain is None else g.arrays.gain * gain[0][pa.pump_of],
        chamber_pressure=chamber,
    )


def _physical_monte_carlo(
    g: Gripper, target, speed, samples, seed, nominal, duration, dt, trajectories, chunk_size,
    progress, backend,
) -> MonteCarloResult:  # fmt: skip
    """:meth:`Gripper.monte_carlo` on the physical tier (the gripper is not aged; the command
    is planned for its fingers as they are, as on the paper tier)."""
    from softtwin.engine.physical import physical_advance
    from softtwin.model.mechanics import physical_substeps, plan_physical_grasp
    from softtwin.model.uncertainty import sigma_at

    cfg = g.config
    pa = _physical_arrays(g)
    seed = _resolve_seed(seed, nominal)
    if speed is None:
        raise ConfigError("speed: required (rad/s)")
    samples = _check_count(samples, "samples")
    chunk_size = _check_count(chunk_size, "chunk_size")
    dt = _check_dt(cfg.dt if dt is None else dt)
    plan = plan_physical_grasp(
        cfg, pa, cfg.default_target if target is None else target, float(speed), dt, duration,
        memory=g.__dict__.get("_phys_memory"),
    )  # fmt: skip
    n_f = pa.n_fingers
    n_t = plan.w_cmd.shape[1]
    kept = (
        samples * n_f * (8 + (n_t + 1 if trajectories else 0)) + min(samples, chunk_size) * n_f * 8
    )
    work_budget("samples", steps=n_t, samples=samples, fingers=n_f, stored_bytes=8.0 * kept)
    n_sub = physical_substeps(pa, dt, cfg.substeps)
    final = np.empty((samples, n_f))
    spread = np.zeros(samples)
    xi_all = np.empty((samples, n_f, 2))
    traj = np.empty((samples, n_f, n_t + 1)) if trajectories else None
    sensed = not cfg.sensors.ideal
    final_true = np.empty((samples, n_f)) if sensed else final
    # the delayed angle sensor reads the state angle_delay before the end (as the paper tier)
    cuts, sense_at = _delay_cuts(n_t, dt, cfg.sensors.angle_delay if sensed else 0.0)
    # the between-session gain: one draw per sample and pump scales its fingers' torque scale
    gain_all = np.ones((samples, pa.n_pumps))
    for lo in range(0, samples, chunk_size):
        hi = min(samples, lo + chunk_size)
        xi = _draws(seed, lo, hi, n_f)
        gain = _gain_draws(seed, lo, hi, cfg)
        if gain is not None:
            gain_all[lo:hi] = gain
        state = _physical_start(g, pa, hi - lo)
        snaps = {0: state.theta.copy()}
        for k0, k1 in zip(cuts[:-1], cuts[1:]):
            th, _, _, _ = physical_advance(
                pa, xi, state, plan.w_cmd[None, :, k0:k1], plan.goal[None, :, k0:k1], dt,
                n_sub, record=trajectories, backend=backend,
                gain=None if gain is None else gain[:, pa.pump_of],
            )  # fmt: skip
            snaps[k1] = state.theta.copy()
            if traj is not None:
                traj[lo:hi, :, k0:k1] = th
        _finite_result(final=state.theta)
        spread[lo:hi] = state.spread
        final_true[lo:hi] = state.theta
        if sensed:
            final[lo:hi] = _sensed_final(snaps, sense_at, cfg.sensors, seed, lo, hi)
        xi_all[lo:hi] = xi
        if traj is not None:
            traj[lo:hi, :, -1] = state.theta
        if progress is not None:
            progress(hi, samples)
    # the structural frequency and damping ratio each sample had at the command's speed
    c = pa.col
    k_inst = c("stiffness") + c("viscous_stiffness") + c("hysteresis_stiffness")
    sk = sigma_at(plan.speed, pa.table_speed, pa.table_sigma_k) * c("spread_scale")
    sc = sigma_at(plan.speed, pa.table_speed, pa.table_sigma_c) * c("spread_scale")
    k = np.maximum(k_inst * (1.0 + sk * xi_all[..., 0]), 0.0)
    wn = np.sqrt(k / c("inertia"))
    zeta = c("damping") * (1.0 + sc * xi_all[..., 1]) / (2.0 * np.sqrt(k * c("inertia")))
    return MonteCarloResult(
        target=plan.target,
        speed=plan.speed,
        samples=samples,
        seed=seed,
        final_theta=final,
        steady_state_error=plan.target - final,
        steady_state_error_fvt=None,
        max_spread=spread,
        zeta_load=zeta,
        zeta_unload=zeta.copy(),
        wn=wn,
        duration=n_t * dt,
        dt=dt,
        trajectories=traj,
        config_name=cfg.name,
        extra={"tier": "physical", "substeps": n_sub},
        final_theta_true=final_true if sensed else None,
        gain=(
            g.arrays.gain * gain_all[:, pa.pump_of]
            if cfg.uncertainty.sigma_gain > 0 and seed is not None
            else None
        ),
    )
