"""The ``softtwin grasp`` command: JSON output, the table, one-line errors with exit status 2."""

from __future__ import annotations

import json

import pytest

from softtwin.cli import main

BASE = [
    "grasp",
    "--preset",
    "paper",
    "--object",
    "cylinder",
    "--radius",
    "0.03",
    "--mass",
    "0.05",
    "--speed",
    "2pi",
    "--samples",
    "30",
    "--seed",
    "0",
    "--hold",
    "0.5",
    "--quiet",
]


def test_json_has_the_success_rate_interval_and_failures(capsys):
    assert main(BASE + ["--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert 0.0 <= out["success_rate"] <= 1.0
    lo, hi = out["ci"]
    assert lo <= out["success_rate"] <= hi
    assert set(out["failures"]) == {"missed", "crushed", "ejected", "slipped"}
    assert round(out["success_rate"] * 30) + sum(out["failures"].values()) == 30
    assert out["object"]["radius"] == 0.03 and out["samples"] == 30


def test_table_and_plot(capsys, tmp_path):
    png = tmp_path / "grasp.png"
    assert main(BASE + ["--plot", str(png)]) == 0
    text = capsys.readouterr().out
    assert "success rate" in text and "95% Wilson interval" in text and "slipped" in text
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_a_box(capsys):
    args = [
        "grasp",
        "--object",
        "box",
        "--width",
        "0.05",
        "--depth",
        "0.04",
        "--mass",
        "0.05",
        "--samples",
        "4",
        "--hold",
        "0.2",
        "--json",
        "--quiet",
    ]
    assert main(args) == 0
    assert json.loads(capsys.readouterr().out)["object"]["kind"] == "box"


@pytest.mark.parametrize(
    "change,message",
    [
        (["--radius", "-0.03"], "--radius"),
        (["--mass", "-1"], "--mass"),
        (["--mu", "-0.2"], "--mu"),
        (["--radius", "0.05"], "wider than the opening"),
        (["--position", "-0.045,0.01", "--radius", "0.005"], "--position"),
        (["--position", "oops"], "--position"),
        (["--object", "sphere"], "--object"),
        (["--speed", "9"], "speed"),
        (["--samples", "0"], "samples"),
        (["--width", "0.02"], "--width"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, change, message):
    args = list(BASE)
    for flag, value in zip(change[::2], change[1::2]):
        if flag in args:
            args[args.index(flag) + 1] = value
        else:
            args += [flag, value]
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("softtwin: error:") and message in err[0]


def test_mass_is_required(capsys):
    assert main(["grasp", "--radius", "0.03"]) == 2
    assert "mass" in capsys.readouterr().err
