"""Compiled kernel of the physical tier and its step API (docs/model.md, "Physical tier").

The kernel integrates the same equations as :mod:`softtwin.engine.physical_reference` (RK4,
``n_sub`` substeps per output step, chosen by
:func:`softtwin.model.mechanics.physical_substeps`), :data:`LANES` samples side by side in
vector instructions, each sample independent of the others, so a batch may be split over
threads (:func:`softtwin.engine.threads.run_blocks`) with the same numbers bit for bit.

Step API::

    state = PhysicalState.initial(samples, arrays)
    theta, p_chamber, p_line, travel = physical_advance(arrays, xi, state, u, goal, dt, n_sub,
                                                hold=None, record=True)

``u`` and ``goal`` are (1 or S, P, T): motor speed (rad/s) or regulator set point (kPa), and
the travel goal (rad) per step; ``state`` is advanced in place, so consecutive calls continue a
run.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.model import pneumatics as _pn
from softtwin.model.mechanics import FINGER_COLUMNS, PUMP_COLUMNS, PhysicalArrays

__all__ = [
    "PUMP_STATE",
    "FINGER_STATE",
    "PhysicalState",
    "physical_run",
    "physical_advance",
]

#: Names of the pump state's last axis.
PUMP_STATE = ("travel", "p_line", "rate_memory")
#: Names of the finger state's last axis.
FINGER_STATE = ("p_chamber", "theta", "omega", "z", "theta_v", "memory", "cyclic")

(_REG, _AL, _VL, _TAU, _RATE, _PMAX, _STROKE, _STALL, _W0, _B) = range(len(PUMP_COLUMNS))
(
    _PUMP, _J, _TP, _KE, _C, _KH, _ZY, _SH, _KV, _TV, _VC, _DV, _G, _GL,
    _D1, _TS, _DC, _TF, _TM, _TR, _TMAX, _SC, _CU,
) = range(len(FINGER_COLUMNS))  # fmt: skip


#: Largest relative step from an anchor at which :func:`_inv_root` uses its series.
ROOT_REACH = 0.025
#: Degree of the density factor's series: at its reach the first term left out is below
#: 1e-16 of the value (|binomial coefficient| <= 1 for n >= 1: 0.025^10).
ROOT_DEGREE = 9
#: Largest step from an anchor (in units of the strain scale) at which :func:`_decay` uses
#: its series.
DECAY_REACH = 0.2
#: Degree of the Mullins term's series: at its reach the first term left out is below 1e-17
#: of the value (0.2^12 / 12!).
DECAY_DEGREE = 11


@njit(cache=True)
def _root_series(n):
    """Coefficients of (1 + d)^(-1/n) in powers of d (binomial series), lowest first."""
    c = np.empty(ROOT_DEGREE + 1)
    c[0] = 1.0
    for k in range(1, ROOT_DEGREE + 1):
        c[k] = c[k - 1] * (-1.0 / n - (k - 1)) / k
    return c


@njit(cache=True)
def _decay_series():
    """Coefficients of exp(-d) in powers of d, lowest first."""
    c = np.empty(DECAY_DEGREE + 1)
    c[0] = 1.0
    for k in range(1, DECAY_DEGREE + 1):
        c[k] = -c[k - 1] / k
    return c


@njit(cache=True, inline="always")
def _root_coefs(c):
    """The density factor's coefficients as a tuple of scalars: no array reaches the
    kernel's lane loops, which then compile to vector instructions."""
    return (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9])


@njit(cache=True, inline="always")
def _decay_coefs(c):
    """The Mullins term's coefficients as a tuple of scalars (as :func:`_root_coefs`)."""
    return (c[0], c[1], c[2], c[3], c[4], c[5], c[6], c[7], c[8], c[9], c[10], c[11])


@njit(cache=True, inline="always")
def _root_poly(d, c):
    """c[0] + c[1] d + ... + c[9] d^9 by Horner's rule."""
    r = c[9] * d + c[8]
    r = r * d + c[7]
    r = r * d + c[6]
    r = r * d + c[5]
    r = r * d + c[4]
    r = r * d + c[3]
    r = r * d + c[2]
    r = r * d + c[1]
    return r * d + c[0]


@njit(cache=True, inline="always")
def _decay_poly(d, c):
    """c[0] + c[1] d + ... + c[11] d^11 by Horner's rule."""
    r = c[11] * d + c[10]
    r = r * d + c[9]
    r = r * d + c[8]
    r = r * d + c[7]
    r = r * d + c[6]
    r = r * d + c[5]
    r = r * d + c[4]
    r = r * d + c[3]
    r = r * d + c[2]
    r = r * d + c[1]
    return r * d + c[0]


@njit(cache=True, inline="always")
def _root_exact(p, p_amb, n):
    return np.exp(np.log(p_amb / p) / n)


@njit(cache=True)
def _inv_root(p_abs, p_amb, n, coef, anchor, k):
    """(p_amb / p)^(1/n) with p = max(p_abs, ABS_FLOOR), the density factor of
    :func:`softtwin.model.pneumatics.local_flow`, as the kernel evaluates it.

    Near the anchor pair (p_c, r_c) in ``anchor[k]`` (an exact value of the same expression)
    it is r_c (1 + d)^(-1/n), d = p / p_c - 1, by its binomial series; farther than
    :data:`ROOT_REACH` it is evaluated with exp and log and becomes the anchor. The first
    term the series leaves out is below 1e-16 of the value (its sum is within a few ulps of
    the exact power), so the kernel follows the reference's expression
    while calling exp and log only where the pressure has moved (a few times per transient).
    The kernel keeps 1 / p_c instead of p_c and forms d = p (1 / p_c) - 1, a multiplication
    instead of a division (d within an ulp of this one's).
    """
    p = max(p_abs, _pn.ABS_FLOOR)
    d = p / anchor[k, 0] - 1.0
    if abs(d) <= ROOT_REACH:
        return anchor[k, 1] * _root_poly(d, _root_coefs(coef))
    r = _root_exact(p, p_amb, n)
    anchor[k, 0] = p
    anchor[k, 1] = r
    return r


@njit(cache=True)
def _decay(m, scale, inv_scale, coef, anchor, k):
    """exp(-max(m, 0) / scale), the strain term of the Mullins factor, as :func:`_inv_root`:
    e_c exp(-(m - m_c) / scale) by its Taylor series within :data:`DECAY_REACH` of the
    anchor (m_c, e_c), else exactly (and m becomes the anchor)."""
    m = max(m, 0.0)
    d = (m - anchor[k, 0]) * inv_scale
    if abs(d) <= DECAY_REACH:
        return anchor[k, 1] * _decay_poly(d, _decay_coefs(coef))
    e = np.exp(-m / scale)
    anchor[k, 0] = m
    anchor[k, 1] = e
    return e


@njit(cache=True)
def _reciprocals(fp):
    """Per-finger reciprocals of the rates' time and angle scales (divisions hoisted out of
    the steps): 1/J, beta = share/z_y, gamma = (1-share)/z_y, 1/tau_v, 1/tau_m, 1/Theta_f,
    1/tau_rec (0 without recovery), 1/theta_s."""
    n_f = fp.shape[0]
    fd = np.empty((n_f, 8))
    for i in range(n_f):
        zy, share, tr = fp[i, _ZY], fp[i, _SH], fp[i, _TR]
        fd[i, 0] = 1.0 / fp[i, _J]
        fd[i, 1] = share / zy
        fd[i, 2] = (1.0 - share) / zy
        fd[i, 3] = 1.0 / fp[i, _TV]
        fd[i, 4] = 1.0 / fp[i, _TM]
        fd[i, 5] = 1.0 / fp[i, _TF]
        fd[i, 6] = 1.0 / tr if tr > 0 else 0.0
        fd[i, 7] = 1.0 / fp[i, _TS]
    return fd


@njit(cache=True, inline="always")
def _far_lanes(fl, idx, lanes):
    """Gather the lanes whose flag in ``fl`` is set into ``idx`` (branch-free: each lane is
    written and the count advances past the flagged ones); returns their number."""
    n_far = 0
    for ln in range(lanes):
        idx[n_far] = ln
        n_far += 1 if fl[ln] != 0 else 0
    return n_far


@njit(cache=True, inline="always")
def _spread_factors(fp, pidx, j, lc, sk, sc, kap, csc, lanes):
    """The sampled stiffness and damping factors 1 + sigma s xi of pump j's fingers at its
    spreads ``sk``, ``sc`` (model.uncertainty: kappa and the damping's factor)."""
    for i in range(fp.shape[0]):
        if pidx[i] == j:
            sci = fp[i, _SC]
            for ln in range(lanes):
                kap[i, ln] = 1.0 + sk[j, ln] * sci * lc[4 * i, ln]
                csc[i, ln] = 1.0 + sc[j, ln] * sci * lc[4 * i + 1, ln]


#: Samples integrated together, each in its own lane of every working array (lane-last and
#: contiguous), so that the loops over the lanes compile to vector instructions; two blocks
#: of :data:`softtwin.engine.threads.BLOCK` samples are one group (fewer, longer lane loops:
#: measured faster than 128, 192, 384 or 512 lanes on one thread).
LANES = 256


@njit(cache=True, nogil=True, error_model="numpy", fastmath={"contract"})
def physical_run(
    pp, fp, glob, tab, xi, ps, fs, u, goal, hold, gain, dt, n_sub, record, th_rec, pc_rec,
    pl_rec, x_rec, spread, lo, hi, lanes=LANES,
):  # fmt: skip
    """Advance samples lo..hi-1 over every step of the command (in place).

    ``lanes`` samples at a time are integrated side by side, each on its own numbers: the
    lanes only share instructions and every operation is elementwise, so a vector
    instruction gives each lane the bits a scalar one would, and a sample's result does not
    depend on its neighbours, the group's width, the range or the split. The one fast-math
    flag is ``contract`` (a multiply and an add fused into an FMA), which LLVM applies to
    the same operations in the vector body and in the scalar remainder of a lane loop
    (tests/engine/test_physical_speed_paths.py runs widths 1, 5, 8 and :data:`LANES` and
    compares bit for bit). The loops over the lanes have a run-time trip count (``lanes``
    is an argument, not the constant :data:`LANES`): with a constant one LLVM unrolls the
    short loops into scalar code instead of vectorising them.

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
    u, goal : ndarray, (1 or S, P, T)
        Command (rad/s or kPa) and travel goal (rad).
    hold : ndarray, (S, F)
        Upper stop, rad.
    gain : ndarray, (S, F)
        Factor on each finger's torque scale T_p (the between-session gain draw; 1: nominal).
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step.
    record : bool
        Fill the records with the state at the start of every step.
    th_rec, pc_rec, pl_rec, x_rec : ndarray
        theta (S, F, T) rad, chamber (S, F, T) and line (S, P, T) pressure (kPa), motor
        travel (S, P, T) rad.
    spread : ndarray, (S,)
        Largest finger spread, rad, updated.
    lo, hi : int
        Sample range.
    lanes : int, optional
        Samples integrated together (a partial last group: as many as are left).
    """
    n_p, n_f = pp.shape[0], fp.shape[0]
    n_t = u.shape[2]
    h = dt / n_sub
    shared = u.shape[0] == 1
    # a call with fewer samples allocates only as many lanes
    width = min(lanes, max(hi - lo, 1))
    n, p_amb, t_mem = glob[0], glob[1], glob[2]
    inv_mem = 1.0 / t_mem
    floor = _pn.ABS_FLOOR
    # state rows: pump j at 3 j (travel, line, rate memory), finger i at 3 P + 7 i
    # (FINGER_STATE); every working array is (rows, lanes)
    n_y = 3 * n_p + 7 * n_f
    yy = np.empty((n_y, width))
    # the state at the RK4 stages after the first
    y_stage = np.empty((n_y, width))
    kk = np.empty((4, n_y, width))
    # per-lane constants of finger i at 4 i: xi_k, xi_c, torque scale T_p times the gain,
    # upper stop
    lc = np.empty((4 * n_f, width))
    # the sampled stiffness and damping factors of finger i (1 + sigma xi), which change only
    # with the spreads
    kap = np.empty((n_f, width))
    csc = np.empty((n_f, width))
    uk = np.empty((n_p, width))
    gk = np.empty((n_p, width))
    cap = np.empty((n_p, width))
    sk = np.empty((n_p, width))
    sc = np.empty((n_p, width))
    seen = np.empty((n_p, width))
    # the density factors' anchors (pumps, then fingers; the reciprocal of the pressure, so
    # that the series' argument is a multiplication) and the Mullins terms' anchors
    a_p = np.empty((n_p + n_f, width))
    a_r = np.empty((n_p + n_f, width))
    a_m = np.empty((n_f, width))
    a_e = np.empty((n_f, width))
    # scratch: series values, table operands (a series' argument is computed again for the
    # rare lane that leaves its reach rather than stored for every lane)
    rr = np.empty(width)
    ee = np.empty(width)
    flow = np.empty(width)
    vv = np.empty(width)
    seg = np.empty(width, dtype=np.int64)
    wide = np.empty(width)
    lo_th = np.empty(width)
    hi_th = np.empty(width)
    rows = np.empty(width, dtype=np.int64)
    # which series a lane has left (1: density factor, 2: Mullins term, 3: both) and the
    # indices of those lanes, so that the exact pass runs over them alone
    fl = np.empty(width, dtype=np.int64)
    idx = np.empty(width, dtype=np.int64)
    pidx = np.empty(n_f, dtype=np.int64)
    for i in range(n_f):
        pidx[i] = int(fp[i, _PUMP])
    fd = _reciprocals(fp)
    n_k = tab.shape[1]
    ts, tk, tc = tab[0].copy(), tab[1].copy(), tab[2].copy()
    rc = _root_coefs(_root_series(n))
    dc = _decay_coefs(_decay_series())
    for s0 in range(lo, hi, width):
        # a last, partial group runs on as many lanes as it has samples
        L = min(width, hi - s0)
        # every sample starts without anchors, so its numbers do not depend on the others
        for ln in range(L):
            for k in range(n_p + n_f):
                a_p[k, ln] = -1.0
                a_r[k, ln] = 0.0
            for i in range(n_f):
                a_m[i, ln] = -np.inf
                a_e[i, ln] = 0.0
            for j in range(n_p):
                seen[j, ln] = np.nan
            s = s0 + ln
            rows[ln] = 0 if shared else s
            for i in range(n_f):
                lc[4 * i, ln] = xi[s, i, 0]
                lc[4 * i + 1, ln] = xi[s, i, 1]
                lc[4 * i + 2, ln] = fp[i, _TP] * gain[s, i]
                lc[4 * i + 3, ln] = min(fp[i, _TMAX], hold[s, i])
                for c in range(7):
                    yy[3 * n_p + 7 * i + c, ln] = fs[s, i, c]
            for j in range(n_p):
                for c in range(3):
                    yy[3 * j + c, ln] = ps[s, j, c]
            wide[ln] = spread[s]
        for k in range(n_t):
            if record:
                for ln in range(L):
                    s = s0 + ln
                    for i in range(n_f):
                        th_rec[s, i, k] = yy[3 * n_p + 7 * i + 1, ln]
                        pc_rec[s, i, k] = yy[3 * n_p + 7 * i, ln]
                    for j in range(n_p):
                        pl_rec[s, j, k] = yy[3 * j + 1, ln]
                        x_rec[s, j, k] = yy[3 * j, ln]
            for j in range(n_p):
                for ln in range(L):
                    uk[j, ln] = u[rows[ln], j, k]
                    gk[j, ln] = min(max(goal[rows[ln], j, k], 0.0), pp[j, _STROKE])
            for _ in range(n_sub):
                for j in range(n_p):
                    no_lag = pp[j, _REG] != 0.0 and pp[j, _TAU] <= 0
                    for ln in range(L):
                        cap[j, ln] = (gk[j, ln] - yy[3 * j, ln]) / h
                    if no_lag:
                        # a regulator without lag: the substep's slew at its start, exact at
                        # the substep's end; cap carries the slew rate to the rate memory
                        pmax, lim = pp[j, _PMAX], pp[j, _RATE]
                        for ln in range(L):
                            aim = min(max(uk[j, ln], 0.0), pmax) - yy[3 * j + 1, ln]
                            if lim > 0:
                                aim = min(max(aim, -lim * h), lim * h)
                            yy[3 * j + 1, ln] += aim
                            cap[j, ln] = aim / h
                for st in range(4):
                    # the first stage reads the state itself: no copy of it
                    tt = yy if st == 0 else y_stage
                    if st > 0:
                        a = h if st == 3 else h / 2
                        for r in range(n_y):
                            for ln in range(L):
                                tt[r, ln] = yy[r, ln] + a * kk[st - 1, r, ln]
                    # ---- pumps
                    for j in range(n_p):
                        bx, bl, bm = 3 * j, 3 * j + 1, 3 * j + 2
                        if pp[j, _REG] != 0.0:
                            tau, pmax, lim, b = pp[j, _TAU], pp[j, _PMAX], pp[j, _RATE], pp[j, _B]
                            for ln in range(L):
                                rate = 0.0
                                slew = cap[j, ln]
                                if tau > 0:
                                    u_j = min(max(uk[j, ln], 0.0), pmax)
                                    rate = (u_j - tt[bl, ln]) / tau
                                    if lim > 0:
                                        rate = min(max(rate, -lim), lim)
                                    slew = rate
                                kk[st, bx, ln] = 0.0
                                kk[st, bl, ln] = rate
                                sig = abs(slew) / b
                                kk[st, bm, ln] = sig * (sig - tt[bm, ln]) * inv_mem
                        else:
                            al, vl, w0 = pp[j, _AL], pp[j, _VL], pp[j, _W0]
                            inv_stall = 1.0 / pp[j, _STALL]
                            # the first of the pump's fingers writes the sum, the others add
                            first = True
                            for i in range(n_f):
                                if pidx[i] == j:
                                    g_i = fp[i, _G]
                                    bc = 3 * n_p + 7 * i
                                    if first:
                                        for ln in range(L):
                                            flow[ln] = g_i * (tt[bl, ln] - tt[bc, ln])
                                    else:
                                        for ln in range(L):
                                            flow[ln] += g_i * (tt[bl, ln] - tt[bc, ln])
                                    first = False
                            for ln in range(L if first else 0):
                                flow[ln] = 0.0
                            far = 0
                            for ln in range(L):
                                p = max(tt[bl, ln] + p_amb, floor)
                                d = p * a_p[j, ln] - 1.0
                                rr[ln] = a_r[j, ln] * _root_poly(d, rc)
                                code = 0 if abs(d) <= ROOT_REACH else 1
                                fl[ln] = code
                                far += code
                            n_far = _far_lanes(fl, idx, L) if far else 0
                            for q in range(n_far):
                                ln = idx[q]
                                p = max(tt[bl, ln] + p_amb, floor)
                                rr[ln] = _root_exact(p, p_amb, n)
                                a_p[j, ln] = 1.0 / p
                                a_r[j, ln] = rr[ln]
                            for ln in range(L):
                                pl = tt[bl, ln]
                                uj = uk[j, ln]
                                # motor speed under the air's load (model.pneumatics.motor_speed)
                                direction = 1.0 if uj > 0 else (-1.0 if uj < 0 else 0.0)
                                load = 1e3 * pl * al * direction
                                limit = w0 * max(1.0 - load * inv_stall, 0.0)
                                w = direction * min(abs(uj), limit)
                                cj = cap[j, ln]
                                w_up = min(w, max(cj, 0.0))
                                w_dn = max(w, min(cj, 0.0))
                                w = w_up if uj > 0 else (w_dn if uj < 0 else w)
                                vol = vl - al * tt[bx, ln]
                                p_abs = pl + p_amb
                                q = flow[ln] * rr[ln]
                                kk[st, bx, ln] = w
                                kk[st, bl, ln] = n * max(p_abs, floor) * (-q + al * w) / vol
                                sig = abs(w)
                                kk[st, bm, ln] = sig * (sig - tt[bm, ln]) * inv_mem
                        # the spreads at the pump's rate memory, shared by its fingers (as
                        # model.uncertainty.sigma_at: the segment's ends chosen by selects)
                        if n_k == 1:
                            for ln in range(L):
                                sk[j, ln] = tk[0]
                                sc[j, ln] = tc[0]
                            _spread_factors(fp, pidx, j, lc, sk, sc, kap, csc, L)
                            continue
                        # a pure function of the rate memory, which stands still while the
                        # motor does: looked up again only when a lane's memory has moved
                        moved = 0
                        for ln in range(L):
                            v = abs(tt[bm, ln])
                            vv[ln] = v
                            moved += 0 if v == seen[j, ln] else 1
                        if moved == 0:
                            continue
                        for ln in range(L):
                            seen[j, ln] = vv[ln]
                            seg[ln] = 1
                        for m in range(2, n_k):
                            t_lo = ts[m - 1]
                            for ln in range(L):
                                seg[ln] += 1 if vv[ln] > t_lo else 0
                        ts0, tsl = ts[0], ts[n_k - 1]
                        tk0, tkl, tc0, tcl = tk[0], tk[n_k - 1], tc[0], tc[n_k - 1]
                        for ln in range(L):
                            v = vv[ln]
                            m = seg[ln]
                            t = (v - ts[m - 1]) / (ts[m] - ts[m - 1])
                            vk = tk[m - 1] + (tk[m] - tk[m - 1]) * t
                            vc = tc[m - 1] + (tc[m] - tc[m - 1]) * t
                            below = v < ts0
                            vk = max(vk, 0.0) if below else vk
                            vc = max(vc, 0.0) if below else vc
                            at0 = (not below) and v <= ts0
                            vk = tk0 if at0 else vk
                            vc = tc0 if at0 else vc
                            top_end = (not below) and (not at0) and v >= tsl
                            sk[j, ln] = tkl if top_end else vk
                            sc[j, ln] = tcl if top_end else vc
                        _spread_factors(fp, pidx, j, lc, sk, sc, kap, csc, L)
                    # ---- fingers
                    for i in range(n_f):
                        j = pidx[i]
                        b0 = 3 * n_p + 7 * i
                        bl = 3 * j + 1
                        ts_i, inv_ts = fp[i, _TS], fd[i, 7]
                        # the density and Mullins factors by their series, then exp and log
                        # only where a lane is far from its anchor
                        far = 0
                        for ln in range(L):
                            p = max(tt[b0, ln] + p_amb, floor)
                            d = p * a_p[n_p + i, ln] - 1.0
                            rr[ln] = a_r[n_p + i, ln] * _root_poly(d, rc)
                            m = max(tt[b0 + 5, ln], 0.0)
                            e = (m - a_m[i, ln]) * inv_ts
                            ee[ln] = a_e[i, ln] * _decay_poly(e, dc)
                            code = (0 if abs(d) <= ROOT_REACH else 1) + (
                                0 if abs(e) <= DECAY_REACH else 2
                            )
                            fl[ln] = code
                            far += code
                        n_far = _far_lanes(fl, idx, L) if far else 0
                        for q in range(n_far):
                            ln = idx[q]
                            code = fl[ln]
                            if code & 1:
                                p = max(tt[b0, ln] + p_amb, floor)
                                rr[ln] = _root_exact(p, p_amb, n)
                                a_p[n_p + i, ln] = 1.0 / p
                                a_r[n_p + i, ln] = rr[ln]
                            if code & 2:
                                m = max(tt[b0 + 5, ln], 0.0)
                                ee[ln] = np.exp(-m / ts_i)
                                a_m[i, ln] = m
                                a_e[i, ln] = ee[ln]
                        g_i, gl_i = fp[i, _G], fp[i, _GL]
                        vc, dv = fp[i, _VC], fp[i, _DV]
                        c_i, d1, dci = fp[i, _C], fp[i, _D1], fp[i, _DC]
                        cu_i = fp[i, _CU]
                        ke, kh, kv = fp[i, _KE], fp[i, _KH], fp[i, _KV]
                        inv_j, beta, gamma = fd[i, 0], fd[i, 1], fd[i, 2]
                        inv_tv, inv_tm, inv_tf, inv_tr = fd[i, 3], fd[i, 4], fd[i, 5], fd[i, 6]
                        # two loops over the lanes (one loop with all the rates measured
                        # slower); the first applies the stop's velocity rule and the second
                        # reads the velocity it leaves as theta's rate
                        for ln in range(L):
                            pc, th, om = tt[b0, ln], tt[b0 + 1, ln], tt[b0 + 2, ln]
                            # no velocity into a stop the finger rests on
                            # (model.mechanics.stop_constraint)
                            tp_i = lc[4 * i + 3, ln]
                            om = min(om, 0.0) if th >= tp_i else om
                            om = max(om, 0.0) if th <= 0.0 else om
                            q = g_i * (tt[bl, ln] - pc) - gl_i * pc
                            p_abs = pc + p_amb
                            q_c = q * rr[ln]
                            vol = vc + dv * th
                            kk[st, b0, ln] = n * max(p_abs, floor) * (q_c - dv * om) / vol
                            kk[st, b0 + 1, ln] = om
                        for ln in range(L):
                            pc, th, om = tt[b0, ln], tt[b0 + 1, ln], kk[st, b0 + 1, ln]
                            z = tt[b0 + 3, ln]
                            thv, f = tt[b0 + 4, ln], tt[b0 + 6, ln]
                            tp_i = lc[4 * i + 3, ln]
                            up = th >= tp_i
                            down = th <= 0.0
                            kappa = kap[i, ln]
                            # the damping while the finger unbends, a select
                            # (model.mechanics.finger_damping)
                            c_w = cu_i if om < 0.0 else c_i
                            c_s = c_w * csc[i, ln]
                            # the Mullins factor and the cyclic part's aim share one exponential
                            # (the expressions of model.material.mullins_factor and
                            # cyclic_rate, in their order)
                            frac = 1.0 - ee[ln]
                            s = (1.0 - d1 * frac - f) * kappa
                            tq = s * (ke * th + kh * z + kv * (th - thv))
                            acc = (lc[4 * i + 2, ln] * pc - tq - c_s * om) * inv_j
                            # held on a stop while pushed into it
                            # (model.mechanics.held_acceleration)
                            rest = om == 0.0
                            acc = min(acc, 0.0) if (rest & up) else acc
                            acc = max(acc, 0.0) if (rest & down) else acc
                            kk[st, b0 + 2, ln] = acc
                            m = tt[b0 + 5, ln]
                            kk[st, b0 + 3, ln] = om - (beta * abs(om) * z + gamma * om * abs(z))
                            kk[st, b0 + 4, ln] = (th - thv) * inv_tv
                            gap = th - m
                            kk[st, b0 + 5, ln] = max(gap, 0.0) * inv_tm + min(gap, 0.0) * inv_tr
                            kk[st, b0 + 6, ln] = abs(om) * (dci * frac - f) * inv_tf - f * inv_tr
                h6 = h / 6
                for r in range(n_y):
                    for ln in range(L):
                        yy[r, ln] += h6 * (
                            kk[0, r, ln] + 2 * kk[1, r, ln] + 2 * kk[2, r, ln] + kk[3, r, ln]
                        )
                for j in range(n_p):
                    stroke = pp[j, _STROKE]
                    for ln in range(L):
                        yy[3 * j, ln] = min(max(yy[3 * j, ln], 0.0), stroke)
                for ln in range(L):
                    lo_th[ln] = np.inf
                    hi_th[ln] = -np.inf
                # the stores below that may leave a value unchanged add 0.0 (which turns only
                # -0.0 into 0.0): a value the compiler cannot prove unchanged gets a plain
                # vector store, where a select with the old value becomes a masked store,
                # slow on some processors (AMD's vmaskmovpd)
                for i in range(n_f):
                    b0 = 3 * n_p + 7 * i
                    for ln in range(L):
                        th, om = yy[b0 + 1, ln], yy[b0 + 2, ln]
                        tp_i = lc[4 * i + 3, ln]
                        stop = ((th >= tp_i) & (om > 0)) | ((th <= 0.0) & (om < 0))
                        yy[b0 + 2, ln] = (0.0 if stop else om) + 0.0
                        th = min(max(th, 0.0), tp_i)
                        yy[b0 + 1, ln] = th
                        lo_th[ln] = min(lo_th[ln], th) + 0.0
                        hi_th[ln] = max(hi_th[ln], th) + 0.0
                for ln in range(L):
                    wide[ln] = max(wide[ln], hi_th[ln] - lo_th[ln]) + 0.0
        for ln in range(L):
            s = s0 + ln
            spread[s] = wide[ln]
            for j in range(n_p):
                for c in range(3):
                    ps[s, j, c] = yy[3 * j + c, ln]
            for i in range(n_f):
                for c in range(7):
                    fs[s, i, c] = yy[3 * n_p + 7 * i + c, ln]


@dataclass
class PhysicalState:
    """State of a batch on the physical tier, advanced in place by :func:`physical_advance`.

    Attributes
    ----------
    pump : ndarray, (S, P, 3)
        Travel (rad), line pressure (kPa), rate memory (rad/s) (:data:`PUMP_STATE`).
    finger : ndarray, (S, F, 7)
        Chamber pressure (kPa), theta (rad), omega (rad/s), z (rad), theta_v (rad), strain
        memory (rad), cyclic softening (:data:`FINGER_STATE`).
    spread : ndarray, (S,)
        Largest finger spread so far, rad.
    """

    pump: np.ndarray
    finger: np.ndarray
    spread: np.ndarray

    @classmethod
    def initial(cls, n: int, arrays: PhysicalArrays) -> PhysicalState:
        """A fresh batch at rest: zero travel, ambient air, straight unsoftened fingers.

        Parameters
        ----------
        n : int
            Samples.
        arrays : PhysicalArrays
            The tier's parameters.

        Returns
        -------
        PhysicalState
        """
        return cls(
            np.zeros((n, arrays.n_pumps, 3)), np.zeros((n, arrays.n_fingers, 7)), np.zeros(n)
        )

    @property
    def theta(self) -> np.ndarray:
        """Angles (S, F), rad (a view)."""
        return self.finger[..., 1]


def _args(arrays: PhysicalArrays):
    glob = np.array([arrays.n, arrays.p_amb, arrays.travel_memory])
    tab = np.ascontiguousarray(
        np.stack([arrays.table_speed, arrays.table_sigma_k, arrays.table_sigma_c])
    )
    return np.ascontiguousarray(arrays.pump), np.ascontiguousarray(arrays.finger), glob, tab


def physical_advance(
    arrays: PhysicalArrays,
    xi: np.ndarray,
    state: PhysicalState,
    u: np.ndarray,
    goal: np.ndarray,
    dt: float,
    n_sub: int,
    *,
    hold: np.ndarray | None = None,
    gain: np.ndarray | None = None,
    record: bool = False,
    backend: str = "numba",
):
    """Advance a batch over T steps of a command (the physical tier's step API).

    Parameters
    ----------
    arrays : PhysicalArrays
        The tier's parameters.
    xi : ndarray, (S, F, 2)
        Standard normal draws of the samples (zeros: the nominal twin).
    state : PhysicalState
        Advanced in place.
    u : ndarray, (1 or S, P, T)
        Motor speed, rad/s (syringe pumps) or set point, kPa (regulators), per step.
    goal : ndarray, (1 or S, P, T)
        Travel goal, rad: a syringe stops there.
    dt : float
        Output step, s.
    n_sub : int
        RK4 substeps per step (:func:`softtwin.model.mechanics.physical_substeps`).
    hold : ndarray, (S, F), optional
        Upper stop per sample and finger, rad (an object holding the finger); default none.
    gain : ndarray, (S, F), optional
        Factor on each finger's torque scale T_p per sample (the between-session gain draw of
        ``uncertainty.sigma_gain``); default 1.
    record : bool, optional
        Return the records.
    backend : str, optional
        "numba" (compiled kernel) or "numpy" (reference).

    Returns
    -------
    theta, p_chamber, p_line, travel : ndarray or None
        With ``record``: (S, F, T) rad, (S, F, T) kPa, (S, P, T) kPa and (S, P, T) rad at the
        start of each step; else None.
    """
    n_s = state.pump.shape[0]
    u = np.asarray(u, dtype=float)
    goal = np.asarray(goal, dtype=float)
    lead = max(u.shape[0], goal.shape[0])
    u = np.ascontiguousarray(np.broadcast_to(u, (lead, *u.shape[1:])))
    goal = np.ascontiguousarray(np.broadcast_to(goal, (lead, *goal.shape[1:])))
    n_t = u.shape[2]
    if hold is None:
        hold = np.full((n_s, arrays.n_fingers), np.inf)
    hold = np.ascontiguousarray(np.broadcast_to(hold, (n_s, arrays.n_fingers)), dtype=float)
    if gain is None:
        gain = np.ones((n_s, arrays.n_fingers))
    gain = np.ascontiguousarray(np.broadcast_to(gain, (n_s, arrays.n_fingers)), dtype=float)
    xi = np.ascontiguousarray(xi, dtype=float)
    shape_t = n_t if record else 0
    rec = (
        np.zeros((n_s, arrays.n_fingers, shape_t)),
        np.zeros((n_s, arrays.n_fingers, shape_t)),
        np.zeros((n_s, arrays.n_pumps, shape_t)),
        np.zeros((n_s, arrays.n_pumps, shape_t)),
    )
    pp, fp, glob, tab = _args(arrays)
    if backend == "numpy":
        from softtwin.engine.physical_reference import physical_rollout_reference

        physical_rollout_reference(
            pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, gain, float(dt),
            int(n_sub), bool(record), rec, state.spread,
        )  # fmt: skip
    elif backend == "numba":

        def job(blk_lo: int, blk_hi: int) -> None:
            physical_run(
                pp, fp, glob, tab, xi, state.pump, state.finger, u, goal, hold, gain,
                float(dt), int(n_sub), bool(record), *rec, state.spread, blk_lo * BLOCK,
                min(blk_hi * BLOCK, n_s), LANES,
            )  # fmt: skip

        run_blocks(n_s, n_t, job)
    else:
        raise ValueError(f"backend={backend!r}: allowed: numba, numpy")
    return rec if record else (None, None, None, None)
