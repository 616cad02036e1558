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
from softtwin.contact.params import (
    LAY_BX,
    LAY_BY,
    LAY_DX,
    LAY_DY,
    LAY_LENGTH,
    LAY_NX,
    LAY_NY,
    LAY_RADIUS,
    OBJP_COS_A,
    OBJP_EPS,
    OBJP_GRAVITY,
    OBJP_HX,
    OBJP_HY,
    OBJP_INV_MASS,
    OBJP_K,
    OBJP_LAM,
    OBJP_MASS,
    OBJP_MU,
    OBJP_PALM,
    OBJP_PALM_Y,
    OBJP_RADIUS,
    OBJP_SHAPE,
    OBJP_SIN_A,
    OBJP_SUPPORT_MU,
)
from softtwin.contact.state import (
    OBJ_N_SUPPORT,
    OBJ_RECORDED,
    OBJ_VX,
    OBJ_VY,
    OBJ_VZ,
    OBJ_X,
    OBJ_Y,
    OBJ_Z,
    OBJ_ZB,
    WORK_GIVEN,
    WORK_TAKEN,
)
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
from softtwin.model.softening import softening_factor
from softtwin.model.uncertainty import XI_WN, XI_ZETA, sigma_at

__all__ = ["rollout_exact_reference", "rollout_reference"]


def _pressure(p0, w, b, inv_tau, pmax, t):
    if inv_tau == 0.0:
        p = p0 + b * w * t
    else:
        # expm1 keeps the no-leak limit exact as tau grows
        p = p0 - (b * w / inv_tau - p0) * np.expm1(-t * inv_tau)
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


def _motor_step(phi, w_all, g_all, stroke, h, v_last, direction):
    """The motors over ``h`` s from ``phi``, commanded ``w_all`` towards ``g_all``.

    Returns (tau, w_eff): how long each runs before its goal or the stroke's end stops it (s,
    in [0, h]) and the speed it runs at (0 where it stands); ``v_last`` and ``direction`` of
    the moving ones are updated in place.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        up = (np.minimum(g_all, stroke) - phi) / w_all
        down = (phi - np.maximum(g_all, 0.0)) / -w_all
    tau = np.where(w_all > 0, up, np.where(w_all < 0, down, 0.0))
    tau = np.clip(np.nan_to_num(tau, nan=0.0, posinf=h, neginf=0.0), 0.0, h)
    moving = tau > 0
    v_last[:] = np.where(moving, np.abs(w_all), v_last)
    direction[:] = np.where(moving, np.sign(w_all), direction).astype(np.int8)
    return tau, np.where(moving, w_all, 0.0)


def _stops(th, om, theta_max):
    """The hard stops at 0 and ``theta_max``: (theta, omega), no speed into a stop."""
    low, high = th <= 0.0, th >= theta_max
    om = np.where(low, np.maximum(om, 0.0), np.where(high, np.minimum(om, 0.0), om))
    return np.clip(th, 0.0, theta_max), om


def _count_cycles(th, i, armed, cycles, n_eff, threshold):
    """Finger ``i``'s cycle counting at angles ``th``, in place: armed above ``threshold``, a
    cycle completed (``cycles`` and ``n_eff`` + 1) when an armed finger falls below half of it."""
    arm = (armed[:, i] == 0) & (th > threshold)
    done = (armed[:, i] == 1) & (th < 0.5 * threshold)
    armed[:, i] = np.where(arm, 1, np.where(done, 0, armed[:, i]))
    cycles[:, i] += done
    n_eff[:, i] += done


def _coefficients(fpar, i, j, direction, xi, sz, sw, soft):
    """(a0, c, k) of finger ``i`` on pump ``j`` per sample: the input gain wn_nom^2 G, the
    damping 2 zeta wn and the stiffness soft wn^2, with the spreads ``sz``, ``sw`` (S, P) of
    zeta and wn at the pumps' speeds and the softening factors ``soft`` (S, F)."""
    load = direction[:, j] > 0
    z_nom = np.where(load, fpar[FINGER_ZETA_LOAD, i], fpar[FINGER_ZETA_UNLOAD, i])
    c = fpar[FINGER_SPREAD_SCALE, i]
    wn_nom = fpar[FINGER_WN_NOM, i]
    zeta = np.maximum(z_nom + sz[:, j] * c * xi[:, i, XI_ZETA], ZETA_FLOOR_FRACTION * z_nom)
    wn = np.maximum(wn_nom + sw[:, j] * c * xi[:, i, XI_WN], WN_FLOOR_FRACTION * wn_nom)
    return wn_nom**2 * fpar[FINGER_GAIN, i], 2 * zeta * wn, soft[:, i] * wn * wn


def _rk4_contact(
    th, om, u, p0, w, b, inv_tau, pmax, a0, c_damp, k_stiff, k2, k3, lay_i, inv_j, obj
):
    """:func:`_rk4` with the normal contact torque at every stage, the object held still.

    ``lay_i`` is the finger's layout row (:data:`softtwin.contact.params.LAYOUT_COLUMNS`, the
    leading parameters of ``finger_contact_np`` in order); ``obj`` is (shape, ox, oy, ovx,
    ovy, radius, cos_a, sin_a, hx, hy, k, lam). Returns (theta, omega, impulse_x, impulse_y,
    work)."""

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


def _body(obj_par):
    """The object's shape parameters: (radius, cos_a, sin_a, hx, hy)."""
    return (
        obj_par[OBJP_RADIUS],
        obj_par[OBJP_COS_A],
        obj_par[OBJP_SIN_A],
        obj_par[OBJP_HX],
        obj_par[OBJP_HY],
    )


def _contact_near(theta, omega, obj, lay, obj_par, h):
    """:func:`softtwin.engine.kernel._contact_near` over samples: a bool per sample."""
    shape = int(obj_par[OBJP_SHAPE])
    speed = np.sqrt(obj[:, OBJ_VX] ** 2 + obj[:, OBJ_VY] ** 2)
    reach = np.max(lay[:, LAY_LENGTH] + lay[:, LAY_RADIUS])
    margin = 2.0 * h * (speed + np.max(np.abs(omega), axis=1) * reach) + NEAR_ABS
    near = np.zeros(theta.shape[0], bool)
    body = _body(obj_par)
    if obj_par[OBJP_PALM] > 0.0:
        _f, d, _r = palm_contact_np(
            obj[:, OBJ_Y], obj[:, OBJ_VY], shape, *body, obj_par[OBJP_PALM_Y], 1.0, 0.0
        )
        near |= -d < margin
    for i in range(lay.shape[0]):
        r = lay[i]
        gap = surface_gap_np(
            r[LAY_BX],
            r[LAY_BY],
            r[LAY_DX],
            r[LAY_DY],
            r[LAY_NX],
            r[LAY_NY],
            r[LAY_LENGTH],
            r[LAY_RADIUS],
            theta[:, i],
            shape,
            obj[:, OBJ_X],
            obj[:, OBJ_Y],
            *body,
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
    shape = int(obj_par[OBJP_SHAPE])
    radius, ca, sa, hx, hy = _body(obj_par)
    inv_m, mass, kc, lam = (obj_par[n] for n in (OBJP_INV_MASS, OBJP_MASS, OBJP_K, OBJP_LAM))
    mu, eps, grav, mu_s = (obj_par[n] for n in (OBJP_MU, OBJP_EPS, OBJP_GRAVITY, OBJP_SUPPORT_MU))
    palm, palm_y = obj_par[OBJP_PALM], obj_par[OBJP_PALM_Y]
    a0, fcd, fks = (c[rows] for c in coef)
    u = h / n_sub
    vb = vbz[rows]
    for m in range(n_sub):
        t0 = m * u
        o = obj[rows]
        ox, oy, ovx, ovy = o[:, OBJ_X], o[:, OBJ_Y], o[:, OBJ_VX], o[:, OBJ_VY]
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
            finger = (a0[:, i], fcd[:, i], fks[:, i], k2[i], k3[i], lay[i], inv_j[i], body)
            th, om, ix, iy, w1 = _rk4_contact(th0[:, i], om0[:, i], t_run, p_st, w, *args, *finger)
            px, py = px + ix, py + iy
            p_mid = _pressure(p_st, w, *args, t_run)
            th, om, ix, iy, w2 = _rk4_contact(th, om, u - t_run, p_mid, 0.0, *args, *finger)
            px, py = px + ix, py + iy
            for wseg in (w1, w2):
                cwork[rows, i, WORK_TAKEN] -= np.minimum(wseg, 0.0)
                cwork[rows, i, WORK_GIVEN] += np.maximum(wseg, 0.0)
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
            o[:, OBJ_Z],
            o[:, OBJ_VZ],
            o[:, OBJ_N_SUPPORT],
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
        cwork[rows, :, WORK_TAKEN] -= np.minimum(wk, 0.0)
        cwork[rows, :, WORK_GIVEN] += np.maximum(wk, 0.0)
        theta[rows], omega[rows] = _stops(th_star + u * (om_new - om_star), om_new, theta_max)
        if inv_m > 0.0:
            z_new = o[:, OBJ_Z] + u * vz
            landed = z_new < 0.0
            o[:, OBJ_X] = ox + u * vx
            o[:, OBJ_Y] = oy + u * vy
            o[:, OBJ_VX], o[:, OBJ_VY] = vx, vy
            o[:, OBJ_Z] = np.where(landed, 0.0, z_new)
            o[:, OBJ_VZ] = np.where(landed, 0.0, vz)
            o[:, OBJ_N_SUPPORT] = n_sup
        o[:, OBJ_ZB] = o[:, OBJ_ZB] + u * vb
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

    ``soft_key`` and ``soft`` (the kernel's softening cache) are not read: the softening factor
    is computed from ``n_eff``; on return they describe the final state, as the kernel leaves
    them.

    Parameters
    ----------
    pump_of, fpar, ppar, table, spar : ndarray
        The packed parameters, described one by one in
        :class:`softtwin.engine.rollout.KernelArgs`.
    xi, theta, omega, phi, pressure, direction, v_last, cycles, n_eff, armed : ndarray
        Draws and state of the S samples (see ``KernelArgs``), advanced in place.
    w_cmd, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    dt : float
        Output step, s.
    substeps : int
        Integration substeps per output step.
    record : bool
        Whether ``theta_out``, ``p_out`` and ``w_out`` are written.
    theta_out, p_out, w_out, max_spread, soft_key, soft : ndarray
        Outputs and the softening cache (see ``KernelArgs``).
    contact : bool, optional
        With an object: the arguments after it are those of
        :func:`softtwin.engine.kernel.rollout_kernel_contact`.
    lay, inv_j, obj_par, n_cap, obj, cforce, cmax, cwork, base_vz, obj_out, force_out : optional
        The contact's arguments, described one by one in
        :class:`softtwin.engine.rollout.ContactArgs`.
    """
    theta_max, k2, k3 = fpar[FINGER_THETA_MAX], fpar[FINGER_K2], fpar[FINGER_K3]
    B, max_pressure = ppar[PUMP_B], ppar[PUMP_MAX_PRESSURE]
    stroke, inv_tau_leak = ppar[PUMP_STROKE], ppar[PUMP_INV_TAU_LEAK]
    tab_v, tab_sz, tab_sw = table[TABLE_SPEED], table[TABLE_SIGMA_ZETA], table[TABLE_SIGMA_WN]
    d_inf, n_c = spar[SCALAR_D_INF], spar[SCALAR_N_C]
    inv_tau_rec, cycle_threshold = spar[SCALAR_INV_TAU_REC], spar[SCALAR_CYCLE_THRESHOLD]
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
                obj_out[:, :, k] = obj[:, list(OBJ_RECORDED)]
                force_out[:, :, k] = cforce
        vbz = np.broadcast_to(base_vz[:, k], (theta.shape[0],)) if contact else None
        phi_start = phi.copy()
        w_all = np.broadcast_to(w_cmd[:, :, k], phi.shape)
        g_all = np.broadcast_to(goal[:, :, k], phi.shape)
        for _sub in range(substeps):
            tau, w_eff = _motor_step(phi, w_all, g_all, stroke, h, v_last, direction)
            sz = sigma_at(v_last, tab_v, tab_sz)
            sw = sigma_at(v_last, tab_v, tab_sw)
            coef = [
                _coefficients(fpar, i, pump_of[i], direction, xi, sz, sw, soft) for i in range(n_f)
            ]
            near = np.zeros(theta.shape[0], bool)
            if contact:  # samples near the object: fingers and object advance together first
                near = _contact_near(theta, omega, obj, lay, obj_par, h)
                rows = np.flatnonzero(near)
                if rows.size:
                    n_sub = contact_substeps_np(
                        cforce[rows].max(axis=1),
                        n_f,
                        obj_par[OBJP_K],
                        obj_par[OBJP_LAM],
                        obj_par[OBJP_INV_MASS],
                        inv_j.max(),
                        lay[:, LAY_LENGTH].max(),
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
                th, om = _stops(th, om, theta_max[i])
                theta[:, i], omega[:, i] = th, om
                _count_cycles(th, i, armed, cycles, n_eff, cycle_threshold)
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
                    o[:, OBJ_X],
                    o[:, OBJ_Y],
                    o[:, OBJ_VX],
                    o[:, OBJ_VY],
                    o[:, OBJ_Z],
                    o[:, OBJ_VZ],
                    o[:, OBJ_ZB],
                    h,
                    vbz[free],
                    obj_par[OBJP_MASS],
                    obj_par[OBJP_INV_MASS],
                    obj_par[OBJP_GRAVITY],
                    obj_par[OBJP_SUPPORT_MU],
                    obj_par[OBJP_EPS],
                )
                # free_object_step_np returns the state row's columns in order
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


def _transition_np(c, k, d):
    """expm([[0, 1], [-k, -c]] d) entries (F11, F12, F21, F22), elementwise."""
    sig = 0.5 * c
    disc = k - sig * sig
    e = np.exp(-sig * d)
    w = np.sqrt(np.abs(disc))
    wd = w * d
    with np.errstate(divide="ignore", invalid="ignore"):
        cs = np.where(disc > 0, np.cos(wd), np.where(disc < 0, np.cosh(wd), 1.0))
        sn = np.where(
            disc > 0, np.sin(wd) / w, np.where(disc < 0, np.sinh(wd) / w, d * np.ones_like(wd))
        )
    return e * (cs + sig * sn), e * sn, -k * e * sn, e * (cs - sig * sn)


def _piece_np(th, om, d, p0, q, a0, c, k):
    """Exact (theta, omega) after d >= 0 seconds of pressure p0 + q t (elementwise)."""
    f11, f12, f21, f22 = _transition_np(c, k, d)
    g = a0 / k
    y = th - g * p0 + g * c * q / k
    v = om - g * q
    th_new = g * (p0 + q * d) - g * c * q / k + f11 * y + f12 * v
    om_new = g * q + f21 * y + f22 * v
    return np.where(d > 0, th_new, th), np.where(d > 0, om_new, om)


def rollout_exact_reference(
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
):
    """Numpy twin of :func:`softtwin.engine.zoh.rollout_exact` (every sample).

    Each output step is split where a pump's pressure ramp ends (the motor stops at its goal or
    the pressure reaches a limit) and each piece solved in closed form; the transition of each
    piece is computed afresh (the compiled path keeps a whole step's coefficients per sample).

    Parameters
    ----------
    pump_of, fpar, ppar, table, spar : ndarray
        The packed parameters (:class:`softtwin.engine.rollout.KernelArgs`), of a gripper that
        :func:`softtwin.engine.zoh.exact_supported` accepts.
    xi, theta, omega, phi, pressure, direction, v_last, cycles, n_eff, armed : ndarray
        Draws and state of the S samples, advanced in place.
    w_cmd, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    dt : float
        Output step, s.
    substeps : int
        Not used (the steps are exact).
    record : bool
        Whether ``theta_out``, ``p_out`` and ``w_out`` are written.
    theta_out, p_out, w_out, max_spread, soft_key, soft : ndarray
        Outputs and the softening cache (see ``KernelArgs``); the cache describes the final
        state on return.
    """
    theta_max = fpar[FINGER_THETA_MAX]
    B, max_pressure, stroke = ppar[PUMP_B], ppar[PUMP_MAX_PRESSURE], ppar[PUMP_STROKE]
    tab_v, tab_sz, tab_sw = table[TABLE_SPEED], table[TABLE_SIGMA_ZETA], table[TABLE_SIGMA_WN]
    d_inf, n_c = spar[SCALAR_D_INF], spar[SCALAR_N_C]
    thr = spar[SCALAR_CYCLE_THRESHOLD]
    n_f = theta.shape[1]
    for k in range(w_cmd.shape[2]):
        if max_spread.shape[0]:
            np.maximum(max_spread, theta.max(axis=1) - theta.min(axis=1), out=max_spread)
        if record:
            theta_out[:, :, k] = theta
            p_out[:, :, k] = pressure
        w_all = np.broadcast_to(w_cmd[:, :, k], phi.shape)
        g_all = np.broadcast_to(goal[:, :, k], phi.shape)
        tau, w_eff = _motor_step(phi, w_all, g_all, stroke, dt, v_last, direction)
        q = B * w_eff
        p0 = pressure.copy()
        with np.errstate(divide="ignore", invalid="ignore"):
            to_max = np.clip((max_pressure - p0) / q, 0.0, tau)
            to_zero = np.clip(-p0 / q, 0.0, tau)
        d1 = np.where(
            (q > 0) & (p0 + q * tau > max_pressure),
            to_max,
            np.where((q < 0) & (p0 + q * tau < 0), to_zero, tau),
        )
        q = np.where(d1 > 0, q, 0.0)
        pressure[:] = np.clip(p0 + q * d1, 0.0, max_pressure)
        if record:
            w_out[:, :, k] = w_eff * tau / dt
        phi += w_eff * tau
        soft_now = softening_factor(n_eff, d_inf, n_c)
        sz = sigma_at(v_last, tab_v, tab_sz)
        sw = sigma_at(v_last, tab_v, tab_sw)
        for i in range(n_f):
            j = pump_of[i]
            a0, c, kk = _coefficients(fpar, i, j, direction, xi, sz, sw, soft_now)
            th, om = _piece_np(theta[:, i], omega[:, i], d1[:, j], p0[:, j], q[:, j], a0, c, kk)
            th, om = _piece_np(th, om, dt - d1[:, j], pressure[:, j], 0.0, a0, c, kk)
            th, om = _stops(th, om, theta_max[i])
            _count_cycles(th, i, armed, cycles, n_eff, thr)
            theta[:, i] = th
            omega[:, i] = om
    soft[:] = softening_factor(n_eff, d_inf, n_c)
    soft_key[:] = n_eff
