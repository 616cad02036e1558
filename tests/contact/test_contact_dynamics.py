"""The implicit contact step: it solves the momentum balance it claims to, reproduces Coulomb's
stick and slip, and its numba and numpy versions agree."""

from __future__ import annotations

import numpy as np
import pytest

from softtwin.contact import dynamics as dy
from softtwin.contact.forces import regularised_friction

K, LAM, EPS, G = 7e4, 1e5, 1e-4, 9.81


def solve(
    u,
    vbz,
    inv_j,
    om0,
    oms,
    fn,
    ux,
    uy,
    jn,
    jt,
    d,
    vx,
    vy,
    z,
    vz,
    n_sup,
    px=0.0,
    py=0.0,
    palm=(0.0, 0.0, 0.0),
    mass=0.05,
    inv_mass=None,
    mu=0.5,
    support_mu=0.0,
):
    n_f = len(oms)
    scratch = np.zeros((9, n_f + 3))
    sq = np.zeros((2, n_f + 3, n_f + 3))
    om_new = np.empty(n_f)
    work = np.zeros(n_f)
    inv_mass = 1.0 / mass if inv_mass is None else inv_mass
    a = [np.asarray(v, dtype=float) for v in (inv_j, om0, oms, fn, ux, uy, jn, jt, d)]
    v = dy.contact_solve(
        u,
        vbz,
        *a,
        vx,
        vy,
        z,
        vz,
        n_sup,
        px,
        py,
        *palm,
        mass,
        inv_mass,
        K,
        LAM,
        mu,
        EPS,
        G,
        support_mu,
        scratch,
        sq,
        om_new,
        work,
    )
    return om_new, work, v


#: A finger's contact at the start of the step, in contact_solve's order after ``inv_j``.
CONTACT = ("om0", "oms", "fn", "ux", "uy", "jn", "jt", "d")


def contact_of(case):
    """The arrays of :data:`CONTACT` from a case of :func:`random_case` (or a stack of them)."""
    return [case[k] for k in CONTACT]


def random_case(rng, n_f=2):
    ang = rng.uniform(0, 2 * np.pi, n_f)
    return dict(
        inv_j=rng.uniform(50, 150, n_f),
        om0=rng.normal(0, 0.1, n_f),
        oms=rng.normal(0, 0.1, n_f),
        fn=rng.uniform(0.2, 5, n_f),
        ux=np.cos(ang),
        uy=np.sin(ang),
        jn=rng.normal(0, 0.02, n_f),
        jt=rng.normal(0, 0.05, n_f),
        d=rng.uniform(1e-5, 2e-3, n_f),
        vx=rng.normal(0, 0.01),
        vy=rng.normal(0, 0.01),
        vz=rng.normal(0, 0.02),
        px=rng.normal(0, 1e-3),
        py=rng.normal(0, 1e-3),
    )


def test_solution_satisfies_the_implicit_momentum_balance():
    """Residuals of the step's equations, written out here from scratch, vanish at the solution:
    J (w - w*) = -u jt f_t for each finger; m (v - v0) = P + u sum(f_t t - dF_n n) and
    m (vz - vz0) = u (sum f_z - m g), with f the regularised friction at the new slip."""
    rng = np.random.default_rng(5)
    u, vbz, m, mu = 0.003, 0.04, 0.05, 0.5
    for _ in range(40):
        c = random_case(rng)
        om, _w, (vx, vy, vz, n_sup) = solve(
            u,
            vbz,
            c["inv_j"],
            *contact_of(c),
            c["vx"],
            c["vy"],
            0.01,
            c["vz"],
            0.0,
            c["px"],
            c["py"],
            mass=m,
            mu=mu,
        )
        assert n_sup == 0.0
        res_xy = m * np.array([vx - c["vx"], vy - c["vy"]]) - np.array([c["px"], c["py"]])
        res_z = m * (vz - c["vz"]) + u * m * G
        for i in range(2):
            n = np.array([c["ux"][i], c["uy"][i]])
            t = np.array([-n[1], n[0]])
            s_t = c["jt"][i] * om[i] - t @ [vx, vy]
            f_t, f_z, *_ = regularised_friction(c["fn"][i], mu, s_t, vbz - vz, EPS)
            res_f = (om[i] - c["oms"][i]) / c["inv_j"][i] + u * c["jt"][i] * f_t
            assert abs(res_f) < 1e-9
            kn, cn = dy.normal_linearisation(
                c["fn"][i], c["d"][i], c["jn"][i] * c["oms"][i] - n @ [c["vx"], c["vy"]], K, LAM
            )
            dfn = kn * u * (n @ [vx, vy]) + cn * (n @ [vx - c["vx"], vy - c["vy"]])
            res_xy -= u * (f_t * t - dfn * n)
            res_z -= u * f_z
        # momenta ~ 1e-3 N s; the Newton tolerance on the velocities (1e-6 eps) leaves ~1e-10
        assert np.max(np.abs(res_xy)) < 1e-8
        assert abs(res_z) < 1e-8


def test_coulomb_stick_slip_and_support():
    one = dict(
        inv_j=[100.0], om0=[0.0], oms=[0.0], ux=[1.0], uy=[0.0], jn=[0.02], jt=[0.05], d=[1e-3]
    )
    u, m = 0.005, 0.05

    def run(fn, vbz, z, vz, steps, n_sup=0.0, mu=0.5):
        for _ in range(steps):
            _om, _w, (_vx, _vy, vz, n_sup) = solve(
                u, vbz, fn=[fn], vx=0.0, vy=0.0, z=z, vz=vz, n_sup=n_sup, mass=m, mu=mu, **one
            )
            z = max(z + u * vz, 0.0)
        return vz, z, n_sup

    # held: mu F = 1 N > m g: rides with the base, creeping at eps * (m g / mu F) / sqrt(1 - ..)
    vz, _z, _ = run(2.0, 0.05, 0.01, 0.05, 200)
    ratio = m * G / (0.5 * 2.0)
    assert vz == pytest.approx(0.05 - EPS * ratio / np.sqrt(1 - ratio**2), rel=1e-6)
    # slipping: mu F = 0.25 N < m g, it falls at g - mu F / m (Coulomb)
    vz, _z, _ = run(0.5, 0.0, 0.5, 0.0, 20)
    assert vz == pytest.approx(-(G - 0.25 / m) * 20 * u, rel=1e-4)
    # resting on the support: it stays and the support carries m g
    vz, z, n_sup = run(2.0, 0.0, 0.0, 0.0, 50, n_sup=m * G)
    assert vz == 0.0 and z == 0.0 and n_sup == pytest.approx(m * G)
    # lifted off: mu F > m g catches the base within a step
    vz, z, n_sup = run(2.0, 0.05, 0.0, 0.0, 3, n_sup=m * G)
    assert n_sup == 0.0 and z > 0 and vz == pytest.approx(0.05, rel=1e-2)
    # too weak to lift: stays, the support carrying the rest of the weight
    vz, z, n_sup = run(0.9, 0.05, 0.0, 0.0, 20, n_sup=m * G)
    assert z == 0.0 and n_sup == pytest.approx(m * G - 0.5 * 0.9, rel=1e-3)


def test_friction_only_takes_energy_from_the_fingers():
    rng = np.random.default_rng(8)
    for _ in range(30):
        c = random_case(rng)
        _om, work, _v = solve(
            0.004,
            0.0,
            c["inv_j"],
            *contact_of(c),
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            inv_mass=0.0,
        )
        assert np.all(work <= 1e-15)


def test_fixed_object_does_not_move():
    rng = np.random.default_rng(9)
    c = random_case(rng)
    _om, _w, v = solve(
        0.004,
        0.02,
        c["inv_j"],
        *contact_of(c),
        0.1,
        0.2,
        0.0,
        0.3,
        1.0,
        inv_mass=0.0,
    )
    assert v == (0.0, 0.0, 0.0, 0.0)


def test_numba_and_numpy_solves_agree():
    rng = np.random.default_rng(1)
    n_s, n_f = 60, 3
    cases = [random_case(rng, n_f) for _ in range(n_s)]
    z = np.where(rng.uniform(size=n_s) > 0.5, 0.0, 0.01)
    n_sup = np.where(z <= 0, 0.49, 0.0)
    palm = np.abs(rng.normal(0, 1, n_s)) * (rng.uniform(size=n_s) > 0.5)
    palm_d = np.abs(rng.normal(0, 1e-3, n_s)) * (palm > 0)
    palm_r = rng.normal(0, 0.01, n_s)
    for inv_mass in (20.0, 0.0):
        stack = {k: np.array([c[k] for c in cases]) for k in cases[0]}
        out = dy.contact_solve_np(
            0.004,
            0.03,
            stack["inv_j"][0],
            *contact_of(stack),
            stack["vx"],
            stack["vy"],
            z,
            stack["vz"],
            n_sup,
            stack["px"],
            stack["py"],
            palm,
            palm_d,
            palm_r,
            0.05,
            inv_mass,
            K,
            LAM,
            0.5,
            EPS,
            G,
            0.3,
        )
        for s_ in range(n_s):
            c = cases[s_]
            om, work, v = solve(
                0.004,
                0.03,
                stack["inv_j"][0],
                *contact_of(c),
                c["vx"],
                c["vy"],
                z[s_],
                c["vz"],
                n_sup[s_],
                c["px"],
                c["py"],
                (palm[s_], palm_d[s_], palm_r[s_]),
                0.05,
                inv_mass,
                support_mu=0.3,
            )
            # both stop within the Newton tolerance (1e-6 eps = 1e-10 m/s) of the solution
            np.testing.assert_allclose(om, out[0][s_], rtol=0, atol=1e-8)
            np.testing.assert_allclose(work, out[1][s_], rtol=1e-6, atol=1e-12)
            np.testing.assert_allclose(v, [o[s_] for o in out[2:]], rtol=1e-7, atol=1e-9)


def test_free_object_step_falls_and_slides_as_coulomb_says():
    u, m = 0.001, 0.05
    state = (0.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.0)
    for _ in range(100):
        state = dy.free_object_step(*state, u, 0.0, m, 1 / m, G, 0.0, EPS)[:7]
    # symplectic Euler from rest: z_n = z_0 - g u^2 n (n + 1) / 2
    assert state[4] == pytest.approx(0.1 - G * u * u * 100 * 101 / 2, rel=1e-12)
    # sliding on the support at 0.1 m/s with mu_s = 0.3: slows at mu_s g, stops after v / (mu_s g)
    state = (0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0)
    n_sup = m * G
    for _ in range(20):
        out = dy.free_object_step(*state, u, 0.0, m, 1 / m, G, 0.3, EPS)
        state, n_sup = out[:7], out[7]
    assert n_sup == pytest.approx(m * G)
    assert state[2] == pytest.approx(0.1 - 0.3 * G * 20 * u, rel=1e-3)
    # a fixed object stays
    assert dy.free_object_step(1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 0.0, u, 0.1, m, 0.0, G, 0.3, EPS)[
        :6
    ] == (1.0, 2.0, 0.0, 0.0, 5.0, 0.0)


def test_substeps_grow_with_the_force_and_stay_in_bounds():
    args = dict(
        n_fingers=2, k=K, lam=LAM, inv_mass=20.0, inv_j_max=100.0, length=0.1, h=0.005, n_cap=100
    )
    counts = [dy.contact_substeps(f_, *args.values()) for f_ in (0.0, 1.0, 10.0, 100.0, 1e4)]
    assert counts == sorted(counts) and counts[0] >= 1 and counts[-1] <= 100
    np.testing.assert_array_equal(
        counts, dy.contact_substeps_np(np.array([0.0, 1.0, 10.0, 100.0, 1e4]), *args.values())
    )
