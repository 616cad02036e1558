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
from numba import njit

from ..commands import check_target
from ..config import ConfigError, GripperConfig, load_config
from ..engine.rollout import GripperState, advance
from ..model.params import GripperArrays
from ..model.softening import softening_factor

__all__ = [
    "REWARD_TERMS",
    "DEFAULT_REWARD_WEIGHTS",
    "NOISE_CHANNELS",
    "NOISE_BLOCK",
    "ControlSettings",
    "make_settings",
    "GripperBatch",
    "check_actions",
    "reset_options",
    "observation_labels",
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

#: Batches smaller than this advance on one numba thread: a parallel region costs more than
#: it saves for a few grippers, and on a busy machine it can cost milliseconds.
PARALLEL_MIN_BATCH = 512

TARGET_MODES = ("pump", "finger")

_NO_NOISE = np.zeros((0, 1, 1))
_NO_POS = np.zeros(0, dtype=np.int64)


class _one_thread:
    """Run numba's parallel kernels of this thread on one thread, restoring the count after.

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
            try:
                v = float(value)
            except (TypeError, ValueError):
                v = float("nan")
            if not math.isfinite(v) or v < 0:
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
        try:
            v = float(value)
        except (TypeError, ValueError):
            v = float("nan")
        if not math.isfinite(v) or v < 0:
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
    """Actions as a float64 array of ``shape`` (a flat array of the right size is reshaped).

    Clipping and the NaN check happen in :meth:`GripperBatch.step`.
    """
    a = np.asarray(action, dtype=np.float64)
    if a.shape != shape:
        if a.size != math.prod(shape):
            raise ValueError(f"action: expected shape {shape[1:] if shape[0] == 1 else shape}; "
                             f"got {np.shape(action)}")  # fmt: skip
        a = a.reshape(shape)
    return a


@njit(cache=True)
def _prepare_inputs(action, max_speed, stroke, deadband, clipped, w_cmd,
                    goal):  # pragma: no cover - numba
    """Clip actions (N, P) to [-1, 1], zero them inside the deadband, into ``clipped``; scale
    them to motor speeds and travel goals (N, P, 1); return the flat index of the first NaN
    action, or -1."""
    n, p = action.shape
    for r in range(n):
        for j in range(p):
            a = action[r, j]
            if a != a:
                return r * p + j
            a = min(max(a, -1.0), 1.0)
            if abs(a) < deadband:
                a = 0.0
            clipped[r, j] = a
            w = a * max_speed[j]
            w_cmd[r, j, 0] = w
            goal[r, j, 0] = stroke[j] if w > 0.0 else 0.0
    return -1


@njit(cache=True)
def _reward_terms(theta, omega, pressure, target, action, max_pressure, omega_limit, weights,
                  dt, terms, reward, err, spread, over, unstable, terminated,
                  elapsed):  # pragma: no cover - numba
    """Per gripper: the five weighted reward terms (N, 5), their sum, the tracking error and
    finger spread (rad), the two terminal events and their union; count the step; in place."""
    n, f = theta.shape
    p = pressure.shape[1]
    for r in range(n):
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
        terms[r, 0] = -weights[0] * dt * e
        terms[r, 1] = -weights[1] * dt * (hi - lo)
        terms[r, 2] = -weights[2] * dt * u
        terms[r, 3] = -weights[3] if o else 0.0
        terms[r, 4] = -weights[4] if bad else 0.0
        reward[r] = terms[r, 0] + terms[r, 1] + terms[r, 2] + terms[r, 3] + terms[r, 4]
        err[r] = e
        spread[r] = hi - lo
        over[r] = o
        unstable[r] = bad
        terminated[r] = o or bad
        elapsed[r] += 1


@njit(cache=True)
def _observe(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high,
             obs):  # pragma: no cover - numba
    """Observation rows [theta, omega, pressure, target] with noise (when ``noise`` has rows),
    clipped to [low, high], NaN as 0, into ``obs`` (N, D) float32."""
    n, f = theta.shape
    p = pressure.shape[1]
    with_noise = noise.shape[0] > 0
    for r in range(n):
        for c in range(3 * f + p):
            if c < f:
                v = theta[r, c]
            elif c < 2 * f:
                v = omega[r, c - f]
            elif c < 2 * f + p:
                v = pressure[r, c - 2 * f]
            else:
                v = target[r, c - 2 * f - p]
            if with_noise and c < 2 * f + p:
                v += noise[r, noise_pos[r], c] * noise_std[c]
            if v != v:
                v = 0.0
            x = np.float32(v)
            obs[r, c] = min(max(x, low[c]), high[c])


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
    once; :meth:`step` does vectorised numpy work around one :func:`advance` call.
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
        self._spread = np.zeros(n)  # advance's running max spread (unused)
        self._serial = None
        self._obs = np.zeros((n, s.obs_size), dtype=np.float32)
        self._rows = np.arange(n)
        self._pump_of = a.pump_of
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
        self.action = np.zeros((n, p))
        self.terms = np.zeros((n, len(REWARD_TERMS)))
        self.reward = np.zeros(n)
        self.tracking_error = np.zeros(n)
        self.spread = np.zeros(n)
        self.over_pressure = np.zeros(n, dtype=bool)
        self.unstable = np.zeros(n, dtype=bool)
        self.terminated = np.zeros(n, dtype=bool)

    # ------------------------------------------------------------------ reset
    def reset(self, rows: np.ndarray, rngs: Sequence[np.random.Generator],
              targets: np.ndarray | None = None, new_gripper: bool = False) -> None:  # fmt: skip
        """Start new episodes for ``rows`` (indices), drawing from ``rngs`` (one per row).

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
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        st = self.state
        if new_gripper:
            st.reset_where(mask)
        else:
            st.reset_where(mask, n_eff=st.n_eff[mask], cycles=st.cycles[mask], armed=st.armed[mask])
        self.elapsed[mask] = 0

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray) -> np.ndarray:
        """Advance every gripper by one control period under ``action`` (N, P) float64.

        Actions are clipped to [-1, 1] component by component; a NaN raises ValueError before
        anything moves. Returns ``terminated`` (N,) bool (a view: copy before keeping it); the
        step's quantities are left in :attr:`terms` (N, 5: the weighted reward terms in the
        order of :data:`REWARD_TERMS`), :attr:`reward`, :attr:`tracking_error` (rad, mean over
        fingers), :attr:`spread` (rad), :attr:`over_pressure`, :attr:`unstable` and
        :attr:`action` (N, P, clipped); motor speeds are ``w_cmd[:, :, 0]`` (rad/s).
        """
        s, st = self.settings, self.state
        a = s.arrays
        bad = _prepare_inputs(action, a.max_speed, a.stroke, s.action_deadband, self.action,
                              self.w_cmd, self.goal)
        if bad >= 0:
            r, j = divmod(bad, s.n_pumps)
            where = f"action[{j}]" if self.n == 1 else f"action[{r}, {j}]"
            raise ValueError(f"{where} is NaN: allowed a value in [-1, 1] (larger ones are clipped)")
        self._advance()
        _reward_terms(
            st.theta, st.omega, st.pressure, self.target, self.action, a.max_pressure,
            s.omega_limit, self._weights, s.control_period, self.terms, self.reward,
            self.tracking_error, self.spread, self.over_pressure, self.unstable,
            self.terminated, self.elapsed,
        )  # fmt: skip
        return self.terminated

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_serial"] = None  # holds ctypes entry points; rebuilt on first use
        return state

    def _advance(self) -> None:
        s = self.settings
        args = (s.arrays, self.xi, self.state, self.w_cmd, self.goal, s.control_period, s.substeps)
        if self.n >= PARALLEL_MIN_BATCH:
            advance(*args, max_spread=self._spread)
            return
        if self._serial is None:
            self._serial = _one_thread()
        with self._serial:
            advance(*args, max_spread=self._spread)

    # ------------------------------------------------------------ observation
    def observe(self, rngs_of_rows) -> np.ndarray:
        """Observations (N, D) float32, sensor noise added, clipped to the bounds, NaN as 0.

        Returns a view of an internal buffer: copy it before handing it out. ``rngs_of_rows(rows)``
        gives the generators of ``rows``; it is called only when sensor noise is on and a row has
        used up its block of noise (the next block is drawn then).
        """
        s, st = self.settings, self.state
        if self._noise is not None:
            self._refill_noise(rngs_of_rows)
            noise, pos = self._noise, self._noise_pos
        else:
            noise, pos = _NO_NOISE, _NO_POS
        _observe(st.theta, st.omega, st.pressure, self.target, noise, pos, s.noise_std,
                 s.obs_low, s.obs_high, self._obs)  # fmt: skip
        if self._noise is not None:
            self._noise_pos += 1
        return self._obs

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
