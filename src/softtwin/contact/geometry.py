"""Planar geometry of the contact model: constant-curvature finger arcs and closest points.

A finger of length L bent by theta (rad) is a circular arc of curvature kappa = theta / L that
starts at its base point b with unit tangent d (the straight finger's axis) and turns towards
its bending side n0 = sigma * rot90(d), sigma = +1 (counter-clockwise) or -1 (clockwise).
At arc length s the tangent has turned by phi = theta s / L and

    p(s) = b + s [ g1(phi) d + g2(phi) n0 ],   g1 = sin(phi) / phi,  g2 = (1 - cos phi) / phi,

which is written so that theta = 0 (the straight finger) needs no division by zero. The finger
is a band of half-thickness w around this centre line; its surface point in direction u
(unit, in the plane) is q = p + w u.

Objects are a circle (a cylinder standing out of the plane) or a rectangle (a box), rigid and
without rotation. Each finger touches an object at one point: the centre-line point closest to
the object (circle) or of smallest signed distance to it (box), found in closed form, never by
sampling.

Every function here comes twice: compiled scalar functions (numba, ``inline="always"``, for the
kernel) and numpy functions of the same name with a ``_np`` suffix that take arrays over samples
(for the numpy reference and the tests). Lengths are in m, angles in rad.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "arc_point",
    "arc_tangent",
    "arc_jacobian",
    "closest_on_arc",
    "box_sdf",
    "circle_contact_point",
    "box_contact_point",
    "arc_point_np",
    "arc_tangent_np",
    "arc_jacobian_np",
    "closest_on_arc_np",
    "box_sdf_np",
    "circle_contact_point_np",
    "box_contact_point_np",
    "THETA_STRAIGHT",
]

#: Below this bending angle (rad) a finger is treated as a straight segment when searching for
#: closest points (the arc then deviates from its chord by less than L * 1e-12 / 2).
THETA_STRAIGHT = 1e-12

# |phi| below which the series of g1, g2 and their derivatives replace the closed forms
_SERIES = 0.05


# ----------------------------------------------------------------------------- numba (scalar)
@njit(cache=True)
def _g1(phi):
    if abs(phi) < _SERIES:
        p2 = phi * phi
        return 1.0 - p2 / 6.0 * (1.0 - p2 / 20.0 * (1.0 - p2 / 42.0))
    return math.sin(phi) / phi


@njit(cache=True)
def _g2(phi):
    if phi == 0.0:
        return 0.0
    h = math.sin(0.5 * phi)
    return 2.0 * h * h / phi


@njit(cache=True)
def _dg1(phi):
    if abs(phi) < _SERIES:
        p2 = phi * phi
        return phi * (-1.0 / 3.0 + p2 * (1.0 / 30.0 + p2 * (-1.0 / 840.0 + p2 / 45360.0)))
    return (math.cos(phi) - math.sin(phi) / phi) / phi


@njit(cache=True)
def _dg2(phi):
    if abs(phi) < _SERIES:
        p2 = phi * phi
        return 0.5 + p2 * (-1.0 / 8.0 + p2 * (1.0 / 144.0 + p2 * (-1.0 / 5760.0 + p2 / 403200.0)))
    return (phi * math.sin(phi) - 1.0 + math.cos(phi)) / (phi * phi)


@njit(cache=True)
def arc_point(bx, by, dx, dy, nx, ny, length, theta, s):
    """Centre-line point p(s) of a finger bent by ``theta``; (x, y)."""
    phi = theta * s / length
    a = s * _g1(phi)
    b = s * _g2(phi)
    return bx + a * dx + b * nx, by + a * dy + b * ny


@njit(cache=True)
def arc_tangent(dx, dy, nx, ny, length, theta, s):
    """Unit tangent of the centre line at arc length ``s``; (x, y)."""
    phi = theta * s / length
    c = math.cos(phi)
    sn = math.sin(phi)
    return c * dx + sn * nx, c * dy + sn * ny


@njit(cache=True)
def arc_jacobian(dx, dy, nx, ny, length, theta, s):
    """dp(s)/dtheta at fixed ``s``, m/rad: how the centre-line point moves as the finger bends."""
    phi = theta * s / length
    f = s * s / length
    a = f * _dg1(phi)
    b = f * _dg2(phi)
    return a * dx + b * nx, a * dy + b * ny


@njit(cache=True)
def closest_on_arc(bx, by, dx, dy, nx, ny, length, theta, cx, cy):
    """Arc length s in [0, L] of the centre-line point closest to the point (cx, cy).

    On the full circle of the arc the closest point lies towards (cx, cy) from the circle's
    centre b + n0 / kappa, at turning angle phi* = atan2(theta c_d, L - theta c_n) with
    (c_d, c_n) the point's coordinates along d and n0 from the base (the arguments are scaled by
    theta so that a nearly straight finger loses no precision). If phi* is outside [0, theta] the
    closest point of the arc is its nearer end, because the distance to a point is unimodal
    around the circle.
    """
    rx = cx - bx
    ry = cy - by
    c_d = rx * dx + ry * dy
    c_n = rx * nx + ry * ny
    if theta < THETA_STRAIGHT:
        return min(max(c_d, 0.0), length)
    phi = math.atan2(theta * c_d, length - theta * c_n)
    if phi < 0.0:  # arcs that turn by more than pi
        phi += 2.0 * math.pi
    if phi <= theta:
        return phi * length / theta
    tx, ty = arc_point(bx, by, dx, dy, nx, ny, length, theta, length)
    d0 = rx * rx + ry * ry
    d1 = (cx - tx) * (cx - tx) + (cy - ty) * (cy - ty)
    return 0.0 if d0 <= d1 else length


@njit(cache=True)
def box_sdf(px, py, cx, cy, cos_a, sin_a, hx, hy):
    """Signed distance of (px, py) to a rectangle and its outward unit gradient; (sdf, gx, gy).

    The rectangle has centre (cx, cy), half-sizes (hx, hy) along its own axes, which are turned
    by angle a from x and y. Negative inside. Inside, the gradient is the normal of the nearest
    side.
    """
    rx = px - cx
    ry = py - cy
    qx = cos_a * rx + sin_a * ry
    qy = -sin_a * rx + cos_a * ry
    ex = abs(qx) - hx
    ey = abs(qy) - hy
    sx = 1.0 if qx >= 0.0 else -1.0
    sy = 1.0 if qy >= 0.0 else -1.0
    if ex > 0.0 or ey > 0.0:
        ox = max(ex, 0.0)
        oy = max(ey, 0.0)
        dist = math.sqrt(ox * ox + oy * oy)
        lx = sx * ox / dist
        ly = sy * oy / dist
    elif ex > ey:
        dist = ex
        lx, ly = sx, 0.0
    else:
        dist = ey
        lx, ly = 0.0, sy
    return dist, cos_a * lx - sin_a * ly, sin_a * lx + cos_a * ly


@njit(cache=True)
def circle_contact_point(bx, by, dx, dy, nx, ny, length, theta, cx, cy, radius):
    """Closest approach of a finger's centre line to a circle.

    Returns (gap, s, ux, uy): ``gap`` = distance from the centre line to the circle's surface
    (m; the finger's surface touches when gap < w), ``s`` the arc length of the closest
    centre-line point and (ux, uy) the unit normal from that point towards the circle's centre.
    """
    s = closest_on_arc(bx, by, dx, dy, nx, ny, length, theta, cx, cy)
    px, py = arc_point(bx, by, dx, dy, nx, ny, length, theta, s)
    rx = cx - px
    ry = cy - py
    dist = math.sqrt(rx * rx + ry * ry)
    if dist > 0.0:
        ux = rx / dist
        uy = ry / dist
    else:  # centre on the centre line: push along the bending normal
        tx, ty = arc_tangent(dx, dy, nx, ny, length, theta, s)
        ux, uy = -ty, tx
    return dist - radius, s, ux, uy


@njit(cache=True)
def _box_candidate(arc, box, s, best):
    """``best`` (sd, s, gx, gy) or, if it comes closer to the box, the arc's point at ``s``
    (``arc``: the leading arguments of :func:`arc_point`; ``box``: those of :func:`box_sdf`
    after the point)."""
    px, py = arc_point(arc[0], arc[1], arc[2], arc[3], arc[4], arc[5], arc[6], arc[7], s)
    sd, gx, gy = box_sdf(px, py, box[0], box[1], box[2], box[3], box[4], box[5])
    if sd < best[0]:
        return sd, s, gx, gy
    return best


@njit(cache=True)
def box_contact_point(bx, by, dx, dy, nx, ny, length, theta, cx, cy, cos_a, sin_a, hx, hy):
    """Closest approach of a finger's centre line to a rectangle (see :func:`box_sdf`).

    Returns (gap, s, ux, uy) as :func:`circle_contact_point`, with ``gap`` the smallest signed
    distance from the centre line to the rectangle and (ux, uy) the unit normal into it. The
    minimum is taken over the candidates where it can lie when the centre line stays outside the
    rectangle: the two ends of the arc, the arc point closest to each corner, and the arc point
    reaching furthest towards each side (where the arc's tangent is parallel to it). It is exact
    while the centre line is outside (penetration below the half-thickness w) and a close
    approximation deeper in.
    """
    arc = (bx, by, dx, dy, nx, ny, length, theta)
    box = (cx, cy, cos_a, sin_a, hx, hy)
    best = (1e300, 0.0, 0.0, 0.0)
    best = _box_candidate(arc, box, 0.0, best)
    best = _box_candidate(arc, box, length, best)
    for k in range(4):
        ex = hx if k == 0 or k == 3 else -hx
        ey = hy if k < 2 else -hy
        # corner k
        kx = cx + cos_a * ex - sin_a * ey
        ky = cy + sin_a * ex + cos_a * ey
        s = closest_on_arc(bx, by, dx, dy, nx, ny, length, theta, kx, ky)
        best = _box_candidate(arc, box, s, best)
        # side k: outward normal (+x, +y, -x, -y of the box frame)
        lx = 1.0 if k == 0 else (-1.0 if k == 2 else 0.0)
        ly = 1.0 if k == 1 else (-1.0 if k == 3 else 0.0)
        mx = cos_a * lx - sin_a * ly
        my = sin_a * lx + cos_a * ly
        if theta >= THETA_STRAIGHT:
            # the circle point furthest along -m: p - o parallel to -m
            phi = math.atan2(-(mx * dx + my * dy), mx * nx + my * ny)
            if phi < 0.0:
                phi += 2.0 * math.pi
            if phi <= theta:
                best = _box_candidate(arc, box, phi * length / theta, best)
    return best[0], best[1], -best[2], -best[3]


# ------------------------------------------------------------------------ numpy (over samples)
def _g1_np(phi):
    phi = np.asarray(phi, dtype=float)
    small = np.abs(phi) < _SERIES
    p2 = phi * phi
    safe = np.where(small, 1.0, phi)
    return np.where(
        small, 1.0 - p2 / 6.0 * (1.0 - p2 / 20.0 * (1.0 - p2 / 42.0)), np.sin(safe) / safe
    )


def _g2_np(phi):
    phi = np.asarray(phi, dtype=float)
    safe = np.where(phi == 0.0, 1.0, phi)
    return np.where(phi == 0.0, 0.0, 2.0 * np.sin(0.5 * phi) ** 2 / safe)


def _dg1_np(phi):
    phi = np.asarray(phi, dtype=float)
    small = np.abs(phi) < _SERIES
    p2 = phi * phi
    safe = np.where(small, 1.0, phi)
    series = phi * (-1.0 / 3.0 + p2 * (1.0 / 30.0 + p2 * (-1.0 / 840.0 + p2 / 45360.0)))
    return np.where(small, series, (np.cos(safe) - np.sin(safe) / safe) / safe)


def _dg2_np(phi):
    phi = np.asarray(phi, dtype=float)
    small = np.abs(phi) < _SERIES
    p2 = phi * phi
    safe = np.where(small, 1.0, phi)
    series = 0.5 + p2 * (-1.0 / 8.0 + p2 * (1.0 / 144.0 + p2 * (-1.0 / 5760.0 + p2 / 403200.0)))
    return np.where(small, series, (safe * np.sin(safe) - 1.0 + np.cos(safe)) / (safe * safe))


def arc_point_np(bx, by, dx, dy, nx, ny, length, theta, s):
    """:func:`arc_point` over arrays.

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
    theta : float or ndarray
        Bending angle, rad.
    s : float or ndarray
        Arc length along the centre line, m.

    Returns
    -------
    x, y : ndarray
        The centre-line point p(s), m.
    """
    phi = theta * s / length
    a = s * _g1_np(phi)
    b = s * _g2_np(phi)
    return bx + a * dx + b * nx, by + a * dy + b * ny


def arc_tangent_np(dx, dy, nx, ny, length, theta, s):
    """:func:`arc_tangent` over arrays.

    Parameters
    ----------
    dx, dy : float or ndarray
        Unit direction of the straight finger's axis.
    nx, ny : float or ndarray
        Unit normal towards the bending side, sigma rot90(d).
    length : float
        The finger's length, m.
    theta : float or ndarray
        Bending angle, rad.
    s : float or ndarray
        Arc length along the centre line, m.

    Returns
    -------
    tx, ty : ndarray
        The unit tangent at ``s``.
    """
    phi = theta * s / length
    return np.cos(phi) * dx + np.sin(phi) * nx, np.cos(phi) * dy + np.sin(phi) * ny


def arc_jacobian_np(dx, dy, nx, ny, length, theta, s):
    """:func:`arc_jacobian` over arrays.

    Parameters
    ----------
    dx, dy : float or ndarray
        Unit direction of the straight finger's axis.
    nx, ny : float or ndarray
        Unit normal towards the bending side, sigma rot90(d).
    length : float
        The finger's length, m.
    theta : float or ndarray
        Bending angle, rad.
    s : float or ndarray
        Arc length along the centre line, m.

    Returns
    -------
    jx, jy : ndarray
        dp(s)/dtheta at fixed ``s``, m/rad.
    """
    phi = theta * s / length
    f = s * s / length
    a = f * _dg1_np(phi)
    b = f * _dg2_np(phi)
    return a * dx + b * nx, a * dy + b * ny


def closest_on_arc_np(bx, by, dx, dy, nx, ny, length, theta, cx, cy):
    """:func:`closest_on_arc` over arrays.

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
    theta : float or ndarray
        Bending angle, rad.
    cx, cy : float or ndarray
        The point, m.

    Returns
    -------
    ndarray
        Arc length in [0, L] of the closest centre-line point, m.
    """
    theta = np.asarray(theta, dtype=float)
    rx, ry = cx - bx, cy - by
    c_d = rx * dx + ry * dy
    c_n = rx * nx + ry * ny
    straight = theta < THETA_STRAIGHT
    safe = np.where(straight, 1.0, theta)
    phi = np.arctan2(theta * c_d, length - theta * c_n)
    phi = np.where(phi < 0.0, phi + 2.0 * np.pi, phi)
    inside = phi <= theta
    tx, ty = arc_point_np(bx, by, dx, dy, nx, ny, length, theta, length)
    d0 = rx * rx + ry * ry
    d1 = (cx - tx) ** 2 + (cy - ty) ** 2
    end = np.where(d0 <= d1, 0.0, length)
    curved = np.where(inside, phi * length / safe, end)
    return np.where(straight, np.clip(c_d, 0.0, length), curved)


def box_sdf_np(px, py, cx, cy, cos_a, sin_a, hx, hy):
    """:func:`box_sdf` over arrays.

    Parameters
    ----------
    px, py : float or ndarray
        The point, m.
    cx, cy : float or ndarray
        The rectangle's centre, m.
    cos_a, sin_a : float or ndarray
        Cosine and sine of the rectangle's angle from x.
    hx, hy : float or ndarray
        The rectangle's half-sizes along its own axes, m.

    Returns
    -------
    sdf, gx, gy : ndarray
        Signed distance (m, negative inside) and the outward unit gradient.
    """
    rx, ry = px - cx, py - cy
    qx = cos_a * rx + sin_a * ry
    qy = -sin_a * rx + cos_a * ry
    ex, ey = np.abs(qx) - hx, np.abs(qy) - hy
    sx = np.where(qx >= 0.0, 1.0, -1.0)
    sy = np.where(qy >= 0.0, 1.0, -1.0)
    outside = (ex > 0.0) | (ey > 0.0)
    ox, oy = np.maximum(ex, 0.0), np.maximum(ey, 0.0)
    dout = np.sqrt(ox * ox + oy * oy)
    safe = np.where(outside, dout, 1.0)
    xside = ex > ey
    dist = np.where(outside, dout, np.where(xside, ex, ey))
    lx = np.where(outside, sx * ox / safe, np.where(xside, sx, 0.0))
    ly = np.where(outside, sy * oy / safe, np.where(xside, 0.0, sy))
    return dist, cos_a * lx - sin_a * ly, sin_a * lx + cos_a * ly


def circle_contact_point_np(bx, by, dx, dy, nx, ny, length, theta, cx, cy, radius):
    """:func:`circle_contact_point` over arrays.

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
    theta : float or ndarray
        Bending angle, rad.
    cx, cy : float or ndarray
        The circle's centre, m.
    radius : float
        The circle's radius, m.

    Returns
    -------
    gap, s, ux, uy : ndarray
        As :func:`circle_contact_point`.
    """
    s = closest_on_arc_np(bx, by, dx, dy, nx, ny, length, theta, cx, cy)
    px, py = arc_point_np(bx, by, dx, dy, nx, ny, length, theta, s)
    rx, ry = cx - px, cy - py
    dist = np.sqrt(rx * rx + ry * ry)
    tx, ty = arc_tangent_np(dx, dy, nx, ny, length, theta, s)
    safe = np.where(dist > 0.0, dist, 1.0)
    ux = np.where(dist > 0.0, rx / safe, -ty)
    uy = np.where(dist > 0.0, ry / safe, tx)
    return dist - radius, s, ux, uy


def box_contact_point_np(bx, by, dx, dy, nx, ny, length, theta, cx, cy, cos_a, sin_a, hx, hy):
    """:func:`box_contact_point` over arrays.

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
    theta : float or ndarray
        Bending angle, rad.
    cx, cy : float or ndarray
        The rectangle's centre, m.
    cos_a, sin_a : float or ndarray
        Cosine and sine of the rectangle's angle from x.
    hx, hy : float or ndarray
        The rectangle's half-sizes along its own axes, m.

    Returns
    -------
    gap, s, ux, uy : ndarray
        As :func:`box_contact_point`.
    """
    theta = np.asarray(theta, dtype=float)
    shape = np.broadcast(theta, cx, cy).shape
    best = np.full(shape, 1e300)
    best_s = np.zeros(shape)
    best_gx = np.zeros(shape)
    best_gy = np.zeros(shape)

    def consider(s, ok=True):
        nonlocal best, best_s, best_gx, best_gy
        s = np.broadcast_to(s, shape)
        px, py = arc_point_np(bx, by, dx, dy, nx, ny, length, theta, s)
        sd, gx, gy = box_sdf_np(px, py, cx, cy, cos_a, sin_a, hx, hy)
        better = ok & (sd < best)
        best = np.where(better, sd, best)
        best_s = np.where(better, s, best_s)
        best_gx = np.where(better, gx, best_gx)
        best_gy = np.where(better, gy, best_gy)

    consider(0.0)
    consider(length)
    safe = np.where(theta >= THETA_STRAIGHT, theta, 1.0)
    for k in range(4):
        ex = hx if k in (0, 3) else -hx
        ey = hy if k < 2 else -hy
        kx = cx + cos_a * ex - sin_a * ey
        ky = cy + sin_a * ex + cos_a * ey
        consider(closest_on_arc_np(bx, by, dx, dy, nx, ny, length, theta, kx, ky))
        lx = {0: 1.0, 2: -1.0}.get(k, 0.0)
        ly = {1: 1.0, 3: -1.0}.get(k, 0.0)
        mx = cos_a * lx - sin_a * ly
        my = sin_a * lx + cos_a * ly
        phi = np.arctan2(-(mx * dx + my * dy), mx * nx + my * ny)
        phi = np.where(phi < 0.0, phi + 2.0 * np.pi, phi)
        ok = (theta >= THETA_STRAIGHT) & (phi <= theta)
        consider(np.where(ok, phi * length / safe, 0.0), ok)
    return best, best_s, -best_gx, -best_gy
