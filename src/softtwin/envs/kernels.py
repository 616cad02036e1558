"""TODO-DOC"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from softtwin.engine.kernel import BLOCK, rollout_blocks
from softtwin.envs.settings import REWARD_TERMS

_NO_NOISE = np.zeros((0, 1, 1))


_NO_POS = np.zeros(0, dtype=np.int64)


_NO_ROWS = np.zeros(0, dtype=bool)


@njit(cache=True)
def _prepare_inputs(
    action, skip, max_speed, stroke, deadband, clipped, w_cmd, goal
):  # pragma: no cover - numba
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
    t0 = -weights[0] * dt * e
    t1 = -weights[1] * dt * (hi - lo)
    t2 = -weights[2] * dt * u
    t3 = -weights[3] if o else 0.0
    t4 = -weights[4] if bad else 0.0
    return t0, t1, t2, t3, t4, e, hi - lo, o, bad


@njit(cache=True, inline="always")
def _reward_rows(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    values,
    flags,
    elapsed,
):  # pragma: no cover - numba
    """Per gripper: the five weighted reward terms, their sum, the tracking error and finger
    spread (rad) into ``values`` (N, 8); the two terminal events and their union into ``flags``
    (N, 3); count the step in ``elapsed``."""
    n = theta.shape[0]
    for r in range(n):
        t0, t1, t2, t3, t4, e, spread, o, bad = _reward_row(
            theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt
        )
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
def _reward(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    values,
    flags,
    elapsed,
):  # pragma: no cover - numba
    _reward_rows(
        theta,
        omega,
        pressure,
        target,
        action,
        max_pressure,
        omega_limit,
        weights,
        dt,
        values,
        flags,
        elapsed,
    )


@njit(cache=True)
def _observe(
    theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs
):  # pragma: no cover - numba
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)


@njit(cache=True)
def _reward_and_observe(
    theta,
    omega,
    pressure,
    target,
    action,
    max_pressure,
    omega_limit,
    weights,
    dt,
    values,
    flags,
    elapsed,
    noise,
    noise_pos,
    noise_std,
    low,
    high,
    obs,
):  # pragma: no cover - numba
    """:func:`_reward_rows` then :func:`_observe_rows` in one call (one dispatch per step)."""
    _reward_rows(
        theta,
        omega,
        pressure,
        target,
        action,
        max_pressure,
        omega_limit,
        weights,
        dt,
        values,
        flags,
        elapsed,
    )
    _observe_rows(theta, omega, pressure, target, noise, noise_pos, noise_std, low, high, obs)


#: Rows of the float block of a vector step (:func:`_vector_step`): the five weighted reward
#: terms, then these.
VECTOR_VALUE_ROWS = tuple(f"reward_{t}" for t in REWARD_TERMS) + (
    "reward",
    "tracking_error",
    "spread",
    "time",
)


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
    return (
        np.empty((n, d), dtype=np.float32),
        np.empty((len(VECTOR_VALUE_ROWS), m))[:, :n],
        np.empty((len(VECTOR_FLAG_ROWS), m), dtype=bool)[:, :n],
        np.empty((n, p)),
        np.empty((n, f), dtype=np.int64),
    )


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
    """Phase 1 of a vector step (after the kernel): per gripper the reward terms, their sum,
    tracking error and spread into rows 0-7 of ``values`` (9, N), terminated, over_pressure and
    unstable into rows 0, 2, 3 of ``flags`` (4, N); count the step in ``elapsed``. Grippers with
    ``resetting[r]`` report zeros and False (their step is discarded)."""
    for r in range(theta.shape[0]):
        t0, t1, t2, t3, t4, e, spread, o, bad = _reward_row(
            theta, omega, pressure, target, action, r, max_pressure, omega_limit, weights, dt
        )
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
):  # pragma: no cover - numba
    """Both phases of a vector step in one call (a step without resets): returns the number of
    rows done."""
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
    return _vector_step(
        theta[lo:hi],
        omega[lo:hi],
        pressure[lo:hi],
        target[lo:hi],
        a,
        max_pressure,
        omega_limit,
        weights,
        dt,
        noise[lo:hi] if with_noise else noise,
        noise_pos[lo:hi] if with_noise else noise_pos,
        noise_std,
        low,
        high,
        w,
        cycles[lo:hi],
        elapsed[lo:hi],
        max_steps,
        resetting[lo:hi],
        obs[lo:hi],
        values[:, lo:hi],
        flags[:, lo:hi],
        motor[lo:hi],
        cycles_out[lo:hi],
        done[lo:hi],
    )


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
    terms = np.stack(
        [
            -weights[0] * dt * e,
            -weights[1] * dt * spread,
            -weights[2] * dt * u,
            np.where(over, -weights[3], 0.0),
            np.where(bad, -weights[4], 0.0),
        ]
    )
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
