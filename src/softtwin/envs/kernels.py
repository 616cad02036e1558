"""The compiled loops of a control environment's step, around the engine's kernel.

This module owns what a step of ``softtwin/GripperControl-v0`` computes besides the physics:
checking, clipping and scaling the actions into motor commands, the reward terms and the
terminations, the observations with their sensor noise, and the layout of a step's outputs
(:data:`VALUE_ROWS`, :data:`FLAG_ROWS` and their indices, :class:`StepArrays`). The loops read
the kernel's state and never integrate it; the one call into the physics is
:func:`softtwin.engine.kernel.rollout_blocks`, compiled into :func:`_vector_step_blocks`. Each
compiled loop has a plain numpy form (``*_reference``) that the tests compare it with.

The single and the vector environment write the same layout: a float block ``values`` and a bool
block ``flags`` of shape (K, N), one row per named quantity and one column per gripper, so that
each quantity of N grippers is one contiguous row (the vector environment hands the rows out in
its ``info``). Compiled code indexes them through the module constants below, which numba
freezes into the compiled loops.
"""

from __future__ import annotations

import sys
from typing import NamedTuple

import numpy as np
from numba import njit, prange

from softtwin.engine.kernel import BLOCK, rollout_blocks
from softtwin.envs.settings import REWARD_TERMS

__all__ = [
    "VALUE_ROWS",
    "FLAG_ROWS",
    "STEP_INFO_KEYS",
    "StepArrays",
    "StepArrayPool",
    "step_info",
]

# ----------------------------------------------------------------- layout of a step's outputs

#: Rows of a step's float block ``values``: the weighted reward terms (in
#: :data:`~softtwin.envs.settings.REWARD_TERMS` order), their sum, the tracking error (rad, mean
#: over fingers), the finger spread (rad) and the time since the reset (s).
VALUE_ROWS = tuple(f"reward_{t}" for t in REWARD_TERMS) + (
    "reward",
    "tracking_error",
    "spread",
    "time",
)

#: Rows of a step's bool block ``flags``: terminated (over_pressure or unstable), truncated (the
#: vector environment's own time limit), and the two terminal events.
FLAG_ROWS = ("terminated", "truncated", "over_pressure", "unstable")

# Indices of the reward terms, both in the reward weights and in VALUE_ROWS.
R_TRACKING = REWARD_TERMS.index("tracking")
R_SPREAD = REWARD_TERMS.index("spread")
R_EFFORT = REWARD_TERMS.index("effort")
R_OVER_PRESSURE = REWARD_TERMS.index("over_pressure")
R_UNSTABLE = REWARD_TERMS.index("unstable")
N_TERMS = len(REWARD_TERMS)

# Indices of the other rows of ``values`` and of the rows of ``flags``.
V_REWARD = VALUE_ROWS.index("reward")
V_TRACKING_ERROR = VALUE_ROWS.index("tracking_error")
V_SPREAD = VALUE_ROWS.index("spread")
V_TIME = VALUE_ROWS.index("time")
N_VALUES = len(VALUE_ROWS)
F_TERMINATED = FLAG_ROWS.index("terminated")
F_TRUNCATED = FLAG_ROWS.index("truncated")
F_OVER_PRESSURE = FLAG_ROWS.index("over_pressure")
F_UNSTABLE = FLAG_ROWS.index("unstable")
N_FLAGS = len(FLAG_ROWS)

#: Keys of the ``info`` of a step, in the order both environments write them.
STEP_INFO_KEYS = tuple(f"reward_{t}" for t in REWARD_TERMS) + (
    "tracking_error",
    "spread",
    "over_pressure",
    "unstable",
    "motor_speed",
    "time",
    "cycles",
)


class StepArrays(NamedTuple):
    """The output arrays of one step of N grippers (D observation entries, P pumps, F fingers).

    Attributes
    ----------
    obs : numpy.ndarray
        (N, D) float32 observations.
    values : numpy.ndarray
        (K, N) float64, rows :data:`VALUE_ROWS` (rad s for the rate terms, rad, s).
    flags : numpy.ndarray
        (K, N) bool, rows :data:`FLAG_ROWS`.
    motor : numpy.ndarray
        (N, P) commanded motor speeds, rad/s (0 for a gripper being reset).
    cycles : numpy.ndarray
        (N, F) int64 completed cycles of each finger.
    """

    obs: np.ndarray
    values: np.ndarray
    flags: np.ndarray
    motor: np.ndarray
    cycles: np.ndarray

    @classmethod
    def empty(cls, n: int, d: int, p: int, f: int) -> StepArrays:
        """Fresh (uninitialised) arrays for N grippers, D observation entries, P pumps and F
        fingers.

        Every array is C-contiguous: the compiled step writes each row of ``values`` and
        ``flags`` in one vectorised loop, which needs the rows' stride known when it compiles.

        Parameters
        ----------
        n, d, p, f : int
            Grippers, observation entries, pumps and fingers.
        """
        return cls(
            np.empty((n, d), dtype=np.float32),
            np.empty((N_VALUES, n)),
            np.empty((N_FLAGS, n), dtype=bool),
            np.empty((n, p)),
            np.empty((n, f), dtype=np.int64),
        )


class StepArrayPool:
    """Fresh-looking :class:`StepArrays` for every step of N grippers without fresh memory for
    every step.

    All five arrays of a step are views of one buffer. A buffer is used again only when no
    array of the step it served is alive any more (its reference count shows nothing but the
    pool holds it): a caller who keeps any array of a step (``obs``, a row of ``info``, ...)
    keeps its numbers, and the next step gets another buffer. A caller who drops them, as a
    training loop does after copying them into its own buffers, gets the same memory back
    instead of pages the system must map and zero (for 4096 grippers about half a megabyte a
    step, some 15 us). At most :attr:`SIZE` buffers are kept; when all are in use a new one
    replaces the oldest.

    Parameters
    ----------
    n, d, p, f : int
        Grippers, observation entries, pumps and fingers (as :meth:`StepArrays.empty`).
    """

    #: Buffers kept for reuse.
    SIZE = 2
    #: References to a free buffer seen by ``sys.getrefcount`` in :meth:`take`: the pool's
    #: list, the loop variable and the call's argument, besides its views' references.
    _FREE_REFS = 3
    #: References to a free view: the pool's tuple of them (itself free: the pool's list, the
    #: local name and the argument, as a buffer), the loop variable and the argument.
    _FREE_VIEW_REFS = 3

    def __init__(self, n: int, d: int, p: int, f: int):
        sizes = (n * d * 4, N_VALUES * n * 8, N_FLAGS * n, n * p * 8, n * f * 8)
        self._offsets = []
        total = 0
        for size in sizes:
            self._offsets.append(total)
            total += -(-size // 64) * 64  # each array starts 64 bytes after the previous one
        self._shape = (n, d, p, f)
        self._nbytes = total
        self._buffers: list[np.ndarray] = []
        # each buffer's arrays, made once (building five views costs about 5 us a step)
        self._views_of: list[StepArrays] = []

    def take(self) -> StepArrays:
        """The arrays of the next step, in a buffer no live array uses (uninitialised)."""
        for k in range(len(self._buffers)):  # (not zip: its kept result tuple would count)
            buf, views = self._buffers[k], self._views_of[k]
            if (
                sys.getrefcount(buf) <= self._FREE_REFS + len(views)
                and sys.getrefcount(views) <= self._FREE_REFS
                and all(sys.getrefcount(v) <= self._FREE_VIEW_REFS for v in views)
            ):
                return views
        # the buffer itself, not a view of it: numpy points every view at the array owning the
        # memory, so this array's count is the one that sees them (a row of ``values`` a
        # caller keeps counts there; ``obs`` itself counts on its own view, kept here)
        buf = np.empty(self._nbytes, dtype=np.uint8)
        if len(self._buffers) >= self.SIZE:
            self._buffers.pop(0)
            self._views_of.pop(0)
        views = self._views(buf)
        self._buffers.append(buf)
        self._views_of.append(views)
        return views

    def __getstate__(self):
        return {**self.__dict__, "_buffers": [], "_views_of": []}  # scratch: not worth pickling

    def _views(self, buf: np.ndarray) -> StepArrays:
        n, d, p, f = self._shape
        o = self._offsets
        return StepArrays(
            buf[o[0] : o[0] + n * d * 4].view(np.float32).reshape(n, d),
            buf[o[1] : o[1] + N_VALUES * n * 8].view(np.float64).reshape(N_VALUES, n),
            buf[o[2] : o[2] + N_FLAGS * n].view(np.bool_).reshape(N_FLAGS, n),
            buf[o[3] : o[3] + n * p * 8].view(np.float64).reshape(n, p),
            buf[o[4] : o[4] + n * f * 8].view(np.int64).reshape(n, f),
        )


def step_info(values, flags, motor, cycles) -> dict:
    """The ``info`` of a step from its outputs, keys in :data:`STEP_INFO_KEYS` order.

    Parameters
    ----------
    values, flags : sequence
        Indexed by row of :data:`VALUE_ROWS` and :data:`FLAG_ROWS`: the blocks of
        :class:`StepArrays` (each entry then an (N,) row) or one gripper's column as a list.
    motor, cycles
        Commanded motor speeds (rad/s) and completed cycles, as they go into ``info``.
    """
    # a literal, not a loop over REWARD_TERMS: this runs at every step of the single environment
    return {
        "reward_tracking": values[R_TRACKING],
        "reward_spread": values[R_SPREAD],
        "reward_effort": values[R_EFFORT],
        "reward_over_pressure": values[R_OVER_PRESSURE],
        "reward_unstable": values[R_UNSTABLE],
        "tracking_error": values[V_TRACKING_ERROR],
        "spread": values[V_SPREAD],
        "over_pressure": flags[F_OVER_PRESSURE],
        "unstable": flags[F_UNSTABLE],
        "motor_speed": motor,
        "time": values[V_TIME],
        "cycles": cycles,
    }


# ------------------------------------------------------------------------ compiled loops

# Empty stand-ins for "no sensor noise" and "no rows skipped" (one compiled signature).
_NO_NOISE = np.zeros((0, 1, 1))
_NO_POS = np.zeros(0, dtype=np.int64)
_NO_ROWS = np.zeros(0, dtype=bool)


@njit(cache=True, inline="always")
def _command(a, max_speed, stroke, deadband):  # pragma: no cover - numba
    """(clipped action, motor speed rad/s, travel goal rad) of one action entry."""
    a = min(max(a, -1.0), 1.0)
    a = 0.0 if abs(a) < deadband else a
    w = a * max_speed
    return a, w, (stroke if w > 0.0 else 0.0)


@njit(cache=True)
def _prepare_inputs(
    action, skip, max_speed, stroke, deadband, clipped, w_cmd, goal
):  # pragma: no cover - numba
    """Clip actions (N, P) to [-1, 1], zero them inside the deadband, into ``clipped``; scale
    them to motor speeds and travel goals (N, P, 1); return the flat index of the first NaN
    action, or -1 (with a NaN the outputs are to be discarded). Rows with ``skip[r]`` (``skip``
    (N,) bool, or empty for none) get action 0 whatever was given (NaN included): the rows of a
    step that resets them.

    Pump by pump over the rows, without branches (NaNs are counted, and located only when there
    is one), so that the loops vectorise: a third of the time of a row-by-row loop that stops at
    the first NaN."""
    n, p = action.shape
    with_skip = skip.shape[0] > 0
    n_nan = 0
    for j in range(p):
        m_j, s_j = max_speed[j], stroke[j]
        # two copies of the loop rather than a test of with_skip in it (a branch)
        if with_skip:
            for r in range(n):
                a = 0.0 if skip[r] else action[r, j]
                n_nan += 1 if a != a else 0
                clipped[r, j], w_cmd[r, j, 0], goal[r, j, 0] = _command(a, m_j, s_j, deadband)
        else:
            for r in range(n):
                a = action[r, j]
                n_nan += 1 if a != a else 0
                clipped[r, j], w_cmd[r, j, 0], goal[r, j, 0] = _command(a, m_j, s_j, deadband)
    if n_nan == 0:
        return -1
    for r in range(n):
        for j in range(p):
            a = 0.0 if (with_skip and skip[r]) else action[r, j]
            if a != a:
                return r * p + j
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


@njit(cache=True)
def _reward_row(
    theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt
):  # pragma: no cover - numba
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
    t0 = -weights[R_TRACKING] * dt * e
    t1 = -weights[R_SPREAD] * dt * (hi - lo)
    t2 = -weights[R_EFFORT] * dt * u
    t3 = -weights[R_OVER_PRESSURE] if o else 0.0
    t4 = -weights[R_UNSTABLE] if bad else 0.0
    return t0, t1, t2, t3, t4, e, hi - lo, o, bad


@njit(cache=True, inline="always")
def _observe_rows(
    theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs
):  # pragma: no cover - numba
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
def _observe(
    theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs
):  # pragma: no cover - numba
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)


@njit(cache=True, inline="always")
def _write_reward_row(
    values, flags, r, skip, e, spread, u, over, bad, w_track, w_spread, w_effort, w_over,
    w_unstable,
):  # fmt: skip  # pragma: no cover - numba
    """Gripper ``r``'s reward terms (the weights already scaled by -dt, or by -1 for the two
    events), their sum, tracking error and spread into ``values`` and terminated,
    over_pressure and unstable into ``flags``; a gripper that is ``skip`` (resetting) reports
    zeros and False, its time row untouched. The step that resets rows writes its rows through
    it; :func:`_step_lanes` computes the same operations in the same order, so the numbers of
    the two steps are the same bit for bit."""
    t0 = w_track * e
    t1 = w_spread * spread
    t2 = w_effort * u
    t3 = w_over if over else 0.0
    t4 = w_unstable if bad else 0.0
    if skip:
        for k in range(N_VALUES):
            if k != V_TIME:
                values[k, r] = 0.0
        flags[F_TERMINATED, r] = False
        flags[F_OVER_PRESSURE, r] = False
        flags[F_UNSTABLE, r] = False
    else:
        values[R_TRACKING, r] = t0
        values[R_SPREAD, r] = t1
        values[R_EFFORT, r] = t2
        values[R_OVER_PRESSURE, r] = t3
        values[R_UNSTABLE, r] = t4
        values[V_REWARD, r] = t0 + t1 + t2 + t3 + t4
        values[V_TRACKING_ERROR, r] = e
        values[V_SPREAD, r] = spread
        flags[F_TERMINATED, r] = over or bad
        flags[F_OVER_PRESSURE, r] = over
        flags[F_UNSTABLE, r] = bad


@njit(cache=True, inline="always")
def _vector_reward_rows(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    elapsed,
    resetting,
    values,
    flags,
):  # pragma: no cover - numba
    """Phase 1 of a step (after the kernel): per gripper the reward terms, their sum, the
    tracking error and the spread into ``values`` (every row of :data:`VALUE_ROWS` but time),
    terminated, over_pressure and unstable into ``flags``; count the step in ``elapsed``.
    Grippers with ``resetting[r]`` report zeros and False (their step is discarded).

    The numbers of :func:`_reward_row`, gripper by gripper and bit for bit (the same operations
    in the same order), computed finger by finger and pump by pump over all grippers: loops
    over the grippers vectorise, a gripper's few fingers do not."""
    n, f = theta.shape
    p = pressure.shape[1]
    err = np.zeros(n)
    lo = np.full(n, np.inf)
    hi = np.full(n, -np.inf)
    finite = np.ones(n, dtype=np.bool_)
    fast = np.zeros(n, dtype=np.bool_)
    for i in range(f):
        for r in range(n):
            th = theta[r, i]
            om = omega[r, i]
            finite[r] = finite[r] and np.isfinite(th) and np.isfinite(om)
            err[r] += abs(th - target[r, i])
            lo[r] = min(lo[r], th)
            hi[r] = max(hi[r], th)
            fast[r] = fast[r] or abs(om) > omega_limit
    effort = np.zeros(n)
    over = np.zeros(n, dtype=np.bool_)
    for j in range(p):
        pmax = max_pressure[j]
        for r in range(n):
            pj = pressure[r, j]
            ok = np.isfinite(pj)
            finite[r] = finite[r] and ok
            over[r] = over[r] or (ok and pj >= pmax)
            effort[r] += action[r, j] * action[r, j]
    w_track = -weights[R_TRACKING] * dt
    w_spread = -weights[R_SPREAD] * dt
    w_effort = -weights[R_EFFORT] * dt
    w_over = -weights[R_OVER_PRESSURE]
    w_unstable = -weights[R_UNSTABLE]
    for r in range(n):
        e = err[r] / f
        u = effort[r] / p
        fin = finite[r]
        e = e if fin else 0.0
        spread = (hi[r] - lo[r]) if fin else 0.0
        o = over[r]
        bad = fast[r] or not fin
        elapsed[r] += 1
        _write_reward_row(
            values, flags, r, resetting[r], e, spread, u, o, bad, w_track, w_spread, w_effort,
            w_over, w_unstable,
        )  # fmt: skip


@njit(cache=True, inline="always")
def _vector_observe_rows(
    theta,
    omega,
    pressure,
    target,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    w_cmd,
    cycles,
    elapsed,
    max_steps,
    dt,
    resetting,
    obs,
    values,
    flags,
    motor,
    cycles_out,
    done,
):  # pragma: no cover - numba
    """Phase 2 of a step (after any resets): observations into ``obs`` (N, D), the time (s)
    and truncation rows of ``values`` and ``flags``, the commanded motor speeds
    (N, P; 0 for ``resetting`` rows) and completed cycles (N, F); ``done[r]`` = terminated or
    truncated (the rows the next step resets). Returns how many are done."""
    n, f = theta.shape
    p = pressure.shape[1]
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)
    n_done = 0
    for r in range(n):
        t = elapsed[r]
        values[V_TIME, r] = t * dt
        trunc = t >= max_steps
        flags[F_TRUNCATED, r] = trunc
        d = flags[F_TERMINATED, r] or trunc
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
def _vector_rewards(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    elapsed,
    resetting,
    values,
    flags,
):  # pragma: no cover - numba
    _vector_reward_rows(
        theta,
        omega,
        pressure,
        target,
        action,
        max_pressure,
        omega_limit,
        weights,
        dt,
        elapsed,
        resetting,
        values,
        flags,
    )


@njit(cache=True)
def _vector_observe(
    theta,
    omega,
    pressure,
    target,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    w_cmd,
    cycles,
    elapsed,
    max_steps,
    dt,
    resetting,
    obs,
    values,
    flags,
    motor,
    cycles_out,
    done,
):  # pragma: no cover - numba
    return _vector_observe_rows(
        theta,
        omega,
        pressure,
        target,
        noise,
        noise_pos,
        noise_std,
        low,
        high,
        w_cmd,
        cycles,
        elapsed,
        max_steps,
        dt,
        resetting,
        obs,
        values,
        flags,
        motor,
        cycles_out,
        done,
    )


#: Rows of the scratch block of :func:`_step_lanes`, and the grippers it holds at a time (six
#: rows of 256 float64 stay in the 32 KB first-level cache between the loops that read them).
_L_E, _L_SPREAD, _L_U, _L_OVER, _L_BAD, _L_KEEP = range(6)
_LANES_CHUNK = 256


@njit(cache=True, inline="always")
def _step_lanes(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    w_cmd,
    cycles,
    elapsed,
    max_steps,
    resetting,
    obs,
    values,
    flags,
    col0,
    motor,
    cycles_out,
    done,
    f,
    p,
):  # pragma: no cover - numba
    """:func:`_vector_step` for ``f`` fingers and ``p`` pumps, in loops over the grippers that
    vectorise: for each gripper the operations of :func:`_vector_rewards` and
    :func:`_vector_observe` in their order, so the same numbers bit for bit.

    LLVM vectorises a loop only after runtime checks that its stores overlap none of its loads,
    and gives up when a loop would need more than a handful of them; a single pass over the
    grippers writes some twenty arrays and runs scalar. Here each loop writes one row: the
    per-gripper terms go first into a scratch block, which the output loops read, a chunk of
    :data:`_LANES_CHUNK` grippers at a time. The state is read through flat views
    (``theta.reshape(n * f)``), whose row stride is the constant ``f``, so that the loads are
    interleaved vector loads rather than gathers. ``values`` and ``flags`` are whole (K, M)
    blocks whose columns ``col0`` to ``col0 + n - 1`` are these grippers': a row of a column
    slice ``values[:, lo:hi]`` has a stride known only at run time and its loops stay scalar,
    ``values[k, lo:hi]`` is contiguous."""
    n = theta.shape[0]
    d = 3 * f + p
    theta_f = theta.reshape(n * f)
    omega_f = omega.reshape(n * f)
    target_f = target.reshape(n * f)
    pressure_f = pressure.reshape(n * p)
    action_f = action.reshape(n * p)
    obs_f = obs.reshape(n * d)
    sc = np.empty((6, _LANES_CHUNK))
    s_e, s_spread, s_u = sc[_L_E], sc[_L_SPREAD], sc[_L_U]
    s_over, s_bad, s_keep = sc[_L_OVER], sc[_L_BAD], sc[_L_KEEP]
    w_track = -weights[R_TRACKING] * dt
    w_spread = -weights[R_SPREAD] * dt
    w_effort = -weights[R_EFFORT] * dt
    w_over = -weights[R_OVER_PRESSURE]
    w_unstable = -weights[R_UNSTABLE]
    n_done = 0
    for a in range(0, n, _LANES_CHUNK):
        b = min(a + _LANES_CHUNK, n)
        m = b - a
        th, om, tg = theta_f[a * f : b * f], omega_f[a * f : b * f], target_f[a * f : b * f]
        pr, ac = pressure_f[a * p : b * p], action_f[a * p : b * p]
        res, el = resetting[a:b], elapsed[a:b]
        u0, u1 = col0 + a, col0 + b
        # the scratch rows, one loop each; s_bad holds "finite" until its own loop
        for r in range(m):
            finite = True
            for i in range(f):
                finite = finite & np.isfinite(th[r * f + i]) & np.isfinite(om[r * f + i])
            for j in range(p):
                finite = finite & np.isfinite(pr[r * p + j])
            s_bad[r] = 1.0 if finite else 0.0
        for r in range(m):
            err = 0.0
            for i in range(f):
                err += abs(th[r * f + i] - tg[r * f + i])
            s_e[r] = (err / f) if s_bad[r] == 1.0 else 0.0
        for r in range(m):
            th_lo = np.inf
            th_hi = -np.inf
            for i in range(f):
                th_lo = min(th_lo, th[r * f + i])
                th_hi = max(th_hi, th[r * f + i])
            s_spread[r] = (th_hi - th_lo) if s_bad[r] == 1.0 else 0.0
        for r in range(m):
            effort = 0.0
            for j in range(p):
                effort += ac[r * p + j] * ac[r * p + j]
            s_u[r] = effort / p
        for r in range(m):
            over = False
            for j in range(p):
                pj = pr[r * p + j]
                over = over | (np.isfinite(pj) & (pj >= max_pressure[j]))
            s_over[r] = 1.0 if over else 0.0
        for r in range(m):
            fast = False
            for i in range(f):
                fast = fast | (abs(om[r * f + i]) > omega_limit)
            s_bad[r] = 1.0 if (fast | (s_bad[r] == 0.0)) else 0.0
        for r in range(m):
            s_keep[r] = 0.0 if res[r] else 1.0
        # the reward rows (zeros for a gripper being reset), as _write_reward_row computes them
        row = values[R_TRACKING, u0:u1]
        for r in range(m):
            row[r] = (w_track * s_e[r]) if s_keep[r] == 1.0 else 0.0
        row = values[R_SPREAD, u0:u1]
        for r in range(m):
            row[r] = (w_spread * s_spread[r]) if s_keep[r] == 1.0 else 0.0
        row = values[R_EFFORT, u0:u1]
        for r in range(m):
            row[r] = (w_effort * s_u[r]) if s_keep[r] == 1.0 else 0.0
        row = values[R_OVER_PRESSURE, u0:u1]
        for r in range(m):
            row[r] = (w_over if s_over[r] == 1.0 else 0.0) if s_keep[r] == 1.0 else 0.0
        row = values[R_UNSTABLE, u0:u1]
        for r in range(m):
            row[r] = (w_unstable if s_bad[r] == 1.0 else 0.0) if s_keep[r] == 1.0 else 0.0
        row = values[V_REWARD, u0:u1]
        for r in range(m):
            t0 = w_track * s_e[r]
            t1 = w_spread * s_spread[r]
            t2 = w_effort * s_u[r]
            t3 = w_over if s_over[r] == 1.0 else 0.0
            t4 = w_unstable if s_bad[r] == 1.0 else 0.0
            row[r] = (t0 + t1 + t2 + t3 + t4) if s_keep[r] == 1.0 else 0.0
        row = values[V_TRACKING_ERROR, u0:u1]
        for r in range(m):
            row[r] = s_e[r] if s_keep[r] == 1.0 else 0.0
        row = values[V_SPREAD, u0:u1]
        for r in range(m):
            row[r] = s_spread[r] if s_keep[r] == 1.0 else 0.0
        for r in range(m):
            el[r] += 1
        row = values[V_TIME, u0:u1]
        for r in range(m):
            row[r] = el[r] * dt
        flag = flags[F_TERMINATED, u0:u1]
        for r in range(m):
            flag[r] = (s_keep[r] == 1.0) & ((s_over[r] == 1.0) | (s_bad[r] == 1.0))
        flag = flags[F_OVER_PRESSURE, u0:u1]
        for r in range(m):
            flag[r] = (s_keep[r] == 1.0) & (s_over[r] == 1.0)
        flag = flags[F_UNSTABLE, u0:u1]
        for r in range(m):
            flag[r] = (s_keep[r] == 1.0) & (s_bad[r] == 1.0)
        flag = flags[F_TRUNCATED, u0:u1]
        for r in range(m):
            flag[r] = el[r] >= max_steps
        dn = done[a:b]
        for r in range(m):
            term = (s_keep[r] == 1.0) & ((s_over[r] == 1.0) | (s_bad[r] == 1.0))
            dn[r] = term | (el[r] >= max_steps)
        for r in range(m):
            n_done += 1 if dn[r] else 0
    # observations column by column ([theta, omega, pressure, target], sensor noise on the
    # first three read at each gripper's cursor, NaN as 0, clipped)
    with_noise = noise.shape[0] > 0
    for c in range(d):
        if c < f:
            src, k, q = theta_f, c, f
        elif c < 2 * f:
            src, k, q = omega_f, c - f, f
        elif c < 2 * f + p:
            src, k, q = pressure_f, c - 2 * f, p
        else:
            src, k, q = target_f, c - 2 * f - p, f
        lo_c, hi_c = low[c], high[c]
        if with_noise and c < 2 * f + p:
            std_c = noise_std[c]
            for r in range(n):
                v = src[r * q + k] + noise[r, noise_pos[r], c] * std_c
                v = 0.0 if v != v else v
                obs_f[r * d + c] = min(max(np.float32(v), lo_c), hi_c)
        else:
            for r in range(n):
                v = src[r * q + k]
                v = 0.0 if v != v else v
                obs_f[r * d + c] = min(max(np.float32(v), lo_c), hi_c)
    if with_noise:
        for r in range(n):
            noise_pos[r] += 1
    motor_f = motor.reshape(n * p)
    for j in range(p):
        for r in range(n):
            motor_f[r * p + j] = 0.0 if resetting[r] else w_cmd[r, j, 0]
    c_in = cycles.reshape(n * f)
    c_out = cycles_out.reshape(n * f)
    for q in range(n * f):
        c_out[q] = c_in[q]
    return n_done


@njit(cache=True)
def _vector_step(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    w_cmd,
    cycles,
    elapsed,
    max_steps,
    resetting,
    obs,
    values,
    flags,
    motor,
    cycles_out,
    done,
    col0=0,
):  # pragma: no cover - numba
    """Both phases of a step in one call (a step without resets, or with ``resetting`` rows
    reported as :func:`_vector_rewards` reports them): the numbers of :func:`_vector_rewards`
    followed by :func:`_vector_observe`, bit for bit, in the vectorised loops of
    :func:`_step_lanes`, whose columns of ``values`` and ``flags`` start at ``col0``. The
    paper preset's sizes are compiled in as constants when they are the batch's (the loops
    over a gripper's fingers and pumps are then unrolled). Returns the number of rows done."""
    f = theta.shape[1]
    p = pressure.shape[1]
    if f == 2 and p == 1:
        return _step_lanes(
            theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt,
            noise, noise_pos, noise_std, low, high, w_cmd, cycles, elapsed, max_steps,
            resetting, obs, values, flags, col0, motor, cycles_out, done, 2, 1,
        )  # fmt: skip
    return _step_lanes(
        theta, omega, pressure, target, action, max_pressure, omega_limit, weights, dt, noise,
        noise_pos, noise_std, low, high, w_cmd, cycles, elapsed, max_steps, resetting, obs,
        values, flags, col0, motor, cycles_out, done, f, p,
    )  # fmt: skip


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


@njit(cache=True)
def _first_outside(flat, limit):  # pragma: no cover - numba
    """Index of the first entry of the 1-D ``flat`` that is not within [-limit, limit] (NaN
    included), or -1: one compiled pass where numpy's min and max take two (counted first in a
    loop that vectorises, located only when there is one)."""
    count = 0
    for k in range(flat.shape[0]):
        count += 0 if abs(flat[k]) <= limit else 1
    if count == 0:
        return -1
    for k in range(flat.shape[0]):
        if not abs(flat[k]) <= limit:
            return k
    return -1


@njit(cache=True, nogil=True)
def _vector_step_blocks(
    blk_lo,
    blk_hi,
    action,
    max_speed,
    stroke,
    deadband,
    clipped,
    pump_of,
    fpar,
    ppar,
    table,
    spar,
    xi,
    theta,
    omega,
    phi,
    pressure,
    direction,
    v_last,
    cycles,
    n_eff,
    armed,
    w_cmd,
    goal,
    k_dt,
    substeps,
    record,
    theta_out,
    p_out,
    w_out,
    max_spread,
    soft_key,
    soft,
    target,
    max_pressure,
    omega_limit,
    weights,
    dt,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    elapsed,
    max_steps,
    resetting,
    obs,
    values,
    flags,
    motor,
    cycles_out,
    done,
):  # pragma: no cover - numba
    """A whole step (no resets) for the grippers of kernel blocks ``blk_lo`` ..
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
    rollout_blocks(
        blk_lo,
        blk_hi,
        pump_of,
        fpar,
        ppar,
        table,
        spar,
        xi,
        theta,
        omega,
        phi,
        pressure,
        direction,
        v_last,
        cycles,
        n_eff,
        armed,
        w_cmd,
        goal,
        k_dt,
        substeps,
        record,
        theta_out,
        p_out,
        w_out,
        max_spread,
        soft_key,
        soft,
    )
    with_noise = noise.shape[0] > 0
    # the whole value and flag blocks, with these rows' first column: a row's slice of them is
    # contiguous, a row of a column slice values[:, lo:hi] is not known to be
    return _vector_step(
        theta[lo:hi], omega[lo:hi], pressure[lo:hi], target[lo:hi], a, max_pressure,
        omega_limit, weights, dt, noise[lo:hi] if with_noise else noise,
        noise_pos[lo:hi] if with_noise else noise_pos, noise_std, low, high, w,
        cycles[lo:hi], elapsed[lo:hi], max_steps, resetting[lo:hi], obs[lo:hi], values, flags,
        motor[lo:hi], cycles_out[lo:hi], done[lo:hi], lo,
    )  # fmt: skip


@njit(cache=True, nogil=True, parallel=True)
def _vector_step_parallel(
    bounds,
    action,
    max_speed,
    stroke,
    deadband,
    clipped,
    pump_of,
    fpar,
    ppar,
    table,
    spar,
    xi,
    theta,
    omega,
    phi,
    pressure,
    direction,
    v_last,
    cycles,
    n_eff,
    armed,
    w_cmd,
    goal,
    k_dt,
    substeps,
    record,
    theta_out,
    p_out,
    w_out,
    max_spread,
    soft_key,
    soft,
    target,
    max_pressure,
    omega_limit,
    weights,
    dt,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    elapsed,
    max_steps,
    resetting,
    obs,
    values,
    flags,
    motor,
    cycles_out,
    done,
):  # pragma: no cover - numba
    """:func:`_vector_step_blocks` for the block ranges ``bounds[c]`` .. ``bounds[c + 1]``, one
    per thread of a numba parallel region; returns the number of rows done."""
    n = bounds.shape[0] - 1
    counts = np.zeros(n, dtype=np.int64)
    for c in prange(n):
        counts[c] = _vector_step_blocks(
            bounds[c],
            bounds[c + 1],
            action,
            max_speed,
            stroke,
            deadband,
            clipped,
            pump_of,
            fpar,
            ppar,
            table,
            spar,
            xi,
            theta,
            omega,
            phi,
            pressure,
            direction,
            v_last,
            cycles,
            n_eff,
            armed,
            w_cmd,
            goal,
            k_dt,
            substeps,
            record,
            theta_out,
            p_out,
            w_out,
            max_spread,
            soft_key,
            soft,
            target,
            max_pressure,
            omega_limit,
            weights,
            dt,
            noise,
            noise_pos,
            noise_std,
            low,
            high,
            elapsed,
            max_steps,
            resetting,
            obs,
            values,
            flags,
            motor,
            cycles_out,
            done,
        )
    return counts.sum()


def _vector_step_reference(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    w_cmd,
    cycles,
    elapsed,
    max_steps,
    resetting,
):
    """Plain numpy form of :func:`_vector_step` (no resets in between): returns (elapsed after,
    noise_pos after, obs, values, flags, motor, cycles_out, done)."""
    theta, omega, pressure = (np.asarray(x, dtype=np.float64) for x in (theta, omega, pressure))
    f, p = theta.shape[1], pressure.shape[1]
    finite = np.isfinite(theta).all(1) & np.isfinite(omega).all(1) & np.isfinite(pressure).all(1)
    with np.errstate(invalid="ignore"):
        e = np.where(finite, np.abs(theta - target).sum(1) / f, 0.0)
        spread = np.where(finite, theta.max(1) - theta.min(1), 0.0)
        over = (np.isfinite(pressure) & (pressure >= max_pressure)).any(1)
        fast = (np.abs(omega) > omega_limit).any(1)
    u = (action * action).sum(1) / p
    bad = fast | ~finite
    terms = [None] * N_TERMS
    terms[R_TRACKING] = -weights[R_TRACKING] * dt * e
    terms[R_SPREAD] = -weights[R_SPREAD] * dt * spread
    terms[R_EFFORT] = -weights[R_EFFORT] * dt * u
    terms[R_OVER_PRESSURE] = np.where(over, -weights[R_OVER_PRESSURE], 0.0)
    terms[R_UNSTABLE] = np.where(bad, -weights[R_UNSTABLE], 0.0)
    n = theta.shape[0]
    values = np.zeros((N_VALUES, n))
    values[:N_TERMS] = terms
    values[V_REWARD] = terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
    values[V_TRACKING_ERROR] = e
    values[V_SPREAD] = spread
    flags = np.zeros((N_FLAGS, n), dtype=bool)
    flags[F_TERMINATED] = over | bad
    flags[F_OVER_PRESSURE] = over
    flags[F_UNSTABLE] = bad
    values[:, resetting] = 0.0
    flags[:, resetting] = False
    elapsed = elapsed + 1
    raw = np.hstack([theta, omega, pressure, target])
    pos = np.array(noise_pos, copy=True)
    if noise.shape[0]:
        k = 2 * f + p
        raw[:, :k] += noise[np.arange(raw.shape[0]), pos, :] * noise_std
        pos += 1
    raw[np.isnan(raw)] = 0.0
    obs = np.minimum(np.maximum(raw.astype(np.float32), low), high)
    values[V_TIME] = elapsed * dt
    flags[F_TRUNCATED] = elapsed >= max_steps
    done = flags[F_TERMINATED] | flags[F_TRUNCATED]
    motor = np.where(resetting[:, None], 0.0, w_cmd[:, :, 0])
    return elapsed, pos, obs, values, flags, motor, np.array(cycles), done
