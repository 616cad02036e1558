"""Output paths on the command line: the installed ``softtwin`` script refuses a bad one before
any work, in one line that names the flag the user typed, with exit status 2; library messages
that name a parameter reach the user under its flag."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import typer

from softtwin.cli.common import FLAGS, flag_message, user_errors
from softtwin.config import ConfigError

EXE = Path(sys.executable).with_name("softtwin")

SPEC = 'base = "paper"\njob = "montecarlo"\n[command]\nspeed = "2pi"\nsamples = 8\n'


@pytest.mark.parametrize(
    "args, flag, message",
    [
        (["simulate", "--plot", "{tmp}/missing/run.png"], "--plot", "does not exist"),
        (
            ["grasp", "--radius", "0.03", "--mass", "0.05", "--plot", "{tmp}/a.gif"],
            "--plot",
            "must end in .png",
        ),
        (["train-q", "--out", "{tmp}/q.txt"], "--out", "must end in .npz or .json"),
        (["reproduce", "--out", "{tmp}/taken"], "--out", "is an existing file"),
        (["animate", "--out", "{tmp}/missing/a.gif"], "--out", "does not exist"),
        (["sweep", "{tmp}/spec.toml", "--out", "{tmp}/r.csv"], "--out", "must end in .parquet"),
        (
            ["sweep-plot", "{tmp}/taken", "--x", "speed", "--y", "s", "--out", "{tmp}/folder"],
            "--out",
            "must end in .png",
        ),
        (["identify", "{tmp}/log.csv", "--out", "{tmp}/folder.toml"], "--out", "is a folder"),
        (
            ["identify", "{tmp}/log.csv", "--out", "{tmp}/f.toml", "--report", "{tmp}/taken"],
            "--report",
            "is an existing file",
        ),
    ],
)
def test_a_bad_output_path_is_one_line_naming_the_flag_and_exit_2(tmp_path, args, flag, message):
    (tmp_path / "taken").write_text("keep")
    (tmp_path / "folder").mkdir()
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "spec.toml").write_text(SPEC)
    before = sorted(tmp_path.iterdir())
    done = subprocess.run(
        [str(EXE), *(a.format(tmp=tmp_path) for a in args)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 2, done.stderr
    lines = done.stderr.splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr
    assert lines[0].startswith(f"softtwin: error: {flag} {tmp_path}")
    assert message in lines[0]
    assert sorted(tmp_path.iterdir()) == before  # nothing written
    assert (tmp_path / "taken").read_text() == "keep"


@pytest.mark.parametrize(
    "text, shown",
    [
        ("out r.csv: must end in .parquet", "--out r.csv: must end in .parquet"),
        ("samples = 0: allowed a whole number >= 2", "--samples = 0: allowed a whole number >= 2"),
        ("workers -1: allowed >= 0\nmore detail", "--workers -1: allowed >= 0"),
        (
            "speed = 9 rad/s: allowed 0 < speed <= 6.28",
            "speed = 9 rad/s: allowed 0 < speed <= 6.28",
        ),
        ("target: give one angle or one per finger", "--target: give one angle or one per finger"),
        ("target = 5 rad (finger 0): allowed", "--target = 5 rad (finger 0): allowed"),
        ("duration = -1.0: allowed > 0 s", "--duration = -1.0: allowed > 0 s"),
        ("outline: no", "outline: no"),
        ("targets: no", "targets: no"),
        ("config 'x': not a preset", "config 'x': not a preset"),
        ("out", "out"),
        ("", ""),
    ],
)
def test_flag_message_writes_a_leading_parameter_as_its_flag(text, shown):
    assert flag_message(text) == shown


def test_every_mapped_flag_is_the_parameter_name_as_a_flag():
    assert all(flag == f"--{name}" for name, flag in FLAGS.items())


def test_user_errors_prints_the_flag_and_exits_2(capsys):
    with pytest.raises(typer.Exit) as done, user_errors():
        raise ConfigError("out /x/r.parquet: folder /x does not exist")
    assert done.value.exit_code == 2
    assert (
        capsys.readouterr().err == "softtwin: error: --out /x/r.parquet: folder /x does not exist\n"
    )
    with pytest.raises(typer.Exit), user_errors():
        raise OSError()
    assert capsys.readouterr().err == "softtwin: error: OSError\n"
