"""Contact forces against closed forms and independent integrations."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs
from scipy.integrate import solve_ivp

from softtwin.contact import forces as f
from softtwin.contact import geometry as g

L, W = 0.1, 0.008


def test_hertz_stiffness_closed_forms():
    # a sphere of radius R on a rigid flat: k = 4/3 E / (1 - nu^2) sqrt(R)  (Johnson, eq. 4.22)
    e, nu, r = 1.2e6, 0.45, 0.012
    assert f.hertz_stiffness(e, nu, math.inf, 0.3, r, math.inf) == pytest.approx(
        4 / 3 * e / (1 - nu**2) * math.sqrt(r), rel=1e-12
    )
    # two equal spheres: E* = E / (2 (1 - nu^2)), R* = R / 2
    assert f.hertz_stiffness(e, nu, e, nu, r, r) == pytest.approx(
        4 / 3 * e / (2 * (1 - nu**2)) * math.sqrt(r / 2), rel=1e-12
    )
    # symmetric in the two bodies
    a = f.hertz_stiffness(0.5e6, 0.49, 2e9, 0.35, 0.008, 0.03)
    assert a == pytest.approx(f.hertz_stiffness(2e9, 0.35, 0.5e6, 0.49, 0.03, 0.008), rel=1e-14)


@pytest.mark.parametrize("bad", [dict(e1=-1.0), dict(r2=0.0), dict(nu1=0.6), dict(nu2=-0.1)])
def test_hertz_stiffness_refuses_bad_values(bad):
    args = dict(e1=1e6, nu1=0.4, e2=1e9, nu2=0.3, r1=0.01, r2=0.02) | bad
    with pytest.raises(ValueError, match=next(iter(bad))):
        f.hertz_stiffness(**args)


def test_hunt_crossley_pieces():
    k, lam = 7e4, 1e5
    assert f.hunt_crossley(-1e-4, 1.0, k, lam) == 0.0
    assert f.hunt_crossley(0.0, 1.0, k, lam) == 0.0
    d = 2e-3
    assert f.hunt_crossley(d, 0.0, k, lam) == pytest.approx(k * d**1.5)
    assert f.hunt_crossley(d, 0.01, k, lam) == pytest.approx(k * d**1.5 + lam * d**1.5 * 0.01)
    # it never pulls: a fast separation clips at zero
    assert f.hunt_crossley(d, -10.0, k, lam) == 0.0


@pytest.mark.parametrize("alpha,v", [(0.2, 0.01), (1.0, 0.01), (0.5, 0.04)])
def test_hunt_crossley_restitution_is_one_minus_alpha_v(alpha, v):
    """A mass hitting a Hunt-Crossley wall at low speed v rebounds at e v with e ~ 1 - alpha v
    (Hunt & Crossley 1975): integrated with solve_ivp, an independent integrator."""
    k, m = 7e4, 0.05
    lam = 1.5 * alpha * k

    def rhs(_t, y):
        return [y[1], -f.hunt_crossley(y[0], y[1], k, lam) / m]

    def leave(_t, y):
        return y[0]

    leave.terminal, leave.direction = True, -1
    sol = solve_ivp(
        rhs, (0, 1), [0.0, v], events=leave, rtol=1e-10, atol=1e-14, max_step=1e-5, first_step=1e-9
    )
    e = -sol.y_events[0][0][1] / v
    assert e < 1.0
    assert (1 - e) == pytest.approx(alpha * v, rel=0.05)


@settings(max_examples=100, deadline=None)
@given(
    fn=hs.floats(0.0, 50.0),
    mu=hs.floats(0.0, 2.0),
    s1=hs.floats(-1, 1),
    s2=hs.floats(-1, 1),
    eps=hs.floats(1e-6, 1e-2),
)
def test_regularised_friction_is_bounded_and_its_jacobian_is_right(fn, mu, s1, s2, eps):
    f1, f2, d11, d12, d22 = f.regularised_friction(fn, mu, s1, s2, eps)
    mag = math.hypot(f1, f2)
    assert mag <= mu * fn * (1 + 1e-12)
    assert f1 * s1 + f2 * s2 >= 0.0  # along the slip: it only dissipates
    if math.hypot(s1, s2) > 1e3 * eps:
        assert mag == pytest.approx(mu * fn, rel=1e-5)
    # symmetric positive (semi-)definite Jacobian, matching central differences
    assert d11 >= 0 and d22 >= 0 and d11 * d22 - d12 * d12 >= -1e-9 * (d11 * d22 + 1e-300)
    h = 1e-3 * eps
    a = np.array(f.regularised_friction(fn, mu, s1 + h, s2, eps)[:2])
    b = np.array(f.regularised_friction(fn, mu, s1 - h, s2, eps)[:2])
    c = np.array(f.regularised_friction(fn, mu, s1, s2 + h, eps)[:2])
    dd = np.array(f.regularised_friction(fn, mu, s1, s2 - h, eps)[:2])
    scale = mu * fn / eps + 1e-12
    np.testing.assert_allclose((a - b) / (2 * h), [d11, d12], atol=1e-5 * scale)
    np.testing.assert_allclose((c - dd) / (2 * h), [d12, d22], atol=1e-5 * scale)


def layout(bend=-1, base=(-0.045, 0.0), angle=math.pi / 2):
    dx, dy = math.cos(angle), math.sin(angle)
    return base[0], base[1], dx, dy, -bend * dy, bend * dx, float(bend)


CIRCLE = (f.SHAPE_CIRCLE, 0.0, 0.05, 0.0, 0.0, 0.03, 1.0, 0.0, 0.0, 0.0)
BOX = (f.SHAPE_BOX, 0.002, 0.05, 0.0, 0.0, 0.0, math.cos(0.3), math.sin(0.3), 0.022, 0.03)


def penetration(row, theta, body):
    shape, ox, oy, _vx, _vy, radius, ca, sa, hx, hy = body
    if shape == f.SHAPE_CIRCLE:
        gap = g.circle_contact_point(*row[:6], L, theta, ox, oy, radius)[0]
    else:
        gap = g.box_contact_point(*row[:6], L, theta, ox, oy, ca, sa, hx, hy)[0]
    return W - gap


@pytest.mark.parametrize("body", [CIRCLE, BOX], ids=["cylinder", "box"])
def test_contact_torque_is_minus_the_gradient_of_the_hertz_energy(body):
    """Without damping the contact is conservative: Q = -dU/dtheta with U = 0.4 k d^2.5 (for
    the box while its closest point is exact: penetration below the finger's half-thickness)."""
    row, k = layout(), 7e4
    thetas = np.linspace(0.0, 1.6, 161)
    d = np.array([penetration(row, t, body) for t in thetas])
    assert (d > 0).any() and (d < 0).any()
    deep = W if body[0] == f.SHAPE_BOX else np.inf
    assert ((d > 2e-5) & (d < deep)).sum() > 20
    for th in thetas[(d > 2e-5) & (d < deep) & (thetas > 0.01)]:
        fn, ux, uy, jn, jt, dd = f.finger_contact(*row, L, W, th, 0.0, *body, k, 0.0)
        h = 1e-7
        u1 = 0.4 * k * max(penetration(row, th + h, body), 0.0) ** 2.5
        u0 = 0.4 * k * max(penetration(row, th - h, body), 0.0) ** 2.5
        assert -fn * jn == pytest.approx(-(u1 - u0) / (2 * h), rel=1e-5, abs=1e-9)
        assert dd == pytest.approx(penetration(row, th, body))
        assert fn == pytest.approx(k * dd**1.5)


def test_tangential_kinematics_of_the_surface_point():
    """jt: speed along the tangent of the finger's surface point in contact, per unit bending;
    the oracle moves that material point with the finger's own tangent (finite differences)."""
    row = layout()
    for th in (0.6, 0.9, 1.3):
        fn, ux, uy, jn, jt, _d = f.finger_contact(*row, L, W, th, 0.0, *CIRCLE, 7e4, 0.0)
        assert fn > 0
        s = g.closest_on_arc(*row[:6], L, th, CIRCLE[1], CIRCLE[2])

        def material_point(t_):
            px, py = g.arc_point(*row[:6], L, t_, s)
            t0 = g.arc_tangent(*row[2:6], L, th, s)
            t1 = g.arc_tangent(*row[2:6], L, t_, s)
            turn = math.atan2(t0[0] * t1[1] - t0[1] * t1[0], t0[0] * t1[0] + t0[1] * t1[1])
            c, sn = math.cos(turn), math.sin(turn)
            return np.array([px + W * (c * ux - sn * uy), py + W * (sn * ux + c * uy)])

        h = 1e-7
        vel = (material_point(th + h) - material_point(th - h)) / (2 * h)
        assert vel @ [ux, uy] == pytest.approx(jn, rel=1e-6, abs=1e-12)
        assert vel @ [-uy, ux] == pytest.approx(jt, rel=1e-6, abs=1e-12)


def test_apart_means_no_force():
    fn, _ux, _uy, jn, jt, d = f.finger_contact(*layout(), L, W, 0.0, 0.3, *CIRCLE, 7e4, 1e5)
    assert fn == 0.0 and jn == 0.0 and jt == 0.0 and d < 0.0


def test_numba_functions_match_numpy_twins():
    rng = np.random.default_rng(11)
    row = layout()
    for body in (CIRCLE, BOX):
        th = rng.uniform(0, 2.0, 200)
        om = rng.normal(0, 1, 200)
        ovx, ovy = rng.normal(0, 0.05, 200), rng.normal(0, 0.05, 200)
        b = list(body)
        fast = np.array(
            [
                f.finger_contact(
                    *row, L, W, th[k], om[k], b[0], b[1], b[2], ovx[k], ovy[k], *b[5:], 7e4, 1e5
                )
                for k in range(200)
            ]
        )
        slow = np.stack(
            f.finger_contact_np(*row, L, W, th, om, b[0], b[1], b[2], ovx, ovy, *b[5:], 7e4, 1e5),
            axis=1,
        )
        np.testing.assert_allclose(fast, slow, rtol=1e-11, atol=1e-13)
        assert (fast[:, 0] > 0).sum() > 20
    s1, s2 = rng.normal(0, 1e-3, 50), rng.normal(0, 1e-3, 50)
    fast = np.array([f.regularised_friction(2.0, 0.4, a, c, 1e-4) for a, c in zip(s1, s2)])
    slow = np.stack(f.regularised_friction_np(2.0, 0.4, s1, s2, 1e-4), axis=1)
    np.testing.assert_allclose(fast, slow, rtol=1e-13)
    d = rng.uniform(-1e-3, 3e-3, 50)
    rate = rng.normal(0, 0.1, 50)
    fast = np.array([f.hunt_crossley(a, c, 7e4, 1e5) for a, c in zip(d, rate)])
    np.testing.assert_allclose(fast, f.hunt_crossley_np(d, rate, 7e4, 1e5), rtol=1e-13)
