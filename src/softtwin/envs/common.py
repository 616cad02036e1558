"""Shared pieces of the continuous-control environments: settings, the batch of grippers, rewards.

:class:`GripperControlEnv` (one gripper) and :class:`GripperControlVectorEnv` (N grippers) are
thin Gymnasium faces of one :class:`GripperBatch`: the single environment is a batch of one, the
vector environment a batch of N. A batch holds the kernel state of its grippers and advances all
of them with one call of :func:`softtwin.engine.rollout.advance`, so both environments run the
same physics as :func:`softtwin.simulate` and :func:`softtwin.monte_carlo`; nothing here
integrates the finger equations.

Randomness: every draw of gripper ``i`` comes from its own :class:`numpy.random.Generator`, in a
fixed order at each reset (parameter draws, then targets, then the first block of sensor noise;
later blocks when one is used up). With the same generator a gripper sees the same draws whether
it sits in a batch of one or of many, which is what makes the vector environment match N single
environments step for step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np
from numba import njit, prange

from ..commands import check_target
from ..config import ConfigError, GripperConfig, load_config
from ..engine.kernel import BLOCK, rollout_blocks
from ..engine.rollout import (
    GripperState,
    advance,
    kernel_arguments,
    parallel_region_begin,
    parallel_region_end,
    run_split,
    split_bounds,
)
from ..model.params import GripperArrays
from ..model.softening import softening_factor

__all__ = [
    "REWARD_TERMS",
    "RowGenerators",
    "vector_step_arrays",
    "DEFAULT_REWARD_WEIGHTS",
    "NOISE_CHANNELS",
    "NOISE_BLOCK",
    "ControlSettings",
    "make_settings",
    "GripperBatch",
    "check_actions",
    "reset_options",
    "observation_labels",
    "VALUE_COLUMNS",
    "FLAG_COLUMNS",
    "OpenLoopGrasp",
    "EpisodeStats",
    "evaluate_policy",
]

#: Named reward terms, in the order they are summed and logged.
REWARD_TERMS = ("tracking", "spread", "effort", "over_pressure", "unstable")

#: Default weight of each reward term (see the environment's docstring for the formulas).
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "tracking": 1.0,
    "spread": 1.0,
    "effort": 0.01,
    "over_pressure": 100.0,
    "unstable": 100.0,
}

#: Sensor noise channels and their units.
NOISE_CHANNELS = {"angle": "rad", "velocity": "rad/s", "pressure": "kPa"}

#: Control steps of sensor noise drawn at once per gripper.
NOISE_BLOCK = 64

TARGET_MODES = ("pump", "finger")

_NO_NOISE = np.zeros((0, 1, 1))
_NO_POS = np.zeros(0, dtype=np.int64)
_NO_ROWS = np.zeros(0, dtype=bool)


class _one_thread:
    """Run numba's parallel kernels of this thread on one thread, restoring the count after.

    Not used by the control environments any more (the engine now runs small batches serially
    itself); kept for :mod:`softtwin.envs.grasp_env`, which imports it.

    numba's public ``get_num_threads``/``set_num_threads`` take a lock each call (about 5 us);
    once its thread pool is up, the pool's own ctypes entry points do the same in well under a
    microsecond, so those are used when present.
    """

    __slots__ = ("threads", "get", "set")

    def __init__(self):
        import numba
        from numba.np.ufunc import parallel

        numba.get_num_threads()  # starts the thread pool, binding the fast entry points
        fast_get = getattr(parallel, "_get_num_threads", None)
        fast_set = getattr(parallel, "_set_num_threads", None)
        if callable(fast_get) and callable(fast_set):
            self.get, self.set = fast_get, fast_set
        else:  # pragma: no cover - other numba versions
            self.get, self.set = numba.get_num_threads, numba.set_num_threads
        self.threads = 1

    def __enter__(self):
        self.threads = self.get()
        if self.threads != 1:
            self.set(1)

    def __exit__(self, *exc):
        if self.threads != 1:
            self.set(self.threads)


@dataclass(frozen=True)
class ControlSettings:
    """Validated, frozen settings of a control environment (the hot path reads only these).

    Shapes: F fingers, P pumps, D = 3 F + P observation entries.
    """

    config: GripperConfig
    arrays: GripperArrays
    control_period: float  # s per environment step
    substeps: int  # integrator substeps per control period
    target_range: tuple[float, float]  # rad
    target_per: str  # "pump" or "finger"
    domain_randomization: bool
    noise_std: np.ndarray  # (2F + P,) std of angle, velocity and pressure noise
    reward_weights: dict[str, float]
    omega_limit: float  # rad/s
    action_deadband: float  # actions with abs(a) below this stop the motor
    obs_low: np.ndarray  # (D,) float32
    obs_high: np.ndarray  # (D,) float32

    @property
    def n_fingers(self) -> int:
        return self.arrays.n_fingers

    @property
    def n_pumps(self) -> int:
        return self.arrays.n_pumps

    @property
    def obs_size(self) -> int:
        return 3 * self.n_fingers + self.n_pumps

    @property
    def has_noise(self) -> bool:
        return bool(np.any(self.noise_std > 0))


def make_settings(
    config: str | GripperConfig = "paper",
    control_period: float = 0.05,
    substeps: int = 2,
    target_range: Sequence[float] | None = None,
    target_per: str = "pump",
    domain_randomization: bool = True,
    sensor_noise: Mapping[str, float] | None = None,
    reward_weights: Mapping[str, float] | None = None,
    omega_limit: float | None = None,
    action_deadband: float = 0.0,
) -> ControlSettings:
    """Check the keyword arguments of a control environment and freeze them.

    Raises
    ------
    ConfigError
        (a ValueError) naming the argument, the value and what is allowed.
    """
    cfg = load_config(config)
    arrays = GripperArrays.from_config(cfg)
    control_period = _positive_float(control_period, "control_period", "s", upper=10.0)
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)):
        raise ConfigError(f"substeps = {substeps!r}: allowed a whole number 1..1000")
    if not 1 <= substeps <= 1000:
        raise ConfigError(f"substeps = {substeps}: allowed a whole number 1..1000")
    if target_per not in TARGET_MODES:
        raise ConfigError(f"target_per = {target_per!r}: allowed {', '.join(map(repr, TARGET_MODES))}")
    if not isinstance(domain_randomization, (bool, np.bool_)):
        raise ConfigError(f"domain_randomization = {domain_randomization!r}: allowed True or False")
    lo, hi = _target_range(arrays, cfg, target_range)
    noise = _sensor_noise(arrays, sensor_noise)
    weights = _reward_weights(reward_weights)
    if omega_limit is None:
        omega_limit = 4.0 * float(arrays.wn_nom.max()) * float(arrays.theta_max.max())
    omega_limit = _positive_float(omega_limit, "omega_limit", "rad/s")
    try:
        deadband = float(action_deadband)
    except (TypeError, ValueError):
        deadband = float("nan")
    if not 0.0 <= deadband < 1.0:
        raise ConfigError(f"action_deadband = {action_deadband!r}: allowed 0 <= action_deadband < 1")
    f = arrays.n_fingers
    tmax = arrays.theta_max
    low = np.concatenate([np.zeros(f), np.full(f, -omega_limit), np.zeros(arrays.n_pumps),
                          np.zeros(f)])  # fmt: skip
    high = np.concatenate([tmax, np.full(f, omega_limit), arrays.max_pressure, tmax])
    return ControlSettings(
        config=cfg,
        arrays=arrays,
        control_period=control_period,
        substeps=int(substeps),
        target_range=(lo, hi),
        target_per=target_per,
        domain_randomization=bool(domain_randomization),
        noise_std=noise,
        reward_weights=weights,
        omega_limit=omega_limit,
        action_deadband=deadband,
        obs_low=low.astype(np.float32),
        obs_high=high.astype(np.float32),
    )


def _positive_float(value, name: str, unit: str, upper: float | None = None) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} = {value!r}: not a number ({unit})") from None
    if not math.isfinite(v) or v <= 0 or (upper is not None and v > upper):
        allowed = f"0 < {name} <= {upper} {unit}" if upper is not None else f"{name} > 0 {unit}"
        raise ConfigError(f"{name} = {value!r}: allowed {allowed}")
    return v


def _target_range(arrays: GripperArrays, cfg: GripperConfig, target_range):
    if target_range is None:
        target_range = (0.5 * cfg.default_target, 1.5 * cfg.default_target)
    try:
        lo, hi = (float(v) for v in target_range)
    except (TypeError, ValueError):
        raise ConfigError(f"target_range = {target_range!r}: give two angles (low, high) in rad") from None
    tmax = float(arrays.theta_max.min())
    if not (math.isfinite(lo) and math.isfinite(hi)) or not 0.0 <= lo <= hi <= tmax:
        raise ConfigError(
            f"target_range = ({lo:.6g}, {hi:.6g}) rad: allowed 0 <= low <= high <= theta_max = "
            f"{tmax:.6g} rad (inside the finger stops)"
        )
    try:
        check_target(arrays, hi)
    except ConfigError as err:
        raise ConfigError(f"target_range = ({lo:.6g}, {hi:.6g}) rad: high end unreachable: {err}") from None
    return lo, hi


def _nonnegative(value) -> float | None:
    """``value`` as a finite float >= 0, or None when it is not one."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) and v >= 0 else None


def _sensor_noise(arrays: GripperArrays, sensor_noise) -> np.ndarray:
    f, p = arrays.n_fingers, arrays.n_pumps
    std = {k: 0.0 for k in NOISE_CHANNELS}
    if sensor_noise is not None:
        if not isinstance(sensor_noise, Mapping):
            raise ConfigError(
                f"sensor_noise = {sensor_noise!r}: give a dict of standard deviations with keys "
                f"{', '.join(NOISE_CHANNELS)}"
            )
        for key, value in sensor_noise.items():
            if key not in NOISE_CHANNELS:
                raise ConfigError(
                    f"sensor_noise: unknown channel {key!r}; allowed: {', '.join(NOISE_CHANNELS)}"
                )
            v = _nonnegative(value)
            if v is None:
                raise ConfigError(
                    f"sensor_noise[{key!r}] = {value!r}: allowed a standard deviation >= 0 "
                    f"({NOISE_CHANNELS[key]})"
                )
            std[key] = v
    return np.concatenate([np.full(f, std["angle"]), np.full(f, std["velocity"]),
                           np.full(p, std["pressure"])])  # fmt: skip


def _reward_weights(reward_weights) -> dict[str, float]:
    weights = dict(DEFAULT_REWARD_WEIGHTS)
    if reward_weights is None:
        return weights
    if not isinstance(reward_weights, Mapping):
        raise ConfigError(
            f"reward_weights = {reward_weights!r}: give a dict; terms: {', '.join(REWARD_TERMS)}"
        )
    for key, value in reward_weights.items():
        if key not in REWARD_TERMS:
            raise ConfigError(
                f"reward_weights: unknown reward term {key!r}; allowed: {', '.join(REWARD_TERMS)}"
            )
        v = _nonnegative(value)
        if v is None:
            raise ConfigError(f"reward_weights[{key!r}] = {value!r}: allowed a weight >= 0")
        weights[key] = v
    return weights


def observation_labels(settings: ControlSettings) -> list[str]:
    """Name and unit of each observation entry, in order."""
    f, p = settings.n_fingers, settings.n_pumps
    return (
        [f"theta_{i} (rad)" for i in range(f)]
        + [f"omega_{i} (rad/s)" for i in range(f)]
        + [f"pressure_{j} (kPa)" for j in range(p)]
        + [f"target_{i} (rad)" for i in range(f)]
    )


def check_actions(action, shape: tuple[int, ...]) -> np.ndarray:
    """Actions as a float array of ``shape`` (a flat array of the right size is reshaped).

    Clipping, the deadband and the NaN check happen in :meth:`GripperBatch.step`.
    """
    a = action if isinstance(action, np.ndarray) else np.asarray(action, dtype=np.float64)
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    if a.shape != shape:
        if a.size != math.prod(shape):
            raise ValueError(f"action: expected shape {shape[1:] if shape[0] == 1 else shape}; "
                             f"got {np.shape(action)}")  # fmt: skip
        a = a.reshape(shape)
    return a


@njit(cache=True)
def _prepare_inputs(action, skip, max_speed, stroke, deadband, clipped, w_cmd,
                    goal):  # pragma: no cover - numba
    """Clip actions (N, P) to [-1, 1], zero them inside the deadband, into ``clipped``; scale
    them to motor speeds and travel goals (N, P, 1); return the flat index of the first NaN
    action, or -1. Rows with ``skip[r]`` (``skip`` (N,) bool, or empty for none) get action 0
    whatever was given (NaN included): the vector environment's rows that are being reset."""
    n, p = action.shape
    with_skip = skip.shape[0] > 0
    for r in range(n):
        ignore = with_skip and skip[r]
        for j in range(p):
            a = 0.0 if ignore else action[r, j]
            if a != a:
                return r * p + j
            a = min(max(a, -1.0), 1.0)
            if abs(a) < deadband:
                a = 0.0
            clipped[r, j] = a
            w = a * max_speed[j]
            w_cmd[r, j, 0] = w
            s_j = stroke[j]  # read before the select: a load under the condition is a branch
            goal[r, j, 0] = s_j if w > 0.0 else 0.0
    return -1


def _prepare_inputs_reference(action, skip, max_speed, stroke, deadband):
    """Plain numpy form of :func:`_prepare_inputs`: (first NaN index or -1, clipped, w_cmd,
    goal)."""
    a = np.array(action, dtype=np.float64)
    if skip.shape[0]:
        a[skip] = 0.0
    nan = np.flatnonzero(np.isnan(a.ravel()))
    a = np.clip(a, -1.0, 1.0)
    a[np.abs(a) < deadband] = 0.0
    w = a * max_speed
    goal = np.where(w > 0.0, stroke, 0.0)
    return (int(nan[0]) if nan.size else -1), a, w[:, :, None], goal[:, :, None]


#: Columns of :attr:`GripperBatch.values`: the five weighted reward terms, then these.
VALUE_COLUMNS = tuple(f"reward_{t}" for t in REWARD_TERMS) + ("reward", "tracking_error", "spread")
#: Columns of :attr:`GripperBatch.flags`.
FLAG_COLUMNS = ("over_pressure", "unstable", "terminated")


@njit(cache=True)
def _reward_row(theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights,
                dt):  # pragma: no cover - numba
    """Gripper ``r``'s step quantities: (the five weighted reward terms, tracking error, spread
    (rad), over_pressure, unstable)."""
    f = theta.shape[1]
    p = pressure.shape[1]
    e = 0.0
    lo = np.inf
    hi = -np.inf
    finite = True
    fast = False
    for i in range(f):
        th = theta[r, i]
        om = omega[r, i]
        if not (np.isfinite(th) and np.isfinite(om)):
            finite = False
        e += abs(th - target[r, i])
        lo = min(lo, th)
        hi = max(hi, th)
        if abs(om) > omega_limit:
            fast = True
    e /= f
    u = 0.0
    o = False
    for j in range(p):
        pj = pressure[r, j]
        if not np.isfinite(pj):
            finite = False
        elif pj >= max_pressure[j]:
            o = True
        u += action[r, j] * action[r, j]
    u /= p
    if not finite:
        e = 0.0
        lo = hi = 0.0
    bad = fast or not finite
    t0 = -weights[0] * dt * e
    t1 = -weights[1] * dt * (hi - lo)
    t2 = -weights[2] * dt * u
    t3 = -weights[3] if o else 0.0
    t4 = -weights[4] if bad else 0.0
    return t0, t1, t2, t3, t4, e, hi - lo, o, bad


@njit(cache=True, inline="always")
def _reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit, weights,
                 dt, values, flags, elapsed):  # pragma: no cover - numba
    """Per gripper: the five weighted reward terms, their sum, the tracking error and finger
    spread (rad) into ``values`` (N, 8); the two terminal events and their union into ``flags``
    (N, 3); count the step in ``elapsed``."""
    n = theta.shape[0]
    for r in range(n):
        t0, t1, t2, t3, t4, e, spread, o, bad = _reward_row(
            theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt)
        values[r, 0] = t0
        values[r, 1] = t1
        values[r, 2] = t2
        values[r, 3] = t3
        values[r, 4] = t4
        values[r, 5] = t0 + t1 + t2 + t3 + t4
        values[r, 6] = e
        values[r, 7] = spread
        flags[r, 0] = o
        flags[r, 1] = bad
        flags[r, 2] = o or bad
        elapsed[r] += 1


@njit(cache=True, inline="always")
def _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high,
                  obs):  # pragma: no cover - numba
    """Observation rows [theta, omega, pressure, target] with noise (when ``noise`` has rows;
    each row's noise cursor then advances), clipped to [low, high], NaN as 0, into ``obs``
    (N, D) float32. Column by column: the inner loop runs over the grippers, which LLVM
    vectorises (a loop over one gripper's few entries does not)."""
    n, f = theta.shape
    p = pressure.shape[1]
    with_noise = noise.shape[0] > 0
    for c in range(3 * f + p):
        if c < f:
            src, k = theta, c
        elif c < 2 * f:
            src, k = omega, c - f
        elif c < 2 * f + p:
            src, k = pressure, c - 2 * f
        else:
            src, k = target, c - 2 * f - p
        lo_c, hi_c = low[c], high[c]
        if with_noise and c < 2 * f + p:
            std_c = noise_std[c]
            for r in range(n):
                v = src[r, k] + noise[r, noise_pos[r], c] * std_c
                v = 0.0 if v != v else v
                obs[r, c] = min(max(np.float32(v), lo_c), hi_c)
        else:
            for r in range(n):
                v = src[r, k]
                v = 0.0 if v != v else v
                obs[r, c] = min(max(np.float32(v), lo_c), hi_c)
    if with_noise:
        for r in range(n):
            noise_pos[r] += 1


@njit(cache=True)
def _reward(theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt,
            values, flags, elapsed):  # pragma: no cover - numba
    _reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt,
                 values, flags, elapsed)  # fmt: skip


@njit(cache=True)
def _observe(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high,
             obs):  # pragma: no cover - numba
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)


@njit(cache=True)
def _reward_and_observe(theta, omega, pressure, target, action, max_pressure, omega_limit,
                        weights, dt, values, flags, elapsed, noise, noise_pos, noise_std, low,
                        high, obs):  # pragma: no cover - numba
    """:func:`_reward_rows` then :func:`_observe_rows` in one call (one dispatch per step)."""
    _reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt,
                 values, flags, elapsed)  # fmt: skip
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)


#: Rows of the float block of a vector step (:func:`_vector_step`): the five weighted reward
#: terms, then these.
VECTOR_VALUE_ROWS = tuple(f"reward_{t}" for t in REWARD_TERMS) + ("reward", "tracking_error",
                                                                  "spread", "time")  # fmt: skip
#: Rows of the bool block of a vector step.
VECTOR_FLAG_ROWS = ("terminated", "truncated", "over_pressure", "unstable")


def vector_step_arrays(n: int, d: int, p: int, f: int):
    """Fresh output arrays of one vector step of N grippers with D observation entries, P pumps
    and F fingers: (obs (N, D) float32, values (9, N), flags (4, N) bool, motor (N, P), cycles
    (N, F) int64); rows of ``values`` and ``flags`` as in
    :data:`VECTOR_VALUE_ROWS` and :data:`VECTOR_FLAG_ROWS`, each row contiguous.

    The rows of the two blocks are padded by 8 entries: rows exactly 32 KiB apart (N = 4096) put
    the stores of one gripper into the same L1 cache set and made the compiled loop 1.5 times
    slower.
    """
    m = n + 8
    return (np.empty((n, d), dtype=np.float32),
            np.empty((len(VECTOR_VALUE_ROWS), m))[:, :n],
            np.empty((len(VECTOR_FLAG_ROWS), m), dtype=bool)[:, :n],
            np.empty((n, p)),
            np.empty((n, f), dtype=np.int64))  # fmt: skip


@njit(cache=True, inline="always")
def _vector_reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit,
                        weights, dt, elapsed, resetting, values, flags):  # pragma: no cover - numba
    """Phase 1 of a vector step (after the kernel): per gripper the reward terms, their sum,
    tracking error and spread into rows 0-7 of ``values`` (9, N), terminated, over_pressure and
    unstable into rows 0, 2, 3 of ``flags`` (4, N); count the step in ``elapsed``. Grippers with
    ``resetting[r]`` report zeros and False (their step is discarded)."""
    for r in range(theta.shape[0]):
        t0, t1, t2, t3, t4, e, spread, o, bad = _reward_row(
            theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt)
        elapsed[r] += 1
        if resetting[r]:
            for k in range(8):
                values[k, r] = 0.0
            flags[0, r] = False
            flags[2, r] = False
            flags[3, r] = False
        else:
            values[0, r] = t0
            values[1, r] = t1
            values[2, r] = t2
            values[3, r] = t3
            values[4, r] = t4
            values[5, r] = t0 + t1 + t2 + t3 + t4
            values[6, r] = e
            values[7, r] = spread
            flags[0, r] = o or bad
            flags[2, r] = o
            flags[3, r] = bad


@njit(cache=True, inline="always")
def _vector_observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high,
                         w_cmd, cycles, elapsed, max_steps, dt, resetting, obs, values, flags,
                         motor, cycles_out, done):  # pragma: no cover - numba
    """Phase 2 of a vector step (after any resets): observations into ``obs`` (N, D), time
    (s) into row 8 of ``values``, truncation into row 1 of ``flags``, the commanded motor speeds
    (N, P; 0 for ``resetting`` rows) and completed cycles (N, F); ``done[r]`` = terminated or
    truncated (the rows the next step resets). Returns how many are done."""
    n, f = theta.shape
    p = pressure.shape[1]
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)
    n_done = 0
    for r in range(n):
        t = elapsed[r]
        values[8, r] = t * dt
        trunc = t >= max_steps
        flags[1, r] = trunc
        d = flags[0, r] or trunc
        done[r] = d
        n_done += 1 if d else 0
    for j in range(p):
        for r in range(n):
            w = w_cmd[r, j, 0]
            motor[r, j] = 0.0 if resetting[r] else w
    for r in range(n):
        for i in range(f):
            cycles_out[r, i] = cycles[r, i]
    return n_done


@njit(cache=True)
def _vector_rewards(theta, omega, pressure, target, action, max_pressure, omega_limit, weights,
                    dt, elapsed, resetting, values, flags):  # pragma: no cover - numba
    _vector_reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit,
                        weights, dt, elapsed, resetting, values, flags)  # fmt: skip


@njit(cache=True)
def _vector_observe(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high,
                    w_cmd, cycles, elapsed, max_steps, dt, resetting, obs, values, flags, motor,
                    cycles_out, done):  # pragma: no cover - numba
    return _vector_observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low,
                                high, w_cmd, cycles, elapsed, max_steps, dt, resetting, obs,
                                values, flags, motor, cycles_out, done)  # fmt: skip


@njit(cache=True)
def _vector_step(theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt,
                 noise, noise_pos, noise_std, low, high, w_cmd, cycles, elapsed, max_steps,
                 resetting, obs, values, flags, motor, cycles_out,
                 done):  # pragma: no cover - numba
    """Both phases of a vector step in one call (a step without resets): returns the number of
    rows done."""
    _vector_reward_rows(theta, omega, pressure, target, action, max_pressure, omega_limit,
                        weights, dt, elapsed, resetting, values, flags)  # fmt: skip
    return _vector_observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low,
                                high, w_cmd, cycles, elapsed, max_steps, dt, resetting, obs,
                                values, flags, motor, cycles_out, done)  # fmt: skip


@njit(cache=True)
def _first_nan(action):  # pragma: no cover - numba
    """Flat index of the first NaN in ``action`` (N, P), or -1. (Counted first in one flat loop,
    which vectorises; located only when there is one.)"""
    flat = action.reshape(-1)
    count = 0
    for k in range(flat.shape[0]):
        x = flat[k]
        count += 1 if x != x else 0
    if count == 0:
        return -1
    for k in range(flat.shape[0]):
        if flat[k] != flat[k]:
            return k
    return -1


@njit(cache=True, nogil=True)
def _vector_step_blocks(
    blk_lo, blk_hi, action, max_speed, stroke, deadband, clipped,
    pump_of, fpar, ppar, table, spar, xi, theta, omega, phi, pressure, direction, v_last, cycles,
    n_eff, armed, w_cmd, goal, k_dt, substeps, record, theta_out, p_out, w_out, max_spread,
    soft_key, soft,
    target, max_pressure, omega_limit, weights, dt, noise, noise_pos, noise_std, low, high,
    elapsed, max_steps, resetting, obs, values, flags, motor, cycles_out, done,
):  # fmt: skip  # pragma: no cover - numba
    """A whole vector step (no resets) for the grippers of kernel blocks ``blk_lo`` ..
    ``blk_hi - 1``: :func:`_prepare_inputs` (the actions were checked for NaN before), one
    control period of the kernel (:func:`softtwin.engine.kernel.rollout_blocks`; its arguments,
    ``pump_of`` to ``soft``, as :func:`softtwin.engine.rollout.kernel_arguments` makes them),
    then :func:`_vector_step`, each on those rows. Releases the GIL, so disjoint block ranges run
    on several threads at once; returns the number of those rows done.

    The arguments are flat (numba's dispatcher checks a tuple argument much more slowly than
    arrays), and the rows are slices taken here, so that the loops index from 0: with a first
    row only known at run time numba's negative-index handling stays in them and they no longer
    vectorise.
    """
    lo = blk_lo * BLOCK
    hi = min(blk_hi * BLOCK, theta.shape[0])
    if hi <= lo:
        return 0
    w, g, a = w_cmd[lo:hi], goal[lo:hi], clipped[lo:hi]
    _prepare_inputs(action[lo:hi], _NO_ROWS, max_speed, stroke, deadband, a, w, g)
    rollout_blocks(blk_lo, blk_hi, pump_of, fpar, ppar, table, spar, xi, theta, omega, phi,
                   pressure, direction, v_last, cycles, n_eff, armed, w_cmd, goal, k_dt,
                   substeps, record, theta_out, p_out, w_out, max_spread, soft_key,
                   soft)  # fmt: skip
    with_noise = noise.shape[0] > 0
    return _vector_step(
        theta[lo:hi], omega[lo:hi], pressure[lo:hi], target[lo:hi], a, max_pressure,
        omega_limit, weights, dt, noise[lo:hi] if with_noise else noise,
        noise_pos[lo:hi] if with_noise else noise_pos, noise_std, low, high, w, cycles[lo:hi],
        elapsed[lo:hi], max_steps, resetting[lo:hi], obs[lo:hi], values[:, lo:hi],
        flags[:, lo:hi], motor[lo:hi], cycles_out[lo:hi], done[lo:hi],
    )  # fmt: skip


@njit(cache=True, nogil=True, parallel=True)
def _vector_step_parallel(
    bounds, action, max_speed, stroke, deadband, clipped,
    pump_of, fpar, ppar, table, spar, xi, theta, omega, phi, pressure, direction, v_last, cycles,
    n_eff, armed, w_cmd, goal, k_dt, substeps, record, theta_out, p_out, w_out, max_spread,
    soft_key, soft,
    target, max_pressure, omega_limit, weights, dt, noise, noise_pos, noise_std, low, high,
    elapsed, max_steps, resetting, obs, values, flags, motor, cycles_out, done,
):  # fmt: skip  # pragma: no cover - numba
    """:func:`_vector_step_blocks` for the block ranges ``bounds[c]`` .. ``bounds[c + 1]``, one
    per thread of a numba parallel region; returns the number of rows done."""
    n = bounds.shape[0] - 1
    counts = np.zeros(n, dtype=np.int64)
    for c in prange(n):
        counts[c] = _vector_step_blocks(
            bounds[c], bounds[c + 1], action, max_speed, stroke, deadband, clipped,
            pump_of, fpar, ppar, table, spar, xi, theta, omega, phi, pressure, direction, v_last,
            cycles, n_eff, armed, w_cmd, goal, k_dt, substeps, record, theta_out, p_out, w_out,
            max_spread, soft_key, soft,
            target, max_pressure, omega_limit, weights, dt, noise, noise_pos, noise_std, low,
            high, elapsed, max_steps, resetting, obs, values, flags, motor, cycles_out, done,
        )  # fmt: skip
    return counts.sum()


def _vector_step_reference(theta, omega, pressure, target, action, max_pressure, omega_limit,
                           weights, dt, noise, noise_pos, noise_std, low, high, w_cmd, cycles,
                           elapsed, max_steps, resetting):  # fmt: skip
    """Plain numpy form of :func:`_vector_step` (no resets in between): returns (elapsed after,
    noise_pos after, obs, values, flags, motor, cycles_out, done)."""
    theta, omega, pressure = (np.asarray(x, dtype=np.float64) for x in (theta, omega, pressure))
    f, p = theta.shape[1], pressure.shape[1]
    finite = (np.isfinite(theta).all(1) & np.isfinite(omega).all(1)
              & np.isfinite(pressure).all(1))  # fmt: skip
    with np.errstate(invalid="ignore"):
        e = np.where(finite, np.abs(theta - target).sum(1) / f, 0.0)
        spread = np.where(finite, theta.max(1) - theta.min(1), 0.0)
        over = (np.isfinite(pressure) & (pressure >= max_pressure)).any(1)
        fast = (np.abs(omega) > omega_limit).any(1)
    u = (action * action).sum(1) / p
    bad = fast | ~finite
    terms = np.stack([-weights[0] * dt * e, -weights[1] * dt * spread, -weights[2] * dt * u,
                      np.where(over, -weights[3], 0.0), np.where(bad, -weights[4], 0.0)])  # fmt: skip
    reward = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
    values = np.vstack([terms, reward, e, spread, np.zeros_like(e)])
    flags = np.stack([over | bad, np.zeros_like(over), over, bad])
    values[:8, resetting] = 0.0
    flags[0, resetting] = flags[2, resetting] = flags[3, resetting] = False
    elapsed = elapsed + 1
    raw = np.hstack([theta, omega, pressure, target])
    pos = np.array(noise_pos, copy=True)
    if noise.shape[0]:
        k = 2 * f + p
        raw[:, :k] += noise[np.arange(raw.shape[0]), pos, :] * noise_std
        pos += 1
    raw[np.isnan(raw)] = 0.0
    obs = np.minimum(np.maximum(raw.astype(np.float32), low), high)
    values[8] = elapsed * dt
    flags[1] = elapsed >= max_steps
    done = flags[0] | flags[1]
    motor = np.where(resetting[:, None], 0.0, w_cmd[:, :, 0])
    return elapsed, pos, obs, values, flags, motor, np.array(cycles), done


class RowGenerators:
    """The N generators of a vector environment, one per gripper, also as a numba typed list.

    Draws at a reset go through :func:`_draw_episodes`, one compiled call for all the rows being
    reset, in the order and with the algorithms of numpy's own ``standard_normal`` and
    ``random`` (numba implements numpy's); the generators' states advance exactly as they would
    under :meth:`GripperBatch.reset`'s per-row numpy calls. Making the typed list unboxes every
    generator (about 20 us each); it is made once per set of generators and again after
    unpickling (a typed list does not pickle).
    """

    def __init__(self, rngs: Sequence[np.random.Generator]):
        self.rngs = list(rngs)
        self._typed = None

    def __len__(self) -> int:
        return len(self.rngs)

    def __getitem__(self, i) -> np.random.Generator:
        return self.rngs[i]

    @property
    def typed(self):
        if self._typed is None:
            self._typed = _typed_generators(self.rngs)
        return self._typed

    def __getstate__(self):
        return {"rngs": self.rngs}

    def __setstate__(self, state):
        self.rngs = state["rngs"]
        self._typed = None


@njit(cache=True)
def _push_generator(lst, g):  # pragma: no cover - numba
    lst.append(g)


def _typed_generators(rngs):
    from numba import typed, typeof

    lst = typed.List.empty_list(typeof(rngs[0]))
    for g in rngs:
        _push_generator(lst, g)
    return lst


@njit(cache=True)
def _draw_episodes(gens, rows, xi, target, lo, hi, target_map, n_target_draws, draw_xi,
                   draw_target, noise, noise_pos, u):  # pragma: no cover - numba
    """The draws of a reset for ``rows``, row by row from ``gens[row]``, in
    :meth:`GripperBatch.reset`'s order: xi (F, 2) standard normal (if ``draw_xi``), targets
    ``lo + (hi - lo) * u`` from ``n_target_draws`` uniforms (if ``draw_target``; ``u`` is
    scratch), a block of sensor noise (if ``noise`` has rows; its cursor goes to 0)."""
    f = xi.shape[1]
    for k in range(rows.shape[0]):
        r = rows[k]
        g = gens[r]
        if draw_xi:
            for i in range(f):
                for c in range(2):
                    xi[r, i, c] = g.standard_normal()
        if draw_target:
            for q in range(n_target_draws):
                u[q] = g.random()
            for i in range(f):
                target[r, i] = lo + (hi - lo) * u[target_map[i]]
        if noise.shape[0] > 0:
            for q in range(noise.shape[1]):
                for c in range(noise.shape[2]):
                    noise[r, q, c] = g.standard_normal()
            noise_pos[r] = 0


def reset_options(options, settings: ControlSettings, n: int) -> tuple[np.ndarray | None, bool]:
    """Parse reset ``options``: ``"target"`` (rad; one angle, one per finger or, for a batch, one
    row per gripper) and ``"new_gripper"`` (bool). Returns (targets (n, F) or None, new_gripper).
    """
    if options is None:
        return None, False
    if not isinstance(options, Mapping):
        raise ValueError(f"options = {options!r}: give a dict (keys 'target', 'new_gripper')")
    unknown = set(options) - {"target", "new_gripper"}
    if unknown:
        raise ValueError(f"options: unknown key(s) {sorted(unknown)}; allowed: 'target', 'new_gripper'")
    new_gripper = options.get("new_gripper", False)
    if not isinstance(new_gripper, (bool, np.bool_)):
        raise ValueError(f"options['new_gripper'] = {new_gripper!r}: allowed True or False")
    target = options.get("target")
    if target is None:
        return None, bool(new_gripper)
    f = settings.n_fingers
    t = np.asarray(target, dtype=np.float64)
    if t.ndim == 2 and t.shape == (n, f):
        rows = t
    elif t.ndim <= 1:
        rows = np.broadcast_to(_checked_target(settings, t), (n, f))
    else:
        raise ValueError(
            f"options['target']: give one angle, {f} (one per finger) or ({n}, {f}); got shape "
            f"{t.shape}"
        )
    rows = np.array([_checked_target(settings, r) for r in rows]) if t.ndim == 2 else rows.copy()
    return rows, bool(new_gripper)


def _checked_target(settings: ControlSettings, t: np.ndarray) -> np.ndarray:
    try:
        return check_target(settings.arrays, t)
    except ConfigError as err:
        raise ConfigError(f"options['target']: {err}") from None


class GripperBatch:
    """N grippers of one config, their episode state and the arrays the kernel reads and writes.

    Shapes: N grippers, F fingers, P pumps. Everything the hot path needs is allocated here
    once; a step is one :func:`advance` call between two small compiled loops (action checks
    before, rewards after) that read the kernel's state and never integrate it, or, for the
    vector environment, all three in one compiled call per thread (:meth:`vector_step`).
    """

    def __init__(self, settings: ControlSettings, n: int):
        self.settings = s = settings
        self.n = n
        a = s.arrays
        f, p = a.n_fingers, a.n_pumps
        self.state = GripperState.initial(n, a)
        self.xi = np.zeros((n, f, 2))
        self.target = np.zeros((n, f))
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.w_cmd = np.zeros((n, p, 1))
        self.goal = np.zeros((n, p, 1))
        self._spread = np.zeros(0)  # advance's running max spread: not tracked (unused here)
        self._obs = np.zeros((n, s.obs_size), dtype=np.float32)
        self._rows = np.arange(n)
        self._target_map = a.pump_of if s.target_per == "pump" else np.arange(f)
        self._n_target_draws = p if s.target_per == "pump" else f
        n_noise = 2 * f + p
        if s.has_noise:
            self._noise = np.zeros((n, NOISE_BLOCK, n_noise))
            self._noise_pos = np.zeros(n, dtype=np.int64)
        else:
            self._noise = None
            self._noise_pos = None
        self._weights = np.array([s.reward_weights[t] for t in REWARD_TERMS])
        self._u = np.zeros(max(f, p))  # scratch of the target draws
        self.action = np.zeros((n, p))
        # packed results of a step, and named views of them
        self.values = np.zeros((n, len(VALUE_COLUMNS)))
        self.flags = np.zeros((n, len(FLAG_COLUMNS)), dtype=bool)
        self._bind_views()

    _VIEWS = ("terms", "reward", "tracking_error", "spread", "over_pressure", "unstable",
              "terminated")  # fmt: skip

    def _bind_views(self) -> None:
        k = len(REWARD_TERMS)
        self.terms = self.values[:, :k]
        self.reward = self.values[:, k]
        self.tracking_error = self.values[:, k + 1]
        self.spread = self.values[:, k + 2]
        self.over_pressure = self.flags[:, 0]
        self.unstable = self.flags[:, 1]
        self.terminated = self.flags[:, 2]

    def __getstate__(self):
        # views do not survive pickling as views; they are bound again on loading
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()

    # ------------------------------------------------------------------ reset
    def reset(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
              targets: np.ndarray | None = None, new_gripper: bool = False) -> None:  # fmt: skip
        """Start new episodes for ``rows`` (indices), drawing from ``rngs`` (one per row, or a
        :class:`RowGenerators` of all N grippers: the same draws, in one compiled call).

        Per row, in this order: parameter draws xi (F, 2) (standard normal, when domain
        randomisation is on), targets (``low + (high - low) * u`` with P or F uniform draws u in
        [0, 1), unless ``targets`` (len(rows), F) is given), the first block of sensor noise
        (standard normal, when noise is on). Softening (effective and completed cycles, the
        armed flags) carries over unless ``new_gripper``.
        """
        s = self.settings
        f = s.n_fingers
        lo, hi = s.target_range
        rows = np.asarray(rows, dtype=np.int64)
        if isinstance(rngs, RowGenerators):  # all rows' draws in one compiled call
            if targets is not None:
                self.target[rows] = targets
            noise = self._noise if self._noise is not None else _NO_NOISE
            pos = self._noise_pos if self._noise is not None else _NO_POS
            _draw_episodes(rngs.typed, rows, self.xi, self.target, lo, hi,
                           np.asarray(self._target_map, dtype=np.int64), self._n_target_draws,
                           s.domain_randomization, targets is None, noise, pos,
                           self._u)  # fmt: skip
            self._restart(rows, new_gripper)
            return
        rngs = list(rngs)
        # one generator call per row and quantity, gathered into one assignment each
        if s.domain_randomization:
            self.xi[rows] = np.stack([rng.standard_normal((f, 2)) for rng in rngs])
        if targets is None:
            u = np.stack([rng.random(self._n_target_draws) for rng in rngs])
            self.target[rows] = (lo + (hi - lo) * u)[:, self._target_map]
        else:
            self.target[rows] = targets
        if self._noise is not None:
            shape = self._noise.shape[1:]
            self._noise[rows] = np.stack([rng.standard_normal(shape) for rng in rngs])
            self._noise_pos[rows] = 0
        self._restart(rows, new_gripper)

    def _restart(self, rows: np.ndarray, new_gripper: bool) -> None:
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        st = self.state
        if new_gripper:
            st.reset_where(mask)
        else:
            st.reset_where(mask, n_eff=st.n_eff[mask], cycles=st.cycles[mask], armed=st.armed[mask])
        self.elapsed[mask] = 0

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray, rngs_of_rows=None) -> np.ndarray | None:
        """Advance every gripper by one control period under ``action`` (N, P).

        Actions are clipped to [-1, 1] component by component and zeroed inside the deadband; a
        NaN raises ValueError before anything moves. The step's quantities are left in
        :attr:`values` (N, 8; columns :data:`VALUE_COLUMNS`) and :attr:`flags` (N, 3; columns
        :data:`FLAG_COLUMNS`), with named views :attr:`terms` (N, 5), :attr:`reward`,
        :attr:`tracking_error` (rad, mean over fingers), :attr:`spread` (rad),
        :attr:`over_pressure`, :attr:`unstable`, :attr:`terminated`; :attr:`action` holds the
        applied actions and ``w_cmd[:, :, 0]`` the commanded motor speeds (rad/s).

        With ``rngs_of_rows`` (see :meth:`observe`) the observations of the new state are made in
        the same compiled call and returned (a view of an internal buffer); without, None.
        """
        s, st = self.settings, self.state
        a = s.arrays
        self.apply_actions(action)
        self.advance_period()
        if rngs_of_rows is None:
            _reward(st.theta, st.omega, st.pressure, self.target, self.action, a.max_pressure,
                    s.omega_limit, self._weights, s.control_period, self.values, self.flags,
                    self.elapsed)  # fmt: skip
            return None
        noise, pos = self._noise_for(rngs_of_rows)
        _reward_and_observe(
            st.theta, st.omega, st.pressure, self.target, self.action, a.max_pressure,
            s.omega_limit, self._weights, s.control_period, self.values, self.flags, self.elapsed,
            noise, pos, s.noise_std, s.obs_low, s.obs_high, self._obs,
        )  # fmt: skip
        return self._obs

    def apply_actions(self, action: np.ndarray, skip: np.ndarray = _NO_ROWS) -> None:
        """Clip ``action`` (N, P), apply the deadband and set the motor commands of the next
        :meth:`advance_period`; rows with ``skip[r]`` ((N,) bool) get action 0. A NaN raises
        ValueError naming it."""
        s = self.settings
        a = s.arrays
        bad = _prepare_inputs(action, skip, a.max_speed, a.stroke, s.action_deadband, self.action,
                              self.w_cmd, self.goal)  # fmt: skip
        self._raise_nan(bad)

    def _raise_nan(self, bad: int) -> None:
        if bad >= 0:
            r, j = divmod(bad, self.settings.n_pumps)
            where = f"action[{j}]" if self.n == 1 else f"action[{r}, {j}]"
            raise ValueError(f"{where} is NaN: allowed a value in [-1, 1] (larger ones are clipped)")

    def vector_step(self, action, noise, noise_pos, max_steps, resetting, obs, values, flags,
                    motor, cycles_out, done) -> int:
        """One step of every gripper, none being reset: :meth:`apply_actions`,
        :meth:`advance_period` and :func:`_vector_step` in one compiled call per thread, the
        batch split into block ranges as :func:`advance` splits it. The ranges run in a numba
        parallel region (a hand-over of microseconds) when
        :func:`softtwin.engine.rollout.parallel_region_begin` allows it, else on the engine's
        thread pool (tens of microseconds); a NaN action raises before anything changes. The
        results are the same, bit for bit, as those three calls in turn whatever the path;
        returns the number of rows done."""
        action = np.ascontiguousarray(action)
        self._raise_nan(_first_nan(action))
        s = self.settings
        a = s.arrays
        kargs = kernel_arguments(a, self.xi, self.state, self.w_cmd, self.goal, s.control_period,
                                 s.substeps, self._spread)  # fmt: skip
        tail = (a.max_speed, a.stroke, s.action_deadband, self.action, *kargs, self.target,
                a.max_pressure, s.omega_limit, self._weights, s.control_period, noise, noise_pos,
                s.noise_std, s.obs_low, s.obs_high, self.elapsed, max_steps, resetting, obs,
                values, flags, motor, cycles_out, done)  # fmt: skip
        bounds = split_bounds(self.n, 1)
        if bounds is None:
            return _vector_step_blocks(0, -(-self.n // BLOCK), action, *tail)
        if parallel_region_begin():  # a numba parallel region: a cheaper hand-over
            try:
                return int(_vector_step_parallel(np.array(bounds, dtype=np.int64), action, *tail))
            finally:
                parallel_region_end()
        return sum(run_split(bounds, lambda lo, hi: _vector_step_blocks(lo, hi, action, *tail)))

    def advance_period(self) -> None:
        """Advance every gripper by one control period under the commands set by
        :meth:`apply_actions` (one kernel call)."""
        s = self.settings
        advance(s.arrays, self.xi, self.state, self.w_cmd, self.goal, s.control_period,
                s.substeps, max_spread=self._spread)  # fmt: skip

    # ------------------------------------------------------------ observation
    def observe(self, rngs_of_rows) -> np.ndarray:
        """Observations (N, D) float32, sensor noise added, clipped to the bounds, NaN as 0.

        Returns a view of an internal buffer: copy it before handing it out. ``rngs_of_rows(rows)``
        gives the generators of ``rows``; it is called only when sensor noise is on and a row has
        used up its block of noise (the next block is drawn then).
        """
        s, st = self.settings, self.state
        noise, pos = self._noise_for(rngs_of_rows)
        _observe(st.theta, st.omega, st.pressure, self.target, noise, pos, s.noise_std,
                 s.obs_low, s.obs_high, self._obs)  # fmt: skip
        return self._obs

    def noise_for(self, rngs_of_rows):
        """(noise, cursors) of the next observation, refilling used-up blocks (see
        :meth:`observe`); empty arrays without sensor noise."""
        return self._noise_for(rngs_of_rows)

    def _noise_for(self, rngs_of_rows):
        if self._noise is None:
            return _NO_NOISE, _NO_POS
        self._refill_noise(rngs_of_rows)
        return self._noise, self._noise_pos

    def _refill_noise(self, rngs_of_rows) -> None:
        done = np.flatnonzero(self._noise_pos >= NOISE_BLOCK)
        if done.size == 0:
            return
        for i, rng in zip(done, rngs_of_rows(done)):
            self._noise[i] = rng.standard_normal(self._noise.shape[1:])
        self._noise_pos[done] = 0

    # ------------------------------------------------------------------- info
    def softening(self) -> np.ndarray:
        """Stiffness factor s(N) per gripper and finger (N, F)."""
        a = self.settings.arrays
        return softening_factor(self.state.n_eff, a.d_inf, a.n_c)

    def reset_info(self) -> dict[str, Any]:
        """What a reset reports per gripper: targets, completed cycles, softening factor."""
        return {
            "target": self.target.copy(),
            "cycles": self.state.cycles.copy(),
            "softening": self.softening(),
        }

    def softening_state(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (n_eff, cycles, armed) of ``rows``."""
        st = self.state
        return st.n_eff[rows].copy(), st.cycles[rows].copy(), st.armed[rows].copy()

    def restore_softening(self, rows: np.ndarray, saved) -> None:
        st = self.state
        st.n_eff[rows], st.cycles[rows], st.armed[rows] = saved


class OpenLoopGrasp:
    """The paper's constant-speed grasp command as a policy of the control environments.

    At the reset of an episode with targets ``target`` (F,) rad, every pump ``j`` is given
    ``n_j = round(travel_j / (speed * dt))`` control periods at ``speed`` and then stands still,
    ``travel_j`` being the motor travel that brings its nominal fingers to their target
    (:func:`softtwin.model.pump.travel_for_target`). So the motor stops at the control step
    nearest to where the paper's command stops it (a travel error of at most half a step,
    ``speed * dt / 2``); it never runs below ``speed``, which keeps the uncertainty of the fast
    motion. It ignores the observations: an open-loop baseline for learned policies.

    >>> import gymnasium as gym, softtwin
    >>> env = gym.make("softtwin/GripperControl-v0")
    >>> obs, info = env.reset(seed=0)
    >>> policy = OpenLoopGrasp(env.unwrapped.settings, speed=6.283185307179586)
    >>> policy.reset(info["target"])
    >>> float(policy(obs)[0])
    1.0
    """

    def __init__(self, settings: ControlSettings, speed: float):
        a = settings.arrays
        vmax = a.max_speed
        if not math.isfinite(speed) or speed <= 0 or np.any(speed > vmax * (1 + 1e-12)):
            raise ConfigError(f"speed = {speed!r} rad/s: allowed 0 < speed <= max_speed = "
                              f"{float(vmax.min()):.6g}")  # fmt: skip
        frac = float(speed) / vmax
        if np.any(frac < settings.action_deadband):
            raise ConfigError(f"speed = {speed!r} rad/s: inside the action deadband "
                              f"({settings.action_deadband} of max_speed), the motor would not move")  # fmt: skip
        self.settings = settings
        self.speed = float(speed)
        self._action = frac.astype(np.float32)
        self._zero = np.zeros(a.n_pumps, dtype=np.float32)
        self.steps = np.zeros(a.n_pumps, dtype=np.int64)
        self._k = 0

    def reset(self, target) -> None:
        """Plan the episode for ``target`` (one angle or one per finger, rad)."""
        from ..model.pump import travel_for_target

        travel = travel_for_target(self.settings.arrays, target)
        self.steps = np.rint(travel / (self.speed * self.settings.control_period)).astype(np.int64)
        self._k = 0

    def __call__(self, obs=None) -> np.ndarray:
        """The action of the next step (the observation is not used)."""
        out = np.where(self._k < self.steps, self._action, self._zero)
        self._k += 1
        return out


@dataclass
class EpisodeStats:
    """Per-episode results of :func:`evaluate_policy`, arrays (episodes,)."""

    seeds: np.ndarray
    episode_return: np.ndarray  # sum of rewards
    final_tracking_error: np.ndarray  # rad, mean over fingers and over the last ``tail`` steps
    max_spread_deg: np.ndarray  # largest finger spread (max minus min angle) of the episode
    cycles: np.ndarray  # (episodes, F) completed cycles at the start of each episode

    def summary(self) -> dict[str, float]:
        """Means over the episodes (and the standard error of the mean return)."""
        n = self.episode_return.size
        sem = float(self.episode_return.std(ddof=1) / math.sqrt(n)) if n > 1 else float("nan")
        return {
            "episodes": int(n),
            "mean_return": float(self.episode_return.mean()),
            "sem_return": sem,
            "final_tracking_error_rad": float(self.final_tracking_error.mean()),
            "max_spread_deg": float(self.max_spread_deg.mean()),
        }


def evaluate_policy(env, policy, seeds, *, new_gripper_each: bool = True, tail: int = 40) -> EpisodeStats:
    """Run one episode per seed of a control environment with ``policy`` and measure it.

    Parameters
    ----------
    env
        A ``softtwin/GripperControl-v0`` environment (from ``gymnasium.make``, so that it
        truncates).
    policy
        ``policy(obs) -> action``; if it has a ``reset(target)`` method (as
        :class:`OpenLoopGrasp`), that is called with the episode's targets after each reset.
    seeds
        One reset seed per episode; the same seeds give every policy the same parameter draws
        and targets.
    new_gripper_each
        True: every episode starts with a fresh gripper. False: the first does and the gripper
        then ages over the episodes (softening carries across resets), the environment's
        default behaviour.
    tail
        Steps at the end of an episode over which the final tracking error is averaged.
    """
    seeds = [int(s) for s in seeds]
    n_f = env.unwrapped.settings.n_fingers
    ret = np.zeros(len(seeds))
    err = np.zeros(len(seeds))
    spread = np.zeros(len(seeds))
    cycles = np.zeros((len(seeds), n_f), dtype=np.int64)
    for k, seed in enumerate(seeds):
        fresh = new_gripper_each or k == 0
        obs, info = env.reset(seed=seed, options={"new_gripper": True} if fresh else None)
        cycles[k] = info["cycles"]
        if hasattr(policy, "reset"):
            policy.reset(info["target"])
        errors, worst, total, done = [], 0.0, 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(policy(obs))
            total += reward
            errors.append(info["tracking_error"])
            worst = max(worst, info["spread"])
            done = terminated or truncated
        ret[k] = total
        err[k] = float(np.mean(errors[-tail:]))
        spread[k] = math.degrees(worst)
    return EpisodeStats(np.array(seeds), ret, err, spread, cycles)
