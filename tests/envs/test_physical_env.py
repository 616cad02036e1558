"""The control environments on the physical tier (config="pneumatic")."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.config import ConfigError, load_config
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.envs.batch import GripperBatch
from softtwin.envs.physical import PhysicalBatch, make_batch, open_loop_steps
from softtwin.envs.settings import make_settings
from softtwin.model.mechanics import PhysicalArrays, physical_substeps
from softtwin.policies import OpenLoopGrasp, evaluate_policy

ENV_ID = "softtwin/GripperControl-v0"


def make(**kwargs):
    return gym.make(ENV_ID, config="pneumatic", **kwargs)


def make_vec(n, **kwargs):
    return gym.make_vec(
        ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", config="pneumatic", **kwargs
    )


def test_the_tier_is_picked_in_one_place():
    assert isinstance(make_batch(make_settings("pneumatic"), 2), PhysicalBatch)
    paper = make_batch(make_settings("paper"), 2)
    assert type(paper) is GripperBatch
    assert isinstance(make().unwrapped._batch, PhysicalBatch)


def test_gymnasium_check_env_without_warnings():
    """Mullins damage off: with it on, a gripper used between two resets with one seed is
    softer at the second (the damage carries across resets, as the paper tier's cycles do),
    which the checker's determinism test would see."""
    from gymnasium.utils.env_checker import check_env

    cfg = load_config("pneumatic").with_updates(
        {"physical.material.mullins_first": 0.0, "physical.material.mullins_cyclic": 0.0}
    )
    env = gym.make(ENV_ID, config=cfg)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)
    env.close()


def test_nominal_env_runs_the_physical_numpy_reference():
    """No randomisation: the env's angles and line pressures are the numpy reference of the
    physical tier (an implementation apart from the compiled kernel) under the same motor
    speeds, control period and substeps."""
    env = make(domain_randomization=False)
    s = env.unwrapped.settings
    rng = np.random.default_rng(4)
    acts = np.concatenate([np.ones((30, 1)), rng.uniform(-1, 1, (40, 1)), np.zeros((20, 1))])
    env.reset(seed=2, options={"target": 1.0})
    obs = []
    for a in acts:
        o, _, term, _, _ = env.step(a.astype(np.float32))
        obs.append(o)
        assert not term
    obs = np.array(obs)
    pa = PhysicalArrays.from_config(s.config)
    n_sub = physical_substeps(pa, s.control_period, least=s.substeps)
    state = PhysicalState.initial(1, pa)
    w = (acts[:, 0] * s.config.pumps[0].max_speed)[None, None, :]
    goal = np.where(w > 0, s.config.pumps[0].stroke, 0.0)
    xi = np.zeros((1, pa.n_fingers, 2))
    rec = physical_advance(
        pa, xi, state, np.concatenate([w, np.zeros((1, 1, 1))], 2),
        np.concatenate([goal, np.zeros((1, 1, 1))], 2), s.control_period, n_sub,
        record=True, backend="numpy",
    )  # fmt: skip
    th, pl = rec[0], rec[2]  # theta (S, F, T) rad and line pressure (S, P, T) kPa
    f = pa.n_fingers
    np.testing.assert_allclose(obs[:, :f], th[0, :, 1:].T, rtol=0, atol=2e-6)
    np.testing.assert_allclose(obs[:, 2 * f], pl[0, 0, 1:], rtol=1e-6, atol=1e-3)


def test_vector_matches_single_envs_step_for_step():
    """Sub-env i seeded seed + i is a single env reset with seed + i, through autoresets and
    the Mullins damage they carry."""
    n, seed, horizon = 3, 5, 60
    venv = make_vec(n, max_episode_steps=horizon)
    singles = [make(max_episode_steps=horizon) for _ in range(n)]
    vo, _ = venv.reset(seed=seed)
    so = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(vo, np.stack(so))
    rng = np.random.default_rng(0)
    done = np.zeros(n, dtype=bool)
    ends = 0
    for t in range(150):
        base = 1.0 if t % 60 < 35 else -1.0
        acts = np.where(rng.random(n) < 0.2, rng.uniform(-1, 1, n), base)[:, None]
        acts = acts.astype(np.float32)
        vo, vr, vterm, vtrunc, vinfo = venv.step(acts)
        for i, e in enumerate(singles):
            if done[i]:
                o, _ = e.reset()
                r, term, trunc = 0.0, False, False
            else:
                o, r, term, trunc, info = e.step(acts[i])
                np.testing.assert_array_equal(info["cycles"], vinfo["cycles"][i])
            assert np.array_equal(o, vo[i]), (t, i)
            assert r == vr[i] and term == vterm[i] and trunc == vtrunc[i], (t, i)
            done[i] = term or trunc
            ends += done[i]
    assert ends >= n
    assert venv.unwrapped.gripper_state.cycles.max() > 0


def test_a_reset_keeps_the_mullins_damage_unless_new_gripper():
    env = make(domain_randomization=False)
    env.reset(seed=0, options={"target": 1.2})
    for _ in range(60):
        env.step(np.ones(1, np.float32))
    for _ in range(60):
        env.step(-np.ones(1, np.float32))
    _, info = env.reset()
    assert np.all(info["softening"] < 0.99)  # loading to a new largest strain softened it
    st = env.unwrapped.gripper_state
    assert np.all(st.theta == 0) and np.all(st.pressure == 0) and np.all(st.travel == 0)
    _, fresh = env.reset(options={"new_gripper": True})
    np.testing.assert_array_equal(fresh["softening"], 1.0)
    np.testing.assert_array_equal(fresh["cycles"], 0)


def test_a_blocked_action_is_refused_before_anything_moves():
    env = make()
    env.reset(seed=0)
    before = env.unwrapped.gripper_state.kernel.finger.copy()
    with pytest.raises(ValueError, match="action\\[0\\] is NaN"):
        env.step(np.array([np.nan], np.float32))
    assert np.array_equal(env.unwrapped.gripper_state.kernel.finger, before)


def test_the_open_loop_grasp_reaches_the_target_on_the_physical_tier():
    """OpenLoopGrasp plans the steps with the tier's travel (the motor slows under load): the
    nominal fingers settle within 3% of the target at 2pi, and within 3% at pi/3."""
    env = make(domain_randomization=False, max_episode_steps=400)
    s = env.unwrapped.settings
    for speed in (2 * np.pi, np.pi / 3):
        for target in (0.7, 1.3):
            policy = OpenLoopGrasp(s, speed)
            obs, info = env.reset(seed=0, options={"target": target, "new_gripper": True})
            policy.reset(info["target"])
            for _ in range(400):
                obs, _, term, trunc, _ = env.step(policy(obs))
                if term or trunc:
                    break
            np.testing.assert_allclose(obs[:2], target, rtol=0.03)


def test_open_loop_steps_count_the_slower_loaded_motor():
    """Under load the motor runs below 2pi, so more steps than travel / (speed dt) are needed."""
    s = make_settings("pneumatic")
    pa = PhysicalArrays.from_config(s.config)
    from softtwin.model.mechanics import plan_physical_grasp

    plan = plan_physical_grasp(s.config, pa, 1.4, 2 * np.pi, s.control_period)
    steps = open_loop_steps(s, 1.4, 2 * np.pi)
    assert steps[0] > plan.travel[0] / (2 * np.pi * s.control_period) + 1


def test_grasp_env_runs_on_the_physical_tier():
    # its steps against the physical grasp kernel: tests/envs/test_grasp_env_physical.py
    env = gym.make("softtwin/Grasp-v0", config="pneumatic")
    assert env.unwrapped.settings.physical is not None


def test_pickle_round_trip_continues_identically():
    env = make()
    env.reset(seed=3)
    for _ in range(10):
        env.step(np.ones(1, np.float32))
    twin = pickle.loads(pickle.dumps(env))
    for _ in range(10):
        a = env.step(np.full(1, 0.4, np.float32))[0]
        b = twin.step(np.full(1, 0.4, np.float32))[0]
        assert np.array_equal(a, b)


def test_evaluate_policy_runs_on_the_physical_tier():
    env = make()
    stats = evaluate_policy(env, OpenLoopGrasp(env.unwrapped.settings, 2 * np.pi), range(3))
    assert np.all(np.isfinite(stats.episode_return))


def test_a_regulator_pump_ramps_its_set_point():
    """A regulator source: the action ramps the set point at B w within [0, max_pressure], and
    the line pressure follows it with the regulator's lag."""
    cfg = load_config("pneumatic")
    try:
        cfg = cfg.with_updates({"pumps.0.source": "regulator", "pumps.0.tau": 0.2})
    except (ConfigError, ValueError, KeyError):
        pytest.skip("this config has no regulator source")
    env = gym.make(ENV_ID, config=cfg, domain_randomization=False)
    env.reset(seed=0)
    b = env.unwrapped._batch
    for _ in range(20):
        env.step(np.ones(1, np.float32))
    want = min(20 * cfg.pumps[0].B * cfg.pumps[0].max_speed * 0.05, cfg.pumps[0].max_pressure)
    assert b._setpoint[0, 0] == pytest.approx(want)
    assert 0 < b.state.pressure[0, 0] < want
