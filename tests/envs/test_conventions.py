"""Gymnasium's conventions on every registered environment: ``render_mode`` accepted and honest
``render_modes``, ``render_fps`` of the control period, ``env.unwrapped.dt``, frame size options
and the ``softtwin:`` module prefix of the ids."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import softtwin  # noqa: F401  (registers the environments)
from softtwin.config import ConfigError
from softtwin.envs import ENV_IDS
from softtwin.plotting.drawing import has_display

PY = sys.executable
VECTOR_ID = "softtwin/GripperControl-v0"
#: Small arguments per id, so that a step is quick (SpeedSelection runs a Monte Carlo per step).
FAST = {"softtwin/SpeedSelection-v0": {"samples": 8}}
#: An action of each id that moves its fingers.
ACTIONS = {
    "softtwin/SpeedSelection-v0": 0,
    "softtwin/GripperControl-v0": np.ones(1, np.float32),
    "softtwin/Grasp-v0": np.array([1.0, 0.0], np.float32),
}


def make(env_id, **kwargs):
    return gym.make(env_id, **FAST.get(env_id, {}), **kwargs)


def test_every_id_has_an_action_here():
    assert set(ACTIONS) == set(ENV_IDS)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_every_env_accepts_render_mode_and_renders_rgb_frames(env_id):
    env = make(env_id, render_mode="rgb_array")
    assert env.render_mode == "rgb_array"
    env.reset(seed=0)
    before = env.render()
    env.step(ACTIONS[env_id])
    after = env.render()
    for frame in (before, after):
        assert isinstance(frame, np.ndarray)
        assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert not np.array_equal(before, after)  # the frame shows the step
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_modes_are_honest(env_id):
    """Every listed mode can be made (``human`` only where a window can open); an unlisted one
    is refused naming render_mode."""
    cls = type(make(env_id).unwrapped)
    listed = cls.metadata["render_modes"]
    assert "rgb_array" in listed
    assert set(listed) <= {"rgb_array", "human"}
    if "human" in listed:
        assert has_display()
    for mode in listed:
        assert cls(**FAST.get(env_id, {}), render_mode=mode).render_mode == mode
    with pytest.raises(ValueError, match="render_mode"):
        cls(**FAST.get(env_id, {}), render_mode="ascii")


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_no_render_mode_warns_and_returns_none(env_id):
    env = make(env_id).unwrapped
    env.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert env.render() is None
    assert caught


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_gymnasium_checker_with_the_render_check(env_id):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(make(env_id, render_mode="rgb_array").unwrapped, skip_render_check=False)


@pytest.mark.parametrize("env_id", ["softtwin/GripperControl-v0", "softtwin/Grasp-v0"])
@pytest.mark.parametrize("period", [0.05, 0.02, 0.25])
def test_dt_is_the_control_period_and_render_fps_its_inverse(env_id, period):
    env = make(env_id, control_period=period)
    assert env.unwrapped.dt == period
    assert env.metadata["render_fps"] == pytest.approx(1.0 / period, rel=1e-15)
    # per instance: the class keeps its own table
    assert type(env.unwrapped).metadata["render_fps"] == 20
    env.reset(seed=0)
    _, _, _, _, info = env.step(ACTIONS[env_id])
    assert info["time"] == pytest.approx(env.unwrapped.dt)


@pytest.mark.parametrize("period", [0.05, 0.1])
def test_vector_env_dt_and_render_fps(period):
    env = gym.make_vec(
        VECTOR_ID, num_envs=2, vectorization_mode="vector_entry_point", control_period=period
    )
    assert env.unwrapped.dt == period
    assert env.metadata["render_fps"] == pytest.approx(1.0 / period, rel=1e-15)
    env.close()


def test_speed_selection_dt_is_one_decision_a_second():
    env = make("softtwin/SpeedSelection-v0")
    assert env.unwrapped.dt == 1.0 and env.metadata["render_fps"] == 1.0


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_render_width_and_height(env_id):
    env = make(env_id, render_mode="rgb_array", render_width=240, render_height=160)
    env.reset(seed=0)
    assert env.render().shape == (160, 240, 3)
    env.close()


def test_vector_env_render_width_and_height():
    env = gym.make_vec(
        VECTOR_ID,
        num_envs=2,
        vectorization_mode="vector_entry_point",
        render_mode="rgb_array",
        render_width=120,
        render_height=90,
    )
    env.reset(seed=0)
    frames = env.render()
    assert [f.shape for f in frames] == [(90, 120, 3)] * 2
    env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"render_width": 0}, "render_width"),
        ({"render_width": 2.5}, "render_width"),
        ({"render_width": True}, "render_width"),
        ({"render_height": 5000}, "render_height"),
        ({"render_height": "400"}, "render_height"),
    ],
)
def test_bad_render_sizes_name_the_argument(env_id, kwargs, name):
    with pytest.raises(ConfigError, match=f"{name} = .*allowed a whole number 1..4096"):
        make(env_id, **kwargs)


def test_rendering_does_not_import_matplotlib():
    """Frames are drawn with Pillow, not through a matplotlib figure."""
    code = (
        "import sys, numpy as np, gymnasium as gym, softtwin\n"
        "e = gym.make('softtwin/GripperControl-v0', render_mode='rgb_array'); e.reset(seed=0)\n"
        "e.step(np.ones(1, np.float32)); f = e.render()\n"
        "v = gym.make_vec('softtwin/GripperControl-v0', num_envs=2, render_mode='rgb_array',\n"
        "                 vectorization_mode='vector_entry_point')\n"
        "v.reset(seed=0); g = v.render()\n"
        "s = gym.make('softtwin/SpeedSelection-v0', samples=4, render_mode='rgb_array')\n"
        "s.reset(seed=0); s.step(0); h = s.render()\n"
        "q = gym.make('softtwin/Grasp-v0', render_mode='rgb_array'); q.reset(seed=0)\n"
        "q.step(np.ones(2, np.float32)); k = q.render()\n"
        "print(f.shape, g[0].shape, h.shape, k.shape, 'matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "(400, 400, 3) (400, 400, 3) (400, 400, 3) (400, 400, 3) False"


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_module_prefix_id_imports_softtwin(env_id):
    """``gym.make("softtwin:<id>")`` works in a fresh interpreter that never imported softtwin,
    and each environment's module docstring says so."""
    code = (
        "import gymnasium as gym\n"
        f"e = gym.make('softtwin:{env_id}', **{FAST.get(env_id, {})!r})\n"
        "print(e.spec.id)\n"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == env_id
    module = sys.modules[type(make(env_id).unwrapped).__module__]
    assert f"softtwin:{env_id}" in module.__doc__


def test_vector_module_documents_the_prefix():
    from softtwin.envs import gripper_vector

    assert f"softtwin:{VECTOR_ID}" in gripper_vector.__doc__
