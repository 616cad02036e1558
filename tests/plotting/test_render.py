"""Drawing fingers as constant-curvature arcs, env rendering, GIF output and ``animate``."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import quad

import softtwin  # noqa: F401
from softtwin.cli import main
from softtwin.plotting.drawing import (
    PUMP_COLOURS,
    GraspDrawing,
    GripperDrawing,
    arc_points,
    finger_layout,
    write_gif,
)

PY = sys.executable


# ----------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("theta", [0.0, 1e-9, 0.3, 1.0, np.pi / 2, 2.5, 8 * np.pi / 9])
@pytest.mark.parametrize("length", [1.0, 0.07])
def test_arc_matches_integrated_tangent(theta, length):
    """Oracle: integrate the unit tangent (sin phi, -cos phi), phi = theta s / L, with quad."""
    pts = arc_points(theta, length, 81)
    s = np.linspace(0, length, 81)
    for k in (20, 57, 80):
        x = quad(lambda u: np.sin(theta * u / length), 0, s[k])[0]
        y = quad(lambda u: -np.cos(theta * u / length), 0, s[k])[0]
        np.testing.assert_allclose(pts[k], [x, y], atol=1e-10 * max(length, 1))


@pytest.mark.parametrize("theta", [0.2, 1.0, 2.0])
def test_arc_length_and_tip_tangent(theta):
    pts = arc_points(theta, 1.0, 4001)
    seg = np.diff(pts, axis=0)
    assert np.linalg.norm(seg, axis=1).sum() == pytest.approx(1.0, rel=1e-6)
    tip = seg[-1] / np.linalg.norm(seg[-1])
    turned = np.arctan2(tip[0], -tip[1])  # angle from the straight (-y) direction
    assert turned == pytest.approx(theta, abs=1e-3)


def test_semicircle_and_straight_finger():
    np.testing.assert_allclose(arc_points(np.pi, 1.0, 5)[-1], [2 / np.pi, 0.0], atol=1e-12)
    np.testing.assert_allclose(arc_points(0.0, 1.0, 5)[:, 0], 0.0)


def test_two_fingers_face_each_other_more_stand_in_a_row_without_crossing():
    x, d = finger_layout(2)
    assert x.tolist() == [-0.5, 0.5] and d.tolist() == [1.0, -1.0]
    assert finger_layout(1)[0].tolist() == [0.0]
    x, d = finger_layout(4)
    assert np.all(d == 1.0) and np.allclose(np.diff(x), 0.75)
    # the widest a finger of length 1 gets (at any angle up to pi) is less than the spacing
    widest = max(arc_points(t, 1.0, 201)[:, 0].max() for t in np.linspace(0, np.pi, 50))
    assert widest < 0.75


# ---------------------------------------------------------------------------- drawing
def test_drawing_gives_rgb_frames_that_follow_the_angles():
    d = GripperDrawing(2, [0, 0], [2.79, 2.79], [150.0], width=200, height=200)
    a = d.draw([0.0, 0.0], [1.0, 1.0], [0.0], 0.0)
    b = d.draw([1.0, 1.0], [1.0, 1.0], [80.0], 1.0)
    c = d.draw([0.0, 0.0], [1.0, 1.0], [0.0], 0.0)
    assert a.shape == (200, 200, 3) and a.dtype == np.uint8
    assert not np.array_equal(a, b)
    assert np.array_equal(a, c)  # the figure is reused without leftovers
    d.close()
    d.close()


def test_drawing_size_dtype_and_every_finger_shows_its_angle():
    d = GripperDrawing(3, [0, 0, 1], 2.79, [150.0, 150.0], width=300, height=200)
    base = d.draw([0.2, 0.2, 0.2])
    assert base.shape == (200, 300, 3) and base.dtype == np.uint8
    for i in range(3):
        theta = [0.2, 0.2, 0.2]
        theta[i] = 1.5
        assert not np.array_equal(d.draw(theta), base)
    # the fingers in their pumps' colours (matplotlib's C0 and C1), as the figures draw them
    pixels = {tuple(px) for px in base.reshape(-1, 3)}
    assert PUMP_COLOURS[0] in pixels and PUMP_COLOURS[1] in pixels


def test_pressure_bars_fill_with_the_pressure():
    d = GripperDrawing(2, [0, 0], 2.79, [100.0], width=200, height=200)
    blue = np.array(PUMP_COLOURS[0])
    below = slice(180, 200)  # the bars along the bottom edge, below the fingers

    def filled(p):
        return int(np.all(d.draw([0.0, 0.0], pressure=[p])[below] == blue, axis=2).sum())

    # full at max_pressure, and no fuller above it
    assert filled(0.0) == 0 < filled(30.0) < filled(90.0) < filled(100.0) == filled(500.0)


@pytest.mark.parametrize("kwargs", [{"width": 0}, {"height": 2.5}, {"width": True}])
def test_drawing_refuses_bad_sizes(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=f"{name} = "):
        GripperDrawing(2, [0, 0], 2.79, [150.0], **kwargs)


def test_grasp_drawing_follows_fingers_and_object():
    from softtwin.config import load_config
    from softtwin.contact.objects import make_object
    from softtwin.contact.params import contact_arrays

    cfg = load_config("paper")
    obj = make_object(dict(kind="cylinder", radius=0.03, mass=0.05))
    layout = contact_arrays(cfg, obj, 9.81, 0.5).layout
    d = GraspDrawing(layout, obj, cfg.contact.palm_y, width=320, height=240, title="paper")
    xy = [*contact_arrays(cfg, obj, 9.81, 0.5).start, 0.0, 0.0]
    a = d.draw([0.2, 0.2], xy, [0.0, 0.0], 0.0)
    assert a.shape == (240, 320, 3) and a.dtype == np.uint8
    assert not np.array_equal(d.draw([1.0, 0.2], xy, [0.0, 0.0], 0.0), a)
    moved = [xy[0] + 0.01, *xy[1:]]
    assert not np.array_equal(d.draw([0.2, 0.2], moved, [0.0, 0.0], 0.0), a)
    assert np.array_equal(d.draw([0.2, 0.2], xy, [0.0, 0.0], 0.0), a)


def test_env_rgb_array_render_and_no_mode_warns():
    env = gym.make("softtwin/GripperControl-v0", render_mode="rgb_array")
    env.reset(seed=0)
    f0 = env.render()
    for _ in range(20):
        env.step(np.ones(1, np.float32))
    f1 = env.render()
    assert f0.shape == f1.shape and f0.shape[2] == 3 and not np.array_equal(f0, f1)
    env.close()
    plain = gym.make("softtwin/GripperControl-v0").unwrapped
    plain.reset(seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert plain.render() is None
    assert caught


def test_stepping_without_rendering_does_not_import_matplotlib():
    code = (
        "import sys, numpy as np, gymnasium as gym, softtwin\n"
        "e = gym.make('softtwin/GripperControl-v0'); e.reset(seed=0)\n"
        "e.step(np.ones(1, np.float32))\n"
        "v = gym.make_vec('softtwin/GripperControl-v0', num_envs=2,\n"
        "                 vectorization_mode='vector_entry_point')\n"
        "v.reset(seed=0); v.step(np.ones((2, 1), np.float32))\n"
        "print('matplotlib' in sys.modules)\n"
    )
    out = subprocess.run([PY, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


# --------------------------------------------------------------------------------- GIF
def test_write_gif_is_atomic_and_readable(tmp_path):
    from PIL import Image

    frames = [np.full((32, 48, 3), v, np.uint8) for v in (0, 120, 255)]
    out = write_gif(tmp_path / "x.gif", frames, fps=10)
    with Image.open(out) as im:
        assert im.n_frames == 3 and im.size == (48, 32)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.gif"]
    with pytest.raises(ValueError, match="no frames"):
        write_gif(tmp_path / "y.gif", [], fps=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.gif"]

    def broken():
        yield frames[0]
        raise RuntimeError("boom")

    before = out.read_bytes()
    with pytest.raises(RuntimeError):
        write_gif(out, broken(), fps=10)
    assert out.read_bytes() == before  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.gif"]


# ----------------------------------------------------------------------------- animate
def test_animate_grasp_writes_a_gif(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "grasp.gif"
    rc = main(
        [
            "animate",
            "--preset",
            "paper",
            "--speed",
            "2pi",
            "--duration",
            "2",
            "--fps",
            "10",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    with Image.open(out) as im:
        assert im.n_frames == 21  # 0 .. 2 s every 0.1 s
    assert "grasp at 6.2832 rad/s" in capsys.readouterr().out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grasp.gif"]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--out", "{tmp}/a.png"], "must end in .gif"),
        (["--out", "{tmp}/missing/a.gif"], "does not exist"),
        (["--out", "{tmp}/a.gif", "--speed", "9"], "max_speed"),
        (["--out", "{tmp}/a.gif", "--fps", "0"], "fps"),
        (["--out", "{tmp}/a.gif", "--policy", "{tmp}/none.zip"], "no such file"),
        (["--out", "{tmp}/a.gif", "--policy", "{tmp}/none.zip", "--speed", "2pi"], "--speed"),
        (["--out", "{tmp}/a.gif", "--policy", "{tmp}/fake.zip"], "not a Stable-Baselines3"),
    ],
)
def test_animate_bad_input_is_one_line_exit_2(tmp_path, capsys, args, message):
    (tmp_path / "fake.zip").write_bytes(b"not a zip")
    rc = main(["animate"] + [a.format(tmp=tmp_path) for a in args])
    err = capsys.readouterr().err
    assert rc == 2
    assert message in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a.gif").exists()


@pytest.mark.parametrize("use_sde", [False, True])
def test_animate_a_ppo_policy_file(tmp_path, capsys, use_sde):
    pytest.importorskip("stable_baselines3")  # the [rl] extra; CI installs it
    import json

    from stable_baselines3 import PPO

    kwargs = {"action_deadband": 0.05}
    env = gym.make("softtwin/GripperControl-v0", **kwargs)
    model = PPO(
        "MlpPolicy",
        env,
        n_steps=64,
        batch_size=32,
        n_epochs=1,
        seed=0,
        device="cpu",
        use_sde=use_sde,
        policy_kwargs={"net_arch": [8, 8]},
    )
    model.learn(64)
    path = tmp_path / "policy.zip"
    model.save(path)
    side = {
        "env_kwargs": kwargs,
        "obs_norm": {"mean": [0.0] * 7, "var": [1.0] * 7, "epsilon": 0.0, "clip": 1e9},
    }
    (tmp_path / "policy.softtwin.json").write_text(json.dumps(side))
    out = tmp_path / "ep.gif"
    rc = main(["animate", "--policy", str(path), "--duration", "1", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    from PIL import Image

    with Image.open(out) as im:
        assert im.n_frames == 21
    # the same actions as the policy itself gives
    from softtwin.policies import PolicyRunner

    runner = PolicyRunner(path, env.observation_space, env.action_space, side["obs_norm"])
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        expected = model.predict(obs, deterministic=True)[0]  # identity normalisation
        np.testing.assert_allclose(runner(obs), expected, atol=1e-6)
        obs, *_ = env.step(np.ones(1, np.float32))


def test_animate_runs_as_a_console_command(tmp_path):
    exe = Path(PY).with_name("softtwin")
    assert exe.exists(), "the softtwin console script is installed with the package"
    out = tmp_path / "g.gif"
    proc = subprocess.run(
        [str(exe), "animate", "--duration", "1", "--out", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=300,
        env={**os.environ, "MPLBACKEND": "Agg"},
    )
    assert proc.returncode == 0, proc.stderr
    assert out.stat().st_size > 0 and proc.stdout == ""
