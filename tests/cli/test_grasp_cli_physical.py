"""``softtwin grasp`` on the physical tier: the pneumatic preset's grasps and its CSV."""

from __future__ import annotations

import csv
import json

import numpy as np

from softtwin.cli import main
from softtwin.model.uncertainty import standard_draws

ARGS = [
    "grasp", "--preset", "pneumatic", "--radius", "0.03", "--mass", "0.03", "--crush-force",
    "2.5", "--speed", "2pi", "--samples", "6", "--seed", "4", "--hold", "0.5", "--quiet",
]  # fmt: skip


def test_a_fragile_object_survives_the_fast_physical_grasp(capsys):
    assert main(ARGS + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["config"] == "pneumatic" and out["success_rate"] == 1.0
    assert out["failures"]["crushed"] == 0 and 0.5 < out["force_max_median"] < 1.5


def test_csv_writes_the_physical_tiers_draws(capsys, tmp_path):
    path = tmp_path / "samples.csv"
    assert main(ARGS + ["--csv", str(path)]) == 0
    lines = [row for row in path.read_text().splitlines() if not row.startswith("#")]
    rows = list(csv.DictReader(lines))
    assert len(rows) == 6 and "zeta_load_0" not in rows[0]
    xi = standard_draws(4, 0, 6, 2)
    got = np.array([[float(r[f"xi_stiffness_{i}"]) for i in range(2)] for r in rows])
    np.testing.assert_allclose(got, xi[..., 0])
    assert {r["outcome"] for r in rows} == {"success"}
