"""Fits of pressure-driven logs: the regulator from its set point, the fingers from the pressure.

A log that carries the measured chamber pressure drives the fingers with it directly: the
finger equation (paper eqs. 1-2) is integrated with the pressure linear between the logged
samples, at the logged (possibly irregular) times, and its angle is compared with the measured
one. The sensors of the config are part of the model fitted:

* the reported pressure is ``pressure_gain * p + pressure_offset``, so the pressure that drives
  the finger is ``(p_logged - pressure_offset) / pressure_gain`` (the gain is kept at the
  prior's: it cannot be told apart from the finger's gain G);
* the reported angle is the finger's angle ``angle_delay`` seconds earlier.

The fingers are integrated by :func:`softtwin.engine.driven.drive_fingers` (the model fitted is
the model :func:`softtwin.sysid.validate.validate` replays). Loading or unloading (which damping
ratio applies) follows the measured pressure through the Schmitt trigger of
:func:`softtwin.model.source.loading_direction`, so the regulator's ripple never counts as
cycles.

Parameters of a finger fit, shared by its trials: ``wn`` (rad/s), ``zeta_load``,
``zeta_unload``, ``delay`` (s), ``offset`` (kPa); each trial's own: ``gain_ratio`` (its G over
the prior's G). Intervals come from the joint covariance s^2 (J^T J)^-1 of all of them
(:func:`softtwin.sysid.fit.block_least_squares`), so strongly correlated parameters are
reported with their correlation and the combination the data fix (:func:`combinations`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from softtwin.engine.driven import drive_fingers
from softtwin.model.params import GripperArrays
from softtwin.model.source import DEFAULT_DEADBAND, loading_direction, regulator_pressure
from softtwin.sysid.data import Trial
from softtwin.sysid.fit import Block, LsqResult, block_least_squares, fit_percent, noise_level

__all__ = [
    "RK4_STIFF_MAX",
    "FingerPressureFit",
    "RegulatorFit",
    "combinations",
    "fit_pressure_finger",
    "fit_regulator",
    "sensed_angle",
    "substeps_for",
]

#: Largest h * max(2 zeta wn, wn) of one RK4 step of the driven finger (stable and accurate
#: to about 1e-4 of the step response; RK4's stability limit is 2.78).
RK4_STIFF_MAX = 0.5


def substeps_for(t, wn, zeta) -> int:
    """Return the RK4 steps per sample interval for :func:`~softtwin.engine.driven.drive_fingers`.

    Enough that h * max(2 zeta wn, wn) <= :data:`RK4_STIFF_MAX` on the longest interval, at
    least 4.

    Parameters
    ----------
    t : array_like
        Sample times, s.
    wn : float or array_like
        Natural frequencies, rad/s.
    zeta : float or array_like
        Damping ratios (the largest counts).

    Returns
    -------
    int

    Examples
    --------
    >>> substeps_for([0.0, 0.02, 0.04], 10.0, 5.0)
    4
    """
    h = float(np.max(np.diff(np.asarray(t, dtype=float)), initial=0.0))
    rate = float(np.max(np.maximum(2 * np.asarray(zeta) * np.asarray(wn), np.asarray(wn))))
    return max(4, math.ceil(h * rate / RK4_STIFF_MAX))


def sensed_angle(t, theta, delay) -> np.ndarray:
    """Return angles as a sensor with a delay reports them: the angle at t - delay.

    Linear between samples, the first value before the start.

    Parameters
    ----------
    t : array_like
        Sample times, s, shape (T,).
    theta : ndarray
        Angles at ``t``, rad, shape (n, T).
    delay : float or array_like
        Delay, s, one for all rows or one per row.

    Returns
    -------
    ndarray
        Shape (n, T), rad.
    """
    t = np.asarray(t, dtype=float)
    theta = np.atleast_2d(theta)
    d = np.broadcast_to(np.asarray(delay, dtype=float), (theta.shape[0],))
    return np.stack([np.interp(t - dk, t, row) for dk, row in zip(d, theta)])


# ----------------------------------------------------------------------------- regulator


@dataclass
class RegulatorFit:
    """The regulator of one pump fitted from set point to measured pressure.

    Parameters
    ----------
    tau : float
        Lag time constant, s.
    rate_limit : float
        Slew limit, kPa/s.
    lsq : LsqResult
        The fit (parameters ``tau``, ``rate_limit``).
    fit : dict of str to float
        Per trial, the fit percentage of the pressure, percent.
    steady_ratio : float
        Median of measured over commanded pressure on the plateaus (where the set point has
        held for at least 2 s), 1 for a regulator that reaches its set point.
    labels : list of str
        The trials fitted.
    """

    tau: float
    rate_limit: float
    lsq: LsqResult
    fit: dict[str, float]
    steady_ratio: float
    labels: list[str] = field(default_factory=list)


def fit_regulator(
    trials: list[Trial], offset: float = 0.0, gain: float = 1.0
) -> RegulatorFit | None:
    """Fit tau and rate_limit of a regulator from trials logging its set point and pressure.

    Parameters
    ----------
    trials : list of Trial
        Trials with ``pressure_command`` and ``pressure``; others are skipped.
    offset : float, optional
        Pressure sensor offset, kPa.
    gain : float, optional
        Pressure sensor gain: the chamber pressure is (logged - offset) / gain.

    Returns
    -------
    RegulatorFit or None
        None without a trial logging both.
    """
    use = [tr for tr in trials if tr.pressure_command is not None and tr.pressure is not None]
    if not use:
        return None
    ratios = []
    for tr in use:
        u, p = np.asarray(tr.pressure_command), (np.asarray(tr.pressure) - offset) / gain
        held = _held_for(tr.t, u, 2.0) & (u > 0.2 * float(np.max(u)))
        if np.any(held):
            ratios.append(float(np.median(p[held] / u[held])))
    steady = float(np.median(ratios)) if ratios else 1.0
    slews = []
    for tr in use:
        dp = np.diff(np.asarray(tr.pressure)) / np.diff(tr.t)
        slews.append(float(np.quantile(np.abs(dp), 0.99)))
    r0 = max(float(np.median(slews)), 1.0)

    def model_for(tr):
        u = np.asarray(tr.pressure_command, dtype=float)
        p0 = (float(tr.pressure[0]) - offset) / gain

        def model(X):
            return np.stack(
                [regulator_pressure(tr.t, u, p0=p0, tau=x[0], rate_limit=x[1]) for x in X]
            )

        return model

    blocks: list[Block] = [
        (np.array([0, 1]), model_for(tr), (np.asarray(tr.pressure) - offset) / gain) for tr in use
    ]
    noise = float(np.median([noise_level(np.asarray(tr.pressure)) for tr in use]))
    lsq = block_least_squares(
        blocks,
        np.array([0.1, r0]),
        np.array([0.0, 0.5]),
        np.array([10.0, 1e5]),
        ["tau", "rate_limit"],
        x_scale=np.array([0.1, r0]),
        f_scale=max(3 * noise, 0.1),
    )
    fits = {}
    for tr, (_, model, y) in zip(use, blocks):
        fits[tr.label] = fit_percent(y, model(lsq.x[None, :])[0])
    return RegulatorFit(
        float(lsq.x[0]), float(lsq.x[1]), lsq, fits, steady, [tr.label for tr in use]
    )


def _held_for(t, u, hold) -> np.ndarray:
    """True where the set point has not changed for at least ``hold`` seconds."""
    change = np.concatenate([[True], np.diff(u) != 0])
    last = np.maximum.accumulate(np.where(change, np.arange(u.size), 0))
    return (t - t[last]) >= hold


# ----------------------------------------------------------------------------- fingers


#: Shared parameters of a pressure-driven finger fit, in the order of the fit's vector.
SHARED = ("wn", "zeta_load", "zeta_unload", "delay", "offset")
UNITS = {
    "wn": "rad/s",
    "zeta_load": "",
    "zeta_unload": "",
    "delay": "s",
    "offset": "kPa",
    "gain_ratio": "",
    "G": "rad/kPa",
}


@dataclass
class FingerPressureFit:
    """Joint fit of one finger over its pressure-driven trials (:func:`fit_pressure_finger`).

    Parameters
    ----------
    finger : int
        The config finger.
    names : list of str
        The fitted parameters: shared ones and ``<trial>:gain_ratio`` per trial.
    lsq : LsqResult
        The fit, with the joint covariance.
    fixed : dict of str to float
        Shared parameters held fixed (not informed or not determined) and their values.
    gains : dict of str to float
        Each trial's own G, rad/kPa.
    gain_se : dict of str to float
        Their standard errors (joint covariance), rad/kPa.
    own_fit : dict of str to float
        Each trial's fit with its own gain and the shared parameters, percent.
    g_prior : float
        The prior's G, rad/kPa.
    noise : float
        Estimated angle sensor noise, rad.
    """

    finger: int
    names: list[str]
    lsq: LsqResult
    fixed: dict[str, float]
    gains: dict[str, float]
    gain_se: dict[str, float]
    own_fit: dict[str, float]
    g_prior: float
    noise: float

    def value(self, name: str) -> float:
        """Return a shared parameter's value, fitted or fixed."""
        if name in self.fixed:
            return self.fixed[name]
        return self.lsq.value(name)

    def at_bound(self) -> list[str]:
        """Return the fitted parameters that sit on a bound."""
        return self.lsq.at_bound()

    def summary_cov(self, weights=None) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Return the fitted shared parameters plus the mean gain G, their values and joint
        covariance (the mean gain is the weighted mean of the trials' gains).

        Parameters
        ----------
        weights : ndarray, optional
            Weights of the trials' gains in the mean (summing to 1); default equal.

        Returns
        -------
        names : list of str
        values : ndarray
        cov : ndarray
        """
        shared = [n for n in SHARED if n in self.names]
        gidx = [k for k, n in enumerate(self.names) if n.endswith(":gain_ratio")]
        if weights is None:
            weights = np.full(len(gidx), 1.0 / len(gidx))
        p = len(self.names)
        T = np.zeros((len(shared) + 1, p))
        for a, n in enumerate(shared):
            T[a, self.names.index(n)] = 1.0
        T[-1, gidx] = self.g_prior * np.asarray(weights)
        vals = T @ self.lsq.x
        return shared + ["G"], vals, T @ self.lsq.cov @ T.T


def _trial_model(tr: Trial, finger: int, cols_names, fixed, g_prior, base, deadband, stiff):
    p_log = np.asarray(tr.pressure, dtype=float)
    direction = loading_direction(p_log, deadband=deadband)
    t = tr.t - tr.t[0]

    def model(X):
        n = X.shape[0]
        vals = {k: np.full(n, v, dtype=float) for k, v in fixed.items()}
        for j, name in enumerate(cols_names):
            vals[name] = X[:, j]
        sub = substeps_for(t, vals["wn"], np.maximum(vals["zeta_load"], vals["zeta_unload"]))
        out = np.empty((n, t.size))
        # candidates differing only in the offset need their own pressure trace
        for off in np.unique(vals["offset"]):
            rows = np.flatnonzero(vals["offset"] == off)
            out[rows] = drive_fingers(
                _candidates(base, rows.size),
                t,
                p_log - off,
                direction=direction,
                substeps=sub,
                wn=vals["wn"][rows],
                zeta_load=vals["zeta_load"][rows],
                zeta_unload=vals["zeta_unload"][rows],
                gain=vals["gain_ratio"][rows] * g_prior,
                k2=stiff[0],
                k3=stiff[1],
                theta_max=stiff[2],
            )
        return sensed_angle(t, out, vals["delay"])

    return model


def _candidates(base: GripperArrays, n: int) -> GripperArrays:
    """``base`` (one pump, one finger) with its finger repeated n times."""
    from dataclasses import replace

    def rep(a, dtype=np.float64):
        v = np.ascontiguousarray(np.repeat(np.asarray(a)[:1], n), dtype=dtype)
        v.setflags(write=False)
        return v

    return replace(
        base,
        pump_of=rep(np.zeros(1), np.int64),
        wn_nom=rep(base.wn_nom),
        zeta_load=rep(base.zeta_load),
        zeta_unload=rep(base.zeta_unload),
        gain=rep(base.gain),
        theta_max=rep(base.theta_max),
        k2=rep(base.k2),
        k3=rep(base.k3),
        spread_scale=rep(base.spread_scale),
    )


def fit_pressure_finger(
    trials: list[Trial],
    finger: int,
    prior: dict[str, float],
    base: GripperArrays,
    *,
    fit_delay: bool = True,
    fit_offset: bool = True,
    deadband: float = DEFAULT_DEADBAND,
) -> FingerPressureFit:
    """Fit one finger over trials that log its angle and the pressure.

    Parameters
    ----------
    trials : list of Trial
        The trials; each must log ``pressure`` and ``theta_<finger>``.
    finger : int
        The config finger.
    prior : dict of str to float
        Start values and the fixed values of parameters not fitted: ``wn`` (rad/s),
        ``zeta_load``, ``zeta_unload``, ``G`` (rad/kPa), ``delay`` (s), ``offset`` (kPa),
        ``pressure_gain``, ``k2`` (1/rad), ``k3`` (1/rad^2), ``theta_max`` (rad),
        ``max_pressure`` (kPa).
    base : GripperArrays
        One pump and one finger of the prior (its limits; the finger's values are overridden).
    fit_delay, fit_offset : bool, optional
        Fit the angle delay and the pressure offset (else they keep ``prior``).
    deadband : float, optional
        Schmitt-trigger band of the loading direction, kPa.

    Returns
    -------
    FingerPressureFit
    """
    g_prior = float(prior["G"])
    g_drive = g_prior / float(prior.get("pressure_gain", 1.0))
    dirs = [loading_direction(np.asarray(tr.pressure), deadband=deadband) for tr in trials]
    any_unload = any(bool(np.any(d < 0)) for d in dirs)
    shared = ["wn", "zeta_load"] + (["zeta_unload"] if any_unload else [])
    shared += (["delay"] if fit_delay else []) + (["offset"] if fit_offset else [])
    fixed = {n: float(prior[n]) for n in SHARED if n not in shared}
    wn0 = float(prior["wn"])
    pmax = float(prior.get("max_pressure", 100.0))
    bounds = {
        "wn": (wn0 / 20, wn0 * 20, wn0),
        "zeta_load": (0.05, 20.0, 1.0),
        "zeta_unload": (0.05, 20.0, 1.0),
        "delay": (0.0, 0.5, 0.05),
        "offset": (-0.2 * pmax, 0.2 * pmax, 1.0),
        "gain_ratio": (0.01, 100.0, 1.0),
    }
    # start: each trial's gain from its plateau
    starts = {n: float(prior[n]) for n in shared}
    for n in ("zeta_load", "zeta_unload"):
        if n in starts:
            starts[n] = float(np.clip(starts[n], 0.1, 10.0))
    names = list(shared)
    x0 = [starts[n] for n in shared]
    blocks: list[Block] = []
    for tr in trials:
        p = np.asarray(tr.pressure, dtype=float) - float(prior.get("offset", 0.0))
        y = np.asarray(tr.theta_of(finger), dtype=float)
        top = p > 0.5 * float(np.max(p))
        ratio = float(np.median(y[top] / p[top]) / g_drive) if np.any(top) else 1.0
        names.append(f"{tr.label}:gain_ratio")
        x0.append(float(np.clip(ratio, 0.02, 50.0)))
        cols_names = shared + ["gain_ratio"]
        cols = np.array(list(range(len(shared))) + [len(names) - 1])
        stiff = (
            float(prior.get("k2", 0.0)),
            float(prior.get("k3", 0.0)),
            float(prior.get("theta_max", math.pi / 2)),
        )
        model = _trial_model(tr, finger, cols_names, fixed, g_drive, base, deadband, stiff)
        blocks.append((cols, model, y))
    base = [n.split(":")[-1] for n in names]
    lb = np.array([bounds[n][0] for n in base])
    ub = np.array([bounds[n][1] for n in base])
    scale = np.array([bounds[n][2] for n in base])
    noise = float(np.median([noise_level(np.asarray(tr.theta_of(finger))) for tr in trials]))
    lsq = block_least_squares(
        blocks, np.array(x0), lb, ub, names, x_scale=scale, f_scale=max(3.0 * noise, 1e-4)
    )
    gains, gain_se, own = {}, {}, {}
    for tr, (cols, model, y) in zip(trials, blocks):
        k = names.index(f"{tr.label}:gain_ratio")
        gains[tr.label] = float(lsq.x[k]) * g_prior
        gain_se[tr.label] = float(lsq.se[k]) * g_prior
        own[tr.label] = fit_percent(y, model(lsq.x[cols][None, :])[0])
    return FingerPressureFit(finger, names, lsq, fixed, gains, gain_se, own, g_prior, noise)


def combinations(names: list[str], values, cov, *, positive=None) -> list[dict]:
    """Return the eigen-directions of the covariance of log-parameters, best determined first.

    Each direction is a product of powers of the parameters (exponents normalised so that the
    largest is 1) whose value the data fix to the relative standard error given. With strongly
    correlated parameters the best-determined direction is the ratio or product the data fix
    (e.g. wn / zeta for an overdamped response); the worst one is what they leave open.

    Parameters
    ----------
    names : list of str
        The parameters.
    values : array_like
        Their values (each > 0 when used).
    cov : ndarray
        Their covariance, shape (p, p).
    positive : list of str, optional
        The parameters to include (those with positive values); default every positive one.

    Returns
    -------
    list of dict
        ``expression`` (str), ``exponents`` (dict), ``value`` and ``rel_se`` (relative standard
        error of the combination, a fraction).

    Examples
    --------
    >>> import numpy as np
    >>> c = combinations(["a", "b"], [2.0, 4.0], np.array([[0.04, 0.08], [0.08, 0.16]]))
    >>> c[0]["expression"], round(c[0]["value"], 6)
    ('a^1 b^-1', 0.5)
    """
    values = np.asarray(values, dtype=float)
    use = [
        k
        for k, n in enumerate(names)
        if (positive is None or n in positive) and values[k] > 0 and np.isfinite(cov[k, k])
    ]
    if not use:
        return []
    v = values[use]
    c = np.asarray(cov)[np.ix_(use, use)] / np.outer(v, v)
    w, V = np.linalg.eigh(c)
    out = []
    for j in np.argsort(w):
        vec = V[:, j] / V[np.argmax(np.abs(V[:, j])), j]
        keep = np.abs(vec) >= 0.05
        exps = {names[use[a]]: float(vec[a]) for a in range(len(use)) if keep[a]}
        scale = float(np.linalg.norm(V[:, j]) / np.max(np.abs(V[:, j])))
        rel = math.sqrt(max(float(w[j]), 0.0)) * scale
        value = float(np.prod([values[use[a]] ** vec[a] for a in range(len(use)) if keep[a]]))
        expr = " ".join(f"{n}^{e:.3g}" for n, e in exps.items())
        out.append({"expression": expr, "exponents": exps, "value": value, "rel_se": rel})
    return out
