"""Contact geometry against independent calculations: integrated tangents, finite differences,
brute-force closest points; compiled functions against their numpy twins."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

from softtwin.contact import geometry as g

L = 0.1


def finger(angle=1.3, bend=-1, base=(-0.04, 0.01)):
    dx, dy = math.cos(angle), math.sin(angle)
    return base[0], base[1], dx, dy, -bend * dy, bend * dx


def dense_arc(row, theta, n=20001):
    s = np.linspace(0.0, L, n)
    x, y = g.arc_point_np(*row, L, theta, s)
    return s, x, y


@pytest.mark.parametrize("theta", [0.0, 1e-9, 0.3, 1.7, 2.79, 4.0])
@pytest.mark.parametrize("bend", [-1, 1])
def test_arc_point_is_the_integral_of_its_tangent(theta, bend):
    """p(s) = b + integral of the unit tangent, which turns by theta s / L (trapezoid oracle)."""
    row = finger(bend=bend)
    s = np.linspace(0.0, L, 40001)
    tx, ty = g.arc_tangent_np(row[2], row[3], row[4], row[5], L, theta, s)
    ds = s[1] - s[0]
    ix = row[0] + np.concatenate([[0.0], np.cumsum(0.5 * (tx[1:] + tx[:-1]) * ds)])
    iy = row[1] + np.concatenate([[0.0], np.cumsum(0.5 * (ty[1:] + ty[:-1]) * ds)])
    x, y = g.arc_point_np(*row, L, theta, s)
    assert np.max(np.hypot(x - ix, y - iy)) < 1e-10
    # the tangent has turned by bend * theta at the tip, towards the bending side
    ang0 = math.atan2(row[3], row[2])
    assert math.isclose(
        math.atan2(ty[-1], tx[-1]) % (2 * math.pi),
        (ang0 + bend * theta) % (2 * math.pi),
        abs_tol=1e-12,
    )


@pytest.mark.parametrize("theta", [0.0, 1e-6, 0.04, 0.06, 0.8, 2.5])
def test_arc_jacobian_matches_finite_differences(theta):
    row = finger()
    s = np.linspace(0.0, L, 11)
    h = 1e-6

    def p(th):
        return np.array(g.arc_point_np(*row, L, th, s))

    if theta >= h:  # central difference
        fd = (p(theta + h) - p(theta - h)) / (2 * h)
    else:  # one-sided, second order
        fd = (-3 * p(theta) + 4 * p(theta + h) - p(theta + 2 * h)) / (2 * h)
    jx, jy = g.arc_jacobian_np(row[2], row[3], row[4], row[5], L, theta, s)
    np.testing.assert_allclose(jx, fd[0], atol=1e-9)
    np.testing.assert_allclose(jy, fd[1], atol=1e-9)


def test_series_and_closed_forms_meet_smoothly():
    """Either side of the switch between the series and the closed forms the functions agree."""
    row = finger()
    for phi in (g._SERIES * (1 - 1e-9), g._SERIES * (1 + 1e-9)):
        theta = phi  # at s = L, phi = theta
        p = g.arc_point(*row, L, theta, L)
        q = g.arc_point(*row, L, theta * (1 + 2e-9), L)
        assert np.hypot(p[0] - q[0], p[1] - q[1]) < 1e-10
        j = g.arc_jacobian(row[2], row[3], row[4], row[5], L, theta, L)
        k = g.arc_jacobian(row[2], row[3], row[4], row[5], L, theta * (1 + 2e-9), L)
        assert np.hypot(j[0] - k[0], j[1] - k[1]) < 1e-9


@settings(max_examples=150, deadline=None)
@given(
    theta=hs.one_of(hs.just(0.0), hs.floats(1e-8, 2 * math.pi - 0.01)),
    px=hs.floats(-0.2, 0.2),
    py=hs.floats(-0.2, 0.2),
    angle=hs.floats(-math.pi, math.pi),
    bend=hs.sampled_from([-1, 1]),
)
def test_closest_point_on_arc_is_the_brute_force_one(theta, px, py, angle, bend):
    row = finger(angle=angle, bend=bend, base=(0.0, 0.0))
    s_star = g.closest_on_arc(*row, L, theta, px, py)
    assert 0.0 <= s_star <= L
    x, y = g.arc_point(*row, L, theta, s_star)
    _s, ax, ay = dense_arc(row, theta)
    brute = np.min(np.hypot(ax - px, ay - py))
    # never farther than the best of 20001 samples (spacing 5 um), and not much closer
    assert math.hypot(x - px, y - py) <= brute + 1e-12
    assert math.hypot(x - px, y - py) >= brute - 5e-6


def test_closest_point_special_cases():
    row = finger(angle=math.pi / 2, bend=-1, base=(0.0, 0.0))  # along +y, curling to +x
    # straight finger: projection onto the segment, clipped to its ends
    assert g.closest_on_arc(*row, L, 0.0, 0.3, 0.05) == pytest.approx(0.05)
    assert g.closest_on_arc(*row, L, 0.0, 0.0, -1.0) == 0.0
    assert g.closest_on_arc(*row, L, 0.0, 0.0, 1.0) == L
    # bent: a point at the arc's circle centre is equidistant; any s is a closest point
    theta = 1.0
    cx, cy = row[0] + row[4] * L / theta, row[1] + row[5] * L / theta
    s = g.closest_on_arc(*row, L, theta, cx, cy)
    px, py = g.arc_point(*row, L, theta, s)
    assert math.hypot(px - cx, py - cy) == pytest.approx(L / theta, rel=1e-12)


@pytest.mark.parametrize("angle", [0.0, 0.4, -1.2])
def test_box_sdf_against_brute_force_and_finite_differences(angle):
    rng = np.random.default_rng(7)
    cx, cy, hx, hy = 0.01, -0.02, 0.03, 0.015
    ca, sa = math.cos(angle), math.sin(angle)
    # brute force: distance to a dense outline, sign from the box-frame coordinates
    t = np.linspace(0, 1, 4001)
    local = np.concatenate(
        [
            np.stack([-hx + 2 * hx * t, np.full_like(t, hy)], 1),
            np.stack([-hx + 2 * hx * t, np.full_like(t, -hy)], 1),
            np.stack([np.full_like(t, hx), -hy + 2 * hy * t], 1),
            np.stack([np.full_like(t, -hx), -hy + 2 * hy * t], 1),
        ]
    )
    ox = cx + ca * local[:, 0] - sa * local[:, 1]
    oy = cy + sa * local[:, 0] + ca * local[:, 1]
    for px, py in rng.uniform(-0.08, 0.08, (200, 2)):
        d, gx, gy = g.box_sdf(px, py, cx, cy, ca, sa, hx, hy)
        qx = ca * (px - cx) + sa * (py - cy)
        qy = -sa * (px - cx) + ca * (py - cy)
        inside = abs(qx) < hx and abs(qy) < hy
        brute = np.min(np.hypot(ox - px, oy - py)) * (-1 if inside else 1)
        assert d == pytest.approx(brute, abs=3e-5)
        assert math.hypot(gx, gy) == pytest.approx(1.0)
        e = 1e-7
        fx = (
            g.box_sdf(px + e, py, cx, cy, ca, sa, hx, hy)[0]
            - g.box_sdf(px - e, py, cx, cy, ca, sa, hx, hy)[0]
        ) / (2 * e)
        fy = (
            g.box_sdf(px, py + e, cx, cy, ca, sa, hx, hy)[0]
            - g.box_sdf(px, py - e, cx, cy, ca, sa, hx, hy)[0]
        ) / (2 * e)
        ex, ey = abs(qx) - hx, abs(qy) - hy
        if abs(ex) > 1e-5 and abs(ey) > 1e-5 and abs(ex - ey) > 1e-5:  # away from the kinks
            assert fx == pytest.approx(gx, abs=1e-5) and fy == pytest.approx(gy, abs=1e-5)


@settings(max_examples=120, deadline=None)
@given(
    theta=hs.floats(0.0, 2.7),
    cx=hs.floats(-0.1, 0.1),
    cy=hs.floats(-0.05, 0.15),
    angle=hs.floats(-math.pi, math.pi),
    hx=hs.floats(0.003, 0.05),
    hy=hs.floats(0.003, 0.05),
)
def test_box_contact_point_is_the_brute_force_minimum(theta, cx, cy, angle, hx, hy):
    """While the centre line stays outside the box the closed-form candidates find the minimum
    of the signed distance over the whole arc."""
    row = finger(angle=math.pi / 2, bend=-1, base=(-0.045, 0.0))
    ca, sa = math.cos(angle), math.sin(angle)
    s, ax, ay = dense_arc(row, theta, n=8001)
    sd = g.box_sdf_np(ax, ay, cx, cy, ca, sa, hx, hy)[0]
    gap, s_star, ux, uy = g.box_contact_point(*row, L, theta, cx, cy, ca, sa, hx, hy)
    assert math.hypot(ux, uy) == pytest.approx(1.0)
    # it is the signed distance of one point of the arc, so never below the minimum; the
    # samples miss the minimum by at most half their spacing (a distance is 1-Lipschitz)
    half_spacing = 0.5 * (s[1] - s[0])
    assert gap >= sd.min() - half_spacing
    if sd.min() > 0.0:
        assert gap == pytest.approx(sd.min(), abs=half_spacing)


def test_circle_contact_point_gap_and_normal():
    row = finger(angle=math.pi / 2, bend=-1, base=(-0.045, 0.0))
    for theta in (0.0, 0.5, 1.2):
        gap, s, ux, uy = g.circle_contact_point(*row, L, theta, 0.0, 0.05, 0.03)
        _s, ax, ay = dense_arc(row, theta)
        assert gap == pytest.approx(np.min(np.hypot(ax, ay - 0.05)) - 0.03, abs=1e-8)
        px, py = g.arc_point(*row, L, theta, s)
        # the normal points from the contact point to the centre
        assert ux == pytest.approx((0.0 - px) / (gap + 0.03))
        assert uy == pytest.approx((0.05 - py) / (gap + 0.03))


def test_numba_functions_match_numpy_twins():
    rng = np.random.default_rng(3)
    n = 300
    theta = np.concatenate([[0.0, 1e-13, 0.01], rng.uniform(0, 2 * math.pi, n - 3)])
    s = rng.uniform(0, L, n)
    cx, cy = rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.15, n)
    ang = rng.uniform(-math.pi, math.pi, n)
    ca, sa = np.cos(ang), np.sin(ang)
    hx, hy = rng.uniform(0.005, 0.04, n), rng.uniform(0.005, 0.04, n)
    row = finger()
    pairs = [
        (g.arc_point, g.arc_point_np, lambda k: (*row, L, theta[k], s[k])),
        (g.arc_tangent, g.arc_tangent_np, lambda k: (*row[2:], L, theta[k], s[k])),
        (g.arc_jacobian, g.arc_jacobian_np, lambda k: (*row[2:], L, theta[k], s[k])),
        (g.closest_on_arc, g.closest_on_arc_np, lambda k: (*row, L, theta[k], cx[k], cy[k])),
        (g.box_sdf, g.box_sdf_np, lambda k: (cx[k], cy[k], 0.01, 0.02, ca[k], sa[k], hx[k], hy[k])),
        (
            g.circle_contact_point,
            g.circle_contact_point_np,
            lambda k: (*row, L, theta[k], cx[k], cy[k], hx[k]),
        ),
        (
            g.box_contact_point,
            g.box_contact_point_np,
            lambda k: (*row, L, theta[k], cx[k], cy[k], ca[k], sa[k], hx[k], hy[k]),
        ),
    ]
    for fast, slow, args in pairs:
        for k in range(0, n, 7):
            a = np.atleast_1d(fast(*args(k)))
            b = np.array([np.asarray(v).item() for v in np.atleast_1d(slow(*args(k)))])
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15, err_msg=fast.__name__)
