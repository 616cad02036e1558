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
7. Contact (only with an object, see :mod:`softtwin.contact` and docs/contact.md): when a
   finger or the palm may reach the object within the substep, steps 4-5 are replaced, for that
   sample, by micro-steps in which each finger's RK4 step carries its normal contact torque
   Q / J at every stage (the object held still) and then the fingers' bending speeds and the
   object's velocity are solved together, implicitly in friction; otherwise the object moves
   freely (gravity, support). Far from the object a sample takes exactly the steps above.

All config values are arguments, never compile-time constants, so no config recompiles.

How it is made fast (none of this changes the algorithm above):

* Samples are processed in blocks of :data:`BLOCK`. Inside a block the state is held
  structure-of-arrays in one scratch buffer (rows padded so that they do not share L1 cache
  sets), and each stage is a branch-free loop over the block's samples that LLVM vectorises;
  nothing is allocated inside the time loop. What changes rarely (completed cycles, the
  softening cache) is updated in the state arrays themselves rather than copied in and out.
  The kernel releases the GIL; :func:`rollout_blocks` advances a range of blocks, so that the
  driver (:func:`softtwin.engine.rollout.advance`) and the vector environment run disjoint
  ranges of a large batch on several threads.
* The sampled zeta, wn and the softening factor change only when a pump's speed or direction
  or a finger's cycle count changes; they are recomputed then, not at every substep. The
  spread table is looked up with the segments' slopes computed once per call, the arithmetic
  of :func:`numpy.interp` (so the reference's numbers, bit for bit).
* When the motor runs or stands for a whole substep, the two RK4 pieces of step 4 reduce to
  one (the other has length zero), so the common case is a single RK4 step; the general split
  is taken only by the samples whose motor stops inside the substep.
* A linear finger (k2 = k3 = 0) takes RK4 steps without the nonlinear stiffness terms, which
  are exactly zero for it (the same numbers, fewer operations).
* For a linear finger (k2 = k3 = 0) whose parameters have not changed for two substeps, in a
  call long enough to pay for it, the RK4 step is a fixed linear map of (theta, omega, p, w)
  as long as the pressure stays inside [0, max_pressure]. The kernel obtains that map by
  applying the same RK4 step to the four unit inputs and then applies it with eight
  multiply-adds: it is the RK4 recurrence rearranged, equal to step-by-step RK4 to rounding
  (about 1e-15 rad).
* When all samples of a block share one motor command (``w_cmd`` and ``goal`` of leading size
  1) and start from the same pump state, the pump is computed once per block.
* The softening factor is kept between calls in ``soft`` together with the cycle count it was
  computed at (``soft_key``), so stepping an environment does not evaluate an exponential per
  finger and step; a key that differs from the state's count is simply recomputed.
* A store that may leave an element as it was (``x[b] = max(x[b], y)``, ``x[b] = a if c else
  x[b]``) reads the old value first and adds 0.0 to what it stores. Otherwise the code generator
  turns the select and store into a masked store (``vmaskmovpd``), which is slow on AMD's Zen
  cores; an added 0.0 differs from the old value only for -0.0, so it gets a blend and a plain
  store. Only -0.0 becomes +0.0, in flags, spreads and damping terms where the sign of a zero
  changes no result.

A sample's result depends only on its own inputs and state, never on the other samples of the
batch, the block it falls in or the thread count (no fastmath, no sums across samples).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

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
    OBJ_VX,
    OBJ_VY,
    OBJ_VZ,
    OBJ_X,
    OBJ_Y,
    OBJ_Z,
    OBJ_ZB,
    REC_X,
    REC_Y,
    REC_Z,
    REC_ZB,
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
from softtwin.model.uncertainty import XI_WN, XI_ZETA

__all__ = [
    "rollout_kernel",
    "rollout_blocks",
    "rollout_kernel_contact",
    "BLOCK",
    "ZETA_FLOOR_FRACTION",
    "WN_FLOOR_FRACTION",
]

#: Samples per block (the unit of vectorisation). 128 rather than 64: a stage's fixed cost per
#: block weighs less (one control period of 4096 grippers on one thread, rows padded: about
#: 475 us with 64, 450 with 128, about the same with 256 or 512).
BLOCK = 128
#: Padding of each scratch row, in entries: rows a power of two apart in memory share L1 cache
#: sets (unpadded blocks of 256 made a one-period call 40% slower).
_PAD = 8
#: Substeps with unchanged parameters before a linear finger switches to its RK4 map.
MAP_AFTER = 2
#: Shortest call (in substeps) in which the RK4 maps are used.
MAP_MIN_SUBSTEPS = 16

# rows of the per-finger scratch (row, finger, sample); the completed cycles and the softening
# cache are updated in the state arrays themselves (they change rarely: no copy in and out)
_TH, _OM, _NE, _AR, _CD, _KS, _XZ, _XW, _STB, _MOK, _DN, _THN, _OMN = range(13)
# the softening factors of the block's samples, copied when their parameters are recomputed
_SF = 21
# the RK4 map of a linear finger: theta' = M0 th + M1 om + M2 p + M3 w in the four rows from
# _M_TH, omega' = M4 th + M5 om + M6 p + M7 w in the four from _M_OM; the columns follow the
# unit inputs _U_TH, _U_OM, _U_P, _U_W
_M_TH = 13
_M_OM = 17
_U_TH, _U_OM, _U_P, _U_W = range(4)
_N_FROWS = 22
# rows of the per-pump scratch (row, pump, sample)
_PH, _PR, _P0, _DI, _VL, _TA, _WE, _PM, _P1, _OKP, _UNI, _PS, _SZ, _SW, _WC, _GC = range(16)
_N_PROWS = 16
# rows of a contact block's per-sample scratch (row, max(F, P)): the rows from _C_FN to _C_OM0
# are :func:`_contact_substep`'s own (each finger's contact at a micro-step's start, the bending
# speeds predicted, solved and at the start, the friction work), the rest carry one sample's
# finger coefficients, pump motion and finger state into it
(
    _C_FN,
    _C_UX,
    _C_UY,
    _C_JN,
    _C_JT,
    _C_D,
    _C_OM_STAR,
    _C_OM_NEW,
    _C_WORK,
    _C_OM0,
    _C_A0,
    _C_CD,
    _C_KS,
    _C_W,
    _C_TAU,
    _C_P0,
    _C_TH,
    _C_OM,
) = range(18)
_N_CROWS = 18


@njit(cache=True)
def _pressure_free(p0, w, b, inv_tau, t):
    """Pressure after t seconds at motor speed w from p0, before clipping, kPa."""
    if inv_tau == 0.0:
        return p0 + b * w * t
    # p0 + (p_inf - p0) (1 - exp(-t / tau)) with expm1: exact as tau grows (no-leak limit)
    return p0 - (b * w / inv_tau - p0) * math.expm1(-t * inv_tau)


@njit(cache=True)
def _pressure(p0, w, b, inv_tau, pmax, t):
    return min(max(_pressure_free(p0, w, b, inv_tau, t), 0.0), pmax)


@njit(cache=True)
def _acc(th, om, pf, a0, c_damp, k_stiff, k2, k3):
    return a0 * pf - c_damp * om - k_stiff * th * (1.0 + k2 * th + k3 * th * th)


@njit(cache=True)
def _rk4p(th, om, u, p0, pm, p1, a0, c_damp, k_stiff, k2, k3):
    """One RK4 step of length u > 0 given the pressure at its start, middle and end."""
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


@njit(cache=True)
def _acc_linear(th, om, pf, a0, c_damp, k_stiff):
    """:func:`_acc` for k2 = k3 = 0, the same value bit for bit (k th (1 + 0 + 0) = k th)."""
    return a0 * pf - c_damp * om - k_stiff * th


@njit(cache=True)
def _rk4p_linear(th, om, u, p0, pm, p1, a0, c_damp, k_stiff):
    """:func:`_rk4p` for a linear finger (k2 = k3 = 0): the same steps, four fewer products a
    stage. Callers choose it outside their loops over samples (a choice inside would stop LLVM
    from vectorising them)."""
    hu = 0.5 * u
    k1t = om
    k1o = _acc_linear(th, om, p0, a0, c_damp, k_stiff)
    k2t = om + hu * k1o
    k2o = _acc_linear(th + hu * k1t, om + hu * k1o, pm, a0, c_damp, k_stiff)
    k3t = om + hu * k2o
    k3o = _acc_linear(th + hu * k2t, om + hu * k2o, pm, a0, c_damp, k_stiff)
    k4t = om + u * k3o
    k4o = _acc_linear(th + u * k3t, om + u * k3o, p1, a0, c_damp, k_stiff)
    th_new = th + u / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    om_new = om + u / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    return th_new, om_new


@njit(cache=True)
def _rk4(th, om, u, p0, w, b, inv_tau, pmax, a0, c_damp, k_stiff, k2, k3):
    """RK4 over u >= 0 at motor speed w from pressure p0 (identity for u = 0)."""
    if u <= 0.0:
        return th, om
    pm = _pressure(p0, w, b, inv_tau, pmax, 0.5 * u)
    p1 = _pressure(p0, w, b, inv_tau, pmax, u)
    if k2 == 0.0 and k3 == 0.0:
        return _rk4p_linear(th, om, u, p0, pm, p1, a0, c_damp, k_stiff)
    return _rk4p(th, om, u, p0, pm, p1, a0, c_damp, k_stiff, k2, k3)


@njit(cache=True)
def _finish(th, om, ar, tmax, thr, thr_lo):
    """Hard stops and cycle counting after a substep: (theta, omega, armed, completed)."""
    om = max(om, 0.0) if th <= 0.0 else (min(om, 0.0) if th >= tmax else om)
    th = min(max(th, 0.0), tmax)
    done = 1.0 if (ar == 1.0 and th < thr_lo) else 0.0
    ar = 1.0 if (ar == 0.0 and th > thr) else ar - done
    return th, om, ar, done


@njit(cache=True)
def _motion(w, g, ph, stj, h):
    """Time the motor moves within a substep, s (it stops at the goal or a stroke end)."""
    room = (min(g, stj) - ph) if w > 0.0 else (ph - max(g, 0.0))
    aw = abs(w)
    return min(max(room / aw, 0.0), h) if aw > 0.0 else 0.0


@njit(cache=True)
def _pump(w, g, ph, p0, vl, di, stj, bj, itj, pmj, h):
    """One pump over one substep; returns (tau, w_eff, v_last, direction, changed, p_mid_h,
    p_end_h, map_ok, p_new, phi_new): w_eff is w while moving else 0, p_mid_h and p_end_h the
    pressure at h/2 and h of a whole-substep RK4 step, map_ok whether that step is one of the
    RK4 map's (motor runs or stands all the substep, pressure unclipped)."""
    t = _motion(w, g, ph, stj, h)
    moving = t > 0.0
    aw = abs(w)
    sg = 1.0 if w > 0.0 else -1.0
    changed = 1.0 if (moving and (vl != aw or di != sg)) else 0.0
    vl = aw if moving else vl
    di = sg if moving else di
    we = w if moving else 0.0
    pm_raw = _pressure_free(p0, we, bj, itj, 0.5 * h)
    p1_raw = _pressure_free(p0, we, bj, itj, h)
    pm = min(max(pm_raw, 0.0), pmj)
    p1 = min(max(p1_raw, 0.0), pmj)
    uni = t == 0.0 or t == h
    inside = pm_raw == pm and p1_raw == p1 and p0 >= 0.0 and p0 <= pmj
    ok = 1.0 if (uni and inside) else 0.0
    p_mid = _pressure(p0, we, bj, itj, pmj, t)
    p_new = _pressure(p_mid, 0.0, bj, itj, pmj, h - t)
    return t, we, vl, di, changed, pm, p1, ok, 1.0 if uni else 0.0, p_new, ph + we * t


@njit(cache=True)
def _params(z_nom, sz, sw, c, xz, xw, wn_nom, soft):
    """(2 zeta wn, s wn^2) of a sampled finger."""
    zeta = max(z_nom + sz * c * xz, ZETA_FLOOR_FRACTION * z_nom)
    wn = max(wn_nom + sw * c * xw, WN_FLOOR_FRACTION * wn_nom)
    return 2.0 * zeta * wn, soft * wn * wn


@njit(cache=True)
def _apply_map(m0, m1, m2, m3, m4, m5, m6, m7, th, om, p0, w):
    """The RK4 map of a linear finger over one substep: (theta, omega) after it."""
    return m0 * th + m1 * om + m2 * p0 + m3 * w, m4 * th + m5 * om + m6 * p0 + m7 * w


@njit(cache=True)
def _table_slopes(tab_v, tab_s, out):
    """out[m] = slope of the table's segment m (m < K - 1), as numpy.interp computes it."""
    for m in range(tab_v.shape[0] - 1):
        out[m] = (tab_s[m + 1] - tab_s[m]) / (tab_v[m + 1] - tab_v[m])


@njit(cache=True)
def _sigma_rows(v, out_z, out_w, n, tab_v, tab_sz, tab_sw, slope_z, slope_w, idx):
    """out_z[b], out_w[b] = spreads of zeta and wn at speed v[b] from the table (linear inside,
    extrapolated below and floored at 0, flat above), for b < n: inside the table the numbers
    of :func:`numpy.interp` (the reference's), bit for bit, from the segments' slopes
    ``slope_z``, ``slope_w`` (:func:`_table_slopes`).

    Segment by segment rather than by a per-sample segment index: a pass per segment m takes
    that segment's value where ``v[b] >= tab_v[m]`` (m >= 1; segment 0 first for all), which
    leaves each sample with the value of the last segment starting at or below it, the segment
    numpy.interp uses. The passes read the table as constants (no gathers), so they vectorise;
    ``idx`` is unused."""
    k = tab_v.shape[0]
    if k < 2:
        for b in range(n):
            out_z[b] = tab_sz[0]
            out_w[b] = tab_sw[0]
        return
    for m in range(k - 1):
        vm, zm, wm, sz, sw = tab_v[m], tab_sz[m], tab_sw[m], slope_z[m], slope_w[m]
        for b in range(n):
            x = v[b]
            at = x == vm  # numpy.interp takes the table's value there
            z = zm if at else sz * (x - vm) + zm
            w = wm if at else sw * (x - vm) + wm
            take = m == 0 or x >= vm
            oz, ow = out_z[b], out_w[b]
            out_z[b] = (z if take else oz) + 0.0
            out_w[b] = (w if take else ow) + 0.0
    v_lo, v_hi = tab_v[0], tab_v[k - 1]
    z0, w0, below_z, below_w = tab_sz[0], tab_sw[0], slope_z[0], slope_w[0]
    z_top, w_top = tab_sz[k - 1], tab_sw[k - 1]
    for b in range(n):
        x = v[b]
        z_below = max(z0 + below_z * (x - v_lo), 0.0)
        w_below = max(w0 + below_w * (x - v_lo), 0.0)
        oz = z_top if x >= v_hi else out_z[b]
        ow = w_top if x >= v_hi else out_w[b]
        oz = z_below if x < v_lo else oz
        ow = w_below if x < v_lo else ow
        out_z[b] = oz + 0.0
        out_w[b] = ow + 0.0


@njit(cache=True)
def _any_set(flags, n):
    c = 0
    for b in range(n):
        c += 1 if flags[b] == 1.0 else 0
    return c > 0


@njit(cache=True)
def _stage(
    th,
    om,
    pf,
    a0,
    c_damp,
    k_stiff,
    k2,
    k3,
    lay_i,
    inv_j,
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
):
    """One RK4 stage of the finger equation with the normal contact torque: (Q, Fx, Fy, acc)."""
    fn, ux, uy, jn, _jt, _d = finger_contact(
        lay_i[LAY_BX],
        lay_i[LAY_BY],
        lay_i[LAY_DX],
        lay_i[LAY_DY],
        lay_i[LAY_NX],
        lay_i[LAY_NY],
        lay_i[LAY_SIGMA],
        lay_i[LAY_LENGTH],
        lay_i[LAY_RADIUS],
        th,
        om,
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
    q = -fn * jn
    return q, fn * ux, fn * uy, _acc(th, om, pf, a0, c_damp, k_stiff, k2, k3) + q * inv_j


@njit(cache=True)
def _rk4_contact(
    th,
    om,
    u,
    p0,
    w,
    b,
    inv_tau,
    pmax,
    a0,
    c_damp,
    k_stiff,
    k2,
    k3,
    lay_i,
    inv_j,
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
):
    """:func:`_rk4` with the normal contact torque Q / J at every stage, the object held still.

    Returns (theta, omega, impulse_x, impulse_y, work): the impulse (N s) of the finger's normal
    force on the object and the work (J) of the contact torque on the finger over the step, both
    with the RK4 weights.
    """
    if u <= 0.0:
        return th, om, 0.0, 0.0, 0.0
    pm = _pressure(p0, w, b, inv_tau, pmax, 0.5 * u)
    p1 = _pressure(p0, w, b, inv_tau, pmax, u)
    hu = 0.5 * u
    q1, f1x, f1y, k1o = _stage(
        th,
        om,
        p0,
        a0,
        c_damp,
        k_stiff,
        k2,
        k3,
        lay_i,
        inv_j,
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
    k1t = om
    k2t = om + hu * k1o
    q2, f2x, f2y, k2o = _stage(
        th + hu * k1t,
        k2t,
        pm,
        a0,
        c_damp,
        k_stiff,
        k2,
        k3,
        lay_i,
        inv_j,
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
    k3t = om + hu * k2o
    q3, f3x, f3y, k3o = _stage(
        th + hu * k2t,
        k3t,
        pm,
        a0,
        c_damp,
        k_stiff,
        k2,
        k3,
        lay_i,
        inv_j,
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
    k4t = om + u * k3o
    q4, f4x, f4y, k4o = _stage(
        th + u * k3t,
        k4t,
        p1,
        a0,
        c_damp,
        k_stiff,
        k2,
        k3,
        lay_i,
        inv_j,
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
    g = u / 6.0
    th_new = th + g * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    om_new = om + g * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    ix = g * (f1x + 2.0 * f2x + 2.0 * f3x + f4x)
    iy = g * (f1y + 2.0 * f2y + 2.0 * f3y + f4y)
    work = g * (q1 * k1t + 2.0 * q2 * k2t + 2.0 * q3 * k3t + q4 * k4t)
    return th_new, om_new, ix, iy, work


@njit(cache=True)
def _contact_near(theta_s, omega_s, obj_s, lay, obj_par, h):
    """True when a finger's surface or the palm may reach the object within this substep."""
    shape = int(obj_par[OBJP_SHAPE])
    speed = math.sqrt(obj_s[OBJ_VX] * obj_s[OBJ_VX] + obj_s[OBJ_VY] * obj_s[OBJ_VY])
    w_fast = 0.0
    reach = 0.0
    for i in range(lay.shape[0]):
        w_fast = max(w_fast, abs(omega_s[i]))
        reach = max(reach, lay[i, LAY_LENGTH] + lay[i, LAY_RADIUS])
    margin = 2.0 * h * (speed + w_fast * reach) + NEAR_ABS
    if obj_par[OBJP_PALM] > 0.0:
        _f, d, _r = palm_contact(
            obj_s[OBJ_Y],
            obj_s[OBJ_VY],
            shape,
            obj_par[OBJP_RADIUS],
            obj_par[OBJP_COS_A],
            obj_par[OBJP_SIN_A],
            obj_par[OBJP_HX],
            obj_par[OBJP_HY],
            obj_par[OBJP_PALM_Y],
            1.0,
            0.0,
        )
        if -d < margin:
            return True
    for i in range(lay.shape[0]):
        gap = surface_gap(
            lay[i, LAY_BX],
            lay[i, LAY_BY],
            lay[i, LAY_DX],
            lay[i, LAY_DY],
            lay[i, LAY_NX],
            lay[i, LAY_NY],
            lay[i, LAY_LENGTH],
            lay[i, LAY_RADIUS],
            theta_s[i],
            shape,
            obj_s[OBJ_X],
            obj_s[OBJ_Y],
            obj_par[OBJP_RADIUS],
            obj_par[OBJP_COS_A],
            obj_par[OBJP_SIN_A],
            obj_par[OBJP_HX],
            obj_par[OBJP_HY],
        )
        if gap < margin:
            return True
    return False


@njit(cache=True)
def _contact_substep(
    h,
    n_cap,
    vbz,
    w_s,
    tau,
    p_s,
    fa0,
    fcd,
    fks,
    pump_of,
    theta_max,
    k2,
    k3,
    B,
    max_pressure,
    inv_tau_leak,
    theta_s,
    omega_s,
    lay,
    inv_j,
    obj_par,
    obj_s,
    cforce_s,
    cmax_s,
    cwork_s,
    scratch,
    svec,
    sm,
):
    """Advance one sample's fingers and object over a substep ``h`` in contact micro-steps.

    ``w_s`` (P,) motor speeds, ``tau`` (P,) how long each motor runs in the substep, ``p_s``
    (P,) pressures at its start; ``fa0``, ``fcd``, ``fks`` (F,) each finger's input gain,
    damping and stiffness coefficients. Finger and object state are updated in place; hard
    stops apply after every micro-step. Scratch: rows ``_C_FN`` .. ``_C_OM0`` of ``scratch``
    (.., >= F), ``svec`` (SOLVE_VECTOR_ROWS, F+3), ``sm`` (SOLVE_MATRIX_ROWS, F+3, F+3).
    """
    n_f = theta_s.shape[0]
    shape = int(obj_par[OBJP_SHAPE])
    radius, ca, sa = obj_par[OBJP_RADIUS], obj_par[OBJP_COS_A], obj_par[OBJP_SIN_A]
    hx, hy = obj_par[OBJP_HX], obj_par[OBJP_HY]
    inv_m, mass, kc, lam, mu, eps = (
        obj_par[OBJP_INV_MASS],
        obj_par[OBJP_MASS],
        obj_par[OBJP_K],
        obj_par[OBJP_LAM],
        obj_par[OBJP_MU],
        obj_par[OBJP_EPS],
    )
    grav, mu_s = obj_par[OBJP_GRAVITY], obj_par[OBJP_SUPPORT_MU]
    palm, palm_y = obj_par[OBJP_PALM], obj_par[OBJP_PALM_Y]
    fn = scratch[_C_FN, :n_f]
    ux = scratch[_C_UX, :n_f]
    uy = scratch[_C_UY, :n_f]
    jn = scratch[_C_JN, :n_f]
    jt = scratch[_C_JT, :n_f]
    dd = scratch[_C_D, :n_f]
    om_star = scratch[_C_OM_STAR, :n_f]
    om_new = scratch[_C_OM_NEW, :n_f]
    wk = scratch[_C_WORK, :n_f]
    om0 = scratch[_C_OM0, :n_f]

    f_now = 0.0
    inv_j_max = 0.0
    len_max = 0.0
    for i in range(n_f):
        f_now = max(f_now, cforce_s[i])
        inv_j_max = max(inv_j_max, inv_j[i])
        len_max = max(len_max, lay[i, LAY_LENGTH])
    n_sub = contact_substeps(f_now, n_f, kc, lam, inv_m, inv_j_max, len_max, h, n_cap)
    u = h / n_sub
    for m in range(n_sub):
        t0 = m * u
        ox, oy, ovx, ovy = obj_s[OBJ_X], obj_s[OBJ_Y], obj_s[OBJ_VX], obj_s[OBJ_VY]
        for i in range(n_f):
            fn[i], ux[i], uy[i], jn[i], jt[i], dd[i] = finger_contact(
                lay[i, LAY_BX],
                lay[i, LAY_BY],
                lay[i, LAY_DX],
                lay[i, LAY_DY],
                lay[i, LAY_NX],
                lay[i, LAY_NY],
                lay[i, LAY_SIGMA],
                lay[i, LAY_LENGTH],
                lay[i, LAY_RADIUS],
                theta_s[i],
                omega_s[i],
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
            cforce_s[i] = fn[i]
            om0[i] = omega_s[i]
            if fn[i] > cmax_s[i]:
                cmax_s[i] = fn[i]
            wk[i] = 0.0
        fp = dp = rp = 0.0
        if palm > 0.0:
            fp, dp, rp = palm_contact(oy, ovy, shape, radius, ca, sa, hx, hy, palm_y, kc, lam)
        px = py = 0.0
        for i in range(n_f):
            j = pump_of[i]
            w = w_s[j] if tau[j] > 0.0 else 0.0
            p0 = p_s[j]
            if t0 <= tau[j]:
                p_st = _pressure(p0, w, B[j], inv_tau_leak[j], max_pressure[j], t0)
            else:
                p_run = _pressure(p0, w, B[j], inv_tau_leak[j], max_pressure[j], tau[j])
                p_st = _pressure(p_run, 0.0, B[j], inv_tau_leak[j], max_pressure[j], t0 - tau[j])
            t_run = min(max(tau[j] - t0, 0.0), u)
            th, om, ix, iy, w1 = _rk4_contact(
                theta_s[i],
                omega_s[i],
                t_run,
                p_st,
                w,
                B[j],
                inv_tau_leak[j],
                max_pressure[j],
                fa0[i],
                fcd[i],
                fks[i],
                k2[i],
                k3[i],
                lay[i],
                inv_j[i],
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
            px += ix
            py += iy
            p_mid = _pressure(p_st, w, B[j], inv_tau_leak[j], max_pressure[j], t_run)
            th, om, ix, iy, w2 = _rk4_contact(
                th,
                om,
                u - t_run,
                p_mid,
                0.0,
                B[j],
                inv_tau_leak[j],
                max_pressure[j],
                fa0[i],
                fcd[i],
                fks[i],
                k2[i],
                k3[i],
                lay[i],
                inv_j[i],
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
            px += ix
            py += iy
            for wseg in (w1, w2):
                if wseg < 0.0:
                    cwork_s[i, WORK_TAKEN] -= wseg
                else:
                    cwork_s[i, WORK_GIVEN] += wseg
            theta_s[i] = th
            om_star[i] = om
        vx_new, vy_new, vz_new, n_sup = contact_solve(
            u,
            vbz,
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
            obj_s[OBJ_Z],
            obj_s[OBJ_VZ],
            obj_s[OBJ_N_SUPPORT],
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
            svec,
            sm,
            om_new,
            wk,
        )
        for i in range(n_f):
            if wk[i] < 0.0:
                cwork_s[i, WORK_TAKEN] -= wk[i]
            else:
                cwork_s[i, WORK_GIVEN] += wk[i]
            th = theta_s[i] + u * (om_new[i] - om_star[i])
            om = om_new[i]
            if th <= 0.0:
                th = 0.0
                om = max(om, 0.0)
            elif th >= theta_max[i]:
                th = theta_max[i]
                om = min(om, 0.0)
            theta_s[i] = th
            omega_s[i] = om
        if inv_m > 0.0:
            obj_s[OBJ_X] = ox + u * vx_new
            obj_s[OBJ_Y] = oy + u * vy_new
            obj_s[OBJ_VX] = vx_new
            obj_s[OBJ_VY] = vy_new
            z_new = obj_s[OBJ_Z] + u * vz_new
            if z_new < 0.0:
                z_new = 0.0
                vz_new = 0.0
            obj_s[OBJ_Z] = z_new
            obj_s[OBJ_VZ] = vz_new
            obj_s[OBJ_N_SUPPORT] = n_sup
        obj_s[OBJ_ZB] += u * vbz


@njit(cache=True, inline="always")
def _rows_in(dst, src, s0, nb):
    """dst[c, b] = src[s0 + b, c] for b < nb and every column c of the (S, C) state array
    ``src``: a block's rows, converted to ``dst``'s type (int8 flags to float).

    For one or two columns the loop is written per column count: with the count known the
    source's row stride is a constant, its loads are contiguous or in pairs and the loop
    vectorises; a loop over a run-time column count reads one element at a time."""
    n_c = src.shape[1]
    if n_c == 1:
        for b in range(nb):
            dst[0, b] = src[s0 + b, 0]
    elif n_c == 2:
        for b in range(nb):
            dst[0, b] = src[s0 + b, 0]
            dst[1, b] = src[s0 + b, 1]
    else:
        for c in range(n_c):
            for b in range(nb):
                dst[c, b] = src[s0 + b, c]


@njit(cache=True, inline="always")
def _rows_out(dst, src, s0, nb, step):
    """dst[s0 + b, c] = src[c, b * step] for b < nb and every column c of ``dst``: a block's
    rows written back (``step`` 0: column 0 for every sample, a pump computed once for the
    block), converted to ``dst``'s type (a float flag to int8). Written per column count as
    :func:`_rows_in`."""
    n_c = dst.shape[1]
    if step == 1 and n_c == 1:
        for b in range(nb):
            dst[s0 + b, 0] = src[0, b]
    elif step == 1 and n_c == 2:
        for b in range(nb):
            dst[s0 + b, 0] = src[0, b]
            dst[s0 + b, 1] = src[1, b]
    else:
        for c in range(n_c):
            for b in range(nb):
                dst[s0 + b, c] = src[c, b * step]


@njit(cache=True, inline="always")
def _draws_in(xz, xw, xi, s0, nb):
    """xz[i, b], xw[i, b] = the standard draws of zeta and wn of finger i of sample s0 + b
    (``xi`` (S, F, 2)); for two fingers with the sizes known, as :func:`_rows_in`."""
    n_f = xi.shape[1]
    if n_f == 2:
        for b in range(nb):
            xz[0, b] = xi[s0 + b, 0, XI_ZETA]
            xw[0, b] = xi[s0 + b, 0, XI_WN]
            xz[1, b] = xi[s0 + b, 1, XI_ZETA]
            xw[1, b] = xi[s0 + b, 1, XI_WN]
    else:
        for i in range(n_f):
            for b in range(nb):
                xz[i, b] = xi[s0 + b, i, XI_ZETA]
                xw[i, b] = xi[s0 + b, i, XI_WN]


@njit(cache=True)
def _run_blocks(
    blk_lo,
    blk_hi,
    fs,
    ps_,
    idx,
    dirty,
    pdirty,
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
    lay,
    inv_j,
    obj_par,
    n_cap,
    obj,
    cforce,
    cmax,
    cwork,
    base_vz,
    obj_out,
    force_out,
    cth,
    com,
    cnear,
    c_scr,
    c_vec,
    c_mat,
):
    """Advance the samples of blocks blk_lo .. blk_hi-1 through all steps; see rollout_kernel.

    ``fs`` (rows, F, BLOCK), ``ps_`` (rows, P, BLOCK), ``idx`` (BLOCK,) int and ``dirty``
    (BLOCK,) are scratch, reused from block to block; so are the contact's ``cth``, ``com``
    (F, BLOCK), ``cnear`` (BLOCK,), ``c_scr`` (_N_CROWS, max(F, P)), ``c_vec``
    (SOLVE_VECTOR_ROWS, F+3) and ``c_mat`` (SOLVE_MATRIX_ROWS, F+3, F+3). Without an object
    ``lay`` is None: numba then drops every contact branch (``if lay is not None``) when it
    compiles, so the core twin compiles and runs as it would without them.
    """
    wn_nom, zeta_load, zeta_unload = (
        fpar[FINGER_WN_NOM],
        fpar[FINGER_ZETA_LOAD],
        fpar[FINGER_ZETA_UNLOAD],
    )
    gain, theta_max = fpar[FINGER_GAIN], fpar[FINGER_THETA_MAX]
    k2, k3, spread_scale = fpar[FINGER_K2], fpar[FINGER_K3], fpar[FINGER_SPREAD_SCALE]
    B, max_pressure = ppar[PUMP_B], ppar[PUMP_MAX_PRESSURE]
    stroke, inv_tau_leak = ppar[PUMP_STROKE], ppar[PUMP_INV_TAU_LEAK]
    tab_v, tab_sz, tab_sw = table[TABLE_SPEED], table[TABLE_SIGMA_ZETA], table[TABLE_SIGMA_WN]
    d_inf, n_c = spar[SCALAR_D_INF], spar[SCALAR_N_C]
    inv_tau_rec, cycle_threshold = spar[SCALAR_INV_TAU_REC], spar[SCALAR_CYCLE_THRESHOLD]
    n_f = theta.shape[1]
    n_p = phi.shape[1]
    n_t = w_cmd.shape[2]
    stride = 1 if w_cmd.shape[0] > 1 else 0
    h = dt / substeps
    thr = cycle_threshold
    thr_lo = 0.5 * cycle_threshold
    rec_decay = math.exp(-h * inv_tau_rec)
    use_maps = n_t * substeps >= MAP_MIN_SUBSTEPS
    track_spread = max_spread.shape[0] > 0
    c_stride = 1 if base_vz.shape[0] > 1 else 0

    TH, OM, NE, AR, CD, KS = fs[_TH], fs[_OM], fs[_NE], fs[_AR], fs[_CD], fs[_KS]
    SF = fs[_SF]
    XZ, XW, STB, MOK, DN, THN, OMN = (
        fs[_XZ],
        fs[_XW],
        fs[_STB],
        fs[_MOK],
        fs[_DN],
        fs[_THN],
        fs[_OMN],
    )
    M0, M1, M2, M3, M4, M5, M6, M7 = (
        fs[_M_TH + _U_TH],
        fs[_M_TH + _U_OM],
        fs[_M_TH + _U_P],
        fs[_M_TH + _U_W],
        fs[_M_OM + _U_TH],
        fs[_M_OM + _U_OM],
        fs[_M_OM + _U_P],
        fs[_M_OM + _U_W],
    )
    PH, PR, P0, DI, VL, TA, WE, PM, P1, OKP, UNI, PS, SZ, SW, WC, GC = (
        ps_[_PH],
        ps_[_PR],
        ps_[_P0],
        ps_[_DI],
        ps_[_VL],
        ps_[_TA],
        ps_[_WE],
        ps_[_PM],
        ps_[_P1],
        ps_[_OKP],
        ps_[_UNI],
        ps_[_PS],
        ps_[_SZ],
        ps_[_SW],
        ps_[_WC],
        ps_[_GC],
    )
    n_s = theta.shape[0]
    spread_out = np.zeros(n_p, dtype=np.bool_)  # shared pump values copied to every column
    slope_z = np.zeros(max(tab_v.shape[0] - 1, 1))
    slope_w = np.zeros(max(tab_v.shape[0] - 1, 1))
    _table_slopes(tab_v, tab_sz, slope_z)
    _table_slopes(tab_v, tab_sw, slope_w)
    for blk in range(blk_lo, blk_hi):
        s0 = blk * BLOCK
        nb = min(BLOCK, n_s - s0)
        _rows_in(PH, phi, s0, nb)
        _rows_in(PR, pressure, s0, nb)
        _rows_in(DI, direction, s0, nb)
        _rows_in(VL, v_last, s0, nb)
        _rows_in(TH, theta, s0, nb)
        _rows_in(OM, omega, s0, nb)
        _rows_in(NE, n_eff, s0, nb)
        _rows_in(AR, armed, s0, nb)
        _draws_in(XZ, XW, xi, s0, nb)
        if use_maps:  # the maps' bookkeeping (see below); unused by shorter calls
            for i in range(n_f):
                for b in range(nb):
                    STB[i, b] = 0.0
                    MOK[i, b] = 0.0
        for b in range(nb):
            dirty[b] = 1.0

        # One motor command for the whole block and equal pump states: the pump is computed once,
        # in column 0, which every sample then reads.
        shared = stride == 0
        if shared:
            for j in range(n_p):
                for b in range(1, nb):
                    if (
                        PH[j, b] != PH[j, 0]
                        or PR[j, b] != PR[j, 0]
                        or DI[j, b] != DI[j, 0]
                        or VL[j, b] != VL[j, 0]
                    ):
                        shared = False
        n_pump = 1 if shared else nb
        ps = 0 if shared else 1

        need = True
        for k in range(n_t):
            # spread at the start of the step (unless not tracked: max_spread empty); row 0 of
            # THN and OMN holds the smallest and largest angle until the fingers' step fills them
            if track_spread:
                for b in range(nb):
                    THN[0, b] = TH[0, b]
                    OMN[0, b] = TH[0, b]
                for i in range(1, n_f):
                    for b in range(nb):
                        THN[0, b] = min(THN[0, b], TH[i, b]) + 0.0
                        OMN[0, b] = max(OMN[0, b], TH[i, b]) + 0.0
                for b in range(nb):
                    spread = OMN[0, b] - THN[0, b]
                    ms = max_spread[s0 + b]
                    max_spread[s0 + b] = (spread if spread > ms else ms) + 0.0
            if record:
                for b in range(nb):
                    for i in range(n_f):
                        theta_out[s0 + b, i, k] = TH[i, b]
                    for j in range(n_p):
                        p_out[s0 + b, j, k] = PR[j, b * ps]
                    if lay is not None:
                        s = s0 + b
                        obj_out[s, REC_X, k] = obj[s, OBJ_X]
                        obj_out[s, REC_Y, k] = obj[s, OBJ_Y]
                        obj_out[s, REC_Z, k] = obj[s, OBJ_Z]
                        obj_out[s, REC_ZB, k] = obj[s, OBJ_ZB]
                        for i in range(n_f):
                            force_out[s, i, k] = cforce[s, i]
            for j in range(n_p):
                for b in range(n_pump):
                    PS[j, b] = PH[j, b]
                    WC[j, b] = w_cmd[(s0 + b) * stride, j, k]
                    GC[j, b] = goal[(s0 + b) * stride, j, k]
            for _sub in range(substeps):
                # ---- pumps (for a shared command only column 0)
                n_uni_all = 0
                for j in range(n_p):
                    spread_out[j] = False
                for b in range(n_pump):
                    pdirty[b] = 0.0
                for j in range(n_p):
                    bj, itj, pmj, stj = B[j], inv_tau_leak[j], max_pressure[j], stroke[j]
                    if itj == 0.0:  # no leak: no exp, the loop vectorises
                        for b in range(n_pump):
                            (
                                TA[j, b],
                                WE[j, b],
                                VL[j, b],
                                DI[j, b],
                                ch,
                                PM[j, b],
                                P1[j, b],
                                OKP[j, b],
                                UNI[j, b],
                                pr,
                                PH[j, b],
                            ) = _pump(
                                WC[j, b],
                                GC[j, b],
                                PH[j, b],
                                PR[j, b],
                                VL[j, b],
                                DI[j, b],
                                stj,
                                bj,
                                0.0,
                                pmj,
                                h,
                            )
                            P0[j, b] = PR[j, b]
                            PR[j, b] = pr
                            pdirty[b] = max(ch, pdirty[b]) + 0.0
                    else:
                        for b in range(n_pump):
                            (
                                TA[j, b],
                                WE[j, b],
                                VL[j, b],
                                DI[j, b],
                                ch,
                                PM[j, b],
                                P1[j, b],
                                OKP[j, b],
                                UNI[j, b],
                                pr,
                                PH[j, b],
                            ) = _pump(
                                WC[j, b],
                                GC[j, b],
                                PH[j, b],
                                PR[j, b],
                                VL[j, b],
                                DI[j, b],
                                stj,
                                bj,
                                itj,
                                pmj,
                                h,
                            )
                            P0[j, b] = PR[j, b]
                            PR[j, b] = pr
                            pdirty[b] = max(ch, pdirty[b]) + 0.0
                    n_uni = 0
                    for b in range(n_pump):
                        n_uni += 1 if UNI[j, b] == 1.0 else 0
                    n_uni_all += n_uni if n_uni == n_pump else 0
                all_uniform = n_uni_all == n_p * n_pump
                for b in range(nb):
                    pd = pdirty[b * ps]
                    dirty[b] = max(pd, dirty[b]) + 0.0
                # ---- parameters of samples whose speed, direction or cycle count changed
                need = need or _any_set(dirty, nb)
                if need:
                    for j in range(n_p):
                        if shared:
                            _sigma_rows(
                                VL[j], SZ[j], SW[j], 1, tab_v, tab_sz, tab_sw, slope_z, slope_w, idx
                            )
                            sz0, sw0, di0 = SZ[j, 0], SW[j, 0], DI[j, 0]
                            for b in range(1, nb):
                                SZ[j, b], SW[j, b], DI[j, b] = sz0, sw0, di0
                        else:
                            _sigma_rows(
                                VL[j],
                                SZ[j],
                                SW[j],
                                nb,
                                tab_v,
                                tab_sz,
                                tab_sw,
                                slope_z,
                                slope_w,
                                idx,
                            )
                    for i in range(n_f):
                        for b in range(nb):
                            s = s0 + b
                            if dirty[b] == 1.0 and soft_key[s, i] != NE[i, b]:
                                soft[s, i] = 1.0 - d_inf * (1.0 - math.exp(-NE[i, b] / n_c))
                                soft_key[s, i] = NE[i, b]
                    # the block's factors as rows: the parameter loops then read contiguous
                    # rows only and vectorise
                    _rows_in(SF, soft, s0, nb)
                    for i in range(n_f):
                        j = pump_of[i]
                        zl, zu, c, wn0 = zeta_load[i], zeta_unload[i], spread_scale[i], wn_nom[i]
                        for b in range(nb):
                            cd, ks = _params(
                                zl if DI[j, b] > 0.0 else zu,
                                SZ[j, b],
                                SW[j, b],
                                c,
                                XZ[i, b],
                                XW[i, b],
                                wn0,
                                SF[i, b],
                            )
                            d = dirty[b] == 1.0
                            old_cd, old_ks = CD[i, b], KS[i, b]
                            CD[i, b] = (cd if d else old_cd) + 0.0
                            KS[i, b] = (ks if d else old_ks) + 0.0
                        if use_maps:
                            for b in range(nb):
                                d = dirty[b] == 1.0
                                old_stb, old_mok = STB[i, b], MOK[i, b]
                                STB[i, b] = (0.0 if d else old_stb) + 0.0
                                MOK[i, b] = (0.0 if d else old_mok) + 0.0
                    for b in range(nb):
                        dirty[b] = 0.0
                    need = False
                # ---- RK4 maps of linear fingers whose parameters have settled
                if use_maps:
                    for i in range(n_f):
                        if k2[i] != 0.0 or k3[i] != 0.0:
                            continue
                        j = pump_of[i]
                        a0, bj, itj = wn_nom[i] * wn_nom[i] * gain[i], B[j], inv_tau_leak[j]
                        for b in range(nb):
                            if MOK[i, b] == 1.0:
                                continue
                            STB[i, b] += 1.0
                            if STB[i, b] < MAP_AFTER:
                                continue
                            cd, ks = CD[i, b], KS[i, b]
                            for q in range(4):  # unit theta, omega, pressure, motor speed
                                p0 = 1.0 if q == _U_P else 0.0
                                w = 1.0 if q == _U_W else 0.0
                                th_q, om_q = _rk4p(
                                    1.0 if q == _U_TH else 0.0,
                                    1.0 if q == _U_OM else 0.0,
                                    h,
                                    p0,
                                    _pressure_free(p0, w, bj, itj, 0.5 * h),
                                    _pressure_free(p0, w, bj, itj, h),
                                    a0,
                                    cd,
                                    ks,
                                    0.0,
                                    0.0,
                                )
                                fs[_M_TH + q, i, b] = th_q
                                fs[_M_OM + q, i, b] = om_q
                            MOK[i, b] = 1.0
                # ---- contact: samples near the object advance fingers and object together,
                # into cth, com; the others' object moves freely
                n_near = 0
                if lay is not None:
                    for b in range(nb):
                        s = s0 + b
                        vbz = base_vz[s * c_stride, k]
                        for i in range(n_f):
                            c_scr[_C_TH, i] = TH[i, b]
                            c_scr[_C_OM, i] = OM[i, b]
                        near = _contact_near(
                            c_scr[_C_TH, :n_f], c_scr[_C_OM, :n_f], obj[s], lay, obj_par, h
                        )
                        cnear[b] = 1.0 if near else 0.0
                        if near:
                            n_near += 1
                            for i in range(n_f):
                                c_scr[_C_A0, i] = wn_nom[i] * wn_nom[i] * gain[i]
                                c_scr[_C_CD, i] = CD[i, b]
                                c_scr[_C_KS, i] = KS[i, b]
                            for j in range(n_p):  # a shared pump lives in column 0
                                c_scr[_C_W, j] = WE[j, b * ps]
                                c_scr[_C_TAU, j] = TA[j, b * ps]
                                c_scr[_C_P0, j] = P0[j, b * ps]
                            _contact_substep(
                                h,
                                n_cap,
                                vbz,
                                c_scr[_C_W, :n_p],
                                c_scr[_C_TAU, :n_p],
                                c_scr[_C_P0, :n_p],
                                c_scr[_C_A0, :n_f],
                                c_scr[_C_CD, :n_f],
                                c_scr[_C_KS, :n_f],
                                pump_of,
                                theta_max,
                                k2,
                                k3,
                                B,
                                max_pressure,
                                inv_tau_leak,
                                c_scr[_C_TH, :n_f],
                                c_scr[_C_OM, :n_f],
                                lay,
                                inv_j,
                                obj_par,
                                obj[s],
                                cforce[s],
                                cmax[s],
                                cwork[s],
                                c_scr,
                                c_vec,
                                c_mat,
                            )
                            for i in range(n_f):
                                cth[i, b] = c_scr[_C_TH, i]
                                com[i, b] = c_scr[_C_OM, i]
                        else:
                            o = obj[s]
                            for i in range(n_f):
                                cforce[s, i] = 0.0
                            (
                                o[OBJ_X],
                                o[OBJ_Y],
                                o[OBJ_VX],
                                o[OBJ_VY],
                                o[OBJ_Z],
                                o[OBJ_VZ],
                                o[OBJ_ZB],
                                o[OBJ_N_SUPPORT],
                            ) = free_object_step(
                                o[OBJ_X],
                                o[OBJ_Y],
                                o[OBJ_VX],
                                o[OBJ_VY],
                                o[OBJ_Z],
                                o[OBJ_VZ],
                                o[OBJ_ZB],
                                h,
                                vbz,
                                obj_par[OBJP_MASS],
                                obj_par[OBJP_INV_MASS],
                                obj_par[OBJP_GRAVITY],
                                obj_par[OBJP_SUPPORT_MU],
                                obj_par[OBJP_EPS],
                            )
                # ---- fingers: integrate into THN, OMN, then stops and cycles
                for i in range(n_f):
                    j = pump_of[i]
                    a0, k2i, k3i = wn_nom[i] * wn_nom[i] * gain[i], k2[i], k3[i]
                    n_map = 0
                    if use_maps:
                        for b in range(nb):
                            n_map += 1 if (OKP[j, b * ps] == 1.0 and MOK[i, b] == 1.0) else 0
                    if n_map == nb and shared:  # the common case of a Monte Carlo batch
                        p0, we = P0[j, 0], WE[j, 0]
                        for b in range(nb):
                            THN[i, b], OMN[i, b] = _apply_map(
                                M0[i, b],
                                M1[i, b],
                                M2[i, b],
                                M3[i, b],
                                M4[i, b],
                                M5[i, b],
                                M6[i, b],
                                M7[i, b],
                                TH[i, b],
                                OM[i, b],
                                p0,
                                we,
                            )
                    elif n_map == nb:
                        for b in range(nb):
                            THN[i, b], OMN[i, b] = _apply_map(
                                M0[i, b],
                                M1[i, b],
                                M2[i, b],
                                M3[i, b],
                                M4[i, b],
                                M5[i, b],
                                M6[i, b],
                                M7[i, b],
                                TH[i, b],
                                OM[i, b],
                                P0[j, b],
                                WE[j, b],
                            )
                    else:
                        if shared and not spread_out[j]:  # the loops below read every column
                            for row in (TA, WE, P0, PM, P1, OKP, UNI):
                                v = row[j, 0]
                                for b in range(1, nb):
                                    row[j, b] = v
                            spread_out[j] = True
                        if k2i == 0.0 and k3i == 0.0:
                            for b in range(nb):
                                THN[i, b], OMN[i, b] = _rk4p_linear(
                                    TH[i, b],
                                    OM[i, b],
                                    h,
                                    P0[j, b],
                                    PM[j, b],
                                    P1[j, b],
                                    a0,
                                    CD[i, b],
                                    KS[i, b],
                                )
                        else:
                            for b in range(nb):
                                THN[i, b], OMN[i, b] = _rk4p(
                                    TH[i, b],
                                    OM[i, b],
                                    h,
                                    P0[j, b],
                                    PM[j, b],
                                    P1[j, b],
                                    a0,
                                    CD[i, b],
                                    KS[i, b],
                                    k2i,
                                    k3i,
                                )
                        if n_map > 0:
                            for b in range(nb):
                                if OKP[j, b] == 1.0 and MOK[i, b] == 1.0:
                                    THN[i, b], OMN[i, b] = _apply_map(
                                        M0[i, b],
                                        M1[i, b],
                                        M2[i, b],
                                        M3[i, b],
                                        M4[i, b],
                                        M5[i, b],
                                        M6[i, b],
                                        M7[i, b],
                                        TH[i, b],
                                        OM[i, b],
                                        P0[j, b],
                                        WE[j, b],
                                    )
                    if not all_uniform:
                        # samples whose motor stops inside the substep: RK4 on [0, tau], [tau, h]
                        bj, itj, pmj = B[j], inv_tau_leak[j], max_pressure[j]
                        for b in range(nb):
                            bq = b * ps
                            if UNI[j, bq] == 1.0:
                                continue
                            t, p_start, we = TA[j, bq], P0[j, bq], WE[j, bq]
                            th, om = TH[i, b], OM[i, b]
                            for _ in range(2):  # [0, tau] at speed w, then [tau, h] standing
                                th, om = _rk4(
                                    th,
                                    om,
                                    t,
                                    p_start,
                                    we,
                                    bj,
                                    itj,
                                    pmj,
                                    a0,
                                    CD[i, b],
                                    KS[i, b],
                                    k2i,
                                    k3i,
                                )
                                p_start = _pressure(p_start, we, bj, itj, pmj, t)
                                t, we = h - t, 0.0
                            THN[i, b], OMN[i, b] = th, om
                    if n_near > 0:  # fingers in contact moved with the object already
                        for b in range(nb):
                            if cnear[b] == 1.0:
                                THN[i, b], OMN[i, b] = cth[i, b], com[i, b]
                    tmax = theta_max[i]
                    n_done = 0
                    for b in range(nb):
                        th, om, ar, done = _finish(
                            THN[i, b], OMN[i, b], AR[i, b], tmax, thr, thr_lo
                        )
                        TH[i, b], OM[i, b], AR[i, b], DN[i, b] = th, om, ar, done
                        n_done += 1 if done > 0.0 else 0
                    if n_done > 0:
                        for b in range(nb):
                            if DN[i, b] > 0.0:
                                cycles[s0 + b, i] += 1
                                NE[i, b] += 1.0
                                dirty[b] = 1.0
                                need = True
                    if inv_tau_rec > 0.0:
                        for b in range(nb):
                            if TA[j, b * ps] == 0.0 and TH[i, b] < thr_lo and NE[i, b] > 0:
                                NE[i, b] *= rec_decay
                                dirty[b] = 1.0
                                need = True
            if record:
                for b in range(nb):
                    for j in range(n_p):
                        w_out[s0 + b, j, k] = (PH[j, b * ps] - PS[j, b * ps]) / dt

        _rows_out(theta, TH, s0, nb, 1)
        _rows_out(omega, OM, s0, nb, 1)
        _rows_out(n_eff, NE, s0, nb, 1)
        _rows_out(armed, AR, s0, nb, 1)
        _rows_out(phi, PH, s0, nb, ps)
        _rows_out(pressure, PR, s0, nb, ps)
        _rows_out(direction, DI, s0, nb, ps)
        _rows_out(v_last, VL, s0, nb, ps)


@njit(cache=True)
def _block_scratch(n_f, n_p):
    """The scratch :func:`_run_blocks` reuses from block to block: finger rows (rows, F, BLOCK +
    pad), pump rows (rows, P, BLOCK + pad), the table indices and two dirty flags (BLOCK,)."""
    return (
        np.empty((_N_FROWS, n_f, BLOCK + _PAD)),
        np.empty((_N_PROWS, n_p, BLOCK + _PAD)),
        np.empty(BLOCK, dtype=np.uint64),
        np.empty(BLOCK),
        np.empty(BLOCK),
    )


@njit(cache=True, nogil=True)
def rollout_kernel(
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
    """Advance every sample by ``w_cmd.shape[2]`` output steps, in place.

    The arguments are documented one by one in :class:`softtwin.engine.rollout.KernelArgs`,
    which :func:`~softtwin.engine.rollout.kernel_arguments` makes. Parameters, packed (fewer
    arguments make a call cheaper): ``pump_of`` (F,) int64; ``fpar`` (8, F), ``ppar`` (4, P),
    ``table`` (3, K) and ``spar`` (4,) with the rows named in :mod:`softtwin.model.params`
    (``FINGER_*``, ``PUMP_*``, ``TABLE_*``, ``SCALAR_*``; units as in
    :class:`~softtwin.model.params.GripperArrays`).

    Shapes: S samples, F fingers, P pumps, T steps. ``xi`` (S, F, 2); finger state ``theta``,
    ``omega``, ``n_eff`` (S, F) float64, ``cycles`` (S, F) int64, ``armed`` (S, F) int8; pump
    state ``phi``, ``pressure``, ``v_last`` (S, P) float64, ``direction`` (S, P) int8 (+1 load,
    -1 unload). Inputs ``w_cmd`` and ``goal`` are (1 or S, P, T): motor speed (rad/s) and travel
    goal (rad) per step. With ``record``, ``theta_out`` (S, F, T) and ``p_out`` (S, P, T) get the
    state at the start of each step and ``w_out`` (S, P, T) the mean motor speed over it;
    otherwise they may be empty. ``max_spread`` (S,) is raised to the largest finger spread
    (max minus min angle) seen at the start of each step; empty, the spread is not tracked.
    ``soft`` (S, F) holds the softening factor computed at the effective cycle count
    ``soft_key`` (S, F); an entry whose key differs
    from ``n_eff`` (NaN, for instance) is recomputed, and both are left describing the state.

    The GIL is released: the driver runs disjoint slices of samples on several threads.
    """
    n_blocks = (theta.shape[0] + BLOCK - 1) // BLOCK
    fs, ps_, idx, dirty, pdirty = _block_scratch(theta.shape[1], phi.shape[1])
    # no object: lay is None and the contact arguments are never read; existing scratch stands in
    e1, e2, e3 = pdirty, fs[0], fs
    _run_blocks(
        0,
        n_blocks,
        fs,
        ps_,
        idx,
        dirty,
        pdirty,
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
        None,
        e1,
        e1,
        1,
        e2,
        e2,
        e2,
        e3,
        e2,
        e3,
        e3,
        e2,
        e2,
        e1,
        e2,
        e2,
        e3,
    )


@njit(cache=True, nogil=True)
def rollout_blocks(
    blk_lo,
    blk_hi,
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
    """:func:`rollout_kernel` for the samples of blocks ``blk_lo`` .. ``blk_hi - 1`` only
    (samples ``blk_lo * BLOCK`` up to ``min(blk_hi * BLOCK, S)``), the others untouched.

    The arrays are the whole batch's: disjoint block ranges may run on several threads at once
    (the driver's split), and compiled callers (the vector environment's step) advance their
    rows without slicing every array in Python. The slices are taken here (numba keeps them
    C-contiguous) and the kernel runs on them from sample 0: with a first index known to be 0
    numba's negative-index handling drops out of the loops, which then run about 20% faster
    than with the block range passed down.
    """
    lo = blk_lo * BLOCK
    hi = min(blk_hi * BLOCK, theta.shape[0])
    if hi <= lo:
        return
    shared = w_cmd.shape[0] == 1
    rec = theta_out.shape[0] > 0
    rollout_kernel(
        pump_of,
        fpar,
        ppar,
        table,
        spar,
        xi[lo:hi],
        theta[lo:hi],
        omega[lo:hi],
        phi[lo:hi],
        pressure[lo:hi],
        direction[lo:hi],
        v_last[lo:hi],
        cycles[lo:hi],
        n_eff[lo:hi],
        armed[lo:hi],
        w_cmd if shared else w_cmd[lo:hi],
        goal if shared else goal[lo:hi],
        dt,
        substeps,
        record,
        theta_out[lo:hi] if rec else theta_out,
        p_out[lo:hi] if rec else p_out,
        w_out[lo:hi] if rec else w_out,
        max_spread[lo:hi] if max_spread.shape[0] else max_spread,
        soft_key[lo:hi],
        soft[lo:hi],
    )


@njit(cache=True, nogil=True)
def rollout_kernel_contact(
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
    lay,
    inv_j,
    obj_par,
    n_cap,
    obj,
    cforce,
    cmax,
    cwork,
    base_vz,
    obj_out,
    force_out,
):
    """:func:`rollout_kernel` with an object to grasp (:mod:`softtwin.contact`).

    Extra arguments (:class:`softtwin.engine.rollout.ContactArgs`): ``lay`` (F, 9) the finger
    layout (columns ``LAY_*``), ``inv_j`` (F,) 1/(kg m^2), ``obj_par`` (16,) the object
    (entries ``OBJP_*``, :mod:`softtwin.contact.params`), ``n_cap`` the most micro-steps per
    substep; per sample ``obj`` (S, 8) the object's state (columns ``OBJ_*``,
    :mod:`softtwin.contact.state`), ``cforce``, ``cmax`` (S, F) the normal forces now and at
    most, ``cwork`` (S, F, 2) the contact's work taken from and given back to each finger, all
    advanced in place; input ``base_vz`` (1 or S, T), the base's lift speed in m/s; with
    ``record``, ``obj_out`` (S, 4, T) the object's x, y, z and the base's height (rows
    ``REC_*``) and ``force_out``
    (S, F, T) the normal forces at the start of each step.
    """
    n_blocks = (theta.shape[0] + BLOCK - 1) // BLOCK
    n_f, n_p = theta.shape[1], phi.shape[1]
    fs, ps_, idx, dirty, pdirty = _block_scratch(n_f, n_p)
    _run_blocks(
        0,
        n_blocks,
        fs,
        ps_,
        idx,
        dirty,
        pdirty,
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
        lay,
        inv_j,
        obj_par,
        n_cap,
        obj,
        cforce,
        cmax,
        cwork,
        base_vz,
        obj_out,
        force_out,
        np.empty((n_f, BLOCK)),
        np.empty((n_f, BLOCK)),
        np.empty(BLOCK),
        np.empty((_N_CROWS, max(n_f, n_p))),
        np.empty((SOLVE_VECTOR_ROWS, n_f + 3)),
        np.empty((SOLVE_MATRIX_ROWS, n_f + 3, n_f + 3)),
    )
