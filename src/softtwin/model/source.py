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

import math

import numpy as np

from softtwin.config import ConfigError

__all__ = [
    "DEFAULT_DEADBAND",
    "regulator_step",
    "regulator_pressure",
    "loading_direction",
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
