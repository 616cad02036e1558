"""Grasp trials on the physical tier: the physical finger coupled with the contact model.

The physical tier's finger (:mod:`softtwin.model.mechanics`) carries its real inertia J,
separate from the pressure torque T_p p_c; here its equation also carries the normal contact
torque Q = -F_n j_n (:func:`softtwin.contact.forces.finger_contact`):

    J theta'' = T_p p_c - material torque - c_s theta' + Q,

and the air keeps its own states (syringe line, one chamber pressure per finger): a finger
held by the object stops growing its chamber, so its pressure rises faster than a free
finger's on the same pump, and the line's flow into it changes what the others feel.

Algorithm, per sample, per output step of length ``dt`` split into ``n_sub`` substeps h
(:func:`softtwin.model.mechanics.physical_substeps`):

1. Far from the object (no finger surface or palm within reach of the substep's motion), the
   substep is the physical tier's RK4 step (:mod:`softtwin.engine.physical`) and the object
   moves freely (:func:`softtwin.contact.dynamics.free_object_step`).
2. Near it, the substep is split into micro-steps u (:func:`softtwin.contact.dynamics.
   contact_substeps`, with the real inertia: the light finger needs shorter steps than the
   paper tier's). In each, the whole pump and finger state takes one RK4 step with Q / J at
   every stage (the object held still), the normal forces' impulse on the object summed with
   the RK4 weights; then :func:`softtwin.contact.dynamics.contact_solve` finds the fingers'
   bending speeds and the object's velocity together, implicitly in friction, as on the paper
   tier; the angle takes the difference u (omega_new - omega*), and the stops apply.

Grasps drive syringe pumps only (as on the paper tier). The same equations in plain numpy are
:mod:`softtwin.engine.physical_contact_reference`; the tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from softtwin.config import ConfigError
from softtwin.contact.dynamics import (
    NEAR_ABS,
    SOLVE_MATRIX_ROWS,
    SOLVE_VECTOR_ROWS,
    contact_solve,
    contact_substeps,
    free_object_step,
    palm_contact,
    surface_gap,
)
from softtwin.contact.forces import finger_contact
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
    ContactState,
)
from softtwin.engine.physical import PhysicalState
from softtwin.engine.physical import _args as _kernel_args
from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.model import material as _mat
from softtwin.model import mechanics as _mech
from softtwin.model import pneumatics as _pn
from softtwin.model.mechanics import FINGER_COLUMNS, PUMP_COLUMNS, PhysicalArrays

__all__ = ["physical_contact_run", "physical_contact_advance"]

_local_flow = njit(cache=True)(_pn.local_flow)
_pressure_rate = njit(cache=True)(_pn.pressure_rate)
_motor_speed = njit(cache=True)(_pn.motor_speed)
_bouc_wen = njit(cache=True)(_mat.bouc_wen_rate)
_maxwell = njit(cache=True)(_mat.maxwell_rate)
_memory = njit(cache=True)(_mat.memory_rate)
_torque = njit(cache=True)(_mat.material_torque)
_accel = njit(cache=True)(_mech.angular_acceleration)

_P = {name: k for k, name in enumerate(PUMP_COLUMNS)}
_F = {name: k for k, name in enumerate(FINGER_COLUMNS)}
_AL, _VL, _STROKE, _STALL, _W0 = (
    _P["area_lead"],
    _P["line_volume"],
    _P["stroke"],
    _P["stall_torque"],
    _P["no_load_speed"],
)
_PUMP, _J, _TP, _KE, _C, _KH = (
    _F["pump"],
    _F["inertia"],
    _F["torque_per_kpa"],
    _F["stiffness"],
    _F["damping"],
    _F["hysteresis_stiffness"],
)
_ZY, _SH, _KV, _TV, _VC, _DV = (
    _F["yield_angle"],
    _F["hysteresis_share"],
    _F["viscous_stiffness"],
    _F["viscous_time"],
    _F["chamber_volume"],
    _F["chamber_growth"],
)
_G, _GL, _D1, _TS, _DC, _TF = (
    _F["conductance"],
    _F["leak_conductance"],
    _F["mullins_first"],
    _F["mullins_strain"],
    _F["mullins_cyclic"],
    _F["mullins_travel"],
)
_TM, _TR, _TMAX, _SC = _F["memory_time"], _F["recovery_time"], _F["theta_max"], _F["spread_scale"]
_CU = _F["unbending_damping"]


@njit(cache=True)
def _sigma(v, ts, tv):
    """The speed-to-spread table at |v| (as :func:`softtwin.model.uncertainty.sigma_at`)."""
    v = abs(v)
    k = ts.size
    if k >= 2 and v < ts[0]:
        return max(tv[0] + (tv[1] - tv[0]) / (ts[1] - ts[0]) * (v - ts[0]), 0.0)
    if v <= ts[0]:
        return tv[0]
    if v >= ts[k - 1]:
        return tv[k - 1]
    i = 1
    while ts[i] < v:
        i += 1
    return tv[i - 1] + (tv[i] - tv[i - 1]) * (v - ts[i - 1]) / (ts[i] - ts[i - 1])


@njit(cache=True)
def _rhs(pp, fp, glob, ts, tk, tc, xi, ps, fs, u, cap, dps, dfs, st, touch, lay, op, ob, frc):
    """Rates of one sample's state (pump (P, 3), finger (F, 7)) into dps[st], dfs[st].

    With ``touch``, each finger's normal contact torque against the object ``ob`` (held still)
    enters its acceleration; ``frc[st, i]`` gets (Q, F_n u_x, F_n u_y) for the impulse and work.
    """
    n, p_amb, t_mem = glob[0], glob[1], glob[2]
    n_p, n_f = pp.shape[0], fp.shape[0]
    for j in range(n_p):
        out = 0.0
        for i in range(n_f):
            if int(fp[i, _PUMP]) == j:
                out += fp[i, _G] * (ps[j, 1] - fs[i, 0])
        w = _motor_speed(u[j], ps[j, 1], pp[j, _AL], pp[j, _STALL], pp[j, _W0])
        if u[j] > 0:
            w = min(w, max(cap[j], 0.0))
        elif u[j] < 0:
            w = max(w, min(cap[j], 0.0))
        vol = pp[j, _VL] - pp[j, _AL] * ps[j, 0]
        q = _local_flow(out, ps[j, 1] + p_amb, p_amb, n)
        dps[st, j, 0] = w
        dps[st, j, 1] = _pressure_rate(ps[j, 1] + p_amb, vol, -q, -pp[j, _AL] * w, n)
        sig = abs(w)
        dps[st, j, 2] = sig * (sig - ps[j, 2]) / t_mem
    shape = int(op[OBJP_SHAPE])
    for i in range(n_f):
        j = int(fp[i, _PUMP])
        sk = _sigma(ps[j, 2], ts, tk)
        sc = _sigma(ps[j, 2], ts, tc)
        pc, th, om, z = fs[i, 0], fs[i, 1], fs[i, 2], fs[i, 3]
        thv, m, f = fs[i, 4], fs[i, 5], fs[i, 6]
        top = fp[i, _TMAX]
        if th >= top:
            om = min(om, 0.0)
        if th <= 0.0:
            om = max(om, 0.0)
        kappa = 1.0 + sk * fp[i, _SC] * xi[i, 0]
        # the damping while the finger unbends (model.mechanics.finger_damping)
        c_i = fp[i, _CU] if om < 0.0 else fp[i, _C]
        c_s = c_i * (1.0 + sc * fp[i, _SC] * xi[i, 1])
        q = fp[i, _G] * (ps[j, 1] - pc) - fp[i, _GL] * pc
        q_c = _local_flow(q, pc + p_amb, p_amb, n)
        vol = fp[i, _VC] + fp[i, _DV] * th
        dfs[st, i, 0] = _pressure_rate(pc + p_amb, vol, q_c, fp[i, _DV] * om, n)
        frac = 1.0 - np.exp(-max(m, 0.0) / fp[i, _TS])
        s = 1.0 - fp[i, _D1] * frac - f
        tq = _torque(th, z, thv, s * kappa, fp[i, _KE], fp[i, _KH], fp[i, _KV])
        dfs[st, i, 1] = om
        acc = _accel(pc, tq, om, fp[i, _J], fp[i, _TP], c_s)
        if om == 0.0:
            if th >= top:
                acc = min(acc, 0.0)
            if th <= 0.0:
                acc = max(acc, 0.0)
        qt = 0.0
        fx = 0.0
        fy = 0.0
        if touch:
            fn, ux, uy, jn, _jt, _d = finger_contact(
                lay[i, LAY_BX], lay[i, LAY_BY], lay[i, LAY_DX], lay[i, LAY_DY], lay[i, LAY_NX],
                lay[i, LAY_NY], lay[i, LAY_SIGMA], lay[i, LAY_LENGTH], lay[i, LAY_RADIUS], th,
                om, shape, ob[0], ob[1], ob[2], ob[3], op[OBJP_RADIUS], op[OBJP_COS_A],
                op[OBJP_SIN_A], op[OBJP_HX], op[OBJP_HY], op[OBJP_K], op[OBJP_LAM],
            )  # fmt: skip
            qt = -fn * jn
            fx = fn * ux
            fy = fn * uy
            acc += qt / fp[i, _J]
            if om == 0.0:  # the stops hold against the contact torque too
                if th >= top:
                    acc = min(acc, 0.0)
                if th <= 0.0:
                    acc = max(acc, 0.0)
        frc[st, i, 0] = qt * om
        frc[st, i, 1] = fx
        frc[st, i, 2] = fy
        dfs[st, i, 2] = acc
        dfs[st, i, 3] = _bouc_wen(z, om, fp[i, _ZY], fp[i, _SH])
        dfs[st, i, 4] = _maxwell(th, thv, fp[i, _TV])
        dfs[st, i, 5] = _memory(th, m, fp[i, _TM], fp[i, _TR])
        tr = fp[i, _TR]
        rec = f / max(tr, 1e-300) * (tr > 0)
        dfs[st, i, 6] = abs(om) * (fp[i, _DC] * frac - f) / fp[i, _TF] - rec


@njit(cache=True)
def _rk4(pp, fp, glob, ts, tk, tc, xi, p_s, f_s, u, goal, h, touch, lay, op, ob, kp, kf, tp, tf,
         cap, frc, imp):  # fmt: skip
    """One RK4 step of length h of the whole state (in place); ``imp`` gets the normal forces'
    impulse on the object (N s, x and y) and each finger's contact work (J) with the RK4
    weights."""
    n_p, n_f = pp.shape[0], fp.shape[0]
    for j in range(n_p):
        g = min(max(goal[j], 0.0), pp[j, _STROKE])
        cap[j] = (g - p_s[j, 0]) / h
    for st in range(4):
        a = 0.0 if st == 0 else (h if st == 3 else h / 2)
        for j in range(n_p):
            for c in range(3):
                tp[j, c] = p_s[j, c] + (a * kp[st - 1, j, c] if st > 0 else 0.0)
        for i in range(n_f):
            for c in range(7):
                tf[i, c] = f_s[i, c] + (a * kf[st - 1, i, c] if st > 0 else 0.0)
        _rhs(pp, fp, glob, ts, tk, tc, xi, tp, tf, u, cap, kp, kf, st, touch, lay, op, ob, frc)
    for j in range(n_p):
        for c in range(3):
            p_s[j, c] += h / 6 * (kp[0, j, c] + 2 * kp[1, j, c] + 2 * kp[2, j, c] + kp[3, j, c])
        p_s[j, 0] = min(max(p_s[j, 0], 0.0), pp[j, _STROKE])
    for i in range(n_f):
        for c in range(7):
            f_s[i, c] += h / 6 * (kf[0, i, c] + 2 * kf[1, i, c] + 2 * kf[2, i, c] + kf[3, i, c])
    imp[0] = 0.0
    imp[1] = 0.0
    if touch:
        for i in range(n_f):
            imp[2 + i] = h / 6 * (frc[0, i, 0] + 2 * frc[1, i, 0] + 2 * frc[2, i, 0] + frc[3, i, 0])
            for c in range(2):
                imp[c] += (
                    h
                    / 6
                    * (
                        frc[0, i, c + 1]
                        + 2 * frc[1, i, c + 1]
                        + 2 * frc[2, i, c + 1]
                        + frc[3, i, c + 1]
                    )
                )


@njit(cache=True)
def _near(f_s, obj_s, lay, op, h):
    """True when a finger's surface or the palm may reach the object within this substep."""
    shape = int(op[OBJP_SHAPE])
    speed = math.sqrt(obj_s[OBJ_VX] * obj_s[OBJ_VX] + obj_s[OBJ_VY] * obj_s[OBJ_VY])
    w_fast = 0.0
    reach = 0.0
    for i in range(lay.shape[0]):
        w_fast = max(w_fast, abs(f_s[i, 2]))
        reach = max(reach, lay[i, LAY_LENGTH] + lay[i, LAY_RADIUS])
    margin = 2.0 * h * (speed + w_fast * reach) + NEAR_ABS
    if op[OBJP_PALM] > 0.0:
        _f, d, _r = palm_contact(
            obj_s[OBJ_Y], obj_s[OBJ_VY], shape, op[OBJP_RADIUS], op[OBJP_COS_A], op[OBJP_SIN_A],
            op[OBJP_HX], op[OBJP_HY], op[OBJP_PALM_Y], 1.0, 0.0,
        )  # fmt: skip
        if -d < margin:
            return True
    for i in range(lay.shape[0]):
        gap = surface_gap(
            lay[i, LAY_BX], lay[i, LAY_BY], lay[i, LAY_DX], lay[i, LAY_DY], lay[i, LAY_NX],
            lay[i, LAY_NY], lay[i, LAY_LENGTH], lay[i, LAY_RADIUS], f_s[i, 1], shape,
            obj_s[OBJ_X], obj_s[OBJ_Y], op[OBJP_RADIUS], op[OBJP_COS_A], op[OBJP_SIN_A],
            op[OBJP_HX], op[OBJP_HY],
        )  # fmt: skip
        if gap < margin:
            return True
    return False


@njit(cache=True)
def _stops(fp, f_s):
    """Angles in [0, theta_max], no velocity into a stop; returns the angles' spread."""
    lo_th, hi_th = np.inf, -np.inf
    for i in range(fp.shape[0]):
        top = fp[i, _TMAX]
        th, om = f_s[i, 1], f_s[i, 2]
        if th >= top and om > 0:
            f_s[i, 2] = 0.0
        elif th <= 0.0 and om < 0:
            f_s[i, 2] = 0.0
        f_s[i, 1] = min(max(th, 0.0), top)
        lo_th = min(lo_th, f_s[i, 1])
        hi_th = max(hi_th, f_s[i, 1])
    return hi_th - lo_th


@njit(cache=True, nogil=True)
def physical_contact_run(
    pp, fp, glob, tab, xi, ps, fs, spread, u, goal, lift, dt, n_sub, lay, op, n_cap, obj,
    cforce, cmax, cwork, record, th_rec, pc_rec, pl_rec, obj_rec, f_rec, lo, hi,
):  # fmt: skip
    """Advance samples lo..hi-1 with the object over every step of the command (in place).

    Parameters
    ----------
    pp, fp : ndarray
        Pump (P, 10) and finger (F, 22) parameters (:class:`PhysicalArrays`).
    glob : ndarray, (3,)
        Polytropic index, ambient pressure (kPa), rate-memory travel (rad).
    tab : ndarray, (3, K)
        Speeds (rad/s), relative stiffness and damping spreads.
    xi : ndarray, (S, F, 2)
        Standard normal draws.
    ps, fs : ndarray
        Pump (S, P, 3) and finger (S, F, 7) state.
    spread : ndarray, (S,)
        Largest finger spread, rad, updated.
    u, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    lift : ndarray, (1 or S, T)
        The base's lift speed per step, m/s.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step.
    lay : ndarray, (F, 9)
        Finger layout (:attr:`softtwin.contact.params.ContactArrays.layout`).
    op : ndarray, (16,)
        The object's parameters (``OBJP_*``).
    n_cap : int
        Most contact micro-steps per substep.
    obj : ndarray, (S, 8)
        The object's state (``OBJ_*``).
    cforce, cmax : ndarray, (S, F)
        Current and largest normal forces, N.
    cwork : ndarray, (S, F, 2)
        Work of the contact taken from and given to each finger, J.
    record : bool
        Fill the records at the start of every step.
    th_rec, pc_rec, pl_rec, obj_rec, f_rec : ndarray
        theta (S, F, T) rad, chamber (S, F, T) and line (S, P, T) pressure (kPa), the object's
        x, y, z, zb (S, 4, T) m and the normal forces (S, F, T) N.
    lo, hi : int
        Sample range.
    """
    n_p, n_f = pp.shape[0], fp.shape[0]
    n_t = u.shape[2]
    h = dt / n_sub
    kp = np.empty((4, n_p, 3))
    kf = np.empty((4, n_f, 7))
    tp = np.empty((n_p, 3))
    tf = np.empty((n_f, 7))
    cap = np.empty(n_p)
    frc = np.zeros((4, n_f, 3))
    imp = np.zeros(2 + n_f)
    uk = np.empty(n_p)
    gk = np.empty(n_p)
    ob = np.zeros(4)
    inv_j = np.empty(n_f)
    fn = np.empty(n_f)
    ux = np.empty(n_f)
    uy = np.empty(n_f)
    jn = np.empty(n_f)
    jt = np.empty(n_f)
    dd = np.empty(n_f)
    om0 = np.empty(n_f)
    om_star = np.empty(n_f)
    om_new = np.empty(n_f)
    wk = np.empty(n_f)
    svec = np.empty((SOLVE_VECTOR_ROWS, n_f + 3))
    sm = np.empty((SOLVE_MATRIX_ROWS, n_f + 3, n_f + 3))
    ts, tk, tc = tab[0].copy(), tab[1].copy(), tab[2].copy()
    shape = int(op[OBJP_SHAPE])
    radius, ca, sa = op[OBJP_RADIUS], op[OBJP_COS_A], op[OBJP_SIN_A]
    hx, hy = op[OBJP_HX], op[OBJP_HY]
    inv_m, mass, kc, lam = op[OBJP_INV_MASS], op[OBJP_MASS], op[OBJP_K], op[OBJP_LAM]
    mu, eps, grav, mu_s = op[OBJP_MU], op[OBJP_EPS], op[OBJP_GRAVITY], op[OBJP_SUPPORT_MU]
    palm, palm_y = op[OBJP_PALM], op[OBJP_PALM_Y]
    inv_j_max = 0.0
    len_max = 0.0
    for i in range(n_f):
        inv_j[i] = 1.0 / fp[i, _J]
        inv_j_max = max(inv_j_max, inv_j[i])
        len_max = max(len_max, lay[i, LAY_LENGTH])
    for s in range(lo, hi):
        row = 0 if u.shape[0] == 1 else s
        lrow = 0 if lift.shape[0] == 1 else s
        p_s, f_s, x_s, o_s = ps[s], fs[s], xi[s], obj[s]
        for k in range(n_t):
            if record:
                for i in range(n_f):
                    th_rec[s, i, k] = f_s[i, 1]
                    pc_rec[s, i, k] = f_s[i, 0]
                    f_rec[s, i, k] = cforce[s, i]
                for j in range(n_p):
                    pl_rec[s, j, k] = p_s[j, 1]
                for r in range(len(OBJ_RECORDED)):
                    obj_rec[s, r, k] = o_s[OBJ_RECORDED[r]]
            for j in range(n_p):
                uk[j] = u[row, j, k]
                gk[j] = goal[row, j, k]
            vbz = lift[lrow, k]
            for _ in range(n_sub):
                if not _near(f_s, o_s, lay, op, h):
                    _rk4(pp, fp, glob, ts, tk, tc, x_s, p_s, f_s, uk, gk, h, False, lay, op,
                         ob, kp, kf, tp, tf, cap, frc, imp)  # fmt: skip
                    spread[s] = max(spread[s], _stops(fp, f_s))
                    (
                        o_s[OBJ_X], o_s[OBJ_Y], o_s[OBJ_VX], o_s[OBJ_VY], o_s[OBJ_Z],
                        o_s[OBJ_VZ], o_s[OBJ_ZB], o_s[OBJ_N_SUPPORT],
                    ) = free_object_step(
                        o_s[OBJ_X], o_s[OBJ_Y], o_s[OBJ_VX], o_s[OBJ_VY], o_s[OBJ_Z],
                        o_s[OBJ_VZ], o_s[OBJ_ZB], h, vbz, mass, inv_m, grav, mu_s, eps,
                    )  # fmt: skip
                    for i in range(n_f):
                        cforce[s, i] = 0.0
                    continue
                f_now = 0.0
                for i in range(n_f):
                    f_now = max(f_now, cforce[s, i])
                n_mu = contact_substeps(f_now, n_f, kc, lam, inv_m, inv_j_max, len_max, h, n_cap)
                us = h / n_mu
                for _m in range(n_mu):
                    ox, oy, ovx, ovy = o_s[OBJ_X], o_s[OBJ_Y], o_s[OBJ_VX], o_s[OBJ_VY]
                    ob[0], ob[1], ob[2], ob[3] = ox, oy, ovx, ovy
                    for i in range(n_f):
                        fn[i], ux[i], uy[i], jn[i], jt[i], dd[i] = finger_contact(
                            lay[i, LAY_BX], lay[i, LAY_BY], lay[i, LAY_DX], lay[i, LAY_DY],
                            lay[i, LAY_NX], lay[i, LAY_NY], lay[i, LAY_SIGMA],
                            lay[i, LAY_LENGTH], lay[i, LAY_RADIUS], f_s[i, 1], f_s[i, 2], shape,
                            ox, oy, ovx, ovy, radius, ca, sa, hx, hy, kc, lam,
                        )  # fmt: skip
                        cforce[s, i] = fn[i]
                        if fn[i] > cmax[s, i]:
                            cmax[s, i] = fn[i]
                        om0[i] = f_s[i, 2]
                        wk[i] = 0.0  # contact_solve adds the step's friction work to it
                    fpl = dpl = rpl = 0.0
                    if palm > 0.0:
                        fpl, dpl, rpl = palm_contact(
                            oy, ovy, shape, radius, ca, sa, hx, hy, palm_y, kc, lam
                        )
                    _rk4(pp, fp, glob, ts, tk, tc, x_s, p_s, f_s, uk, gk, us, True, lay, op,
                         ob, kp, kf, tp, tf, cap, frc, imp)  # fmt: skip
                    for i in range(n_f):
                        om_star[i] = f_s[i, 2]
                        w1 = imp[2 + i]
                        if w1 < 0.0:
                            cwork[s, i, 0] -= w1
                        else:
                            cwork[s, i, 1] += w1
                    vx_new, vy_new, vz_new, n_sup = contact_solve(
                        us, vbz, inv_j, om0, om_star, fn, ux, uy, jn, jt, dd, ovx, ovy,
                        o_s[OBJ_Z], o_s[OBJ_VZ], o_s[OBJ_N_SUPPORT], imp[0], imp[1], fpl, dpl,
                        rpl, mass, inv_m, kc, lam, mu, eps, grav, mu_s, svec, sm, om_new, wk,
                    )  # fmt: skip
                    for i in range(n_f):
                        if wk[i] < 0.0:
                            cwork[s, i, 0] -= wk[i]
                        else:
                            cwork[s, i, 1] += wk[i]
                        f_s[i, 1] += us * (om_new[i] - om_star[i])
                        f_s[i, 2] = om_new[i]
                    spread[s] = max(spread[s], _stops(fp, f_s))
                    if inv_m > 0.0:
                        o_s[OBJ_X] = ox + us * vx_new
                        o_s[OBJ_Y] = oy + us * vy_new
                        o_s[OBJ_VX] = vx_new
                        o_s[OBJ_VY] = vy_new
                        z_new = o_s[OBJ_Z] + us * vz_new
                        if z_new < 0.0:
                            z_new = 0.0
                            vz_new = 0.0
                        o_s[OBJ_Z] = z_new
                        o_s[OBJ_VZ] = vz_new
                        o_s[OBJ_N_SUPPORT] = n_sup
                    o_s[OBJ_ZB] += us * vbz


def physical_contact_advance(
    arrays: PhysicalArrays,
    xi: np.ndarray,
    state: PhysicalState,
    contact: ContactState,
    u: np.ndarray,
    goal: np.ndarray,
    lift: np.ndarray,
    dt: float,
    n_sub: int,
    *,
    record: bool = False,
    backend: str = "numba",
):
    """Advance a batch of grasps on the physical tier over T steps (in place).

    The finger's inertia is the physical tier's (``arrays``), not ``contact.arrays``'s
    ``inv_inertia`` (the paper tier's J); the contact's layout and object come from
    ``contact.arrays``.

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters (syringe pumps only).
    xi : ndarray, (S, F, 2)
        Standard normal draws (zeros: the nominal twin).
    state : PhysicalState
        Pump and finger state, advanced in place.
    contact : ContactState
        The object's state and the normal forces, advanced in place; with ``record`` its
        ``obj_out`` (S, 4, T) m and ``force_out`` (S, F, T) N are set.
    u, goal : ndarray, (1 or S, P, T)
        Motor speed (rad/s) and travel goal (rad) per step.
    lift : ndarray, (1 or S, T)
        The gripper base's lift speed per step, m/s.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step (:func:`softtwin.model.mechanics.physical_substeps`).
    record : bool, optional
        Return the records.
    backend : str, optional
        "numba" (compiled kernel) or "numpy" (reference).

    Returns
    -------
    theta, p_chamber, p_line : ndarray or None
        With ``record``: (S, F, T) rad, (S, F, T) kPa and (S, P, T) kPa at the start of each
        step; else None.

    Raises
    ------
    ConfigError
        If a pump is a regulator.
    """
    if np.any(arrays.col("regulator") != 0.0):
        raise ConfigError(
            "pumps[].source = 'regulator': grasp trials drive syringe pumps only; allowed 'syringe'"
        )
    n_s = state.pump.shape[0]
    n_f, n_p = arrays.n_fingers, arrays.n_pumps
    u = np.asarray(u, dtype=float)
    goal = np.asarray(goal, dtype=float)
    lead = max(u.shape[0], goal.shape[0])
    u = np.ascontiguousarray(np.broadcast_to(u, (lead, *u.shape[1:])))
    goal = np.ascontiguousarray(np.broadcast_to(goal, (lead, *goal.shape[1:])))
    n_t = u.shape[2]
    lift = np.ascontiguousarray(np.asarray(lift, dtype=float).reshape(-1, n_t))
    xi = np.ascontiguousarray(xi, dtype=float)
    t_rec = n_t if record else 0
    rec = (
        np.zeros((n_s, n_f, t_rec)),
        np.zeros((n_s, n_f, t_rec)),
        np.zeros((n_s, n_p, t_rec)),
        np.zeros((n_s, len(OBJ_RECORDED), t_rec)),
        np.zeros((n_s, n_f, t_rec)),
    )
    pp, fp, glob, tab = _kernel_args(arrays)  # packed as for the tier's own kernel
    c = contact.arrays
    lay, op = np.array(c.layout), np.array(c.obj)
    args = (pp, fp, glob, tab, xi, state.pump, state.finger, state.spread, u, goal, lift)
    cargs = (lay, op, int(contact.n_cap), contact.obj, contact.force, contact.force_max)
    if backend == "numpy":
        from softtwin.engine.physical_contact_reference import physical_contact_reference

        physical_contact_reference(
            *args, float(dt), int(n_sub), *cargs, contact.work, bool(record), rec
        )
    elif backend == "numba":

        def job(blk_lo: int, blk_hi: int) -> None:
            physical_contact_run(
                *args, float(dt), int(n_sub), *cargs, contact.work, bool(record), *rec,
                blk_lo * BLOCK, min(blk_hi * BLOCK, n_s),
            )  # fmt: skip

        run_blocks(n_s, n_t, job)
    else:
        raise ValueError(f"backend={backend!r}: allowed: numba, numpy")
    if record:
        contact.obj_out, contact.force_out = rec[3], rec[4]
        return rec[0], rec[1], rec[2]
    return None, None, None
