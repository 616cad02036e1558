"""Fingers driven by a given pressure trace (a log's measured pressure, a regulator's output).

Each finger integrates the paper's finger equation (eqs. 1-2) for a fresh finger at its nominal
parameters (no softening, no sampled spread):

    theta'' = wn^2 G p(t) - 2 zeta wn theta' - wn^2 theta (1 + k2 theta + k3 theta^2),

with zeta = zeta_load while the pressure loads (direction +1) and zeta_unload while it unloads
(-1), and hard stops theta in [0, theta_max] (the speed into a stop set to zero) after every
RK4 step. The pressure is linear between its samples, which may be irregular in time; each
sample interval takes ``substeps`` RK4 steps, the pressure entering every stage at its exact
(linear) value, and the direction of sample k holds over [t_k, t_k+1). The direction defaults
to :func:`softtwin.model.source.loading_direction` of the trace, so a regulator's ripple does
not switch zeta.

:func:`drive_fingers` runs a numba kernel; ``reference=True`` runs a plain numpy
implementation of the same steps, which the tests compare with it and with
:func:`scipy.integrate.solve_ivp`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.engine.kernel import _rk4p
from softtwin.model.params import GripperArrays
from softtwin.model.source import DEFAULT_DEADBAND, loading_direction

__all__ = ["drive_fingers"]


@njit(cache=True)
def _drive_kernel(t, p, dirn, row_of, wn, zl, zu, gain, tmax, k2, k3, th0, om0, n_sub, out):
    """theta of every finger at the times ``t`` into ``out`` (F, T); see :func:`drive_fingers`."""
    n_t = t.shape[0]
    for i in range(row_of.shape[0]):
        r = row_of[i]
        a0 = wn[i] * wn[i] * gain[i]
        ks = wn[i] * wn[i]
        cl = 2.0 * zl[i] * wn[i]
        cu = 2.0 * zu[i] * wn[i]
        th = min(max(th0[i], 0.0), tmax[i])
        om = om0[i]
        out[i, 0] = th
        for k in range(n_t - 1):
            h = (t[k + 1] - t[k]) / n_sub
            pa = p[r, k]
            dp = p[r, k + 1] - pa
            cd = cl if dirn[r, k] > 0 else cu
            for m in range(n_sub):
                p0 = pa + dp * (m / n_sub)
                pm = pa + dp * ((m + 0.5) / n_sub)
                p1 = pa + dp * ((m + 1.0) / n_sub)
                th, om = _rk4p(th, om, h, p0, pm, p1, a0, cd, ks, k2[i], k3[i])
                if th <= 0.0:
                    th = 0.0
                    om = max(om, 0.0)
                elif th >= tmax[i]:
                    th = tmax[i]
                    om = min(om, 0.0)
            out[i, k + 1] = th


def _acc_np(th, om, pf, a0, cd, ks, k2, k3):
    return a0 * pf - cd * om - ks * th * (1.0 + k2 * th + k3 * th * th)


def _drive_reference(t, p, dirn, row_of, wn, zl, zu, gain, tmax, k2, k3, th0, om0, n_sub):
    """The steps of :func:`_drive_kernel` in numpy, all fingers at once."""
    a0, ks = wn * wn * gain, wn * wn
    th = np.clip(th0, 0.0, tmax)
    om = om0.copy()
    out = np.empty((row_of.shape[0], t.shape[0]))
    out[:, 0] = th
    pf, df = p[row_of], dirn[row_of]
    for k in range(t.shape[0] - 1):
        h = (t[k + 1] - t[k]) / n_sub
        cd = 2.0 * np.where(df[:, k] > 0, zl, zu) * wn
        pa, dp = pf[:, k], pf[:, k + 1] - pf[:, k]
        for m in range(n_sub):
            p0 = pa + dp * (m / n_sub)
            pm = pa + dp * ((m + 0.5) / n_sub)
            p1 = pa + dp * ((m + 1.0) / n_sub)
            hu = 0.5 * h
            k1t, k1o = om, _acc_np(th, om, p0, a0, cd, ks, k2, k3)
            k2t = om + hu * k1o
            k2o = _acc_np(th + hu * k1t, om + hu * k1o, pm, a0, cd, ks, k2, k3)
            k3t = om + hu * k2o
            k3o = _acc_np(th + hu * k2t, om + hu * k2o, pm, a0, cd, ks, k2, k3)
            k4t = om + h * k3o
            k4o = _acc_np(th + h * k3t, om + h * k3o, p1, a0, cd, ks, k2, k3)
            th = th + h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
            om = om + h / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
            low, high = th <= 0.0, th >= tmax
            om = np.where(low, np.maximum(om, 0.0), np.where(high, np.minimum(om, 0.0), om))
            th = np.clip(th, 0.0, tmax)
        out[:, k + 1] = th
    return out


def _per_finger(value, default, name: str, n_f: int, positive: bool) -> np.ndarray:
    v = np.asarray(default if value is None else value, dtype=float)
    if v.ndim > 1 or (v.ndim == 1 and v.shape[0] != n_f):
        raise ConfigError(f"{name}: allowed one value or one per finger ({n_f}); got {v.shape}")
    v = np.ascontiguousarray(np.broadcast_to(v, (n_f,)), dtype=float)
    if not np.all(np.isfinite(v)) or (positive and np.any(v <= 0)):
        raise ConfigError(
            f"{name} = {v.tolist()}: allowed finite values" + (" > 0" if positive else "")
        )
    return v


def drive_fingers(
    model,
    t,
    pressure,
    *,
    direction=None,
    deadband: float | None = None,
    theta0=0.0,
    omega0=0.0,
    substeps: int = 4,
    wn=None,
    zeta_load=None,
    zeta_unload=None,
    gain=None,
    k2=None,
    k3=None,
    theta_max=None,
    reference: bool = False,
) -> np.ndarray:
    """Bending angles of the fingers driven by a pressure trace.

    Parameters
    ----------
    model : GripperConfig or GripperArrays
        The gripper whose fingers are driven (its nominal finger parameters).
    t : array_like, (T,)
        Sample times, s, strictly increasing (irregular steps allowed).
    pressure : array_like, (T,) or (P, T)
        Chamber pressure at the times, kPa: one trace for every finger, or one per pump (finger
        i uses row ``pump_of[i]``). Linear between samples, used as given (not clipped).
    direction : array_like, (T,) or (P, T), optional
        +1 (loading, zeta_load) or -1 (unloading, zeta_unload) per sample, held over
        [t_k, t_k+1); shaped as ``pressure``. Default: :func:`loading_direction` of each trace.
    deadband : float, optional
        Band of the default direction's Schmitt trigger, kPa (default
        :data:`~softtwin.model.source.DEFAULT_DEADBAND`).
    theta0 : float or array_like, (F,), optional
        Angle at ``t[0]``, rad (clamped to [0, theta_max]).
    omega0 : float or array_like, (F,), optional
        Bending speed at ``t[0]``, rad/s.
    substeps : int, optional
        RK4 steps per sample interval, >= 1.
    wn : float or array_like, (F,), optional
        Natural frequency, rad/s, instead of the model's.
    zeta_load, zeta_unload : float or array_like, (F,), optional
        Damping ratios (dimensionless) instead of the model's.
    gain : float or array_like, (F,), optional
        Static gain G, rad/kPa, instead of the model's.
    k2, k3 : float or array_like, (F,), optional
        Stiffening coefficients, 1/rad and 1/rad^2, instead of the model's.
    theta_max : float or array_like, (F,), optional
        Upper hard stop, rad, instead of the model's.
    reference : bool, optional
        Run the plain numpy implementation instead of the compiled kernel.

    Returns
    -------
    ndarray, (F, T)
        The angle of every finger at every sample time, rad.

    Raises
    ------
    ConfigError
        If a shape, time, pressure, direction or parameter is not allowed.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 5.0, 501)
    >>> theta = drive_fingers("one-finger", t, np.full(t.size, 50.0))
    >>> round(float(theta[0, -1]), 3)  # G p at rest
    0.24
    """
    if isinstance(model, GripperArrays):
        a = model
    else:
        a = GripperArrays.from_config(
            model if isinstance(model, GripperConfig) else load_config(model)
        )
    tt = np.ascontiguousarray(t, dtype=float)
    if tt.ndim != 1 or tt.size < 1:
        raise ConfigError(f"t: allowed a 1-d array of times, s; got shape {tt.shape}")
    if not np.all(np.isfinite(tt)) or np.any(np.diff(tt) <= 0):
        raise ConfigError("t: allowed finite, strictly increasing times, s")
    p = np.asarray(pressure, dtype=float)
    n_f = a.n_fingers
    if p.ndim == 1 and p.shape[0] == tt.size:
        rows, row_of = p[None, :], np.zeros(n_f, dtype=np.int64)
    elif p.ndim == 2 and p.shape == (a.n_pumps, tt.size):
        rows, row_of = p, np.array(a.pump_of, dtype=np.int64)
    else:
        raise ConfigError(
            f"pressure: allowed shape ({tt.size},) or (pumps = {a.n_pumps}, {tt.size}); "
            f"got {p.shape}"
        )
    if not np.all(np.isfinite(rows)):
        raise ConfigError("pressure: allowed finite values, kPa")
    rows = np.ascontiguousarray(rows)
    if direction is None:
        db = DEFAULT_DEADBAND if deadband is None else deadband
        dirn = loading_direction(rows, deadband=db)
    else:
        d = np.asarray(direction)
        if d.shape != p.shape:
            raise ConfigError(f"direction: allowed the shape of pressure {p.shape}; got {d.shape}")
        if not np.all((d == 1) | (d == -1)):
            raise ConfigError("direction: allowed +1 (loading) or -1 (unloading) per sample")
        dirn = d.reshape(rows.shape)
    dirn = np.ascontiguousarray(dirn, dtype=np.int8)
    if isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1:
        raise ConfigError(f"substeps = {substeps!r}: allowed a whole number >= 1")
    if not isinstance(reference, bool):
        raise ConfigError(f"reference = {reference!r}: allowed True or False")
    wn_ = _per_finger(wn, a.wn_nom, "wn", n_f, True)
    zl = _per_finger(zeta_load, a.zeta_load, "zeta_load", n_f, True)
    zu = _per_finger(zeta_unload, a.zeta_unload, "zeta_unload", n_f, True)
    g = _per_finger(gain, a.gain, "gain", n_f, True)
    tm = _per_finger(theta_max, a.theta_max, "theta_max", n_f, True)
    k2_ = _per_finger(k2, a.k2, "k2", n_f, False)
    k3_ = _per_finger(k3, a.k3, "k3", n_f, False)
    th0 = _per_finger(theta0, 0.0, "theta0", n_f, False)
    om0 = _per_finger(omega0, 0.0, "omega0", n_f, False)
    args = (tt, rows, dirn, row_of, wn_, zl, zu, g, tm, k2_, k3_, th0, om0, int(substeps))
    if reference:
        return _drive_reference(*args)
    out = np.empty((n_f, tt.size))
    _drive_kernel(*args, out)
    return out
