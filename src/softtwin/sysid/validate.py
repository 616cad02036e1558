"""Replay logged trials through the twin: ``st.validate(cfg, data)`` and ``softtwin validate``.

Each trial's logged input drives the twin, in this order of preference:

1. the measured ``pressure``: the sensor model is inverted, p = (p_logged - pressure_offset) /
   pressure_gain, and the fingers are driven by it
   (:func:`softtwin.engine.driven.drive_fingers`);
2. else the ``pressure_command``: the pump must be a regulator; its chamber pressure
   (:func:`softtwin.model.source.regulator_pressure`, lag ``tau`` and ``rate_limit``) drives
   the fingers;
3. else the ``motor_speed``: the syringe pump and fingers of :func:`softtwin.simulate`.

A config with a physical block replays a logged ``pressure`` on the physical tier instead: the
pressure is the line the chamber fills from through its restriction, and the finger and
elastomer are those :func:`softtwin.sysid.physical_fit.identify_physical` fits
(:func:`softtwin.sysid.physical_fit.config_parameters`).

The simulated angle is what the angle sensor reports: the angle ``sensors.angle_delay``
seconds earlier (noise is not added: the replay is the nominal twin). Each finger's fit is
100 (1 - ||y - y_sim|| / ||y - mean y||), percent.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from softtwin.config import GripperConfig, load_config
from softtwin.engine.driven import drive_fingers
from softtwin.engine.threads import serial
from softtwin.io import atomic_write
from softtwin.model.source import regulator_pressure
from softtwin.sysid.data import DataError, Dataset, Trial, load_data
from softtwin.sysid.driven_fit import sensed_angle, substeps_for
from softtwin.sysid.fit import fit_percent

__all__ = ["Replay", "ValidationResult", "replay_trial", "unique_labels", "validate"]


@dataclass
class Replay:
    """One trial replayed through the twin.

    Parameters
    ----------
    label : str
        The trial's name.
    input : str
        What drove the twin: "pressure", "pressure_command" or "motor_speed".
    fingers : tuple of int
        The fingers logged, the rows of ``measured`` and ``simulated``.
    t : ndarray
        Times from the trial's start, s, shape (T,).
    measured, simulated : ndarray
        Measured and replayed angles, rad, shape (fingers, T).
    fit : list of float
        Per finger, the fit percentage (NaN for a constant measured trace).
    session : str or None, optional
        The trial's session.
    """

    label: str
    input: str
    fingers: tuple[int, ...]
    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    fit: list[float]
    session: str | None = None

    def to_dict(self) -> dict:
        """Return ``{"trial", "input", "session", "fit"}`` (non-finite fits as None)."""
        return {
            "trial": self.label,
            "input": self.input,
            "session": self.session,
            "fit": [v if math.isfinite(v) else None for v in self.fit],
        }


@dataclass
class ValidationResult:
    """Every trial of a data set replayed through one config (:func:`validate`).

    Parameters
    ----------
    config : GripperConfig
        The config replayed.
    source : str
        The data's file or folder.
    trials : list of Replay
        One per trial, in the data's order.
    """

    config: GripperConfig
    source: str
    trials: list[Replay]

    @property
    def fit_median(self) -> float:
        """Median over every trial and finger of the fit percentage (NaN without one)."""
        vals = [v for r in self.trials for v in r.fit if math.isfinite(v)]
        return float(np.median(vals)) if vals else float("nan")

    def to_dict(self) -> dict:
        """Return ``{"trials": [...], "fit_median": ...}`` (JSON-ready)."""
        med = self.fit_median
        return {
            "config": self.config.name,
            "source": self.source,
            "trials": [r.to_dict() for r in self.trials],
            "fit_median": med if math.isfinite(med) else None,
        }

    def csv_text(self) -> str:
        """Return the replay as CSV: ``trial,t,theta_<i>,theta_<i>_sim`` per logged finger.

        Fingers a trial does not log are empty cells.
        """
        fingers = sorted({f for r in self.trials for f in r.fingers})
        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow(["trial", "t"] + [c for f in fingers for c in (f"theta_{f}", f"theta_{f}_sim")])
        for r in self.trials:
            row_of = {f: a for a, f in enumerate(r.fingers)}
            for k, tk in enumerate(r.t):
                cells = [r.label, f"{tk:.6g}"]
                for f in fingers:
                    if f in row_of:
                        a = row_of[f]
                        cells += [f"{r.measured[a, k]:.6g}", f"{r.simulated[a, k]:.6g}"]
                    else:
                        cells += ["", ""]
                w.writerow(cells)
        return buf.getvalue()

    def write_csv(self, path: str | Path) -> Path:
        """Write :meth:`csv_text` to ``path`` atomically.

        Parameters
        ----------
        path : str or Path
            The CSV file to write.

        Returns
        -------
        Path
        """
        text = self.csv_text()
        return atomic_write(Path(path), lambda fh: fh.write(text), mode="w")


def replay_trial(cfg: GripperConfig, trial: Trial) -> Replay:
    """Replay one trial's logged input through the twin (the module docstring's order).

    Parameters
    ----------
    cfg : GripperConfig
        The config, with the structure the trial logs (its pump and fingers).
    trial : Trial
        The trial.

    Returns
    -------
    Replay

    Raises
    ------
    DataError
        If the trial's pump or fingers are not in the config, or its only input does not fit
        the pump's source (a set point for a syringe, a motor speed for a regulator).
    """
    _check(cfg, trial)
    t = trial.t - trial.t[0]
    pump = cfg.pumps[trial.pump]
    sens = cfg.sensors
    fingers = trial.fingers
    if trial.pressure is not None or trial.pressure_command is not None:
        if trial.pressure is not None:
            p = (np.asarray(trial.pressure, dtype=float) - sens.pressure_offset) / (
                sens.pressure_gain
            )
            source = "pressure"
        else:
            if pump.source != "regulator":
                raise DataError(
                    f"{trial.where('pressure_command')}: a set point drives a regulator, but "
                    f"pumps.{trial.pump}.source is {pump.source!r} in {cfg.name!r}; give a "
                    f'config with source = "regulator" or log the pressure'
                )
            p = regulator_pressure(
                t,
                np.asarray(trial.pressure_command, dtype=float),
                tau=pump.tau,
                rate_limit=pump.rate_limit,
                max_pressure=pump.max_pressure,
            )
            source = "pressure_command"
        if cfg.physical is not None and source == "pressure":
            sim = _physical(cfg, t, p, len(fingers))
            meas = np.asarray(trial.theta, dtype=float)
            fit = [fit_percent(meas[a], sim[a]) for a in range(len(fingers))]
            return Replay(trial.label, source, fingers, t, meas, sim, fit, trial.session)
        rows = np.zeros((cfg.n_pumps, t.size))
        rows[trial.pump] = p
        fc = [cfg.fingers[f] for f in fingers]
        sub = substeps_for(
            t,
            [f.resolved_wn for f in fc],
            [max(f.zeta_load, f.zeta_unload) for f in fc],
        )
        theta = drive_fingers(cfg, t, rows, substeps=sub)[list(fingers)]
        sim = sensed_angle(t, theta, sens.angle_delay)
    else:
        if pump.source != "syringe":
            raise DataError(
                f"{trial.where('motor_speed')}: a motor speed drives a syringe, but "
                f"pumps.{trial.pump}.source is {pump.source!r} in {cfg.name!r}; log the "
                f"pressure or the set point"
            )
        sim = _syringe(cfg, trial)
        source = "motor_speed"
    meas = np.asarray(trial.theta, dtype=float)
    fit = [fit_percent(meas[a], sim[a]) for a in range(len(fingers))]
    return Replay(trial.label, source, fingers, t, meas, sim, fit, trial.session)


def _physical(cfg: GripperConfig, t: np.ndarray, p: np.ndarray, n: int) -> np.ndarray:
    """A physical config's finger driven through its air path by the logged pressure as the
    line pressure (:func:`softtwin.sysid.physical_fit.drive_physical`, the equations
    ``identify --tier physical`` fits; Mullins softening and the leak left out), one row per
    logged finger."""
    from softtwin.sysid.physical_fit import config_parameters, drive_physical

    prm, n_idx, p_amb = config_parameters(cfg)
    th = drive_physical(t, p, prm, polytropic_index=n_idx, ambient_pressure=p_amb)
    return np.tile(th, (n, 1))


def _syringe(cfg: GripperConfig, trial: Trial) -> np.ndarray:
    """The syringe run on the engine grid of :func:`softtwin.sysid.fit.prepare_trial`, read at
    the logged times less the angle delay (as identify replays its trials)."""
    from softtwin.sim import simulate
    from softtwin.sysid.fit import delayed, prepare_trial

    inp = prepare_trial(trial, cfg, cfg.pumps[trial.pump].B)
    profile = np.zeros((cfg.n_pumps, inp.n_steps))
    profile[inp.pump] = inp.w
    run = simulate(cfg, motor_speed=profile, dt=inp.dt, nominal=True)
    grid = np.asarray(run.theta)[list(trial.fingers)]
    return delayed(inp, grid, cfg.sensors.angle_delay)


def _check(cfg: GripperConfig, trial: Trial) -> None:
    if trial.pump >= cfg.n_pumps:
        raise DataError(
            f"{trial.where('pump')}: pump {trial.pump} is not in the config {cfg.name!r}; "
            f"allowed: 0..{cfg.n_pumps - 1}"
        )
    for f in trial.fingers:
        if f >= cfg.n_fingers:
            raise DataError(
                f"{trial.where(f'theta_{f}')}: finger {f} is not in the config {cfg.name!r} "
                f"({cfg.n_fingers} fingers)"
            )
        if cfg.fingers[f].pump != trial.pump:
            raise DataError(
                f"{trial.where(f'theta_{f}')}: finger {f} is on pump {cfg.fingers[f].pump} "
                f"in the config, but this trial logs pump {trial.pump}"
            )


def unique_labels(ds: Dataset) -> None:
    """Refuse a data set in which two trials share a label (the name every result uses).

    Parameters
    ----------
    ds : Dataset
        The data.

    Raises
    ------
    DataError
        Naming both files, when two trials have the same label (files of one name in two
        session folders).
    """
    seen: dict[str, str] = {}
    for tr in ds.trials:
        if tr.label in seen:
            raise DataError(
                f"{tr.source}: trial {tr.label!r} has the name of a trial of {seen[tr.label]}; "
                f"give the files distinct names (the results name trials by file name)"
            )
        seen[tr.label] = tr.source


def validate(config: str | Path | GripperConfig, data: str | Path | Dataset) -> ValidationResult:
    """Replay every trial of a data set through a config.

    Parameters
    ----------
    config : str, Path or GripperConfig
        A preset name, a .toml path or a config.
    data : str, Path or Dataset
        A CSV file, a folder of them (format: :mod:`softtwin.sysid.data`) or a data set.

    Returns
    -------
    ValidationResult

    Raises
    ------
    DataError
        Bad data, or a trial the config cannot replay (one line naming file and column).
    ConfigError
        A bad config.

    Examples
    --------
    >>> import softtwin as st                                      # doctest: +SKIP
    >>> st.validate("one-finger", "../shared/data/asu-softarm").fit_median  # doctest: +SKIP
    """
    cfg = load_config(config)
    ds = data if isinstance(data, Dataset) else load_data(data)
    unique_labels(ds)
    with serial():
        return ValidationResult(cfg, ds.source, [replay_trial(cfg, tr) for tr in ds.trials])
