"""Per-finger least squares through the twin's own engine.

The model identified is the model simulated: every candidate parameter set is run through
:func:`softtwin.engine.rollout.advance` with the measured motor speed as its input (zero-order
hold over each sample interval), and the simulated angle is compared with the measured one at
the measured times. The kernel is batch-first over fingers, so the candidates of one Jacobian
(the current point and one perturbation per parameter) run as the fingers of one call.

Parameters of a finger (names used throughout :mod:`softtwin.sysid`):

=============== ==============================================================================
``wn``          natural frequency (the kernel's wn_nom), rad/s
``zeta_load``   damping ratio while the pump inflates (w > 0)
``zeta_unload`` damping ratio while it deflates (w < 0)
``gain_ratio``  G / G_prior: with pressure logged G is identified, with only motor speed the
                product G B (the prior's B is kept)
``input_ratio`` a0 / a0_prior with a0 = wn_nom^2 G, the pressure-to-acceleration gain that the
                trials share while wn varies from trial to trial
``delay``       sensor delay of the angle, s: the prediction at time t is the simulated angle at
                t - delay (a nuisance parameter; the config has no sensor model)
``k2``, ``k3``  stiffening coefficients of f(theta) = theta (1 + k2 theta + k3 theta^2)
=============== ==============================================================================

Each trial starts at rest: finger straight (theta = 0), pump empty (p = 0, travel 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from softtwin.config import GripperConfig
from softtwin.engine.rollout import GripperState, advance
from softtwin.model.command import profile_inputs
from softtwin.model.params import GripperArrays
from softtwin.sysid.data import DataError, Trial
from softtwin.sysid.metrics import StepInfo, damping_from_overshoot, step_info

__all__ = [
    "FINGER_PARAMS",
    "SIM_STEP_MAX",
    "TrialInput",
    "LsqResult",
    "FingerFit",
    "TrialParams",
    "prepare_trial",
    "pump_arrays",
    "simulate_candidates",
    "predict",
    "block_least_squares",
    "batched_least_squares",
    "fit_pump_gain",
    "fit_finger",
    "initial_guess",
    "noise_level",
    "segment_metrics",
    "fit_percent",
    "autocorrelation_factor",
]

#: The parameters of a finger fit (the table of the module docstring).
FINGER_PARAMS = ("wn", "zeta_load", "zeta_unload", "gain_ratio", "delay", "k2", "k3")
#: Largest output step of the engine while fitting, s (finer than the data when needed).
SIM_STEP_MAX = 0.01
#: Largest integration substep, s.
SUBSTEP_MAX = 0.005
#: Largest sensor delay fitted, s.
DELAY_MAX = 0.5
#: Smoothing window for a motor speed reconstructed from pressure, s.
PRESSURE_SMOOTHING = 0.2

#: The unit of each finger parameter.
UNITS = {
    "wn": "rad/s",
    "zeta_load": "",
    "zeta_unload": "",
    "gain_ratio": "",
    "delay": "s",
    "k2": "1/rad",
    "k3": "1/rad^2",
}


@dataclass
class TrialInput:
    """A trial ready for the engine (:func:`prepare_trial`).

    Parameters
    ----------
    trial : Trial
        The logged trial.
    pump : int
        The pump it logs.
    dt : float
        Step of the engine grid, s (the sample interval or a fraction of it).
    substeps : int
        Integration substeps per engine step.
    w : ndarray
        Motor speed on the engine grid, rad/s, shape (n_steps,).
    w_samples : ndarray
        Motor speed per measured sample, rad/s, held until the next sample, shape (T,).
    t : ndarray
        Measurement times from the trial start, s, shape (T,).
    input_source : str
        "motor_speed" (logged) or "pressure" (reconstructed from the pressure).
    speed_load : float
        Median inflating speed, rad/s (NaN without inflation).
    speed_unload : float
        Median magnitude of the deflating speed, rad/s (NaN without deflation).
    n_inflations, n_deflations : int
        Inflations and deflations of the pump.
    deadband : float, optional
        Motor speeds of this magnitude or less were set to 0, rad/s.
    """

    trial: Trial
    pump: int
    dt: float
    substeps: int
    w: np.ndarray
    w_samples: np.ndarray
    t: np.ndarray
    input_source: str
    speed_load: float
    speed_unload: float
    n_inflations: int
    n_deflations: int
    deadband: float = 0.0

    @property
    def has_deflation(self) -> bool:
        """True when the pump deflates at least once."""
        return self.n_deflations > 0

    @property
    def n_steps(self) -> int:
        """Steps of the engine grid."""
        return int(self.w.shape[0])

    @property
    def grid(self) -> np.ndarray:
        """Engine times, s: (n_steps + 1,)."""
        return self.dt * np.arange(self.n_steps + 1)

    @property
    def max_travel(self) -> float:
        """Largest motor travel reached, rad (the engine keeps travel >= 0)."""
        phi = np.concatenate([[0.0], np.cumsum(self.w * self.dt)])
        return float(max(phi.max(), 0.0))

    def inflation_window(self) -> tuple[int, int] | None:
        """Return the sample range [start, stop) of the first inflation up to the first deflation,
        or None when it is shorter than 3 samples."""
        up = np.flatnonzero(self.w_samples > 0)
        if not up.size:
            return None
        lo = int(up[0])
        down = np.flatnonzero(self.w_samples[lo:] < 0)
        hi = lo + int(down[0]) if down.size else self.t.size
        return (lo, hi) if hi - lo >= 3 else None

    def deflation_window(self) -> tuple[int, int] | None:
        """Return the sample range [start, stop) of the first deflation up to the next inflation,
        or None when it is shorter than 3 samples."""
        win = self.inflation_window()
        if win is None or win[1] >= self.t.size:
            return None
        lo = win[1]
        up = np.flatnonzero(self.w_samples[lo:] > 0)
        hi = lo + int(up[0]) if up.size else self.t.size
        return (lo, hi) if hi - lo >= 3 else None


def _segments(w: np.ndarray) -> tuple[int, int]:
    sign = np.sign(w)
    starts = np.flatnonzero((sign != 0) & (np.concatenate([[0], sign[:-1]]) != sign))
    ups = int(np.sum(sign[starts] > 0))
    downs = int(np.sum(sign[starts] < 0))
    return ups, downs


def prepare_trial(
    trial: Trial, cfg: GripperConfig, B: float, *, deadband: float = 0.0
) -> TrialInput:
    """Turn a logged trial into the engine's input.

    With ``motor_speed`` logged it is the input, with speeds of magnitude ``deadband`` or less
    set to 0. With only ``pressure`` logged the speed is reconstructed as
    w = (dp/dt + p / tau_leak) / B from the pressure smoothed over
    :data:`PRESSURE_SMOOTHING` s (Savitzky-Golay), dp/dt below a noise-based deadband set to 0.

    Parameters
    ----------
    trial : Trial
        The logged trial.
    cfg : GripperConfig
        The prior config (its pump's leak).
    B : float
        The pump gain used to reconstruct the speed from the pressure, kPa/rad.
    deadband : float, optional
        Logged motor speeds of this magnitude or less are taken as 0, rad/s.

    Returns
    -------
    TrialInput

    Raises
    ------
    DataError
        If the trial has no inflation.
    """
    t = trial.t - trial.t[0]
    interval = trial.sample_interval
    m = max(1, math.ceil(interval / SIM_STEP_MAX - 1e-9))
    dt = interval / m
    substeps = max(1, math.ceil(dt / SUBSTEP_MAX - 1e-9))
    pump = cfg.pumps[trial.pump]
    used_deadband = float(deadband)
    if trial.motor_speed is not None:
        ws = np.array(trial.motor_speed, dtype=float)
        source = "motor_speed"
    else:
        assert trial.pressure is not None
        ws, used_deadband = _speed_from_pressure(t, np.asarray(trial.pressure), B, pump.tau_leak)
        source = "pressure"
    if used_deadband > 0 and source == "motor_speed":
        ws[np.abs(ws) <= used_deadband] = 0.0
    n_steps = max(1, math.ceil(t[-1] / dt - 1e-9))
    mid = dt * (np.arange(n_steps) + 0.5)
    idx = np.clip(np.searchsorted(t, mid, side="right") - 1, 0, t.size - 1)
    w = ws[idx]
    ups, downs = _segments(ws)
    if ups == 0:
        col = "motor_speed" if source == "motor_speed" else "pressure"
        raise DataError(
            f"{trial.where(col)}: {trial.label} has no inflation (the motor never "
            f"runs forward); a trial needs motion to be fitted"
        )
    pos, neg = ws[ws > 0], -ws[ws < 0]
    return TrialInput(
        trial=trial,
        pump=trial.pump,
        dt=dt,
        substeps=substeps,
        w=w,
        w_samples=ws,
        t=t,
        input_source=source,
        speed_load=float(np.median(pos)) if pos.size else float("nan"),
        speed_unload=float(np.median(neg)) if neg.size else float("nan"),
        n_inflations=ups,
        n_deflations=downs,
        deadband=used_deadband,
    )


def _speed_from_pressure(t, p, B, tau_leak) -> tuple[np.ndarray, float]:
    from scipy.signal import savgol_filter

    dt = np.diff(t)
    interval = float(np.median(dt))
    win = max(5, int(round(PRESSURE_SMOOTHING / interval)))
    win += 1 - win % 2  # odd
    win = min(win, p.size - 1 + p.size % 2)
    ps = savgol_filter(p, win, 2)
    dp = np.diff(ps) / dt
    # noise of p from second differences, propagated through the smoother's forward difference
    d2 = p[2:] - 2 * p[1:-1] + p[:-2]
    sigma = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)
    steps = np.abs(np.diff(p))
    q = float(steps[steps > 0].min()) if np.any(steps > 0) else 0.0
    sigma = max(sigma, q / math.sqrt(12.0))
    impulse = np.zeros(win)
    impulse[win // 2] = 1.0
    coef = savgol_filter(impulse, win, 2, mode="constant")
    gain = math.sqrt(float(np.sum(np.diff(np.concatenate([[0.0], coef, [0.0]])) ** 2)))
    band = 5.0 * sigma * gain / interval
    dp[np.abs(dp) <= band] = 0.0
    leak = 0.0 if tau_leak == 0 else 1.0 / tau_leak
    w = np.concatenate([(dp + leak * ps[:-1]) / B, [0.0]])
    return w, band / B


def pump_arrays(
    cfg: GripperConfig, pump: int, inputs: list[TrialInput], B: float, finger: int | None = None
) -> GripperArrays:
    """Return the engine arrays of one pump and one template finger, limits widened to cover
    the data.

    The stroke, the largest pressure and the largest speed are limits, not dynamics: they are
    raised (never lowered) so the logged motion is not cut off. The softening law is the
    config's; every trial starts on a fresh gripper.

    Parameters
    ----------
    cfg : GripperConfig
        The prior config.
    pump : int
        The pump.
    inputs : list of TrialInput
        The trials of that pump, whose travel and speed the limits must cover.
    B : float
        The pump gain, kPa/rad.
    finger : int, optional
        The template finger; default the first finger on ``pump``.

    Returns
    -------
    GripperArrays
        One pump and one finger.
    """
    if finger is None:
        finger = next(i for i, f in enumerate(cfg.fingers) if f.pump == pump)
    pc = cfg.pumps[pump]
    travel = max((inp.max_travel for inp in inputs), default=0.0)
    speed = max((float(np.abs(inp.w).max()) for inp in inputs), default=0.0)
    sub = GripperConfig.model_validate(
        {
            "name": "fit",
            "pumps": [pc.model_dump() | {"B": float(B)}],
            "fingers": [cfg.fingers[finger].model_dump() | {"pump": 0}],
            "uncertainty": cfg.uncertainty.model_dump(),
            "softening": cfg.softening.model_dump(),
        }
    )
    a = GripperArrays.from_config(sub)
    return replace(
        a,
        stroke=_ro([max(pc.stroke, 1.05 * travel)]),
        max_pressure=_ro([max(pc.max_pressure, 1.05 * travel * B + 1.0)]),
        max_speed=_ro([max(pc.max_speed, 1.0001 * speed)]),
    )


def _ro(values, dtype=np.float64) -> np.ndarray:
    a = np.ascontiguousarray(values, dtype=dtype)
    a.setflags(write=False)
    return a


def candidate_arrays(base: GripperArrays, cand: dict[str, np.ndarray]) -> GripperArrays:
    """Return ``base`` with one finger per candidate.

    Parameters
    ----------
    base : GripperArrays
        One pump and a template finger (:func:`pump_arrays`).
    cand : dict of str to ndarray
        Arrays of equal length: ``wn`` (rad/s), ``zeta_load``, ``zeta_unload``, ``gain``
        (rad/kPa), ``k2`` (1/rad), ``k3`` (1/rad^2).

    Returns
    -------
    GripperArrays
        The candidates as fingers on pump 0; theta_max is the template finger's.
    """
    n = int(np.asarray(cand["wn"]).shape[0])
    return replace(
        base,
        pump_of=_ro(np.zeros(n), np.int64),
        wn_nom=_ro(cand["wn"]),
        zeta_load=_ro(cand["zeta_load"]),
        zeta_unload=_ro(cand["zeta_unload"]),
        gain=_ro(cand["gain"]),
        theta_max=_ro(np.full(n, base.theta_max[0])),
        k2=_ro(cand["k2"]),
        k3=_ro(cand["k3"]),
        spread_scale=_ro(np.ones(n)),
    )


def simulate_candidates(
    inp: TrialInput, base: GripperArrays, cand: dict[str, np.ndarray], n_eff0: float = 0.0
):
    """Run every candidate finger through the engine (nominal, from rest) on a trial's input.

    Parameters
    ----------
    inp : TrialInput
        The trial.
    base : GripperArrays
        One pump and a template finger (:func:`pump_arrays`).
    cand : dict of str to ndarray
        The candidates (see :func:`candidate_arrays`).
    n_eff0 : float, optional
        Effective cycle count of the softening law at the start.

    Returns
    -------
    theta : ndarray
        Angles, rad, shape (candidates, n_steps + 1), at :attr:`TrialInput.grid`.
    state : GripperState
        The engine state at the end.
    """
    arrays = candidate_arrays(base, cand)
    n = arrays.n_fingers
    w, goal = profile_inputs(arrays, inp.w[None, :])
    state = GripperState.initial(1, arrays, n_eff=n_eff0)
    th, _, _, _ = advance(
        arrays, np.zeros((1, n, 2)), state, w[None], goal[None], inp.dt, inp.substeps, record=True
    )
    return np.concatenate([th[0], state.theta[0][:, None]], axis=1), state


def delayed(inp: TrialInput, grid_theta: np.ndarray, delay) -> np.ndarray:
    """Return simulated angles as a sensor with a delay sees them at the measured times.

    Parameters
    ----------
    inp : TrialInput
        The trial (its grid and measurement times).
    grid_theta : ndarray
        Angles on the engine grid, rad, shape (n, n_steps + 1).
    delay : float or array_like
        Sensor delay, s, one for all rows or one per row.

    Returns
    -------
    ndarray
        Angles at ``inp.t - delay``, rad, shape (n, T).
    """
    grid = inp.grid
    delay = np.broadcast_to(np.asarray(delay, dtype=float), (grid_theta.shape[0],))
    return np.stack([np.interp(inp.t - d, grid, row) for d, row in zip(delay, grid_theta)])


def predict(inp: TrialInput, base: GripperArrays, cand: dict[str, np.ndarray]) -> np.ndarray:
    """Return the measured angles each candidate predicts.

    Parameters
    ----------
    inp : TrialInput
        The trial.
    base : GripperArrays
        One pump and a template finger (:func:`pump_arrays`).
    cand : dict of str to ndarray
        The candidates (see :func:`candidate_arrays`) and their ``delay`` (s).

    Returns
    -------
    ndarray
        Angles at the measured times, rad, shape (candidates, T).
    """
    grid_theta, _ = simulate_candidates(inp, base, cand)
    return delayed(inp, grid_theta, cand["delay"])


@dataclass
class LsqResult:
    """A bounded least-squares fit with a Jacobian-based 95% interval per parameter.

    Parameters
    ----------
    names : list of str
        The parameters, in the order of ``x``.
    x : ndarray
        The solution.
    se : ndarray
        Standard errors; inf for a parameter the Jacobian cannot inform (a null direction of
        J^T J).
    low, high : ndarray
        The 95% interval, x -+ t(0.975, m - p) se.
    cov : ndarray
        Covariance of the parameters, s^2 (J^T J)^-1, shape (p, p).
    rms : float
        Root mean square of the residuals (the data's unit).
    n_obs : int
        Residuals fitted, m.
    success : bool
        Whether the optimiser reports convergence.
    message : str
        The optimiser's message.
    nfev : int
        Model evaluations.
    residuals : ndarray, optional
        The residuals at the solution.
    normal : ndarray, optional
        J^T J at the solution, unscaled.
    s2 : float, optional
        Residual variance.
    quantile : float, optional
        The Student t quantile of the 95% interval.
    lb, ub : ndarray, optional
        The bounds the fit ran with (empty when unknown).
    """

    names: list[str]
    x: np.ndarray
    se: np.ndarray
    low: np.ndarray
    high: np.ndarray
    cov: np.ndarray
    rms: float
    n_obs: int
    success: bool
    message: str
    nfev: int
    residuals: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    normal: np.ndarray = field(repr=False, default_factory=lambda: np.empty((0, 0)))
    s2: float = 0.0
    quantile: float = 1.96
    lb: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))
    ub: np.ndarray = field(repr=False, default_factory=lambda: np.empty(0))

    def at_bound(self) -> list[str]:
        """Return the parameters whose solution sits on a bound (within 1e-6 of its range)."""
        if self.lb.size != self.x.size:
            return []
        tol = 1e-6 * np.maximum(np.abs(self.ub - self.lb), 1e-12)
        hit = (self.x - self.lb <= tol) | (self.ub - self.x <= tol)
        return [n for n, h in zip(self.names, hit) if h]

    def value(self, name: str) -> float:
        """Return the fitted value of parameter ``name``."""
        return float(self.x[self.names.index(name)])

    def interval(self, name: str) -> tuple[float, float]:
        """Return the 95% interval (low, high) of parameter ``name``."""
        k = self.names.index(name)
        return float(self.low[k]), float(self.high[k])

    def stderr(self, name: str) -> float:
        """Return the standard error of parameter ``name``."""
        return float(self.se[self.names.index(name)])

    def conditional_cov(self, idx) -> np.ndarray:
        """Return the covariance of the parameters at indices ``idx`` with every other
        parameter held fixed."""
        idx = np.asarray(idx)
        return self.s2 * np.linalg.pinv(self.normal[np.ix_(idx, idx)])


#: A residual block ``(cols, model, y)`` of :func:`block_least_squares`.
Block = tuple[np.ndarray, Callable[[np.ndarray], np.ndarray], np.ndarray]

#: Largest dense Jacobian (elements); larger problems use a sparse one and LSMR.
DENSE_MAX = 5_000_000


def block_least_squares(
    blocks: list[Block],
    x0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    names: list[str],
    *,
    x_scale: np.ndarray,
    f_scale: float,
    loss: str = "soft_l1",
    max_nfev: int = 200,
) -> LsqResult:
    """Fit with :func:`scipy.optimize.least_squares` over residual blocks, with
    forward-difference Jacobians run as batches.

    A block's Jacobian costs one model call with 1 + len(cols) candidates. The 95% interval is
    x +- t(0.975, m - p) se with se from s^2 (J^T J)^-1, s^2 the residual variance. The
    residuals are taken as independent: a systematic model error (slowly varying residuals)
    makes these intervals too narrow, which the fit percentages show.

    Parameters
    ----------
    blocks : list of Block
        Each ``(cols, model, y)``: ``model(X)`` maps candidate rows of the parameters
        ``x[cols]`` (n, len(cols)) to predictions (n, y.size) of the data ``y``.
    x0 : ndarray
        Start, clipped into the bounds.
    lb, ub : ndarray
        Lower and upper bounds.
    names : list of str
        The parameters' names.
    x_scale : ndarray
        Typical size of each parameter.
    f_scale : float
        Residual size at which the robust loss starts to flatten (the data's unit).
    loss : str, optional
        The loss of :func:`scipy.optimize.least_squares`.
    max_nfev : int, optional
        Most model evaluations.

    Returns
    -------
    LsqResult
    """
    from scipy.optimize import least_squares
    from scipy.sparse import csr_matrix
    from scipy.stats import t as student_t

    x0 = np.clip(np.asarray(x0, dtype=float), lb, ub)
    p = x0.size
    offsets = np.cumsum([0] + [y.size for _, _, y in blocks])
    m = int(offsets[-1])
    dense = m * p <= DENSE_MAX
    cache: dict[bytes, np.ndarray] = {}

    def fun(x):
        key = x.tobytes()
        if key not in cache:
            if len(cache) > 8:
                cache.clear()
            cache[key] = np.concatenate(
                [model(x[cols][None, :])[0] - y for cols, model, y in blocks]
            )
        return cache[key]

    def jac(x):
        f0 = fun(x)
        h = 1e-6 * np.maximum(np.abs(x), x_scale)
        h = np.where(x + h > ub, -h, h)
        parts = []
        for (cols, model, y), off in zip(blocks, offsets):
            hk = h[cols]
            fs = model(x[cols][None, :] + np.diag(hk)) - y[None, :]
            parts.append((cols, off, ((fs - f0[off : off + y.size][None, :]) / hk[:, None]).T))
        if dense:
            J = np.zeros((m, p))
            for cols, off, d in parts:
                J[off : off + d.shape[0], cols] = d
            return J
        rows = np.concatenate(
            [np.repeat(np.arange(off, off + d.shape[0]), len(cols)) for cols, off, d in parts]
        )
        cidx = np.concatenate([np.tile(cols, d.shape[0]) for cols, _, d in parts])
        vals = np.concatenate([d.ravel() for _, _, d in parts])
        return csr_matrix((vals, (rows, cidx)), shape=(m, p))

    res = least_squares(
        fun,
        x0,
        jac=jac,
        bounds=(lb, ub),
        loss=loss,
        f_scale=f_scale,
        x_scale=x_scale,
        method="trf",
        tr_solver="exact" if dense else "lsmr",
        max_nfev=max_nfev,
    )
    r = fun(res.x)
    dof = max(m - p, 1)
    s2 = float(np.sum(r**2)) / dof
    J = jac(res.x)
    normal = np.asarray((J.T @ J).todense()) if not dense else J.T @ J
    scaled = normal * np.outer(x_scale, x_scale)
    w, V = np.linalg.eigh(scaled)
    tol = max(float(w.max()), 0.0) * 1e-14
    keep = w > tol
    inv = (V[:, keep] / w[keep]) @ V[:, keep].T
    cov = s2 * inv * np.outer(x_scale, x_scale)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    for k in np.flatnonzero(~keep):
        se[np.abs(V[:, k]) > 0.1] = np.inf
    q = float(student_t.ppf(0.975, dof))
    return LsqResult(
        names=list(names),
        x=res.x.copy(),
        se=se,
        low=res.x - q * se,
        high=res.x + q * se,
        cov=cov,
        rms=math.sqrt(float(np.mean(r**2))),
        n_obs=m,
        success=bool(res.success),
        message=str(res.message),
        nfev=int(res.nfev),
        residuals=r,
        normal=normal,
        s2=s2,
        quantile=q,
        lb=np.asarray(lb, dtype=float).copy(),
        ub=np.asarray(ub, dtype=float).copy(),
    )


def autocorrelation_factor(r: np.ndarray, breaks=()) -> float:
    """Return (1 + rho) / (1 - rho) for residuals with lag-one autocorrelation rho > 0, else 1.

    Residuals that vary slowly (a model error, a drifting sensor) hold fewer independent
    samples than rows; scaling s^2 by this factor keeps intervals from s^2 (J^T J)^-1 honest
    for an AR(1)-like residual (the variance of a mean of n such samples, for large n).

    Parameters
    ----------
    r : ndarray
        The residuals, in order.
    breaks : sequence of int, optional
        Indices where a new series starts (no pair is taken across one).

    Returns
    -------
    float
        At least 1; at most 1e6.

    Examples
    --------
    >>> autocorrelation_factor(np.array([1.0, -1.0, 1.0, -1.0]))
    1.0
    """
    r = np.asarray(r, dtype=float)
    den = float(r @ r)
    if r.size < 3 or den == 0.0:
        return 1.0
    pairs = np.ones(r.size - 1, dtype=bool)
    for b in breaks:
        if 0 < b < r.size:
            pairs[b - 1] = False
    rho = float(np.sum(r[:-1][pairs] * r[1:][pairs])) / den
    if rho <= 0.0:
        return 1.0
    return float(min((1.0 + rho) / max(1.0 - rho, 1e-12), 1e6))


def batched_least_squares(
    model: Callable[[np.ndarray], np.ndarray],
    y: np.ndarray,
    x0: np.ndarray,
    lb: np.ndarray,
    ub: np.ndarray,
    names: list[str],
    *,
    x_scale: np.ndarray,
    f_scale: float,
    loss: str = "soft_l1",
    max_nfev: int = 200,
) -> LsqResult:
    """Fit with :func:`block_least_squares`, one block holding every parameter.

    Parameters
    ----------
    model : callable
        ``model(X)`` maps candidate rows of the parameters (n, p) to predictions (n, y.size).
    y : ndarray
        The data.
    x0, lb, ub, names, x_scale, f_scale, loss, max_nfev
        As in :func:`block_least_squares`.

    Returns
    -------
    LsqResult
    """
    cols = np.arange(np.asarray(x0).size)
    return block_least_squares(
        [(cols, model, y)],
        x0,
        lb,
        ub,
        names,
        x_scale=x_scale,
        f_scale=f_scale,
        loss=loss,
        max_nfev=max_nfev,
    )


def noise_level(y: np.ndarray) -> float:
    """Return a robust estimate of the white sensor noise in a trace.

    Parameters
    ----------
    y : ndarray
        The trace.

    Returns
    -------
    float
        Standard deviation of the noise, in the unit of ``y``, from the median absolute second
        difference; 0 for fewer than 5 samples.
    """
    if y.size < 5:
        return 0.0
    d2 = y[2:] - 2 * y[1:-1] + y[:-2]
    return 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / math.sqrt(6.0)


def fit_percent(y: np.ndarray, yhat: np.ndarray) -> float:
    """Return the normalised RMSE fit, 100 (1 - ||y - yhat|| / ||y - mean(y)||).

    Parameters
    ----------
    y : ndarray
        The measured trace.
    yhat : ndarray
        The predicted trace, same shape and unit.

    Returns
    -------
    float
        Percent; 100 is perfect, NaN for a constant ``y``.
    """
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        return float("nan")
    return 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)


def segment_metrics(inp: TrialInput, y: np.ndarray) -> dict[str, StepInfo]:
    """Return the step metrics of the inflation and deflation responses of a trace.

    Parameters
    ----------
    inp : TrialInput
        The trial, whose motor speed decides the segments.
    y : ndarray
        Angles at the measured times, rad (measured or simulated alike).

    Returns
    -------
    dict of str to StepInfo
        Keys "load" and "unload", each when the trial has that segment.
    """
    out = {}
    for key, win in (("load", inp.inflation_window()), ("unload", inp.deflation_window())):
        if win is not None:
            lo, hi = win
            out[key] = step_info(inp.t[lo:hi], y[lo:hi])
    return out


# ----------------------------------------------------------------------------- pump gain B


def fit_pump_gain(inputs: list[TrialInput], base: GripperArrays) -> LsqResult | None:
    """Fit the pump gain B and the pressure sensor's offset from the trials that log both motor
    speed and pressure.

    The engine's pressure for B = 1 (travel, or travel with the leak) is linear in B, so the
    logged pressure is fitted as p = B q + offset by linear least squares; the covariance is
    s^2 (X^T X)^-1 with s^2 the residual variance, times (1 + r) / (1 - r) when the residuals'
    lag-one autocorrelation r is positive (fewer independent samples than rows: a quantised
    motor speed leaves slowly varying residuals).

    Parameters
    ----------
    inputs : list of TrialInput
        The pump's trials; those without both columns are skipped.
    base : GripperArrays
        One pump and a template finger (:func:`pump_arrays`).

    Returns
    -------
    LsqResult or None
        ``B`` in kPa/rad and ``offset`` in kPa; None without a trial logging both, or with
        zero travel.
    """
    from scipy.stats import t as student_t

    ps, qs = [], []
    for inp in inputs:
        tr = inp.trial
        if tr.pressure is None or tr.motor_speed is None:
            continue
        unit = replace(base, B=_ro([1.0]), max_pressure=_ro([1e300]))
        cand = _template(unit)
        arrays = candidate_arrays(unit, cand)
        w, goal = profile_inputs(arrays, inp.w[None, :])
        state = GripperState.initial(1, arrays)
        _, p_out, _, _ = advance(
            arrays,
            np.zeros((1, 1, 2)),
            state,
            w[None],
            goal[None],
            inp.dt,
            inp.substeps,
            record=True,
        )
        q = np.concatenate([p_out[0, 0], state.pressure[0]])
        qs.append(np.interp(inp.t, inp.grid, q))
        ps.append(np.asarray(tr.pressure, dtype=float))
    if not ps:
        return None
    p, q = np.concatenate(ps), np.concatenate(qs)
    if float(q @ q) == 0.0 or float(np.ptp(q)) == 0.0:
        return None
    X = np.stack([q, np.ones_like(q)], axis=1)
    coef, *_ = np.linalg.lstsq(X, p, rcond=None)
    r = p - X @ coef
    dof = max(p.size - 2, 1)
    s2 = float(r @ r) / dof
    s2 *= autocorrelation_factor(r, np.cumsum([a.size for a in ps])[:-1])
    normal = X.T @ X
    cov = s2 * np.linalg.inv(normal)
    se = np.sqrt(np.diag(cov))
    k = float(student_t.ppf(0.975, dof))
    return LsqResult(
        ["B", "offset"],
        coef,
        se,
        coef - k * se,
        coef + k * se,
        cov,
        math.sqrt(float(np.mean(r**2))),
        p.size,
        True,
        "linear",
        1,
        r,
        normal,
        s2,
        k,
    )


def _template(base: GripperArrays) -> dict[str, np.ndarray]:
    return {
        "wn": base.wn_nom[:1].copy(),
        "zeta_load": base.zeta_load[:1].copy(),
        "zeta_unload": base.zeta_unload[:1].copy(),
        "gain": base.gain[:1].copy(),
        "k2": base.k2[:1].copy(),
        "k3": base.k3[:1].copy(),
    }


# ----------------------------------------------------------------------------- finger fits


@dataclass
class TrialParams:
    """One trial's own parameters of a finger and their standard errors.

    Parameters
    ----------
    label : str
        The trial's name.
    speed : float
        Median inflation speed, rad/s.
    values : dict of str to float
        ``wn`` (rad/s), ``zeta_load`` and, when the trial deflates, ``zeta_unload``.
    se : dict of str to float
        Their standard errors, conditional on the shared parameters.
    fit_percent : float, optional
        Fit of the trial's own parameters, percent (see :func:`fit_percent`).
    """

    label: str
    speed: float
    values: dict[str, float]
    se: dict[str, float]
    fit_percent: float = float("nan")


@dataclass
class FingerFit:
    """Joint fit of one finger over its trials (:func:`fit_finger`).

    Parameters
    ----------
    finger : int
        The config finger.
    values : dict of str to float
        The nominal parameters (names of :data:`FINGER_PARAMS`, units of :data:`UNITS`): wn
        and the damping ratios are the means of the trials' own values, ``gain_ratio`` is
        G / G_prior with G = a0 / wn^2.
    intervals : dict of str to tuple of float
        The 95% interval of each informed parameter.
    se : dict of str to float
        The standard error of each informed parameter.
    free : list of str
        The informed parameters.
    lsq : LsqResult
        The joint least-squares fit.
    trials : list of TrialParams
        Each trial's own parameters.
    noise : float
        Estimated sensor noise of the angle, rad.
    g_prior : float
        The prior's G, rad/kPa.
    a0 : float
        The fitted input gain wn_nom^2 G, (rad/s^2)/kPa.
    session_gains : dict of str to float, optional
        With several sessions, each session's G = a0_s / wn^2, rad/kPa ("-" for trials
        without a session).
    """

    finger: int
    values: dict[str, float]
    intervals: dict[str, tuple[float, float]]
    se: dict[str, float]
    free: list[str]
    lsq: LsqResult
    trials: list[TrialParams]
    noise: float
    g_prior: float
    a0: float
    session_gains: dict[str, float] = field(default_factory=dict)

    @property
    def gain(self) -> float:
        """Fitted G, rad/kPa (for the B the fit ran with)."""
        return self.values["gain_ratio"] * self.g_prior


def _bounds(name: str, prior: dict[str, float], theta_max: float) -> tuple[float, float, float]:
    """(lower, upper, scale) of a parameter."""
    if name == "wn":
        return prior["wn"] / 20.0, prior["wn"] * 20.0, prior["wn"]
    if name in ("zeta_load", "zeta_unload"):
        return 0.01, 10.0, 0.5
    if name in ("gain_ratio", "input_ratio"):
        return 0.01, 100.0, 1.0
    if name == "delay":
        return 0.0, DELAY_MAX, 0.05
    if name == "k2":
        return -0.99 / (2.0 * theta_max), 10.0, 0.1
    if name == "k3":
        return 0.0, 10.0, 0.1
    raise KeyError(name)


class _FingerModel:
    """Maps parameter rows (columns ``free``, the rest ``fixed``) to predictions of one trial.

    Without ``a0`` the input gain is wn^2 G with G = gain_ratio G_prior; with ``a0`` given (or
    the column ``input_ratio``, a0 = input_ratio a0_prior) it is held at a0 while wn varies,
    as in a sampled trial of the twin.
    """

    def __init__(self, inp, base, free, fixed, g_prior, a0_prior=None):
        self.inp, self.base = inp, base
        self.free, self.fixed, self.g_prior, self.a0_prior = free, fixed, g_prior, a0_prior

    def candidates(self, X: np.ndarray) -> dict[str, np.ndarray]:
        n = X.shape[0]
        vals = {k: np.full(n, v, dtype=float) for k, v in self.fixed.items()}
        for j, name in enumerate(self.free):
            vals[name] = X[:, j].astype(float)
        if "input_ratio" in vals:
            gain = vals["input_ratio"] * self.a0_prior / vals["wn"] ** 2
        else:
            gain = vals["gain_ratio"] * self.g_prior
        return {
            "wn": vals["wn"],
            "zeta_load": vals["zeta_load"],
            "zeta_unload": vals["zeta_unload"],
            "gain": gain,
            "k2": vals["k2"],
            "k3": vals["k3"],
            "delay": vals["delay"],
        }

    def __call__(self, X: np.ndarray) -> np.ndarray:
        return predict(self.inp, self.base, self.candidates(X))


def initial_guess(
    inputs, bases, finger, start: dict[str, float], g_prior: float, bounds, iterations: int = 3
) -> dict[str, float]:
    """Return initial values from step metrics, on the trial with the fastest inflation.

    The metrics of the measured trace and of the model's trace at the current guess are
    computed by the same function and the guess is moved until they agree: the static gain
    from the steady change, wn from the rise time, the damping ratios from the overshoot.

    Parameters
    ----------
    inputs : list of TrialInput
        The finger's trials.
    bases : list of GripperArrays
        The engine arrays of each trial's pump (:func:`pump_arrays`).
    finger : int
        The config finger.
    start : dict of str to float
        The start, every name of :data:`FINGER_PARAMS`.
    g_prior : float
        The prior's G, rad/kPa.
    bounds : dict of str to tuple of float
        (lower, upper, scale) of the parameters moved; each result is clipped into them.
    iterations : int, optional
        Rounds of moving the guess.

    Returns
    -------
    dict of str to float
        The guess; ``start`` unchanged when the trial has no inflation.
    """
    x = dict(start)
    k = max(range(len(inputs)), key=lambda j: np.nan_to_num(inputs[j].speed_load))
    inp, base = inputs[k], bases[k]
    meas = segment_metrics(inp, inp.trial.theta_of(finger))
    if "load" not in meas:
        return x
    for _ in range(iterations):
        model = _FingerModel(inp, base, [], x, g_prior)
        sim = segment_metrics(inp, model(np.empty((1, 0)))[0])
        m, s = meas["load"], sim.get("load")
        if s is None:
            break
        dm, ds = m.steady_state - m.initial, s.steady_state - s.initial
        if dm > 0 and ds > 0:
            x["gain_ratio"] *= float(np.clip(dm / ds, 0.2, 5.0))
        if np.isfinite(m.rise_time) and np.isfinite(s.rise_time) and m.rise_time > 0:
            x["wn"] *= float(np.clip(s.rise_time / m.rise_time, 0.67, 1.5))
        for key, name in (("load", "zeta_load"), ("unload", "zeta_unload")):
            if key in meas and key in sim:
                zm = damping_from_overshoot(meas[key].overshoot)
                zs = damping_from_overshoot(sim[key].overshoot)
                if np.isfinite(zm) and np.isfinite(zs):
                    x[name] = x[name] + zm - zs
        for name, (lo, hi, _) in bounds.items():
            if name in x:
                x[name] = float(np.clip(x[name], lo, hi))
    return x


def fit_finger(
    inputs: list[TrialInput],
    bases: list[GripperArrays],
    finger: int,
    prior: dict[str, float],
    shared: list[str],
    g_prior: float,
    theta_max: float,
    sessions: list | None = None,
) -> FingerFit:
    """Fit one finger over all its trials at once, in the twin's uncertainty model.

    Shared by the trials: the input gain a0 = wn_nom^2 G (as ``input_ratio`` = a0 / a0_prior),
    and those of ``shared`` among ``delay``, ``k2``, ``k3``. Each trial's own: wn, zeta_load and,
    when the trial deflates, zeta_unload (paper eqs. 4-5: only zeta and wn vary from trial to
    trial). The nominal wn and damping ratios are the means of the trials' values (the draws have
    zero mean), G = a0 / wn^2. A nominal value's 95% interval is the larger of the one from the
    Jacobian (the mean's covariance) and the one from the trial-to-trial scatter (Student t over
    the trials, when there are at least 3).

    With ``sessions`` naming at least two distinct sessions, each session has its own input
    gain (``<session>:input_ratio``): the nominal a0 is their mean, and
    :attr:`FingerFit.session_gains` holds each session's G = a0_s / wn^2.

    The loss is robust (soft L1) with a scale of three times the estimated sensor noise.

    Parameters
    ----------
    inputs : list of TrialInput
        The finger's training trials.
    bases : list of GripperArrays
        The engine arrays of each trial's pump (:func:`pump_arrays`).
    finger : int
        The config finger.
    prior : dict of str to float
        Every name of :data:`FINGER_PARAMS` (``gain_ratio`` 1, ``delay`` 0), units of
        :data:`UNITS`.
    shared : list of str
        Which of ``delay``, ``k2``, ``k3`` are fitted (shared by the trials); the others keep
        ``prior``.
    g_prior : float
        The prior's G, rad/kPa.
    theta_max : float
        The finger's largest angle, rad (bounds k2 so the restoring curve stays monotonic).
    sessions : list of str or None, optional
        The session of each trial (None: no session); default one session.

    Returns
    -------
    FingerFit
    """
    from scipy.stats import t as student_t

    bounds = {n: _bounds(n, prior, theta_max) for n in FINGER_PARAMS + ("input_ratio",)}
    guess = initial_guess(
        inputs,
        bases,
        finger,
        prior,
        g_prior,
        {n: bounds[n] for n in ("wn", "zeta_load", "zeta_unload", "gain_ratio")},
    )
    a0_prior = prior["wn"] ** 2 * g_prior
    keys = ["-" if v is None else str(v) for v in (sessions or [None] * len(inputs))]
    per_session = sorted(set(keys)) if len(set(keys)) >= 2 else []
    ratio_names = [f"{k}:input_ratio" for k in per_session] or ["input_ratio"]
    rest = [n for n in ("delay", "k2", "k3") if n in shared]
    shared_names = ["input_ratio"] + rest
    start = dict(guess, input_ratio=guess["wn"] ** 2 * guess["gain_ratio"] * g_prior / a0_prior)
    names = ratio_names + rest
    x0 = [start["input_ratio"]] * len(ratio_names) + [start[n] for n in rest]
    blocks: list[Block] = []
    own_idx: list[list[int]] = []
    any_defl = False
    for inp, base, key in zip(inputs, bases, keys):
        own = ["wn", "zeta_load"] + (["zeta_unload"] if inp.has_deflation else [])
        any_defl |= inp.has_deflation
        idx = list(range(len(names), len(names) + len(own)))
        names += [f"{inp.trial.label}:{n}" for n in own]
        x0 += [start[n] for n in own]
        own_idx.append(idx)
        free = shared_names + own
        fixed = {k: v for k, v in start.items() if k not in free and k in FINGER_PARAMS}
        model = _FingerModel(inp, base, free, fixed, g_prior, a0_prior)
        ratio_col = names.index(f"{key}:input_ratio") if per_session else 0
        shared_cols = [ratio_col] + [len(ratio_names) + k for k in range(len(rest))]
        blocks.append(
            (
                np.array(shared_cols + idx),
                model,
                np.asarray(inp.trial.theta_of(finger), dtype=float),
            )
        )
    base_names = [n.split(":")[-1] for n in names]
    lb = np.array([bounds[n][0] for n in base_names])
    ub = np.array([bounds[n][1] for n in base_names])
    scale = np.array([bounds[n][2] for n in base_names])
    noise = float(np.median([noise_level(inp.trial.theta_of(finger)) for inp in inputs]))
    lsq = block_least_squares(
        blocks, np.array(x0), lb, ub, names, x_scale=scale, f_scale=max(3.0 * noise, 1e-4)
    )
    trials = []
    for inp, idx, (cols, model, y) in zip(inputs, own_idx, blocks):
        cc = lsq.conditional_cov(idx)
        own = [names[k].split(":")[-1] for k in idx]
        fit = fit_percent(y, model(lsq.x[cols][None, :])[0])
        se = {n: float(np.sqrt(max(cc[a, a], 0.0))) for a, n in enumerate(own)}
        trials.append(
            TrialParams(
                inp.trial.label,
                inp.speed_load,
                {n: float(lsq.x[k]) for n, k in zip(own, idx)},
                se,
                fit,
            )
        )
    values = {k: float(v) for k, v in prior.items() if k in FINGER_PARAMS}
    intervals: dict[str, tuple[float, float]] = {}
    ses: dict[str, float] = {}
    var_mean = {}
    for name in ("wn", "zeta_load", "zeta_unload"):
        idx = [k for k, n in enumerate(names) if n.endswith(":" + name)]
        if not idx:
            continue
        v = lsq.x[idx]
        n = len(idx)
        mean = float(v.mean())
        var_noise = float(np.sum(lsq.cov[np.ix_(idx, idx)])) / n**2
        hw = lsq.quantile * math.sqrt(max(var_noise, 0.0)) if np.isfinite(var_noise) else np.inf
        var = var_noise
        if n >= 3:
            var_scatter = float(np.var(v, ddof=1)) / n
            hw = max(hw, float(student_t.ppf(0.975, n - 1)) * math.sqrt(var_scatter))
            var = max(var, var_scatter)
        values[name] = mean
        intervals[name] = (mean - hw, mean + hw)
        ses[name] = math.sqrt(var) if np.isfinite(var) else np.inf
        var_mean[name] = var
    ridx = [names.index(n) for n in ratio_names]
    ratio = float(np.mean(lsq.x[ridx]))
    ratio_se = math.sqrt(max(float(np.sum(lsq.cov[np.ix_(ridx, ridx)])) / len(ridx) ** 2, 0.0))
    a0 = ratio * a0_prior
    wn = values["wn"]
    g = a0 / wn**2
    rel = math.sqrt((ratio_se / ratio) ** 2 + 4 * var_mean["wn"] / wn**2)
    session_gains = {
        k: float(lsq.x[names.index(f"{k}:input_ratio")]) * a0_prior / wn**2 for k in per_session
    }
    values["gain_ratio"] = g / g_prior
    ses["gain_ratio"] = rel * values["gain_ratio"]
    intervals["gain_ratio"] = (
        values["gain_ratio"] * (1 - lsq.quantile * rel),
        values["gain_ratio"] * (1 + lsq.quantile * rel),
    )
    for name in shared_names[1:]:
        values[name] = lsq.value(name)
        intervals[name] = lsq.interval(name)
        ses[name] = lsq.stderr(name)
    free = (
        ["wn", "zeta_load"]
        + (["zeta_unload"] if any_defl else [])
        + ["gain_ratio"]
        + shared_names[1:]
    )
    return FingerFit(
        finger, values, intervals, ses, free, lsq, trials, noise, g_prior, a0, session_gains
    )
