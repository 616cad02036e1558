"""``softtwin warmup``: what a first gym.make or reproduce needs is in the cache after it."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from softtwin.cli import main
from softtwin.cli import warmup as warmup_module


def test_warmup_runs_its_steps_and_reports_each(capsys, monkeypatch):
    ran = []
    steps = [("one", lambda: ran.append(1)), ("two", lambda: ran.append(2))]
    monkeypatch.setattr(warmup_module, "_steps", lambda: steps)
    assert main(["warmup"]) == 0
    err = capsys.readouterr().err
    assert ran == [1, 2]
    assert "one: " in err and "two: " in err and "kernels compiled and cached" in err
    assert main(["warmup", "--quiet"]) == 0
    assert capsys.readouterr().err == ""


def _cache_files(folder: Path) -> set[str]:
    return {str(p.relative_to(folder)) for p in folder.rglob("*") if p.suffix in (".nbi", ".nbc")}


@pytest.mark.slow
def test_after_warmup_a_first_env_step_and_reproduce_compile_nothing(tmp_path):
    """In an empty cache folder, warm up; then a fresh process's gym.make and step and a small
    reproduce must find every kernel cached (numba writes a file for each one it compiles)."""
    cache = tmp_path / "numba-cache"
    cache.mkdir()
    env = {**os.environ, "NUMBA_CACHE_DIR": str(cache)}
    run = [sys.executable, "-m", "softtwin", "warmup", "--quiet"]
    subprocess.run(run, env=env, check=True, timeout=1800)
    cached = _cache_files(cache)
    assert len(cached) > 20
    first_step = (
        "import gymnasium as gym, softtwin\n"
        "e = gym.make('softtwin/GripperControl-v0'); e.reset(seed=0)\n"
        "e.step(e.action_space.sample())\n"
    )
    subprocess.run([sys.executable, "-c", first_step], env=env, check=True, timeout=600)
    out = tmp_path / "out"
    reproduce = [sys.executable, "-m", "softtwin", "reproduce", "--out", str(out), "--quiet"]
    reproduce += ["--samples", "300", "--episodes", "2", "--grasps", "5", "--grasp-samples", "8"]
    subprocess.run(reproduce, env=env, check=True, timeout=600)
    assert _cache_files(cache) == cached
