"""Contact forces: Hunt-Crossley normal force with a Hertz stiffness, regularised Coulomb friction.

Normal force of a penetration d >= 0 (m) growing at rate d' (m/s), in N:

    F_n = max(0, k d^1.5 + lambda d^1.5 d'),   lambda = 1.5 alpha k     (Hunt & Crossley 1975)

with the Hertz stiffness of two elastic bodies of moduli E1, E2 (Pa), Poisson ratios nu1, nu2
and radii of curvature R1, R2 (m) at the contact (K. L. Johnson, *Contact Mechanics*, 1985):

    k = 4/3 E* sqrt(R*),   1/E* = (1 - nu1^2)/E1 + (1 - nu2^2)/E2,   1/R* = 1/R1 + 1/R2.

alpha (s/m) is the Hunt-Crossley damping factor; at low impact speed v the coefficient of
restitution is about 1 - alpha v. The force is clipped at zero: the contact never pulls.

Friction is regularised Coulomb friction: a slip velocity v_t (in the tangent plane of the
contact: along the contact's tangent in the plane and along the lift axis) gives the force
mu F_n v_t / sqrt(|v_t|^2 + eps^2), which is Coulomb's mu F_n once |v_t| >> eps and a steep
viscous law below it. :func:`regularised_friction` also returns its Jacobian, so that the
kernel can treat friction implicitly (a small eps then costs no stability).

:func:`finger_contact` gives the normal contact of one finger and the object and the
kinematics the friction and the finger equation need. Each compiled function has a numpy twin
(``_np``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from softtwin.contact.geometry import (
    arc_jacobian,
    arc_jacobian_np,
    box_contact_point,
    box_contact_point_np,
    circle_contact_point,
    circle_contact_point_np,
)

__all__ = [
    "SHAPE_CIRCLE",
    "SHAPE_BOX",
    "hertz_stiffness",
    "hunt_crossley",
    "hunt_crossley_np",
    "regularised_friction",
    "regularised_friction_np",
    "finger_contact",
    "finger_contact_np",
]

#: Shape codes of the object parameter vector.
SHAPE_CIRCLE = 0
SHAPE_BOX = 1


def hertz_stiffness(e1: float, nu1: float, e2: float, nu2: float, r1: float, r2: float) -> float:
    """Hertz contact stiffness k = 4/3 E* sqrt(R*) of two elastic bodies.

    Parameters
    ----------
    e1, e2 : float
        Young's moduli of the two bodies, Pa (> 0; ``e2 = inf``: a rigid body).
    nu1, nu2 : float
        Their Poisson ratios, in [0, 0.5].
    r1, r2 : float
        Their radii of curvature at the contact, m (> 0; ``r2 = inf``: a flat face).

    Returns
    -------
    float
        k, N/m^1.5 (the normal force of a penetration d is k d^1.5).

    Raises
    ------
    ValueError
        If a modulus or radius is not positive or a Poisson ratio is outside [0, 0.5].

    Examples
    --------
    >>> round(hertz_stiffness(1e6, 0.5, math.inf, 0.0, 0.01, math.inf), 1)  # rigid flat
    177777.8
    """
    for name, v in (("e1", e1), ("e2", e2), ("r1", r1), ("r2", r2)):
        if not v > 0:
            raise ValueError(f"{name} = {v!r}: allowed > 0")
    for name, v in (("nu1", nu1), ("nu2", nu2)):
        if not 0.0 <= v <= 0.5:
            raise ValueError(f"{name} = {v!r}: allowed 0 <= nu <= 0.5")
    inv_e = (1.0 - nu1 * nu1) / e1 + (0.0 if math.isinf(e2) else (1.0 - nu2 * nu2) / e2)
    inv_r = 1.0 / r1 + (0.0 if math.isinf(r2) else 1.0 / r2)
    return 4.0 / 3.0 / inv_e * math.sqrt(1.0 / inv_r)


@njit(cache=True)
def hunt_crossley(d, d_rate, k, lam):
    """Normal force (N) of penetration ``d`` (m) changing at ``d_rate`` (m/s); 0 when apart."""
    if d <= 0.0:
        return 0.0
    d15 = d * math.sqrt(d)
    return max(k * d15 + lam * d15 * d_rate, 0.0)


def hunt_crossley_np(d, d_rate, k, lam):
    """:func:`hunt_crossley` over arrays.

    Parameters
    ----------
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
    ndarray
        Normal force, N (0 where apart).
    """
    d = np.asarray(d, dtype=float)
    dp = np.maximum(d, 0.0)
    d15 = dp * np.sqrt(dp)
    return np.where(d > 0.0, np.maximum(k * d15 + lam * d15 * d_rate, 0.0), 0.0)


@njit(cache=True)
def regularised_friction(fn, mu, s1, s2, eps):
    """Regularised Coulomb friction and its slope for a slip velocity (s1, s2), m/s.

    The force on the body the slip is measured against is f = mu F_n s / sqrt(|s|^2 + eps^2)
    (N, along the slip); its Jacobian df/ds = mu F_n (I / r - s s^T / r^3), r = sqrt(|s|^2 +
    eps^2), is symmetric positive definite. Returns (f1, f2, d11, d12, d22).
    """
    r2 = s1 * s1 + s2 * s2 + eps * eps
    r = math.sqrt(r2)
    a = mu * fn / r
    b = a / r2
    return a * s1, a * s2, a - b * s1 * s1, -b * s1 * s2, a - b * s2 * s2


def regularised_friction_np(fn, mu, s1, s2, eps):
    """:func:`regularised_friction` over arrays.

    Parameters
    ----------
    fn : float or ndarray
        Normal force, N.
    mu : float
        Friction coefficient.
    s1, s2 : float or ndarray
        Slip velocity, m/s.
    eps : float
        Slip velocity of the regularisation, m/s.

    Returns
    -------
    f1, f2, d11, d12, d22 : ndarray
        The friction force (N) and its Jacobian (N s/m), as :func:`regularised_friction`.
    """
    r2 = s1 * s1 + s2 * s2 + eps * eps
    r = np.sqrt(r2)
    a = mu * fn / r
    b = a / r2
    return a * s1, a * s2, a - b * s1 * s1, -b * s1 * s2, a - b * s2 * s2


@njit(cache=True)
def finger_contact(
    bx,
    by,
    dx,
    dy,
    nx,
    ny,
    sigma,
    length,
    w,
    theta,
    omega,
    shape,
    ox,
    oy,
    ovx,
    ovy,
    radius,
    cos_a,
    sin_a,
    hx,
    hy,
    k,
    lam,
):
    """Normal contact of one finger (bent by ``theta``, bending at ``omega`` rad/s) with the
    object at (ox, oy) m moving at (ovx, ovy) m/s.

    ``shape`` is :data:`SHAPE_CIRCLE` (uses ``radius``) or :data:`SHAPE_BOX` (uses the angle's
    ``cos_a``, ``sin_a`` and half-sizes ``hx``, ``hy``); ``sigma`` is the finger's bending side
    (+1 or -1), ``w`` its half-thickness, ``k`` and ``lam`` the Hunt-Crossley coefficients.

    Returns ``(fn, ux, uy, jn, jt, d)``:

    - ``fn``: normal force (N) pressing the object along the unit normal (ux, uy), from the
      finger into the object; the finger feels -fn (ux, uy), a torque -fn jn about its base;
    - ``jn``, ``jt``: how fast the finger's contact point moves along the normal and along the
      tangent t = (-uy, ux) per unit bending, m/rad (the generalised force of a contact force
      f on the finger is f . (jn u + jt t));
    - ``d``: the penetration, m (negative: the gap).
    """
    if shape == SHAPE_CIRCLE:
        gap, s, ux, uy = circle_contact_point(bx, by, dx, dy, nx, ny, length, theta, ox, oy, radius)
    else:
        gap, s, ux, uy = box_contact_point(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, cos_a, sin_a, hx, hy
        )
    d = w - gap
    if d <= 0.0:
        return 0.0, ux, uy, 0.0, 0.0, d
    jx, jy = arc_jacobian(dx, dy, nx, ny, length, theta, s)
    jn = jx * ux + jy * uy
    # the surface point q = p + w u turns with the finger's cross-section: dq/dtheta adds
    # w (d psi / d theta) t with d psi / d theta = sigma s / L
    jt = -jx * uy + jy * ux + w * sigma * s / length
    d_rate = jn * omega - (ovx * ux + ovy * uy)
    return hunt_crossley(d, d_rate, k, lam), ux, uy, jn, jt, d


def finger_contact_np(
    bx,
    by,
    dx,
    dy,
    nx,
    ny,
    sigma,
    length,
    w,
    theta,
    omega,
    shape,
    ox,
    oy,
    ovx,
    ovy,
    radius,
    cos_a,
    sin_a,
    hx,
    hy,
    k,
    lam,
):
    """:func:`finger_contact` over arrays (samples).

    Parameters
    ----------
    bx, by : float or ndarray
        Base point of the finger, m.
    dx, dy : float or ndarray
        Unit direction of the straight finger's axis.
    nx, ny : float or ndarray
        Unit normal towards the bending side, sigma rot90(d).
    sigma : float or ndarray
        Bending side, +1 (counter-clockwise) or -1.
    length : float
        The finger's length, m.
    w : float
        The finger's half-thickness, m.
    theta : float or ndarray
        Bending angle, rad.
    omega : float or ndarray
        Bending speed, rad/s.
    shape : int
        SHAPE_CIRCLE or SHAPE_BOX.
    ox, oy : float or ndarray
        The object's position, m.
    ovx, ovy : float or ndarray
        The object's velocity in the plane, m/s.
    radius : float
        The circle's radius, m.
    cos_a, sin_a : float or ndarray
        Cosine and sine of the rectangle's angle from x.
    hx, hy : float or ndarray
        The rectangle's half-sizes along its own axes, m.
    k : float
        Hertz stiffness, N/m^1.5.
    lam : float
        Hunt-Crossley damping lambda, N s/m^2.5.

    Returns
    -------
    fn, ux, uy, jn, jt, d : ndarray
        As :func:`finger_contact` (jn and jt zero where apart).
    """
    if shape == SHAPE_CIRCLE:
        gap, s, ux, uy = circle_contact_point_np(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, radius
        )
    else:
        gap, s, ux, uy = box_contact_point_np(
            bx, by, dx, dy, nx, ny, length, theta, ox, oy, cos_a, sin_a, hx, hy
        )
    d = w - gap
    touching = d > 0.0
    jx, jy = arc_jacobian_np(dx, dy, nx, ny, length, theta, s)
    jn = jx * ux + jy * uy
    jt = -jx * uy + jy * ux + w * sigma * s / length
    d_rate = jn * omega - (ovx * ux + ovy * uy)
    fn = hunt_crossley_np(d, d_rate, k, lam)
    zero = np.zeros_like(fn)
    return fn, ux, uy, np.where(touching, jn, zero), np.where(touching, jt, zero), d
