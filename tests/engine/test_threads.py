"""The engine's one thread policy (engine/threads.py): serial, parallel region or pool."""

from __future__ import annotations

import ast
import threading
from pathlib import Path

import numpy as np
import pytest

import softtwin
from softtwin.engine import threads


@pytest.fixture
def two_threads():
    before = threads.get_num_threads()
    policy = threads.get_load_policy()
    threads.set_num_threads(2)
    threads.set_load_policy("static")  # the split must not depend on the test machine's load
    yield
    threads.set_num_threads(before)
    threads.set_load_policy(policy)


def _fake_load(monkeypatch, running: int, own: int, cpus: int = 2):
    monkeypatch.setattr(threads, "_running_tasks", lambda: running)
    monkeypatch.setattr(threads, "_own_running_threads", lambda: own)
    monkeypatch.setattr(threads, "_cpus", lambda: cpus)
    threads.set_load_policy("adaptive")  # also forgets the last probe


def test_a_call_goes_serial_while_other_work_holds_the_cores(two_threads, monkeypatch):
    n = 8 * threads.BLOCK
    _fake_load(monkeypatch, running=2, own=1)  # one CPU-bound process beside the caller
    assert threads.cores_busy()
    calls = []
    out = threads.run_blocks(n, 10, lambda lo, hi: calls.append((lo, hi)) or hi - lo)
    assert calls == [(0, 8)] and out == [8]
    region = lambda b: pytest.fail("a region ran on busy cores")  # noqa: E731
    assert threads.run_blocks(n, 10, lambda lo, hi: hi - lo, region=region) == [8]


def test_the_own_threads_do_not_count_as_other_work(two_threads, monkeypatch):
    _fake_load(monkeypatch, running=3, own=3)  # only this process's threads run
    assert not threads.cores_busy()
    _fake_load(monkeypatch, running=3, own=2, cpus=4)  # one other task, two cores left
    assert not threads.cores_busy()
    _fake_load(monkeypatch, running=4, own=1, cpus=4)  # three others on four cores
    assert threads.cores_busy()
    _fake_load(monkeypatch, running=None, own=1)  # no /proc: the size alone decides
    assert not threads.cores_busy()


def test_the_static_policy_ignores_the_load(two_threads, monkeypatch):
    _fake_load(monkeypatch, running=5, own=1)
    threads.set_load_policy("static")
    assert not threads.cores_busy()
    assert threads.run_blocks(8 * threads.BLOCK, 10, lambda lo, hi: hi - lo) == [4, 4]
    with pytest.raises(ValueError, match="policy = 'sometimes'"):
        threads.set_load_policy("sometimes")


def test_the_probe_reads_this_machine():
    running = threads._running_tasks()
    if running is None:
        pytest.skip("no /proc/loadavg")
    assert running >= 1 and threads._own_running_threads() >= 1


def test_small_calls_run_serially_and_large_ones_split(two_threads):
    calls = []
    out = threads.run_blocks(100, 1, lambda lo, hi: calls.append((lo, hi)) or hi - lo)
    assert calls == [(0, 1)] and out == [1]
    calls.clear()
    n = 8 * threads.BLOCK
    out = threads.run_blocks(n, 10, lambda lo, hi: calls.append((lo, hi)) or hi - lo)
    assert sorted(calls) == [(0, 4), (4, 8)] and out == [4, 4]


def test_a_region_runs_every_slice_in_one_call_when_allowed(two_threads, monkeypatch):
    seen = []
    job = lambda lo, hi: pytest.fail("the pool ran although a region was allowed")  # noqa: E731
    out = threads.run_blocks(8 * threads.BLOCK, 10, job, region=lambda b: seen.append(b) or 7)
    assert out == [7] and [list(b) for b in seen] == [[0, 4, 8]]
    assert seen[0].dtype == np.int64
    monkeypatch.setattr(threads, "parallel_region_begin", lambda: False)  # as in a forked child
    out = threads.run_blocks(8 * threads.BLOCK, 10, lambda lo, hi: hi, region=lambda b: 0)
    assert out == [4, 8]


def test_serial_keeps_every_batch_of_this_thread_on_it(two_threads):
    n = 8 * threads.BLOCK
    assert threads.split_bounds(n, 10) is not None
    with threads.serial():
        with threads.serial():  # nested
            assert threads.split_bounds(n, 10) is None
        assert threads.split_bounds(n, 10) is None
        assert not threads.parallel_region_begin()
        other = []
        t = threading.Thread(target=lambda: other.append(threads.split_bounds(n, 10)))
        t.start()
        t.join()
        assert other[0] is not None  # another thread keeps its own policy
    assert threads.split_bounds(n, 10) is not None


def test_serial_limits_blas_to_one_thread():
    threadpoolctl = pytest.importorskip("threadpoolctl")
    with threads.serial():
        blas = [p for p in threadpoolctl.threadpool_info() if p["user_api"] == "blas"]
        assert blas and all(p["num_threads"] == 1 for p in blas)


def test_results_do_not_depend_on_the_path(two_threads):
    cfg = softtwin.load_config("paper")
    split = softtwin.monte_carlo(cfg, target=1.0, speed=2 * np.pi, samples=600, seed=3)
    with threads.serial():
        one = softtwin.monte_carlo(cfg, target=1.0, speed=2 * np.pi, samples=600, seed=3)
    assert np.array_equal(split.steady_state_error, one.steady_state_error)
    assert np.array_equal(split.max_spread, one.max_spread)


def test_only_the_engine_sets_thread_counts():
    """Thread counts, pools and BLAS limits are set in engine/threads.py and nowhere else."""
    package = Path(softtwin.__file__).parent
    forbidden = {"set_num_threads", "threadpool_limits", "ThreadPoolExecutor"}
    found = []
    for path in package.rglob("*.py"):
        if path == package / "engine" / "threads.py":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in forbidden:
                if isinstance(node.value, ast.Name) and node.value.id in {"numba", "threadpoolctl"}:
                    found.append(f"{path.relative_to(package)}:{node.lineno}")
            if isinstance(node, ast.ImportFrom) and node.module in {
                "numba",
                "threadpoolctl",
                "concurrent.futures",
            }:
                names = {a.name for a in node.names} & forbidden
                if names:
                    found.append(f"{path.relative_to(package)}:{node.lineno} {sorted(names)}")
    assert not found, "thread control outside engine/threads.py: " + ", ".join(found)
