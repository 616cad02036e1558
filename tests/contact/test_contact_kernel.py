"""Contact in the kernel: no contact leaves the core twin untouched; the numpy reference agrees;
symmetry, pushing, passivity and the lift behave as physics says."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as hs

import softtwin as st
from softtwin.contact.forces import SHAPE_CIRCLE, finger_contact
from softtwin.contact.objects import make_object
from softtwin.contact.params import contact_arrays
from softtwin.contact.state import ContactState
from softtwin.engine.rollout import GripperState, advance
from softtwin.model.command import plan_grasp
from softtwin.model.params import GripperArrays
from softtwin.model.uncertainty import standard_draws


def _still_contact(layout_row, theta, ox, oy, k):
    """finger_contact of a finger at rest on a still 30 mm cylinder at (ox, oy), undamped."""
    return finger_contact(
        *layout_row, theta, 0.0, SHAPE_CIRCLE, ox, oy, 0.0, 0.0, 0.03, 1.0, 0.0, 0.0, 0.0, k, 0.0
    )


def rollout(
    cfg, obj, w, goal, xi, lift=None, backend="numba", record=True, gravity=9.81, support_mu=0.0
):
    a = GripperArrays.from_config(cfg)
    gs = GripperState.initial(xi.shape[0], a)
    cs = None
    if obj is not None:
        cs = ContactState.initial(xi.shape[0], contact_arrays(cfg, obj, gravity, support_mu))
    out = advance(
        a,
        xi,
        gs,
        w,
        goal,
        cfg.dt,
        cfg.substeps,
        record=record,
        backend=backend,
        contact=cs,
        lift=lift,
    )
    return gs, cs, out


def grasp_inputs(cfg, target=1.0, speed=2 * math.pi, duration=5.0):
    a = GripperArrays.from_config(cfg)
    plan = plan_grasp(a, target, speed, cfg.dt, duration=duration)
    return plan.w_cmd[None], plan.goal[None]


def test_without_an_object_in_reach_the_fingers_move_exactly_as_the_core_twin(paper):
    """An object the fingers never come near changes nothing, bit for bit, in any sample."""
    w, goal = grasp_inputs(paper, target=1.5, duration=4.0)
    xi = standard_draws(7, 0, 16, 2)
    far = make_object(kind="cylinder", radius=0.01, mass=0.05, position=(0.0, 0.5))
    g0, _, out0 = rollout(paper, None, w, goal, xi)
    g1, c1, out1 = rollout(paper, far, w, goal, xi)
    for x, y in zip(out0, out1):
        np.testing.assert_array_equal(x, y)
    for name in ("theta", "omega", "phi", "pressure", "v_last", "cycles", "n_eff"):
        np.testing.assert_array_equal(getattr(g0, name), getattr(g1, name))
    assert np.all(c1.force_max == 0.0) and np.all(c1.work == 0.0)
    # the object stayed where it was, on its support
    np.testing.assert_array_equal(c1.obj[:, :2], np.broadcast_to([0.0, 0.5], (16, 2)))
    # and the same holds for simulate()'s path, which passes no contact at all
    run = st.simulate(paper, target=1.5, speed=2 * math.pi, duration=4.0, seed=7)
    np.testing.assert_array_equal(run.theta[:, :-1], out0[0][0])


@pytest.mark.parametrize("kind", ["cylinder", "box"])
def test_numba_kernel_matches_numpy_reference_in_contact(paper, kind):
    cfg = paper.with_updates({"substeps": 1})  # fewer steps for the slow reference
    if kind == "cylinder":
        obj = make_object(kind="cylinder", radius=0.03, mass=0.05, position=(0.004, 0.05))
    else:
        obj = make_object(kind="box", width=0.05, depth=0.04, angle=0.3, mass=0.08, mu=0.3)
    w, goal = grasp_inputs(cfg, target=1.3, duration=1.8)
    lift = np.zeros((1, w.shape[2]))
    lift[0, 150:] = 0.04
    xi = standard_draws(3, 0, 3 if kind == "cylinder" else 2, 2)  # the box's reference is slow
    g1, c1, o1 = rollout(cfg, obj, w, goal, xi, lift, "numba", support_mu=0.2)
    g2, c2, o2 = rollout(cfg, obj, w, goal, xi, lift, "numpy", support_mu=0.2)
    assert c1.force_max.min() > 0.5  # the case exercises contact
    np.testing.assert_allclose(g1.theta, g2.theta, atol=1e-8)
    np.testing.assert_allclose(g1.omega, g2.omega, atol=1e-7)
    np.testing.assert_allclose(c1.obj, c2.obj, atol=1e-8)
    np.testing.assert_allclose(c1.force_out, c2.force_out, atol=1e-6)
    np.testing.assert_allclose(c1.work, c2.work, rtol=1e-6, atol=1e-12)
    for x, y in zip(o1[:3], o2[:3]):
        np.testing.assert_allclose(x, y, atol=1e-8)


def symmetric(cfg):
    return cfg.with_updates({"fingers.1.wn": cfg.fingers[0].wn})


def test_symmetric_grasp_of_a_centred_cylinder_pushes_it_nowhere(paper):
    """Identical fingers on a centred cylinder: equal normal forces, mirror-image directions
    (lateral components cancel), the object neither pushed sideways nor left moving."""
    cfg = symmetric(paper)
    obj = make_object(kind="cylinder", radius=0.03, mass=0.05)
    w, goal = grasp_inputs(cfg, target=1.2, duration=6.0)
    _g, c, _ = rollout(cfg, obj, w, goal, np.zeros((1, 2, 2)))
    f = c.force_out[0]
    assert f[:, -1].min() > 0.5
    np.testing.assert_allclose(f[0], f[1], rtol=1e-9, atol=1e-12)
    assert abs(c.obj[0, 0]) < 1e-12  # x: no lateral push
    # at rest, but for the creep that regularised friction allows (below eps)
    assert np.hypot(c.obj[0, 2], c.obj[0, 3]) < cfg.contact.slip_velocity
    # the normals are mirror images: x components opposite, y components equal
    g = _g
    normals = []
    ca = contact_arrays(cfg, obj)
    for i in range(2):
        fn, ux, uy, *_ = _still_contact(ca.layout[i], g.theta[0, i], *c.obj[0, :2], ca.field("k"))
        normals.append((ux, uy))
    assert normals[0][0] == pytest.approx(-normals[1][0], abs=1e-12)
    assert normals[0][1] == pytest.approx(normals[1][1], abs=1e-12)


@pytest.mark.parametrize("offset", [0.004, -0.006])
def test_an_offset_cylinder_is_pushed_towards_the_middle(paper, offset):
    cfg = symmetric(paper)
    obj = make_object(kind="cylinder", radius=0.03, mass=0.05, position=(offset, 0.05))
    w, goal = grasp_inputs(cfg, target=1.2, duration=6.0)
    _g, c, _ = rollout(cfg, obj, w, goal, np.zeros((1, 2, 2)))
    x_end = c.obj[0, 0]
    assert abs(x_end) < 0.5 * abs(offset)  # pushed back most of the way
    assert np.sign(x_end) in (0.0, np.sign(offset))  # by the near finger, not across
    f = c.force_out[0]
    first = [int(np.argmax(f[i] > 0)) for i in range(2)]
    near = 0 if offset < 0 else 1  # the finger the object sits closer to touches it first
    assert first[near] < first[1 - near]


def test_contact_never_adds_energy(paper):
    """A finger pressed onto a fixed cylinder and released gives back less than it put in; with
    damping and friction off the energy at the deepest press is the Hertz energy 0.4 k d^2.5."""
    a = GripperArrays.from_config(paper)
    n = 1200
    w = np.zeros((1, 1, n))
    w[0, 0, :300] = 2 * math.pi
    w[0, 0, 600:900] = -2 * math.pi
    goal = np.where(w > 0, a.stroke[0], 0.0)
    fixed = make_object(kind="cylinder", radius=0.03, mass=0.05, fixed=True)
    for damping, mu in ((1.0, 0.5), (0.0, 0.0)):
        cfg = paper.with_updates({"contact.damping": damping})
        obj = make_object(fixed, mu=mu)
        g, c, _ = rollout(cfg, obj, w, goal, np.zeros((1, 2, 2)))
        received, returned = c.work[0, :, 0], c.work[0, :, 1]
        assert np.all(received > 1e-4)
        assert np.all(c.force[0] == 0.0)  # released: no contact left
        if damping > 0.0:
            assert np.all(returned < 0.99 * received)  # damping and friction took a share
        else:
            # elastic: what went in comes back, to the integrator's accuracy
            np.testing.assert_allclose(returned, received, rtol=1e-4)
    # the elastic energy at the deepest press, from the recorded forces: U = 0.4 k d^2.5
    cfg = paper.with_updates({"contact.damping": 0.0})
    obj = make_object(fixed, mu=0.0)
    ca = contact_arrays(cfg, obj)
    k = ca.field("k")
    part = np.zeros((1, 1, 450))
    part[0, 0, :300] = 2 * math.pi
    g, c, _ = rollout(cfg, obj, part, np.where(part > 0, a.stroke[0], 0.0), np.zeros((1, 2, 2)))
    for i in range(2):  # the penetration at the end, from the geometry
        d = _still_contact(ca.layout[i], g.theta[0, i], *ca.start, k)[5]
        assert d > 1e-4
        net = c.work[0, i, 0] - c.work[0, i, 1]
        assert net == pytest.approx(0.4 * k * d**2.5, rel=1e-4)


@settings(max_examples=8, deadline=None)
@given(
    damping=hs.floats(0.0, 3.0),
    mu=hs.floats(0.0, 1.5),
    speed=hs.floats(1.0, 2 * math.pi),
    radius=hs.floats(0.015, 0.035),
    y=hs.floats(0.04, 0.08),
)
@example(damping=0.0, mu=0.0, speed=3.0, radius=0.03125, y=0.0625)
def test_contact_is_passive_for_any_surface(paper, damping, mu, speed, radius, y):
    """A finger never gets back more energy than it gave. Without damping or friction the
    contact is conservative, and what comes back equals what went in up to the integrator's
    error: about 1e-5 of it (8e-6 in the example pinned above), hence the tolerance."""
    cfg = paper.with_updates({"contact.damping": damping})
    a = GripperArrays.from_config(cfg)
    n = 700
    w = np.zeros((1, 1, n))
    k_up = int(min(a.stroke[0] / speed, 1.8 / (a.gain[0] * a.B[0]) / speed) / cfg.dt)
    w[0, 0, :k_up] = speed
    w[0, 0, 350 : 350 + k_up] = -speed
    goal = np.where(w > 0, a.stroke[0], 0.0)
    obj = make_object(
        kind="cylinder", radius=radius, mass=0.05, mu=mu, fixed=True, position=(0.0, y)
    )
    _g, c, _ = rollout(cfg, obj, w, goal, np.zeros((1, 2, 2)), record=False)
    received, returned = c.work[0, :, 0], c.work[0, :, 1]
    assert np.all(returned <= received * (1 + 2e-5) + 1e-12)


def test_the_lift_carries_the_object_only_with_enough_friction(paper):
    w, goal = grasp_inputs(paper, target=1.0, duration=8.0)
    n = w.shape[2]
    lift = np.zeros((1, n))
    lift[0, 500:600] = 0.05  # 5 cm at 5 cm/s
    xi = np.zeros((1, 2, 2))
    heights = {}
    for mu in (0.8, 0.05):
        obj = make_object(kind="cylinder", radius=0.03, mass=0.05, mu=mu)
        _g, c, _ = rollout(paper, obj, w, goal, xi, lift)
        heights[mu] = (c.obj[0, 4], c.obj[0, 6])
    z, zb = heights[0.8]
    assert zb == pytest.approx(0.05) and z == pytest.approx(zb, abs=5e-4)
    z, zb = heights[0.05]
    assert z < 0.01  # slipped back to (or near) the support


def test_chunking_and_thread_count_do_not_change_a_grasp(paper):
    import numba

    from softtwin.grasp import grasp_success

    obj = dict(kind="cylinder", radius=0.03, mass=0.065)
    task = dict(close_settle=1.0, hold_time=0.3)
    a = grasp_success(paper, obj=obj, speed=2 * math.pi, samples=24, seed=4, task=task)
    b = grasp_success(
        paper, obj=obj, speed=2 * math.pi, samples=24, seed=4, task=task, chunk_size=5
    )
    threads = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        c = grasp_success(paper, obj=obj, speed=2 * math.pi, samples=24, seed=4, task=task)
    finally:
        numba.set_num_threads(threads)
    for other in (b, c):
        np.testing.assert_array_equal(a.outcome, other.outcome)
        np.testing.assert_array_equal(a.force_max, other.force_max)
        np.testing.assert_array_equal(a.lift_z, other.lift_z)


def test_a_blocked_finger_stops_bending_while_the_pump_keeps_pressurising(paper):
    """A fixed cylinder between the fingers: each finger stops where it touches it, the pump's
    pressure follows the command exactly as without the object, and the torque of that pressure
    goes into the contact force."""
    # slowly, so that the fingers touch without an impact
    w, goal = grasp_inputs(paper, target=1.2, speed=math.pi / 3, duration=14.0)
    xi = np.zeros((1, 2, 2))
    wall = make_object(kind="cylinder", radius=0.03, mass=0.05, fixed=True)
    g0, _, free = rollout(paper, None, w, goal, xi)
    g1, c1, held = rollout(paper, wall, w, goal, xi)
    np.testing.assert_array_equal(free[1], held[1])  # the same pressure, step for step
    theta_free, theta_held = free[0][0], held[0][0]
    assert np.all(theta_held[:, -1] < 0.6 * theta_free[:, -1])  # blocked well short of free
    # blocked: the last second moves the finger by less than 0.1 mrad while the pressure that
    # drives it grew in the first part of that run
    assert np.all(np.ptp(theta_held[:, -100:], axis=1) < 1e-4)
    assert np.all(g1.omega == pytest.approx(0.0, abs=1e-3))
    force = c1.force_out[0]
    assert np.all(force[:, -1] > 0.5)  # N: the pressure's torque now presses on the object
    # and the force grew with the pressure while the finger stood still
    k_touch = np.argmax(force > 0, axis=1)
    assert np.all(k_touch < theta_held.shape[1] // 2)
    assert np.all(force[:, -1] > force[np.arange(2), k_touch + 20])
