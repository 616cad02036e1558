"""What the gripper's sensors report, given the true state ([sensors] in the config).

The angle sensor reports the true angle ``angle_delay`` seconds earlier (linear interpolation
between samples, irregular times allowed; before the first sample it holds the first value),
plus Gaussian noise of standard deviation ``angle_noise`` rad. The pressure sensor reports
``pressure_gain * p + pressure_offset`` plus Gaussian noise of ``pressure_noise`` kPa.

With ideal sensors (:attr:`softtwin.config.SensorsConfig.ideal`) both functions return the
input's values unchanged, bit for bit. The noise is drawn from the generator passed in; callers
make it from the run's seed with :func:`sensor_rng` (stream :data:`STREAM_SENSORS`), so a seed
repeats the readings. Without a generator the readings carry no noise (the nominal twin).
"""

from __future__ import annotations

import numpy as np

from softtwin.config import ConfigError, SensorsConfig

__all__ = ["STREAM_SENSORS", "sensor_rng", "sense_angle", "sense_pressure"]

#: Stream id of the sensor noise draws (0 is the parameter draws, 1 the gain draws).
STREAM_SENSORS = 2


def sensor_rng(seed, key: int = 0) -> np.random.Generator | None:
    """The generator of a run's sensor noise, from its seed.

    Parameters
    ----------
    seed : int, SeedSequence or None
        The run's seed; None (the nominal twin) gives None, no noise.
    key : int, optional
        Further spawn key (a sample or block index), >= 0.

    Returns
    -------
    numpy.random.Generator or None
    """
    if seed is None:
        return None
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    child = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, STREAM_SENSORS, key))
    return np.random.default_rng(child)


def _check(sensors) -> SensorsConfig:
    if not isinstance(sensors, SensorsConfig):
        raise ConfigError(f"sensors = {sensors!r}: allowed a SensorsConfig ([sensors] block)")
    return sensors


def sense_angle(t, theta, sensors: SensorsConfig, rng: np.random.Generator | None = None):
    """The angles an angle sensor reports for the true angles ``theta`` at the times ``t``.

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s, increasing.
    theta : array_like, (..., T)
        True angles, rad, time last.
    sensors : SensorsConfig
        The sensor model (``angle_delay`` s, ``angle_noise`` rad).
    rng : numpy.random.Generator, optional
        Source of the noise; None: no noise.

    Returns
    -------
    ndarray, shaped as ``theta``
        The reported angles, rad (not clipped to the hard stops).

    Raises
    ------
    ConfigError
        If the shapes differ or ``sensors`` is not a SensorsConfig.

    Examples
    --------
    >>> from softtwin.config import SensorsConfig
    >>> sense_angle([0.0, 1.0, 2.0], [0.0, 1.0, 2.0], SensorsConfig(angle_delay=0.5)).tolist()
    [0.0, 0.5, 1.5]
    """
    s = _check(sensors)
    th = np.array(theta, dtype=float)
    tt = np.asarray(t, dtype=float)
    if tt.ndim != 1 or th.ndim < 1 or th.shape[-1] != tt.size:
        raise ConfigError(
            f"theta: allowed time last with as many samples as t ({tt.size}); got {th.shape}"
        )
    if s.angle_delay > 0.0:
        rows = th.reshape(-1, tt.size)
        lagged = tt - s.angle_delay
        for r in range(rows.shape[0]):
            rows[r] = np.interp(lagged, tt, rows[r])
        th = rows.reshape(th.shape)
    if s.angle_noise > 0.0 and rng is not None:
        th = th + s.angle_noise * rng.standard_normal(th.shape)
    return th


def sense_pressure(p, sensors: SensorsConfig, rng: np.random.Generator | None = None):
    """The pressures a pressure sensor reports for the true pressures ``p``.

    Parameters
    ----------
    p : array_like
        True pressures, kPa, any shape.
    sensors : SensorsConfig
        The sensor model (``pressure_gain``, ``pressure_offset`` kPa, ``pressure_noise`` kPa).
    rng : numpy.random.Generator, optional
        Source of the noise; None: no noise.

    Returns
    -------
    ndarray, shaped as ``p``
        ``pressure_gain * p + pressure_offset`` plus noise, kPa.

    Raises
    ------
    ConfigError
        If ``sensors`` is not a SensorsConfig.

    Examples
    --------
    >>> from softtwin.config import SensorsConfig
    >>> sense_pressure([0.0, 10.0], SensorsConfig(pressure_offset=3.0, pressure_gain=1.1)).tolist()
    [3.0, 14.0]
    """
    s = _check(sensors)
    out = np.array(p, dtype=float)
    if s.pressure_gain != 1.0:
        out = s.pressure_gain * out
    if s.pressure_offset != 0.0:
        out = out + s.pressure_offset
    if s.pressure_noise > 0.0 and rng is not None:
        out = out + s.pressure_noise * rng.standard_normal(out.shape)
    return out
