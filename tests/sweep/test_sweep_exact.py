"""Sweep tables stay exact under bad input: duplicate points refused, values normalised when the
spec is read, a superset resume merged by point id, non-finite results and dead workers as
failed rows, foreign tables refused, and a local cluster that only its own client can use."""

from __future__ import annotations

import asyncio
import math
import os
import sys
import urllib.error
import urllib.request
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

pytest.importorskip("distributed", reason="the sweep extra is installed by `make test`")
pytest.importorskip("cryptography", reason="the local cluster's TLS needs cryptography")

from softtwin.cli import main  # noqa: E402
from softtwin.config import ConfigError  # noqa: E402
from softtwin.sweep import run_sweep  # noqa: E402
from softtwin.sweep import runner as runner_module  # noqa: E402
from softtwin.sweep.spec import MAX_POINTS, spec_from_dict  # noqa: E402


def spec(grid=None, seeds=1, samples=64, **extra):
    data = {
        "base": "paper",
        "job": "montecarlo",
        "seeds": seeds,
        "points_per_task": 1,
        "command": {"samples": samples, "speed": "2pi", "target": 1.0},
        "grid": {"fingers.0.wn": [1.6, 2.2]} if grid is None else grid,
    }
    data.update(extra)
    return spec_from_dict(data, source="spec.toml")


def one_line_error(capsys, argv) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


@pytest.mark.parametrize(
    "grid, seeds, fragment",
    [
        ({"fingers.0.wn": [1.9, 1.9, 2.0]}, 1, "grid.fingers.0.wn: value 1.9 given twice"),
        ({"fingers.0.wn": [1.9, 1.90]}, 1, "given twice"),
        ({"fingers.0.wn": [2, 2.0]}, 1, "given twice"),  # an int is read as the float field
        ({"speed": ["2pi", 6.283185307179586]}, 1, "grid.speed: value"),
        ({"fingers.0.wn": [1.9]}, [3, 3], "seeds: value 3 given twice"),
        ({"fingers.0.wn": [1.9, "1.9"]}, 1, "expected a number, not a str"),
        ({"fingers.0.wn": [1.9, True]}, 1, "expected a number, not a bool"),
        ({"fingers.0.wn": [1.9]}, True, "seeds"),
        ({"fingers.0.wn": [1.9]}, "2", "seeds"),
        ({"fingers.0.wn": [1.9, 2.0]}, MAX_POINTS, f"allowed at most {MAX_POINTS}"),
    ],
)
def test_duplicate_and_coerced_values_are_refused(grid, seeds, fragment):
    with pytest.raises(ConfigError, match="spec.toml") as info:
        spec(grid, seeds)
    assert fragment in str(info.value)


def test_values_are_normalised_when_the_spec_is_read():
    a = spec({"fingers.0.wn": [2, 1.5]}, seeds=[4])
    b = spec({"fingers.0.wn": [2.0, 1.5]}, seeds=[4])
    assert [p.point_id for p in a.points] == [p.point_id for p in b.points]
    assert all(isinstance(p.values["fingers.0.wn"], float) for p in a.points)
    c = spec({"speed": ["2pi", "pi/3"]}, command={"samples": 64})
    assert [p.values["speed"] for p in c.points] == pytest.approx([6.283185307179586, 1.0472], 1e-4)


def test_a_huge_seed_count_is_refused_before_the_list_is_made():
    with pytest.raises(ConfigError, match="points; allowed at most"):
        spec(seeds=10**12)


def test_a_superset_resume_is_merged_by_point_id(tmp_path):
    out = tmp_path / "r.parquet"
    small = run_sweep(spec({"fingers.0.wn": [1.6, 2.2]}, seeds=2), out, workers=0)
    big_spec = spec({"fingers.0.wn": [1.6, 1.9, 2.2]}, seeds=2)
    big = run_sweep(big_spec, out, workers=0)
    assert list(big["point"]) == list(range(6))
    assert list(big["point_id"]) == [p.point_id for p in big_spec.points]
    # the rows of the first run are reused as they were (same wall time), renumbered by id
    merged = big.set_index("point_id").loc[small["point_id"]]
    pd.testing.assert_series_equal(
        merged["seconds"].reset_index(drop=True), small["seconds"], check_names=False
    )
    assert list(merged["point"]) == [0, 1, 4, 5]
    assert (big["fingers.0.wn"].tolist()) == [1.6, 1.6, 1.9, 1.9, 2.2, 2.2]
    # a spec that drops a point of the table is another sweep
    with pytest.raises(ConfigError, match="different sweep"):
        run_sweep(spec({"fingers.0.wn": [1.6]}, seeds=2), out, workers=0)


def test_a_non_finite_result_is_a_failed_row(tmp_path):
    # one sample: the standard deviation of the error is NaN
    df = run_sweep(spec({"fingers.0.wn": [1.6]}, samples=1), tmp_path / "n.parquet", workers=0)
    assert df["status"].tolist() == ["failed"]
    assert df["error"][0].startswith("ValueError: non-finite result: sigma_ess_0 = nan")


def _dies_on_point_1(payload, batch, threads=None):
    """Stands in for run_task: the worker running point 1 dies each time it tries."""
    from softtwin.sweep.jobs import run_task

    if batch[0][0] == 1:
        os._exit(3)
    return run_task(payload, batch, threads)


@pytest.mark.slow
@pytest.mark.timeout(300)
def test_a_task_whose_workers_die_becomes_failed_rows(tmp_path, monkeypatch):
    import cloudpickle
    import dask

    cloudpickle.register_pickle_by_value(sys.modules[__name__])
    monkeypatch.setattr(runner_module, "run_task", _dies_on_point_1)
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        df = run_sweep(spec({"fingers.0.wn": [1.6, 1.9, 2.2]}), tmp_path / "k.parquet", workers=1)
    assert df["point"].tolist() == [0, 1, 2] and df["status"][1] == "failed"
    # a point queued on the same worker when it died may fail with it; none is lost
    failed = df[df["status"] == "failed"]
    assert failed["error"].str.startswith("KilledWorker").all()
    assert df["status"][0] == "ok" or "KilledWorker" in df["error"][0]


def _foreign(tmp_path: Path) -> list[Path]:
    table = tmp_path / "foreign.parquet"
    pd.DataFrame({"a": [1, 2], "b": [0.5, 0.1]}).to_parquet(table)
    garbage = tmp_path / "garbage.parquet"
    garbage.write_bytes(b"PAR1 not really parquet")
    return [table, garbage]


def test_foreign_tables_are_refused_in_one_line(tmp_path, capsys):
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(
        'base = "paper"\njob = "montecarlo"\n[command]\nspeed = "2pi"\nsamples = 8\n'
        '[grid]\n"fingers.0.wn" = [1.6]\n',
        encoding="utf-8",
    )
    for path in _foreign(tmp_path):
        before = path.read_bytes()
        line = one_line_error(capsys, ["sweep", str(spec_path), "--out", str(path), "-q"])
        assert line.startswith(f"softtwin: error: --out {path}: not a")
        assert path.read_bytes() == before
        png = tmp_path / "p.png"
        line = one_line_error(
            capsys, ["sweep-plot", str(path), "--x", "a", "--y", "b", "--out", str(png)]
        )
        assert f"results {path}: not a" in line and not png.exists()


def test_workers_are_bounded_by_the_cores(tmp_path, capsys):
    s = spec()
    with pytest.raises(ConfigError, match=r"workers = 1000: allowed a whole number 1\.\."):
        run_sweep(s, tmp_path / "w.parquet", workers=1000)
    spec_path = tmp_path / "s.toml"
    spec_path.write_text(
        'base = "paper"\njob = "montecarlo"\n[command]\nspeed = "2pi"\nsamples = 8\n',
        encoding="utf-8",
    )
    out = tmp_path / "w.parquet"
    line = one_line_error(
        capsys, ["sweep", str(spec_path), "--out", str(out), "--workers", "1000", "-q"]
    )
    assert f"--workers = 1000: allowed a whole number 1..{os.cpu_count()}" in line
    assert not out.exists() and not out.with_name(out.name + ".parts").exists()


def _listeners(server) -> list[tuple[str, int]]:
    return [sock.getsockname()[:2] for sock in server._sockets.values()]


def _http_listeners(dask_scheduler=None, dask_worker=None):
    node = dask_scheduler if dask_scheduler is not None else dask_worker
    return _listeners(node.http_server)


@pytest.mark.slow
def test_the_local_cluster_admits_only_its_own_client():
    from distributed import Client
    from distributed.security import Security

    with runner_module.local_cluster(1) as cluster:
        address = cluster.scheduler_address
        assert address.startswith("tls://127.0.0.1:")
        with Client(cluster) as client:
            assert client.submit(int, "41").result() + 1 == 42
            http = client.run_on_scheduler(_http_listeners)
            http += [a for v in client.run(_http_listeners).values() for a in v]
            workers = list(client.scheduler_info()["workers"])
        # no dashboard: every HTTP server Dask starts is on 127.0.0.1, not 8787, and serves
        # no routes
        assert http and all(host == "127.0.0.1" and port != 8787 for host, port in http)
        for host, port in http:
            for route in ("/status", "/info/main/workers.html", "/health", "/metrics"):
                with pytest.raises(urllib.error.HTTPError) as info:
                    urllib.request.urlopen(f"http://{host}:{port}{route}", timeout=5)
                assert info.value.code == 404
        # plain TCP, TLS without certificates, and TLS with other certificates all fail
        host, port = address.removeprefix("tls://").rsplit(":", 1)
        for addr, security in (
            (f"tcp://{host}:{port}", None),
            (address, None),
            (address, Security.temporary()),
        ):
            with pytest.raises((OSError, TypeError, ValueError)):
                Client(addr, security=security, timeout="3s")
        for w in workers:  # the workers refuse a stranger too
            assert w.startswith("tls://127.0.0.1:")
            whost, wport = w.removeprefix("tls://").rsplit(":", 1)
            for addr, security in ((f"tcp://{whost}:{wport}", None), (w, Security.temporary())):
                with pytest.raises((OSError, TypeError, ValueError)):
                    asyncio.run(_call_worker(addr, security))


async def _call_worker(address, security):
    from distributed.comm import connect

    kwargs = {} if security is None else security.get_connection_args("client")
    comm = await connect(address, timeout="3s", **kwargs)
    try:
        await comm.write({"op": "identity"})
        await comm.read()
    finally:
        await comm.close()


@settings(max_examples=40, deadline=None)
@given(
    wns=st.lists(
        st.one_of(
            st.floats(1.0, 3.0),
            st.integers(1, 3),
            st.sampled_from(["1.9", True, None, float("nan"), 1e9]),
        ),
        min_size=1,
        max_size=4,
    ),
    seeds=st.one_of(st.integers(1, 3), st.lists(st.integers(0, 5), min_size=1, max_size=3)),
)
def test_any_spec_is_refused_or_has_unique_normalised_points(wns, seeds):
    try:
        s = spec({"fingers.0.wn": wns}, seeds=seeds)
    except ConfigError as err:
        assert "\n" not in str(err) and str(err).startswith("spec.toml")
        return
    ids = [p.point_id for p in s.points]
    assert len(ids) == len(set(ids))
    assert [p.index for p in s.points] == list(range(len(ids)))
    for p in s.points:
        v = p.values["fingers.0.wn"]
        assert type(v) is float and math.isfinite(v)
