"""The one numerical kernel of the twin (numba), batch-first over samples.

Every face of the twin (``simulate``, ``monte_carlo``, the environments) advances its state with
:func:`rollout_kernel`. :mod:`.reference` holds a plain numpy implementation of the same
algorithm that the tests compare against.

Algorithm, per sample, per output step of length ``dt`` split into ``substeps`` of length h:

1. Each pump's motor runs at the commanded speed w until its travel reaches the step's goal
   (or a stroke end), then stops: inside a substep it moves for tau in [0, h]. The motor speed
   is held constant over each output step (zero-order hold).
2. Moving, the pump sets the direction (w > 0 loading, w < 0 unloading; the last direction holds
   while the motor stands) and the motion speed v = |w| used by the uncertainty table.
3. Pressure follows dp/dt = B w - p / tau_leak exactly (closed form), clipped to
   [0, max_pressure].
4. Each finger integrates theta'' = wn_nom^2 G p - 2 zeta wn theta' - s wn^2 f(theta) with
   classical RK4 on [0, tau] and on [tau, h], the pressure entering at each stage in closed form.
5. Hard stops clamp theta to [0, theta_max] and zero the velocity into the stop.
6. Cycle counting: a finger arms above ``cycle_threshold`` and completes a cycle when it falls
   back below half of it; the softening factor s is updated from the effective count. With
   recovery on, the effective count decays at rest (pump idle, finger below half the threshold).

All config values are arguments, never compile-time constants, so no config recompiles.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

__all__ = ["rollout_kernel", "ZETA_FLOOR_FRACTION", "WN_FLOOR_FRACTION"]

from ..model.params import WN_FLOOR_FRACTION, ZETA_FLOOR_FRACTION


@njit(cache=True, inline="always")
def _sigma(v, tab_v, tab_s):
    k = tab_v.shape[0]
    if v < tab_v[0]:
        if k < 2:
            return tab_s[0]
        slope = (tab_s[1] - tab_s[0]) / (tab_v[1] - tab_v[0])
        return max(tab_s[0] + slope * (v - tab_v[0]), 0.0)
    if v >= tab_v[k - 1]:
        return tab_s[k - 1]
    for m in range(k - 1):
        if v < tab_v[m + 1]:
            frac = (v - tab_v[m]) / (tab_v[m + 1] - tab_v[m])
            return tab_s[m] + frac * (tab_s[m + 1] - tab_s[m])
    return tab_s[k - 1]


@njit(cache=True, inline="always")
def _pressure(p0, w, b, inv_tau, pmax, t):
    if inv_tau == 0.0:
        p = p0 + b * w * t
    else:
        p_inf = b * w / inv_tau
        p = p_inf + (p0 - p_inf) * math.exp(-t * inv_tau)
    return min(max(p, 0.0), pmax)


@njit(cache=True, inline="always")
def _acc(th, om, pf, a0, c_damp, k_stiff, k2, k3):
    return a0 * pf - c_damp * om - k_stiff * th * (1.0 + k2 * th + k3 * th * th)


@njit(cache=True, inline="always")
def _rk4(th, om, u, p0, w, b, inv_tau, pmax, a0, c_damp, k_stiff, k2, k3):
    if u <= 0.0:
        return th, om
    pm = _pressure(p0, w, b, inv_tau, pmax, 0.5 * u)
    p1 = _pressure(p0, w, b, inv_tau, pmax, u)
    hu = 0.5 * u
    k1t = om
    k1o = _acc(th, om, p0, a0, c_damp, k_stiff, k2, k3)
    k2t = om + hu * k1o
    k2o = _acc(th + hu * k1t, om + hu * k1o, pm, a0, c_damp, k_stiff, k2, k3)
    k3t = om + hu * k2o
    k3o = _acc(th + hu * k2t, om + hu * k2o, pm, a0, c_damp, k_stiff, k2, k3)
    k4t = om + u * k3o
    k4o = _acc(th + u * k3t, om + u * k3o, p1, a0, c_damp, k_stiff, k2, k3)
    th_new = th + u / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    om_new = om + u / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    return th_new, om_new


@njit(cache=True, parallel=True)
def rollout_kernel(
    pump_of, wn_nom, zeta_load, zeta_unload, gain, theta_max, k2, k3, spread_scale,
    B, max_pressure, stroke, inv_tau_leak,
    tab_v, tab_sz, tab_sw,
    d_inf, n_c, inv_tau_rec, cycle_threshold,
    xi,
    theta, omega, phi, pressure, direction, v_last, cycles, n_eff, armed,
    w_cmd, goal, dt, substeps,
    record, theta_out, p_out, w_out, max_spread,
):  # fmt: skip
    """Advance every sample by ``w_cmd.shape[2]`` output steps, in place.

    Shapes: S samples, F fingers, P pumps, T steps. ``xi`` (S, F, 2); finger state ``theta``,
    ``omega``, ``n_eff`` (S, F) float64, ``cycles`` (S, F) int64, ``armed`` (S, F) int8; pump
    state ``phi``, ``pressure``, ``v_last`` (S, P) float64, ``direction`` (S, P) int8 (+1 load,
    -1 unload). Inputs ``w_cmd`` and ``goal`` are (1 or S, P, T): motor speed (rad/s) and travel
    goal (rad) per step. With ``record``, ``theta_out`` (S, F, T) and ``p_out`` (S, P, T) get the
    state at the start of each step and ``w_out`` (S, P, T) the mean motor speed over it;
    otherwise they may be empty. ``max_spread`` (S,) is raised to the largest finger spread
    (max minus min angle) seen at the start of each step.
    """
    n_s = theta.shape[0]
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    n_t = w_cmd.shape[2]
    stride = 1 if w_cmd.shape[0] > 1 else 0
    h = dt / substeps
    thr_lo = 0.5 * cycle_threshold
    for s in prange(n_s):
        si = s * stride
        soft = np.empty(n_f)
        for i in range(n_f):
            soft[i] = 1.0 - d_inf * (1.0 - math.exp(-n_eff[s, i] / n_c))
        tau = np.empty(n_p)
        sz = np.empty(n_p)
        sw = np.empty(n_p)
        for k in range(n_t):
            lo = 1e300
            hi = -1e300
            for i in range(n_f):
                th = theta[s, i]
                lo = min(lo, th)
                hi = max(hi, th)
            if hi - lo > max_spread[s]:
                max_spread[s] = hi - lo
            if record:
                for i in range(n_f):
                    theta_out[s, i, k] = theta[s, i]
                for j in range(n_p):
                    p_out[s, j, k] = pressure[s, j]
            phi_start = np.empty(n_p)
            for j in range(n_p):
                phi_start[j] = phi[s, j]
            for _sub in range(substeps):
                for j in range(n_p):
                    w = w_cmd[si, j, k]
                    if w > 0.0:
                        room = min(goal[si, j, k], stroke[j]) - phi[s, j]
                        tau[j] = min(max(room / w, 0.0), h)
                    elif w < 0.0:
                        room = phi[s, j] - max(goal[si, j, k], 0.0)
                        tau[j] = min(max(room / -w, 0.0), h)
                    else:
                        tau[j] = 0.0
                    if tau[j] > 0.0:
                        v_last[s, j] = abs(w)
                        direction[s, j] = 1 if w > 0.0 else -1
                    sz[j] = _sigma(v_last[s, j], tab_v, tab_sz)
                    sw[j] = _sigma(v_last[s, j], tab_v, tab_sw)
                for i in range(n_f):
                    j = pump_of[i]
                    w = w_cmd[si, j, k] if tau[j] > 0.0 else 0.0
                    c = spread_scale[i]
                    z_nom = zeta_load[i] if direction[s, j] > 0 else zeta_unload[i]
                    zeta = max(z_nom + sz[j] * c * xi[s, i, 0], ZETA_FLOOR_FRACTION * z_nom)
                    wn = max(wn_nom[i] + sw[j] * c * xi[s, i, 1], WN_FLOOR_FRACTION * wn_nom[i])
                    a0 = wn_nom[i] * wn_nom[i] * gain[i]
                    c_damp = 2.0 * zeta * wn
                    k_stiff = soft[i] * wn * wn
                    p0 = pressure[s, j]
                    th, om = _rk4(
                        theta[s, i], omega[s, i], tau[j], p0, w, B[j], inv_tau_leak[j],
                        max_pressure[j], a0, c_damp, k_stiff, k2[i], k3[i],
                    )  # fmt: skip
                    p_mid = _pressure(p0, w, B[j], inv_tau_leak[j], max_pressure[j], tau[j])
                    th, om = _rk4(
                        th, om, h - tau[j], p_mid, 0.0, B[j], inv_tau_leak[j],
                        max_pressure[j], a0, c_damp, k_stiff, k2[i], k3[i],
                    )  # fmt: skip
                    if th <= 0.0:
                        th = 0.0
                        om = max(om, 0.0)
                    elif th >= theta_max[i]:
                        th = theta_max[i]
                        om = min(om, 0.0)
                    theta[s, i] = th
                    omega[s, i] = om
                    changed = False
                    if armed[s, i] == 0 and th > cycle_threshold:
                        armed[s, i] = 1
                    elif armed[s, i] == 1 and th < thr_lo:
                        armed[s, i] = 0
                        cycles[s, i] += 1
                        n_eff[s, i] += 1.0
                        changed = True
                    if inv_tau_rec > 0.0 and tau[j] == 0.0 and th < thr_lo and n_eff[s, i] > 0:
                        n_eff[s, i] *= math.exp(-h * inv_tau_rec)
                        changed = True
                    if changed:
                        soft[i] = 1.0 - d_inf * (1.0 - math.exp(-n_eff[s, i] / n_c))
                for j in range(n_p):
                    w = w_cmd[si, j, k] if tau[j] > 0.0 else 0.0
                    p0 = pressure[s, j]
                    p_mid = _pressure(p0, w, B[j], inv_tau_leak[j], max_pressure[j], tau[j])
                    pressure[s, j] = _pressure(
                        p_mid, 0.0, B[j], inv_tau_leak[j], max_pressure[j], h - tau[j]
                    )
                    phi[s, j] = phi[s, j] + w * tau[j]
            if record:
                for j in range(n_p):
                    w_out[s, j, k] = (phi[s, j] - phi_start[j]) / dt
