"""The physical tier's grasp kernel: numba against its numpy reference, and without contact
against the physical tier's own kernel."""

import numpy as np
import pytest

from softtwin.config import load_config
from softtwin.contact.objects import make_object
from softtwin.contact.params import contact_arrays
from softtwin.contact.state import ContactState
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.engine.physical_contact import physical_contact_advance
from softtwin.model.mechanics import PhysicalArrays, physical_substeps, plan_physical_grasp

CFG = load_config("pneumatic")
ARR = PhysicalArrays.from_config(CFG)
N_SUB = physical_substeps(ARR, CFG.dt, least=CFG.substeps)
XI = np.array([[[0.8, -1.1], [-0.5, 0.3]], [[0.0, 0.0], [1.2, 0.7]]])


def _grasp(obj, steps, backend, lift=0.0):
    plan = plan_physical_grasp(CFG, ARR, 1.0, 2 * np.pi, CFG.dt, duration=steps * CFG.dt)
    carr = contact_arrays(CFG, make_object(obj))
    p_state = PhysicalState.initial(XI.shape[0], ARR)
    c_state = ContactState.initial(XI.shape[0], carr)
    rec = physical_contact_advance(
        ARR,
        XI,
        p_state,
        c_state,
        plan.w_cmd[None],
        plan.goal[None],
        np.full((1, steps), lift),
        CFG.dt,
        N_SUB,
        record=True,
        backend=backend,
    )
    return rec, p_state, c_state, plan


def test_numba_matches_numpy_reference_through_the_impact():
    # the fingers touch the 60 mm cylinder at about 1.85 s; 2.3 s covers the approach, the
    # impact and the first part of the squeeze (contact micro-steps, friction solve)
    obj = {"kind": "cylinder", "radius": 0.03, "mass": 0.03}
    a, pa, ca, _ = _grasp(obj, 230, "numba")
    b, pb, cb, _ = _grasp(obj, 230, "numpy")
    assert ca.force_max.max() > 0.3  # the run reaches contact
    for x, y in zip(a, b):
        np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(pa.finger, pb.finger, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(pa.pump, pb.pump, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ca.obj, cb.obj, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(ca.force_max, cb.force_max, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(ca.work, cb.work, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(ca.obj_out, cb.obj_out, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(pa.spread, pb.spread, rtol=1e-9, atol=1e-12)


def test_far_from_the_object_it_is_the_physical_tier():
    # an object out of reach: every step is the physical tier's own RK4 step
    obj = {"kind": "cylinder", "radius": 0.01, "mass": 0.03, "position": [0.0, 0.4]}
    steps = 400
    (th, pc, pl), p_state, c_state, plan = _grasp(obj, steps, "numba")
    ref = PhysicalState.initial(XI.shape[0], ARR)
    th2, pc2, pl2, _x = physical_advance(
        ARR, XI, ref, plan.w_cmd[None], plan.goal[None], CFG.dt, N_SUB, record=True
    )
    assert th.max() > 0.9
    assert c_state.force_max.max() == 0.0
    # measured: 2e-16 rad and 3e-14 kPa apart (the two kernels order a few sums differently)
    np.testing.assert_allclose(th, th2, rtol=0, atol=1e-10)
    np.testing.assert_allclose(pc, pc2, rtol=0, atol=1e-8)
    np.testing.assert_allclose(pl, pl2, rtol=0, atol=1e-8)
    np.testing.assert_allclose(p_state.finger, ref.finger, rtol=1e-10, atol=1e-8)


def test_far_from_the_object_an_unbending_damping_is_the_physical_tiers():
    """An out-of-reach object, a bend then a release, with a damping while unbending four
    times the bending one: the grasp kernel gives the physical kernel's angles, which
    differ from those of equal dampings once the fingers unbend."""
    cfg = CFG.with_updates({"physical.mechanics.unbending_damping": 2.4e-3})
    arr = PhysicalArrays.from_config(cfg)
    steps = 400
    t = CFG.dt * np.arange(steps)
    w = np.where(t < 1.5, 6.0, -4.0)[None]
    goal = np.where(w >= 0, 28.0, 0.0)
    carr = contact_arrays(cfg, make_object({"kind": "cylinder", "radius": 0.01, "mass": 0.03,
                                            "position": [0.0, 0.4]}))  # fmt: skip
    p_state = PhysicalState.initial(XI.shape[0], arr)
    c_state = ContactState.initial(XI.shape[0], carr)
    th = physical_contact_advance(arr, XI, p_state, c_state, w[None], goal[None],
                                  np.zeros((1, steps)), CFG.dt, N_SUB, record=True)[0]  # fmt: skip
    runs = []
    for a in (arr, ARR):
        st = PhysicalState.initial(XI.shape[0], a)
        runs.append(physical_advance(a, XI, st, w[None], goal[None], CFG.dt, N_SUB,
                                     record=True)[0])  # fmt: skip
    assert c_state.force_max.max() == 0.0
    np.testing.assert_allclose(th, runs[0], rtol=0, atol=1e-10)
    assert th[..., -1].max() < 0.8 * th.max()  # the fingers unbend
    assert (runs[0] - runs[1]).max() > 0.004  # 0.009 rad higher while unbending


def test_refuses_a_regulator():
    d = CFG.model_dump()
    d["pumps"][0]["source"] = "regulator"
    from softtwin.config import ConfigError, GripperConfig

    cfg = GripperConfig.model_validate(d)
    arr = PhysicalArrays.from_config(cfg)
    carr = contact_arrays(cfg, make_object({"kind": "cylinder", "radius": 0.03, "mass": 0.03}))
    with pytest.raises(ConfigError, match="syringe"):
        physical_contact_advance(
            arr,
            np.zeros((1, 2, 2)),
            PhysicalState.initial(1, arr),
            ContactState.initial(1, carr),
            np.zeros((1, 1, 3)),
            np.zeros((1, 1, 3)),
            np.zeros((1, 3)),
            CFG.dt,
            1,
        )


@pytest.mark.slow
def test_against_solve_ivp_of_the_same_equations_on_a_fixed_frictionless_object():
    # without friction and with an immovable object the implicit solve leaves the predicted speeds,
    # so a grasp is the ODE of the physical tier plus the normal contact torque Q / J: solved
    # here by scipy's DOP853 with its own step control, the rates from the numpy functions
    from scipy.integrate import solve_ivp

    from softtwin.contact.forces import finger_contact_np
    from softtwin.engine.physical_reference import physical_rhs
    from softtwin.model.mechanics import held_acceleration, stop_constraint

    obj = {"kind": "cylinder", "radius": 0.03, "mass": 0.03, "mu": 0.0, "fixed": True}
    steps = 250  # touch at about 1.85 s; the motor runs (its goal is not reached) until 2.5 s
    (th, pc, _pl), p_state, c_state, plan = _grasp(obj, steps, "numba")
    assert c_state.force_max.min() > 0.3
    carr = contact_arrays(CFG, make_object(obj))
    lay = carr.layout
    pp, fp = ARR.pump, ARR.finger
    glob = np.array([ARR.n, ARR.p_amb, ARR.travel_memory])
    tab = np.stack([ARR.table_speed, ARR.table_sigma_k, ARR.table_sigma_c])
    top = ARR.col("theta_max")[None]
    x0, y0 = carr.start
    k_c, lam = carr.field("k"), carr.field("lam")
    u = np.full((1, 1), 2 * np.pi)
    cap = np.full((1, 1), 1e9)

    def rhs(_t, y, s):
        ps = y[:3].reshape(1, 1, 3).copy()
        fs = y[3:].reshape(1, 2, 7).copy()
        dps, dfs = physical_rhs(pp, fp, glob, tab, XI[s : s + 1], ps, fs, u, cap, top)
        om = stop_constraint(fs[0, :, 1], fs[0, :, 2], top[0])
        fn, _ux, _uy, jn, _jt, _d = finger_contact_np(
            lay[:, 0], lay[:, 1], lay[:, 2], lay[:, 3], lay[:, 4], lay[:, 5], lay[:, 6],
            lay[:, 7], lay[:, 8], fs[0, :, 1], om, 0, x0, y0, 0.0, 0.0, 0.03, 1.0, 0.0, 0.0, 0.0,
            k_c, lam,
        )  # fmt: skip
        acc = dfs[0, :, 2] - fn * jn / fp[:, 1]
        dfs[0, :, 2] = held_acceleration(fs[0, :, 1], om, acc, top[0])
        return np.concatenate([dps.ravel(), dfs.ravel()])

    t_end = steps * CFG.dt
    for s in range(XI.shape[0]):
        sol = solve_ivp(
            rhs, (0.0, t_end), np.zeros(17), args=(s,), method="DOP853", rtol=1e-10,
            atol=1e-10, max_step=2e-3, t_eval=CFG.dt * np.arange(steps),
        )  # fmt: skip
        theta = sol.y[3:].reshape(2, 7, -1)[:, 1]
        p_ch = sol.y[3:].reshape(2, 7, -1)[:, 0]
        # measured: 1.3e-7 rad and 1.5e-5 kPa apart (the kernel's RK4 error at 10 ms far from
        # the object, its micro-steps in contact)
        np.testing.assert_allclose(th[s], theta, atol=1e-6)
        np.testing.assert_allclose(pc[s], p_ch, atol=1e-4)
