"""Synthetic logs from the twin itself, with known parameters: for examples and tests.

Nothing here is a measurement. A "true" config is run through :func:`softtwin.sim.simulate`
on a fine time grid; the log then samples it at the logging rate through a sensor model:
angle delay, white noise and quantisation, pressure noise and quantisation, and a quantised
motor-speed log. Files written by :func:`write_csv` say so in their first comment line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softtwin.config import GripperConfig, load_config
from softtwin.io import atomic_write
from softtwin.sim import simulate

__all__ = [
    "FINE_STEP",
    "SYNTHETIC_LABEL",
    "SensorModel",
    "cyclic_profile",
    "step_profile",
    "synthesize",
    "trials_table",
    "write_csv",
]

#: The first line of every file :func:`write_csv` writes.
SYNTHETIC_LABEL = (
    "# SYNTHETIC DATA: generated from the softtwin twin with known parameters "
    "(examples/make_sysid_data.py); not measurements of a real gripper"
)

#: Step of the fine grid the truth is simulated on, s (at most).
FINE_STEP = 0.002


@dataclass(frozen=True)
class SensorModel:
    """Sensor model of a synthetic log.

    Parameters
    ----------
    angle_noise : float, optional
        Standard deviation of white noise on each angle, rad.
    angle_quantum : float, optional
        Angle resolution, rad (default a 12-bit encoder); 0 for none.
    angle_delay : float, optional
        Delay of the angle sensor, s: the log at time t holds the angle at t - delay.
    pressure_noise : float, optional
        Standard deviation of white noise on the pressure, kPa.
    pressure_quantum : float, optional
        Pressure resolution, kPa; 0 for none.
    speed_quantum : float, optional
        Resolution of the logged motor speed, rad/s; 0 for none.
    """

    angle_noise: float = 0.004
    angle_quantum: float = 2 * math.pi / 4096
    angle_delay: float = 0.03
    pressure_noise: float = 0.3
    pressure_quantum: float = 0.1
    speed_quantum: float = 0.001


def step_profile(
    speed: float,
    travel: float,
    dt: float,
    *,
    hold: float,
    rest: float,
    lead: float = 0.5,
    deflate: bool = True,
) -> np.ndarray:
    """Return the motor speed of one grasp-release trial per logged sample.

    The trial rests ``lead`` s, inflates at ``speed`` for about ``travel`` rad (a whole number
    of samples), holds ``hold`` s, deflates at ``-speed`` back to zero travel and rests
    ``rest`` s.

    Parameters
    ----------
    speed : float
        Motor speed of the inflation and deflation, rad/s.
    travel : float
        Motor travel of the inflation, rad.
    dt : float
        Logging interval, s.
    hold : float
        Hold between inflation and deflation, s.
    rest : float
        Rest after the deflation, s.
    lead : float, optional
        Rest before the inflation, s.
    deflate : bool, optional
        False: no deflation, the hold lasts to the end (and ``rest`` is not used).

    Returns
    -------
    ndarray
        Motor speed, rad/s, one per sample.
    """
    n_ramp = max(1, int(round(travel / (speed * dt))))
    parts = [
        np.zeros(int(round(lead / dt))),
        np.full(n_ramp, speed),
        np.zeros(int(round(hold / dt))),
    ]
    if deflate:
        parts += [np.full(n_ramp, -speed), np.zeros(int(round(rest / dt)))]
    return np.concatenate(parts)


def cyclic_profile(
    speed: float,
    travel: float,
    dt: float,
    *,
    cycles: int,
    hold: float,
    rest: float,
    pauses: dict[int, float] | None = None,
) -> np.ndarray:
    """Return the motor speed of repeated grasp-release cycles per logged sample.

    Parameters
    ----------
    speed, travel, dt, hold, rest : float
        As in :func:`step_profile` (rad/s, rad, s, s, s); only the first cycle has the lead
        rest of 0.5 s.
    cycles : int
        Grasp-release cycles.
    pauses : dict of int to float, optional
        Cycle index to an extra rest before that cycle, s.

    Returns
    -------
    ndarray
        Motor speed, rad/s, one per sample.
    """
    pauses = pauses or {}
    parts = []
    for n in range(cycles):
        if n in pauses:
            parts.append(np.zeros(int(round(pauses[n] / dt))))
        parts.append(step_profile(speed, travel, dt, hold=hold, rest=rest, lead=0.0 if n else 0.5))
    return np.concatenate(parts)


def _quantise(x: np.ndarray, q: float) -> np.ndarray:
    return np.round(x / q) * q if q > 0 else x


def synthesize(
    cfg: str | GripperConfig,
    motor_speed: np.ndarray,
    dt: float,
    *,
    pump: int = 0,
    seed=None,
    nominal: bool = False,
    noise_seed=0,
    sensor: SensorModel = SensorModel(),
    log_motor_speed: bool = True,
    log_pressure: bool = True,
) -> dict[str, np.ndarray]:
    """Return one synthetic trial: columns ``t``, ``motor_speed``, ``pressure``, ``theta_<i>``.

    Parameters
    ----------
    cfg : str or GripperConfig
        The true gripper: a preset name, a path or a config.
    motor_speed : ndarray
        Speed of ``pump`` per logged sample, rad/s, shape (T,); the other pumps stay idle.
    dt : float
        Logging interval, s.
    pump : int, optional
        The pump driven; the fingers on it are logged.
    seed : int or SeedSequence, optional
        Seed of the trial's parameter draw, as in :func:`softtwin.simulate`; None for fresh
        entropy.
    nominal : bool, optional
        True: run the nominal twin (no draw) instead.
    noise_seed : int or SeedSequence, optional
        Seed of the sensor noise.
    sensor : SensorModel, optional
        The sensors.
    log_motor_speed, log_pressure : bool, optional
        Whether the log has a ``motor_speed`` and a ``pressure`` column.

    Returns
    -------
    dict of str to ndarray
        ``t`` (s), ``motor_speed`` (rad/s), ``pressure`` (kPa), ``theta_<i>`` (rad) per
        logged finger, each of shape (T,).
    """
    cfg = load_config(cfg)
    w = np.asarray(motor_speed, dtype=float)
    m = max(1, math.ceil(dt / FINE_STEP - 1e-9))
    fine = dt / m
    profile = np.zeros((cfg.n_pumps, w.size * m))
    profile[pump] = np.repeat(w, m)
    run = simulate(cfg, motor_speed=profile, dt=fine, seed=seed, nominal=nominal)
    rng = np.random.default_rng(noise_seed)
    n = w.size
    k = np.arange(n) * m
    lag = int(round(sensor.angle_delay / fine))
    out: dict[str, np.ndarray] = {"t": dt * np.arange(n)}
    if log_motor_speed:
        out["motor_speed"] = _quantise(w, sensor.speed_quantum)
    if log_pressure:
        p = run.pressure[pump, k] + sensor.pressure_noise * rng.standard_normal(n)
        out["pressure"] = _quantise(p, sensor.pressure_quantum)
    for i, f in enumerate(cfg.fingers):
        if f.pump != pump:
            continue
        idx = k - lag
        th = np.where(idx >= 0, run.theta[i, np.maximum(idx, 0)], 0.0)
        th = th + sensor.angle_noise * rng.standard_normal(n)
        out[f"theta_{i}"] = _quantise(th, sensor.angle_quantum)
    return out


def trials_table(trials: list[dict[str, np.ndarray]], *, pump: int | None = None) -> dict:
    """Stack trials into one table with a ``trial`` column.

    Parameters
    ----------
    trials : list of dict
        Trials of :func:`synthesize`, of equal length and columns.
    pump : int, optional
        Adds a ``pump`` column of this value.

    Returns
    -------
    dict of str to ndarray
        The columns, the trials one after the other.

    Raises
    ------
    ValueError
        If ``trials`` is empty.
    """
    if not trials:
        raise ValueError("no trials to stack")
    keys = list(trials[0])
    table = {k: np.concatenate([tr[k] for tr in trials]) for k in keys}
    table["trial"] = np.repeat(np.arange(len(trials)), [tr["t"].size for tr in trials])
    if pump is not None:
        table["pump"] = np.full(table["t"].size, pump)
    return table


_FORMATS = {
    "t": "{:.3f}",
    "motor_speed": "{:.3f}",
    "pressure": "{:.1f}",
    "trial": "{:d}",
    "pump": "{:d}",
}


def write_csv(path: str | Path, table: dict[str, np.ndarray], comments: list[str] = ()) -> Path:
    """Write a table as CSV, atomically, with :data:`SYNTHETIC_LABEL` as its first line.

    Parameters
    ----------
    path : str or Path
        The file to write.
    table : dict of str to ndarray
        The columns (:func:`synthesize`, :func:`trials_table`).
    comments : list of str, optional
        Further comment lines after the label ("# " is added where missing).

    Returns
    -------
    Path
    """
    keys = list(table)
    fmts = [_FORMATS.get(k, "{:.5f}") for k in keys]
    cols = [table[k].astype(int) if k in ("trial", "pump") else table[k] for k in keys]
    lines = [SYNTHETIC_LABEL] + [c if c.startswith("#") else f"# {c}" for c in comments]
    lines.append(",".join(keys))
    for row in zip(*cols):
        lines.append(",".join(f.format(v) for f, v in zip(fmts, row)))
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda fh: fh.write(text), mode="w")
