"""The grasp command is planned with the nonlinear static law f(theta*) = G B phi."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

import softtwin
from softtwin.config import ConfigError, load_config
from softtwin.model.command import check_target, plan_grasp, reachable_target
from softtwin.model.params import GripperArrays
from softtwin.model.pump import travel_for_target
from softtwin.model.stiffness import restoring_curve, static_angle

ROOT = Path(__file__).parents[2]


def arrays_of(name):
    return GripperArrays.from_config(load_config(name))


def linear_travel(a, target):
    """The planner of the linear finger: mean target over mean gain, over B."""
    tgt = np.broadcast_to(np.asarray(target, dtype=float), (a.n_fingers,))
    return np.array(
        [
            tgt[a.pump_of == j].mean() / (a.gain[a.pump_of == j].mean() * a.B[j])
            for j in range(a.n_pumps)
        ]
    )


@pytest.mark.parametrize("preset", ["paper", "three-finger", "four-finger-two-pump", "one-finger"])
@pytest.mark.parametrize("target", [0.1, 0.37, 1.0, 1.234567])
def test_linear_presets_plan_bit_identically(preset, target):
    """f(theta) = theta: the travel is exactly the linear gain's, to the last bit."""
    a = arrays_of(preset)
    assert a.is_linear
    t = min(target, 0.9 * float(reachable_target(a).min()))
    assert np.array_equal(travel_for_target(a, t), linear_travel(a, t))
    plan = plan_grasp(a, t, np.pi, 0.01)
    assert np.array_equal(plan.travel, linear_travel(a, t))


@pytest.mark.parametrize("target", [0.3, 0.6, 1.0, 1.3])
@pytest.mark.parametrize("speed", [np.pi / 3, 2 * np.pi])
def test_nonlinear_preset_settles_on_its_target(target, speed):
    """Nominal fingers settle within 1% of the target (0.890 rad for 1 rad with the linear plan)."""
    run = softtwin.simulate("nonlinear", target=target, speed=speed, nominal=True)
    np.testing.assert_allclose(run.theta[:, -1], target, rtol=0.01)


def test_nonlinear_plan_against_an_independent_steady_state():
    """solve_ivp of theta'' + 2 zeta wn theta' + wn^2 f(theta) = wn^2 G p with the planned
    pressure (held after a ramp) ends on the target; the linear plan's pressure does not."""
    cfg = load_config("nonlinear")
    a = GripperArrays.from_config(cfg)
    target = 1.0
    phi = float(travel_for_target(a, target)[0])
    f0 = cfg.fingers[0]
    wn, z, g = f0.resolved_wn, f0.zeta_load, f0.G
    b, v = cfg.pumps[0].B, np.pi
    t_stop = phi / v

    def rhs(t, y, phi_end):
        p = b * v * min(t, phi_end / v)
        f = restoring_curve(y[0], f0.k2, f0.k3)
        return [y[1], wn**2 * (g * p - f) - 2 * z * wn * y[1]]

    ends = {}
    for name, travel in (("nonlinear", phi), ("linear", float(linear_travel(a, target)[0]))):
        sol = solve_ivp(rhs, (0, t_stop + 30), [0, 0], args=(travel,), rtol=1e-10, atol=1e-12)
        ends[name] = sol.y[0, -1]
    assert abs(ends["nonlinear"] - target) < 1e-3 * target
    assert abs(ends["linear"] - 0.890) < 1e-3  # the number for the linear plan


def test_static_angle_inverts_the_curve():
    """static_angle against brentq on f(theta) - value, and the linear identity."""
    rng = np.random.default_rng(0)
    for _ in range(50):
        k2, k3 = rng.uniform(-0.2, 0.3), rng.uniform(0, 0.3)
        tmax = 2.5
        if (
            np.min(1 + 2 * k2 * np.linspace(0, tmax, 200) + 3 * k3 * np.linspace(0, tmax, 200) ** 2)
            <= 0
        ):
            continue
        value = rng.uniform(0, float(restoring_curve(tmax, k2, k3)))
        ref = brentq(lambda t: float(restoring_curve(t, k2, k3)) - value, 0, tmax, xtol=1e-15)
        assert abs(float(static_angle(value, k2, k3, tmax)) - ref) < 1e-12
    v = np.array([0.0, 0.3, 1.7, 9.0])
    assert np.array_equal(static_angle(v, 0.0, 0.0, 2.0), np.clip(v, 0, 2.0))


def test_reachable_target_is_the_edge_of_check_target():
    """The highest reachable target passes check_target; a hair more is refused, naming it."""
    for name in ("paper", "nonlinear", "one-finger"):
        a = arrays_of(name)
        best = float(reachable_target(a).min())
        check_target(a, best)
        with pytest.raises(ConfigError, match=f"reachable targets: \\[0, {best:.4g}\\] rad"):
            check_target(a, best * 1.001)
    a = arrays_of("nonlinear")
    phi_max = min(a.stroke[0], a.max_pressure[0] / a.B[0])
    f_best = restoring_curve(reachable_target(a)[0], a.k2, a.k3).mean()
    assert f_best == pytest.approx(a.gain.mean() * a.B[0] * phi_max, rel=1e-12)


def test_env_target_range_of_the_nonlinear_preset_is_reachable():
    """The envs draw targets up to 1.5 default_target, capped at the reachable end."""
    import gymnasium as gym

    env = gym.make("softtwin/GripperControl-v0", config="nonlinear")
    lo, hi = env.unwrapped.settings.target_range
    assert lo == 0.5
    assert hi == pytest.approx(float(reachable_target(arrays_of("nonlinear"))[0]))
    paper = gym.make("softtwin/GripperControl-v0").unwrapped.settings.target_range
    assert paper == (0.5, 1.5)


def _numbers_after(text, label):
    return [float(m) for m in re.findall(re.escape(label) + r" = ([0-9.]+)", text)]


def test_documented_slopes_are_the_computed_ones():
    """presets/nonlinear.toml comments and docs/model.md state f'(1), f'(theta_max), f(1)/1
    and the reachable target; each equals the computed number to its printed digits."""
    cfg = load_config("nonlinear")
    f0 = cfg.fingers[0]
    k2, k3, tmax = f0.k2, f0.k3, f0.theta_max

    def slope(t):
        return 1 + 2 * k2 * t + 3 * k3 * t * t

    best = float(reachable_target(arrays_of("nonlinear"))[0])
    toml = (ROOT / "src" / "softtwin" / "presets" / "nonlinear.toml").read_text()
    docs = (ROOT / "docs" / "model.md").read_text()
    checks = {
        "f'(1 rad)": (slope(1.0), 2),
        "f(1 rad)/1 rad": (float(restoring_curve(1.0, k2, k3)), 2),
        "theta* =": (best, 3),
    }
    for text, where in ((toml, "nonlinear.toml"), (docs, "docs/model.md")):
        for label, (value, digits) in checks.items():
            found = _numbers_after(text, label.removesuffix(" ="))
            assert found, f"{label} not stated in {where}"
            for x in found:
                assert x == round(value, digits), (where, label, x, value)
    assert _numbers_after(docs, "f'(theta_max)") == [round(slope(tmax), 2)]


def test_the_open_loop_policy_reaches_the_nonlinear_target_in_the_env():
    """OpenLoopGrasp plans with the same travel: the nominal stiffening fingers settle within 1%
    of the target in GripperControl-v0 (at pi/3, whose half-step travel error is 0.3%)."""
    import gymnasium as gym

    from softtwin.policies import OpenLoopGrasp

    env = gym.make("softtwin/GripperControl-v0", config="nonlinear", domain_randomization=False)
    policy = OpenLoopGrasp(env.unwrapped.settings, np.pi / 3)
    for target in (0.7, 1.2):
        obs, info = env.reset(seed=0, options={"target": target, "new_gripper": True})
        policy.reset(info["target"])
        for _ in range(600):  # 30 s: the travel takes up to 10 s at pi/3, then it settles
            obs, *_ = env.step(policy(obs))
        np.testing.assert_allclose(obs[:2], target, rtol=0.01)
