"""The settings of a control environment: checked once at ``make``, frozen for the hot path.

This module owns the boundary of ``softtwin/GripperControl-v0`` and its vector form: the
keyword arguments (:func:`make_settings` turns them into a frozen :class:`ControlSettings`), the
reward terms and their default weights, the sensor noise channels, the observation layout
(:func:`observation_labels`) and the checks of what ``step`` and ``reset`` receive
(:func:`check_actions`, :func:`reset_options`). It reads configs and the model's arrays and
imports nothing of the environments but :mod:`.sensors` (which imports none of them), so every
other module of ``softtwin.envs`` may use it.
Invalid input raises :class:`softtwin.config.ConfigError` (a ``ValueError``) naming the
argument, its value and what is allowed.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from softtwin.checks import finite, non_negative, positive, whole_number
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.envs.sensors import noise_with_sensors
from softtwin.model.command import check_target, reachable_target
from softtwin.model.params import GripperArrays

__all__ = [
    "REWARD_TERMS",
    "DEFAULT_REWARD_WEIGHTS",
    "NOISE_CHANNELS",
    "NOISE_BLOCK",
    "TARGET_MODES",
    "ControlSettings",
    "make_settings",
    "observation_labels",
    "check_actions",
    "reset_options",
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


#: How targets are drawn: one per pump (its fingers share it) or one per finger.
TARGET_MODES = ("pump", "finger")


@dataclass(frozen=True)
class ControlSettings:
    """Validated, frozen settings of a control environment (the hot path reads only these).

    Shapes: F fingers, P pumps, D = 3 F + P observation entries. Made by
    :func:`make_settings`, whose parameters these are, checked.

    Attributes
    ----------
    config : GripperConfig
        The gripper's config.
    arrays : GripperArrays
        The config's frozen arrays, as the kernel reads them.
    control_period : float
        Duration of one environment step, s.
    substeps : int
        Integrator (RK4) substeps per control period.
    target_range : tuple of float
        (low, high) of the drawn targets, rad.
    target_per : str
        "pump" or "finger" (see :data:`TARGET_MODES`).
    domain_randomization : bool
        Whether the fingers' parameters are drawn per episode.
    noise_std : numpy.ndarray
        (2F + P,) standard deviations of the angle (rad), velocity (rad/s) and pressure (kPa)
        noise, in observation order.
    reward_weights : dict
        Weight of each term of :data:`REWARD_TERMS`.
    omega_limit : float
        Velocity bound of the observation and instability threshold, rad/s.
    action_deadband : float
        Actions with ``abs(a)`` below this stop the motor, in [0, 1).
    obs_low, obs_high : numpy.ndarray
        (D,) float32 bounds of the observation.
    """

    config: GripperConfig
    arrays: GripperArrays
    control_period: float
    substeps: int
    target_range: tuple[float, float]
    target_per: str
    domain_randomization: bool
    noise_std: np.ndarray
    reward_weights: dict[str, float]
    omega_limit: float
    action_deadband: float
    obs_low: np.ndarray
    obs_high: np.ndarray

    @property
    def n_fingers(self) -> int:
        """Number of fingers F."""
        return self.arrays.n_fingers

    @property
    def n_pumps(self) -> int:
        """Number of pumps P."""
        return self.arrays.n_pumps

    @property
    def obs_size(self) -> int:
        """Number of observation entries D = 3 F + P."""
        return 3 * self.n_fingers + self.n_pumps

    @property
    def has_noise(self) -> bool:
        """Whether any sensor noise channel is on."""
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

    Parameters
    ----------
    config : str or GripperConfig, optional
        Preset name, path to a .toml file, or a config.
    control_period : float, optional
        Duration of one environment step, s, in (0, 10].
    substeps : int, optional
        Integrator (RK4) substeps per control period, 1..1000.
    target_range : sequence of two floats, optional
        (low, high) of the drawn targets, rad, with 0 <= low <= high <= theta_max and high
        reachable; default 0.5 to 1.5 times the config's ``default_target``, the high end capped
        at the highest target the pumps reach (:func:`softtwin.model.command.reachable_target`).
    target_per : str, optional
        "pump" (one target per pump, shared by its fingers) or "finger".
    domain_randomization : bool, optional
        Draw the fingers' damping and natural frequency per episode.
    sensor_noise : mapping, optional
        Standard deviations >= 0 by channel: "angle" rad, "velocity" rad/s, "pressure" kPa.
    reward_weights : mapping, optional
        Weights >= 0 of the terms of :data:`REWARD_TERMS`; missing ones keep their defaults.
    omega_limit : float, optional
        Velocity bound and instability threshold, rad/s; default
        ``4 max(wn_nom) max(theta_max)``.
    action_deadband : float, optional
        In [0, 1): actions with ``abs(a)`` below it stop the motor.

    Returns
    -------
    ControlSettings

    Raises
    ------
    ConfigError
        (a ValueError) naming the argument, the value and what is allowed.
    """
    cfg = load_config(config)
    arrays = GripperArrays.from_config(cfg)
    control_period = positive(control_period, "control_period", "s")
    if control_period > 10.0:
        raise ConfigError(
            f"control_period = {control_period!r}: allowed 0 < control_period <= 10 s"
        )
    substeps = whole_number(substeps, "substeps", low=1, high=1000)
    if target_per not in TARGET_MODES:
        raise ConfigError(
            f"target_per = {target_per!r}: allowed {', '.join(map(repr, TARGET_MODES))}"
        )
    if not isinstance(domain_randomization, (bool, np.bool_)):
        raise ConfigError(f"domain_randomization = {domain_randomization!r}: allowed True or False")
    lo, hi = _target_range(arrays, cfg, target_range)
    # the config's [sensors] noise joins the channels (envs/sensors.py)
    noise = noise_with_sensors(
        _sensor_noise(arrays, sensor_noise), cfg.sensors, arrays.n_fingers, arrays.n_pumps
    )
    weights = _reward_weights(reward_weights)
    if omega_limit is None:
        omega_limit = 4.0 * float(arrays.wn_nom.max()) * float(arrays.theta_max.max())
    omega_limit = positive(omega_limit, "omega_limit", "rad/s")
    deadband = finite(action_deadband, "action_deadband")
    if not 0.0 <= deadband < 1.0:
        raise ConfigError(
            f"action_deadband = {action_deadband!r}: allowed 0 <= action_deadband < 1"
        )
    f = arrays.n_fingers
    tmax = arrays.theta_max
    low = np.concatenate(
        [np.zeros(f), np.full(f, -omega_limit), np.zeros(arrays.n_pumps), np.zeros(f)]
    )
    high = np.concatenate([tmax, np.full(f, omega_limit), arrays.max_pressure, tmax])
    return ControlSettings(
        config=cfg,
        arrays=arrays,
        control_period=control_period,
        substeps=substeps,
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


def _target_range(arrays: GripperArrays, cfg: GripperConfig, target_range):
    if target_range is None:
        # capped where the stroke or max_pressure ends (a stiffening finger reaches less)
        high = min(1.5 * cfg.default_target, float(reachable_target(arrays).min()))
        target_range = (min(0.5 * cfg.default_target, high), high)
    try:
        lo, hi = (float(v) for v in target_range)
    except (TypeError, ValueError):
        raise ConfigError(
            f"target_range = {target_range!r}: give two angles (low, high) in rad"
        ) from None
    tmax = float(arrays.theta_max.min())
    if not (math.isfinite(lo) and math.isfinite(hi)) or not 0.0 <= lo <= hi <= tmax:
        raise ConfigError(
            f"target_range = ({lo:.6g}, {hi:.6g}) rad: allowed 0 <= low <= high <= theta_max = "
            f"{tmax:.6g} rad (inside the finger stops)"
        )
    try:
        check_target(arrays, hi)
    except ConfigError as err:
        raise ConfigError(
            f"target_range = ({lo:.6g}, {hi:.6g}) rad: high end unreachable: {err}"
        ) from None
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
            std[key] = non_negative(value, f"sensor_noise[{key!r}]", NOISE_CHANNELS[key])
    return np.concatenate(
        [np.full(f, std["angle"]), np.full(f, std["velocity"]), np.full(p, std["pressure"])]
    )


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
        weights[key] = non_negative(value, f"reward_weights[{key!r}]")
    return weights


def observation_labels(settings: ControlSettings) -> list[str]:
    """Name and unit of each observation entry, in order.

    Parameters
    ----------
    settings : ControlSettings
        The environment's settings.

    Returns
    -------
    list of str
        D labels such as ``"theta_0 (rad)"`` and ``"pressure_0 (kPa)"``.
    """
    f, p = settings.n_fingers, settings.n_pumps
    return (
        [f"theta_{i} (rad)" for i in range(f)]
        + [f"omega_{i} (rad/s)" for i in range(f)]
        + [f"pressure_{j} (kPa)" for j in range(p)]
        + [f"target_{i} (rad)" for i in range(f)]
    )


def check_actions(action, shape: tuple[int, ...]) -> np.ndarray:
    """Actions as a float array of ``shape`` (a flat array of the right size is reshaped).

    Clipping, the deadband and the NaN check happen in the step itself
    (:meth:`softtwin.envs.batch.GripperBatch.step`).

    Parameters
    ----------
    action : array_like
        The actions given to ``step``, normalised motor speeds.
    shape : tuple of int
        (N, P): grippers and pumps.

    Returns
    -------
    numpy.ndarray
        Float actions of ``shape`` (``action`` itself when it already is one).

    Raises
    ------
    ValueError
        If ``action`` does not have N P entries.
    """
    a = action if isinstance(action, np.ndarray) else np.asarray(action, dtype=np.float64)
    if a.dtype.kind != "f":
        a = a.astype(np.float64)
    if a.shape != shape:
        if a.size != math.prod(shape):
            raise ValueError(
                f"action: expected shape {shape[1:] if shape[0] == 1 else shape}; "
                f"got {np.shape(action)}"
            )
        a = a.reshape(shape)
    return a


def reset_options(options, settings: ControlSettings, n: int) -> tuple[np.ndarray | None, bool]:
    """Parse the ``options`` of a reset.

    Parameters
    ----------
    options : mapping or None
        ``"target"``: rad, one angle, one per finger or, for a batch, one row per gripper;
        ``"new_gripper"``: bool, start with fresh fingers.
    settings : ControlSettings
        The environment's settings (the targets are checked against its gripper).
    n : int
        Number of grippers.

    Returns
    -------
    tuple
        (targets (n, F) rad or None, new_gripper).

    Raises
    ------
    ValueError
        On an unknown key, a target out of reach or of the wrong shape.
    """
    if options is None:
        return None, False
    if not isinstance(options, Mapping):
        raise ValueError(f"options = {options!r}: give a dict (keys 'target', 'new_gripper')")
    unknown = set(options) - {"target", "new_gripper"}
    if unknown:
        raise ValueError(
            f"options: unknown key(s) {sorted(unknown)}; allowed: 'target', 'new_gripper'"
        )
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
