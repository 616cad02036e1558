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
    "SensorModel",
    "step_profile",
    "cyclic_profile",
    "synthesize",
    "trials_table",
    "write_csv",
    "SYNTHETIC_LABEL",
]

SYNTHETIC_LABEL = (
    "# SYNTHETIC DATA: generated from the softtwin twin with known parameters "
    "(examples/make_sysid_data.py); not measurements of a real gripper"
)

#: Step of the fine grid the truth is simulated on, s (at most).
FINE_STEP = 0.002


@dataclass(frozen=True)
class SensorModel:
    """Sensor model of a synthetic log."""

    angle_noise: float = 0.004
    """Standard deviation of white noise on each angle, rad."""
    angle_quantum: float = 2 * math.pi / 4096
    """Angle resolution, rad (a 12-bit encoder); 0 for none."""
    angle_delay: float = 0.03
    """Delay of the angle sensor, s: the log at time t holds the angle at t - delay."""
    pressure_noise: float = 0.3
    """Standard deviation of white noise on the pressure, kPa."""
    pressure_quantum: float = 0.1
    """Pressure resolution, kPa; 0 for none."""
    speed_quantum: float = 0.001
    """Resolution of the logged motor speed, rad/s; 0 for none."""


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
    """Motor speed per logged sample (rad/s): rest ``lead`` s, inflate at ``speed`` for about
    ``travel`` rad (a whole number of samples), hold ``hold`` s, deflate at ``-speed`` back
    to zero travel, rest ``rest`` s. Without ``deflate`` the hold lasts to the end."""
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
    """``cycles`` grasp-release cycles (see :func:`step_profile`); ``pauses`` maps a cycle
    index to an extra rest (s) before that cycle."""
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
    """One synthetic trial: columns ``t``, ``motor_speed``, ``pressure``, ``theta_<i>``.

    ``motor_speed`` (T,) is the speed of ``pump`` per logged sample of ``dt`` s (the other
    pumps stay idle); the fingers on that pump are logged. ``seed`` (an int or
    SeedSequence; None for fresh entropy) runs one sampled trial, ``nominal=True`` the nominal
    twin, as :func:`softtwin.simulate` does.
    ``noise_seed`` seeds the sensor noise.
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
    """Stack trials (of equal length) into one table with a ``trial`` column."""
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
    """Write a table as CSV, atomically, with :data:`SYNTHETIC_LABEL` as its first line."""
    keys = list(table)
    fmts = [_FORMATS.get(k, "{:.5f}") for k in keys]
    cols = [table[k].astype(int) if k in ("trial", "pump") else table[k] for k in keys]
    lines = [SYNTHETIC_LABEL] + [c if c.startswith("#") else f"# {c}" for c in comments]
    lines.append(",".join(keys))
    for row in zip(*cols):
        lines.append(",".join(f.format(v) for f, v in zip(fmts, row)))
    text = "\n".join(lines) + "\n"
    return atomic_write(path, lambda fh: fh.write(text), mode="w")
