"""Plain numpy implementation of :func:`softtwin.engine.kernel.rollout_kernel`.

Same arguments (the parameters packed the same way), same algorithm, vectorised over samples
instead of compiled. It is slow and
exists so the tests can check the compiled kernel against code that is easy to read; see the
kernel's module docstring for the algorithm.
"""

from __future__ import annotations

import numpy as np

from ..model.params import WN_FLOOR_FRACTION, ZETA_FLOOR_FRACTION
from ..model.softening import softening_factor
from ..model.uncertainty import sigma_at

__all__ = ["rollout_reference"]


def _pressure(p0, w, b, inv_tau, pmax, t):
    if inv_tau == 0.0:
        p = p0 + b * w * t
    else:
        p_inf = b * w / inv_tau
        p = p_inf + (p0 - p_inf) * np.exp(-t * inv_tau)
    return np.clip(p, 0.0, pmax)


def _rk4(th, om, u, p0, w, b, inv_tau, pmax, a0, c_damp, k_stiff, k2, k3):
    def acc(t_, o_, pf):
        return a0 * pf - c_damp * o_ - k_stiff * t_ * (1.0 + k2 * t_ + k3 * t_ * t_)

    pm = _pressure(p0, w, b, inv_tau, pmax, 0.5 * u)
    p1 = _pressure(p0, w, b, inv_tau, pmax, u)
    hu = 0.5 * u
    k1t, k1o = om, acc(th, om, p0)
    k2t, k2o = om + hu * k1o, acc(th + hu * k1t, om + hu * k1o, pm)
    k3t, k3o = om + hu * k2o, acc(th + hu * k2t, om + hu * k2o, pm)
    k4t, k4o = om + u * k3o, acc(th + u * k3t, om + u * k3o, p1)
    th_new = th + u / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    om_new = om + u / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    return np.where(u > 0, th_new, th), np.where(u > 0, om_new, om)


def rollout_reference(
    pump_of, fpar, ppar, table, spar,
    xi,
    theta, omega, phi, pressure, direction, v_last, cycles, n_eff, armed,
    w_cmd, goal, dt, substeps,
    record, theta_out, p_out, w_out, max_spread, soft_key, soft,
):  # fmt: skip
    """Numpy twin of the compiled kernel; mutates the state and output arrays the same way.

    ``soft_key`` and ``soft`` (the kernel's softening cache) are not read: the softening factor
    is computed from ``n_eff``; on return they describe the final state, as the kernel leaves
    them.
    """
    wn_nom, zeta_load, zeta_unload, gain, theta_max, k2, k3, spread_scale = (
        fpar[0], fpar[1], fpar[2], fpar[3], fpar[4], fpar[5], fpar[6], fpar[7]
    )  # fmt: skip
    B, max_pressure, stroke, inv_tau_leak = ppar[0], ppar[1], ppar[2], ppar[3]
    tab_v, tab_sz, tab_sw = table[0], table[1], table[2]
    d_inf, n_c, inv_tau_rec, cycle_threshold = spar[0], spar[1], spar[2], spar[3]
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    h = dt / substeps
    thr_lo = 0.5 * cycle_threshold
    soft = softening_factor(n_eff, d_inf, n_c)
    for k in range(w_cmd.shape[2]):
        np.maximum(max_spread, theta.max(axis=1) - theta.min(axis=1), out=max_spread)
        if record:
            theta_out[:, :, k] = theta
            p_out[:, :, k] = pressure
        phi_start = phi.copy()
        w_all = np.broadcast_to(w_cmd[:, :, k], phi.shape)
        g_all = np.broadcast_to(goal[:, :, k], phi.shape)
        for _sub in range(substeps):
            with np.errstate(divide="ignore", invalid="ignore"):
                up = (np.minimum(g_all, stroke) - phi) / w_all
                down = (phi - np.maximum(g_all, 0.0)) / -w_all
            tau = np.where(w_all > 0, up, np.where(w_all < 0, down, 0.0))
            tau = np.clip(np.nan_to_num(tau, nan=0.0, posinf=h, neginf=0.0), 0.0, h)
            moving = tau > 0
            v_last[:] = np.where(moving, np.abs(w_all), v_last)
            direction[:] = np.where(moving, np.sign(w_all), direction).astype(np.int8)
            sz = sigma_at(v_last, tab_v, tab_sz)
            sw = sigma_at(v_last, tab_v, tab_sw)
            w_eff = np.where(moving, w_all, 0.0)
            for i in range(n_f):
                j = pump_of[i]
                c = spread_scale[i]
                z_nom = np.where(direction[:, j] > 0, zeta_load[i], zeta_unload[i])
                zeta = np.maximum(z_nom + sz[:, j] * c * xi[:, i, 0], ZETA_FLOOR_FRACTION * z_nom)
                wn = np.maximum(
                    wn_nom[i] + sw[:, j] * c * xi[:, i, 1], WN_FLOOR_FRACTION * wn_nom[i]
                )
                a0 = wn_nom[i] ** 2 * gain[i]
                args = (B[j], inv_tau_leak[j], max_pressure[j], a0, 2 * zeta * wn,
                        soft[:, i] * wn * wn, k2[i], k3[i])  # fmt: skip
                p0 = pressure[:, j]
                th, om = _rk4(theta[:, i], omega[:, i], tau[:, j], p0, w_eff[:, j], *args)
                p_mid = _pressure(p0, w_eff[:, j], B[j], inv_tau_leak[j], max_pressure[j],
                                  tau[:, j])  # fmt: skip
                th, om = _rk4(th, om, h - tau[:, j], p_mid, 0.0, *args)
                low, high = th <= 0.0, th >= theta_max[i]
                om = np.where(low, np.maximum(om, 0.0), np.where(high, np.minimum(om, 0.0), om))
                th = np.clip(th, 0.0, theta_max[i])
                theta[:, i], omega[:, i] = th, om
                arm = (armed[:, i] == 0) & (th > cycle_threshold)
                done = (armed[:, i] == 1) & (th < thr_lo)
                armed[:, i] = np.where(arm, 1, np.where(done, 0, armed[:, i]))
                cycles[:, i] += done
                n_eff[:, i] += done
                if inv_tau_rec > 0.0:
                    rest = (tau[:, j] == 0.0) & (th < thr_lo) & (n_eff[:, i] > 0)
                    n_eff[:, i] = np.where(rest, n_eff[:, i] * np.exp(-h * inv_tau_rec), n_eff[:, i])
                soft[:, i] = softening_factor(n_eff[:, i], d_inf, n_c)
            for j in range(n_p):
                p0 = pressure[:, j]
                p_mid = _pressure(p0, w_eff[:, j], B[j], inv_tau_leak[j], max_pressure[j],
                                  tau[:, j])  # fmt: skip
                pressure[:, j] = _pressure(p_mid, 0.0, B[j], inv_tau_leak[j], max_pressure[j],
                                           h - tau[:, j])  # fmt: skip
                phi[:, j] = phi[:, j] + w_eff[:, j] * tau[:, j]
        if record:
            w_out[:, :, k] = (phi - phi_start) / dt
    soft_key[:] = n_eff
    soft[:] = softening_factor(n_eff, d_inf, n_c)
