"""Grasp prediction: the Wilson interval, the phases, the outcome classes and Monte Carlo trends."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import binomtest

import softtwin as st
from softtwin import grasp as gr
from softtwin.contact.objects import make_task

FAST = dict(close_settle=2.0, hold_time=1.0)  # shorter phases keep the Monte Carlo tests quick


@pytest.mark.parametrize("n", [1, 7, 50, 500])
def test_wilson_interval_matches_scipy(n):
    for k in sorted({0, 1, n // 3, n // 2, n - 1, n} - {-1}):
        if 0 <= k <= n:
            ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            assert gr.wilson_interval(k, n) == (ci.low, ci.high)


def test_wilson_interval_refuses_nonsense():
    with pytest.raises(ValueError, match="successes"):
        gr.wilson_interval(5, 3)
    with pytest.raises(ValueError, match="n >= 1"):
        gr.wilson_interval(0, 0)


@pytest.mark.parametrize("h,v,acc", [(0.05, 0.05, 0.5), (0.05, 1.0, 0.5), (0.2, 0.1, 2.0)])
def test_lift_profile_rises_exactly_by_the_height(h, v, acc):
    task = make_task(lift_height=h, lift_speed=v, lift_accel=acc)
    dt = 0.01
    speed = gr.lift_profile(task, dt)
    assert np.sum(speed) * dt == pytest.approx(h, rel=1e-12)
    assert speed.max() <= v * (1 + 1e-12)
    assert np.all(speed >= 0) and speed[-1] < speed.max()
    # step-to-step change of the mean speed stays within the acceleration limit
    assert np.max(np.abs(np.diff(speed))) <= acc * dt * (1 + 1e-9)


def test_success_is_reported_with_interval_and_failure_breakdown(paper):
    obj = dict(kind="cylinder", radius=0.03, mass=0.05, mu=0.5)
    res = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=40, seed=0, task=FAST)
    assert res.samples == 40 and res.outcome.shape == (40,)
    assert res.success_rate == res.successes / 40
    assert res.ci == pytest.approx(gr.wilson_interval(res.successes, 40))
    assert sum(res.failures.values()) + res.successes == 40
    assert set(res.failures) == set(gr.FAILURE_MODES)
    summary = res.to_dict()
    assert {"success_rate", "ci", "failures"} <= set(summary)
    assert res.success_rate > 0.9  # a light cylinder is held
    np.testing.assert_allclose(res.lift_z[res.outcome == 0], 0.05, atol=0.005)


def rates(paper, objs, speed=math.pi / 3, samples=100, seed=11, task=FAST):
    return [
        gr.grasp_success(paper, obj=o, speed=speed, samples=samples, seed=seed, task=task)
        for o in objs
    ]


def test_heavier_objects_are_held_less_often(paper):
    masses = (0.04, 0.06, 0.08)
    res = rates(paper, [dict(kind="cylinder", radius=0.03, mass=m, mu=0.5) for m in masses])
    r = [x.success_rate for x in res]
    assert r[0] >= r[1] >= r[2]
    assert res[0].ci[0] > res[2].ci[1]  # the extremes differ beyond their 95% intervals
    # paired samples: a gripper that holds the heavier object holds the lighter one too
    assert np.all((res[2].outcome == 0) <= (res[1].outcome == 0))
    assert np.all((res[1].outcome == 0) <= (res[0].outcome == 0))
    assert all(x.failures["slipped"] == 100 - round(100 * x.success_rate) for x in res)


def test_lower_friction_lowers_the_success_rate(paper):
    mus = (0.6, 0.45, 0.3)
    res = rates(paper, [dict(kind="cylinder", radius=0.03, mass=0.05, mu=mu) for mu in mus])
    r = [x.success_rate for x in res]
    assert r[0] >= r[1] >= r[2]
    assert res[0].ci[0] > res[2].ci[1]


def test_fast_closing_narrows_the_spread_of_the_grip(paper):
    """Near what the fingers can hold, the fast grasp's smaller parameter spread (the paper's
    observation) shows as a higher success rate."""
    obj = dict(kind="cylinder", radius=0.03, mass=0.065, mu=0.5)
    task = dict(hold_time=1.0)  # the fast fingers need the full close to settle on the object
    slow = gr.grasp_success(paper, obj=obj, speed=math.pi / 3, samples=150, seed=2, task=task)
    fast = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=150, seed=2, task=task)
    assert fast.ci[0] > slow.ci[1]


def test_an_object_out_of_reach_is_missed(paper):
    obj = dict(kind="cylinder", radius=0.02, mass=0.05, position=(0.0, 0.25))
    res = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=8, seed=0, task=FAST)
    assert res.failures["missed"] == 8 and res.success_rate == 0.0
    assert np.all(res.force_max == 0.0)


def test_a_wider_object_is_refused_clearly(paper):
    with pytest.raises(st.ConfigError, match=r"object\.radius.*wider than the opening"):
        gr.grasp_success(
            paper, obj=dict(kind="cylinder", radius=0.045, mass=0.05), speed=2 * math.pi, samples=4
        )


def test_a_fragile_object_is_crushed_by_the_fast_close_only(paper):
    obj = dict(kind="cylinder", radius=0.03, mass=0.03, crush_force=2.5)
    fast = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=20, seed=0, task=FAST)
    slow = gr.grasp_success(paper, obj=obj, speed=math.pi / 3, samples=20, seed=0, task=FAST)
    assert fast.failures["crushed"] == 20  # the impact of the fast fingers
    assert slow.failures["crushed"] == 0 and slow.success_rate > 0.9
    assert np.all(fast.force_max.max(axis=1) > 2.5)


def test_an_object_near_the_fingertips_is_pushed_out(paper):
    """Curling fingertips squeeze a small object near their tips back past their reach."""
    obj = dict(kind="cylinder", radius=0.015, mass=0.02, mu=0.3, position=(0.0, 0.085))
    res = gr.grasp_success(
        paper, obj=obj, speed=2 * math.pi, samples=10, seed=0, task=dict(hold_time=0.5)
    )
    assert res.failures["ejected"] == 10
    assert np.all(res.force_max.max(axis=1) > 0)  # touched, then lost


def test_bad_arguments_are_refused_by_name(paper):
    obj = dict(kind="cylinder", radius=0.03, mass=0.05)
    with pytest.raises(st.ConfigError, match="samples"):
        gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=0)
    with pytest.raises(st.ConfigError, match="speed"):
        gr.grasp_success(paper, obj=obj, speed=10.0, samples=4)
    with pytest.raises(st.ConfigError, match=r"object\.mass"):
        gr.grasp_success(paper, obj=dict(obj, mass=-1.0), speed=2 * math.pi, samples=4)
    with pytest.raises(st.ConfigError, match=r"task\.hold_time"):
        gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=4, task=dict(hold_time=-1))
    with pytest.raises(st.ConfigError, match="target"):
        gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=4, task=dict(target=3.0))


def test_the_same_seed_predicts_the_same_grasps(paper):
    obj = dict(kind="cylinder", radius=0.03, mass=0.065)
    a = gr.grasp_success(paper, obj=obj, speed=math.pi, samples=12, seed=9, task=FAST)
    b = gr.grasp_success(paper, obj=obj, speed=math.pi, samples=12, seed=9, task=FAST)
    np.testing.assert_array_equal(a.outcome, b.outcome)
    np.testing.assert_array_equal(a.force_max, b.force_max)
    # sample k is the same gripper whatever the batch size
    c = gr.grasp_success(paper, obj=obj, speed=math.pi, samples=5, seed=9, task=FAST)
    np.testing.assert_array_equal(a.force_max[:5], c.force_max)


def test_one_recorded_grasp_and_the_sweep(paper, tmp_path):
    from softtwin.plotting.runs import save_figure

    obj = dict(kind="cylinder", radius=0.03, mass=0.05)
    run = gr.grasp_run(paper, obj=obj, speed=2 * math.pi, task=FAST, nominal=True)
    assert run.outcome == "success"
    n = run.t.size
    assert run.theta.shape == (2, n) and run.object.shape == (4, n) and run.force.shape == (2, n)
    k_close = int(round(run.t_close / paper.dt))
    assert run.object[3, k_close] == 0.0 and run.object[3, -1] == pytest.approx(0.05)
    save_figure(run.plot(), tmp_path / "grasp.png")
    save_figure(run.plot_traces(), tmp_path / "traces.png")
    sweep = gr.success_vs_speed(
        paper, obj=obj, speeds=[math.pi / 3, 2 * math.pi], samples=10, seed=0, task=FAST
    )
    assert sweep.success_rate.shape == (2,) and np.all(sweep.ci_low <= sweep.success_rate)
    save_figure(sweep.plot(), tmp_path / "sweep.png")
    for name in ("grasp.png", "traces.png", "sweep.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sweep.to_dict()["speeds"] == pytest.approx([math.pi / 3, 2 * math.pi])


def test_three_fingers_and_boxes_run(paper):
    three = st.load_config("three-finger")
    res = gr.grasp_success(
        three,
        obj=dict(kind="cylinder", radius=0.03, mass=0.05),
        speed=2 * math.pi,
        samples=6,
        seed=0,
        task=FAST,
    )
    assert res.force_max.shape == (6, 3)
    box = dict(kind="box", width=0.055, depth=0.04, mass=0.05, mu=0.6)
    res = gr.grasp_success(paper, obj=box, speed=2 * math.pi, samples=6, seed=0, task=FAST)
    assert np.all(res.force_max.max(axis=1) > 0)


def test_the_top_level_call_of_the_issue(paper):
    """``st.grasp_success(cfg, obj, speed=..., samples=..., seed=...)`` is the documented entry."""
    obj = st.Cylinder(radius=0.03, mass=0.05)
    res = st.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=6, seed=1, task=FAST)
    same = gr.grasp_success(
        paper, obj=obj.model_dump(), speed=2 * math.pi, samples=6, seed=1, task=FAST
    )
    assert res.outcome.tolist() == same.outcome.tolist() and res.ci == same.ci


def test_grasp_results_have_plot_and_to_dict(paper):
    import json

    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    obj = dict(kind="cylinder", radius=0.03, mass=0.05, mu=0.5)
    res = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=8, seed=0, task=FAST)
    run = gr.grasp_run(paper, obj=obj, speed=2 * math.pi, nominal=True, task=FAST)
    for r in (res, run):
        assert isinstance(r.plot(), Figure)
        json.dumps(r.to_dict())
    assert not hasattr(res, "summary")
    assert run.to_dict()["outcome"] == run.outcome
    np.testing.assert_array_equal(run.to_dict()["object_trace"], run.object)


def test_grasp_seed_none_is_fresh_entropy_kept_in_the_result(paper):
    obj = dict(kind="cylinder", radius=0.03, mass=0.05, mu=0.5)
    res = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=4, seed=None, task=FAST)
    assert isinstance(res.seed, np.random.SeedSequence)
    again = gr.grasp_success(paper, obj=obj, speed=2 * math.pi, samples=4, seed=res.seed, task=FAST)
    np.testing.assert_array_equal(again.force_max, res.force_max)
