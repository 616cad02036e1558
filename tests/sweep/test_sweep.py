"""Sweeps: the same table in-process, on a local cluster and on a real scheduler; resuming;
failures recorded; bad specs refused before any work."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

pytest.importorskip("distributed", reason="the sweep extra is installed by `make test`")

from softtwin.cli import main  # noqa: E402
from softtwin.config import ConfigError  # noqa: E402
from softtwin.sweep import load_spec, run_sweep  # noqa: E402
from softtwin.sweep.spec import spec_from_dict  # noqa: E402
from softtwin.sweep.store import ResultStore  # noqa: E402

BIN = Path(sys.executable).parent

SPEC = """
base = "paper"
job = "montecarlo"
seeds = 2
points_per_task = {per_task}
[command]
samples = {samples}
target = 1.0
[grid]
"fingers.0.wn" = {wns}
speed = ["pi/3", "2pi"]
"""


def write_spec(folder: Path, per_task=2, samples=200, wns="[1.6, 2.2]", name="spec.toml") -> Path:
    path = folder / name
    path.write_text(SPEC.format(per_task=per_task, samples=samples, wns=wns), encoding="utf-8")
    return path


def table(path: Path) -> pd.DataFrame:
    return pd.read_parquet(path).drop(columns="seconds")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ref")
    spec = load_spec(write_spec(folder))
    return run_sweep(spec, folder / "ref.parquet", workers=0).drop(columns="seconds")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture()
def dask_cluster():
    """A real scheduler and two workers, separate processes on 127.0.0.1, stopped afterwards."""
    port = free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, NUMBA_NUM_THREADS="1")
    procs = [
        subprocess.Popen(
            [
                str(BIN / "dask"),
                "scheduler",
                "--host",
                "127.0.0.1",
                "--port",
                str(port),
                "--no-dashboard",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    ]
    for _ in range(2):
        procs.append(
            subprocess.Popen(
                [
                    str(BIN / "dask"),
                    "worker",
                    address,
                    "--host",
                    "127.0.0.1",
                    "--nthreads",
                    "1",
                    "--no-dashboard",
                    "--no-nanny",
                ],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    from distributed import Client

    with Client(address, timeout="60s") as client:
        client.wait_for_workers(2, timeout=120)
    try:
        yield address, procs
    finally:
        for p in procs:
            if p.poll() is None:
                p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def test_local_cluster_gives_the_same_rows(tmp_path, reference):
    spec = load_spec(write_spec(tmp_path))
    df = run_sweep(spec, tmp_path / "local.parquet", workers=2).drop(columns="seconds")
    pd.testing.assert_frame_equal(df, reference)
    assert len(df) == 8 and (df["status"] == "ok").all()
    assert not (tmp_path / "local.parquet.parts").exists()


def test_real_scheduler_and_a_killed_worker(tmp_path, reference, dask_cluster):
    address, procs = dask_cluster
    spec = load_spec(write_spec(tmp_path))
    df = run_sweep(spec, tmp_path / "remote.parquet", scheduler=address).drop(columns="seconds")
    pd.testing.assert_frame_equal(df, reference)
    # now a longer sweep, one task per point, and one worker killed while it runs
    long_spec = write_spec(
        tmp_path, per_task=1, samples=1500, wns="[1.5, 1.8, 2.1]", name="long.toml"
    )
    out = tmp_path / "killed.parquet"
    sweep = subprocess.Popen(
        [
            str(BIN / "softtwin"),
            "sweep",
            str(long_spec),
            "--out",
            str(out),
            "--scheduler",
            address,
            "--quiet",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    parts = out.with_name(out.name + ".parts")
    deadline = time.time() + 240
    while time.time() < deadline and not list(parts.glob("part-*.parquet")):
        time.sleep(0.05)
    assert parts.exists(), "the sweep wrote nothing in time"
    procs[1].send_signal(signal.SIGKILL)
    stdout, stderr = sweep.communicate(timeout=600)
    assert sweep.returncode == 0, stderr
    got = table(out)
    assert len(got) == 12 and got["point_id"].is_unique and (got["status"] == "ok").all()
    expected = run_sweep(load_spec(long_spec), tmp_path / "long_ref.parquet", workers=0)
    pd.testing.assert_frame_equal(got, expected.drop(columns="seconds"))


def test_interrupted_sweep_resumes_without_duplicates(tmp_path):
    spec_path = write_spec(tmp_path, per_task=1, samples=1500, wns="[1.5, 1.8, 2.1]")
    out = tmp_path / "resume.parquet"
    parts = out.with_name(out.name + ".parts")
    cmd = [
        str(BIN / "softtwin"),
        "sweep",
        str(spec_path),
        "--out",
        str(out),
        "--workers",
        "0",
        "--quiet",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 240
    while time.time() < deadline and len(list(parts.glob("part-*.parquet"))) < 3:
        time.sleep(0.02)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert not out.exists()
    n_before = len(list(parts.glob("part-*.parquet")))
    assert 3 <= n_before < 12
    rerun = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stderr
    got = table(out)
    assert len(got) == 12 and got["point_id"].is_unique
    assert list(got["point"]) == list(range(12))
    assert not parts.exists()
    # a third run finds everything done and changes nothing
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0
    pd.testing.assert_frame_equal(table(out), got)


def test_a_failing_point_is_recorded_and_the_rest_complete(tmp_path):
    path = tmp_path / "fail.toml"
    path.write_text(
        'base = "paper"\njob = "montecarlo"\n[command]\nspeed = "2pi"\nsamples = 50\n'
        "[grid]\ntarget = [0.5, 1.9, 1.0]\n",
        encoding="utf-8",
    )
    df = run_sweep(load_spec(path), tmp_path / "f.parquet", workers=0)
    assert list(df["status"]) == ["ok", "failed", "ok"]
    assert "reachable targets" in df.loc[1, "error"]
    assert df.loc[0, "sigma_ess_0"] > 0 and pd.isna(df.loc[1, "sigma_ess_0"])


@pytest.mark.parametrize(
    "body,fragment",
    [
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\n[grid]\n"fingers.0.wnn" = [1.0]\n',
            "fingers.0.wnn: unknown config field",
        ),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\n[grid]\n"fingers.0.wn" = []\n',
            "grid.fingers.0.wn: empty list",
        ),
        ('job = "dance"\n', "job = 'dance'"),
        ('job = "montecarlo"\n[grid]\n"fingers.9.wn" = [1.0]\n', "fingers.9: index"),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\n[grid]\nepisodes = [3]\n',
            "'episodes' is not a field of job 'montecarlo'",
        ),
        ('job = "montecarlo"\ncolour = 1\n', "colour: unknown key"),
        (
            'job = "montecarlo"\nseeds = 0\n[command]\nspeed = 1.0\n',
            "seeds = 0: allowed a whole number >= 1",
        ),
        (
            'job = "montecarlo"\nseeds = [2, -1]\n[command]\nspeed = 1.0\n',
            "seeds[1] = -1: allowed a whole number >= 0",
        ),
        ('job = "montecarlo"\n[command]\nspeed = true\n', "command.speed True: not a number"),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\nsamples = 0\n',
            "command.samples: samples = 0: allowed a whole number >= 1",
        ),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\ntarget = "high"\n',
            "command.target: target = 'high': allowed a finite number",
        ),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\n[random]\ndraws = 2\nseed = -1\n'
            '"fingers.0.wn" = [1.5, 2.0]\n',
            "random.seed = -1: allowed a whole number >= 0",
        ),
        (
            'job = "montecarlo"\n[command]\nspeed = 1.0\n[random]\ndraws = 2\nmethod = "halton"\n'
            '"fingers.0.wn" = [1.5, 2.0]\n',
            "random.method = 'halton': allowed 'uniform', 'lhs', 'sobol'",
        ),
    ],
)
def test_bad_specs_are_refused_before_work(tmp_path, capsys, body, fragment):
    path = tmp_path / "bad.toml"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(ConfigError, match=re.escape(fragment)):
        load_spec(path)
    code = main(["sweep", str(path), "--out", str(tmp_path / "x.parquet")])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1
    assert list(tmp_path.iterdir()) == [path]  # nothing was written


TINY = 'base = "paper"\njob = "montecarlo"\n[command]\nspeed = "2pi"\nsamples = 20\n'


def test_library_errors_name_the_parameter_and_write_nothing(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY, encoding="utf-8")
    spec = load_spec(path)
    with pytest.raises(ConfigError, match=r"^workers = -1: allowed a whole number >= 0$"):
        run_sweep(spec, tmp_path / "r.parquet", workers=-1)
    with pytest.raises(ConfigError, match=r"^workers = 1\.5: allowed a whole number >= 0$"):
        run_sweep(spec, tmp_path / "r.parquet", workers=1.5)
    with pytest.raises(ConfigError, match=r"^out \S+r\.csv: must end in \.parquet$"):
        run_sweep(spec, tmp_path / "r.csv", workers=0)
    with pytest.raises(ConfigError, match=r"^out \S+: folder \S+nope does not exist$"):
        ResultStore(tmp_path / "nope" / "r.parquet")
    (tmp_path / "d.parquet").mkdir()
    with pytest.raises(ConfigError, match=r"^out \S+d\.parquet: is a folder"):
        ResultStore(tmp_path / "d.parquet")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.parquet", "tiny.toml"]
    code = main(["sweep", str(path), "--out", str(tmp_path / "r.parquet"), "--workers", "-1"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "workers" in err


def test_an_output_of_a_different_sweep_is_refused(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY, encoding="utf-8")
    out = tmp_path / "r.parquet"
    assert list(run_sweep(load_spec(path), out, workers=0)["status"]) == ["ok"]
    path.write_text(TINY.replace("samples = 20", "samples = 21"), encoding="utf-8")
    with pytest.raises(ConfigError, match=r"^out \S+r\.parquet: holds 1 rows of a different"):
        run_sweep(load_spec(path), out, workers=0)


def test_output_in_a_missing_folder_is_refused(tmp_path, capsys):
    spec = write_spec(tmp_path)
    code = main(["sweep", str(spec), "--out", str(tmp_path / "nope" / "r.parquet")])
    assert code == 2 and "does not exist" in capsys.readouterr().err


def test_sweep_plot(tmp_path, reference):
    out = tmp_path / "r.parquet"
    reference.assign(seconds=0.0).to_parquet(out)
    png = tmp_path / "p.png"
    assert (
        main(
            ["sweep-plot", str(out), "--x", "fingers.0.wn", "--y", "sigma_ess_0", "--out", str(png)]
        )
        == 0
    )
    assert png.read_bytes()[:4] == b"\x89PNG"
    heat = tmp_path / "h.png"
    assert (
        main(
            [
                "sweep-plot",
                str(out),
                "--x",
                "speed",
                "--x2",
                "fingers.0.wn",
                "--y",
                "spread_median_deg",
                "--out",
                str(heat),
            ]
        )
        == 0
    )
    assert heat.exists()


GRASP_SPEC = """
base = "paper"
job = "grasp"
seeds = [4]
[command]
object = "cylinder"
radius = 0.03
mass = 0.065
mu = 0.5
samples = 24
[grid]
"fingers.0.wn" = [1.6, 2.2]
speed = ["pi/3", "2pi"]
"""


def test_grasp_sweep_rows_are_grasp_predictions(tmp_path):
    import numpy as np

    import softtwin as st

    path = tmp_path / "grasp.toml"
    path.write_text(GRASP_SPEC, encoding="utf-8")
    df = run_sweep(load_spec(path), tmp_path / "g.parquet", workers=0)
    assert list(df["status"]) == ["ok"] * 4
    base = st.load_config("paper")
    for _, row in df.iterrows():
        cfg = base.with_updates({"fingers.0.wn": row["fingers.0.wn"]})
        obj = st.Cylinder(radius=0.03, mass=0.065, mu=0.5)
        res = st.grasp_success(cfg, obj=obj, speed=row["speed"], samples=24, seed=4)
        assert row["success_rate"] == res.success_rate
        assert (row["ci_low"], row["ci_high"]) == res.ci
        assert row["failed_slipped"] == res.failures["slipped"]
        assert row["samples"] == 24
    # the varied stiffness changes the prediction: same speed, same seed, different success
    assert np.isfinite(df["force_max_median"]).all()
    assert df.groupby("speed")["force_max_median"].nunique().eq(2).all()


@pytest.mark.parametrize(
    "change,fragment",
    [
        ("mass = 0.065\n", "object.mass"),  # removed: the object needs a mass
        ("radius = 0.03\n", "object.radius"),  # removed
        ("mass = 0.065\n", None),
    ],
)
def test_bad_grasp_specs_are_refused_before_work(tmp_path, change, fragment):
    body = (
        GRASP_SPEC.replace(change, "")
        if fragment
        else GRASP_SPEC.replace("radius = 0.03", "radius = 0.045")
    )  # wider than the opening
    path = tmp_path / "bad.toml"
    path.write_text(body, encoding="utf-8")
    with pytest.raises(ConfigError, match=fragment or "wider than the opening"):
        load_spec(path)


RANGES = {"fingers.0.wn": [1.5, 2.3], "fingers.1.zeta_load": [0.6, 0.8], "fingers.1.wn": [1.6, 2.0]}


def random_spec(method=None, draws=16, seed=3):
    section = {"draws": draws, "seed": seed, **RANGES}
    if method is not None:
        section["method"] = method
    data = {"job": "montecarlo", "command": {"samples": 10, "speed": 2.0}, "random": section}
    return spec_from_dict(data)


def draw_matrix(spec) -> np.ndarray:
    return np.array([[p.values[k] for k in RANGES] for p in spec.points])


def strata(spec) -> np.ndarray:
    """The stratum, 0 .. n-1, of every draw in each dimension, (draws, dims)."""
    lo = np.array([b[0] for b in RANGES.values()])
    hi = np.array([b[1] for b in RANGES.values()])
    n = len(spec.points)
    return np.floor((draw_matrix(spec) - lo) / (hi - lo) * n).astype(int)


def test_uniform_is_the_default_and_numpy_s_draws():
    spec = random_spec(None, draws=5, seed=7)
    assert draw_matrix(spec).tolist() == draw_matrix(random_spec("uniform", 5, 7)).tolist()
    rng = np.random.default_rng(np.random.SeedSequence(7))
    expected = [[rng.uniform(lo, hi) for lo, hi in RANGES.values()] for _ in range(5)]
    assert draw_matrix(spec).tolist() == expected


@pytest.mark.parametrize("method", ["lhs", "sobol"])
@pytest.mark.parametrize("draws", [8, 16, 64])
def test_lhs_and_sobol_put_one_draw_in_each_stratum(method, draws):
    """Latin hypercube by construction, scrambled Sobol' at a power of 2 draws (a (0, m, 1)-net
    in every dimension): each of the n equal strata of every range holds exactly one draw."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a power of 2 gives Sobol' no reason to warn
        spec = random_spec(method, draws)
    for d in range(len(RANGES)):
        assert sorted(strata(spec)[:, d]) == list(range(draws))
    # uniform draws at the same count do not (a check that the test can fail)
    if draws == 64:
        assert any(
            sorted(strata(random_spec("uniform", draws))[:, d]) != list(range(draws))
            for d in range(len(RANGES))
        )


def test_sobol_warns_when_the_draws_are_not_a_power_of_2():
    with pytest.warns(UserWarning, match=r"random\.draws = 10: .*power of 2.*16"):
        spec = random_spec("sobol", draws=10)
    assert len(spec.points) == 10


@pytest.mark.parametrize("method", ["uniform", "lhs", "sobol"])
def test_the_same_spec_gives_the_same_points(tmp_path, method):
    body = (
        f'base = "paper"\njob = "montecarlo"\n[command]\nsamples = 10\nspeed = "pi"\n'
        f'[random]\ndraws = 8\nseed = 5\nmethod = "{method}"\n'
        f'"fingers.0.wn" = [1.5, 2.3]\n"fingers.1.G" = [0.01, 0.02]\n'
    )
    path = tmp_path / "spec.toml"
    path.write_text(body, encoding="utf-8")
    first, second = load_spec(path), load_spec(path)
    assert first.points == second.points
    assert first.varied == ("fingers.0.wn", "fingers.1.G")
    path.write_text(body.replace("seed = 5", "seed = 6"), encoding="utf-8")
    assert load_spec(path).points != first.points
    values = np.array([[p.values["fingers.0.wn"], p.values["fingers.1.G"]] for p in first.points])
    assert np.all((values >= [1.5, 0.01]) & (values <= [2.3, 0.02]))
