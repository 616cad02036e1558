"""Plain numpy implementation of :func:`softtwin.engine.kernel.rollout_kernel`.

Same arguments (the parameters packed the same way), same algorithm, vectorised over samples
instead of compiled. It is slow and
exists so the tests can check the compiled kernel against code that is easy to read; see the
kernel's module docstring for the algorithm.
"""

from __future__ import annotations

import numpy as np

from softtwin.contact.dynamics import (
    NEAR_ABS,
    contact_solve_np,
    contact_substeps_np,
    free_object_step_np,
    palm_contact_np,
    surface_gap_np,
)
from softtwin.contact.forces import finger_contact_np
from softtwin.model.params import WN_FLOOR_FRACTION, ZETA_FLOOR_FRACTION
from softtwin.model.softening import softening_factor
from softtwin.model.uncertainty import sigma_at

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
        return _acc(t_, o_, pf, a0, c_damp, k_stiff, k2, k3)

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


def _acc(th, om, pf, a0, c_damp, k_stiff, k2, k3):
    return a0 * pf - c_damp * om - k_stiff * th * (1.0 + k2 * th + k3 * th * th)


def _coefficients(z_nom, xi_z, xi_w, sz, sw, c, wn_nom, gain, soft):
    zeta = np.maximum(z_nom + sz * c * xi_z, ZETA_FLOOR_FRACTION * z_nom)
    wn = np.maximum(wn_nom + sw * c * xi_w, WN_FLOOR_FRACTION * wn_nom)
    return wn_nom**2 * gain, 2 * zeta * wn, soft * wn * wn


def _rk4_contact(
    th, om, u, p0, w, b, inv_tau, pmax, a0, c_damp, k_stiff, k2, k3, lay_i, inv_j, obj
):
    """:func:`_rk4` with the normal contact torque at every stage, the object held still.

    ``obj`` is (shape, ox, oy, ovx, ovy, radius, cos_a, sin_a, hx, hy, k, lam). Returns
    (theta, omega, impulse_x, impulse_y, work)."""

    def stage(t_, o_, pf):
        fn, ux, uy, jn, _jt, _d = finger_contact_np(*lay_i, t_, o_, *obj)
        q = -fn * jn
        return q, fn * ux, fn * uy, _acc(t_, o_, pf, a0, c_damp, k_stiff, k2, k3) + q * inv_j

    pm = _pressure(p0, w, b, inv_tau, pmax, 0.5 * u)
    p1 = _pressure(p0, w, b, inv_tau, pmax, u)
    hu = 0.5 * u
    q1, f1x, f1y, k1o = stage(th, om, p0)
    k1t = om
    k2t = om + hu * k1o
    q2, f2x, f2y, k2o = stage(th + hu * k1t, k2t, pm)
    k3t = om + hu * k2o
    q3, f3x, f3y, k3o = stage(th + hu * k2t, k3t, pm)
    k4t = om + u * k3o
    q4, f4x, f4y, k4o = stage(th + u * k3t, k4t, p1)
    g = u / 6.0
    run = u > 0.0
    th_new = np.where(run, th + g * (k1t + 2.0 * k2t + 2.0 * k3t + k4t), th)
    om_new = np.where(run, om + g * (k1o + 2.0 * k2o + 2.0 * k3o + k4o), om)
    ix = np.where(run, g * (f1x + 2.0 * f2x + 2.0 * f3x + f4x), 0.0)
    iy = np.where(run, g * (f1y + 2.0 * f2y + 2.0 * f3y + f4y), 0.0)
    work = np.where(run, g * (q1 * k1t + 2.0 * q2 * k2t + 2.0 * q3 * k3t + q4 * k4t), 0.0)
    return th_new, om_new, ix, iy, work


def _contact_near(theta, omega, obj, lay, obj_par, h):
    """:func:`softtwin.engine.kernel._contact_near` over samples: a bool per sample."""
    shape = int(obj_par[0])
    speed = np.sqrt(obj[:, 2] ** 2 + obj[:, 3] ** 2)
    reach = np.max(lay[:, 7] + lay[:, 8])
    margin = 2.0 * h * (speed + np.max(np.abs(omega), axis=1) * reach) + NEAR_ABS
    near = np.zeros(theta.shape[0], bool)
    if obj_par[14] > 0.0:
        _f, d, _r = palm_contact_np(
            obj[:, 1], obj[:, 3], shape, *obj_par[1:6], obj_par[15], 1.0, 0.0
        )
        near |= -d < margin
    for i in range(lay.shape[0]):
        r = lay[i]
        gap = surface_gap_np(
            r[0],
            r[1],
            r[2],
            r[3],
            r[4],
            r[5],
            r[7],
            r[8],
            theta[:, i],
            shape,
            obj[:, 0],
            obj[:, 1],
            *obj_par[1:6],
        )
        near |= gap < margin
    return near


def _contact_substep(
    rows,
    n_sub,
    h,
    vbz,
    w_eff,
    tau,
    coef,
    pump_of,
    theta_max,
    k2,
    k3,
    B,
    max_pressure,
    inv_tau_leak,
    theta,
    omega,
    pressure,
    lay,
    inv_j,
    obj_par,
    obj,
    cforce,
    cmax,
    cwork,
):
    """The samples ``rows`` (all with ``n_sub`` micro-steps) through one substep in contact."""
    n_f = theta.shape[1]
    shape = int(obj_par[0])
    radius, ca, sa, hx, hy = obj_par[1:6]
    inv_m, mass, kc, lam, mu, eps, grav, mu_s, palm, palm_y = obj_par[6:16]
    a0, fcd, fks = (c[rows] for c in coef)
    u = h / n_sub
    vb = vbz[rows]
    for m in range(n_sub):
        t0 = m * u
        o = obj[rows]
        ox, oy, ovx, ovy = o[:, 0], o[:, 1], o[:, 2], o[:, 3]
        th0 = theta[rows]
        om0 = omega[rows]
        res = [
            finger_contact_np(
                *lay[i],
                th0[:, i],
                om0[:, i],
                shape,
                ox,
                oy,
                ovx,
                ovy,
                radius,
                ca,
                sa,
                hx,
                hy,
                kc,
                lam,
            )
            for i in range(n_f)
        ]
        fn, ux, uy, jn, jt, dd = (np.stack([r[q] for r in res], axis=1) for q in range(6))
        cforce[rows] = fn
        cmax[rows] = np.maximum(cmax[rows], fn)
        fp = dp = rp = np.zeros(len(rows))
        if palm > 0.0:
            fp, dp, rp = palm_contact_np(oy, ovy, shape, radius, ca, sa, hx, hy, palm_y, kc, lam)
        px = np.zeros(len(rows))
        py = np.zeros(len(rows))
        th_star = np.empty_like(th0)
        om_star = np.empty_like(om0)
        body = (shape, ox, oy, ovx, ovy, radius, ca, sa, hx, hy, kc, lam)
        for i in range(n_f):
            j = pump_of[i]
            w = w_eff[rows, j]
            tj = tau[rows, j]
            p0 = pressure[rows, j]
            args = (B[j], inv_tau_leak[j], max_pressure[j])
            run_p = _pressure(p0, w, *args, np.minimum(t0, tj))
            p_st = np.where(t0 <= tj, run_p, _pressure(run_p, 0.0, *args, np.maximum(t0 - tj, 0.0)))
            t_run = np.clip(tj - t0, 0.0, u)
            th, om, ix, iy, w1 = _rk4_contact(
                th0[:, i],
                om0[:, i],
                t_run,
                p_st,
                w,
                *args,
                a0[:, i],
                fcd[:, i],
                fks[:, i],
                k2[i],
                k3[i],
                lay[i],
                inv_j[i],
                body,
            )
            px, py = px + ix, py + iy
            p_mid = _pressure(p_st, w, *args, t_run)
            th, om, ix, iy, w2 = _rk4_contact(
                th,
                om,
                u - t_run,
                p_mid,
                0.0,
                *args,
                a0[:, i],
                fcd[:, i],
                fks[:, i],
                k2[i],
                k3[i],
                lay[i],
                inv_j[i],
                body,
            )
            px, py = px + ix, py + iy
            for wseg in (w1, w2):
                cwork[rows, i, 0] -= np.minimum(wseg, 0.0)
                cwork[rows, i, 1] += np.maximum(wseg, 0.0)
            th_star[:, i], om_star[:, i] = th, om
        om_new, wk, vx, vy, vz, n_sup = contact_solve_np(
            u,
            vb,
            inv_j,
            om0,
            om_star,
            fn,
            ux,
            uy,
            jn,
            jt,
            dd,
            ovx,
            ovy,
            o[:, 4],
            o[:, 5],
            o[:, 7],
            px,
            py,
            fp,
            dp,
            rp,
            mass,
            inv_m,
            kc,
            lam,
            mu,
            eps,
            grav,
            mu_s,
        )
        cwork[rows, :, 0] -= np.minimum(wk, 0.0)
        cwork[rows, :, 1] += np.maximum(wk, 0.0)
        th = th_star + u * (om_new - om_star)
        low, high = th <= 0.0, th >= theta_max
        om = np.where(low, np.maximum(om_new, 0.0), np.where(high, np.minimum(om_new, 0.0), om_new))
        theta[rows] = np.clip(th, 0.0, theta_max)
        omega[rows] = om
        if inv_m > 0.0:
            z_new = o[:, 4] + u * vz
            landed = z_new < 0.0
            o[:, 0] = ox + u * vx
            o[:, 1] = oy + u * vy
            o[:, 2], o[:, 3] = vx, vy
            o[:, 4] = np.where(landed, 0.0, z_new)
            o[:, 5] = np.where(landed, 0.0, vz)
            o[:, 7] = n_sup
        o[:, 6] = o[:, 6] + u * vb
        obj[rows] = o


def rollout_reference(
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
    contact=False,
    lay=None,
    inv_j=None,
    obj_par=None,
    n_cap=1,
    obj=None,
    cforce=None,
    cmax=None,
    cwork=None,
    base_vz=None,
    obj_out=None,
    force_out=None,
):
    """Numpy twin of the compiled kernel; mutates the state and output arrays the same way.

    With ``contact`` True the arguments after it are those of
    :func:`softtwin.engine.kernel.rollout_kernel_contact`.

    ``soft_key`` and ``soft`` (the kernel's softening cache) are not read: the softening factor
    is computed from ``n_eff``; on return they describe the final state, as the kernel leaves
    them.
    """
    wn_nom, zeta_load, zeta_unload, gain, theta_max, k2, k3, spread_scale = (
        fpar[0],
        fpar[1],
        fpar[2],
        fpar[3],
        fpar[4],
        fpar[5],
        fpar[6],
        fpar[7],
    )
    B, max_pressure, stroke, inv_tau_leak = ppar[0], ppar[1], ppar[2], ppar[3]
    tab_v, tab_sz, tab_sw = table[0], table[1], table[2]
    d_inf, n_c, inv_tau_rec, cycle_threshold = spar[0], spar[1], spar[2], spar[3]
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    h = dt / substeps
    thr_lo = 0.5 * cycle_threshold
    soft = softening_factor(n_eff, d_inf, n_c)
    for k in range(w_cmd.shape[2]):
        if max_spread.shape[0]:  # empty: not tracked
            np.maximum(max_spread, theta.max(axis=1) - theta.min(axis=1), out=max_spread)
        if record:
            theta_out[:, :, k] = theta
            p_out[:, :, k] = pressure
            if contact:
                obj_out[:, :, k] = obj[:, [0, 1, 4, 6]]
                force_out[:, :, k] = cforce
        vbz = np.broadcast_to(base_vz[:, k], (theta.shape[0],)) if contact else None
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
            coef = []
            for i in range(n_f):
                j = pump_of[i]
                z_nom = np.where(direction[:, j] > 0, zeta_load[i], zeta_unload[i])
                coef.append(
                    _coefficients(
                        z_nom,
                        xi[:, i, 0],
                        xi[:, i, 1],
                        sz[:, j],
                        sw[:, j],
                        spread_scale[i],
                        wn_nom[i],
                        gain[i],
                        soft[:, i],
                    )
                )
            near = np.zeros(theta.shape[0], bool)
            if contact:  # samples near the object: fingers and object advance together first
                near = _contact_near(theta, omega, obj, lay, obj_par, h)
                rows = np.flatnonzero(near)
                if rows.size:
                    n_sub = contact_substeps_np(
                        cforce[rows].max(axis=1),
                        n_f,
                        obj_par[8],
                        obj_par[9],
                        obj_par[6],
                        inv_j.max(),
                        lay[:, 7].max(),
                        h,
                        n_cap,
                    )
                    full = [
                        np.stack([np.broadcast_to(c[q], near.shape) for c in coef], axis=1)
                        for q in range(3)
                    ]
                    for n in np.unique(n_sub):
                        _contact_substep(
                            rows[n_sub == n],
                            int(n),
                            h,
                            vbz,
                            w_eff,
                            tau,
                            full,
                            pump_of,
                            theta_max,
                            k2,
                            k3,
                            B,
                            max_pressure,
                            inv_tau_leak,
                            theta,
                            omega,
                            pressure,
                            lay,
                            inv_j,
                            obj_par,
                            obj,
                            cforce,
                            cmax,
                            cwork,
                        )
            for i in range(n_f):
                j = pump_of[i]
                a0, c_damp, k_stiff = coef[i]
                args = (B[j], inv_tau_leak[j], max_pressure[j], a0, c_damp, k_stiff, k2[i], k3[i])
                p0 = pressure[:, j]
                th, om = _rk4(theta[:, i], omega[:, i], tau[:, j], p0, w_eff[:, j], *args)
                p_mid = _pressure(
                    p0, w_eff[:, j], B[j], inv_tau_leak[j], max_pressure[j], tau[:, j]
                )
                th, om = _rk4(th, om, h - tau[:, j], p_mid, 0.0, *args)
                if contact:  # samples near the object have moved in contact already
                    th = np.where(near, theta[:, i], th)
                    om = np.where(near, omega[:, i], om)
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
                    n_eff[:, i] = np.where(
                        rest, n_eff[:, i] * np.exp(-h * inv_tau_rec), n_eff[:, i]
                    )
                soft[:, i] = softening_factor(n_eff[:, i], d_inf, n_c)
            if contact:
                free = ~near
                cforce[free] = 0.0
                o = obj[free]
                res = free_object_step_np(
                    *(o[:, q] for q in range(7)),
                    h,
                    vbz[free],
                    obj_par[7],
                    obj_par[6],
                    obj_par[12],
                    obj_par[13],
                    obj_par[11],
                )
                obj[free] = np.stack(res, axis=1)
            for j in range(n_p):
                p0 = pressure[:, j]
                p_mid = _pressure(
                    p0, w_eff[:, j], B[j], inv_tau_leak[j], max_pressure[j], tau[:, j]
                )
                pressure[:, j] = _pressure(
                    p_mid, 0.0, B[j], inv_tau_leak[j], max_pressure[j], h - tau[:, j]
                )
                phi[:, j] = phi[:, j] + w_eff[:, j] * tau[:, j]
        if record:
            w_out[:, :, k] = (phi - phi_start) / dt
    soft_key[:] = n_eff
    soft[:] = softening_factor(n_eff, d_inf, n_c)
