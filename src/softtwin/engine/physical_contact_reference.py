"""Plain numpy reference of the physical tier's grasp kernel (the compiled kernel's oracle).

The equations and steps of :mod:`softtwin.engine.physical_contact`, one sample at a time (a
sample near the object takes contact micro-steps, one far from it whole substeps), built from
the numpy twins of the contact model (:func:`softtwin.contact.forces.finger_contact_np`,
:func:`softtwin.contact.dynamics.contact_solve_np`, ...) and the physical tier's numpy rates
(:func:`softtwin.engine.physical_reference.physical_rhs`), with the normal contact torque
added to the finger's acceleration.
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
    LAY_SIGMA,
    OBJECT_FIELDS,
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
from softtwin.engine.physical_reference import physical_rhs
from softtwin.model.mechanics import (
    FINGER_COLUMNS,
    PUMP_COLUMNS,
    held_acceleration,
    stop_constraint,
)

__all__ = ["physical_contact_reference"]

_P = {name: k for k, name in enumerate(PUMP_COLUMNS)}
_F = {name: k for k, name in enumerate(FINGER_COLUMNS)}


def _obj(op, name):
    return float(op[OBJECT_FIELDS.index(name)])


def _contact(lay, op, th, om, ob):
    """Each finger's contact (fn, ux, uy, jn, jt, d), arrays (F,), the object at ``ob``."""
    shape = int(_obj(op, "shape"))
    return finger_contact_np(
        lay[:, LAY_BX], lay[:, LAY_BY], lay[:, LAY_DX], lay[:, LAY_DY], lay[:, LAY_NX],
        lay[:, LAY_NY], lay[:, LAY_SIGMA], lay[:, LAY_LENGTH], lay[:, LAY_RADIUS], th, om, shape,
        ob[0], ob[1], ob[2], ob[3], _obj(op, "radius"), _obj(op, "cos_a"), _obj(op, "sin_a"),
        _obj(op, "hx"), _obj(op, "hy"), _obj(op, "k"), _obj(op, "lam"),
    )  # fmt: skip


def _rates(pp, fp, glob, tab, xi, ps, fs, u, cap, lay, op, ob):
    """Rates of one sample ((1, P, 3), (1, F, 7)); with ``ob`` the contact torque enters, and
    the contact's (work rate, F_n u_x, F_n u_y) per finger (F, 3) comes back."""
    top = fp[None, :, _F["theta_max"]]
    dps, dfs = physical_rhs(pp, fp, glob, tab, xi, ps, fs, u, cap, top)
    frc = np.zeros((fp.shape[0], 3))
    if ob is None:
        return dps, dfs, frc
    th = fs[0, :, 1]
    om = stop_constraint(th, fs[0, :, 2], top[0])
    fn, ux, uy, jn, _jt, _d = _contact(lay, op, th, om, ob)
    q = -fn * jn
    acc = dfs[0, :, 2] + q / fp[:, _F["inertia"]]
    dfs[0, :, 2] = held_acceleration(th, om, acc, top[0])
    frc[:, 0], frc[:, 1], frc[:, 2] = q * om, fn * ux, fn * uy
    return dps, dfs, frc


def _rk4(pp, fp, glob, tab, xi, ps, fs, u, goal, h, lay, op, ob):
    """One RK4 step of one sample's state (in place); (impulse x, y (N s), work (F,) J)."""
    cap = (np.clip(goal, 0.0, pp[:, _P["stroke"]]) - ps[0, :, 0])[None] / h
    a = (pp, fp, glob, tab, xi)
    k1p, k1f, r1 = _rates(*a, ps, fs, u, cap, lay, op, ob)
    k2p, k2f, r2 = _rates(*a, ps + h / 2 * k1p, fs + h / 2 * k1f, u, cap, lay, op, ob)
    k3p, k3f, r3 = _rates(*a, ps + h / 2 * k2p, fs + h / 2 * k2f, u, cap, lay, op, ob)
    k4p, k4f, r4 = _rates(*a, ps + h * k3p, fs + h * k3f, u, cap, lay, op, ob)
    ps += h / 6 * (k1p + 2 * k2p + 2 * k3p + k4p)
    fs += h / 6 * (k1f + 2 * k2f + 2 * k3f + k4f)
    np.clip(ps[..., 0], 0.0, pp[:, _P["stroke"]], out=ps[..., 0])
    r = h / 6 * (r1 + 2 * r2 + 2 * r3 + r4)
    return r[:, 1].sum(), r[:, 2].sum(), r[:, 0]


def _stops(fp, fs):
    top = fp[:, _F["theta_max"]]
    th, om = fs[0, :, 1], fs[0, :, 2]
    fs[0, :, 2] = np.where((th >= top) & (om > 0), 0.0, np.where((th <= 0.0) & (om < 0), 0.0, om))
    fs[0, :, 1] = np.clip(th, 0.0, top)
    return float(fs[0, :, 1].max() - fs[0, :, 1].min())


def _near(fs, o, lay, op, h):
    speed = np.hypot(o[OBJ_VX], o[OBJ_VY])
    w_fast = np.abs(fs[0, :, 2]).max()
    reach = (lay[:, LAY_LENGTH] + lay[:, LAY_RADIUS]).max()
    margin = 2.0 * h * (speed + w_fast * reach) + NEAR_ABS
    shape = int(_obj(op, "shape"))
    box = (_obj(op, "radius"), _obj(op, "cos_a"), _obj(op, "sin_a"), _obj(op, "hx"))
    if _obj(op, "palm") > 0.0:
        _f, d, _r = palm_contact_np(
            o[OBJ_Y], o[OBJ_VY], shape, *box, _obj(op, "hy"), _obj(op, "palm_y"), 1.0, 0.0
        )
        if -d < margin:
            return True
    gap = surface_gap_np(
        lay[:, LAY_BX], lay[:, LAY_BY], lay[:, LAY_DX], lay[:, LAY_DY], lay[:, LAY_NX],
        lay[:, LAY_NY], lay[:, LAY_LENGTH], lay[:, LAY_RADIUS], fs[0, :, 1], shape, o[OBJ_X],
        o[OBJ_Y], *box, _obj(op, "hy"),
    )  # fmt: skip
    return bool(np.any(gap < margin))


def physical_contact_reference(
    pp, fp, glob, tab, xi, ps, fs, spread, u, goal, lift, dt, n_sub, lay, op, n_cap, obj,
    cforce, cmax, cwork, record, rec,
):  # fmt: skip
    """Advance every sample with the object over the command's steps (numpy reference).

    Parameters
    ----------
    pp, fp, glob, tab
        Pump and finger parameters, globals and spread tables
        (:func:`softtwin.engine.physical_contact.physical_contact_run`).
    xi : ndarray, (S, F, 2)
        Standard normal draws.
    ps, fs : ndarray
        Pump (S, P, 3) and finger (S, F, 7) state, advanced in place.
    spread : ndarray, (S,)
        Largest finger spread, rad, updated in place.
    u, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    lift : ndarray, (1 or S, T)
        The base's lift speed, m/s.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step.
    lay : ndarray, (F, 9)
        Finger layout.
    op : ndarray, (16,)
        The object's parameters.
    n_cap : int
        Most contact micro-steps per substep.
    obj : ndarray, (S, 8)
        The object's state, advanced in place.
    cforce, cmax : ndarray, (S, F)
        Current and largest normal forces, N.
    cwork : ndarray, (S, F, 2)
        Contact work taken from and given to each finger, J.
    record : bool
        Fill ``rec`` at the start of every step.
    rec : tuple of ndarray
        theta, chamber pressure, line pressure, object (x, y, z, zb) and normal force records.
    """
    n_s, n_f = fs.shape[0], fs.shape[1]
    n_t = u.shape[2]
    h = dt / n_sub
    inv_j = 1.0 / fp[:, _F["inertia"]]
    k, lam = _obj(op, "k"), _obj(op, "lam")
    mass, inv_m = _obj(op, "mass"), _obj(op, "inv_mass")
    mu, eps, grav, mu_s = (
        _obj(op, "mu"),
        _obj(op, "eps"),
        _obj(op, "gravity"),
        _obj(op, "support_mu"),
    )
    shape = int(_obj(op, "shape"))
    box = (_obj(op, "radius"), _obj(op, "cos_a"), _obj(op, "sin_a"), _obj(op, "hx"), _obj(op, "hy"))
    for s in range(n_s):
        p1, f1, x1, o = ps[s : s + 1], fs[s : s + 1], xi[s : s + 1], obj[s]
        for kk in range(n_t):
            if record:
                rec[0][s, :, kk] = f1[0, :, 1]
                rec[1][s, :, kk] = f1[0, :, 0]
                rec[2][s, :, kk] = p1[0, :, 1]
                rec[3][s, :, kk] = o[list(OBJ_RECORDED)]
                rec[4][s, :, kk] = cforce[s]
            u_k = u[0 if u.shape[0] == 1 else s, :, kk][None]
            g_k = goal[0 if goal.shape[0] == 1 else s, :, kk]
            vbz = float(lift[0 if lift.shape[0] == 1 else s, kk])
            for _ in range(n_sub):
                if not _near(f1, o, lay, op, h):
                    _rk4(pp, fp, glob, tab, x1, p1, f1, u_k, g_k, h, lay, op, None)
                    spread[s] = max(spread[s], _stops(fp, f1))
                    o[:] = [
                        float(v)
                        for v in free_object_step_np(
                            o[OBJ_X], o[OBJ_Y], o[OBJ_VX], o[OBJ_VY], o[OBJ_Z], o[OBJ_VZ],
                            o[OBJ_ZB], h, vbz, mass, inv_m, grav, mu_s, eps,
                        )
                    ]  # fmt: skip
                    cforce[s] = 0.0
                    continue
                n_mu = int(
                    contact_substeps_np(
                        cforce[s].max(), n_f, k, lam, inv_m, inv_j.max(), lay[:, LAY_LENGTH].max(),
                        h, n_cap,
                    )
                )  # fmt: skip
                us = h / n_mu
                for _m in range(n_mu):
                    ob = (o[OBJ_X], o[OBJ_Y], o[OBJ_VX], o[OBJ_VY])
                    fn, ux, uy, jn, jt, d = _contact(lay, op, f1[0, :, 1], f1[0, :, 2], ob)
                    cforce[s] = fn
                    cmax[s] = np.maximum(cmax[s], fn)
                    om0 = f1[0, :, 2].copy()
                    fpl = dpl = rpl = 0.0
                    if _obj(op, "palm") > 0.0:
                        fpl, dpl, rpl = (
                            float(v)
                            for v in palm_contact_np(
                                ob[1], ob[3], shape, *box, _obj(op, "palm_y"), k, lam
                            )
                        )
                    ix, iy, work = _rk4(pp, fp, glob, tab, x1, p1, f1, u_k, g_k, us, lay, op, ob)
                    cwork[s, :, WORK_TAKEN] -= np.minimum(work, 0.0)
                    cwork[s, :, WORK_GIVEN] += np.maximum(work, 0.0)
                    om_star = f1[0, :, 2].copy()
                    one = np.ones(1)
                    om_new, wk, vx, vy, vz, n_sup = contact_solve_np(
                        us, vbz, inv_j, om0[None], om_star[None], fn[None], ux[None], uy[None],
                        jn[None], jt[None], d[None], ob[2] * one, ob[3] * one, o[OBJ_Z] * one,
                        o[OBJ_VZ] * one, o[OBJ_N_SUPPORT] * one, ix * one, iy * one, fpl * one,
                        dpl * one, rpl * one, mass, inv_m, k, lam, mu, eps, grav, mu_s,
                    )  # fmt: skip
                    cwork[s, :, WORK_TAKEN] -= np.minimum(wk[0], 0.0)
                    cwork[s, :, WORK_GIVEN] += np.maximum(wk[0], 0.0)
                    f1[0, :, 1] += us * (om_new[0] - om_star)
                    f1[0, :, 2] = om_new[0]
                    spread[s] = max(spread[s], _stops(fp, f1))
                    if inv_m > 0.0:
                        o[OBJ_X] = ob[0] + us * vx[0]
                        o[OBJ_Y] = ob[1] + us * vy[0]
                        o[OBJ_VX], o[OBJ_VY] = vx[0], vy[0]
                        z_new = o[OBJ_Z] + us * vz[0]
                        vz_new = vz[0]
                        if z_new < 0.0:
                            z_new, vz_new = 0.0, 0.0
                        o[OBJ_Z], o[OBJ_VZ], o[OBJ_N_SUPPORT] = z_new, vz_new, n_sup[0]
                    o[OBJ_ZB] += us * vbz
