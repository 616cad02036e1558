"""Pressure sources: the regulator's chamber pressure and the loading direction of a trace.

A pump of ``source = "regulator"`` takes a pressure set point u (kPa). Its chamber pressure
follows a first-order lag with a slew limit,

    dp/dt = clip((u - p) / tau, -rate_limit, rate_limit),

with ``tau = 0`` meaning no lag (p moves to u at the rate limit) and ``rate_limit = 0`` meaning
no limit (pure lag; with both zero p equals u). For a set point held over an interval the
solution is exact: while ``|u - p| > rate_limit * tau`` the pressure ramps at the limit, after
that it decays exponentially to u with time constant tau.

The direction that picks zeta (loading or unloading) is read off a pressure trace with a Schmitt
trigger, so that the ripple of a real regulator is not taken for inflation cycles
(:func:`loading_direction`).

Everything here is plain numpy on small arrays: other kernels (the physical tier, the fitters)
call these functions on their inputs before integrating.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from softtwin.config import ConfigError
from softtwin.model.params import GripperArrays

__all__ = [
    "DEFAULT_DEADBAND",
    "regulator_step",
    "regulator_pressure",
    "loading_direction",
    "regulator_pumps",
    "source_arrays",
    "travel_path",
    "regulator_commands",
    "PRESSURE_STEP_FLOOR",
]

#: Schmitt band of :func:`loading_direction`, kPa. The shared regulator logs
#: (../shared/data/asu-softarm) ripple by up to 4 kPa peak to peak around their plateaus: a
#: band of 3 kPa still reads 6 to 8 segments on three of the nine trials, 4 kPa and more reads
#: the two loading and two unloading segments of every trial. 5 kPa leaves a margin over that
#: ripple and is 5-8% of the logged steps (62 and 97 kPa), so a real release is seen within a
#: few samples.
DEFAULT_DEADBAND = 5.0


def _check_nonneg(value, name: str) -> float:
    v = float(value)
    if not math.isfinite(v) or v < 0:
        raise ConfigError(f"{name} = {value!r}: allowed a finite value >= 0")
    return v


def regulator_step(p: float, u: float, d: float, tau: float, rate_limit: float) -> float:
    """Pressure after ``d`` seconds from ``p`` with the set point ``u`` held (exact).

    Parameters
    ----------
    p : float
        Pressure at the start, kPa.
    u : float
        Set point held over the interval, kPa.
    d : float
        Length of the interval, s, >= 0.
    tau : float
        Lag time constant, s (0: no lag).
    rate_limit : float
        Slew limit, kPa/s (0: no limit).

    Returns
    -------
    float
        The pressure at the interval's end, kPa.

    Examples
    --------
    >>> regulator_step(0.0, 10.0, 1.0, 0.0, 4.0)
    4.0
    """
    e = u - p
    a = abs(e)
    if a == 0.0 or d <= 0.0:
        return p
    s = 1.0 if e > 0 else -1.0
    if tau == 0.0:
        if rate_limit == 0.0:
            return u
        return u if rate_limit * d >= a else p + s * rate_limit * d
    if rate_limit == 0.0:
        return u - e * math.exp(-d / tau)
    band = rate_limit * tau  # below this error the lag is slower than the limit
    if a > band:
        t_ramp = (a - band) / rate_limit
        if d <= t_ramp:
            return p + s * rate_limit * d
        return u - s * band * math.exp(-(d - t_ramp) / tau)
    return u - e * math.exp(-d / tau)


def regulator_pressure(
    t, setpoint, *, p0: float = 0.0, tau: float, rate_limit: float, max_pressure=math.inf
) -> np.ndarray:
    """Chamber pressure of a regulator at the times ``t`` (exact per interval).

    The set point is held from ``t[k]`` to ``t[k + 1]`` (zero-order hold) and kept in
    [0, max_pressure] (the regulator cannot set more than the pump holds, nor a vacuum).

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s, strictly increasing (irregular steps allowed).
    setpoint : array_like, (T,) or (R, T)
        Set point at each sample, kPa; rows are independent regulators.
    p0 : float, optional
        Pressure at ``t[0]``, kPa (default 0).
    tau : float
        Lag time constant, s, >= 0 (0: no lag).
    rate_limit : float
        Slew limit, kPa/s, >= 0 (0: no limit).
    max_pressure : float, optional
        Largest set point, kPa (default no cap).

    Returns
    -------
    ndarray, shaped as ``setpoint``
        The pressure at each time, kPa; ``[..., 0]`` is ``p0``.

    Raises
    ------
    ConfigError
        If a time, set point or constant is not finite, the times do not increase or the
        shapes differ.

    Examples
    --------
    >>> regulator_pressure([0.0, 1.0, 2.0], [10.0, 10.0, 10.0], tau=0.0, rate_limit=4.0)
    array([0., 4., 8.])
    """
    tt = np.asarray(t, dtype=float)
    u = np.asarray(setpoint, dtype=float)
    if tt.ndim != 1 or tt.size < 1:
        raise ConfigError(f"t: allowed a 1-d array of times, s; got shape {tt.shape}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise ConfigError("t: allowed finite, strictly increasing times, s")
    if u.ndim not in (1, 2) or u.shape[-1] != tt.size:
        raise ConfigError(
            f"setpoint: allowed shape ({tt.size},) or (rows, {tt.size}) like t; got {u.shape}"
        )
    if not np.all(np.isfinite(u)):
        raise ConfigError("setpoint: allowed finite values, kPa")
    tau = _check_nonneg(tau, "tau")
    rate_limit = _check_nonneg(rate_limit, "rate_limit")
    pmax = float(max_pressure)
    if math.isnan(pmax) or pmax <= 0:
        raise ConfigError(f"max_pressure = {max_pressure!r}: allowed > 0 kPa")
    p0 = float(p0)
    if not math.isfinite(p0):
        raise ConfigError(f"p0 = {p0!r}: allowed a finite pressure, kPa")
    rows = np.clip(u.reshape(-1, tt.size), 0.0, pmax)
    out = np.empty_like(rows)
    dts = np.diff(tt).tolist()
    for r in range(rows.shape[0]):
        row = rows[r].tolist()
        p = p0
        out[r, 0] = p
        for k, d in enumerate(dts):
            p = regulator_step(p, row[k], d, tau, rate_limit)
            out[r, k + 1] = p
    return out.reshape(u.shape)


def loading_direction(pressure, *, deadband: float = DEFAULT_DEADBAND, initial: int = 1):
    """Loading (+1) or unloading (-1) at each sample of a pressure trace, robust to ripple.

    A Schmitt trigger: while loading, the direction turns to unloading only once the pressure
    has fallen more than ``deadband`` below the highest value since the last turn; while
    unloading, it turns to loading once the pressure has risen more than ``deadband`` above
    the lowest. Ripple smaller than the band never flips it.

    Parameters
    ----------
    pressure : array_like, (T,) or (R, T)
        Pressure samples, kPa; rows are independent traces.
    deadband : float, optional
        The band, kPa, >= 0 (default :data:`DEFAULT_DEADBAND`; 0 flips on every reversal).
    initial : int, optional
        Direction before the first turn, +1 (default, a trace starts by loading) or -1.

    Returns
    -------
    ndarray of int8, shaped as ``pressure``
        +1 while loading, -1 while unloading.

    Raises
    ------
    ConfigError
        If the band is negative or not finite, ``initial`` is not +1 or -1, or a pressure is
        not finite.

    Examples
    --------
    >>> loading_direction([0.0, 5.0, 9.0, 8.0, 9.5, 3.0, 2.0, 2.5], deadband=2.0).tolist()
    [1, 1, 1, 1, 1, -1, -1, -1]
    """
    db = _check_nonneg(deadband, "deadband")
    if initial not in (1, -1):
        raise ConfigError(f"initial = {initial!r}: allowed +1 (loading) or -1 (unloading)")
    p = np.asarray(pressure, dtype=float)
    if p.ndim not in (1, 2):
        raise ConfigError(f"pressure: allowed shape (T,) or (rows, T); got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ConfigError("pressure: allowed finite values, kPa")
    rows = p.reshape(-1, p.shape[-1]) if p.size else p.reshape(1, -1)
    out = np.empty(rows.shape, dtype=np.int8)
    for r in range(rows.shape[0]):
        row = rows[r].tolist()
        s = initial
        ext = row[0] if row else 0.0
        for k, x in enumerate(row):
            if s > 0:
                if x > ext:
                    ext = x
                elif x < ext - db:
                    s, ext = -1, x
            else:
                if x < ext:
                    ext = x
                elif x > ext + db:
                    s, ext = 1, x
            out[r, k] = s
    return out.reshape(p.shape)


#: A regulator pressure change per output step below this is taken as none, kPa: the tail of
#: the lag's exponential would otherwise flip the motion's sign by rounding and switch zeta.
PRESSURE_STEP_FLOOR = 1e-9


def regulator_pumps(pumps) -> np.ndarray:
    """Which pumps of a config are regulators.

    Parameters
    ----------
    pumps : sequence of PumpConfig
        The config's pumps.

    Returns
    -------
    ndarray of bool, (P,)
    """
    return np.array([p.source == "regulator" for p in pumps], dtype=bool)


def source_arrays(arrays: GripperArrays, regulator) -> GripperArrays:
    """The arrays the finger kernel runs a gripper with regulator pumps on.

    A regulator pump enters the kernel as a syringe whose motion reproduces the regulator's
    pressure (:func:`regulator_commands`): it has no leak (the regulator holds its set point)
    and no stroke end below ``max_pressure / B`` (the set point, not a piston, bounds it).

    Parameters
    ----------
    arrays : GripperArrays
        The config's arrays.
    regulator : array_like of bool, (P,)
        Which pumps are regulators (:func:`regulator_pumps`).

    Returns
    -------
    GripperArrays
        ``arrays`` itself when no pump is a regulator.
    """
    reg = np.asarray(regulator, dtype=bool)
    if not reg.any():
        return arrays

    def frozen(values):
        out = np.ascontiguousarray(values, dtype=float)
        out.setflags(write=False)
        return out

    stroke = np.where(reg, 2.0 * arrays.max_pressure / arrays.B, arrays.stroke)
    leak = np.where(reg, 0.0, arrays.inv_tau_leak)
    return dataclasses.replace(arrays, stroke=frozen(stroke), inv_tau_leak=frozen(leak))


def travel_path(w_cmd, goal, dt: float, stroke) -> np.ndarray:
    """Motor travel at the start of every step of a (speed, goal) command, rad.

    The motor runs at ``w_cmd[:, k]`` over step k until it reaches the step's goal (or a stroke
    end, 0 and ``stroke``), as the finger kernel moves it.

    Parameters
    ----------
    w_cmd, goal : ndarray, (P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    dt : float
        Step, s.
    stroke : array_like, (P,)
        Travel at the stroke end of each pump, rad.

    Returns
    -------
    ndarray, (P, T + 1)
        Travel at t = 0, dt, ..., T dt (starting from 0), rad.
    """
    w = np.asarray(w_cmd, dtype=float)
    g = np.asarray(goal, dtype=float)
    st = np.asarray(stroke, dtype=float)
    phi = np.zeros((w.shape[0], w.shape[1] + 1))
    cur = np.zeros(w.shape[0])
    for k in range(w.shape[1]):
        up = np.minimum(cur + w[:, k] * dt, np.maximum(np.minimum(g[:, k], st), cur))
        down = np.maximum(cur + w[:, k] * dt, np.minimum(np.maximum(g[:, k], 0.0), cur))
        cur = np.where(w[:, k] > 0, up, np.where(w[:, k] < 0, down, cur))
        phi[:, k + 1] = cur
    return phi


def regulator_commands(arrays: GripperArrays, pumps, w_cmd, goal, dt: float):
    """Turn the regulator pumps' rows of a motor command into set points and kernel inputs.

    A regulator pump's set point is the pressure the paper's syringe would have made with the
    command: ``u = B * phi`` with phi the travel the command reaches (:func:`travel_path`), so a
    grasp at speed v ramps the set point at ``B * v`` kPa/s to the target's pressure (and a
    release ramps it back to 0). The set point of step k is the ramp's value at the step's end,
    held over the step. The chamber pressure then follows :func:`regulator_pressure` exactly at
    the output times; the finger kernel takes it as a motion of speed
    ``(p_k+1 - p_k) / (B dt)`` (pressure linear within a step, direction and spread read off
    that equivalent speed). Syringe rows are returned unchanged.

    Parameters
    ----------
    arrays : GripperArrays
        The config's arrays.
    pumps : sequence of PumpConfig
        The config's pumps (source, tau, rate_limit).
    w_cmd, goal : ndarray, (P, T)
        The motor command, rad/s and rad per step.
    dt : float
        Output step, s.

    Returns
    -------
    w_cmd, goal : ndarray, (P, T)
        The kernel's inputs (regulator rows replaced).
    setpoint : ndarray, (P, T + 1) or None
        Set point over each step, kPa (the last column repeats the one before; a syringe row
        holds its own pressure B phi); None when no pump is a regulator.
    """
    reg = regulator_pumps(pumps)
    if not reg.any():
        return w_cmd, goal, None
    w = np.array(w_cmd, dtype=float)
    g = np.array(goal, dtype=float)
    n_t = w.shape[1]
    t = dt * np.arange(n_t + 1)
    phi = travel_path(w, g, dt, np.where(reg, np.inf, arrays.stroke))
    setpoint = np.empty((w.shape[0], n_t + 1))
    for j, pump in enumerate(pumps):
        b = arrays.B[j]
        if not reg[j]:
            setpoint[j] = b * phi[j]
            continue
        u = np.minimum(b * phi[j], pump.max_pressure)
        held = np.concatenate([u[1:], u[-1:]])  # the value each step's ramp reaches
        p = regulator_pressure(t, held, tau=pump.tau, rate_limit=pump.rate_limit)
        track = 0.0
        for k in range(n_t):
            dp = p[k + 1] - track
            if abs(dp) > PRESSURE_STEP_FLOOR:
                track = p[k + 1]
                w[j, k] = dp / (b * dt)
            else:
                w[j, k] = 0.0
            g[j, k] = track / b
        setpoint[j] = held
    return w, g, setpoint
