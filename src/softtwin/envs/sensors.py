"""The config's sensors ([sensors]) in the control environments' observations.

The environments observe ``[theta (F), omega (F), pressure (P), target (F)]``. With a sensor
model that is not ideal, the observation is what the sensors report:

* **Angle delay.** ``angle_delay`` is rounded to a whole number n of control periods,
  ``n = round(angle_delay / control_period)``; the angle and bending-speed entries of the step
  k observation are those of step k - n (the speed is estimated from the angle sensor, so it
  lags with it). Before an episode has run n steps the reading holds the episode's first
  observation. A ring buffer of the last n + 1 observed angle and speed rows per gripper keeps
  them.
* **Angle and pressure noise.** ``angle_noise`` and ``pressure_noise`` join the environment's
  own ``sensor_noise`` channels (added in quadrature, so the standard deviations combine), drawn
  from the environment's ``np_random`` in the environments' noise blocks.
* **Pressure gain and offset.** The pressure entries become ``pressure_gain * p +
  pressure_offset``; the pressure noise channel is scaled by ``1 / pressure_gain`` so that the
  sensor's ``pressure_noise`` is the reported noise in kPa.

Readings are then clipped to the observation bounds, as every observation is. Ideal sensors
leave the observations untouched (no buffer, no extra draws, the same numbers bit for bit).

The paper tier's environments drive syringe pumps; a paper-tier config with a regulator pump is
refused here rather than run as a syringe (the physical tier's batch drives regulators).
"""

from __future__ import annotations

import numpy as np

from softtwin.config import ConfigError, GripperConfig, SensorsConfig

__all__ = ["delay_steps", "noise_with_sensors", "ObservationSensors", "check_sources"]


def delay_steps(angle_delay: float, control_period: float) -> int:
    """Control periods the angle observation lags, ``round(angle_delay / control_period)``.

    Parameters
    ----------
    angle_delay : float
        The angle sensor's delay, s.
    control_period : float
        The environment's step, s.

    Returns
    -------
    int

    Examples
    --------
    >>> delay_steps(0.12, 0.05)
    2
    """
    return int(round(float(angle_delay) / float(control_period)))


def check_sources(cfg: GripperConfig) -> None:
    """Refuse configs whose pumps the environments cannot drive (regulator sources).

    Parameters
    ----------
    cfg : GripperConfig
        The environment's config.

    Raises
    ------
    ConfigError
        If a pump is a pressure regulator.
    """
    for j, pump in enumerate(cfg.pumps):
        if pump.source != "syringe":
            raise ConfigError(
                f"pumps[{j}].source = {pump.source!r}: the control environments drive syringe "
                "pumps only (their actions are motor speeds); allowed 'syringe'"
            )


def noise_with_sensors(
    noise_std: np.ndarray, sensors: SensorsConfig, n_fingers: int, n_pumps: int
) -> np.ndarray:
    """The environment's noise channels with the sensors' noise added in quadrature.

    Parameters
    ----------
    noise_std : numpy.ndarray
        (2 F + P,) the environment's own standard deviations: angle rad, speed rad/s,
        pressure kPa.
    sensors : SensorsConfig
        The config's sensors (``angle_noise`` rad, ``pressure_noise`` kPa, ``pressure_gain``).
    n_fingers : int
        Number of fingers F.
    n_pumps : int
        Number of pumps P.

    Returns
    -------
    numpy.ndarray
        ``noise_std`` itself with ideal sensors, else a new array; the pressure channels in kPa
        before the sensor gain.
    """
    if sensors.ideal:
        return noise_std
    out = np.array(noise_std, dtype=float)
    f, p = n_fingers, n_pumps
    out[:f] = np.hypot(out[:f], sensors.angle_noise)
    press = slice(2 * f, 2 * f + p)
    out[press] = np.hypot(out[press], sensors.pressure_noise) / sensors.pressure_gain
    return out


class ObservationSensors:
    """Delay, gain and offset of the observations of a batch of N grippers, in place.

    Parameters
    ----------
    sensors : SensorsConfig
        The config's sensors.
    control_period : float
        The environment's step, s.
    n : int
        Number of grippers N.
    n_fingers : int
        Number of fingers F.
    n_pumps : int
        Number of pumps P.
    low, high : numpy.ndarray
        (D,) float32 observation bounds.
    """

    def __init__(
        self,
        sensors: SensorsConfig,
        control_period: float,
        n: int,
        n_fingers: int,
        n_pumps: int,
        low: np.ndarray,
        high: np.ndarray,
    ):
        self.n_delay = delay_steps(sensors.angle_delay, control_period)
        f, p = n_fingers, n_pumps
        self._cols = 2 * f  # angle and speed entries lag together
        self._ring = np.zeros((n, self.n_delay + 1, 2 * f), dtype=np.float32)
        self._cursor = 0  # the slot of the oldest kept row
        self._fresh = np.ones(n, dtype=bool)
        self._press = slice(2 * f, 2 * f + p)
        self._gain = np.float32(sensors.pressure_gain)
        self._offset = np.float32(sensors.pressure_offset)
        self._low = low[self._press]
        self._high = high[self._press]

    @classmethod
    def of(cls, settings, n: int) -> ObservationSensors | None:
        """The sensors of an environment's settings for N grippers, None when ideal.

        Parameters
        ----------
        settings : softtwin.envs.settings.ControlSettings
            The environment's settings.
        n : int
            Number of grippers N.

        Returns
        -------
        ObservationSensors or None
        """
        cfg = settings.config
        if getattr(cfg, "physical", None) is None:  # the physical tier drives regulators itself
            check_sources(cfg)
        s = cfg.sensors
        needs = delay_steps(s.angle_delay, settings.control_period) > 0
        needs = needs or s.pressure_gain != 1.0 or s.pressure_offset != 0.0
        if not needs:  # ideal, or noise only (drawn with the environment's own noise)
            return None
        a = settings.arrays
        return cls(
            s,
            settings.control_period,
            n,
            a.n_fingers,
            a.n_pumps,
            settings.obs_low,
            settings.obs_high,
        )

    def restart(self, rows: np.ndarray) -> None:
        """Mark ``rows`` as starting an episode: their next observation fills their buffer.

        Parameters
        ----------
        rows : numpy.ndarray
            Indices of the grippers reset.
        """
        self._fresh[rows] = True

    def apply(self, obs: np.ndarray, *, stepped: bool, rows: np.ndarray | None = None) -> None:
        """Turn the state's observations into the sensors' readings, in place.

        Parameters
        ----------
        obs : numpy.ndarray
            (N, D) observations of every gripper, or (len(rows), D) of ``rows``.
        stepped : bool
            Whether the batch has just advanced one control period (every row's buffer moves
            on); False for observations at a reset.
        rows : numpy.ndarray, optional
            The grippers ``obs`` holds (default all; only with ``stepped`` False).
        """
        if self.n_delay > 0:
            idx = slice(None) if rows is None else rows
            ring, c = self._ring, self._cols
            now = obs[:, :c]
            if stepped:
                ring[:, self._cursor] = now
                self._cursor = (self._cursor + 1) % ring.shape[1]
            fresh = np.flatnonzero(self._fresh[idx])
            if fresh.size:
                full = fresh if rows is None else rows[fresh]
                ring[full] = now[fresh][:, None, :]
                self._fresh[full] = False
            obs[:, :c] = ring[idx, self._cursor]
        if self._gain != 1.0 or self._offset != 0.0:
            p = obs[:, self._press] * self._gain + self._offset
            obs[:, self._press] = np.minimum(np.maximum(p, self._low), self._high)
