"""Smoke test of the benchmark suite: ``python benchmarks/run.py --quick`` runs end to end.

No timing is asserted (the machine is shared and timings are noisy); the test checks that every
workload runs and reports what it claims: positive rates, ratios that are the quotient of the
figures they come from, baselines that computed the same trials as the twin, and effects that
were really engaged.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
RUN = ROOT / "benchmarks" / "run.py"


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "results.json"
    proc = subprocess.run(
        [sys.executable, str(RUN), "--quick", "--json", "--output", str(out)],
        capture_output=True,
        text=True,
        timeout=900,
        cwd=out.parent,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout), json.loads(out.read_text()), out.parent


def positive(x) -> bool:
    return isinstance(x, (int, float)) and math.isfinite(x) and x > 0


def test_every_workload_reports(quick):
    doc, saved, folder = quick
    assert saved == doc  # --output writes what --json prints
    assert doc["mode"] == "quick"
    assert set(doc["workloads"]) == {str(k) for k in range(1, 11)}
    m = doc["machine"]
    for key in ("cpu", "usable_cpus", "python", "numpy", "numba"):
        assert m[key]
    # the run wrote nothing but the file it was asked for
    assert sorted(p.name for p in folder.iterdir()) == ["results.json"]


def test_monte_carlo_figures_and_baselines(quick):
    doc = quick[0]
    w1 = doc["workloads"]["1"]
    fr, ivp = w1["baseline_forced_response"], w1["baseline_solve_ivp"]
    for x in (w1["finger_steps_per_s"], fr["finger_steps_per_s"], ivp["finger_steps_per_s"]):
        assert positive(x)
    assert w1["ratio_vs_forced_response"] == pytest.approx(
        w1["finger_steps_per_s"] / fr["finger_steps_per_s"]
    )
    assert w1["ratio_vs_solve_ivp"] == pytest.approx(
        w1["finger_steps_per_s"] / ivp["finger_steps_per_s"]
    )
    # the baselines integrated the same sampled trials: their final angles agree with the twin's
    # (forced_response holds the input first-order between grid points, hence the looser bound)
    assert fr["max_abs_final_angle_difference_rad"] < 2e-2
    assert ivp["max_abs_final_angle_difference_rad"] < 1e-3
    # the paper's spread at 2pi rad/s
    assert all(0.03 < s < 0.1 for s in w1["sigma_ess_rad"])
    # the exact path and RK4 ran the same trials: they agree far below the model's spread
    assert w1["integrator"] == "exact"
    assert w1["rk4"]["max_abs_final_angle_difference_from_exact_rad"] < 1e-8
    assert positive(w1["rk4"]["finger_steps_per_s"])
    w2 = doc["workloads"]["2"]
    assert positive(w2["finger_steps_per_s"])
    assert w2["mean_cycles_per_finger"] == pytest.approx(1.0)  # grasp + release: one cycle
    assert w2["fraction_fingers_on_upper_stop"] > 0
    assert w2["fraction_fingers_on_lower_stop_after_release"] > 0


def test_environment_and_scaling_workloads(quick):
    doc = quick[0]
    for wid, base in (
        ("3", "baseline_cartpole_vector_env_steps_per_s"),
        ("4", "baseline_cartpole_env_steps_per_s"),
    ):
        w = doc["workloads"][wid]
        if w["available"]:
            assert positive(w["env_steps_per_s"]) and positive(w[base])
            assert w["ratio_vs_cartpole"] == pytest.approx(w["env_steps_per_s"] / w[base])
        else:
            assert w["reason"]
    w3 = doc["workloads"]["3"]
    if w3["available"]:
        for name, busy in (("idle", 0), ("one_busy", 1), ("both_busy", 2)):
            c = w3[name]
            assert c["busy_processes"] == busy
            for who in ("softtwin", "cartpole"):
                assert positive(c[who]["env_steps_per_s"]) and c[who]["max_over_median"] >= 1.0
            assert c["ratio_vs_cartpole"] == pytest.approx(
                c["softtwin"]["env_steps_per_s"] / c["cartpole"]["env_steps_per_s"]
            )
    w9 = doc["workloads"]["9"]
    if w9["available"]:
        assert w9["timesteps"] >= 2048 and w9["env_step_calls"] >= w9["timesteps"] // 64
        assert w9["env_fraction"] == pytest.approx(w9["env_step_s"] / w9["learn_s"])
        assert 0.0 < w9["env_fraction"] < 1.0
    else:
        assert w9["reason"]
    w10 = doc["workloads"]["10"]
    assert positive(w10["finger_steps_per_s"]) if w10["available"] else w10["reason"]
    w5 = doc["workloads"]["5"]
    assert [r["samples"] for r in w5["against_samples"]] == [1_000, 10_000]
    assert all(positive(r["seconds"]) for r in w5["against_samples"] + w5["against_fingers"])
    assert w5["memory"]["peak_rss_mb"] >= w5["memory"]["rss_before_mb"] > 0
    w6 = doc["workloads"]["6"]
    assert positive(w6["import_s"])
    assert w6["numba_imported_by_import"] is False  # nothing is compiled at import
    assert w6["reproduce"]["available"], w6["reproduce"]
    w7 = doc["workloads"]["7"]
    assert [round(r["speed"], 6) for r in w7["speeds"]] == [
        round(2 * math.pi, 6),
        round(math.pi / 3, 6),
    ]
    assert all(positive(r["seconds"]) and r["success_rate"] == 1.0 for r in w7["speeds"])


def test_table_rows_match_the_figures(quick):
    doc = quick[0]
    rows = doc["table"]
    assert {r["workload"] for r in rows} == set(range(1, 11))
    for r in rows:
        assert r["met"] in (None, True, False)
        if r["met"] is not None:
            x = r["ratio"] if r["ratio"] is not None else r["measured"]
            assert r["met"] == (x >= r["target"] if r["target_op"] == ">=" else x <= r["target"])


@pytest.mark.parametrize(
    "args, message",
    [
        (["--only", "11"], "--only '11'"),
        (["--threads", "0", "--only", "6"], "--threads 0"),
        (["--output", "/nonexistent-folder/x.json"], "does not exist"),
    ],
)
def test_bad_arguments_give_one_line_and_exit_2(args, message):
    proc = subprocess.run(
        [sys.executable, str(RUN), *args], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0]
