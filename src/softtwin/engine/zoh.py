"""Exact discretisation (zero-order hold) of the linear twin, the fast path of Monte Carlo.

Between events a linear finger (k2 = k3 = 0) on a pump without leak is a linear system with a
piecewise-linear input: the pressure ramps at q = B w while the motor runs and stands still
otherwise (the pump's limits 0 and ``max_pressure`` stop the ramp). For one finger with damping
c = 2 zeta wn, stiffness k = s wn^2 and input gain a0 = wn_nom^2 G,

    theta'' + c theta' + k theta = a0 (p0 + q t),

the solution over a piece of length d is closed form: with the particular solution
x_p(t) = (a0 / k)(p0 + q t) - a0 c q / k^2 the deviation from it follows the homogeneous
transition Phi(d) = expm([[0, 1], [-k, -c]] d), written with exp, cos and sin (cosh and sinh
when overdamped). So an output step of a finger whose pump runs or stands for the whole step is

    theta' = F11 theta + F12 omega + Gp p0 + Gq q
    omega' = F21 theta + F22 omega + Hp p0 + Hq q,

eight coefficients per finger and direction, computed once per sample (and again only when the
pump's speed or direction or the finger's cycle count changes). A step in which the motor stops
at its goal or the pressure reaches a limit is split at that instant into two such pieces, their
transitions computed on the spot. There is no truncation error: the result matches an adaptive
integrator (``scipy.integrate.solve_ivp`` at rtol = atol = 1e-12) to about 1e-12 rad
(tests/engine/test_zoh.py).

Events are handled at the output steps: the motor's motion, the pressure and the parameters
exactly as :mod:`softtwin.engine.kernel` does over one substep of length ``dt``; the hard stops
and the cycle counting are applied at the end of each output step (the RK4 kernel applies them
at the end of each substep). Within a step nothing else happens in the linear model, so a
trajectory that touches no stop is the exact solution of the model.

:func:`exact_supported` says which grippers the path covers; the others (nonlinear stiffness,
a leaking pump, recovery of the softening, contact with an object) take the RK4 kernel.
:func:`softtwin.engine.reference.rollout_exact_reference` is its plain numpy form.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from softtwin.model.params import (
    FINGER_GAIN,
    FINGER_K2,
    FINGER_K3,
    FINGER_SPREAD_SCALE,
    FINGER_THETA_MAX,
    FINGER_WN_NOM,
    FINGER_ZETA_LOAD,
    FINGER_ZETA_UNLOAD,
    PUMP_B,
    PUMP_INV_TAU_LEAK,
    PUMP_MAX_PRESSURE,
    PUMP_STROKE,
    SCALAR_CYCLE_THRESHOLD,
    SCALAR_D_INF,
    SCALAR_INV_TAU_REC,
    SCALAR_N_C,
    TABLE_SIGMA_WN,
    TABLE_SIGMA_ZETA,
    TABLE_SPEED,
    WN_FLOOR_FRACTION,
    ZETA_FLOOR_FRACTION,
)
from softtwin.model.uncertainty import XI_WN, XI_ZETA

__all__ = ["exact_supported", "rollout_exact", "transition"]

# columns of a finger's step coefficients (F11, F12, Gp, Gq, F21, F22, Hp, Hq)
_F11, _F12, _GP, _GQ, _F21, _F22, _HP, _HQ = range(8)


def exact_supported(fpar: np.ndarray, ppar: np.ndarray, spar: np.ndarray) -> bool:
    """Return whether :func:`rollout_exact` covers a gripper's packed parameters.

    Parameters
    ----------
    fpar : ndarray, (8, F)
        Finger parameters (rows ``FINGER_*`` of :mod:`softtwin.model.params`).
    ppar : ndarray, (4, P)
        Pump parameters (rows ``PUMP_*``).
    spar : ndarray, (4,)
        Scalar parameters (entries ``SCALAR_*``).

    Returns
    -------
    bool
        True for linear fingers (k2 = k3 = 0) with a positive nominal natural frequency, pumps
        without leak and no recovery of the softening.
    """
    return bool(
        np.all(fpar[FINGER_K2] == 0.0)
        and np.all(fpar[FINGER_K3] == 0.0)
        and np.all(fpar[FINGER_WN_NOM] > 0.0)
        and np.all(ppar[PUMP_INV_TAU_LEAK] == 0.0)
        and spar[SCALAR_INV_TAU_REC] == 0.0
    )


@njit(cache=True)
def transition(c, k, d):  # pragma: no cover - numba
    """Phi(d) = expm([[0, 1], [-k, -c]] d) of a damped oscillator: (F11, F12, F21, F22).

    Parameters
    ----------
    c : float
        Damping coefficient 2 zeta wn, 1/s.
    k : float
        Stiffness coefficient wn^2, 1/s^2, > 0.
    d : float
        Duration, s, >= 0.

    Returns
    -------
    tuple of float
        The transition's entries, row by row.
    """
    sig = 0.5 * c
    disc = k - sig * sig
    e = math.exp(-sig * d)
    if disc > 0.0:
        w = math.sqrt(disc)
        cs = math.cos(w * d)
        sn = math.sin(w * d) / w
    elif disc < 0.0:
        w = math.sqrt(-disc)
        cs = math.cosh(w * d)
        sn = math.sinh(w * d) / w
    else:
        cs = 1.0
        sn = d
    return e * (cs + sig * sn), e * sn, -k * e * sn, e * (cs - sig * sn)


@njit(cache=True)
def _piece(th, om, d, p0, q, a0, c, k):  # pragma: no cover - numba
    """Exact (theta, omega) after d seconds of pressure p0 + q t."""
    if d <= 0.0:
        return th, om
    f11, f12, f21, f22 = transition(c, k, d)
    g = a0 / k
    y = th - g * p0 + g * c * q / k
    v = om - g * q
    return g * (p0 + q * d) - g * c * q / k + f11 * y + f12 * v, g * q + f21 * y + f22 * v


@njit(cache=True, inline="always")
def _step_coefficients(c, k, a0, d):  # pragma: no cover - numba
    """A whole step's coefficients (module docstring), in the columns' order _F11 .. _HQ."""
    f11, f12, f21, f22 = transition(c, k, d)
    g = a0 / k
    gc = g * c / k
    return (
        f11,
        f12,
        g * (1.0 - f11),
        g * d - gc + f11 * gc - f12 * g,
        f21,
        f22,
        -f21 * g,
        g + f21 * gc - f22 * g,
    )


@njit(cache=True)
def _coefficients(c, k, a0, d, out):  # pragma: no cover - numba
    """A whole step's coefficients (module docstring) into ``out`` (8,)."""
    cf = _step_coefficients(c, k, a0, d)
    for r in range(8):
        out[r] = cf[r]


@njit(cache=True, inline="always")
def _pump_motion(w, g, ph, p0, stroke, b, max_pressure, dt):  # pragma: no cover - numba
    """One pump over an output step of ``dt`` s from travel ``ph`` and pressure ``p0``, its
    motor commanded ``w`` towards the goal ``g``.

    Returns (aw, t, moving, sg, we, q, d1): the commanded speed |w|, how long the motor runs
    before the goal or the stroke's end stops it, whether it runs, the direction of the
    command, the speed it runs at (0 if it stands), the pressure's slope B we and how long the
    pressure ramps before a limit (0 or ``max_pressure``) stops it.
    """
    room = (min(g, stroke) - ph) if w > 0.0 else (ph - max(g, 0.0))
    aw = abs(w)
    t = min(max(room / aw, 0.0), dt) if aw > 0.0 else 0.0
    moving = t > 0.0
    sg = 1.0 if w > 0.0 else -1.0
    we = w if moving else 0.0
    q = b * we
    d1 = t
    if q > 0.0 and p0 + q * t > max_pressure:
        d1 = min(max((max_pressure - p0) / q, 0.0), t)
    elif q < 0.0 and p0 + q * t < 0.0:
        d1 = min(max(-p0 / q, 0.0), t)
    return aw, t, moving, sg, we, q, d1


@njit(cache=True, inline="always")
def _damping_stiffness(
    s, i, z_nom, sig_zeta, sig_wn, fpar, spar, xi, n_eff, soft_key, soft
):  # pragma: no cover - numba
    """(c, k) of sample ``s``'s finger ``i``: 2 zeta wn and soft wn^2, with its nominal damping
    ratio ``z_nom`` (loading or unloading) and the spreads of zeta and wn at its pump's speed;
    refreshes the softening cache ``soft`` where ``soft_key`` no longer matches ``n_eff``."""
    if soft_key[s, i] != n_eff[s, i]:
        soft[s, i] = 1.0 - spar[SCALAR_D_INF] * (1.0 - math.exp(-n_eff[s, i] / spar[SCALAR_N_C]))
        soft_key[s, i] = n_eff[s, i]
    c_i = fpar[FINGER_SPREAD_SCALE, i]
    wn0 = fpar[FINGER_WN_NOM, i]
    zeta = max(z_nom + sig_zeta * c_i * xi[s, i, XI_ZETA], ZETA_FLOOR_FRACTION * z_nom)
    wn = max(wn0 + sig_wn * c_i * xi[s, i, XI_WN], WN_FLOOR_FRACTION * wn0)
    return 2.0 * zeta * wn, soft[s, i] * wn * wn


@njit(cache=True)
def _sigma(v, tab_v, tab_s):  # pragma: no cover - numba
    """Spread at speed v from the table (softtwin.model.uncertainty.sigma_at)."""
    n = tab_v.shape[0]
    if n < 2:
        return tab_s[0]
    if v < tab_v[0]:
        slope = (tab_s[1] - tab_s[0]) / (tab_v[1] - tab_v[0])
        return max(tab_s[0] + slope * (v - tab_v[0]), 0.0)
    if v >= tab_v[n - 1]:
        return tab_s[n - 1]
    m = 0
    while v >= tab_v[m + 1]:
        m += 1
    if v == tab_v[m]:
        return tab_s[m]
    return (tab_s[m + 1] - tab_s[m]) / (tab_v[m + 1] - tab_v[m]) * (v - tab_v[m]) + tab_s[m]


@njit(cache=True)
def _rollout_scalar(
    s_lo,
    s_hi,
    pump_of,
    fpar,
    ppar,
    table,
    spar,
    xi,
    theta,
    omega,
    phi,
    pressure,
    direction,
    v_last,
    cycles,
    n_eff,
    armed,
    w_cmd,
    goal,
    dt,
    substeps,
    record,
    theta_out,
    p_out,
    w_out,
    max_spread,
    soft_key,
    soft,
):  # pragma: no cover - numba
    """:func:`rollout_exact` one sample at a time, each with its own pump (any command)."""
    wn_nom, zeta_load, zeta_unload = (
        fpar[FINGER_WN_NOM],
        fpar[FINGER_ZETA_LOAD],
        fpar[FINGER_ZETA_UNLOAD],
    )
    gain, theta_max = fpar[FINGER_GAIN], fpar[FINGER_THETA_MAX]
    B, max_pressure, stroke = ppar[PUMP_B], ppar[PUMP_MAX_PRESSURE], ppar[PUMP_STROKE]
    tab_v, tab_sz, tab_sw = table[TABLE_SPEED], table[TABLE_SIGMA_ZETA], table[TABLE_SIGMA_WN]
    thr = spar[SCALAR_CYCLE_THRESHOLD]
    thr_lo = 0.5 * thr
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    n_t = w_cmd.shape[2]
    stride = 1 if w_cmd.shape[0] > 1 else 0
    track_spread = max_spread.shape[0] > 0
    coef = np.empty((n_f, 8))
    cd = np.empty(n_f)
    ks = np.empty(n_f)
    a0 = np.empty(n_f)
    for i in range(n_f):
        a0[i] = wn_nom[i] * wn_nom[i] * gain[i]
    # per pump over a step: start pressure, ramp slope, ramp length, parameters changed
    p_st = np.empty(n_p)
    slope = np.empty(n_p)
    ramp = np.empty(n_p)
    whole = np.empty(n_p, dtype=np.bool_)
    changed = np.empty(n_p, dtype=np.bool_)
    dirty = np.empty(n_f, dtype=np.bool_)
    for s in range(s_lo, s_hi):
        for i in range(n_f):
            dirty[i] = True
        for k in range(n_t):
            if track_spread:
                lo = theta[s, 0]
                hi = lo
                for i in range(1, n_f):
                    lo = min(lo, theta[s, i])
                    hi = max(hi, theta[s, i])
                max_spread[s] = max(max_spread[s], hi - lo)
            if record:
                for i in range(n_f):
                    theta_out[s, i, k] = theta[s, i]
                for j in range(n_p):
                    p_out[s, j, k] = pressure[s, j]
            # ---- pumps: motion, parameters' inputs, the pressure's ramp and where it ends
            for j in range(n_p):
                ph = phi[s, j]
                p0 = pressure[s, j]
                aw, t, moving, sg, we, q, d1 = _pump_motion(
                    w_cmd[s * stride, j, k],
                    goal[s * stride, j, k],
                    ph,
                    p0,
                    stroke[j],
                    B[j],
                    max_pressure[j],
                    dt,
                )
                changed[j] = moving and (v_last[s, j] != aw or direction[s, j] != sg)
                if moving:
                    v_last[s, j] = aw
                    direction[s, j] = np.int8(sg)
                p_st[j] = p0
                slope[j] = q if d1 > 0.0 else 0.0
                ramp[j] = d1
                whole[j] = d1 == dt or d1 == 0.0
                pressure[s, j] = min(max(p0 + q * d1, 0.0), max_pressure[j])
                if record:
                    w_out[s, j, k] = we * t / dt
                phi[s, j] = ph + we * t
            # ---- parameters of fingers whose pump changed speed or direction, or which
            # completed a cycle
            for i in range(n_f):
                j = pump_of[i]
                if not (dirty[i] or changed[j]):
                    continue
                v = v_last[s, j]
                cd[i], ks[i] = _damping_stiffness(
                    s,
                    i,
                    zeta_load[i] if direction[s, j] > 0 else zeta_unload[i],
                    _sigma(v, tab_v, tab_sz),
                    _sigma(v, tab_v, tab_sw),
                    fpar,
                    spar,
                    xi,
                    n_eff,
                    soft_key,
                    soft,
                )
                _coefficients(cd[i], ks[i], a0[i], dt, coef[i])
                dirty[i] = False
            # ---- fingers: one exact step, or two pieces split where the ramp ends
            for i in range(n_f):
                j = pump_of[i]
                th = theta[s, i]
                om = omega[s, i]
                if whole[j]:
                    p0 = p_st[j]
                    q = slope[j]
                    th, om = (
                        coef[i, _F11] * th
                        + coef[i, _F12] * om
                        + coef[i, _GP] * p0
                        + coef[i, _GQ] * q,
                        coef[i, _F21] * th
                        + coef[i, _F22] * om
                        + coef[i, _HP] * p0
                        + coef[i, _HQ] * q,
                    )
                else:
                    d1 = ramp[j]
                    p0 = p_st[j]
                    q = slope[j]
                    th, om = _piece(th, om, d1, p0, q, a0[i], cd[i], ks[i])
                    th, om = _piece(th, om, dt - d1, p0 + q * d1, 0.0, a0[i], cd[i], ks[i])
                # hard stops and cycle counting at the end of the step
                tmax = theta_max[i]
                if th <= 0.0:
                    om = max(om, 0.0)
                    th = 0.0
                elif th >= tmax:
                    om = min(om, 0.0)
                    th = tmax
                theta[s, i] = th
                omega[s, i] = om
                ar = armed[s, i]
                if ar == 1 and th < thr_lo:
                    armed[s, i] = 0
                    cycles[s, i] += 1
                    n_eff[s, i] += 1.0
                    dirty[i] = True
                elif ar == 0 and th > thr:
                    armed[s, i] = 1


#: Samples advanced together in the shared-pump path (the unit of vectorisation).
ZOH_BLOCK = 128


@njit(cache=True)
def _pump_track(s, ppar, table, phi, pressure, direction, v_last, w_cmd, goal, dt, out):
    """The pump of sample ``s`` under a command shared by every sample, step by step.

    ``out`` (9, P, T) gets, per pump and step: the pressure at the step's start, the slope of
    its ramp, the ramp's length, 1 where the ramp lasts the whole step or not at all, 1 where
    the speed or direction changed, the spreads of zeta and wn and the direction after the
    pump's update, and the motor's mean speed over the step. The state of sample ``s`` is
    advanced (the caller copies it to the others)."""  # pragma: no cover - numba
    B, max_pressure, stroke = ppar[PUMP_B], ppar[PUMP_MAX_PRESSURE], ppar[PUMP_STROKE]
    tab_v, tab_sz, tab_sw = table[TABLE_SPEED], table[TABLE_SIGMA_ZETA], table[TABLE_SIGMA_WN]
    for j in range(phi.shape[1]):
        ph = phi[s, j]
        p0 = pressure[s, j]
        vl = v_last[s, j]
        di = direction[s, j]
        for k in range(w_cmd.shape[2]):
            aw, t, moving, sg, we, q, d1 = _pump_motion(
                w_cmd[0, j, k], goal[0, j, k], ph, p0, stroke[j], B[j], max_pressure[j], dt
            )
            changed = moving and (vl != aw or di != sg)
            if moving:
                vl = aw
                di = np.int8(sg)
            out[0, j, k] = p0
            out[1, j, k] = q if d1 > 0.0 else 0.0
            out[2, j, k] = d1
            out[3, j, k] = 1.0 if (d1 == dt or d1 == 0.0) else 0.0
            out[4, j, k] = 1.0 if changed else 0.0
            out[5, j, k] = _sigma(vl, tab_v, tab_sz)
            out[6, j, k] = _sigma(vl, tab_v, tab_sw)
            out[7, j, k] = 1.0 if di > 0 else -1.0
            out[8, j, k] = we * t / dt
            p0 = min(max(p0 + q * d1, 0.0), max_pressure[j])
            ph = ph + we * t
        phi[s, j] = ph
        pressure[s, j] = p0
        v_last[s, j] = vl
        direction[s, j] = di


@njit(cache=True)
def _finish(th, om, ar, tmax, thr, thr_lo):  # pragma: no cover - numba
    """Hard stops and cycle counting at a step's end: (theta, omega, armed, completed)."""
    om = max(om, 0.0) if th <= 0.0 else (min(om, 0.0) if th >= tmax else om)
    th = min(max(th, 0.0), tmax)
    done = 1.0 if (ar == 1.0 and th < thr_lo) else 0.0
    ar = 1.0 if (ar == 0.0 and th > thr) else ar - done
    return th, om, ar, done


@njit(cache=True)
def _finger_params(s, i, trk_k, j, fpar, spar, xi, n_eff, soft_key, soft, a0, coef, dt, b):
    """Sample ``s``'s finger ``i`` coefficients for a step (``trk_k`` the pump's track at that
    step, column ``b`` of ``coef`` (8, F, ZOH_BLOCK)); returns (c, k)."""  # pragma: no cover
    z_nom = fpar[FINGER_ZETA_LOAD, i] if trk_k[7, j] > 0.0 else fpar[FINGER_ZETA_UNLOAD, i]
    cd, ks = _damping_stiffness(
        s, i, z_nom, trk_k[5, j], trk_k[6, j], fpar, spar, xi, n_eff, soft_key, soft
    )
    cf = _step_coefficients(cd, ks, a0, dt)
    for r in range(8):
        coef[r, i, b] = cf[r]
    return cd, ks


@njit(cache=True)
def _rollout_shared(
    s_lo,
    s_hi,
    pump_of,
    fpar,
    ppar,
    table,
    spar,
    xi,
    theta,
    omega,
    phi,
    pressure,
    direction,
    v_last,
    cycles,
    n_eff,
    armed,
    w_cmd,
    goal,
    dt,
    record,
    theta_out,
    p_out,
    w_out,
    max_spread,
    soft_key,
    soft,
):  # pragma: no cover - numba
    """:func:`rollout_exact` for samples whose pumps start equal under one shared command:
    the pump is computed once, the fingers of :data:`ZOH_BLOCK` samples at a time in loops
    over the samples that LLVM vectorises."""
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    n_t = w_cmd.shape[2]
    theta_max = fpar[FINGER_THETA_MAX]
    thr = spar[SCALAR_CYCLE_THRESHOLD]
    thr_lo = 0.5 * thr
    trk = np.empty((n_t, 9, n_p))
    tmp = np.empty((9, n_p, n_t))
    _pump_track(s_lo, ppar, table, phi, pressure, direction, v_last, w_cmd, goal, dt, tmp)
    for k in range(n_t):
        for r in range(9):
            for j in range(n_p):
                trk[k, r, j] = tmp[r, j, k]
    for s in range(s_lo + 1, s_hi):
        for j in range(n_p):
            phi[s, j] = phi[s_lo, j]
            pressure[s, j] = pressure[s_lo, j]
            v_last[s, j] = v_last[s_lo, j]
            direction[s, j] = direction[s_lo, j]
    if record:
        for s in range(s_lo, s_hi):
            for j in range(n_p):
                for k in range(n_t):
                    p_out[s, j, k] = tmp[0, j, k]
                    w_out[s, j, k] = tmp[8, j, k]
    track_spread = max_spread.shape[0] > 0
    a0 = np.empty(n_f)
    for i in range(n_f):
        a0[i] = fpar[FINGER_WN_NOM, i] * fpar[FINGER_WN_NOM, i] * fpar[FINGER_GAIN, i]
    coef = np.empty((8, n_f, ZOH_BLOCK))
    cds = np.empty((n_f, ZOH_BLOCK))
    kss = np.empty((n_f, ZOH_BLOCK))
    TH = np.empty((n_f, ZOH_BLOCK))
    OM = np.empty((n_f, ZOH_BLOCK))
    AR = np.empty((n_f, ZOH_BLOCK))
    DN = np.empty((n_f, ZOH_BLOCK))
    LO = np.empty(ZOH_BLOCK)
    HI = np.empty(ZOH_BLOCK)
    for s0 in range(s_lo, s_hi, ZOH_BLOCK):
        nb = min(ZOH_BLOCK, s_hi - s0)
        # the block's own rows, indexed from 0 (no negative-index handling in the loops)
        spread_b = max_spread[s0 : s0 + nb] if track_spread else max_spread
        for i in range(n_f):
            for b in range(nb):
                TH[i, b] = theta[s0 + b, i]
                OM[i, b] = omega[s0 + b, i]
                AR[i, b] = armed[s0 + b, i]
        dirty = True
        for k in range(n_t):
            tk = trk[k]
            if track_spread:
                for b in range(nb):
                    LO[b] = TH[0, b]
                    HI[b] = TH[0, b]
                for i in range(1, n_f):
                    for b in range(nb):
                        LO[b] = min(LO[b], TH[i, b])
                        HI[b] = max(HI[b], TH[i, b])
                for b in range(nb):
                    sp = HI[b] - LO[b]
                    ms = spread_b[b]
                    spread_b[b] = sp if sp > ms else ms
            if record:
                for b in range(nb):
                    for i in range(n_f):
                        theta_out[s0 + b, i, k] = TH[i, b]
            for j in range(n_p):
                dirty = dirty or tk[4, j] == 1.0
            if dirty:
                for i in range(n_f):
                    j = pump_of[i]
                    for b in range(nb):
                        cds[i, b], kss[i, b] = _finger_params(
                            s0 + b,
                            i,
                            tk,
                            j,
                            fpar,
                            spar,
                            xi,
                            n_eff,
                            soft_key,
                            soft,
                            a0[i],
                            coef,
                            dt,
                            b,
                        )
                dirty = False
            for i in range(n_f):
                j = pump_of[i]
                p0 = tk[0, j]
                q = tk[1, j]
                tmax = theta_max[i]
                n_done = 0
                if tk[3, j] == 1.0:
                    c0, c1, c2, c3 = coef[_F11, i], coef[_F12, i], coef[_GP, i], coef[_GQ, i]
                    c4, c5, c6, c7 = coef[_F21, i], coef[_F22, i], coef[_HP, i], coef[_HQ, i]
                    for b in range(nb):
                        th0 = TH[i, b]
                        om0 = OM[i, b]
                        th, om, ar, dn = _finish(
                            c0[b] * th0 + c1[b] * om0 + c2[b] * p0 + c3[b] * q,
                            c4[b] * th0 + c5[b] * om0 + c6[b] * p0 + c7[b] * q,
                            AR[i, b],
                            tmax,
                            thr,
                            thr_lo,
                        )
                        TH[i, b], OM[i, b], AR[i, b], DN[i, b] = th, om, ar, dn
                        n_done += 1 if dn > 0.0 else 0
                else:
                    d1 = tk[2, j]
                    for b in range(nb):
                        th, om = _piece(TH[i, b], OM[i, b], d1, p0, q, a0[i], cds[i, b], kss[i, b])
                        th, om = _piece(
                            th, om, dt - d1, p0 + q * d1, 0.0, a0[i], cds[i, b], kss[i, b]
                        )
                        th, om, ar, dn = _finish(th, om, AR[i, b], tmax, thr, thr_lo)
                        TH[i, b], OM[i, b], AR[i, b], DN[i, b] = th, om, ar, dn
                        n_done += 1 if dn > 0.0 else 0
                if n_done > 0:
                    for b in range(nb):
                        if DN[i, b] > 0.0:
                            s = s0 + b
                            cycles[s, i] += 1
                            n_eff[s, i] += 1.0
                            if k + 1 < n_t:  # the next step's coefficients, softer
                                cds[i, b], kss[i, b] = _finger_params(
                                    s,
                                    i,
                                    trk[k + 1],
                                    j,
                                    fpar,
                                    spar,
                                    xi,
                                    n_eff,
                                    soft_key,
                                    soft,
                                    a0[i],
                                    coef,
                                    dt,
                                    b,
                                )
        for i in range(n_f):
            for b in range(nb):
                theta[s0 + b, i] = TH[i, b]
                omega[s0 + b, i] = OM[i, b]
                armed[s0 + b, i] = np.int8(AR[i, b])


@njit(cache=True, nogil=True)
def rollout_exact(
    s_lo,
    s_hi,
    pump_of,
    fpar,
    ppar,
    table,
    spar,
    xi,
    theta,
    omega,
    phi,
    pressure,
    direction,
    v_last,
    cycles,
    n_eff,
    armed,
    w_cmd,
    goal,
    dt,
    substeps,
    record,
    theta_out,
    p_out,
    w_out,
    max_spread,
    soft_key,
    soft,
):  # pragma: no cover - numba
    """Advance samples ``s_lo`` .. ``s_hi - 1`` by ``w_cmd.shape[2]`` exact steps, in place.

    The arguments after the range are those of :func:`softtwin.engine.kernel.rollout_kernel`
    (:class:`softtwin.engine.rollout.KernelArgs`), for a gripper that :func:`exact_supported`
    accepts; ``substeps`` is not used (the steps are exact). One command for every sample
    (``w_cmd`` of leading size 1) and equal pump states, as in a Monte Carlo: the pump is
    computed once and the fingers of :data:`ZOH_BLOCK` samples advance together; otherwise one
    sample at a time. The GIL is released: disjoint sample ranges may run on several threads.
    """
    if s_hi <= s_lo:
        return
    shared = w_cmd.shape[0] == 1
    if shared:
        for s in range(s_lo + 1, s_hi):
            for j in range(phi.shape[1]):
                if (
                    phi[s, j] != phi[s_lo, j]
                    or pressure[s, j] != pressure[s_lo, j]
                    or direction[s, j] != direction[s_lo, j]
                    or v_last[s, j] != v_last[s_lo, j]
                ):
                    shared = False
    if shared:
        _rollout_shared(
            s_lo,
            s_hi,
            pump_of,
            fpar,
            ppar,
            table,
            spar,
            xi,
            theta,
            omega,
            phi,
            pressure,
            direction,
            v_last,
            cycles,
            n_eff,
            armed,
            w_cmd,
            goal,
            dt,
            record,
            theta_out,
            p_out,
            w_out,
            max_spread,
            soft_key,
            soft,
        )
    else:
        _rollout_scalar(
            s_lo,
            s_hi,
            pump_of,
            fpar,
            ppar,
            table,
            spar,
            xi,
            theta,
            omega,
            phi,
            pressure,
            direction,
            v_last,
            cycles,
            n_eff,
            armed,
            w_cmd,
            goal,
            dt,
            substeps,
            record,
            theta_out,
            p_out,
            w_out,
            max_spread,
            soft_key,
            soft,
        )
