"""The issue's bar for learned control, checked at its stated budget in CI (not skipped there).

PPO trained as the example's defaults say (300k steps, about two to three minutes here) must beat
the best of the paper's six constant-speed grasp commands in mean episode return over 100
held-out seeded episodes on the paper preset: on the environment as it comes (one gripper that
ages over the episodes) and on a fresh gripper every episode. The example prints and writes
both; this runs it once, with seed 0 (docs/envs.md has seeds 0, 1 and 2).
"""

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


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    out = tmp_path_factory.mktemp("ppo_budget")
    env = {**os.environ, "MPLBACKEND": "Agg", "PYTHONWARNINGS": "ignore::DeprecationWarning"}
    proc = subprocess.run(
        [sys.executable, str(EXAMPLE), "--seed", "0", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=1800,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-4000:]
    return json.loads((out / "results.json").read_text())


def test_the_defaults_are_the_documented_budget(results):
    args = results["args"]
    assert args["total_timesteps"] == 300_000 and args["eval_episodes"] == 100
    assert args["action_mode"] == "full-speed"


@pytest.mark.parametrize("protocol", ["aging", "fresh"])
def test_ppo_beats_the_best_constant_speed(results, protocol):
    p = results["protocols"][protocol]
    rows = p["rows"]
    constants = {k: r for k, r in rows.items() if k != "ppo"}
    assert len(constants) == 6 and all(r["episodes"] == 100 for r in rows.values())
    best = max(constants, key=lambda k: constants[k]["mean_return"])
    assert p["best_constant"] == best
    assert rows["ppo"]["mean_return"] > rows[best]["mean_return"]
    assert p["ppo_beats_best_constant"] is True
    if protocol == "aging":
        # paired over the same 100 episodes, the gain on the ageing gripper is many standard
        # errors (0.63 to 0.86 +- 0.04-0.05 over seeds 0-2); on a fresh gripper it is small (0.03 to
        # 0.08 +- 0.02: the constant 2pi command is near the best one pump can do there)
        assert p["ppo_minus_best_return"] > 4 * p["ppo_minus_best_sem"] > 0
