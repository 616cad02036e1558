"""softtwin/GripperControl-v0, the single environment: API checks, physics oracle, rules."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import softtwin
from softtwin.config import load_config
from softtwin.envs import batch, settings
from softtwin.envs.gripper_control import GripperControlEnv
from softtwin.model.pump import travel_for_target
from softtwin.model.softening import softening_factor

ENV_ID = "softtwin/GripperControl-v0"


def make(**kwargs):
    return gym.make(ENV_ID, **kwargs)


def run(env, actions):
    """Step through ``actions`` (T, P); return stacked obs, rewards, infos."""
    obs, rew, infos = [], [], []
    for a in actions:
        o, r, terminated, truncated, info = env.step(np.asarray(a, dtype=np.float32))
        obs.append(o)
        rew.append(r)
        infos.append(info)
        if terminated or truncated:
            break
    return np.array(obs), np.array(rew), infos


# --------------------------------------------------------------------------- API checkers
def test_gymnasium_check_env_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = make()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_gymnasium_check_env_rgb_array_without_warnings():
    from gymnasium.utils.env_checker import check_env

    env = make(render_mode="rgb_array")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_sb3_check_env_without_warnings():
    pytest.importorskip("stable_baselines3")  # the [rl] extra; CI installs it
    from stable_baselines3.common.env_checker import check_env

    env = GripperControlEnv()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, warn=True)


def test_pickle_round_trip_continues_identically():
    env = make(sensor_noise={"angle": 0.01, "pressure": 0.5})
    env.reset(seed=5)
    run(env, [[1.0]] * 7)
    twin = pickle.loads(pickle.dumps(env))
    rng = np.random.default_rng(1)
    acts = rng.uniform(-1, 1, (40, 1))
    o1, r1, _ = run(env, acts)
    o2, r2, _ = run(twin, acts)
    assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    twin.close()
    env.close()


def test_close_is_safe_twice_also_after_render():
    env = make(render_mode="rgb_array")
    env.reset(seed=0)
    env.render()
    env.close()
    env.close()
    GripperControlEnv().close()


def test_step_before_reset_is_refused():
    with pytest.raises(RuntimeError, match="reset"):
        GripperControlEnv().step(np.zeros(1, np.float32))


def test_spaces_and_observation_layout():
    env = GripperControlEnv(config="four-finger-two-pump")
    assert env.action_space.shape == (2,) and env.action_space.dtype == np.float32
    assert np.all(env.action_space.low == -1) and np.all(env.action_space.high == 1)
    f, p = 4, 2
    assert env.observation_space.shape == (3 * f + p,)
    assert env.observation_space.dtype == np.float32
    assert np.all(np.isfinite(env.observation_space.low))
    assert np.all(np.isfinite(env.observation_space.high))
    obs, info = env.reset(seed=0)
    np.testing.assert_allclose(obs[2 * f + p :], info["target"], rtol=1e-6)
    obs, *_ = env.step(np.ones(2, np.float32))
    st = env.gripper_state
    np.testing.assert_allclose(obs[:f], st.theta[0], rtol=1e-6)
    np.testing.assert_allclose(obs[f : 2 * f], st.omega[0], rtol=1e-6)
    np.testing.assert_allclose(obs[2 * f : 2 * f + p], st.pressure[0], rtol=1e-6)
    assert settings.observation_labels(env.settings)[2 * f] == "pressure_0 (kPa)"


def test_truncation_at_registered_horizon():
    env = make()
    env.reset(seed=0)
    n = 0
    truncated = False
    while not truncated:
        _, _, terminated, truncated, _ = env.step(np.zeros(1, np.float32))
        assert not terminated
        n += 1
    assert n == 200 == env.spec.max_episode_steps


# ------------------------------------------------------------------------ physics oracle
@pytest.mark.parametrize("preset", ["paper", "four-finger-two-pump", "nonlinear"])
def test_env_runs_the_same_physics_as_simulate(preset):
    """Nominal twin (no randomisation): the env's trajectory is simulate()'s for the same
    motor-speed profile, control period and substeps."""
    env = make(config=preset, domain_randomization=False)
    cfg = env.unwrapped.settings.config
    p = cfg.n_pumps
    rng = np.random.default_rng(3)
    acts = np.concatenate([np.ones((25, p)), rng.uniform(-1, 1, (60, p)), np.zeros((15, p))])
    env.reset(seed=1, options={"target": 1.0})
    obs, _, _ = run(env, acts)
    ref_cfg = cfg.with_updates({"dt": 0.05, "substeps": 2})
    w = (acts * np.array([q.max_speed for q in cfg.pumps])).T
    ref = softtwin.simulate(ref_cfg, motor_speed=w, nominal=True)
    f = cfg.n_fingers
    np.testing.assert_allclose(obs[:, :f], ref.theta[:, 1:].T, rtol=0, atol=1e-6)
    np.testing.assert_allclose(
        obs[:, 2 * f : 2 * f + p], ref.pressure[:, 1:].T, rtol=1e-6, atol=1e-4
    )


def test_one_compiled_call_per_step(monkeypatch):
    """A step is one compiled call for the gripper (motor commands, the kernel, rewards and
    observations), never a detour through ``advance``."""
    calls = []
    real = batch._vector_step_blocks

    def counting(lo, hi, action, *args):
        calls.append((lo, hi, action.shape[0]))
        return real(lo, hi, action, *args)

    monkeypatch.setattr(batch, "_vector_step_blocks", counting)
    monkeypatch.setattr(batch, "advance", None)  # the step must not go through advance
    env = make()
    env.reset(seed=0)
    run(env, [[0.5]] * 10)
    assert calls == [(0, 1, 1)] * 10


def test_the_kept_call_is_the_overload_the_dispatcher_runs():
    """The single env calls the compiled function of its arguments' types directly: the one the
    dispatcher holds for them, and no other overload was compiled for it."""
    from numba import typeof

    env = make()
    env.reset(seed=0)
    run(env, [[0.5]] * 3)
    kept = env.unwrapped._batch._small_call
    args, call = kept[3], kept[4]
    key = tuple(typeof(a) for a in args)
    assert batch._vector_step_blocks.overloads[key].entry_point is call
    before = set(batch._vector_step_blocks.overloads)
    batch._vector_step_blocks(*args)  # the dispatcher's own choice for the same arguments
    assert set(batch._vector_step_blocks.overloads) == before


def test_domain_randomisation_draws_parameters_per_episode():
    """Same action sequence, different episode seeds: different finger responses with
    randomisation, identical ones without (the target is fixed through options)."""
    acts = [[1.0]] * 20 + [[0.0]] * 40
    finals = {}
    for dr in (True, False):
        env = make(domain_randomization=dr)
        outs = []
        for seed in (1, 2):
            env.reset(seed=seed, options={"target": 1.0, "new_gripper": True})
            obs, _, _ = run(env, acts)
            outs.append(obs[-1, :2])
        finals[dr] = outs
    assert not np.allclose(finals[True][0], finals[True][1])
    assert np.array_equal(finals[False][0], finals[False][1])


# -------------------------------------------------------------------------------- actions
def test_actions_outside_the_box_are_refused_and_clip_action_clips_them():
    for a in ([7.5], [np.inf], [-np.inf], [-3.0], [1.00001]):
        env = make()
        env.reset(seed=0)
        with pytest.raises(ValueError, match=r"GripperControlEnv: action\[0\] = .* outside"):
            env.step(np.array(a, np.float32))
    outs = []
    for a in ([7.5], [1.0], [np.inf]):
        env = gym.wrappers.ClipAction(make())
        env.reset(seed=0)
        o, *_ = env.step(np.array(a, np.float32))
        outs.append(o)
    assert np.array_equal(outs[0], outs[1]) and np.array_equal(outs[1], outs[2])
    env = gym.wrappers.ClipAction(make())
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([-3.0], np.float32))
    assert info["motor_speed"][0] == -2 * np.pi  # commanded: clipped to -1, scaled
    assert obs[4] == 0.0  # at zero travel the motor cannot run backwards
    with pytest.raises(ValueError, match=r"action\[0\] is NaN"):
        env.step(np.array([np.nan], np.float32))
    with pytest.raises(ValueError, match="expected shape"):
        env.step(np.zeros(3, np.float32))


def test_action_scaling_to_motor_speed():
    env = make()
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.25], np.float32))
    assert info["motor_speed"][0] == pytest.approx(0.25 * 2 * np.pi)
    # pressure after one period at that speed: B * w * dt (no leak in the paper preset)
    obs, *_ = env.step(np.array([0.0], np.float32))
    assert obs[4] == pytest.approx(10.9 * 0.25 * 2 * np.pi * 0.05, rel=1e-6)


def test_deadband_stops_the_motor():
    env = make(action_deadband=0.2)
    env.reset(seed=0)
    _, _, _, _, info = env.step(np.array([0.19], np.float32))
    assert info["motor_speed"][0] == 0.0 and info["reward_effort"] == 0.0
    _, _, _, _, info = env.step(np.array([0.21], np.float32))
    assert info["motor_speed"][0] == pytest.approx(0.21 * 2 * np.pi, rel=1e-6)


# -------------------------------------------------------------------------------- rewards
def test_reward_is_the_sum_of_named_terms_with_their_formulas():
    weights = {"tracking": 2.0, "spread": 3.0, "effort": 0.5}
    env = make(reward_weights=weights)
    obs, _ = env.reset(seed=4)
    dt = 0.05
    rng = np.random.default_rng(0)
    for a in np.concatenate([np.ones((15, 1)), rng.uniform(-1, 1, (30, 1))]):
        obs, r, _, _, info = env.step(a.astype(np.float32))
        terms = [info[f"reward_{t}"] for t in settings.REWARD_TERMS]
        assert r == pytest.approx(sum(terms), abs=1e-12)
        st = env.unwrapped.gripper_state
        theta, target = st.theta[0], env.unwrapped.target
        assert info["tracking_error"] == pytest.approx(np.abs(theta - target).mean(), abs=1e-12)
        assert info["spread"] == pytest.approx(theta.max() - theta.min(), abs=1e-12)
        assert info["reward_tracking"] == pytest.approx(-2.0 * dt * info["tracking_error"])
        assert info["reward_spread"] == pytest.approx(-3.0 * dt * info["spread"])
        frac = info["motor_speed"][0] / (2 * np.pi)
        assert info["reward_effort"] == pytest.approx(-0.5 * dt * frac**2)
        assert info["reward_over_pressure"] == 0.0 and info["reward_unstable"] == 0.0


def test_over_pressure_terminates_with_penalty():
    cfg = load_config("paper").with_updates({"pumps.0.stroke": 20.0})  # 218 kPa of stroke
    env = make(config=cfg, reward_weights={"over_pressure": 7.0})
    env.reset(seed=0, options={"target": 1.0})
    steps = 0
    while True:
        obs, r, terminated, truncated, info = env.step(np.ones(1, np.float32))
        steps += 1
        if terminated:
            break
        assert not info["over_pressure"] and obs[4] < 150.0
    assert info["over_pressure"] and not info["unstable"]
    assert info["reward_over_pressure"] == -7.0
    assert obs[4] == pytest.approx(150.0)
    # 150 kPa at B w = 10.9 * 2 pi kPa/s is reached in the step containing t = 2.19 s
    assert steps == int(np.ceil(150.0 / (10.9 * 2 * np.pi) / 0.05))


def test_instability_terminates_velocity_limit_and_nan_state():
    env = make(omega_limit=0.3, reward_weights={"unstable": 5.0})
    env.reset(seed=0)
    terminated = False
    while not terminated:
        obs, r, terminated, truncated, info = env.step(np.ones(1, np.float32))
        assert not truncated
    assert info["unstable"] and info["reward_unstable"] == -5.0
    assert np.all(np.abs(obs[2:4]) <= 0.3)  # clipped into the bounds

    env = make()
    env.reset(seed=0)
    env.unwrapped.gripper_state.theta[0, 1] = np.nan
    obs, r, terminated, _, info = env.step(np.zeros(1, np.float32))
    assert terminated and info["unstable"] and np.isfinite(r)
    assert np.all(np.isfinite(obs)) and env.observation_space.contains(obs)


# --------------------------------------------------------------------- starting state
def test_targets_drawn_in_range_per_pump_or_per_finger():
    env = make(target_range=(0.4, 0.9))
    env2 = make(target_range=(0.4, 0.9), target_per="finger")
    seen, seen2 = [], []
    for seed in range(40):
        _, info = env.reset(seed=seed)
        _, info2 = env2.reset(seed=seed)
        seen.append(info["target"])
        seen2.append(info2["target"])
    seen, seen2 = np.array(seen), np.array(seen2)
    for s in (seen, seen2):
        assert s.min() >= 0.4 and s.max() <= 0.9
        assert s.max() - s.min() > 0.3  # spread over the range, not one value
    assert np.all(seen[:, 0] == seen[:, 1])  # one pump: shared target
    assert np.all(seen2[:, 0] != seen2[:, 1])


def test_target_option_and_its_checks():
    env = make()
    obs, info = env.reset(seed=0, options={"target": [0.8, 0.9]})
    assert info["target"].tolist() == [0.8, 0.9]
    with pytest.raises(ValueError, match="theta_max"):
        env.reset(options={"target": 3.0})
    with pytest.raises(ValueError, match="unknown key"):
        env.reset(options={"targte": 1.0})


def test_seeded_reset_is_reproducible():
    env = make(sensor_noise={"angle": 0.02})
    o1, i1 = env.reset(seed=11)
    a1, _, _ = run(env, [[0.7]] * 30)
    o2, i2 = env.reset(seed=11, options={"new_gripper": True})
    a2, _, _ = run(env, [[0.7]] * 30)
    assert np.array_equal(o1, o2) and np.array_equal(a1, a2)
    o3, _ = env.reset(seed=12)
    assert not np.array_equal(o1, o3)


def test_softening_carries_across_resets_and_new_gripper_restores():
    env = make()
    _, info = env.reset(seed=0, options={"target": 1.0})
    assert info["cycles"].tolist() == [0, 0] and info["softening"].tolist() == [1.0, 1.0]
    for k in range(3):
        run(env, [[1.0]] * 20 + [[0.0]] * 20)  # bend above the cycle threshold
        _, info = env.reset(options={"target": 1.0})
        _, _, infos = run(env, [[0.0]])  # the release completes the cycle
        assert infos[0]["cycles"].tolist() == [k + 1, k + 1]
    a = env.unwrapped.settings.arrays
    np.testing.assert_allclose(env.unwrapped.gripper_state.n_eff[0], 3.0)
    _, info = env.reset(options={"target": 1.0})
    np.testing.assert_allclose(info["softening"], softening_factor(3.0, a.d_inf, a.n_c))
    assert np.all(info["softening"] < 1.0)
    _, info = env.reset(options={"new_gripper": True})
    assert info["cycles"].tolist() == [0, 0] and info["softening"].tolist() == [1.0, 1.0]


def test_worn_gripper_bends_further_for_the_same_command():
    env = make(domain_randomization=False)
    target = 1.0
    travel = travel_for_target(env.unwrapped.settings.arrays, target)[0]
    n_up = int(round(travel / (2 * np.pi * 0.05)))
    acts = [[1.0]] * n_up + [[0.0]] * 150
    env.reset(seed=0, options={"target": target, "new_gripper": True})
    fresh, _, _ = run(env, acts)
    for _ in range(30):
        env.reset(options={"target": target})
        run(env, acts[:60])
    env.reset(options={"target": target})
    worn, _, _ = run(env, acts)
    assert worn[-1, 0] > fresh[-1, 0] + 0.05


# -------------------------------------------------------------------------- sensor noise
def test_sensor_noise_has_the_set_spread_and_leaves_the_dynamics_alone():
    std = {"angle": 0.01, "velocity": 0.05, "pressure": 0.8}
    noisy = make(sensor_noise=std, target_range=(1.0, 1.0))
    clean = make(target_range=(1.0, 1.0))
    noisy.reset(seed=2)
    clean.reset(seed=2)
    acts = [[1.0]] * 25 + [[0.0]] * 175
    on, rn, _ = run(noisy, acts)
    off, rf, _ = run(clean, acts)
    np.testing.assert_array_equal(rn, rf)  # rewards use the true state
    resid = (on - off)[30:]  # away from the lower bound at 0
    for cols, s in (([0, 1], 0.01), ([2, 3], 0.05), ([4], 0.8)):
        est = resid[:, cols].std()
        assert 0.8 * s < est < 1.2 * s
    assert np.all(resid[:, 5:] == 0)  # targets are not noisy


# ---------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"control_period": -0.1}, "control_period"),
        ({"control_period": 0.0}, "control_period"),
        ({"substeps": 0}, "substeps"),
        ({"substeps": 2.5}, "substeps"),
        ({"target_range": (0.5, 3.0)}, "target_range"),
        ({"target_range": (-0.1, 1.0)}, "target_range"),
        ({"target_range": (1.2, 1.0)}, "target_range"),
        ({"target_range": (0.5, 2.5)}, "target_range"),  # inside the stops, beyond the stroke
        ({"target_per": "hand"}, "target_per"),
        ({"reward_weights": {"trackin": 1.0}}, "unknown reward term"),
        ({"reward_weights": {"spread": -1.0}}, "spread"),
        ({"sensor_noise": {"angel": 0.1}}, "sensor_noise"),
        ({"sensor_noise": {"angle": -0.1}}, "angle"),
        ({"omega_limit": 0.0}, "omega_limit"),
        ({"action_deadband": 1.0}, "action_deadband"),
        ({"render_mode": "ascii"}, "render_mode"),
        ({"config": "no-such-preset"}, "no-such-preset"),
    ],
)
def test_bad_kwargs_raise_value_error_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GripperControlEnv(**kwargs)


def test_human_render_mode_only_with_a_display(monkeypatch):
    from softtwin.envs import gripper_control

    if "human" not in gripper_control.RENDER_MODES:
        with pytest.raises(ValueError, match="no display"):
            GripperControlEnv(render_mode="human")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import sys

    from softtwin.plotting.drawing import has_display

    assert has_display() == (sys.platform in ("darwin", "win32"))
