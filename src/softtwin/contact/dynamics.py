"""Motion of the grasped object, friction solve and the kernel's contact step size.

The object is a rigid body that translates in the grasp plane (x, y) and along the lift axis
(z, up, out of the plane); it does not rotate. Its state per sample is the row
:data:`softtwin.contact.state.OBJ_STATE`

    [x, y, vx, vy, z, vz, zb, n_support]        (m, m/s; zb: height of the gripper's base, m;
                                                 n_support: the support's normal force, N)

z = 0 is the support it stands on at the start; gravity pulls along -z.

A contact micro-step of length u (see the kernel) is split in two:

1. Each finger's equation, with its normal contact torque at every RK4 stage (the object held
   still), gives a predicted bending speed omega*; the normal forces' impulse on the object P
   is summed with the same RK4 weights.
2. :func:`contact_solve` then finds the new bending speeds of all fingers and the object's
   velocity together, linearly implicitly: every friction force (finger-object, palm-object,
   support-object) is linearised about the predicted slip (its Jacobian is symmetric positive
   definite), and so is the change of each normal force with the object's position and speed
   (stiffness k_n = dF/dd, damping c_n = lambda d^1.5). The object stands on the support
   (z >= 0, a one-sided constraint) until friction lifts it.

Both friction and the object's contact stiffness are implicit, so the step stays stable for any
object mass and any friction regularisation; the finger's normal contact stiffness (slow: the
finger's inertia is large) is what bounds the step (:func:`contact_substeps`). Friction acts
equally and oppositely on finger and object. Every compiled function has a numpy twin (``_np``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from softtwin.contact.forces import (
    SHAPE_CIRCLE,
    hunt_crossley,
    hunt_crossley_np,
    regularised_friction,
    regularised_friction_np,
)
from softtwin.contact.geometry import (
    box_contact_point,
    box_contact_point_np,
    circle_contact_point,
    circle_contact_point_np,
)

__all__ = [
    "NEAR_ABS",
    "SOLVE_VECTOR_ROWS",
    "SOLVE_MATRIX_ROWS",
    "FORCE_FLOOR",
    "surface_gap",
    "surface_gap_np",
    "contact_substeps",
    "contact_substeps_np",
    "normal_linearisation",
    "normal_linearisation_np",
    "palm_contact",
    "palm_contact_np",
    "contact_solve",
    "contact_solve_np",
    "free_object_step",
    "free_object_step_np",
]

#: Extra distance (m) within which a finger counts as near the object whatever the speeds.
NEAR_ABS = 1e-4
#: Force (N) added to the current contact force when choosing the micro-step.
FORCE_FLOOR = 1.0


@njit(cache=True)
def surface_gap(
    bx, by, dx, dy, nx, ny, length, w, theta, shape, ox, oy, radius, cos_a, sin_a, hx, hy
):
    """Distance between a finger's surface and the object's (m; negative when they overlap)."""
    if shape == SHAPE_CIRCLE:
        gap, _s, _ux, _uy = circle_contact_point(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, radius
        )
    else:
        gap, _s, _ux, _uy = box_contact_point(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, cos_a, sin_a, hx, hy
        )
    return gap - w


def surface_gap_np(
    bx, by, dx, dy, nx, ny, length, w, theta, shape, ox, oy, radius, cos_a, sin_a, hx, hy
):
    """:func:`surface_gap` over arrays.

    Parameters
    ----------
    bx, by : float or ndarray
        Base point of the finger, m.
    dx, dy : float or ndarray
        Unit direction of the straight finger's axis.
    nx, ny : float or ndarray
        Unit normal towards the bending side, sigma rot90(d).
    length : float
        The finger's length, m.
    w : float
        The finger's half-thickness, m.
    theta : float or ndarray
        Bending angle, rad.
    shape : int
        SHAPE_CIRCLE or SHAPE_BOX.
    ox, oy : float or ndarray
        The object's position, m.
    radius : float
        The circle's radius, m.
    cos_a, sin_a : float or ndarray
        Cosine and sine of the rectangle's angle from x.
    hx, hy : float or ndarray
        The rectangle's half-sizes along its own axes, m.

    Returns
    -------
    ndarray
        Distance between the finger's surface and the object's, m (negative: overlap).
    """
    if shape == SHAPE_CIRCLE:
        gap = circle_contact_point_np(bx, by, dx, dy, nx, ny, length, theta, ox, oy, radius)[0]
    else:
        gap = box_contact_point_np(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, cos_a, sin_a, hx, hy
        )[0]
    return gap - w


@njit(cache=True)
def contact_substeps(f_now, n_fingers, k, lam, inv_mass, inv_j_max, length, h, n_cap):
    """Micro-steps per kernel substep ``h`` while a finger is near the object.

    At a force of 2 ``f_now`` + :data:`FORCE_FLOOR` (``f_now``: the largest current normal
    force, N) the step resolves the contact's stiffness and damping on the finger (explicit
    RK4: u <= 0.5 / frequency, u <= 1 / rate) and the object's contact frequency (u <= 4 /
    frequency; its step is implicit, so this bounds the error only). Friction is implicit and
    sets no bound.
    """
    f = 2.0 * f_now + FORCE_FLOOR
    kn = 1.5 * k ** (2.0 / 3.0) * f ** (1.0 / 3.0)  # dF/dd of k d^1.5 at force f
    arm2 = length * length * inv_j_max
    u = min(h, 0.5 / math.sqrt(kn * arm2))
    r_damp = lam / k * f * arm2
    if r_damp > 0.0:
        u = min(u, 1.0 / r_damp)
    if inv_mass > 0.0:
        u = min(u, 4.0 / math.sqrt(n_fingers * kn * inv_mass))
    n = int(math.ceil(h / u - 1e-9))
    return min(max(n, 1), n_cap)


def contact_substeps_np(f_now, n_fingers, k, lam, inv_mass, inv_j_max, length, h, n_cap):
    """:func:`contact_substeps` over arrays of ``f_now``.

    Parameters
    ----------
    f_now : float or ndarray
        The largest current normal force of each sample, N.
    n_fingers : int
        Number of fingers.
    k : float
        Hertz stiffness, N/m^1.5.
    lam : float
        Hunt-Crossley damping lambda, N s/m^2.5.
    inv_mass : float
        1 / the object's mass, 1/kg (0: fixed).
    inv_j_max : float
        Largest inverse bending inertia of the fingers, 1/(kg m^2).
    length : float
        Longest finger, m.
    h : float
        The kernel's substep, s.
    n_cap : int
        Most micro-steps per substep.

    Returns
    -------
    ndarray of int64
        Micro-steps per substep, in [1, n_cap].
    """
    f = 2.0 * np.asarray(f_now, dtype=float) + FORCE_FLOOR
    kn = 1.5 * k ** (2.0 / 3.0) * f ** (1.0 / 3.0)
    arm2 = length * length * inv_j_max
    u = np.minimum(h, 0.5 / np.sqrt(kn * arm2))
    r_damp = lam / k * f * arm2
    u = np.where(r_damp > 0.0, np.minimum(u, 1.0 / np.where(r_damp > 0, r_damp, 1.0)), u)
    if inv_mass > 0.0:
        u = np.minimum(u, 4.0 / np.sqrt(n_fingers * kn * inv_mass))
    n = np.ceil(h / u - 1e-9).astype(np.int64)
    return np.clip(n, 1, n_cap)


@njit(cache=True)
def normal_linearisation(fn, d, d_rate, k, lam):
    """(k_n, c_n): dF_n/dd and dF_n/dd' of the Hunt-Crossley force at the start of a step."""
    if fn <= 0.0 or d <= 0.0:
        return 0.0, 0.0
    sq = math.sqrt(d)
    return max(1.5 * sq * (k + lam * d_rate), 0.0), lam * d * sq


def normal_linearisation_np(fn, d, d_rate, k, lam):
    """:func:`normal_linearisation` over arrays.

    Parameters
    ----------
    fn : float or ndarray
        Normal force, N.
    d : float or ndarray
        Penetration, m (negative: a gap).
    d_rate : float or ndarray
        Rate of the penetration, m/s.
    k : float
        Hertz stiffness, N/m^1.5.
    lam : float
        Hunt-Crossley damping lambda, N s/m^2.5.

    Returns
    -------
    k_n, c_n : ndarray
        dF_n/dd (N/m) and dF_n/dd' (N s/m); 0 where apart.
    """
    on = (fn > 0.0) & (d > 0.0)
    sq = np.sqrt(np.maximum(d, 0.0))
    kn = np.where(on, np.maximum(1.5 * sq * (k + lam * d_rate), 0.0), 0.0)
    cn = np.where(on, lam * np.maximum(d, 0.0) * sq, 0.0)
    return kn, cn


@njit(cache=True)
def palm_contact(oy, ovy, shape, radius, cos_a, sin_a, hx, hy, palm_y, k, lam):
    """Normal force (N, along +y on the object), penetration and its rate of the palm contact.

    The palm is the line y = ``palm_y`` of the grasp plane; the object is kept on its +y side.
    """
    if shape == SHAPE_CIRCLE:
        low = oy - radius
    else:
        low = oy - (abs(sin_a) * hx + abs(cos_a) * hy)
    d = palm_y - low
    d_rate = -ovy
    return hunt_crossley(d, d_rate, k, lam), d, d_rate


def palm_contact_np(oy, ovy, shape, radius, cos_a, sin_a, hx, hy, palm_y, k, lam):
    """:func:`palm_contact` over arrays.

    Parameters
    ----------
    oy, ovy : float or ndarray
        The object's y (m) and its speed along y (m/s).
    shape : int
        SHAPE_CIRCLE or SHAPE_BOX.
    radius : float
        The circle's radius, m.
    cos_a, sin_a : float
        Cosine and sine of the box's angle.
    hx, hy : float
        The box's half-sizes, m.
    palm_y : float
        The palm's line y = palm_y, m.
    k : float
        Hertz stiffness, N/m^1.5.
    lam : float
        Hunt-Crossley damping lambda, N s/m^2.5.

    Returns
    -------
    fn, d, d_rate : ndarray
        Normal force on the object along +y (N), penetration (m) and its rate (m/s).
    """
    if shape == SHAPE_CIRCLE:
        low = oy - radius
    else:
        low = oy - (abs(sin_a) * hx + abs(cos_a) * hy)
    d = palm_y - low
    d_rate = -ovy
    return hunt_crossley_np(d, d_rate, k, lam), d, d_rate


#: Newton iterations of the implicit friction solve (it converges in a few).
MAX_NEWTON = 40

# rows of contact_solve's vector scratch (row, F + 3): the unknowns, their prediction, the mass
# diagonal, the gradient, the Newton step, the two slip rows of a friction contact and the
# normal forces' quadratic coefficients
_X, _X_PRED, _MDIAG, _GRAD, _STEP, _A1, _A2, _QA, _QB = range(9)
#: Rows of the vector scratch :func:`contact_solve` takes, (SOLVE_VECTOR_ROWS, F + 3).
SOLVE_VECTOR_ROWS = 9
# rows of its matrix scratch (row, F + 3, F + 3): the Hessian; row 0 of the second holds the
# line search's trial point
_HESS, _TRIAL = range(2)
#: Rows of the matrix scratch :func:`contact_solve` takes, (SOLVE_MATRIX_ROWS, F + 3, F + 3).
SOLVE_MATRIX_ROWS = 2


@njit(cache=True, inline="always")
def _solve(m, b, n):
    """Solve m x = b (n x n, partial pivoting) in place; the solution is left in ``b``."""
    for c in range(n):
        p = c
        best = abs(m[c, c])
        for r in range(c + 1, n):
            if abs(m[r, c]) > best:
                best = abs(m[r, c])
                p = r
        if p != c:
            for q in range(n):
                tmp = m[c, q]
                m[c, q] = m[p, q]
                m[p, q] = tmp
            tmp = b[c]
            b[c] = b[p]
            b[p] = tmp
        piv = m[c, c]
        for r in range(c + 1, n):
            f = m[r, c] / piv
            if f != 0.0:
                for q in range(c, n):
                    m[r, q] -= f * m[c, q]
                b[r] -= f * b[c]
    for c in range(n - 1, -1, -1):
        acc = b[c]
        for q in range(c + 1, n):
            acc -= m[c, q] * b[q]
        b[c] = acc / m[c, c]


@njit(cache=True, inline="always")
def _friction(fn, mu, eps, u, a1, a2, c1, c2, x, g, h, want, n):
    """u psi(s) of one frictional contact, psi(s) = mu F_n sqrt(|s|^2 + eps^2) (the convex
    potential of regularised Coulomb friction), with the slip s = (c1 + a1 . x, c2 + a2 . x);
    adds its gradient to ``g`` and its Hessian to ``h`` when ``want``."""
    s1 = c1
    s2 = c2
    for q in range(n):
        s1 += a1[q] * x[q]
        s2 += a2[q] * x[q]
    if want:
        f1, f2, d11, d12, d22 = regularised_friction(fn, mu, s1, s2, eps)
        for r in range(n):
            if a1[r] == 0.0 and a2[r] == 0.0:
                continue
            g[r] += u * (a1[r] * f1 + a2[r] * f2)
            e1 = d11 * a1[r] + d12 * a2[r]
            e2 = d12 * a1[r] + d22 * a2[r]
            for q in range(n):
                h[r, q] += u * (e1 * a1[q] + e2 * a2[q])
    return u * mu * fn * math.sqrt(s1 * s1 + s2 * s2 + eps * eps)


@njit(cache=True, inline="always")
def _objective(x, prob, a1, a2, g, h, want):
    """Objective of the implicit step at ``x``; its gradient ``g`` and Hessian ``h`` if ``want``.

    Unknowns x = (omega_0 .. omega_{F-1}, vx, vy, vz). Its minimum is the implicit momentum
    balance: inertia about the prediction, the normal forces' linearised stiffness and damping
    (quadratic, k_n u^2 and c_n u per contact) and the friction potentials (convex).
    ``prob`` holds what does not change during the solve: (x_pred, mdiag, n_f, u, vbz, fn, ux,
    uy, jt, qa, qb, vx0, vy0, palm_fn, qpa, qpb, sup_n, mu, support_mu, eps, fixed), named as in
    :func:`contact_solve`; ``a1``, ``a2`` are scratch rows (F + 3,).
    """
    (
        x_pred,
        mdiag,
        n_f,
        u,
        vbz,
        fn,
        ux,
        uy,
        jt,
        qa,
        qb,
        vx0,
        vy0,
        palm_fn,
        qpa,
        qpb,
        sup_n,
        mu,
        support_mu,
        eps,
        fixed,
    ) = prob
    n = n_f + 3
    ix, iy, iz = n_f, n_f + 1, n_f + 2
    if want:
        for r in range(n):
            g[r] = 0.0
            for q in range(n):
                h[r, q] = 0.0
    phi = 0.0
    for r in range(n):
        e = x[r] - x_pred[r]
        phi += 0.5 * mdiag[r] * e * e
        if want:
            g[r] += mdiag[r] * e
            h[r, r] += mdiag[r]
    vx = x[ix]
    vy = x[iy]
    if not fixed:
        for i in range(n_f):
            if fn[i] <= 0.0:
                continue
            an = ux[i] * vx + uy[i] * vy
            an0 = ux[i] * (vx - vx0) + uy[i] * (vy - vy0)
            phi += 0.5 * qa[i] * an * an + 0.5 * qb[i] * an0 * an0
            if want:
                gg = qa[i] * an + qb[i] * an0
                hh = qa[i] + qb[i]
                g[ix] += gg * ux[i]
                g[iy] += gg * uy[i]
                h[ix, ix] += hh * ux[i] * ux[i]
                h[ix, iy] += hh * ux[i] * uy[i]
                h[iy, ix] += hh * ux[i] * uy[i]
                h[iy, iy] += hh * uy[i] * uy[i]
        if palm_fn > 0.0:
            phi += 0.5 * qpa * vy * vy + 0.5 * qpb * (vy - vy0) * (vy - vy0)
            if want:
                g[iy] += qpa * vy + qpb * (vy - vy0)
                h[iy, iy] += qpa + qpb
    for i in range(n_f):
        if fn[i] <= 0.0:
            continue
        for q in range(n):
            a1[q] = 0.0
            a2[q] = 0.0
        a1[i] = jt[i]
        if not fixed:
            a1[ix] = uy[i]  # -t_x with t = (-uy, ux)
            a1[iy] = -ux[i]
            a2[iz] = -1.0
        phi += _friction(fn[i], mu, eps, u, a1, a2, 0.0, vbz, x, g, h, want, n)
    if fixed:
        return phi
    if palm_fn > 0.0:
        for q in range(n):
            a1[q] = 0.0
            a2[q] = 0.0
        a1[ix] = -1.0
        a2[iz] = -1.0
        phi += _friction(palm_fn, mu, eps, u, a1, a2, 0.0, vbz, x, g, h, want, n)
    if sup_n > 0.0:
        for q in range(n):
            a1[q] = 0.0
            a2[q] = 0.0
        a1[ix] = -1.0
        a2[iy] = -1.0
        phi += _friction(sup_n, support_mu, eps, u, a1, a2, 0.0, 0.0, x, g, h, want, n)
    return phi


@njit(cache=True)
def contact_solve(
    u,
    vbz,
    inv_j,
    omega0,
    omega_star,
    fn,
    ux,
    uy,
    jn,
    jt,
    d,
    vx0,
    vy0,
    z,
    vz0,
    n_sup,
    px,
    py,
    palm_fn,
    palm_d,
    palm_rate,
    mass,
    inv_mass,
    k,
    lam,
    mu,
    eps,
    gravity,
    support_mu,
    scratch,
    sq,
    omega_new,
    work,
):
    """Bending speeds and object velocity after a micro-step of ``u`` s, solved together.

    Inputs per finger (F,): ``inv_j`` 1/(kg m^2), the bending speed at the start ``omega0`` and
    the predicted one ``omega_star`` (rad/s, after the finger's own and normal contact forces)
    and its contact at the start of
    the step (:func:`~softtwin.contact.forces.finger_contact`: ``fn``, ``ux``, ``uy``, ``jn``,
    ``jt``, ``d``). The object: velocity (vx0, vy0, vz0), height ``z``, the support's force
    ``n_sup`` of the last step, the fingers' normal impulse (px, py) (N s) and the palm's
    normal contact at the start (``palm_fn`` N, ``palm_d`` m, ``palm_rate`` m/s). ``vbz``: the
    base's lift speed, m/s.

    The implicit step minimises a strictly convex objective (:func:`_objective`) by Newton's
    method with a backtracking line search (skipped for steps below eps / 10, where the
    quadratic model holds), so it converges from any start; it starts from the
    velocities at the start of the step, which are close to the solution while contacts stick
    (the last step's friction already balances the load). The object stays on
    its support (z = 0) when the free solution would move it down; ``n_sup`` is then the
    support's force. Scratch: ``scratch`` (:data:`SOLVE_VECTOR_ROWS`, F+3), ``sq``
    (:data:`SOLVE_MATRIX_ROWS`, F+3, F+3).

    Writes the new bending speeds into ``omega_new`` (F,), adds each finger's friction work
    (J; negative: taken from the finger) into ``work`` (F,); returns (vx, vy, vz, n_support).
    """
    n_f = omega_star.shape[0]
    n = n_f + 3
    ix, iy, iz = n_f, n_f + 1, n_f + 2
    fixed = inv_mass == 0.0
    x = scratch[_X]
    x_pred = scratch[_X_PRED]
    mdiag = scratch[_MDIAG]
    g = scratch[_GRAD]
    step = scratch[_STEP]
    a1 = scratch[_A1]
    a2 = scratch[_A2]
    qa = scratch[_QA]
    qb = scratch[_QB]
    h = sq[_HESS]
    for i in range(n_f):
        mdiag[i] = 1.0 / inv_j[i]
        x_pred[i] = omega_star[i]
        kn, cn = normal_linearisation(
            fn[i], d[i], jn[i] * omega_star[i] - (ux[i] * vx0 + uy[i] * vy0), k, lam
        )
        qa[i] = u * u * kn
        qb[i] = u * cn
    qpa = qpb = 0.0
    if fixed:
        mdiag[ix] = mdiag[iy] = mdiag[iz] = 1.0
        x_pred[ix] = x_pred[iy] = x_pred[iz] = 0.0
    else:
        mdiag[ix] = mdiag[iy] = mdiag[iz] = mass
        x_pred[ix] = vx0 + px / mass
        x_pred[iy] = vy0 + (py + u * palm_fn) / mass
        x_pred[iz] = vz0 - u * gravity
        if palm_fn > 0.0:
            kp, cp = normal_linearisation(palm_fn, palm_d, palm_rate, k, lam)
            qpa = u * u * kp
            qpb = u * cp
    sup_n = n_sup if (z <= 0.0 and not fixed) else 0.0
    for i in range(n_f):
        x[i] = omega0[i]
    if fixed:
        x[ix] = x[iy] = x[iz] = 0.0
    else:
        x[ix] = vx0
        x[iy] = vy0
        x[iz] = vz0
    tol = 1e-6 * eps
    prob = (
        x_pred,
        mdiag,
        n_f,
        u,
        vbz,
        fn,
        ux,
        uy,
        jt,
        qa,
        qb,
        vx0,
        vy0,
        palm_fn,
        qpa,
        qpb,
        sup_n,
        mu,
        support_mu,
        eps,
        fixed,
    )
    # an object resting on its support most likely stays there: try that first
    constrained = (not fixed) and z <= 0.0 and n_sup > 0.0
    new_sup = 0.0
    for _pass in range(3):
        if constrained:
            x[iz] = 0.0
        for _it in range(MAX_NEWTON):
            phi = _objective(x, prob, a1, a2, g, h, True)
            if constrained:
                g[iz] = 0.0
                for q in range(n):
                    h[iz, q] = 0.0
                    h[q, iz] = 0.0
                h[iz, iz] = 1.0
            if fixed:
                for r in range(ix, n):
                    g[r] = 0.0
                    for q in range(n):
                        h[r, q] = 0.0
                        h[q, r] = 0.0
                    h[r, r] = 1.0
            slope = 0.0
            for r in range(n):
                step[r] = -g[r]
            _solve(h, step, n)
            big = 0.0
            for r in range(n):
                slope += g[r] * step[r]
                big = max(big, abs(step[r]))
            if big < tol:  # converged: take the last (tiny) step and stop
                for r in range(n):
                    x[r] += step[r]
                break
            a = 1.0
            # a step below eps / 10 stays where the quadratic model holds: no line search
            for _ls in range(40 if big >= 0.1 * eps else 0):
                for r in range(n):
                    sq[_TRIAL, 0, r] = x[r] + a * step[r]
                trial = _objective(sq[_TRIAL, 0], prob, a1, a2, g, h, False)
                if trial <= phi + 1e-4 * a * slope:
                    break
                a *= 0.5
            for r in range(n):
                x[r] += a * step[r]
            if a * big < tol:
                break
        new_sup = 0.0
        if constrained:
            # the support's force balances the free z-residual at the constrained solution
            _objective(x, prob, a1, a2, g, h, True)
            new_sup = g[iz] / u
            if new_sup >= 0.0:
                break
            constrained = False  # friction lifts it off: solve again without the support
            new_sup = 0.0
        elif fixed or z > 0.0 or x[iz] >= 0.0:
            break
        else:
            constrained = True
    for i in range(n_f):
        if fn[i] > 0.0:
            s1 = jt[i] * x[i]
            if not fixed:
                s1 -= -uy[i] * x[ix] + ux[i] * x[iy]
            s2 = vbz - (0.0 if fixed else x[iz])
            f1, _f2, _d11, _d12, _d22 = regularised_friction(fn[i], mu, s1, s2, eps)
            work[i] -= u * jt[i] * f1 * x[i]
    for i in range(n_f):
        omega_new[i] = x[i]
    if fixed:
        return 0.0, 0.0, 0.0, 0.0
    return x[ix], x[iy], x[iz], new_sup


def _friction_np(fn, mu, eps, u, a1, a2, c1, c2, x, want):
    """:func:`_friction` over samples: rows ``a1``, ``a2`` (S, n), ``x`` (S, n); returns
    (u psi (S,), gradient (S, n), Hessian (S, n, n)) (the last two None unless ``want``)."""
    s1 = c1 + np.einsum("sq,sq->s", a1, x)
    s2 = c2 + np.einsum("sq,sq->s", a2, x)
    psi = u * mu * fn * np.sqrt(s1 * s1 + s2 * s2 + eps * eps)
    if not want:
        return psi, None, None
    f1, f2, d11, d12, d22 = regularised_friction_np(fn, mu, s1, s2, eps)
    g = u * (a1 * f1[:, None] + a2 * f2[:, None])
    e1 = d11[:, None] * a1 + d12[:, None] * a2
    e2 = d12[:, None] * a1 + d22[:, None] * a2
    h = u * (e1[:, :, None] * a1[:, None, :] + e2[:, :, None] * a2[:, None, :])
    return psi, g, h


def _objective_np(
    x,
    x_pred,
    mdiag,
    n_f,
    u,
    vbz,
    fn,
    ux,
    uy,
    jt,
    qa,
    qb,
    vx0,
    vy0,
    palm_fn,
    qpa,
    qpb,
    sup_n,
    mu,
    support_mu,
    eps,
    fixed,
    want,
):
    """:func:`_objective` over samples; returns (phi (S,), g (S, n), h (S, n, n))."""
    n_s, n = x.shape
    ix, iy, iz = n_f, n_f + 1, n_f + 2
    e = x - x_pred
    phi = 0.5 * np.sum(mdiag * e * e, axis=1)
    g = mdiag * e if want else None
    h = np.zeros((n_s, n, n)) if want else None
    if want:
        h[:, np.arange(n), np.arange(n)] = mdiag
    vx, vy = x[:, ix], x[:, iy]
    zero = np.zeros(n_s)

    def add(res):
        nonlocal phi
        phi = phi + res[0]
        if want:
            g[:] += res[1]
            h[:] += res[2]

    if not fixed:
        for i in range(n_f):
            on = fn[:, i] > 0.0
            an = ux[:, i] * vx + uy[:, i] * vy
            an0 = ux[:, i] * (vx - vx0) + uy[:, i] * (vy - vy0)
            a_q = np.where(on, qa[:, i], 0.0)
            b_q = np.where(on, qb[:, i], 0.0)
            phi = phi + 0.5 * a_q * an * an + 0.5 * b_q * an0 * an0
            if want:
                gg = a_q * an + b_q * an0
                hh = a_q + b_q
                g[:, ix] += gg * ux[:, i]
                g[:, iy] += gg * uy[:, i]
                h[:, ix, ix] += hh * ux[:, i] ** 2
                h[:, ix, iy] += hh * ux[:, i] * uy[:, i]
                h[:, iy, ix] += hh * ux[:, i] * uy[:, i]
                h[:, iy, iy] += hh * uy[:, i] ** 2
        onp = palm_fn > 0.0
        a_p, b_p = np.where(onp, qpa, 0.0), np.where(onp, qpb, 0.0)
        phi = phi + 0.5 * a_p * vy * vy + 0.5 * b_p * (vy - vy0) ** 2
        if want:
            g[:, iy] += a_p * vy + b_p * (vy - vy0)
            h[:, iy, iy] += a_p + b_p
    for i in range(n_f):
        on = fn[:, i] > 0.0
        a1 = np.zeros((n_s, n))
        a2 = np.zeros((n_s, n))
        a1[:, i] = jt[:, i]
        if not fixed:
            a1[:, ix] = uy[:, i]
            a1[:, iy] = -ux[:, i]
            a2[:, iz] = -1.0
        add(
            _friction_np(np.where(on, fn[:, i], 0.0), mu, eps, u, a1, a2, zero, vbz + zero, x, want)
        )
    if fixed:
        return phi, g, h
    a1 = np.zeros((n_s, n))
    a2 = np.zeros((n_s, n))
    a1[:, ix] = -1.0
    a2[:, iz] = -1.0
    add(
        _friction_np(
            np.where(palm_fn > 0.0, palm_fn, 0.0), mu, eps, u, a1, a2, zero, vbz + zero, x, want
        )
    )
    a1 = np.zeros((n_s, n))
    a2 = np.zeros((n_s, n))
    a1[:, ix] = -1.0
    a2[:, iy] = -1.0
    add(
        _friction_np(
            np.where(sup_n > 0.0, sup_n, 0.0), support_mu, eps, u, a1, a2, zero, zero, x, want
        )
    )
    return phi, g, h


def contact_solve_np(
    u,
    vbz,
    inv_j,
    omega0,
    omega_star,
    fn,
    ux,
    uy,
    jn,
    jt,
    d,
    vx0,
    vy0,
    z,
    vz0,
    n_sup,
    px,
    py,
    palm_fn,
    palm_d,
    palm_rate,
    mass,
    inv_mass,
    k,
    lam,
    mu,
    eps,
    gravity,
    support_mu,
):
    """:func:`contact_solve` over samples: finger arrays (S, F), object arrays (S,).

    The same Newton iteration, line search and support logic, per sample with masks.

    Parameters
    ----------
    u : float
        The micro-step, s.
    vbz : float or ndarray
        The base's lift speed, m/s.
    inv_j : ndarray, (F,)
        Inverse bending inertia of each finger, 1/(kg m^2).
    omega0, omega_star : ndarray, (S, F)
        Bending speeds at the start and predicted (after the finger's own and normal contact
        forces), rad/s.
    fn, ux, uy, jn, jt, d : ndarray, (S, F)
        Each finger's contact at the start (:func:`~softtwin.contact.forces.finger_contact`):
        normal force (N), unit normal, normal and tangential arms (m/rad), penetration (m).
    vx0, vy0, vz0 : ndarray, (S,)
        The object's velocity at the start, m/s.
    z : ndarray, (S,)
        The object's height above its support, m.
    n_sup : ndarray, (S,)
        The support's normal force of the last step, N.
    px, py : ndarray, (S,)
        The fingers' normal impulse on the object, N s.
    palm_fn, palm_d, palm_rate : ndarray, (S,)
        The palm's normal force (N), penetration (m) and its rate (m/s) at the start.
    mass : float
        The object's mass, kg.
    inv_mass : float
        1 / mass, 1/kg (0: a fixed object).
    k : float
        Hertz stiffness, N/m^1.5.
    lam : float
        Hunt-Crossley damping lambda, N s/m^2.5.
    mu : float
        Finger-object (and palm) friction coefficient.
    eps : float
        Slip velocity of the regularised friction, m/s.
    gravity : float
        Gravity, m/s^2.
    support_mu : float
        Friction coefficient of the support.

    Returns
    -------
    omega_new : ndarray, (S, F)
        Bending speeds after the step, rad/s.
    work : ndarray, (S, F)
        Each finger's friction work, J (negative: taken from the finger).
    vx, vy, vz, n_support : ndarray, (S,)
        The object's velocity (m/s) and the support's force (N) after the step.
    """
    n_s, n_f = omega_star.shape
    n = n_f + 3
    ix, iy, iz = n_f, n_f + 1, n_f + 2
    fixed = inv_mass == 0.0
    vbz = np.broadcast_to(np.asarray(vbz, dtype=float), (n_s,))
    mdiag = np.empty((n_s, n))
    x_pred = np.empty((n_s, n))
    mdiag[:, :n_f] = 1.0 / inv_j
    x_pred[:, :n_f] = omega_star
    kn, cn = normal_linearisation_np(
        fn, d, jn * omega_star - (ux * vx0[:, None] + uy * vy0[:, None]), k, lam
    )
    qa, qb = u * u * kn, u * cn
    qpa = qpb = np.zeros(n_s)
    if fixed:
        mdiag[:, n_f:] = 1.0
        x_pred[:, n_f:] = 0.0
    else:
        mdiag[:, n_f:] = mass
        x_pred[:, ix] = vx0 + px / mass
        x_pred[:, iy] = vy0 + (py + u * palm_fn) / mass
        x_pred[:, iz] = vz0 - u * gravity
        kp, cp = normal_linearisation_np(palm_fn, palm_d, palm_rate, k, lam)
        qpa, qpb = u * u * kp, u * cp
    sup_n = np.where((z <= 0.0) & (not fixed), n_sup, 0.0)
    x = np.empty((n_s, n))
    x[:, :n_f] = omega0
    if fixed:
        x[:, n_f:] = 0.0
    else:
        x[:, ix], x[:, iy], x[:, iz] = vx0, vy0, vz0
    tol = 1e-6 * eps
    args = (
        x_pred,
        mdiag,
        n_f,
        u,
        vbz,
        fn,
        ux,
        uy,
        jt,
        qa,
        qb,
        vx0,
        vy0,
        palm_fn,
        qpa,
        qpb,
        sup_n,
        mu,
        support_mu,
        eps,
        fixed,
    )
    constrained = np.zeros(n_s, bool) if fixed else (z <= 0.0) & (n_sup > 0.0)
    new_sup = np.zeros(n_s)
    pending = np.ones(n_s, bool)
    for _pass in range(3):
        x[pending & constrained, iz] = 0.0
        run = pending.copy()
        for _it in range(MAX_NEWTON):
            if not run.any():
                break
            phi, g, h = _objective_np(x, *args, True)
            con = constrained[:, None]
            g[:, iz] = np.where(constrained, 0.0, g[:, iz])
            h[:, iz, :] = np.where(con, 0.0, h[:, iz, :])
            h[:, :, iz] = np.where(con, 0.0, h[:, :, iz])
            h[:, iz, iz] = np.where(constrained, 1.0, h[:, iz, iz])
            if fixed:
                g[:, ix:] = 0.0
                h[:, ix:, :] = 0.0
                h[:, :, ix:] = 0.0
                h[:, np.arange(ix, n), np.arange(ix, n)] = 1.0
            step = np.linalg.solve(h, -g[..., None])[..., 0]
            slope = np.sum(g * step, axis=1)
            big = np.max(np.abs(step), axis=1)
            done = run & (big < tol)  # converged: take the last (tiny) step and stop
            x = np.where(done[:, None], x + step, x)
            run &= ~done
            a = np.ones(n_s)
            search = run & (big >= 0.1 * eps)
            for _ls in range(40):
                if not search.any():
                    break
                trial, _, _ = _objective_np(x + a[:, None] * step, *args, False)
                ok = trial <= phi + 1e-4 * a * slope
                search &= ~ok
                a = np.where(search, 0.5 * a, a)
            x = np.where(run[:, None], x + a[:, None] * step, x)
            run &= ~(a * big < tol)
        _, g, _ = _objective_np(x, *args, True)
        sup_now = g[:, iz] / u
        lifted = pending & constrained & (sup_now < 0.0)
        settled = pending & constrained & (sup_now >= 0.0)
        new_sup = np.where(settled, sup_now, new_sup)
        free_done = pending & ~constrained & ((z > 0.0) | (x[:, iz] >= 0.0) | fixed)
        falls = pending & ~constrained & ~free_done
        pending = lifted | falls
        constrained = np.where(lifted, False, np.where(falls, True, constrained))
        if not pending.any():
            break
    omega_new = x[:, :n_f].copy()
    work = np.zeros((n_s, n_f))
    for i in range(n_f):
        s1 = jt[:, i] * x[:, i]
        if not fixed:
            s1 = s1 - (-uy[:, i] * x[:, ix] + ux[:, i] * x[:, iy])
        s2 = vbz - (0.0 if fixed else x[:, iz])
        f1 = regularised_friction_np(fn[:, i], mu, s1, s2, eps)[0]
        work[:, i] = np.where(fn[:, i] > 0.0, -u * jt[:, i] * f1 * x[:, i], 0.0)
    if fixed:
        zero = np.zeros(n_s)
        return omega_new, work, zero, zero.copy(), zero.copy(), zero.copy()
    return omega_new, work, x[:, ix].copy(), x[:, iy].copy(), x[:, iz].copy(), new_sup


@njit(cache=True)
def _slide_speed(s0, c, eps):
    """Root s in [0, s0] of s - s0 + c s / sqrt(s^2 + eps^2) = 0: the speed after an implicit
    step of regularised friction (c = u mu N / m, m/s) on a body sliding at ``s0`` m/s."""
    if s0 <= 0.0 or c <= 0.0:
        return s0
    lo = 0.0
    hi = s0
    s = max(s0 - c, 0.5 * s0 * eps / (c + eps))
    for _it in range(60):
        r = math.sqrt(s * s + eps * eps)
        g = s - s0 + c * s / r
        if g > 0.0:
            hi = s
        else:
            lo = s
        step = g / (1.0 + c * eps * eps / (r * r * r))
        s_new = s - step
        if not lo < s_new < hi:
            s_new = 0.5 * (lo + hi)
        if abs(s_new - s) <= 1e-12 * (s0 + eps):
            return s_new
        s = s_new
    return s


def _slide_speed_np(s0, c, eps):
    """:func:`_slide_speed` over arrays."""
    return np.array(
        [
            _slide_speed(a, b, eps)
            for a, b in zip(np.ravel(s0), np.ravel(np.broadcast_to(c, np.shape(s0))))
        ]
    ).reshape(np.shape(s0))


@njit(cache=True)
def free_object_step(x, y, vx, vy, z, vz, zb, u, vbz, mass, inv_mass, gravity, support_mu, eps):
    """Advance an object touching nothing but (maybe) its support by ``u`` s; the new state row.

    Gravity pulls it down onto the support (z >= 0); the support's friction (regularised,
    implicit: solved for the speed at the end of the step) slows it in the plane. A fixed
    object (``inv_mass == 0``) stays where it is.
    """
    zb_new = zb + u * vbz
    if inv_mass == 0.0:
        return x, y, 0.0, 0.0, z, 0.0, zb_new, 0.0
    vz_new = vz - u * gravity
    n_sup = 0.0
    if z <= 0.0 and vz_new < 0.0:
        n_sup = -mass * vz_new / u
        vz_new = 0.0
    z_new = z + u * vz_new
    if z_new < 0.0:
        z_new = 0.0
        vz_new = 0.0
    speed = math.sqrt(vx * vx + vy * vy)
    scale = 1.0
    if speed > 0.0:
        scale = _slide_speed(speed, u * support_mu * n_sup / mass, eps) / speed
    vx_new = vx * scale
    vy_new = vy * scale
    return x + u * vx_new, y + u * vy_new, vx_new, vy_new, z_new, vz_new, zb_new, n_sup


def free_object_step_np(x, y, vx, vy, z, vz, zb, u, vbz, mass, inv_mass, gravity, support_mu, eps):
    """:func:`free_object_step` over arrays (samples).

    Parameters
    ----------
    x, y, vx, vy, z, vz, zb : float or ndarray
        The object's state row without ``n_support``
        (:data:`softtwin.contact.state.OBJ_STATE`; m, m/s).
    u : float
        The step, s.
    vbz : float or ndarray
        The base's lift speed, m/s.
    mass : float
        The object's mass, kg.
    inv_mass : float
        1 / mass, 1/kg (0: a fixed object).
    gravity : float
        Gravity, m/s^2.
    support_mu : float
        Friction coefficient of the support.
    eps : float
        Slip velocity of the regularised friction, m/s.

    Returns
    -------
    tuple of ndarray
        The new state row (x, y, vx, vy, z, vz, zb, n_support), in the columns' order.
    """
    zb_new = zb + u * vbz
    if inv_mass == 0.0:
        zero = np.zeros_like(np.asarray(x, dtype=float))
        return x + zero, y + zero, zero, zero, z + zero, zero, zb_new + zero, zero
    vz_new = vz - u * gravity
    rest = (z <= 0.0) & (vz_new < 0.0)
    n_sup = np.where(rest, -mass * vz_new / u, 0.0)
    vz_new = np.where(rest, 0.0, vz_new)
    z_new = z + u * vz_new
    landed = z_new < 0.0
    z_new = np.where(landed, 0.0, z_new)
    vz_new = np.where(landed, 0.0, vz_new)
    speed = np.sqrt(vx * vx + vy * vy)
    slow = _slide_speed_np(speed, u * support_mu * n_sup / mass, eps)
    scale = np.where(speed > 0.0, slow / np.where(speed > 0.0, speed, 1.0), 1.0)
    vx_new, vy_new = vx * scale, vy * scale
    return x + u * vx_new, y + u * vy_new, vx_new, vy_new, z_new, vz_new, zb_new, n_sup
