"""The PPO example on the physical tier (``--config pneumatic``), with a tiny budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

pytest.importorskip("stable_baselines3")

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "ppo_gripper_control.py"
TINY = (
    "--total-timesteps", "512", "--num-envs", "2", "--n-steps", "128", "--batch-size", "64",
    "--n-epochs", "2", "--eval-episodes", "3",
)  # fmt: skip


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_physical")
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore::DeprecationWarning"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--config", "pneumatic", *TINY, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return out, proc.stdout, json.loads((out / "results.json").read_text())


def test_the_example_trains_and_compares_on_the_physical_tier(results):
    out, stdout, res = results
    assert res["args"]["config"] == "pneumatic"
    side = json.loads((out / "model.softtwin.json").read_text())
    assert side["env_kwargs"] == {"action_deadband": 0.1, "config": "pneumatic"}
    for protocol in ("fresh", "aging"):
        p = res["protocols"][protocol]
        assert set(p["rows"]) == {"ppo"} | {f"constant {k / 3:.3f}pi" for k in range(1, 7)}
        assert set(p["hand_written"]) == {"best constant + bursts", "best constant + slow"}
        hw = p["hand_written"]["best constant + bursts"]
        best = p["rows"][p["best_constant"]]["mean_return"]
        assert hw["episodes"] == 3
        assert hw["minus_best_return"] == pytest.approx(hw["mean_return"] - best, abs=1e-9)
    assert "best + bursts" in stdout
