"""Fit of the physical tier's finger, material and air path on trials driven by a measured pressure.

The finger is driven by a pressure p(t) through the physical tier's mechanics and elastomer
(docs/model.md, "Physical tier"), divided by its elastic stiffness k_e:

    theta'' = wn^2 (a p - theta - h z - v (theta - theta_v)) - 2 zeta(theta') wn theta'
    z'       = theta' - (beta |theta'| z + gamma theta' |z|),  beta = s / z_y, gamma = (1 - s) / z_y
    theta_v' = (theta - theta_v) / tau_v

with a = T_p / k_e (rad/kPa), wn = sqrt(k_e / J), h = k_h / k_e, v = k_v / k_e and zeta(w) =
zeta while the finger bends or rests (w >= 0), zeta_u while it unbends (w < 0); Mullins
softening is left out (one trial barely moves it). p is either the measured pressure itself
(linear between samples; the shared real data's README calls it the chamber's), or, with the
air path, the chamber pressure p_c filled from the measured pressure p_l as the line's through
the tier's linear restriction into a chamber growing with the bend, polytropic air:

    p_c' = n P_c (r (p_l - p_c) (p_a / P_c)^(1/n) - g theta') / (1 + g theta),  P_c = p_c + p_a

(r = conductance / V_c, g = chamber_growth / V_c). The sensed angle lags by a delay d. The
paper tier's fit of the same trials (gain G, wn, zeta_load, zeta_unload, delay) runs through
:func:`softtwin.engine.driven.drive_fingers`. All are fitted per trial by bounded least
squares (``scipy.optimize.least_squares``), the physical tier also from seeded Sobol starts over
its bounds (:func:`sobol_starts`), and scored by fit % overall, fit % over the release
windows (pressure off), and the residual bend left at the end of each release;
:func:`identify_physical` writes one trial's air-path fit into a config
(``softtwin identify --tier physical``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from softtwin.config import ConfigError

__all__ = [
    "AIR_PARAMETERS",
    "PAPER_PARAMETERS",
    "PHYSICAL_PARAMETERS",
    "TierFit",
    "drive_physical",
    "drive_physical_reference",
    "fit_paper_trial",
    "PhysicalIdentification",
    "config_parameters",
    "fit_physical_trial",
    "identify_physical",
    "material_updates",
    "physical_updates",
    "release_windows",
    "sobol_starts",
]

#: Parameters of the physical fit: name, unit, lower and upper bound.
PHYSICAL_PARAMETERS = (
    ("a", "rad/kPa", 1e-4, 0.05),
    ("wn", "rad/s", 0.5, 40.0),
    ("zeta", "-", 0.05, 5.0),
    ("zeta_u", "-", 0.05, 20.0),
    ("h", "-", 0.0, 5.0),
    ("z_y", "rad", 0.02, 1.0),
    ("share", "-", 0.0, 1.0),
    ("v", "-", 0.0, 20.0),
    ("tau_v", "s", 0.05, 50.0),
    ("delay", "s", 0.0, 0.5),
)

#: Parameters of the air path between the measured (line) pressure and the chamber: r, the
#: restriction's conductance over the straight chamber's volume (its filling time constant is
#: about 1 / (n p_amb r)), and g, the chamber volume added per rad of bend over that volume.
AIR_PARAMETERS = (
    ("r", "1/(s kPa)", 8e-4, 0.8),
    ("g", "1/rad", 0.0, 30.0),
)

#: Parameters of the paper tier's fit: name, unit, lower and upper bound.
PAPER_PARAMETERS = (
    ("G", "rad/kPa", 1e-4, 0.05),
    ("wn", "rad/s", 0.3, 40.0),
    ("zeta_load", "-", 0.05, 10.0),
    ("zeta_unload", "-", 0.05, 10.0),
    ("delay", "s", 0.0, 0.5),
)


def _substeps(t, wn, z_y, air_rate=0.0, zeta=0.0) -> int:
    """RK4 substeps per sample interval: h wn <= 0.3, h |w| / z_y <= 0.3 for the bending
    speeds of the trials (|w| up to about 2 rad/s), h times the chamber's filling rate <= 0.3
    and h 2 zeta wn <= 2.4 (the overdamped finger's fast rate, inside RK4's real stability
    bound 2.78)."""
    dt = float(np.max(np.diff(t)))
    rate = max(wn, 2.0 / max(z_y, 1e-3), air_rate, 0.25 * zeta * wn)
    return int(min(max(np.ceil(dt * rate / 0.3), 1), 400))


def _rates(th, om, z, tv, pc, pl, air, a, wn, zeta, zeta_u, h, beta, gamma, v, tau_v, r, g, n,
           p_amb):  # fmt: skip
    # air: the chamber pressure pc is a state filled from the line pressure pl through a linear
    # restriction (r = conductance / chamber volume) into a volume V0 (1 + g theta) of
    # polytropic air; otherwise the finger is driven by pl itself.
    p = pc if air else pl
    # the finger's damping while it unbends differs from the one while it bends or rests
    zeta_w = zeta_u if om < 0.0 else zeta
    acc = wn * wn * (a * p - th - h * z - v * (th - tv)) - 2.0 * zeta_w * wn * om
    dz = om - (beta * abs(om) * z + gamma * om * abs(z))
    dpc = 0.0
    if air:
        p_abs = max(pc + p_amb, 1.0)
        vol = max(1.0 + g * th, 0.1)
        q = r * (pl - pc) * np.exp(np.log(p_amb / p_abs) / n)
        dpc = n * p_abs * (q - g * om) / vol
    return om, acc, dz, (th - tv) / tau_v, dpc


_rates_nb = njit(cache=True)(_rates)


@njit(cache=True)
def _drive_physical(t, p, prm, air, n_idx, p_amb, n_sub, out, out_pc):  # pragma: no cover
    """theta and the chamber pressure at every sample of t under line pressure p (linear
    between samples), into out and out_pc."""
    a, wn, zeta, zeta_u, h, z_y, share, v, tau_v = (
        prm[0], prm[1], prm[2], prm[3], prm[4], prm[5], prm[6], prm[7], prm[8],
    )  # fmt: skip
    r = prm[10] if air else 0.0
    g = prm[11] if air else 0.0
    beta = share / z_y
    gamma = (1.0 - share) / z_y
    th = om = z = tv = 0.0
    pc = p[0]
    out[0] = th
    out_pc[0] = pc
    for k in range(t.shape[0] - 1):
        dt = t[k + 1] - t[k]
        hs = dt / n_sub
        for s in range(n_sub):
            f0 = s / n_sub
            p0 = p[k] + (p[k + 1] - p[k]) * f0
            p1 = p[k] + (p[k + 1] - p[k]) * (f0 + 0.5 / n_sub)
            p2 = p[k] + (p[k + 1] - p[k]) * (f0 + 1.0 / n_sub)
            k1 = _rates_nb(
                th, om, z, tv, pc, p0, air, a, wn, zeta, zeta_u, h, beta, gamma, v, tau_v, r, g,
                n_idx, p_amb,
            )  # fmt: skip
            k2 = _rates_nb(
                th + 0.5 * hs * k1[0], om + 0.5 * hs * k1[1], z + 0.5 * hs * k1[2],
                tv + 0.5 * hs * k1[3], pc + 0.5 * hs * k1[4], p1, air, a, wn, zeta, zeta_u, h, beta,
                gamma, v, tau_v, r, g, n_idx, p_amb,
            )  # fmt: skip
            k3 = _rates_nb(
                th + 0.5 * hs * k2[0], om + 0.5 * hs * k2[1], z + 0.5 * hs * k2[2],
                tv + 0.5 * hs * k2[3], pc + 0.5 * hs * k2[4], p1, air, a, wn, zeta, zeta_u, h, beta,
                gamma, v, tau_v, r, g, n_idx, p_amb,
            )  # fmt: skip
            k4 = _rates_nb(
                th + hs * k3[0], om + hs * k3[1], z + hs * k3[2], tv + hs * k3[3],
                pc + hs * k3[4], p2, air, a, wn, zeta, zeta_u, h, beta, gamma, v, tau_v, r, g,
                n_idx, p_amb,
            )  # fmt: skip
            th += hs / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            om += hs / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
            z += hs / 6.0 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2])
            tv += hs / 6.0 * (k1[3] + 2 * k2[3] + 2 * k3[3] + k4[3])
            pc += hs / 6.0 * (k1[4] + 2 * k2[4] + 2 * k3[4] + k4[4])
        out[k + 1] = th
        out_pc[k + 1] = pc if air else p[k + 1]


def _check(t, p):
    t = np.ascontiguousarray(t, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    if t.ndim != 1 or t.shape != p.shape or t.size < 2:
        raise ConfigError(f"t, pressure: give two 1-d arrays of one length >= 2; got {t.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(p))) or np.any(np.diff(t) <= 0):
        raise ConfigError("t: allowed strictly increasing finite times, s; pressure finite, kPa")
    return t, p


def _params(params):
    prm = np.ascontiguousarray(params, dtype=float)
    n_direct, n_air = len(PHYSICAL_PARAMETERS), len(PHYSICAL_PARAMETERS) + len(AIR_PARAMETERS)
    if prm.shape not in ((n_direct,), (n_air,)):
        raise ConfigError(
            f"params: give {n_direct} values (driven by the chamber pressure) or {n_air} "
            f"(through the restriction); got {prm.shape}"
        )
    return prm, prm.size == n_air


def _air_rate(p, prm, air, n_idx, p_amb) -> float:
    """Largest filling rate of the chamber, 1/s (n p_abs r at the highest pressure)."""
    return float(n_idx * (max(float(np.max(p)), 0.0) + p_amb) * prm[10]) if air else 0.0


def _delayed(t, theta, delay):
    return np.interp(t - delay, t, theta, left=0.0)


def drive_physical(
    t,
    pressure,
    params,
    *,
    n_sub: int | None = None,
    polytropic_index: float = 1.2,
    ambient_pressure: float = 101.325,
    chamber: bool = False,
):
    """The physical finger's sensed angle under a measured pressure (the module's equations).

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s, strictly increasing.
    pressure : array_like, (T,)
        Measured pressure, kPa (gauge), linear between samples: the chamber pressure itself
        (10 params) or the line pressure the chamber fills from (12 params).
    params : sequence of float
        The :data:`PHYSICAL_PARAMETERS` in order (a rad/kPa, wn rad/s, zeta, zeta_u, h, z_y rad,
        share, v, tau_v s, delay s), optionally followed by the :data:`AIR_PARAMETERS` (r 1/(s kPa),
        g 1/rad).
    n_sub : int, optional
        RK4 substeps per sample interval (default: from wn, z_y, the larger damping ratio and
        the chamber's rate).
    polytropic_index : float, optional
        Polytropic index n of the chamber's air (12 params only).
    ambient_pressure : float, optional
        Ambient pressure, kPa absolute (12 params only).
    chamber : bool, optional
        Also return the chamber pressure, kPa (undelayed).

    Returns
    -------
    ndarray, (T,) or tuple of two
        Angle, rad, delayed by ``delay`` (0 before the start); with ``chamber``, also the
        chamber pressure, kPa.
    """
    t, p = _check(t, pressure)
    prm, air = _params(params)
    n_idx, p_amb = float(polytropic_index), float(ambient_pressure)
    if n_sub is None:
        zeta = max(prm[2], prm[3])
        n_sub = _substeps(t, prm[1], prm[5], _air_rate(p, prm, air, n_idx, p_amb), zeta)
    out = np.empty(t.size)
    out_pc = np.empty(t.size)
    _drive_physical(t, p, prm, air, n_idx, p_amb, int(n_sub), out, out_pc)
    theta = _delayed(t, out, prm[9])
    return (theta, out_pc) if chamber else theta


def drive_physical_reference(
    t, pressure, params, *, n_sub: int, polytropic_index: float = 1.2,
    ambient_pressure: float = 101.325,
) -> np.ndarray:  # fmt: skip
    """Plain Python form of :func:`drive_physical` (the same RK4), for testing the kernel.

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Chamber (10 params) or line (12 params) pressure, kPa.
    params : sequence of float
        The :data:`PHYSICAL_PARAMETERS` in order, optionally then the :data:`AIR_PARAMETERS`.
    n_sub : int
        RK4 substeps per sample interval.
    polytropic_index : float, optional
        Polytropic index n.
    ambient_pressure : float, optional
        Ambient pressure, kPa absolute.

    Returns
    -------
    ndarray, (T,)
        Angle, rad, delayed.
    """
    t, p = _check(t, pressure)
    prm, air = _params(params)
    a, wn, zeta, zeta_u, h, z_y, share, v, tau_v, delay = (float(x) for x in prm[:10])
    r, g = (float(prm[10]), float(prm[11])) if air else (0.0, 0.0)
    beta, gamma = share / z_y, (1.0 - share) / z_y
    n_idx, p_amb = float(polytropic_index), float(ambient_pressure)
    y = np.array([0.0, 0.0, 0.0, 0.0, p[0]])
    out = np.zeros(t.size)
    for k in range(t.size - 1):
        hs = (t[k + 1] - t[k]) / n_sub
        for s in range(n_sub):
            f0 = s / n_sub
            pk = [p[k] + (p[k + 1] - p[k]) * f for f in (f0, f0 + 0.5 / n_sub, f0 + 1.0 / n_sub)]

            def f(state, pv):
                return np.array(
                    _rates(
                        *state, pv, air, a, wn, zeta, zeta_u, h, beta, gamma, v, tau_v, r, g, n_idx,
                        p_amb,
                    )
                )  # fmt: skip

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


def sobol_starts(bounds, n: int, seed: int = 0) -> np.ndarray:
    """n scrambled Sobol points over the bounds (seeded, so a fit reproduces), log-spaced for
    a positive parameter whose bounds span a factor of 100 or more (rates, times).

    Parameters
    ----------
    bounds : sequence of (name, unit, lower, upper)
        Parameter bounds, as :data:`PHYSICAL_PARAMETERS`.
    n : int
        Number of points (a power of two keeps the Sobol balance).
    seed : int, optional
        Scrambling seed.

    Returns
    -------
    ndarray, (n, len(bounds))
    """
    from scipy.stats import qmc

    lo = np.array([b[2] for b in bounds], dtype=float)
    hi = np.array([b[3] for b in bounds], dtype=float)
    u = qmc.Sobol(len(bounds), seed=seed).random(n)
    wide = (lo > 0) & (hi >= 100.0 * lo)
    log_lo, log_hi = np.log(np.where(wide, lo, 1.0)), np.log(np.where(wide, hi, 1.0))
    return np.where(wide, np.exp(log_lo + u * (log_hi - log_lo)), lo + u * (hi - lo))


def _least_squares(fun, starts, bounds, *, n_global=0, seed=0, short_nfev=15, n_polish=3):
    """Bounded least squares from each start (150 evaluations each); with ``n_global``, also
    from that many Sobol points over the bounds, each run for ``short_nfev`` evaluations, the
    best ``n_polish`` of them then run on for 150; the lowest cost wins."""
    from scipy.optimize import least_squares

    lo = np.array([b[2] for b in bounds])
    hi = np.array([b[3] for b in bounds])
    scale = np.maximum(hi - lo, 1e-9) * 0.1

    def solve(x0, nfev):
        x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)
        return least_squares(fun, x0, bounds=(lo, hi), x_scale=scale, max_nfev=nfev)

    found = [solve(x0, 150) for x0 in starts]
    if n_global:
        short = sorted((solve(x0, short_nfev) for x0 in sobol_starts(bounds, n_global, seed)),
                       key=lambda r: r.cost)  # fmt: skip
        found += [solve(r.x, 150) for r in short[:n_polish]]
    return min(found, key=lambda r: r.cost).x


def _gain_guess(p, y) -> float:
    on = p > 0.5 * p.max()
    g = float(np.median(y[on] / p[on])) if on.any() else 0.005
    return float(np.clip(g, 2e-4, 0.04))


def fit_physical_trial(
    t, pressure, theta, paper: TierFit | None = None, *, air: bool = False,
    start: TierFit | None = None, polytropic_index: float = 1.2,
    ambient_pressure: float = 101.325, n_global: int = 32, seed: int = 0,
) -> TierFit:  # fmt: skip
    """Fit the physical finger and material (:data:`PHYSICAL_PARAMETERS`) to one trial,
    with ``air`` also the restriction and the chamber's growth (:data:`AIR_PARAMETERS`).

    Parameters
    ----------
    t : array_like, (T,)
        Sample times, s.
    pressure : array_like, (T,)
        Measured pressure, kPa: the chamber's (``air`` False) or the line's the chamber fills
        from (``air`` True).
    theta : array_like, (T,)
        Measured angle, rad.
    paper : TierFit, optional
        The paper tier's fit of the trial: one start is its linear finger (h = v = 0, zeta and
        zeta_u the mean of its two), so the fit starts no worse than that finger does.
    air : bool, optional
        Fit the air path between the measured pressure and the chamber as well.
    start : TierFit, optional
        A physical fit without the air path: with ``air``, one start is it with a fast
        restriction (time constant 10 ms) and no growth, so the fit starts about as well as it.
    polytropic_index : float, optional
        Polytropic index n of the chamber's air.
    ambient_pressure : float, optional
        Ambient pressure, kPa absolute.
    n_global : int, optional
        Sobol starts over the bounds (:func:`sobol_starts`), each a short least squares, the
        best three polished, besides the fixed starts; 0: the fixed starts only.
    seed : int, optional
        Seed of the Sobol starts.

    Returns
    -------
    TierFit
    """
    t, p = _check(t, pressure)
    y = np.asarray(theta, dtype=float)
    g = _gain_guess(p, y)
    bounds = PHYSICAL_PARAMETERS + (AIR_PARAMETERS if air else ())
    n_idx, p_amb = float(polytropic_index), float(ambient_pressure)
    top = np.array([b[3] for b in bounds])
    n_sub = _substeps(t, top[1], PHYSICAL_PARAMETERS[5][2], _air_rate(p, top, air, n_idx, p_amb),
                      max(top[2], top[3]))  # fmt: skip

    def run(x):
        return drive_physical(t, p, x, n_sub=n_sub, polytropic_index=n_idx, ambient_pressure=p_amb)

    # a hysteretic finger, and a stiff standard linear solid (k_v = 10 k_e relaxing in 0.5 s)
    # that would hold the angle while the pressure falls and then creep back
    # (each with equal damping while bending and unbending)
    starts = [(g * 1.5, 4.0, 1.0, 1.0, 0.5, 0.05, 0.7, 0.5, 1.0, 0.1),
              (g, 10.0, 1.0, 1.0, 0.0, 0.05, 0.5, 10.0, 0.5, 0.1)]  # fmt: skip
    if paper is not None:
        q = paper.params
        zeta = 0.5 * (q["zeta_load"] + q["zeta_unload"])
        starts.append((q["G"], q["wn"], zeta, zeta, 0.01, 0.05, 0.5, 0.01, 1.0, q["delay"]))
    if air:
        fast = 1.0 / (n_idx * p_amb * 0.01)
        starts = [(*s, 1.0 / (n_idx * p_amb * 0.3), 1.0) for s in starts]
        if start is not None:
            starts.append((*(start.params[b[0]] for b in PHYSICAL_PARAMETERS), fast, 0.0))
    x = _least_squares(lambda x: run(x) - y, starts, bounds, n_global=n_global, seed=seed)
    names = [b[0] for b in bounds]
    return _score("physical", names, x, t, p, y, run(x))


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

    The fit determines ratios to k_e (a = T_p / k_e, h = k_h / k_e, v = k_v / k_e), wn =
    sqrt(k_e / J) and the damping ratios zeta = c / (2 sqrt(k_e J)) and zeta_u (the same of the
    unbending damping); with the stiffness k_e (N m/rad) of the config they give T_p, k_h,
    k_v, J, c and c_u.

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
    root = np.sqrt(stiffness * stiffness / q["wn"] ** 2)
    return {
        "physical.mechanics.torque_per_kpa": q["a"] * stiffness,
        "physical.mechanics.inertia": stiffness / q["wn"] ** 2,
        "physical.mechanics.damping": 2.0 * q["zeta"] * root,
        "physical.mechanics.unbending_damping": 2.0 * q["zeta_u"] * root,
        "physical.material.hysteresis_stiffness": q["h"] * stiffness,
        "physical.material.yield_angle": q["z_y"],
        "physical.material.hysteresis_share": q["share"],
        "physical.material.viscous_stiffness": q["v"] * stiffness,
        "physical.material.viscous_time": q["tau_v"],
    }


def physical_updates(fit: TierFit, cfg) -> dict[str, float]:
    """All config updates of a physical fit: :func:`material_updates` at the config's k_e, the
    sensor delay, and (a fit with the air path) the restriction and the chamber's growth at
    the config's straight chamber volume V_c (conductance r V_c, chamber_growth g V_c); the
    Mullins terms are switched off, since the fit has none, and the pressure sensor reads the
    pressure as it is (offset 0, gain 1), as the fit does.

    Parameters
    ----------
    fit : TierFit
        A physical fit.
    cfg : GripperConfig
        A config with a physical block (k_e, V_c and the structure are kept).

    Returns
    -------
    dict of str to float
        Dotted config fields to values.
    """
    if cfg.physical is None:
        raise ConfigError(f"cfg: {cfg.name!r} has no physical block; allowed a physical config")
    ph = cfg.physical
    up = material_updates(fit, ph.mechanics.stiffness)
    up["sensors.angle_delay"] = fit.params["delay"]
    # the fit reads the logged pressure as it is: a pressure sensor model the paper tier's
    # identification fitted (its offset) would shift the replay's drive
    up["sensors.pressure_offset"] = 0.0
    up["sensors.pressure_gain"] = 1.0
    up["physical.material.mullins_first"] = 0.0
    up["physical.material.mullins_cyclic"] = 0.0
    if "r" in fit.params:
        v_c = ph.pneumatics.chamber_volume
        up["physical.pneumatics.conductance"] = fit.params["r"] * v_c
        up["physical.pneumatics.chamber_growth"] = fit.params["g"] * v_c
        up["physical.pneumatics.leak_conductance"] = 0.0
    return up


def config_parameters(cfg) -> tuple[np.ndarray, float, float]:
    """A physical config's finger, material, delay and air path as :func:`drive_physical`'s
    12 params (zeta_u from the unbending damping, or from the damping where it is absent),
    with its polytropic index and ambient pressure (the inverse of
    :func:`physical_updates`; Mullins softening and the leak are not part of them).

    Parameters
    ----------
    cfg : GripperConfig
        A config with a physical block.

    Returns
    -------
    params : ndarray, (12,)
    polytropic_index : float
    ambient_pressure : float
        kPa absolute.
    """
    if cfg.physical is None:
        raise ConfigError(f"cfg: {cfg.name!r} has no physical block; allowed a physical config")
    pn, me, ma = cfg.physical.pneumatics, cfg.physical.mechanics, cfg.physical.material
    k_e, j = me.stiffness, me.inertia
    c_u = me.damping if me.unbending_damping is None else me.unbending_damping
    prm = np.array(
        [
            me.torque_per_kpa / k_e,
            np.sqrt(k_e / j),
            me.damping / (2.0 * np.sqrt(k_e * j)),
            c_u / (2.0 * np.sqrt(k_e * j)),
            ma.hysteresis_stiffness / k_e,
            ma.yield_angle,
            ma.hysteresis_share,
            ma.viscous_stiffness / k_e,
            ma.viscous_time,
            cfg.sensors.angle_delay,
            pn.conductance / pn.chamber_volume,
            pn.chamber_growth / pn.chamber_volume,
        ]
    )
    return prm, pn.polytropic_index, pn.ambient_pressure


@dataclass
class PhysicalIdentification:
    """The physical tier identified from pressure-driven trials.

    Attributes
    ----------
    config : GripperConfig
        The prior config with the written physical block (:func:`physical_updates`).
    chosen : str
        The trial whose fit was written: the one whose parameters replay all the trials with
        the best median fit %.
    rows : list of dict
        Per trial: label, fit % and release fit % of the paper tier's and the physical tier's
        own fits (driven by the logged pressure as the chamber's, ``direct_*``, and through the
        air path), of the written config's replay, and the residual bends, rad.
    fits : list of tuple
        Per trial: its (paper, direct, air) :class:`TierFit`.
    """

    config: object
    chosen: str
    rows: list
    fits: list = field(default_factory=list, repr=False)

    def notes(self) -> list[str]:
        """One line per trial and one on the choice, for the identification's notes.

        Returns
        -------
        list of str
        """
        out = [
            f"physical tier: the fit of {self.chosen} is written (its parameters replay the "
            f"trials with the best median fit %); the line pressure the chamber fills from is "
            f"the logged pressure, read as it is (sensors.pressure_offset 0, pressure_gain 1; "
            f"the paper tier's fields in the config are the paper tier's fit, unused by the "
            f"physical tier)"
        ]
        for r in self.rows:
            out.append(
                f"physical tier on {r['trial']}: fit % paper {r['paper_fit']:.1f}, physical "
                f"{r['physical_fit']:.1f} (written config {r['written_fit']:.1f}); release fit % "
                f"{r['paper_release']:.1f}, {r['physical_release']:.1f}; residual bend measured "
                f"{r['residual_measured']:.3f} rad, paper {r['paper_residual']:.3f}, physical "
                f"{r['physical_residual']:.3f}"
            )
        return out


def identify_physical(trials, prior, *, progress=None) -> PhysicalIdentification:
    """Fit both tiers to each pressure-driven trial and write the physical tier into a config.

    Each trial is fitted by :func:`fit_paper_trial`, :func:`fit_physical_trial` without and
    with the air path (the logged pressure as the line pressure the chamber fills from, started
    from the fit without it); the air fit of the trial whose parameters replay all trials with
    the best median fit % goes into the config (:func:`physical_updates`).

    Parameters
    ----------
    trials : sequence of Trial
        Trials with a logged ``pressure``; the first finger of each is fitted.
    prior : GripperConfig
        The config to update; without a physical block, the ``pneumatic`` preset's is used.
    progress : callable, optional
        Called as ``progress(done, total)`` after each trial.

    Returns
    -------
    PhysicalIdentification
    """
    from softtwin.config import load_config
    from softtwin.sysid.fit import fit_percent

    used = [tr for tr in trials if tr.pressure is not None]
    if not used:
        raise ConfigError("data: the physical tier is fitted from logged pressure; none logged")
    if prior.physical is None:
        prior = prior.with_updates({"physical": load_config("pneumatic").physical.model_dump()})
    n_idx = prior.physical.pneumatics.polytropic_index
    p_amb = prior.physical.pneumatics.ambient_pressure
    data, fits = [], []
    for k, tr in enumerate(used):
        t = tr.t - tr.t[0]
        p = np.ravel(np.asarray(tr.pressure, dtype=float))
        y = np.asarray(tr.theta, dtype=float)[0]
        paper = fit_paper_trial(t, p, y, prior if prior.n_fingers == 1 else "one-finger")
        direct = fit_physical_trial(t, p, y, paper, polytropic_index=n_idx,
                                    ambient_pressure=p_amb)  # fmt: skip
        air = fit_physical_trial(t, p, y, paper, air=True, start=direct,
                                 polytropic_index=n_idx, ambient_pressure=p_amb)  # fmt: skip
        data.append((tr.label, t, p, y))
        fits.append((paper, direct, air))
        if progress is not None:
            progress(k + 1, len(used))

    def replay(x):
        return [
            drive_physical(t, p, x, polytropic_index=n_idx, ambient_pressure=p_amb)
            for _, t, p, _ in data
        ]

    scores = []
    for _, _, air in fits:
        x = [air.params[b[0]] for b in PHYSICAL_PARAMETERS + AIR_PARAMETERS]
        scores.append(float(np.median([fit_percent(d[3], yh) for d, yh in zip(data, replay(x))])))
    best = int(np.argmax(scores))
    cfg = prior.with_updates(physical_updates(fits[best][2], prior))
    written = replay(config_parameters(cfg)[0])
    rows = []
    for (label, _, _, y), (paper, direct, air), yh in zip(data, fits, written):
        rows.append(
            {
                "trial": label,
                "paper_fit": paper.fit_percent,
                "physical_fit": air.fit_percent,
                "written_fit": fit_percent(y, yh),
                "paper_release": paper.release_fit_percent,
                "physical_release": air.release_fit_percent,
                "residual_measured": max(paper.residual_measured, default=float("nan")),
                "paper_residual": max(paper.residual_predicted, default=float("nan")),
                "physical_residual": max(air.residual_predicted, default=float("nan")),
                "direct_fit": direct.fit_percent,
                "direct_release": direct.release_fit_percent,
                "direct_residual": max(direct.residual_predicted, default=float("nan")),
                "physical_params": air.params,
            }
        )
    return PhysicalIdentification(cfg, data[best][0], rows, fits)
