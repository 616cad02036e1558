"""Fit of the physical tier's finger and material on trials driven by the measured pressure.

The real data (``../shared/data/asu-softarm``) log the chamber pressure itself, so the air
path is not needed: the finger is driven by the measured pressure p(t) (linear between samples)
through the physical tier's mechanics and elastomer (docs/model.md, "Physical tier"), divided by
its elastic stiffness k_e:

    theta'' = wn^2 (a p - theta - h z - v (theta - theta_v)) - 2 zeta wn theta'
    z'       = theta' - (beta |theta'| z + gamma theta' |z|),  beta = s / z_y, gamma = (1 - s) / z_y
    theta_v' = (theta - theta_v) / tau_v

with a = T_p / k_e (rad/kPa), wn = sqrt(k_e / J), h = k_h / k_e and v = k_v / k_e; Mullins
softening is left out (one trial barely moves it). The sensed angle lags by a delay d. The
paper tier's fit of the same trials (gain G, wn, zeta_load, zeta_unload, delay) runs through
:func:`softtwin.engine.driven.drive_fingers`. Both are fitted per trial by bounded least
squares (``scipy.optimize.least_squares``), and scored by fit % overall, fit % over the release
windows (pressure off), and the residual bend left at the end of each release.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from softtwin.config import ConfigError

__all__ = [
    "PAPER_PARAMETERS",
    "PHYSICAL_PARAMETERS",
    "TierFit",
    "drive_physical",
    "drive_physical_reference",
    "fit_paper_trial",
    "fit_physical_trial",
    "material_updates",
    "release_windows",
]

#: Parameters of the physical fit: name, unit, lower and upper bound.
PHYSICAL_PARAMETERS = (
    ("a", "rad/kPa", 1e-4, 0.05),
    ("wn", "rad/s", 0.5, 40.0),
    ("zeta", "-", 0.05, 5.0),
    ("h", "-", 0.0, 5.0),
    ("z_y", "rad", 0.02, 1.0),
    ("share", "-", 0.0, 1.0),
    ("v", "-", 0.0, 10.0),
    ("tau_v", "s", 0.05, 50.0),
    ("delay", "s", 0.0, 0.5),
)

#: Parameters of the paper tier's fit: name, unit, lower and upper bound.
PAPER_PARAMETERS = (
    ("G", "rad/kPa", 1e-4, 0.05),
    ("wn", "rad/s", 0.3, 40.0),
    ("zeta_load", "-", 0.05, 10.0),
    ("zeta_unload", "-", 0.05, 10.0),
    ("delay", "s", 0.0, 0.5),
)


def _substeps(t, wn, z_y) -> int:
    """RK4 substeps per sample interval: h wn <= 0.3 and h |w| / z_y <= 0.3 for the bending
    speeds of the trials (|w| up to about 2 rad/s)."""
    dt = float(np.max(np.diff(t)))
    rate = max(wn, 2.0 / max(z_y, 1e-3))
    return int(min(max(np.ceil(dt * rate / 0.3), 1), 200))


def _rates(th, om, z, tv, p, a, wn, zeta, h, beta, gamma, v, tau_v):
    acc = wn * wn * (a * p - th - h * z - v * (th - tv)) - 2.0 * zeta * wn * om
    dz = om - (beta * abs(om) * z + gamma * om * abs(z))
    return om, acc, dz, (th - tv) / tau_v


_rates_nb = njit(cache=True)(_rates)


@njit(cache=True)
def _drive_physical(t, p, prm, n_sub, out):  # pragma: no cover - numba
    """theta at every sample of t under pressure p (linear between samples), into out."""
    a, wn, zeta, h, z_y, share, v, tau_v = (
        prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7],
    )  # fmt: skip
    beta = share / z_y
    gamma = (1.0 - share) / z_y
    th = om = z = tv = 0.0
    out[0] = th
    for k in range(t.shape[0] - 1):
        dt = t[k + 1] - t[k]
        hs = dt / n_sub
        for s in range(n_sub):
            f0 = s / n_sub
            p0 = p[k] + (p[k + 1] - p[k]) * f0
            p1 = p[k] + (p[k + 1] - p[k]) * (f0 + 0.5 / n_sub)
            p2 = p[k] + (p[k + 1] - p[k]) * (f0 + 1.0 / n_sub)
            k1 = _rates_nb(th, om, z, tv, p0, a, wn, zeta, h, beta, gamma, v, tau_v)
            k2 = _rates_nb(
                th + 0.5 * hs * k1[0], om + 0.5 * hs * k1[1], z + 0.5 * hs * k1[2],
                tv + 0.5 * hs * k1[3], p1, a, wn, zeta, h, beta, gamma, v, tau_v,
            )  # fmt: skip
            k3 = _rates_nb(
                th + 0.5 * hs * k2[0], om + 0.5 * hs * k2[1], z + 0.5 * hs * k2[2],
                tv + 0.5 * hs * k2[3], p1, a, wn, zeta, h, beta, gamma, v, tau_v,
            )  # fmt: skip
            k4 = _rates_nb(
                th + hs * k3[0], om + hs * k3[1], z + hs * k3[2], tv + hs * k3[3], p2, a, wn,
                zeta, h, beta, gamma, v, tau_v,
            )  # fmt: skip
            th += hs / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            om += hs / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            z += hs / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            tv += hs / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
        out[k + 1] = th


def _check(t, p):
    t = np.ascontiguousarray(t, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    if t.ndim != 1 or t.shape != p.shape or t.size < 2:
        raise ConfigError(f"t, pressure: give two 1-d arrays of one length >= 2; got {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))) or np.any(np.diff(t) <= 0):
        raise ConfigError("t: allowed strictly increasing finite times, s; pressure finite, kPa")
    return t, p


def _delayed(t, theta, delay):
    return np.interp(t - delay, t, theta, left=0.0)


def drive_physical(t, pressure, params, *, n_sub: int | None = None) -> np.ndarray:
    """The physical finger's sensed angle under a measured pressure (the module's equations).

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s, strictly increasing.
    pressure : array_like, (T,)
        Chamber pressure, kPa (gauge), linear between samples.
    params : sequence of float
        The :data:`PHYSICAL_PARAMETERS` in order (a rad/kPa, wn rad/s, zeta, h, z_y rad, share,
        v, tau_v s, delay s).
    n_sub : int, optional
        RK4 substeps per sample interval (default: from wn and z_y).

    Returns
    -------
    ndarray, (T,)
        Angle, rad, delayed by ``delay`` (0 before the start).
    """
    t, p = _check(t, pressure)
    prm = np.ascontiguousarray(params, dtype=float)
    if prm.shape != (len(PHYSICAL_PARAMETERS),):
        raise ConfigError(f"params: give {len(PHYSICAL_PARAMETERS)} values; got {prm.shape}")
    n = _substeps(t, prm[1], prm[4]) if n_sub is None else int(n_sub)
    out = np.empty(t.size)
    _drive_physical(t, p, prm, n, out)
    return _delayed(t, out, prm[8])


def drive_physical_reference(t, pressure, params, *, n_sub: int) -> np.ndarray:
    """Plain Python form of :func:`drive_physical` (the same RK4), for testing the kernel.

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Chamber pressure, kPa.
    params : sequence of float
        The :data:`PHYSICAL_PARAMETERS` in order.
    n_sub : int
        RK4 substeps per sample interval.

    Returns
    -------
    ndarray, (T,)
        Angle, rad, delayed.
    """
    t, p = _check(t, pressure)
    a, wn, zeta, h, z_y, share, v, tau_v, delay = (float(x) for x in params)
    beta, gamma = share / z_y, (1.0 - share) / z_y
    y = np.zeros(4)
    out = np.zeros(t.size)
    for k in range(t.size - 1):
        hs = (t[k + 1] - t[k]) / n_sub
        for s in range(n_sub):
            f0 = s / n_sub
            pk = [p[k] + (p[k + 1] - p[k]) * f for f in (f0, f0 + 0.5 / n_sub, f0 + 1.0 / n_sub)]

            def f(state, pv):
                return np.array(_rates(*state, pv, a, wn, zeta, h, beta, gamma, v, tau_v))

            k1 = f(y, pk[0])
            k2 = f(y + 0.5 * hs * k1, pk[1])
            k3 = f(y + 0.5 * hs * k2, pk[1])
            k4 = f(y + hs * k3, pk[2])
            y = y + hs / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k + 1] = y[0]
    return _delayed(t, out, delay)


def release_windows(t, pressure, *, level: float = 0.5) -> list[tuple[int, int]]:
    """Index ranges [lo, hi) where the pressure is off after having been on.

    A window starts where the pressure falls below ``level`` times its maximum and ends where
    it rises above it again (or at the end).

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Pressure, kPa.
    level : float, optional
        Fraction of the maximum pressure separating on from off.

    Returns
    -------
    list of (int, int)
    """
    p = np.asarray(pressure, dtype=float)
    on = p > level * p.max()
    out = []
    k = 0
    n = p.size
    while k < n:
        if on[k]:
            j = k
            while j < n and on[j]:
                j += 1
            m = j
            while m < n and not on[m]:
                m += 1
            if j < n:
                out.append((j, m))
            k = m
        else:
            k += 1
    return out


@dataclass
class TierFit:
    """One tier's fit of one trial.

    Attributes
    ----------
    tier : str
        "paper" or "physical".
    params : dict of str to float
        Fitted values (units in :data:`PAPER_PARAMETERS` / :data:`PHYSICAL_PARAMETERS`).
    fit_percent : float
        100 (1 - ||y - yhat|| / ||y - mean y||) over the whole trial, %.
    release_fit_percent : float
        The same over the release windows only, %.
    residual_measured, residual_predicted : list of float
        Mean angle over the last second of each release window, rad: measured and predicted.
    prediction : ndarray
        The predicted sensed angle, rad.
    """

    tier: str
    params: dict
    fit_percent: float
    release_fit_percent: float
    residual_measured: list = field(default_factory=list)
    residual_predicted: list = field(default_factory=list)
    prediction: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)

    @property
    def residual_error(self) -> float:
        """Largest |predicted - measured| residual bend over the release windows, rad."""
        d = np.abs(np.subtract(self.residual_predicted, self.residual_measured))
        return float(d.max()) if d.size else float("nan")


def _score(tier, names, x, t, p, y, yhat) -> TierFit:
    from softtwin.sysid.fit import fit_percent

    wins = release_windows(t, p)
    sel = np.concatenate([np.arange(lo, hi) for lo, hi in wins]) if wins else np.zeros(0, int)
    rel = fit_percent(y[sel], yhat[sel]) if sel.size > 2 else float("nan")
    meas, pred = [], []
    for lo, hi in wins:
        tail = (t >= t[hi - 1] - 1.0) & (np.arange(t.size) >= lo) & (np.arange(t.size) < hi)
        meas.append(float(y[tail].mean()))
        pred.append(float(yhat[tail].mean()))
    return TierFit(
        tier,
        {n: float(v) for n, v in zip(names, x)},
        fit_percent(y, yhat),
        rel,
        meas,
        pred,
        yhat,
    )


def _least_squares(fun, starts, bounds):
    from scipy.optimize import least_squares

    lo = np.array([b[2] for b in bounds])
    hi = np.array([b[3] for b in bounds])
    best = None
    for x0 in starts:
        x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)
        res = least_squares(fun, x0, bounds=(lo, hi), x_scale=np.maximum(hi - lo, 1e-9) * 0.1,
                            max_nfev=150)  # fmt: skip
        if best is None or res.cost < best.cost:
            best = res
    return best.x


def _gain_guess(p, y) -> float:
    on = p > 0.5 * p.max()
    g = float(np.median(y[on] / p[on])) if on.any() else 0.005
    return float(np.clip(g, 2e-4, 0.04))


def fit_physical_trial(t, pressure, theta, paper: TierFit | None = None) -> TierFit:
    """Fit the physical finger and material (:data:`PHYSICAL_PARAMETERS`) to one trial.

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Measured chamber pressure, kPa.
    theta : array_like, (T,)
        Measured angle, rad.
    paper : TierFit, optional
        The paper tier's fit of the trial: one start is its linear finger (h = v = 0, zeta the
        mean of its two), so the fit starts no worse than that finger does.

    Returns
    -------
    TierFit
    """
    t, p = _check(t, pressure)
    y = np.asarray(theta, dtype=float)
    g = _gain_guess(p, y)
    n_sub = _substeps(t, PHYSICAL_PARAMETERS[1][3], PHYSICAL_PARAMETERS[4][2])

    def fun(x):
        return drive_physical(t, p, x, n_sub=n_sub) - y

    starts = [(g * 1.5, 4.0, 1.0, 0.5, 0.05, 0.7, 0.5, 1.0, 0.1)]
    if paper is not None:
        q = paper.params
        zeta = 0.5 * (q["zeta_load"] + q["zeta_unload"])
        starts.append((q["G"], q["wn"], zeta, 0.01, 0.05, 0.5, 0.01, 1.0, q["delay"]))
    x = _least_squares(fun, starts, PHYSICAL_PARAMETERS)
    names = [b[0] for b in PHYSICAL_PARAMETERS]
    return _score("physical", names, x, t, p, y, drive_physical(t, p, x, n_sub=n_sub))


def fit_paper_trial(t, pressure, theta, config="one-finger") -> TierFit:
    """Fit the paper tier's finger (:data:`PAPER_PARAMETERS`) to one trial, driven by the
    measured pressure through :func:`softtwin.engine.driven.drive_fingers`.

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Measured pressure, kPa.
    theta : array_like, (T,)
        Measured angle, rad.
    config : str or GripperConfig, optional
        The one-finger config whose other fields (theta_max, k2 = k3 = 0) the fit keeps.

    Returns
    -------
    TierFit
    """
    from softtwin.config import load_config
    from softtwin.engine.driven import drive_fingers

    t, p = _check(t, pressure)
    y = np.asarray(theta, dtype=float)
    cfg = load_config(config)

    def model(x):
        th = drive_fingers(
            cfg, t, p, wn=x[1], zeta_load=x[2], zeta_unload=x[3], gain=x[0], substeps=8
        )[0]
        return _delayed(t, th, x[4])

    g = _gain_guess(p, y)
    starts = [(g, 2.0, 1.0, 1.0, 0.1), (g, 5.0, 2.0, 3.0, 0.1)]
    x = _least_squares(lambda x: model(x) - y, starts, PAPER_PARAMETERS)
    names = [b[0] for b in PAPER_PARAMETERS]
    return _score("paper", names, x, t, p, y, model(x))


def material_updates(fit: TierFit, stiffness: float) -> dict[str, float]:
    """The physical fit as config updates (``cfg.with_updates``) for a given elastic stiffness.

    The fit determines ratios to k_e (a = T_p / k_e, h = k_h / k_e, v = k_v / k_e) and wn =
    sqrt(k_e / J); with the stiffness k_e (N m/rad) of the config they give T_p, k_h, k_v, J.

    Parameters
    ----------
    fit : TierFit
        A physical fit.
    stiffness : float
        Elastic stiffness k_e, N m/rad.

    Returns
    -------
    dict of str to float
        Dotted config fields (``physical.material.hysteresis_stiffness`` ...) to values.
    """
    if fit.tier != "physical":
        raise ConfigError(f"fit.tier = {fit.tier!r}: allowed 'physical'")
    q = fit.params
    return {
        "physical.mechanics.torque_per_kpa": q["a"] * stiffness,
        "physical.mechanics.inertia": stiffness / q["wn"] ** 2,
        "physical.mechanics.damping": 2.0
        * q["zeta"]
        * np.sqrt(stiffness * stiffness / q["wn"] ** 2),
        "physical.material.hysteresis_stiffness": q["h"] * stiffness,
        "physical.material.yield_angle": q["z_y"],
        "physical.material.hysteresis_share": q["share"],
        "physical.material.viscous_stiffness": q["v"] * stiffness,
        "physical.material.viscous_time": q["tau_v"],
    }
