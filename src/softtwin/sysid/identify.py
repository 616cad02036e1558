"""``identify``: logged trials in, a calibrated gripper config out.

Order of work (details in the modules named):

1. Read and validate the logs (:mod:`.data`); check them against the prior config's wiring.
2. Per pump, B from the trials that log both motor speed and pressure (:func:`.fit.fit_pump_gain`).
3. Trials with at least :data:`.softening_fit.CYCLIC_MIN_CYCLES` inflations are cyclic runs;
   the others are step trials, of which a ``holdout`` fraction is set aside for validation.
4. Per finger, one joint fit over its training step trials in the twin's uncertainty model
   (:func:`.fit.fit_finger`): shared input gain, delay (and k2, k3), each trial's own wn and
   damping ratios; the nominal values are the means of the trials' values.
5. The speed-to-spread table from the per-trial fits (:mod:`.spread`).
6. Softening from the cyclic runs (:mod:`.softening_fit`).
7. The config: the prior with every determined parameter replaced; every trial (training,
   held out, cyclic) is then re-run through :func:`softtwin.simulate` with that config, and
   its fit percentage and step metrics come from that run.

A parameter the data cannot determine keeps its prior value and is reported "undetermined":
zeta_unload without a deflation, B without both motor speed and pressure, k2 and k3 without a
large-amplitude trial (:data:`LARGE_AMPLITUDE`), the spread table without repeated trials,
softening without a cyclic run, and any parameter whose 95% interval is wider than its value.
A cyclic run that loses less than :data:`NO_SOFTENING` of its stiffness sets d_inf to 0 (the
data answer "no softening"; N_c and tau_rec then keep the prior).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from softtwin.checks import finite, non_negative, whole_number, work_budget
from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.engine.threads import serial
from softtwin.sim import simulate
from softtwin.sysid.data import DataError, Dataset, load_data
from softtwin.sysid.fit import (
    SIM_STEP_MAX,
    SUBSTEP_MAX,
    FingerFit,
    TrialInput,
    delayed,
    fit_finger,
    fit_percent,
    fit_pump_gain,
    prepare_trial,
    pump_arrays,
    segment_metrics,
)
from softtwin.sysid.softening_fit import CYCLIC_MIN_CYCLES, SofteningFit, fit_softening
from softtwin.sysid.spread import SPEED_TOLERANCE, SpreadTable, TrialEstimate, spread_table

__all__ = [
    "FIT_SIMULATIONS",
    "LARGE_AMPLITUDE",
    "ParameterEstimate",
    "TrialFit",
    "IdentificationResult",
    "SessionGain",
    "identify",
    "session_labels",
]

#: A trial reaching this angle (rad) informs the stiffening coefficients k2, k3.
LARGE_AMPLITUDE = 1.2
#: A cyclic run losing less stiffness than this (upper 95% bound) shows no softening.
NO_SOFTENING = 0.02
#: Simulations of each trial one fit may run, an upper estimate: scipy's least_squares stops
#: after 200 evaluations (:func:`.fit.block_least_squares`), each a residual and a Jacobian of
#: at most 7 candidates beyond the nominal one (input ratio, delay, k2, k3, wn, two zetas).
FIT_SIMULATIONS = 200 * 8

ProgressFn = Callable[[int, int], None]


@dataclass(frozen=True)
class ParameterEstimate:
    """One identified number.

    Parameters
    ----------
    path : str
        The config path (``fingers.0.wn``) or, for a quantity outside the config, a path-like
        name (``fingers.0.delay``, ``fingers.0.GB``).
    value : float
        What the config holds: the fitted value, or the prior for an undetermined parameter.
    low, high : float or None
        The 95% interval, in the unit of ``value``; None when undetermined.
    unit : str
        The unit of ``value`` ("rad/s", "rad/kPa", "kPa/rad", "s", "" for a ratio).
    status : str
        "fitted", "undetermined", "derived" (computed from fitted ones) or "nuisance" (fitted
        but not part of the config).
    prior : float or None, optional
        The prior config's value; None for a quantity the prior has no value of.
    note : str, optional
        How the value was found, or why it was not.
    """

    path: str
    value: float
    low: float | None
    high: float | None
    unit: str
    status: str
    prior: float | None = None
    note: str = ""

    def to_dict(self) -> dict:
        """Return the estimate as a JSON-ready dict (a non-finite number becomes None)."""
        return {
            k: _finite(getattr(self, k))
            for k in ("path", "value", "low", "high", "unit", "status", "prior", "note")
        }


@dataclass
class TrialFit:
    """The fitted config re-run on one trial, against the measured angles.

    Parameters
    ----------
    label : str
        The trial's name (file, and trial number when the file holds several).
    role : str
        "train", "holdout" or "cyclic".
    pump : int
        The pump the trial logs.
    fingers : tuple of int
        The config fingers logged, in the order of the rows of ``measured``.
    speed : float
        Median inflation speed of the motor, rad/s.
    t : ndarray
        Measurement times from the trial start, s, shape (T,).
    measured, simulated : ndarray
        Measured and simulated angles at ``t``, rad, shape (fingers, T).
    fit_percent : dict of int to float
        Per finger, 100 (1 - ||y - y_sim|| / ||y - mean(y)||), percent (100 is perfect).
    rmse : dict of int to float
        Per finger, the root mean square of the residual, rad.
    metrics : dict
        Per finger, per segment ("load", "unload"), the step metrics of the "measured" and
        the "simulated" trace (:meth:`StepInfo.to_dict`); empty for a cyclic run.
    fit_percent_own : dict of int to float, optional
        Per finger, the fit of the trial's own wn and damping ratios from the joint fit
        (training trials only).
    """

    label: str
    role: str
    pump: int
    fingers: tuple[int, ...]
    speed: float
    t: np.ndarray
    measured: np.ndarray
    simulated: np.ndarray
    fit_percent: dict[int, float]
    rmse: dict[int, float]
    metrics: dict[int, dict[str, dict[str, dict]]]
    fit_percent_own: dict[int, float] = field(default_factory=dict)

    def to_dict(self) -> dict:
        """Return the fit as a JSON-ready dict, without the traces."""
        return {
            "label": self.label,
            "role": self.role,
            "pump": self.pump,
            "fingers": list(self.fingers),
            "speed": _finite(self.speed),
            "fit_percent": {str(k): _finite(v) for k, v in self.fit_percent.items()},
            "fit_percent_own": {str(k): _finite(v) for k, v in self.fit_percent_own.items()},
            "rmse": {str(k): _finite(v) for k, v in self.rmse.items()},
            "metrics": {str(k): v for k, v in self.metrics.items()},
        }


@dataclass
class IdentificationResult:
    """What :func:`identify` found.

    Parameters
    ----------
    config : GripperConfig
        The identified config: the prior with every determined parameter replaced.
    prior : GripperConfig
        The prior config.
    parameters : list of ParameterEstimate
        Every parameter, with its interval and status.
    trial_fits, holdout_fits, cyclic_fits : list of TrialFit
        ``config`` re-run on each training, held-out and cyclic trial.
    trial_estimates : list of TrialEstimate
        Each training trial's own fitted parameters per finger (the spread table's input).
    spread : SpreadTable or None
        The speed-to-spread table; None without repeated trials.
    softening : SofteningFit or None
        The softening fit; None without a cyclic run.
    notes : list of str
        What the identification decided and why.
    warnings : list of str
        What was ignored while reading the data.
    source : str
        The data's file or folder.
    synthetic : bool
        True when the data are labelled synthetic.
    finger_fits : dict of int to FingerFit, optional
        The joint fit of each fitted finger (motor-speed-driven fit).
    pressure_fits : dict of int to FingerPressureFit, optional
        The joint fit of each fitted finger (pressure-driven fit, :mod:`.driven_fit`).
    session_gains : list of SessionGain, optional
        Each session's gain per finger (pressure-driven fit).
    correlations : dict of int to dict, optional
        Per finger, ``names``, the correlation ``matrix`` of the fitted parameters and their
        best- to least-determined ``combinations`` (:func:`.driven_fit.combinations`).
    """

    config: GripperConfig
    prior: GripperConfig
    parameters: list[ParameterEstimate]
    trial_fits: list[TrialFit]
    holdout_fits: list[TrialFit]
    cyclic_fits: list[TrialFit]
    trial_estimates: list[TrialEstimate]
    spread: SpreadTable | None
    softening: SofteningFit | None
    notes: list[str]
    warnings: list[str]
    source: str
    synthetic: bool
    finger_fits: dict[int, FingerFit] = field(default_factory=dict, repr=False)
    pressure_fits: dict = field(default_factory=dict, repr=False)
    session_gains: list = field(default_factory=list)
    correlations: dict = field(default_factory=dict)

    def parameter(self, path: str) -> ParameterEstimate:
        """Return the estimate of one parameter.

        Parameters
        ----------
        path : str
            Its path, e.g. ``fingers.0.wn``.

        Returns
        -------
        ParameterEstimate

        Raises
        ------
        KeyError
            If no parameter has that path; the message lists the known ones.
        """
        for p in self.parameters:
            if p.path == path:
                return p
        known = ", ".join(p.path for p in self.parameters)
        raise KeyError(f"{path}: no such parameter; known: {known}")

    def fit_summary(self, role: str = "train") -> dict[str, float]:
        """Return the mean and the worst fit percentage of the trials of one role.

        Parameters
        ----------
        role : str, optional
            "train", "holdout" or "cyclic".

        Returns
        -------
        dict
            ``mean`` and ``min`` (percent) and ``n``, the finger traces counted; empty when
            the role has no trial.
        """
        fits = {"train": self.trial_fits, "holdout": self.holdout_fits, "cyclic": self.cyclic_fits}[
            role
        ]
        vals = [v for tf in fits for v in tf.fit_percent.values() if np.isfinite(v)]
        if not vals:
            return {}
        return {"mean": float(np.mean(vals)), "min": float(np.min(vals)), "n": len(vals)}

    def to_dict(self) -> dict:
        """Return a JSON-ready summary, without traces; a non-finite number becomes None."""
        return _jsonable(
            {
                "source": self.source,
                "synthetic": self.synthetic,
                "prior": self.prior.name,
                "parameters": [p.to_dict() for p in self.parameters],
                "fit": {role: self.fit_summary(role) for role in ("train", "holdout", "cyclic")},
                "trials": [
                    tf.to_dict() for tf in self.trial_fits + self.holdout_fits + self.cyclic_fits
                ],
                "trial_estimates": [
                    {
                        "label": e.label,
                        "finger": e.finger,
                        "speed": e.speed,
                        "values": e.values,
                        "se": {k: _finite(v) for k, v in e.se.items()},
                    }
                    for e in self.trial_estimates
                ],
                "spread": None if self.spread is None else self.spread.to_dict(),
                "softening": None if self.softening is None else self.softening.to_dict(),
                "session_gains": [g.to_dict() for g in self.session_gains],
                "correlations": {str(f): c for f, c in self.correlations.items()},
                "notes": self.notes,
                "warnings": self.warnings,
                "config": self.config.model_dump(),
            }
        )

    def write_config(self, path: str | Path) -> Path:
        """Write the config as TOML, atomically, with each fitted value's interval as a comment.

        Parameters
        ----------
        path : str or Path
            The file to write (``.toml``).

        Returns
        -------
        Path
        """
        from softtwin.sysid.report import config_comments, config_header
        from softtwin.sysid.toml_writer import write_config

        return write_config(
            path, self.config, comments=config_comments(self), header=config_header(self)
        )

    def write_report(self, folder: str | Path) -> list[Path]:
        """Write report.md, report.json and PNG plots (:func:`.report.write_report`).

        Parameters
        ----------
        folder : str or Path
            The report's folder, created if missing; its parent must exist.

        Returns
        -------
        list of Path
            The files written.
        """
        from softtwin.sysid.report import write_report

        return write_report(self, folder)


def _jsonable(obj):
    """Plain JSON types: numpy scalars and arrays unwrapped, NaN and infinities as None."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    return _finite(obj)


def _finite(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, np.floating):
        return _finite(float(v))
    return v


def _check_work(ds: Dataset, cfg: GripperConfig) -> None:
    """Refuse, before any fit, data whose fits would exceed the engine's work or memory budget.

    Each trial's engine grid is the one :func:`.fit.prepare_trial` builds (steps of at most
    SIM_STEP_MAX s, RK4 substeps of at most SUBSTEP_MAX s); every trial is taken as simulated
    :data:`FIT_SIMULATIONS` times for each finger of the config, and the longest trial's
    candidate angles as the arrays kept.
    """
    substeps, longest = 0.0, 0.0
    for tr in ds.trials:
        interval = tr.sample_interval
        m = max(1, math.ceil(interval / SIM_STEP_MAX - 1e-9))
        dt = interval / m
        n = max(1.0, math.ceil(tr.duration / dt - 1e-9))
        substeps += n * max(1, math.ceil(dt / SUBSTEP_MAX - 1e-9))
        longest = max(longest, n + 1.0)
    work_budget(
        f"data ({ds.source})",
        steps=int(substeps),
        samples=FIT_SIMULATIONS,
        fingers=cfg.n_fingers,
        stored_bytes=8.0 * 8 * longest,
    )


def _check_structure(ds: Dataset, cfg: GripperConfig) -> None:
    for tr in ds.trials:
        if tr.pump >= cfg.n_pumps:
            raise DataError(
                f"{tr.where('pump')}: pump {tr.pump} is not in the prior config "
                f"{cfg.name!r}; allowed: 0..{cfg.n_pumps - 1}"
            )
        for f in tr.fingers:
            if f >= cfg.n_fingers:
                raise DataError(
                    f"{tr.where(f'theta_{f}')}: finger {f} is not in the prior config "
                    f"{cfg.name!r} ({cfg.n_fingers} fingers, theta_0.."
                    f"theta_{cfg.n_fingers - 1}); give a prior config with the gripper's "
                    f"structure"
                )
            if cfg.fingers[f].pump != tr.pump:
                raise DataError(
                    f"{tr.where(f'theta_{f}')}: finger {f} is on pump "
                    f"{cfg.fingers[f].pump} in the prior config, but this trial logs "
                    f"pump {tr.pump} (column 'pump', default 0)"
                )


def _check_holdout(holdout) -> float:
    value = finite(holdout, "holdout")
    if not 0.0 <= value < 1.0:
        raise ConfigError(f"holdout = {holdout!r}: allowed a fraction 0 <= holdout < 1")
    return value


def identify(
    data: str | Path | Dataset,
    prior: str | Path | GripperConfig = "paper",
    *,
    holdout: float = 0.0,
    seed=0,
    nonlinear: bool | None = None,
    deadband: float = 0.0,
    progress: ProgressFn | None = None,
    sessions: str = "auto",
) -> IdentificationResult:
    """Identify a gripper config from logged trials.

    Parameters
    ----------
    data : str, Path or Dataset
        A CSV file, a folder of CSV files (format: :mod:`softtwin.sysid.data`) or a
        :class:`~softtwin.sysid.data.Dataset`.
    prior : str, Path or GripperConfig, optional
        The config whose structure (pumps, fingers, wiring) the data follow and whose values
        are kept where the data cannot determine them: a preset name, a .toml path or a config.
    holdout : float, optional
        Fraction of the step trials set aside (never fitted) and reported separately,
        0 <= holdout < 1.
    seed : int, optional
        Seed of the hold-out choice and of the spread table's bootstrap, a whole number >= 0.
    nonlinear : bool, optional
        Fit k2, k3: None (default) when a training trial reaches :data:`LARGE_AMPLITUDE` rad.
    deadband : float, optional
        Logged motor speeds of magnitude <= deadband (rad/s) are taken as 0 (encoder noise at
        standstill would otherwise flip the loading/unloading direction). Default 0: as logged.
    progress : callable, optional
        ``progress(done, total)`` after each fit.
    sessions : str, optional
        How trials group into sessions (:func:`session_labels`): "auto" (default), "stem" or
        "none".

    Returns
    -------
    IdentificationResult

    Raises
    ------
    DataError
        Bad data (one line: file, column, line).
    ConfigError
        A bad argument or prior.
    """
    cfg = load_config(prior)
    holdout = _check_holdout(holdout)
    seed = whole_number(seed, "seed")
    deadband = non_negative(deadband, "deadband", "rad/s")
    ds = data if isinstance(data, Dataset) else load_data(data)
    _check_structure(ds, cfg)
    _check_work(ds, cfg)
    from softtwin.sysid.validate import unique_labels

    unique_labels(ds)
    for tr in ds.trials:
        if tr.motor_speed is None and tr.pressure is None:
            raise DataError(
                f"{tr.where('pressure')}: {tr.label} logs only the set point; identify needs "
                f"the measured pressure or the motor speed (softtwin validate replays a set "
                f"point through a regulator config)"
            )
    session_of = session_labels(ds, sessions)
    # a regulator's log (its set point logged, or a regulator in the prior) drives the fingers
    # by its measured pressure; a syringe's pressure-only log rebuilds the motor speed instead
    pressure_driven = all(
        tr.motor_speed is None and tr.pressure is not None for tr in ds.trials
    ) and any(
        tr.pressure_command is not None or cfg.pumps[tr.pump].source == "regulator"
        for tr in ds.trials
    )
    with serial():
        if pressure_driven:
            return _identify_pressure(ds, cfg, holdout, seed, progress, session_of)
        return _identify(ds, cfg, holdout, seed, nonlinear, deadband, progress, session_of)


def _identify(
    ds, cfg, holdout, seed, nonlinear, deadband, progress, session_of=None
) -> IdentificationResult:
    notes: list[str] = []
    params: list[ParameterEstimate] = []
    updates: dict[str, object] = {}
    trials = list(ds.trials)
    # ---- pumps: B, then the engine inputs of every trial
    inputs: list[TrialInput | None] = [None] * len(trials)
    B_used: dict[int, float] = {}
    offsets: list[tuple[float, float, float, int]] = []
    for j in range(cfg.n_pumps):
        mine = [k for k, tr in enumerate(trials) if tr.pump == j]
        prior_b = cfg.pumps[j].B
        if not mine:
            B_used[j] = prior_b
            params.append(
                ParameterEstimate(
                    f"pumps.{j}.B",
                    prior_b,
                    None,
                    None,
                    "kPa/rad",
                    "undetermined",
                    prior_b,
                    "no trial logs this pump; prior kept",
                )
            )
            continue
        for k in mine:
            if trials[k].motor_speed is not None:
                inputs[k] = prepare_trial(trials[k], cfg, prior_b, deadband=deadband)
        motor = [inputs[k] for k in mine if inputs[k] is not None]
        both = [inp for inp in motor if inp.trial.pressure is not None]
        bfit = fit_pump_gain(both, pump_arrays(cfg, j, motor, prior_b)) if both else None
        if bfit is not None and _determined(bfit.x[0], bfit.se[0]):
            B_used[j] = float(bfit.x[0])
            params.append(
                ParameterEstimate(
                    f"pumps.{j}.B",
                    B_used[j],
                    float(bfit.low[0]),
                    float(bfit.high[0]),
                    "kPa/rad",
                    "fitted",
                    prior_b,
                    f"from {len(both)} trial(s) logging motor speed and pressure",
                )
            )
            updates[f"pumps.{j}.B"] = B_used[j]
            offsets.append((float(bfit.x[1]), float(bfit.low[1]), float(bfit.high[1]), j))
        else:
            B_used[j] = prior_b
            why = (
                "no trial logs both motor speed and pressure"
                if not both
                else "the pressure does not follow the motor travel"
            )
            params.append(
                ParameterEstimate(
                    f"pumps.{j}.B",
                    prior_b,
                    None,
                    None,
                    "kPa/rad",
                    "undetermined",
                    prior_b,
                    f"{why}; prior kept",
                )
            )
        for k in mine:
            if inputs[k] is None:
                inputs[k] = prepare_trial(trials[k], cfg, B_used[j])
                notes.append(
                    f"{trials[k].label}: motor speed reconstructed from the pressure as "
                    f"dp/dt / B with B = {B_used[j]:.5g} kPa/rad (deadband "
                    f"{inputs[k].deadband:.3g} rad/s)"
                )
    _offset_parameter(cfg, offsets, params, updates, notes)
    inputs_ok: list[TrialInput] = [inp for inp in inputs if inp is not None]
    # ---- roles
    cyclic = [inp for inp in inputs_ok if inp.n_inflations >= CYCLIC_MIN_CYCLES]
    steps = [inp for inp in inputs_ok if inp.n_inflations < CYCLIC_MIN_CYCLES]
    if not steps:
        raise DataError(
            f"{ds.source}: no step trial (a trial with fewer than "
            f"{CYCLIC_MIN_CYCLES} inflations) to fit the fingers on; only cyclic runs "
            f"were found"
        )
    n_hold = int(round(holdout * len(steps)))
    if holdout > 0 and n_hold == 0:
        n_hold = 1
    if n_hold >= len(steps):
        raise ConfigError(
            f"holdout = {holdout}: leaves no step trial to fit ({len(steps)} step trial(s))"
        )
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    held = set(rng.choice(len(steps), size=n_hold, replace=False).tolist()) if n_hold else set()
    train = [inp for k, inp in enumerate(steps) if k not in held]
    test = [inp for k, inp in enumerate(steps) if k in held]
    # ---- engine arrays per (pump, finger), limits raised to cover every trial of the pump
    bases = {}
    for f, fc in enumerate(cfg.fingers):
        mine = [inp for inp in inputs_ok if inp.pump == fc.pump]
        if mine:
            bases[f] = pump_arrays(cfg, fc.pump, mine, B_used[fc.pump], finger=f)
    _limits(cfg, inputs_ok, B_used, updates, notes)
    # ---- fingers
    logged = sorted({f for inp in train for f in inp.trial.fingers})
    total = len(logged) + (1 if cyclic else 0) + 1
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    finger_fits: dict[int, FingerFit] = {}
    estimates: list[TrialEstimate] = []
    final: dict[int, dict] = {}
    for f, fc in enumerate(cfg.fingers):
        prior_vals = {
            "wn": fc.resolved_wn,
            "zeta_load": fc.zeta_load,
            "zeta_unload": fc.zeta_unload,
            "G": fc.G,
            "k2": fc.k2,
            "k3": fc.k3,
        }
        if f not in logged:
            why = (
                "logged only in held-out trials"
                if any(f in i.trial.fingers for i in test)
                else "not logged in any step trial"
            )
            for name, unit in (
                ("wn", "rad/s"),
                ("zeta_load", ""),
                ("zeta_unload", ""),
                ("G", "rad/kPa"),
                ("k2", "1/rad"),
                ("k3", "1/rad^2"),
            ):
                params.append(
                    ParameterEstimate(
                        f"fingers.{f}.{name}",
                        prior_vals[name],
                        None,
                        None,
                        unit,
                        "undetermined",
                        prior_vals[name],
                        f"finger {why}; prior kept",
                    )
                )
            continue
        mine = [inp for inp in train if f in inp.trial.fingers]
        has_defl = any(inp.has_deflation for inp in mine)
        peak = max(float(np.max(inp.trial.theta_of(f))) for inp in mine)
        use_nl = (peak >= LARGE_AMPLITUDE) if nonlinear is None else bool(nonlinear)
        shared = ["delay"] + (["k2", "k3"] if use_nl else [])
        start = {
            "wn": fc.resolved_wn,
            "zeta_load": fc.zeta_load,
            "zeta_unload": fc.zeta_unload,
            "gain_ratio": 1.0,
            "delay": 0.0,
            "k2": fc.k2,
            "k3": fc.k3,
        }
        sess = dict(zip((t.label for t in ds.trials), session_of or [None] * len(ds.trials)))
        ff = fit_finger(
            mine,
            [bases[f]] * len(mine),
            f,
            start,
            shared,
            fc.G,
            fc.theta_max,
            sessions=[sess.get(inp.trial.label) for inp in mine],
        )
        finger_fits[f] = ff
        tick()
        by_label = {inp.trial.label: inp for inp in mine}
        for tp in ff.trials:
            inp = by_label[tp.label]
            single = (
                not inp.has_deflation
                or abs(inp.speed_unload - inp.speed_load) <= SPEED_TOLERANCE * inp.speed_load
            )
            if single:
                estimates.append(TrialEstimate(tp.label, f, tp.speed, tp.values, tp.se))
        with_pressure = any(inp.trial.pressure is not None for inp in mine)
        final[f] = _finger_parameters(
            f,
            fc,
            ff,
            len(mine),
            has_defl,
            use_nl,
            peak,
            with_pressure,
            B_used[fc.pump],
            cfg.pumps[fc.pump].B,
            _b_rel_se(params, fc.pump),
            params,
            updates,
        )
        if any(inp.input_source == "pressure" for inp in mine):
            k = next(i for i, q in enumerate(params) if q.path == f"fingers.{f}.G")
            params[k] = replace(
                params[k],
                note=params[k].note + "; the interval is the sensor noise's only: the motor "
                "speed rebuilt from the pressure adds an error of about 1% (docs/sysid.md)",
            )
    correlations = {f: _motor_correlations(ff) for f, ff in finger_fits.items()}
    session_of_label = dict(zip((t.label for t in ds.trials), session_of or []))
    session_gains = _motor_session_gains(cfg, finger_fits, params, updates, session_of_label)
    for f, c in correlations.items():
        notes.extend(_correlation_notes(f, c))
    # ---- spread table
    table = spread_table(estimates, seed=seed)
    _spread_parameters(cfg, table, params, updates, notes, estimates)
    # ---- softening
    soft = None
    law = (
        cfg.softening.d_inf,
        cfg.softening.N_c,
        0.0 if cfg.softening.tau_rec == 0 else 1.0 / cfg.softening.tau_rec,
    )
    if cyclic:
        soft = fit_softening(cyclic, [bases[inp.trial.fingers[0]] for inp in cyclic], final, law)
        tick()
    _softening_parameters(cfg, soft, params, updates, notes, bool(cyclic))
    # ---- the config, then every trial re-run through it
    _delay_parameter(cfg, finger_fits, params, updates, notes)
    updates["name"] = f"{cfg.name}-identified"
    label = " (SYNTHETIC data)" if ds.synthetic else ""
    updates["description"] = f"Identified by softtwin identify from {ds.source}{label}"
    fitted = _with_stable_substeps(cfg, updates, notes)
    # the written config is replayed as written: one angle sensor delay for every finger
    delays = {f: fitted.sensors.angle_delay for f in final}
    fits_train = [_evaluate(fitted, inp, delays, "train") for inp in train]
    for tf in fits_train:
        for f in tf.fingers:
            ff = finger_fits.get(f)
            own = [tp for tp in ff.trials if tp.label == tf.label] if ff is not None else []
            if own:
                tf.fit_percent_own[f] = own[0].fit_percent
    fits_hold = [_evaluate(fitted, inp, delays, "holdout") for inp in test]
    fits_cyc = [_evaluate(fitted, inp, delays, "cyclic") for inp in cyclic]
    tick()
    warn = _gap_warnings(fits_train)
    for f, ff in finger_fits.items():
        for name in ff.lsq.at_bound():
            if name == "delay" and ff.lsq.value(name) <= 0.0:
                continue  # no delay is a physical limit, not the edge of the search
            warn.append(
                f"finger {f}: {name} sits at a bound of its search ({ff.lsq.value(name):.4g})"
            )
    if ds.synthetic:
        notes.insert(0, "the data are labelled SYNTHETIC (generated by a simulation, not measured)")
    return IdentificationResult(
        config=fitted,
        prior=cfg,
        parameters=params,
        trial_fits=fits_train,
        holdout_fits=fits_hold,
        cyclic_fits=fits_cyc,
        trial_estimates=estimates,
        spread=table,
        softening=soft,
        notes=notes,
        warnings=list(ds.warnings) + warn,
        source=ds.source,
        synthetic=ds.synthetic,
        finger_fits=finger_fits,
        session_gains=session_gains,
        correlations=correlations,
    )


def _motor_session_gains(cfg, finger_fits, params, updates, session_of) -> list[SessionGain]:
    """Each session's gain per finger (one input gain per session in the joint fit; the trials
    of a session share it, so their own gains are not fitted: NaN) and the between-session
    spread as ``uncertainty.sigma_gain``."""
    out: list[SessionGain] = []
    spreads = []
    for f, ff in finger_fits.items():
        if not ff.session_gains:
            continue
        gains = ff.session_gains
        for key, g in gains.items():
            labels = [tp.label for tp in ff.trials if (session_of.get(tp.label) or "-") == key]
            out.append(SessionGain(key, f, g, dict.fromkeys(labels, float("nan")), float("nan")))
            params.append(
                ParameterEstimate(
                    f"sessions.{key}.fingers.{f}.G",
                    g,
                    None,
                    None,
                    "rad/kPa",
                    "derived",
                    None,
                    f"the session's input gain over the nominal wn^2 ({len(labels)} trials fitted)",
                )
            )
        vals = list(gains.values())
        spreads.append((float(np.std(vals, ddof=1) / np.mean(vals)), f, len(vals)))
    prior = cfg.uncertainty.sigma_gain
    if not spreads:
        params.append(
            ParameterEstimate(
                "uncertainty.sigma_gain",
                prior,
                None,
                None,
                "",
                "undetermined",
                prior,
                "one session: no between-session spread to measure; prior kept",
            )
        )
        return out
    sig = float(np.mean([s[0] for s in spreads]))
    params.append(
        ParameterEstimate(
            "uncertainty.sigma_gain",
            sig,
            None,
            None,
            "",
            "fitted",
            prior,
            f"relative spread of the session gains over {spreads[0][2]} sessions"
            + (f", mean over {len(spreads)} fingers" if len(spreads) > 1 else ""),
        )
    )
    updates["uncertainty.sigma_gain"] = min(sig, 1.0)
    return out


def _nominal_cov(ff: FingerFit) -> tuple[list[str], np.ndarray, np.ndarray]:
    """A finger's nominal parameters (wn, damping ratios, G and the shared ones), their values
    and joint covariance, mapped from the joint fit's covariance.

    The nominal wn and damping ratios are the means of the trials' values and G = a0 / wn^2,
    so their covariance is the linear (delta-method) map of the fit's, correlations included.
    """
    names = ff.lsq.names
    rows, out_names = [], []
    for name in ("wn", "zeta_load", "zeta_unload"):
        idx = [k for k, n in enumerate(names) if n.endswith(":" + name)]
        if idx:
            row = np.zeros(len(names))
            row[idx] = 1.0 / len(idx)
            rows.append(row)
            out_names.append(name)
    ratios = [k for k, n in enumerate(names) if n.endswith(":input_ratio")]
    if ratios:  # one input gain per session: the nominal one is their mean
        row = np.zeros(len(names))
        row[ratios] = 1.0 / len(ratios)
        rows.append(row)
        out_names.append("input_ratio")
    for n in [n for n in names if ":" not in n]:
        row = np.zeros(len(names))
        row[names.index(n)] = 1.0
        rows.append(row)
        out_names.append(n)
    T = np.array(rows)
    cov = T @ ff.lsq.cov @ T.T
    vals = T @ ff.lsq.x
    # input_ratio -> G = a0 / wn^2: dG = G (d input_ratio / input_ratio - 2 d wn / wn)
    i_wn, i_in = out_names.index("wn"), out_names.index("input_ratio")
    g = ff.gain
    J = np.eye(len(out_names))
    J[i_in] = 0.0
    J[i_in, i_in] = g / vals[i_in]
    J[i_in, i_wn] = -2.0 * g / vals[i_wn]
    cov = J @ cov @ J.T
    vals = vals.copy()
    vals[i_in] = g
    out_names[i_in] = "G"
    return out_names, vals, cov


def _motor_correlations(ff: FingerFit) -> dict:
    """Correlation matrix and best-determined combinations of a finger's nominal parameters."""
    from softtwin.sysid.driven_fit import combinations

    out_names, vals, cov = _nominal_cov(ff)
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    ok = np.isfinite(sd) & (sd > 0)
    scale = np.where(ok, sd, 1.0)
    corr = np.where(np.outer(ok, ok), cov / np.outer(scale, scale), np.nan)
    return {
        "names": out_names,
        "matrix": corr.tolist(),
        "combinations": combinations(
            out_names, vals, cov, positive=["wn", "zeta_load", "zeta_unload", "G"]
        ),
    }


def _correlation_notes(f: int, c: dict) -> list[str]:
    """Notes naming strongly correlated pairs and the best- and least-determined combinations."""
    names, m = c["names"], np.asarray(c["matrix"], dtype=float)
    out = [
        f"finger {f}: {names[a]} and {names[b]} are correlated (corr {m[a, b]:+.3f}); each is "
        f"fitted jointly with the other and written together"
        for a in range(len(names))
        for b in range(a + 1, len(names))
        if np.isfinite(m[a, b]) and abs(m[a, b]) > STRONG_CORRELATION
    ]
    combos = c["combinations"]
    if combos:
        best, worst = combos[0], combos[-1]
        out.append(
            f"finger {f}: best-determined combination {best['expression']} = "
            f"{best['value']:.5g} (+-{100 * best['rel_se']:.2g}% s.e.); least determined "
            f"{worst['expression']} (+-{100 * worst['rel_se']:.2g}%)"
        )
    return out


def _with_stable_substeps(cfg: GripperConfig, updates: dict, notes: list[str]) -> GripperConfig:
    """The prior with ``updates``, its ``substeps`` raised when the fitted stiffness and damping
    need smaller RK4 steps (the config's stability bound, ``GripperConfig.fastest_rate``)."""
    from softtwin.config import RK4_LIMIT

    trial = cfg.with_updates(updates | {"substeps": 1000})
    rate = max(trial.fastest_rate(i) for i in range(trial.n_fingers))
    need = max(cfg.substeps, math.ceil(trial.dt * rate / RK4_LIMIT))
    if need > cfg.substeps:
        notes.append(
            f"substeps raised from {cfg.substeps} to {need}: the fitted fingers' fastest rate "
            f"{rate:.4g} 1/s needs RK4 steps of at most {RK4_LIMIT / rate:.3g} s"
        )
    return cfg.with_updates(updates | {"substeps": need})


def _offset_parameter(cfg, offsets, params, updates, notes) -> None:
    """The pressure sensor's offset: fitted with B (p = B q + offset) on each pump's trials."""
    prior = cfg.sensors.pressure_offset
    if not offsets:
        params.append(
            ParameterEstimate(
                "sensors.pressure_offset",
                prior,
                None,
                None,
                "kPa",
                "undetermined",
                prior,
                "no trial logs both motor speed and pressure; prior kept",
            )
        )
        return
    v = float(np.median([o[0] for o in offsets]))
    lo, hi = min(o[1] for o in offsets), max(o[2] for o in offsets)
    note = (
        f"fitted with pumps.{offsets[0][3]}.B (p = B q + offset)"
        if len(offsets) == 1
        else f"median of {len(offsets)} pumps' fits; interval spans theirs"
    )
    params.append(
        ParameterEstimate("sensors.pressure_offset", v, lo, hi, "kPa", "fitted", prior, note)
    )
    updates["sensors.pressure_offset"] = v


def _delay_parameter(cfg, finger_fits, params, updates, notes) -> None:
    """The angle sensor delay of the config: the fingers' fitted delays (their median)."""
    got = [
        (ff.values["delay"], *ff.intervals["delay"])
        for ff in finger_fits.values()
        if np.isfinite(ff.se.get("delay", np.inf))
    ]
    prior = cfg.sensors.angle_delay
    if not got:
        params.append(
            ParameterEstimate(
                "sensors.angle_delay",
                prior,
                None,
                None,
                "s",
                "undetermined",
                prior,
                "no finger fit determines the delay; prior kept",
            )
        )
        return
    v = max(float(np.median([g[0] for g in got])), 0.0)
    lo, hi = max(min(g[1] for g in got), 0.0), max(g[2] for g in got)
    note = (
        "the fingers' fitted delay"
        if len(got) == 1
        else (f"median of {len(got)} fingers' fitted delays; interval spans theirs")
    )
    params.append(ParameterEstimate("sensors.angle_delay", v, lo, hi, "s", "fitted", prior, note))
    updates["sensors.angle_delay"] = v
    if len(got) > 1 and max(g[0] for g in got) - min(g[0] for g in got) > 0.05:
        notes.append(
            "the fingers' angle delays differ by more than 0.05 s; the config holds one "
            "delay for every finger (their median)"
        )


def _determined(value: float, se: float, floor: float = 0.0) -> bool:
    """A parameter is determined when its 95% half-width is below its value, or below
    ``floor`` for a parameter whose value may be zero (a softening d_inf of 0 is an answer)."""
    return bool(np.isfinite(se) and np.isfinite(value) and 1.96 * se < max(abs(value), floor))


def _b_rel_se(params, pump) -> float:
    for p in params:
        if p.path == f"pumps.{pump}.B" and p.status == "fitted":
            return (p.high - p.low) / 2 / 1.96 / p.value
    return 0.0


def _finger_parameters(
    f,
    fc,
    ff: FingerFit,
    n_trials,
    has_defl,
    use_nl,
    peak,
    with_pressure,
    b_used,
    b_prior,
    b_rel_se,
    params,
    updates,
) -> dict:
    """Turn a finger fit into parameter estimates and config updates; returns the values the
    config holds (plus the delay)."""
    out = {"delay": ff.values["delay"]}
    base = f"fingers.{f}"

    def add(name, unit, value, low, high, status, prior, note=""):
        params.append(
            ParameterEstimate(f"{base}.{name}", float(value), low, high, unit, status, prior, note)
        )

    for name, prior in (
        ("wn", fc.resolved_wn),
        ("zeta_load", fc.zeta_load),
        ("zeta_unload", fc.zeta_unload),
    ):
        unit = "rad/s" if name == "wn" else ""
        if name not in ff.free:
            add(
                name,
                unit,
                prior,
                None,
                None,
                "undetermined",
                prior,
                "no deflation in the training trials: zeta_unload is not informed; prior kept",
            )
            out[name] = prior
            continue
        v, se = ff.values[name], ff.se[name]
        lo, hi = ff.intervals[name]
        n_own = sum(1 for tp in ff.trials if name in tp.values)
        note = f"mean of {n_own} trial fit(s)"
        if not _determined(v, se):
            # written anyway: the fitted set is consistent, its combinations are determined
            note += (
                "; 95% interval wider than the value: correlated with the other parameters "
                "(see correlations), written together with them"
            )
        add(name, unit, v, _finite(lo), _finite(hi), "fitted", prior, note)
        updates[f"{base}.{name}"] = v
        out[name] = v
    if fc.wn is None:
        for geo in ("E", "I", "L"):
            updates[f"{base}.{geo}"] = None
    # static gain
    r, se_r = ff.values["gain_ratio"], ff.se["gain_ratio"]
    g = r * fc.G
    if np.isfinite(r) and r > 0:
        # G's variance from the joint covariance (correlations of a0 and wn included), plus
        # the trial-to-trial scatter of the nominal wn beyond the noise, propagated to G
        nn, nv, nc = _nominal_cov(ff)
        iw, ig = nn.index("wn"), nn.index("G")
        extra = max(ff.se["wn"] ** 2 - float(nc[iw, iw]), 0.0) * (2.0 * g / nv[iw]) ** 2
        se_r = math.sqrt(max(float(nc[ig, ig]), 0.0) + extra) / fc.G
        rel = math.hypot(se_r / r, b_rel_se if with_pressure else 0.0)
        k = ff.lsq.quantile
        lo, hi = _finite(g * (1 - k * rel)), _finite(g * (1 + k * rel))
        gb = g * b_used
        if with_pressure:
            add(
                "G",
                "rad/kPa",
                g,
                lo,
                hi,
                "fitted",
                fc.G,
                "from angle against pressure (G = wn_nom^2 G / wn^2 of the fit)",
            )
        else:
            add(
                "G",
                "rad/kPa",
                g,
                lo,
                hi,
                "fitted",
                fc.G,
                f"only G*B is identifiable from motor speed alone; G = (G*B) / B with the "
                f"prior B = {b_prior:.5g} kPa/rad",
            )
        add(
            "GB",
            "rad/rad",
            gb,
            gb * (1 - k * rel),
            gb * (1 + k * rel),
            "derived",
            fc.G * b_prior,
            "static gain from motor travel to angle, G*B",
        )
        if not _determined(r, se_r):
            params[-2] = replace(
                params[-2],
                note=params[-2].note + "; 95% interval wider than the value: correlated with "
                "the other parameters (see correlations), written together with them",
            )
        updates[f"{base}.G"] = g
        out["G"] = g
    else:
        add(
            "G",
            "rad/kPa",
            fc.G,
            None,
            None,
            "undetermined",
            fc.G,
            "static gain not determined; prior kept",
        )
        out["G"] = fc.G
    # stiffening
    for name, unit, prior in (("k2", "1/rad", fc.k2), ("k3", "1/rad^2", fc.k3)):
        if use_nl:
            v = ff.values[name]
            lo, hi = ff.intervals[name]
            if np.isfinite(lo) and np.isfinite(hi):
                add(
                    name,
                    unit,
                    v,
                    lo,
                    hi,
                    "fitted",
                    prior,
                    f"largest angle in the training trials {peak:.3g} rad",
                )
                updates[f"{base}.{name}"] = v
                out[name] = v
                continue
            note = "not determined by the data (singular Jacobian); prior kept"
        else:
            note = (
                f"no large-amplitude trial (largest angle {peak:.3g} rad < "
                f"{LARGE_AMPLITUDE} rad); prior kept"
            )
        add(name, unit, prior, None, None, "undetermined", prior, note)
        out[name] = prior
    lo, hi = ff.intervals["delay"]
    add(
        "delay",
        "s",
        ff.values["delay"],
        max(lo, 0.0),
        hi,
        "nuisance",
        None,
        f"angle sensor delay over {n_trials} trial(s); written as sensors.angle_delay",
    )
    return out


def _spread_parameters(cfg, table, params, updates, notes, estimates) -> None:
    unc = cfg.uncertainty
    if table is None:
        why = "no trial fits" if not estimates else "no speed with at least 3 repeated trials"
        for k, v in enumerate(unc.speeds):
            for name, vals in (("sigma_zeta", unc.sigma_zeta), ("sigma_wn", unc.sigma_wn)):
                params.append(
                    ParameterEstimate(
                        f"uncertainty.{name}.{k}",
                        vals[k],
                        None,
                        None,
                        "rad/s" if name == "sigma_wn" else "",
                        "undetermined",
                        vals[k],
                        f"{why}; prior table kept (at {v:.4g} rad/s)",
                    )
                )
        for f, fc in enumerate(cfg.fingers):
            params.append(
                ParameterEstimate(
                    f"fingers.{f}.spread_scale",
                    fc.spread_scale,
                    None,
                    None,
                    "",
                    "undetermined",
                    fc.spread_scale,
                    f"{why}; prior kept",
                )
            )
        return
    notes.extend(table.notes)
    for k, v in enumerate(table.speeds):
        params.append(
            ParameterEstimate(
                f"uncertainty.speeds.{k}",
                float(v),
                None,
                None,
                "rad/s",
                "derived",
                None,
                f"mean speed of {table.n_trials[k]} repeated trials",
            )
        )
        for name, vals, ci in (
            ("sigma_zeta", table.sigma_zeta, table.sigma_zeta_ci),
            ("sigma_wn", table.sigma_wn, table.sigma_wn_ci),
        ):
            params.append(
                ParameterEstimate(
                    f"uncertainty.{name}.{k}",
                    float(vals[k]),
                    _finite(float(ci[k, 0])),
                    _finite(float(ci[k, 1])),
                    "rad/s" if name == "sigma_wn" else "",
                    "fitted",
                    None,
                    f"{table.n_trials[k]} trials at {v:.4g} rad/s",
                )
            )
    updates["uncertainty.speeds"] = [float(v) for v in table.speeds]
    updates["uncertainty.sigma_zeta"] = [float(v) for v in table.sigma_zeta]
    updates["uncertainty.sigma_wn"] = [float(v) for v in table.sigma_wn]
    for f, fc in enumerate(cfg.fingers):
        if f in table.spread_scale:
            c = table.spread_scale[f]
            lo, hi = table.spread_scale_ci[f]
            params.append(
                ParameterEstimate(
                    f"fingers.{f}.spread_scale",
                    c,
                    _finite(lo),
                    _finite(hi),
                    "",
                    "fitted",
                    fc.spread_scale,
                    "relative to the mean over the fingers in the spread data",
                )
            )
            updates[f"fingers.{f}.spread_scale"] = c
        else:
            params.append(
                ParameterEstimate(
                    f"fingers.{f}.spread_scale",
                    fc.spread_scale,
                    None,
                    None,
                    "",
                    "undetermined",
                    fc.spread_scale,
                    "no repeated trials of this finger; prior kept",
                )
            )


def _softening_parameters(cfg, soft: SofteningFit | None, params, updates, notes, had_cyclic):
    sc = cfg.softening
    if soft is None:
        why = (
            "no cyclic run (a trial with >= 5 inflations)"
            if not had_cyclic
            else "no fitted finger in the cyclic runs"
        )
        for name, unit in (("d_inf", ""), ("N_c", "cycles"), ("tau_rec", "s")):
            v = getattr(sc, name)
            params.append(
                ParameterEstimate(
                    f"softening.{name}",
                    v,
                    None,
                    None,
                    unit,
                    "undetermined",
                    v,
                    f"{why}; prior kept",
                )
            )
        return
    lsq = soft.lsq
    notes.extend(soft.notes)
    loss, loss_se = soft.loss()
    k = lsq.quantile
    params.append(
        ParameterEstimate(
            "softening.loss",
            loss,
            max(loss - k * loss_se, 0.0),
            loss + k * loss_se,
            "",
            "derived",
            None,
            f"stiffness lost over the {soft.n_cycles} cycles of the run, 1 - s(N)",
        )
    )
    if loss + k * loss_se < NO_SOFTENING:
        params.append(
            ParameterEstimate(
                "softening.d_inf",
                0.0,
                None,
                None,
                "",
                "fitted",
                sc.d_inf,
                f"no softening over {soft.n_cycles} cycles "
                f"(loss < {loss + k * loss_se:.2g}); set to 0",
            )
        )
        updates["softening.d_inf"] = 0.0
        for name, unit in (("N_c", "cycles"), ("tau_rec", "s")):
            v = getattr(sc, name)
            params.append(
                ParameterEstimate(
                    f"softening.{name}",
                    v,
                    None,
                    None,
                    unit,
                    "undetermined",
                    v,
                    "no softening in the data, so nothing to inform it; prior kept",
                )
            )
        return
    for name, unit, floor in (("d_inf", "", 0.0), ("N_c", "cycles", 0.0)):
        v, se = lsq.value(name), lsq.stderr(name)
        lo, hi = lsq.interval(name)
        prior = getattr(sc, name)
        if _determined(v, se, floor):
            params.append(
                ParameterEstimate(
                    f"softening.{name}",
                    v,
                    max(lo, 0.0),
                    hi,
                    unit,
                    "fitted",
                    prior,
                    "engine fit of the cyclic run(s)",
                )
            )
            updates[f"softening.{name}"] = v
        else:
            params.append(
                ParameterEstimate(
                    f"softening.{name}",
                    prior,
                    None,
                    None,
                    unit,
                    "undetermined",
                    prior,
                    f"fit gave {v:.4g} with a 95% interval wider than the value; prior kept",
                )
            )
    prior = sc.tau_rec
    if soft.recovery_fitted:
        rate, (lo, hi) = lsq.value("recovery_rate"), lsq.interval("recovery_rate")
        if lo > 0 and np.isfinite(hi):
            tau = 1.0 / rate
            params.append(
                ParameterEstimate(
                    "softening.tau_rec",
                    tau,
                    1.0 / hi,
                    1.0 / lo,
                    "s",
                    "fitted",
                    prior,
                    f"longest rest {soft.longest_rest:.4g} s",
                )
            )
            updates["softening.tau_rec"] = tau
            return
        if np.isfinite(hi) and hi * soft.longest_rest < 0.2:
            # at most 20% of the softening could have recovered over the longest rest: none seen
            tau_lo = 1.0 / hi if hi > 0 else None
            bound = "" if tau_lo is None else f" (tau_rec > {tau_lo:.4g} s)"
            params.append(
                ParameterEstimate(
                    "softening.tau_rec",
                    0.0,
                    tau_lo,
                    None,
                    "s",
                    "fitted",
                    prior,
                    f"no recovery over a rest of "
                    f"{soft.longest_rest:.4g} s{bound}; set to 0, "
                    f"recovery off",
                )
            )
            updates["softening.tau_rec"] = 0.0
            return
        note = (
            f"recovery not determined over a rest of {soft.longest_rest:.4g} s (rate "
            f"{rate:.3g} 1/s, interval includes 0); prior kept"
        )
    else:
        note = (
            f"no rest of at least 20 s in the cyclic run (longest {soft.longest_rest:.3g} s); "
            f"prior kept"
        )
    params.append(
        ParameterEstimate("softening.tau_rec", prior, None, None, "s", "undetermined", prior, note)
    )


def _limits(cfg, inputs, B_used, updates, notes) -> None:
    """Raise (never lower) a pump's stroke, max_pressure or max_speed the data exceed."""
    for j, pc in enumerate(cfg.pumps):
        mine = [inp for inp in inputs if inp.pump == j]
        if not mine:
            continue
        travel = max(inp.max_travel for inp in mine)
        speed = max(float(np.abs(inp.w).max()) for inp in mine)
        pressure = max(
            [travel * B_used[j]]
            + [float(np.max(inp.trial.pressure)) for inp in mine if inp.trial.pressure is not None]
        )
        for name, need, unit in (
            ("stroke", travel, "rad"),
            ("max_pressure", pressure, "kPa"),
            ("max_speed", speed, "rad/s"),
        ):
            have = getattr(pc, name)
            if need > have:
                new = float(f"{need * 1.05:.4g}")
                updates[f"pumps.{j}.{name}"] = new
                notes.append(
                    f"pumps.{j}.{name} raised from {have:.5g} to {new:.5g} {unit}: the "
                    f"logged trials reach {need:.5g} {unit}"
                )


def _evaluate(cfg: GripperConfig, inp: TrialInput, delays: dict[int, float], role: str) -> TrialFit:
    """Re-run a trial through :func:`softtwin.simulate` with the fitted config."""
    profile = np.zeros((cfg.n_pumps, inp.n_steps))
    profile[inp.pump] = inp.w
    run = simulate(cfg, motor_speed=profile, dt=inp.dt, nominal=True)
    fingers = inp.trial.fingers
    grid = run.theta[list(fingers)]
    sim = delayed(inp, grid, [delays.get(f, 0.0) for f in fingers])
    meas = np.asarray(inp.trial.theta)
    fit = {f: fit_percent(meas[a], sim[a]) for a, f in enumerate(fingers)}
    rmse = {f: float(np.sqrt(np.mean((meas[a] - sim[a]) ** 2))) for a, f in enumerate(fingers)}
    metrics = {}
    if role != "cyclic":
        for a, f in enumerate(fingers):
            m, s = segment_metrics(inp, meas[a]), segment_metrics(inp, sim[a])
            metrics[f] = {
                key: {"measured": m[key].to_dict(), "simulated": s[key].to_dict()}
                for key in m
                if key in s
            }
    return TrialFit(
        inp.trial.label,
        role,
        inp.pump,
        fingers,
        inp.speed_load,
        inp.t,
        meas,
        sim,
        fit,
        rmse,
        metrics,
    )


# ----------------------------------------------------------------------------- pressure-driven

#: A fitted sensor delay is kept when its 95% half-width is below this, s.
DELAY_RESOLUTION = 0.05
#: A fitted pressure offset is kept when its 95% half-width is below this fraction of the
#: largest logged pressure.
OFFSET_RESOLUTION = 0.02
#: Written-config fit this many points below a trial's own fit raises a warning, percent.
FIT_GAP = 10.0
#: Pairs of parameters correlated more strongly than this are named in the notes.
STRONG_CORRELATION = 0.9


def session_labels(ds: Dataset, sessions: str = "auto") -> list[str | None]:
    """Return the session of every trial.

    Parameters
    ----------
    ds : Dataset
        The data.
    sessions : str, optional
        "auto": the data's ``session`` column or session folders, else the file-name stem
        (the name without a trailing ``_<number>``) when the stems group the files into at
        least two sessions of which one holds several trials; "stem": always the stems;
        "none": one session.

    Returns
    -------
    list of str or None
        One per trial, None for "no session".

    Raises
    ------
    ConfigError
        For another ``sessions``.
    """
    import re

    if sessions not in ("auto", "stem", "none"):
        raise ConfigError(f"sessions = {sessions!r}: allowed 'auto', 'stem' or 'none'")
    if sessions == "none":
        return [None] * len(ds.trials)
    if sessions == "auto" and ds.sessions:
        return [t.session for t in ds.trials]
    stems = [re.sub(r"_\d+$", "", Path(t.source).stem) for t in ds.trials]
    if sessions == "stem":
        return list(stems)
    distinct = set(stems)
    if len(distinct) >= 2 and len(distinct) < len(stems):
        return list(stems)
    return [None] * len(ds.trials)


@dataclass
class SessionGain:
    """The static gain of one finger in one session.

    Parameters
    ----------
    session : str
        The session.
    finger : int
        The config finger.
    gain : float
        Mean of the session's trial gains, rad/kPa.
    trials : dict of str to float
        Each trial's own gain, rad/kPa.
    spread : float
        Largest over smallest trial gain of the session (1 for one trial).
    """

    session: str
    finger: int
    gain: float
    trials: dict[str, float]
    spread: float

    def to_dict(self) -> dict:
        """Return the gain as a JSON-ready dict."""
        return {
            "session": self.session,
            "finger": self.finger,
            "gain": self.gain,
            "trials": dict(self.trials),
            "spread": self.spread,
        }


def _split(items, holdout, seed):
    n_hold = int(round(holdout * len(items)))
    if holdout > 0 and n_hold == 0:
        n_hold = 1
    if n_hold >= len(items):
        raise ConfigError(
            f"holdout = {holdout}: leaves no step trial to fit ({len(items)} step trial(s))"
        )
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    held = set(rng.choice(len(items), size=n_hold, replace=False).tolist()) if n_hold else set()
    return (
        [x for k, x in enumerate(items) if k not in held],
        [x for k, x in enumerate(items) if k in held],
    )


def _identify_pressure(ds, cfg, holdout, seed, progress, session_of) -> IdentificationResult:
    """The pressure-driven identification (:mod:`.driven_fit`): every trial logs the pressure."""
    from scipy.stats import t as student_t

    from softtwin.model.params import GripperArrays
    from softtwin.sysid.driven_fit import combinations, fit_pressure_finger, fit_regulator

    notes: list[str] = [
        "every trial logs the measured pressure: it drives the fingers directly (the "
        "pressure-driven fit, docs/sysid.md)"
    ]
    warn: list[str] = []
    params: list[ParameterEstimate] = []
    updates: dict[str, object] = {}
    trials = list(ds.trials)
    sess = dict(zip((t.label for t in trials), session_of))
    train, test = _split(trials, holdout, seed)
    logged = sorted({f for tr in train for f in tr.fingers})
    total = cfg.n_pumps + len(logged) + 1
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    # ---- fingers
    fits: dict[int, object] = {}
    sensors: dict[str, list[tuple]] = {"angle_delay": [], "pressure_offset": []}
    session_gains: list[SessionGain] = []
    correlations: dict[int, dict] = {}
    arrays = GripperArrays.from_config(cfg)
    for f, fc in enumerate(cfg.fingers):
        if f not in logged:
            for name, unit, v in (
                ("wn", "rad/s", fc.resolved_wn),
                ("zeta_load", "", fc.zeta_load),
                ("zeta_unload", "", fc.zeta_unload),
                ("G", "rad/kPa", fc.G),
            ):
                params.append(
                    ParameterEstimate(
                        f"fingers.{f}.{name}",
                        v,
                        None,
                        None,
                        unit,
                        "undetermined",
                        v,
                        "finger not logged in any training trial; prior kept",
                    )
                )
            continue
        mine = [tr for tr in train if f in tr.fingers]
        pmax = max(float(np.max(tr.pressure)) for tr in mine)
        prior = {
            "wn": fc.resolved_wn,
            "zeta_load": fc.zeta_load,
            "zeta_unload": fc.zeta_unload,
            "G": fc.G,
            "delay": cfg.sensors.angle_delay,
            "offset": cfg.sensors.pressure_offset,
            "pressure_gain": cfg.sensors.pressure_gain,
            "k2": fc.k2,
            "k3": fc.k3,
            "theta_max": fc.theta_max,
            "max_pressure": max(cfg.pumps[fc.pump].max_pressure, pmax),
        }
        ff = fit_pressure_finger(mine, f, prior, arrays)
        keep_delay = _resolved(ff, "delay", DELAY_RESOLUTION)
        keep_offset = _resolved(ff, "offset", OFFSET_RESOLUTION * pmax)
        dropped = []
        if not keep_delay:
            dropped.append(
                f"the angle delay ({_hw_text(ff, 'delay', 's')}, wider than +-{DELAY_RESOLUTION} s)"
            )
        if not keep_offset:
            dropped.append(
                f"the pressure offset ({_hw_text(ff, 'offset', 'kPa')}, wider than "
                f"+-{OFFSET_RESOLUTION * pmax:.3g} kPa)"
            )
        if dropped:
            notes.append(
                f"finger {f}: the data do not determine {' and '.join(dropped)}; refitted "
                f"with the prior's value"
            )
            ff = fit_pressure_finger(
                mine, f, prior, arrays, fit_delay=keep_delay, fit_offset=keep_offset
            )
        tick()
        fits[f] = ff
        # sessions and the nominal gain
        by_session: dict[str, list[str]] = {}
        for tr in mine:
            key = sess[tr.label]
            by_session.setdefault("all" if key is None else key, []).append(tr.label)
        weights = np.zeros(len(mine))
        order = [tr.label for tr in mine]
        for labels in by_session.values():
            for lab in labels:
                weights[order.index(lab)] = 1.0 / (len(by_session) * len(labels))
        names, vals, cov = ff.summary_cov(weights)
        g = float(vals[-1])
        means = []
        for key, labels in by_session.items():
            gs = {lab: ff.gains[lab] for lab in labels}
            m = float(np.mean(list(gs.values())))
            means.append(m)
            spread = max(gs.values()) / min(gs.values())
            session_gains.append(SessionGain(key, f, m, gs, spread))
            if len(gs) > 1 and spread > 1.2:
                warn.append(
                    f"session {key}, finger {f}: the trials' gains disagree by {spread:.2f}x "
                    f"({min(gs.values()):.4g} to {max(gs.values()):.4g} rad/kPa)"
                )
        q = ff.lsq.quantile
        hw = q * math.sqrt(max(float(cov[-1, -1]), 0.0))
        scatter = means if len(means) >= 2 else list(ff.gains.values())
        if len(scatter) >= 2:
            k = float(student_t.ppf(0.975, len(scatter) - 1))
            hw = max(hw, k * float(np.std(scatter, ddof=1)) / math.sqrt(len(scatter)))
        sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
        corr = cov / np.outer(np.where(sd > 0, sd, 1.0), np.where(sd > 0, sd, 1.0))
        combos = combinations(names, vals, cov, positive=["wn", "zeta_load", "zeta_unload", "G"])
        correlations[f] = {"names": names, "matrix": corr.tolist(), "combinations": combos}
        strong = [
            (names[a], names[b], float(corr[a, b]))
            for a in range(len(names))
            for b in range(a + 1, len(names))
            if abs(corr[a, b]) > STRONG_CORRELATION
        ]
        notes.extend(_correlation_notes(f, correlations[f]))
        base = f"fingers.{f}"
        for name, unit, prior_v in (
            ("wn", "rad/s", fc.resolved_wn),
            ("zeta_load", "", fc.zeta_load),
            ("zeta_unload", "", fc.zeta_unload),
        ):
            if name not in ff.names:
                params.append(
                    ParameterEstimate(
                        f"{base}.{name}",
                        prior_v,
                        None,
                        None,
                        unit,
                        "undetermined",
                        prior_v,
                        "no unloading in the training trials; prior kept",
                    )
                )
                continue
            v = ff.lsq.value(name)
            lo, hi = ff.lsq.interval(name)
            partner = [
                f"{b if a == name else a} ({c:+.2f})" for a, b, c in strong if name in (a, b)
            ]
            note = "joint fit over the trials" + (
                f"; correlated with {', '.join(partner)}" if partner else ""
            )
            params.append(
                ParameterEstimate(f"{base}.{name}", v, lo, hi, unit, "fitted", prior_v, note)
            )
            updates[f"{base}.{name}"] = v
        if fc.wn is None:
            for geo in ("E", "I", "L", "M_eq"):
                updates[f"{base}.{geo}"] = None
        params.append(
            ParameterEstimate(
                f"{base}.G",
                g,
                g - hw,
                g + hw,
                "rad/kPa",
                "fitted",
                fc.G,
                f"mean over {len(by_session)} session(s) of the trials' own gains",
            )
        )
        updates[f"{base}.G"] = g
        for sg in session_gains:
            if sg.finger == f and len(by_session) > 1:
                params.append(
                    ParameterEstimate(
                        f"sessions.{sg.session}.{base}.G",
                        sg.gain,
                        min(sg.trials.values()),
                        max(sg.trials.values()),
                        "rad/kPa",
                        "derived",
                        None,
                        f"mean of {len(sg.trials)} trial(s); range of the trials' gains",
                    )
                )
        if len(means) >= 2:
            sig = float(np.std(means, ddof=1) / np.mean(means))
            params.append(
                ParameterEstimate(
                    "uncertainty.sigma_gain",
                    sig,
                    None,
                    None,
                    "",
                    "fitted",
                    cfg.uncertainty.sigma_gain,
                    f"relative spread of finger {f}'s gain over {len(means)} sessions",
                )
            )
            updates["uncertainty.sigma_gain"] = float(min(sig, 1.0))
        for cname, key in (("delay", "angle_delay"), ("offset", "pressure_offset")):
            if cname in ff.names:
                lo, hi = ff.lsq.interval(cname)
                sensors[key].append((ff.lsq.value(cname), lo, hi, f))
        for name in ff.at_bound():
            if name == "delay" and ff.lsq.value(name) <= 0.0:
                notes.append(f"finger {f}: the angle delay is at its physical limit, 0 s")
                continue
            warn.append(
                f"finger {f}: {name} sits at a bound of its search ({ff.lsq.value(name):.4g})"
            )
    if "uncertainty.sigma_gain" not in updates:
        params.append(
            ParameterEstimate(
                "uncertainty.sigma_gain",
                cfg.uncertainty.sigma_gain,
                None,
                None,
                "",
                "undetermined",
                cfg.uncertainty.sigma_gain,
                "one session: no between-session spread to measure; prior kept",
            )
        )
    for key, unit in (("angle_delay", "s"), ("pressure_offset", "kPa")):
        prior_v = getattr(cfg.sensors, key)
        got = sensors[key]
        if not got:
            params.append(
                ParameterEstimate(
                    f"sensors.{key}",
                    prior_v,
                    None,
                    None,
                    unit,
                    "undetermined",
                    prior_v,
                    "not determined by the data; prior kept",
                )
            )
            continue
        if len(got) == 1:
            v, lo, hi, f = got[0]
            note = f"finger {f}'s joint fit"
        else:
            v = float(np.median([g[0] for g in got]))
            lo, hi = min(g[1] for g in got), max(g[2] for g in got)
            note = f"median of {len(got)} fingers' fits; interval spans theirs"
        if key == "angle_delay":
            v, lo = max(v, 0.0), max(lo, 0.0)
        params.append(ParameterEstimate(f"sensors.{key}", v, lo, hi, unit, "fitted", prior_v, note))
        updates[f"sensors.{key}"] = v
    # ---- regulators: set point to the measured pressure less the fitted sensor offset
    offset = float(updates.get("sensors.pressure_offset", cfg.sensors.pressure_offset))
    for j, pc in enumerate(cfg.pumps):
        mine = [tr for tr in train if tr.pump == j]
        reg = fit_regulator(mine, offset, cfg.sensors.pressure_gain) if mine else None
        tick()
        if reg is None:
            why = "no training trial logs this pump" if not mine else "no set point logged"
            for name, unit, v in (("tau", "s", pc.tau), ("rate_limit", "kPa/s", pc.rate_limit)):
                params.append(
                    ParameterEstimate(
                        f"pumps.{j}.{name}",
                        v,
                        None,
                        None,
                        unit,
                        "undetermined",
                        v,
                        f"{why}; prior kept (the measured pressure drives the fingers)",
                    )
                )
            continue
        updates[f"pumps.{j}.source"] = "regulator"
        for name, unit, v, prior in (
            ("tau", "s", reg.tau, pc.tau),
            ("rate_limit", "kPa/s", reg.rate_limit, pc.rate_limit),
        ):
            lo, hi = reg.lsq.interval(name)
            params.append(
                ParameterEstimate(
                    f"pumps.{j}.{name}",
                    v,
                    max(lo, 0.0),
                    hi,
                    unit,
                    "fitted",
                    prior,
                    f"set point to measured pressure over {len(reg.labels)} trial(s)",
                )
            )
            updates[f"pumps.{j}.{name}"] = v
        pfit = list(reg.fit.values())
        notes.append(
            f"pumps.{j}: source set to 'regulator' (the logs carry its set point); pressure "
            f"fit {min(pfit):.1f}-{max(pfit):.1f}% over {len(pfit)} trial(s); the measured "
            f"plateau is {reg.steady_ratio:.4g} of the set point"
        )
        for name in reg.lsq.at_bound():
            if name == "tau" and reg.tau <= 0.0:
                notes.append(f"pumps.{j}.tau is at its physical limit, 0 s (no lag)")
                continue
            warn.append(
                f"pumps.{j}.{name} sits at a bound of its search ({reg.lsq.value(name):.4g})"
            )
    start = len(params)
    _spread_parameters(cfg, None, params, updates, notes, [])
    for k in range(start, len(params)):
        params[k] = replace(
            params[k],
            note=params[k].note.replace("no trial fits", "not fitted on the pressure-driven path"),
        )
    _softening_parameters(cfg, None, params, updates, notes, False)
    for j, pc in enumerate(cfg.pumps):
        need = [float(np.max(tr.pressure)) for tr in trials if tr.pump == j]
        need += [
            float(np.max(tr.pressure_command))
            for tr in trials
            if tr.pump == j and tr.pressure_command is not None
        ]
        if need and max(need) > pc.max_pressure:
            new = float(f"{max(need) * 1.05:.4g}")
            updates[f"pumps.{j}.max_pressure"] = new
            notes.append(
                f"pumps.{j}.max_pressure raised from {pc.max_pressure:.5g} to {new:.5g} kPa: "
                f"the logged trials reach {max(need):.5g} kPa"
            )
    updates["name"] = f"{cfg.name}-identified"
    label = " (SYNTHETIC data)" if ds.synthetic else ""
    updates["description"] = f"Identified by softtwin identify from {ds.source}{label}"
    fitted = _with_stable_substeps(cfg, updates, notes)
    out_train = [_replay_fit(fitted, tr, "train") for tr in train]
    out_test = [_replay_fit(fitted, tr, "holdout") for tr in test]
    tick()
    for tf in out_train:
        for f in tf.fingers:
            if f in fits and tf.label in fits[f].own_fit:
                tf.fit_percent_own[f] = fits[f].own_fit[tf.label]
    warn += _gap_warnings(out_train)
    if ds.synthetic:
        notes.insert(0, "the data are labelled SYNTHETIC (generated by a simulation, not measured)")
    result = IdentificationResult(
        config=fitted,
        prior=cfg,
        parameters=params,
        trial_fits=out_train,
        holdout_fits=out_test,
        cyclic_fits=[],
        trial_estimates=[],
        spread=None,
        softening=None,
        notes=notes,
        warnings=list(ds.warnings) + warn,
        source=ds.source,
        synthetic=ds.synthetic,
        pressure_fits=fits,
        session_gains=session_gains,
        correlations=correlations,
    )
    return result


def _gap_warnings(fits: list[TrialFit]) -> list[str]:
    """A warning per trial and finger that the written config fits more than :data:`FIT_GAP`
    points worse than the trial's own parameters."""
    out = []
    for tf in fits:
        for f, own in tf.fit_percent_own.items():
            got = tf.fit_percent.get(f, float("nan"))
            if np.isfinite(own) and np.isfinite(got) and got < own - FIT_GAP:
                out.append(
                    f"{tf.label}, finger {f}: the written config fits {got:.1f}% against the "
                    f"trial's own fit {own:.1f}% (more than {FIT_GAP:g} points worse)"
                )
    return out


def _resolved(ff, name: str, resolution: float) -> bool:
    if name not in ff.names:
        return False
    se = ff.lsq.stderr(name)
    return bool(np.isfinite(se) and ff.lsq.quantile * se < resolution)


def _hw_text(ff, name: str, unit: str) -> str:
    if name not in ff.names:
        return "not fitted"
    return f"{ff.lsq.value(name):.3g} +- {ff.lsq.quantile * ff.lsq.stderr(name):.2g} {unit}"


def _replay_fit(cfg: GripperConfig, trial, role: str) -> TrialFit:
    from softtwin.sysid.validate import replay_trial

    r = replay_trial(cfg, trial)
    fit = {f: r.fit[a] for a, f in enumerate(r.fingers)}
    rmse = {
        f: float(np.sqrt(np.mean((r.measured[a] - r.simulated[a]) ** 2)))
        for a, f in enumerate(r.fingers)
    }
    return TrialFit(
        r.label,
        role,
        trial.pump,
        r.fingers,
        float("nan"),
        r.t,
        r.measured,
        r.simulated,
        fit,
        rmse,
        {},
    )
