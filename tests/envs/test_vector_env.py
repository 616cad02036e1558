"""The native vector env of softtwin/GripperControl-v0: N single envs, one kernel call."""

from __future__ import annotations

import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, VectorEnv

import softtwin  # (also registers the environments)
from softtwin.config import load_config
from softtwin.engine import threads as engine_threads
from softtwin.engine.kernel import BLOCK
from softtwin.envs import batch, kernels, settings
from softtwin.envs.gripper_vector import GripperControlVectorEnv

ENV_ID = "softtwin/GripperControl-v0"


def make_vec(n, **kwargs):
    return gym.make_vec(ENV_ID, num_envs=n, vectorization_mode="vector_entry_point", **kwargs)


def bang_bang(rng, n, t):
    """Actions that bend and release the fingers (cycles), with random stretches of random
    values in the box, so that softening, stops and terminations all happen."""
    base = 1.0 if t % 80 < 55 else -1.0
    a = np.where(rng.random(n) < 0.15, rng.uniform(-1.0, 1.0, n), base)
    return a[:, None].astype(np.float32)


def test_make_vec_gives_the_native_vector_env():
    env = make_vec(3)
    assert isinstance(env, GripperControlVectorEnv) and isinstance(env, VectorEnv)
    assert env.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert env.num_envs == 3 and env.max_episode_steps == 200
    assert env.single_action_space == gym.make(ENV_ID).action_space
    assert env.observation_space.shape == (3, 7) and env.action_space.shape == (3, 1)
    env.close()


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {
            "sensor_noise": {"angle": 0.01, "velocity": 0.05, "pressure": 0.5},
            "target_per": "finger",
        },
        {
            "config": load_config("paper").with_updates({"pumps.0.stroke": 20.0}),
            "action_deadband": 0.1,
        },
        {"config": "four-finger-two-pump", "domain_randomization": False},
    ],
)
def test_vector_matches_single_envs_step_for_step(kwargs):
    """Sub-env i seeded seed + i behaves exactly as a single env reset with seed + i, through
    terminations, truncations, autoresets (NEXT_STEP) and the softening they carry."""
    n, seed, horizon = 4, 17, 70
    venv = make_vec(n, max_episode_steps=horizon, **kwargs)
    singles = [gym.make(ENV_ID, max_episode_steps=horizon, **kwargs) for _ in range(n)]
    vo, vinfo = venv.reset(seed=seed)
    so = [e.reset(seed=seed + i) for i, e in enumerate(singles)]
    assert np.array_equal(vo, np.stack([o for o, _ in so]))
    np.testing.assert_array_equal(vinfo["target"], np.stack([i["target"] for _, i in so]))
    rng = np.random.default_rng(0)
    p = venv.single_action_space.shape[0]
    done = np.zeros(n, dtype=bool)
    ends = terminations = 0
    for t in range(260):
        acts = np.repeat(bang_bang(rng, n, t), p, axis=1)
        vo, vr, vterm, vtrunc, vinfo = venv.step(acts)
        for i, e in enumerate(singles):
            if done[i]:
                o, _ = e.reset()
                r, term, trunc, info = 0.0, False, False, None
            else:
                o, r, term, trunc, info = e.step(acts[i])
            assert np.array_equal(o, vo[i]), (t, i)
            assert r == vr[i] and term == vterm[i] and trunc == vtrunc[i], (t, i)
            if info is not None:
                for key in ("reward_tracking", "reward_spread", "tracking_error", "spread"):
                    assert info[key] == vinfo[key][i]
                np.testing.assert_array_equal(info["cycles"], vinfo["cycles"][i])
            done[i] = term or trunc
            ends += done[i]
            terminations += term
    assert ends >= n  # every sub-env went through at least one autoreset
    cycles = venv.unwrapped.gripper_state.cycles
    assert cycles.max() > 0  # softening carried across resets in both
    if "config" in kwargs and kwargs.get("action_deadband"):
        assert terminations > 0  # the long stroke reaches max_pressure


@pytest.mark.parametrize(
    "n, threads, region", [(64, 2, True), (3000, 1, True), (3000, 2, True), (3000, 2, False)]
)
def test_one_compiled_call_per_thread_slice_per_step(monkeypatch, n, threads, region):
    """A step advances all N grippers in compiled calls, one per thread slice (no Python per
    gripper): one parallel region over the slices, or (``region`` refused, as in a forked child)
    one thread-pool call per slice, or for small N or one thread a single call; the block
    ranges tile the batch. (The compiled functions themselves are not replaced: numba resolves
    the functions a compiled one calls when it compiles it.)"""
    calls = []
    real_region, real_split = kernels._vector_step_parallel, engine_threads.run_split

    def counting_region(bounds, *args):
        calls.extend(("region", lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:]))
        return real_region(bounds, *args)

    def counting_split(bounds, job):
        calls.extend(("pool", lo, hi) for lo, hi in zip(bounds[:-1], bounds[1:]))
        return real_split(bounds, job)

    monkeypatch.setattr(batch, "_vector_step_parallel", counting_region)
    monkeypatch.setattr(engine_threads, "run_split", counting_split)
    monkeypatch.setattr(batch, "advance", None)  # the step must not go through advance
    if not region:
        monkeypatch.setattr(engine_threads, "parallel_region_begin", lambda: False)
    before = engine_threads.get_num_threads()
    softtwin.set_num_threads(threads)
    try:
        env = make_vec(n)
        env.reset(seed=0)
        for _ in range(5):
            calls.clear()
            theta = env.unwrapped.gripper_state.theta.copy()
            env.step(np.full((n, 1), 0.5, np.float32))
            assert (env.unwrapped.gripper_state.theta != theta).all()  # every gripper moved
            split = threads == 2 and n >= 2048
            if not split:
                assert calls == []  # one direct call for the whole batch
                continue
            assert {c[0] for c in calls} == ({"region"} if region else {"pool"})
            ranges = sorted(c[1:] for c in calls)
            assert len(ranges) == 2
            assert ranges[0][0] == 0 and ranges[-1][1] == -(-n // BLOCK)
            assert ranges[0][1] == ranges[1][0]
    finally:
        softtwin.set_num_threads(before)


@pytest.mark.parametrize("path", ["region", "pool"])
def test_split_steps_match_one_thread_bit_for_bit(monkeypatch, path):
    """4096 copies stepped on two threads (a parallel region, or the thread pool) give the
    numbers of one thread, through autoresets, sensor noise included."""
    n = 4096
    kwargs = {"sensor_noise": {"angle": 0.01, "velocity": 0.02, "pressure": 0.5}}
    runs = []
    before = engine_threads.get_num_threads()
    try:
        for threads in (1, 2):
            if path == "pool":
                monkeypatch.setattr(engine_threads, "parallel_region_begin", lambda: False)
            softtwin.set_num_threads(threads)
            env = make_vec(n, max_episode_steps=7, **kwargs)
            env.reset(seed=11)
            rng = np.random.default_rng(3)
            out = []
            for _ in range(16):
                obs, rew, term, trunc, info = env.step(
                    rng.uniform(-1, 1, (n, 1)).astype(np.float32)
                )
                out.append((obs, rew, term, trunc, info["motor_speed"], info["cycles"]))
            runs.append((out, env.unwrapped.gripper_state))
    finally:
        softtwin.set_num_threads(before)
    (o1, s1), (o2, s2) = runs
    for step1, step2 in zip(o1, o2):
        for x, y in zip(step1, step2):
            np.testing.assert_array_equal(x, y)
    for name in ("theta", "omega", "phi", "pressure", "cycles", "n_eff", "armed"):
        np.testing.assert_array_equal(getattr(s1, name), getattr(s2, name))
    assert sum(int(s[3].sum()) for s in o1) >= n  # every copy was truncated and reset


def test_autoreset_next_step_and_own_truncation():
    env = make_vec(2, max_episode_steps=5)
    obs0, _ = env.reset(seed=3)
    for _ in range(5):
        obs, rew, term, trunc, info = env.step(np.ones((2, 1), np.float32))
    assert trunc.all() and not term.any()
    assert np.all(info["time"] == pytest.approx(0.25))
    obs, rew, term, trunc, info = env.step(np.ones((2, 1), np.float32))  # the action is ignored
    assert np.all(rew == 0.0) and not term.any() and not trunc.any()
    assert np.all(obs[:, :5] == 0.0)  # fingers straight, pumps empty: a fresh episode
    assert np.all(info["time"] == 0.0)
    assert not np.array_equal(obs[:, 5:], obs0[:, 5:])  # new targets drawn
    obs, rew, *_ = env.step(np.ones((2, 1), np.float32))
    assert np.all(rew < 0) and np.all(obs[:, 4] > 0)


def test_info_is_a_dict_of_arrays_with_masks():
    env = make_vec(3)
    _, info = env.reset(seed=0)
    assert info["target"].shape == (3, 2) and info["_target"].all()
    _, rew, _, _, info = env.step(np.zeros((3, 1), np.float32))
    for t in settings.REWARD_TERMS:
        assert info[f"reward_{t}"].shape == (3,) and info[f"_reward_{t}"].all()
    total = sum(info[f"reward_{t}"] for t in settings.REWARD_TERMS)
    np.testing.assert_allclose(total, rew, atol=1e-12)
    assert info["motor_speed"].shape == (3, 1) and info["cycles"].shape == (3, 2)


def test_seed_list_and_target_rows():
    env = make_vec(3)
    single = gym.make(ENV_ID)
    obs, _ = env.reset(seed=[5, None, 9])
    o9, _ = single.reset(seed=9)
    assert np.array_equal(obs[2], o9)
    obs, info = env.reset(seed=0, options={"target": [[0.5, 0.5], [0.8, 0.8], [1.2, 1.2]]})
    assert info["target"][:, 0].tolist() == [0.5, 0.8, 1.2]
    with pytest.raises(ValueError, match="seed"):
        env.reset(seed=[1, 2])


def test_bad_actions_name_the_sub_env_and_vector_clip_action_matches_single():
    env = make_vec(3)
    env.reset(seed=0)
    acts = np.zeros((3, 1), np.float32)
    acts[2, 0] = np.nan
    with pytest.raises(ValueError, match=r"GripperControlVectorEnv: action\[2, 0\] is NaN"):
        env.step(acts)
    acts[2, 0] = 0.0
    acts[1, 0] = -np.inf
    with pytest.raises(
        ValueError,
        match=r"GripperControlVectorEnv: action\[1, 0\] = -inf is outside the action space "
        r"\[-1, 1\]; .* gymnasium\.wrappers\.vector\.ClipAction",
    ):
        env.step(acts)
    with pytest.raises(ValueError, match="expected shape"):
        env.step(np.zeros((2, 1), np.float32))
    # wrapped, the same unbounded actions step as a single ClipAction env each
    rng = np.random.default_rng(5)
    wide = rng.uniform(-3.0, 3.0, (40, 3, 1)).astype(np.float32)
    wide[3, 0, 0] = np.inf
    clipped = gym.wrappers.vector.ClipAction(make_vec(3))
    clipped.reset(seed=7)
    singles = [gym.wrappers.ClipAction(gym.make(ENV_ID)) for _ in range(3)]
    for i, e in enumerate(singles):
        e.reset(seed=7 + i)
    for a in wide:
        obs, reward, terminated, truncated, _ = clipped.step(a)
        for i, e in enumerate(singles):
            o, r, term, trunc, _ = e.step(a[i])
            np.testing.assert_array_equal(obs[i], o)
            assert reward[i] == r and terminated[i] == term
            if term or trunc:  # the vector env autoresets at its next step
                break
        if terminated.any() or truncated.any():
            break


def test_pickle_round_trip_and_close_twice():
    env = make_vec(4, sensor_noise={"pressure": 1.0}, render_mode="rgb_array")
    env.reset(seed=1)
    env.step(np.ones((4, 1), np.float32))
    frames = env.render()
    assert len(frames) == 4 and frames[0].shape[2] == 3
    twin = pickle.loads(pickle.dumps(env))
    acts = np.random.default_rng(2).uniform(-1, 1, (30, 4, 1)).astype(np.float32)
    for a in acts:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2)
    env.close()
    env.close()
    twin.close()
    twin.close()


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2.5}, "num_envs"),
        ({"max_episode_steps": 0}, "max_episode_steps"),
        ({"control_period": -1.0}, "control_period"),
        ({"target_range": (0.0, 2.9)}, "target_range"),
        ({"reward_weights": {"jerk": 1.0}}, "unknown reward term"),
        ({"render_mode": "human"}, "render_mode"),
    ],
)
def test_bad_kwargs_raise_value_error_naming_the_argument(kwargs, name):
    with pytest.raises(ValueError, match=name):
        GripperControlVectorEnv(**{"num_envs": 2, **kwargs})


def _step_in_child(queue):
    env = make_vec(4096)
    env.reset(seed=5)
    obs = None
    for _ in range(3):
        obs, *_ = env.step(np.full((4096, 1), 0.7, np.float32))
    queue.put(obs[:8].tolist())


def test_a_child_forked_after_a_parallel_step_still_steps():
    """numba's GNU OpenMP layer ends a forked child that starts it again; the vector env's step
    must not (it takes the thread pool there) and must give the parent's numbers."""
    import multiprocessing as mp

    before = engine_threads.get_num_threads()
    softtwin.set_num_threads(2)
    try:
        env = make_vec(4096)
        env.reset(seed=5)
        for _ in range(3):
            obs, *_ = env.step(np.full((4096, 1), 0.7, np.float32))
        assert engine_threads._region_pid is not None  # the parent ran a region
        ctx = mp.get_context("fork")
        queue = ctx.Queue()
        child = ctx.Process(target=_step_in_child, args=(queue,))
        child.start()
        child_obs = queue.get(timeout=120)
        child.join(timeout=60)
    finally:
        softtwin.set_num_threads(before)
    assert child.exitcode == 0
    np.testing.assert_array_equal(np.array(child_obs, dtype=np.float32), obs[:8])


def test_a_refused_vector_env_is_collected_without_an_error(monkeypatch):
    """Gymnasium closes a vector env when it is collected; one whose constructor refused its
    arguments must close quietly too (gymnasium 1.1, the lowest admitted, closes it whatever
    happened; `make test-lowest` runs this there)."""
    import gc
    import sys

    errors = []
    monkeypatch.setattr(sys, "unraisablehook", lambda err: errors.append(err.exc_value))
    try:
        GripperControlVectorEnv(num_envs=2, control_period=-1.0)
    except ValueError as err:
        assert "control_period" in str(err)
    gc.collect()
    assert errors == []


def _plain_steps(env):
    """Make ``env`` take the plain path at every step: the kernel through
    ``engine.rollout.advance``, then the rewards and the observations as separate loops
    (``GripperBatch.step_resetting`` with no row reset), instead of the one compiled call."""
    u = env.unwrapped
    b = u._batch

    def plain(action, rngs_of_rows, out, done, max_steps=batch.NO_TIME_LIMIT):
        none = np.zeros(b.n, dtype=bool)
        return b.step_resetting(action, none, u._rngs, rngs_of_rows, out, done, max_steps)

    b.step = plain


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {
            "sensor_noise": {"angle": 0.01, "velocity": 0.05, "pressure": 0.5},
            "action_deadband": 0.1,
        },
        {"config": "four-finger-two-pump", "target_per": "finger"},
        {"config": "nonlinear"},
    ],
)
def test_one_call_step_equals_the_plain_path_bit_for_bit(kwargs):
    """The step in one compiled call (its rewards and observations in one pass) against the
    plain path, over random and bang-bang actions through terminations, truncations and
    autoresets; with the memory of released outputs reused by the fast env (the outputs are
    compared after the next step has run)."""
    n, steps = 300, 90
    envs = [make_vec(n, max_episode_steps=23, **kwargs) for _ in range(2)]
    _plain_steps(envs[1])
    p = envs[0].unwrapped.settings.n_pumps
    rng = np.random.default_rng(8)
    trace = [[], []]
    for e in envs:
        e.reset(seed=4)
    for t in range(steps):
        if t % 3 == 0:
            act = rng.uniform(-1, 1, (n, p)).astype(np.float32)
        else:
            act = np.repeat(bang_bang(rng, n, t), p, axis=1)
        for k, e in enumerate(envs):
            obs, rew, term, trunc, info = e.step(act)
            trace[k].append((obs, rew, term, trunc, info))
    ended = 0
    for (o1, r1, te1, tr1, i1), (o2, r2, te2, tr2, i2) in zip(*trace):
        for x, y in [(o1, o2), (r1, r2), (te1, te2), (tr1, tr2)] + [
            (i1[key], i2[key]) for key in i2
        ]:
            assert x.dtype == y.dtype and x.shape == y.shape
            assert np.ascontiguousarray(x).tobytes() == np.ascontiguousarray(y).tobytes()
        assert sorted(i1) == sorted(i2)
        ended += int(te1.sum() + tr1.sum())
    s1, s2 = (e.unwrapped.gripper_state for e in envs)
    for name in ("theta", "omega", "phi", "pressure", "cycles", "n_eff", "armed"):
        np.testing.assert_array_equal(getattr(s1, name), getattr(s2, name))
    assert ended >= n  # autoresets happened


def test_a_step_never_writes_arrays_the_caller_still_holds():
    """Outputs are reused only once released: arrays kept from every step keep their numbers
    while later steps run, and the released ones' memory is used again."""
    env = make_vec(64, max_episode_steps=9)
    env.reset(seed=1)
    rng = np.random.default_rng(2)
    kept = []
    for _ in range(12):
        obs, rew, term, trunc, info = env.step(rng.uniform(-1, 1, (64, 1)).astype(np.float32))
        kept.append(((obs, rew, info["cycles"]), (obs.copy(), rew.copy(), info["cycles"].copy())))
    for arrays, copies in kept:
        for a, c in zip(arrays, copies):
            np.testing.assert_array_equal(a, c)
    addresses = set()
    for _ in range(6):
        obs = env.step(rng.uniform(-1, 1, (64, 1)).astype(np.float32))[0]
        addresses.add(obs.__array_interface__["data"][0])
        del obs
    assert len(addresses) == 1  # nothing held: one buffer serves every step
