"""Grasp prediction: run close, lift and hold through the kernel and classify every sample.

:func:`grasp_success` is the Monte Carlo prediction of a grasp before it is executed: the same
seeded parameter draws as :func:`softtwin.monte_carlo` (sample k of both has the same fingers),
one batched kernel call per phase, and a success rate with its Wilson 95% interval and the count
of each failure mode. :func:`grasp_run` is one recorded grasp (nominal or one sample) for
plotting; :func:`success_vs_speed` sweeps the motor speed.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from softtwin.checks import step_budget, work_budget
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.contact.objects import Box, Cylinder, GraspTask, make_object, make_task
from softtwin.contact.params import contact_arrays
from softtwin.contact.state import OBJ_RECORDED, OBJ_X, OBJ_Y, OBJ_Z, ContactState
from softtwin.engine.physical import PhysicalState
from softtwin.engine.physical_contact import physical_contact_advance
from softtwin.engine.rollout import GripperState, advance
from softtwin.model.command import check_speed, plan_grasp, settle_time
from softtwin.model.mechanics import (
    PhysicalArrays,
    physical_settle_time,
    physical_substeps,
    plan_physical_grasp,
)
from softtwin.model.params import GripperArrays
from softtwin.model.uncertainty import standard_draws

__all__ = [
    "OUTCOMES",
    "FAILURE_MODES",
    "wilson_interval",
    "lift_profile",
    "GraspResult",
    "GraspRun",
    "SuccessSweep",
    "grasp_success",
    "grasp_run",
    "success_vs_speed",
]

#: Outcome codes of a grasp, in the order they are decided (the first that applies).
OUTCOMES = ("success", "missed", "crushed", "ejected", "slipped")
#: The failure modes (every outcome but success).
FAILURE_MODES = OUTCOMES[1:]
ProgressFn = Callable[[int, int], None]


def wilson_interval(successes: int, n: int, confidence_level: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion (E. B. Wilson, JASA 22, 1927).

    The interval of :func:`scipy.stats.binomtest` (``proportion_ci(method="wilson")``), as
    plain floats.

    Parameters
    ----------
    successes : int
        Number of successes, 0 .. n.
    n : int
        Number of trials, >= 1.
    confidence_level : float, optional
        Confidence level of the two-sided interval, in (0, 1) (default 0.95).

    Returns
    -------
    tuple of float
        The interval's ends, in [0, 1].

    Raises
    ------
    ValueError
        If ``successes``, ``n`` or ``confidence_level`` is out of range.

    Examples
    --------
    >>> [round(v, 4) for v in wilson_interval(0, 10)]
    [0.0, 0.2775]
    """
    if n < 1 or not 0 <= successes <= n:
        raise ValueError(f"successes = {successes}, n = {n}: allowed 0 <= successes <= n, n >= 1")
    if not 0 < confidence_level < 1:
        raise ValueError(f"confidence_level = {confidence_level}: allowed 0 < confidence_level < 1")
    from scipy.stats import binomtest  # scipy.stats is slow to import; only this needs it

    ci = binomtest(int(successes), int(n)).proportion_ci(
        confidence_level=confidence_level, method="wilson"
    )
    return float(ci.low), float(ci.high)


def lift_profile(task: GraspTask, dt: float) -> np.ndarray:
    """Base lift speed per output step: a trapezoidal (or triangular) speed profile that rises
    by ``task.lift_height`` exactly; each step holds the mean speed of the profile over it.

    Parameters
    ----------
    task : GraspTask
        Its ``lift_height`` (m), ``lift_speed`` (m/s) and ``lift_accel`` (m/s^2).
    dt : float
        Output step, s.

    Returns
    -------
    ndarray, (steps,)
        Lift speed per step, m/s.
    """
    h, v, a = task.lift_height, task.lift_speed, task.lift_accel
    t_acc = v / a
    if a * t_acc * t_acc >= h:  # never reaches the top speed
        t_acc = math.sqrt(h / a)
        v = a * t_acc
    t_cruise = (h - a * t_acc * t_acc) / v
    total = 2 * t_acc + t_cruise

    def z(t):
        t = np.clip(t, 0.0, total)
        up = 0.5 * a * np.minimum(t, t_acc) ** 2
        mid = v * np.clip(t - t_acc, 0.0, t_cruise)
        tail = np.clip(t - t_acc - t_cruise, 0.0, t_acc)
        down = v * tail - 0.5 * a * tail**2
        return up + mid + down

    n = int(math.ceil(total / dt - 1e-9))
    edges = z(dt * np.arange(n + 1))
    edges[-1] = h
    return np.diff(edges) / dt


@dataclass
class _Phases:
    w_cmd: np.ndarray  # (P, T) rad/s
    goal: np.ndarray  # (P, T) rad
    lift: np.ndarray  # (T,) m/s
    n_close: int  # steps of the close phase
    n_lift: int  # steps of the lift phase
    target: np.ndarray  # (F,) rad


def _phases(cfg: GripperConfig, arrays: GripperArrays, task: GraspTask, speed: float) -> _Phases:
    dt = cfg.dt
    target = cfg.default_target if task.target is None else task.target
    if cfg.physical is None:

        def plan_for(duration):
            return plan_grasp(arrays, target, speed, dt, duration=duration)

        def full_settle():  # the slowest nominal finger's settle time
            return settle_time(arrays, speed, n_sigma=0.0)
    else:  # the physical tier plans with its own static law and settles by its creep
        parr = PhysicalArrays.from_config(cfg)

        def plan_for(duration):
            return plan_physical_grasp(cfg, parr, target, speed, dt, duration=duration)

        def full_settle():
            return physical_settle_time(parr)

    probe = plan_for(dt)
    settle = task.close_settle if task.close_settle is not None else 0.5 * full_settle()
    close = probe.t_stop + settle
    step_budget(close / dt, "speed", f"speed = {speed:g} rad/s closes in {close:.4g} s")
    n_close = int(round(close / dt))
    plan = plan_for(n_close * dt)
    step_budget(task.hold_time / dt, "hold", f"hold = {task.hold_time:g} s, dt = {dt:g} s")
    up = lift_profile(task, dt)
    n_hold = int(round(task.hold_time / dt))
    n_after = up.size + n_hold
    w = np.concatenate([plan.w_cmd, np.zeros((arrays.n_pumps, n_after))], axis=1)
    goal = np.concatenate([plan.goal, np.repeat(plan.goal[:, -1:], n_after, axis=1)], axis=1)
    lift = np.concatenate([np.zeros(n_close), up, np.zeros(n_hold)])
    return _Phases(w, goal, lift, n_close, up.size, plan.target)


def _classify(
    task: GraspTask, obj: Cylinder | Box, force_end_close: np.ndarray, state: ContactState
) -> np.ndarray:
    """Outcome code per sample (index into :data:`OUTCOMES`)."""
    touched = state.force_max.max(axis=1) > 0.0
    crushed = state.force_max.max(axis=1) > obj.crush_force
    closed_on = (force_end_close > 0.0).sum(axis=1) >= 2
    risen = state.obj[:, OBJ_Z] >= task.lift_height - task.slip_tolerance
    code = np.zeros(state.n_samples, dtype=np.int64)
    code[~risen] = OUTCOMES.index("slipped")
    code[~closed_on] = OUTCOMES.index("ejected")
    code[crushed] = OUTCOMES.index("crushed")
    code[~touched] = OUTCOMES.index("missed")
    return code


def _setup(cfg, obj, task, speed):
    cfg = load_config(cfg)
    obj = make_object(obj)
    task = make_task(task)
    arrays = GripperArrays.from_config(cfg)
    for j, pump in enumerate(cfg.pumps):  # a regulator run as a syringe would be silently wrong
        if pump.source != "syringe":
            raise ConfigError(
                f"pumps[{j}].source = {pump.source!r}: grasp trials drive syringe pumps only; "
                "allowed 'syringe'"
            )
    speed = check_speed(arrays, float(speed))
    if task.target is not None and not math.isfinite(task.target):
        raise ConfigError(f"task.target = {task.target}: allowed a finite angle, rad")
    carr = contact_arrays(cfg, obj, task.gravity, task.support_mu)
    return cfg, obj, task, arrays, speed, carr


def _run_physical(cfg, carr, phases, xi, record, backend):
    """:func:`_run` on the physical tier (real finger inertia, one air state per chamber)."""
    parr = PhysicalArrays.from_config(cfg)
    n_sub = physical_substeps(parr, cfg.dt, least=cfg.substeps)
    p_state = PhysicalState.initial(xi.shape[0], parr)
    c_state = ContactState.initial(xi.shape[0], carr)
    nc = phases.n_close
    outs, recs = [], []
    force_close = None
    for cut in (slice(0, nc), slice(nc, None)):
        outs.append(
            physical_contact_advance(
                parr,
                xi,
                p_state,
                c_state,
                phases.w_cmd[None, :, cut],
                phases.goal[None, :, cut],
                phases.lift[None, cut],
                cfg.dt,
                n_sub,
                record=record,
                backend=backend,
            )
        )
        recs.append((c_state.obj_out, c_state.force_out))
        if force_close is None:
            force_close = c_state.force.copy()
    rec = None
    if record:
        fin = p_state.finger
        rec = {
            "theta": np.concatenate([outs[0][0], outs[1][0], fin[:, :, 1, None]], axis=2),
            "chamber_pressure": np.concatenate(
                [outs[0][1], outs[1][1], fin[:, :, 0, None]], axis=2
            ),
            "pressure": np.concatenate(
                [outs[0][2], outs[1][2], p_state.pump[:, :, 1, None]], axis=2
            ),
            "object": np.concatenate(
                [recs[0][0], recs[1][0], c_state.obj[:, list(OBJ_RECORDED), None]], axis=2
            ),
            "force": np.concatenate([recs[0][1], recs[1][1], c_state.force[:, :, None]], axis=2),
        }
    return p_state, c_state, force_close, rec


def _run(cfg, arrays, carr, phases, xi, record, backend):
    if cfg.physical is not None:
        return _run_physical(cfg, carr, phases, xi, record, backend)
    n = xi.shape[0]
    g_state = GripperState.initial(n, arrays)
    c_state = ContactState.initial(n, carr)
    nc = phases.n_close
    w, goal, lift = phases.w_cmd, phases.goal, phases.lift
    out1 = advance(
        arrays,
        xi,
        g_state,
        w[None, :, :nc],
        goal[None, :, :nc],
        cfg.dt,
        cfg.substeps,
        record=record,
        backend=backend,
        contact=c_state,
        lift=lift[None, :nc],
    )
    rec1 = (c_state.obj_out, c_state.force_out)
    force_close = c_state.force.copy()
    out2 = advance(
        arrays,
        xi,
        g_state,
        w[None, :, nc:],
        goal[None, :, nc:],
        cfg.dt,
        cfg.substeps,
        record=record,
        backend=backend,
        contact=c_state,
        lift=lift[None, nc:],
    )
    rec = None
    if record:
        rec = {
            "theta": np.concatenate([out1[0], out2[0], g_state.theta[:, :, None]], axis=2),
            "pressure": np.concatenate([out1[1], out2[1], g_state.pressure[:, :, None]], axis=2),
            "object": np.concatenate(
                [rec1[0], c_state.obj_out, c_state.obj[:, list(OBJ_RECORDED), None]], axis=2
            ),
            "force": np.concatenate(
                [rec1[1], c_state.force_out, c_state.force[:, :, None]], axis=2
            ),
        }
    return g_state, c_state, force_close, rec


@dataclass
class GraspResult:
    """Monte Carlo prediction of one grasp. Arrays are (samples,) or (samples, fingers).

    Attributes
    ----------
    success_rate : float
        Fraction of samples that held the object.
    ci : tuple of float
        Wilson 95% interval of the success rate.
    failures : dict of str to int
        Count of each failure mode (:data:`FAILURE_MODES`).
    outcome : ndarray, (S,) int
        Each sample's outcome, an index into :data:`OUTCOMES`.
    samples : int
        Number of samples S.
    seed : int or SeedSequence
        The seed of the parameter draws.
    speed : float
        Motor speed of the closing command, rad/s.
    target : ndarray, (F,)
        The grasp target, rad.
    force_max : ndarray, (S, F)
        Largest normal force of each finger, N.
    lift_z : ndarray, (S,)
        The object's height at the end of the hold, m.
    final_xy : ndarray, (S, 2)
        The object's position in the grasp plane at the end, m.
    object : dict
        The object's fields.
    task : dict
        The task's fields.
    config_name : str
        Name of the config.
    """

    success_rate: float
    ci: tuple[float, float]
    failures: dict[str, int]
    outcome: np.ndarray
    samples: int
    seed: object
    speed: float
    target: np.ndarray
    force_max: np.ndarray
    lift_z: np.ndarray
    final_xy: np.ndarray
    object: dict = field(default_factory=dict)
    task: dict = field(default_factory=dict)
    config_name: str = ""

    @property
    def successes(self) -> int:
        """Number of samples that held the object."""
        return int(np.sum(self.outcome == 0))

    def plot(self, ax=None):
        """Bar chart of the count of each outcome.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.grasp import plot_outcomes

        return plot_outcomes(self, ax=ax)

    def to_dict(self) -> dict:
        """The headline numbers, JSON-ready (the per-sample arrays are left out).

        Returns
        -------
        dict
            ``config``, ``object``, ``speed`` (rad/s), ``target`` (rad), ``samples``,
            ``seed``, ``success_rate``, ``ci``, ``failures``, ``force_max_median`` (N, the
            median over samples of the largest finger force) and ``task``.
        """
        seed = self.seed if isinstance(self.seed, (int, type(None))) else str(self.seed)
        return {
            "config": self.config_name,
            "object": self.object,
            "speed": self.speed,
            "target": self.target.tolist(),
            "samples": self.samples,
            "seed": seed,
            "success_rate": self.success_rate,
            "ci": list(self.ci),
            "failures": dict(self.failures),
            "force_max_median": float(np.median(self.force_max.max(axis=1))),
            "task": self.task,
        }


def grasp_success(
    cfg: str | GripperConfig,
    *,
    obj: Cylinder | Box | dict,
    speed: float,
    samples: int = 500,
    seed=0,
    task: GraspTask | dict | None = None,
    chunk_size: int = 4096,
    progress: ProgressFn | None = None,
    backend: str = "numba",
) -> GraspResult:
    """Predict the success rate of grasping ``obj`` at motor speed ``speed`` (rad/s).

    Parameters
    ----------
    cfg
        Preset name, path or :class:`~softtwin.config.GripperConfig`; its ``contact`` section
        places the fingers.
    obj
        A :class:`Cylinder`, a :class:`Box` or a dict of their fields (``kind`` selects).
    speed
        Motor speed of the closing command, rad/s, in (0, max_speed].
    samples, seed
        Number of sampled grippers and the seed of their parameter draws (the draws of
        :func:`softtwin.monte_carlo`: sample k is the same gripper in both); ``seed=None``
        draws fresh entropy.
    task
        The phases and tolerances (:class:`GraspTask`); default ``GraspTask()``.
    chunk_size
        Samples per kernel call, a whole number >= 1 (bounds the memory, not the result).
    progress
        Called as ``progress(done, total)`` after each chunk.
    backend
        "numba" (compiled kernel) or "numpy" (reference implementation).

    Returns
    -------
    GraspResult
        Success rate, its Wilson 95% interval and the count of each failure mode: missed (no
        finger touched the object), crushed (a normal force above ``obj.crush_force``),
        ejected (fewer than two fingers pressing on it when the close ends: pushed out of
        reach), slipped (it did not rise to within ``task.slip_tolerance`` of the lift height).
    """
    cfg, obj, task, arrays, speed, carr = _setup(cfg, obj, task, speed)
    if isinstance(samples, bool) or int(samples) != samples or samples < 1:
        raise ConfigError(f"samples = {samples!r}: allowed a whole number >= 1")
    if isinstance(chunk_size, bool) or int(chunk_size) != chunk_size or chunk_size < 1:
        raise ConfigError(f"chunk_size = {chunk_size!r}: allowed a whole number >= 1")
    samples = int(samples)
    # one SeedSequence for every chunk, kept in the result so the prediction can be rerun
    seed = np.random.SeedSequence() if seed is None else seed
    phases = _phases(cfg, arrays, task, speed)
    n_f = arrays.n_fingers
    work_budget(
        "samples",
        steps=phases.w_cmd.shape[1],
        samples=samples,
        fingers=n_f,
        stored_bytes=8.0 * samples * (n_f + 4) + 64.0 * min(samples, int(chunk_size)) * n_f,
    )
    outcome = np.empty(samples, dtype=np.int64)
    fmax = np.empty((samples, n_f))
    lift_z = np.empty(samples)
    final_xy = np.empty((samples, 2))
    for lo in range(0, samples, int(chunk_size)):
        hi = min(samples, lo + int(chunk_size))
        xi = standard_draws(seed, lo, hi, n_f)
        _g, c_state, force_close, _ = _run(cfg, arrays, carr, phases, xi, False, backend)
        outcome[lo:hi] = _classify(task, obj, force_close, c_state)
        fmax[lo:hi] = c_state.force_max
        lift_z[lo:hi] = c_state.obj[:, OBJ_Z]
        final_xy[lo:hi] = c_state.obj[:, [OBJ_X, OBJ_Y]]
        if progress is not None:
            progress(hi, samples)
    wins = int(np.sum(outcome == 0))
    return GraspResult(
        success_rate=wins / samples,
        ci=wilson_interval(wins, samples),
        failures={m: int(np.sum(outcome == OUTCOMES.index(m))) for m in FAILURE_MODES},
        outcome=outcome,
        samples=samples,
        seed=seed,
        speed=speed,
        target=phases.target,
        force_max=fmax,
        lift_z=lift_z,
        final_xy=final_xy,
        object=obj.model_dump(),
        task=task.model_dump(),
        config_name=cfg.name,
    )


@dataclass
class GraspRun:
    """One recorded grasp, time last.

    Attributes
    ----------
    t : ndarray, (T,)
        Time, s.
    theta : ndarray, (F, T)
        Bending angles, rad.
    pressure : ndarray, (P, T)
        Pump pressures, kPa.
    object : ndarray, (4, T)
        The object's x, y, z and the base height zb, m (rows
        :data:`softtwin.contact.state.REC_X` .. ``REC_ZB``).
    force : ndarray, (F, T)
        Normal force of each finger, N.
    outcome : str
        One of :data:`OUTCOMES` (or a note, for an environment's snapshot).
    t_close : float
        End of the close phase, s.
    t_lift : float
        End of the lift, s.
    speed : float
        Motor speed of the closing command, rad/s.
    layout : ndarray, (F, 9)
        The finger layout, columns :data:`softtwin.contact.params.LAYOUT_COLUMNS`.
    shape : Cylinder or Box
        The object.
    palm_y : float or None
        The palm's y in the grasp plane, m (None: no palm).
    config_name : str
        Name of the config.
    chamber_pressure : ndarray, (F, T) or None
        Each finger's chamber pressure on the physical tier, kPa (``pressure`` is then the
        pump line's); None on the paper tier.
    """

    t: np.ndarray
    theta: np.ndarray
    pressure: np.ndarray
    object: np.ndarray
    force: np.ndarray
    outcome: str
    t_close: float
    t_lift: float
    speed: float
    layout: np.ndarray
    shape: Cylinder | Box
    palm_y: float | None
    config_name: str = ""
    chamber_pressure: np.ndarray | None = None

    def plot(self, ax=None, time: float | None = None):
        """Fingers and object in the grasp plane.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.
        time : float, optional
            The instant drawn, s (default: the end of the hold).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.grasp import plot_grasp

        return plot_grasp(self, ax=ax, time=time)

    def plot_traces(self, ax=None):
        """Finger angles, normal forces and the object's height against time.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.grasp import plot_grasp_traces

        return plot_grasp_traces(self, ax=ax)

    def to_dict(self) -> dict:
        """The run as plain lists and numbers, JSON-ready.

        Returns
        -------
        dict
            With ``chamber_pressure`` (kPa, per finger) on the physical tier.
        """
        out = {
            "config": self.config_name,
            "object": self.shape.model_dump(),
            "outcome": self.outcome,
            "speed": self.speed,
            "t_close": self.t_close,
            "t_lift": self.t_lift,
            "t": self.t.tolist(),
            "theta": self.theta.tolist(),
            "pressure": self.pressure.tolist(),
            "object_trace": self.object.tolist(),
            "force": self.force.tolist(),
        }
        if self.chamber_pressure is not None:
            out["chamber_pressure"] = self.chamber_pressure.tolist()
        return out


def grasp_run(
    cfg: str | GripperConfig,
    *,
    obj: Cylinder | Box | dict,
    speed: float,
    seed=None,
    nominal: bool = False,
    task: GraspTask | dict | None = None,
    backend: str = "numba",
) -> GraspRun:
    """Run and record one grasp: sample 0 of ``seed``, or the nominal gripper.

    Parameters
    ----------
    cfg
        Preset name, path or :class:`~softtwin.config.GripperConfig`.
    obj
        A :class:`Cylinder`, a :class:`Box` or a dict of their fields.
    speed
        Motor speed of the closing command, rad/s, in (0, max_speed].
    seed
        Seed of the parameter draws: the run is sample 0 of :func:`grasp_success` with it.
        None draws fresh entropy.
    nominal
        Grasp with the nominal gripper (no draws); ``seed`` must then be None.
    task
        The phases and tolerances (:class:`GraspTask`); default ``GraspTask()``.
    backend
        "numba" (compiled kernel) or "numpy" (reference implementation).

    Returns
    -------
    GraspRun
        The recorded traces and the outcome.
    """
    cfg, obj, task, arrays, speed, carr = _setup(cfg, obj, task, speed)
    phases = _phases(cfg, arrays, task, speed)
    n_f = arrays.n_fingers
    if not isinstance(nominal, bool):
        raise ConfigError(f"nominal = {nominal!r}: allowed True or False")
    if nominal and seed is not None:
        raise ConfigError(f"seed = {seed!r}: the nominal gripper draws nothing; give no seed")
    if nominal:
        xi = np.zeros((1, n_f, 2))
    else:
        xi = standard_draws(np.random.SeedSequence() if seed is None else seed, 0, 1, n_f)
    _g, c_state, force_close, rec = _run(cfg, arrays, carr, phases, xi, True, backend)
    code = int(_classify(task, obj, force_close, c_state)[0])
    n_t = rec["theta"].shape[2]
    dt = cfg.dt
    return GraspRun(
        t=dt * np.arange(n_t),
        theta=rec["theta"][0],
        pressure=rec["pressure"][0],
        object=rec["object"][0],
        force=rec["force"][0],
        outcome=OUTCOMES[code],
        t_close=phases.n_close * dt,
        t_lift=(phases.n_close + phases.n_lift) * dt,
        speed=speed,
        layout=carr.layout,
        shape=obj,
        palm_y=cfg.contact.palm_y,
        config_name=cfg.name,
        chamber_pressure=rec["chamber_pressure"][0] if "chamber_pressure" in rec else None,
    )


@dataclass
class SuccessSweep:
    """Success rate against motor speed: arrays (n_speeds,).

    Attributes
    ----------
    speeds : ndarray
        Motor speeds of the closing command, rad/s.
    success_rate : ndarray
        Predicted success rate at each speed.
    ci_low, ci_high : ndarray
        Ends of its Wilson 95% interval.
    failures : list of dict
        Count of each failure mode at each speed.
    samples : int
        Samples per speed.
    seed : int or SeedSequence
        The seed of the parameter draws (the same grippers at every speed).
    object : dict
        The object's fields.
    config_name : str
        Name of the config.
    """

    speeds: np.ndarray
    success_rate: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    failures: list[dict[str, int]]
    samples: int
    seed: object
    object: dict
    config_name: str = ""

    def plot(self, ax=None):
        """Success rate with its 95% intervals against speed.

        Parameters
        ----------
        ax : matplotlib.axes.Axes, optional
            Draw into these axes; default a new figure.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from softtwin.plotting.grasp import plot_success_vs_speed

        return plot_success_vs_speed(self, ax=ax)

    def to_dict(self) -> dict:
        """The sweep as plain lists and numbers, JSON-ready.

        Returns
        -------
        dict
        """
        return {
            "config": self.config_name,
            "object": self.object,
            "samples": self.samples,
            "seed": self.seed if isinstance(self.seed, (int, type(None))) else str(self.seed),
            "speeds": self.speeds.tolist(),
            "success_rate": self.success_rate.tolist(),
            "ci_low": self.ci_low.tolist(),
            "ci_high": self.ci_high.tolist(),
            "failures": self.failures,
        }


def success_vs_speed(
    cfg: str | GripperConfig,
    *,
    obj: Cylinder | Box | dict,
    speeds: Sequence[float] | None = None,
    samples: int = 500,
    seed=0,
    task: GraspTask | dict | None = None,
    progress: ProgressFn | None = None,
    backend: str = "numba",
) -> SuccessSweep:
    """:func:`grasp_success` at each speed, with the same seed: every speed grasps with the
    same sampled grippers.

    Parameters
    ----------
    cfg
        Preset name, path or :class:`~softtwin.config.GripperConfig`.
    obj
        A :class:`Cylinder`, a :class:`Box` or a dict of their fields.
    speeds
        Motor speeds, rad/s (default: the speeds of the config's uncertainty table).
    samples
        Sampled grippers per speed, a whole number >= 1.
    seed
        Seed of the parameter draws (None: fresh entropy, drawn once for every speed).
    task
        The phases and tolerances (:class:`GraspTask`); default ``GraspTask()``.
    progress
        Called as ``progress(done, total)`` after each speed.
    backend
        "numba" (compiled kernel) or "numpy" (reference implementation).

    Returns
    -------
    SuccessSweep
    """
    cfg = load_config(cfg)
    if speeds is None:
        speeds = cfg.uncertainty.speeds
    speeds = np.asarray(speeds, dtype=float)
    if speeds.ndim != 1 or speeds.size < 1:
        raise ConfigError(f"speeds: give one or more motor speeds, rad/s; got {speeds.tolist()!r}")
    rates, lo, hi, fails = [], [], [], []
    obj = make_object(obj)
    seed = np.random.SeedSequence() if seed is None else seed  # the same grippers every speed
    for n, v in enumerate(speeds):
        res = grasp_success(
            cfg, obj=obj, speed=v, samples=samples, seed=seed, task=task, backend=backend
        )
        rates.append(res.success_rate)
        lo.append(res.ci[0])
        hi.append(res.ci[1])
        fails.append(res.failures)
        if progress is not None:
            progress(n + 1, speeds.size)
    return SuccessSweep(
        speeds,
        np.array(rates),
        np.array(lo),
        np.array(hi),
        fails,
        int(samples),
        seed,
        obj.model_dump(),
        cfg.name,
    )
