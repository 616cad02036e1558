"""The engine's one thread policy: whether a batch runs serially, in a parallel region or on a pool.

Every batch caller (``simulate``, ``monte_carlo``, grasp prediction, the environments' steps and
system identification) goes through :func:`run_blocks`, which decides from the size of the call
and the thread count:

- **serial**: small calls (fewer than :data:`PARALLEL_MIN_WORK` sample-steps, or fewer than two
  blocks of samples per thread), one configured thread, or inside :func:`serial`;
- **parallel region**: a compiled numba ``parallel=True`` function given as ``region``, when
  :func:`parallel_region_begin` allows one (a hand-over of microseconds);
- **pool**: otherwise the slices run on the engine's thread pool, the first on the calling
  thread (a hand-over of tens of microseconds; the kernels release the GIL).

**Load**: a call that would be split runs serially instead while the machine's cores are busy
with other work (:func:`cores_busy`). A split waits for its slowest slice; when another
CPU-bound process holds a core, the scheduler parks one of the slices' threads for whole time
slices (milliseconds) and a step of a few hundred microseconds takes tens of milliseconds. On
one thread the call keeps its speed and no step stalls (docs/performance.md has the numbers).
The probe reads the kernel's count of runnable tasks (``/proc/loadavg``, minus this process's
own running threads) at most every :data:`LOAD_PROBE_INTERVAL` seconds; :func:`set_load_policy`
turns it off.

A sample's result never depends on the path or the split: the slices are whole blocks of
:data:`BLOCK` samples and the kernels treat the samples of a block independently.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import TypeVar

import numpy as np

__all__ = [
    "BLOCK",
    "LOAD_PROBE_INTERVAL",
    "PARALLEL_MIN_WORK",
    "cores_busy",
    "get_load_policy",
    "get_num_threads",
    "parallel_region_begin",
    "parallel_region_end",
    "run_blocks",
    "run_split",
    "serial",
    "set_load_policy",
    "set_num_threads",
    "split_bounds",
]

T = TypeVar("T")

#: A call is split over threads only when it has at least this many sample-steps and two blocks
#: of samples per thread; smaller ones run on the calling thread, where handing work to other
#: threads would cost more than it saves.
PARALLEL_MIN_WORK = 2048

#: Samples per block of the kernel (``engine.kernel.BLOCK``, checked equal when the kernel is
#: loaded; repeated here so that deciding how to split a call does not import numba).
BLOCK = 128


#: Seconds a load probe's answer is reused (a probe costs tens of microseconds).
LOAD_PROBE_INTERVAL = 0.05


def _default_threads() -> int:
    env = os.environ.get("NUMBA_NUM_THREADS")
    if env is not None and env.strip().isdigit() and int(env) >= 1:
        return int(env)
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


_threads = _default_threads()
_local = threading.local()  # .serial: depth of serial() on this thread
_pool_lock = threading.Lock()
_pool_obj: ThreadPoolExecutor | None = None
_pool_key = (0, 0)  # (process id, workers): a forked child or a new thread count makes a new pool

# Compiled parallel regions: numba's OpenMP layer cannot be used in a child forked after it
# started, and its workqueue layer not by two threads at once. So a region runs only in the
# process that ran the first one, one at a time; a caller that is refused uses the pool instead.
_region_lock = threading.Lock()
_region_pid: int | None = None


_load_policy = "adaptive"
_probe = {"t": -1.0, "busy": False}
_PROC_LOADAVG = "/proc/loadavg"


def _running_tasks() -> int | None:
    """Runnable tasks on the machine at this moment (the kernel's count), or None if unknown."""
    try:
        with open(_PROC_LOADAVG, "rb") as f:
            return int(f.read().split()[3].split(b"/")[0])
    except (OSError, ValueError, IndexError):
        return None


def _own_running_threads() -> int:
    """This process's threads running or runnable at this moment (at least the caller)."""
    n = 0
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return 1
    for tid in tids:
        try:
            with open(f"/proc/self/task/{tid}/stat", "rb") as f:
                stat = f.read()
        except OSError:  # the thread ended meanwhile
            continue
        end = stat.rfind(b")")
        n += 1 if stat[end + 2 : end + 3] == b"R" else 0
    return max(n, 1)


def _measure_busy() -> bool:
    running = _running_tasks()
    if running is None:
        return False
    others = running - 1  # the caller is running
    if others > 0:
        others = running - _own_running_threads()
    # the caller holds one core: the split's other slices need a core that nothing else wants
    return others >= _cpus() - 1


def _cpus() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not on Linux
        return max(1, os.cpu_count() or 1)


def cores_busy() -> bool:
    """Return whether other work holds the cores a split call would need.

    Returns
    -------
    bool
        True when the runnable tasks outside this process (the kernel's count in
        ``/proc/loadavg``) leave no core free beside the calling thread's; False where the count
        is not available or the load policy is ``"static"``. The answer is reused for
        :data:`LOAD_PROBE_INTERVAL` seconds.
    """
    if _load_policy != "adaptive":
        return False
    now = time.monotonic()
    if now - _probe["t"] >= LOAD_PROBE_INTERVAL:
        _probe["busy"] = _measure_busy()
        _probe["t"] = now
    return _probe["busy"]


def set_load_policy(policy: str) -> None:
    """Choose whether large calls go serial while the cores are busy with other work.

    Parameters
    ----------
    policy : str
        ``"adaptive"`` (the default): a call that would be split runs on the calling thread
        while :func:`cores_busy` finds no free core for its other slices. ``"static"``: the
        split depends only on the call's size and the thread count.

    Raises
    ------
    ValueError
        If ``policy`` is not one of these.

    Notes
    -----
    Results do not depend on the policy, only the time they take.
    """
    global _load_policy
    if policy not in ("adaptive", "static"):
        raise ValueError(f"policy = {policy!r}: allowed 'adaptive' or 'static'")
    _load_policy = policy
    _probe["t"] = -1.0


def get_load_policy() -> str:
    """Return the load policy (see :func:`set_load_policy`).

    Returns
    -------
    str
        ``"adaptive"`` or ``"static"``.
    """
    return _load_policy


def set_num_threads(n: int) -> None:
    """Set the number of threads a large batch is split over (and numba's thread count).

    Parameters
    ----------
    n : int
        A whole number from 1 to numba's ``NUMBA_NUM_THREADS``. The default is the number of
        CPUs this process may run on, or ``NUMBA_NUM_THREADS`` when that is set.

    Raises
    ------
    ValueError
        If ``n`` is not such a whole number.

    Notes
    -----
    Results do not depend on the thread count, only the time they take.
    """
    global _threads
    import numba

    limit = numba.config.NUMBA_NUM_THREADS
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or not 1 <= n <= limit:
        raise ValueError(f"threads = {n!r}: allowed a whole number 1..{limit}")
    numba.set_num_threads(int(n))
    _threads = int(n)


def get_num_threads() -> int:
    """Return the number of threads a large batch is split over (see :func:`set_num_threads`).

    Returns
    -------
    int
        The thread count; 1 means every batch runs on the calling thread.
    """
    return _threads


def _serial_here() -> bool:
    return getattr(_local, "serial", 0) > 0


@contextmanager
def serial() -> Iterator[None]:
    """Run every batch of the calling thread serially, and BLAS on one thread, inside the block.

    For callers that make many small calls, such as system identification (one sample per
    candidate, small dense linear algebra), where handing work to other threads only costs
    time, on a busy machine a lot of it. Nested uses are allowed. BLAS is limited through
    ``threadpoolctl`` when it is installed.
    """
    _local.serial = getattr(_local, "serial", 0) + 1
    try:
        try:
            import scipy.optimize  # noqa: F401  (loads scipy's BLAS before limiting it)
            from threadpoolctl import threadpool_limits
        except ImportError:  # optional: only speed depends on it
            yield
        else:
            with threadpool_limits(limits=1):
                yield
    finally:
        _local.serial -= 1


def _split(n_s: int, n_t: int) -> list[int] | None:
    """Sample boundaries of the slices a call is split into (whole blocks, one per thread), or
    None to run it in one piece on the calling thread."""
    if _threads < 2 or n_s * n_t < PARALLEL_MIN_WORK or _serial_here():
        return None
    n_blocks = -(-n_s // BLOCK)  # a partial last block counts: 500 samples are 4 blocks of 128
    n_slices = min(_threads, n_blocks // 2)
    if n_slices < 2:
        return None
    return [min(n_s, (q * n_blocks // n_slices) * BLOCK) for q in range(n_slices)] + [n_s]


def split_bounds(n_s: int, n_t: int = 1) -> list[int] | None:
    """Return the block boundaries a call of ``n_s`` samples and ``n_t`` steps is split at.

    Parameters
    ----------
    n_s, n_t : int
        Samples and time steps of the call.

    Returns
    -------
    list of int or None
        Block indices ``[0, b1, ..., n_blocks]``, one slice per thread, or None when the call
        runs in one piece on the calling thread.
    """
    bounds = _split(n_s, n_t)
    if bounds is None:
        return None
    return [-(-b // BLOCK) for b in bounds]


def _pool() -> ThreadPoolExecutor:
    global _pool_obj, _pool_key
    key = (os.getpid(), _threads - 1)
    with _pool_lock:
        if _pool_obj is None or _pool_key != key:
            if _pool_obj is not None and _pool_key[0] == key[0]:
                _pool_obj.shutdown(wait=False)
            _pool_obj = ThreadPoolExecutor(max_workers=key[1], thread_name_prefix="softtwin")
            _pool_key = key
        return _pool_obj


def run_split(block_bounds: list[int], job: Callable[[int, int], T]) -> list[T]:
    """Run ``job(blk_lo, blk_hi)`` for consecutive pairs of ``block_bounds`` on the thread pool.

    Parameters
    ----------
    block_bounds : list of int
        Block boundaries from :func:`split_bounds`.
    job : callable
        ``job(blk_lo, blk_hi)``; it must release the GIL to gain anything (a compiled
        ``nogil`` function) and must not depend on the order the slices run in.

    Returns
    -------
    list
        The slices' results in order. The first slice runs on the calling thread; every slice
        has ended when this returns.
    """
    pairs = list(zip(block_bounds[:-1], block_bounds[1:]))
    pool = _pool()
    jobs = [pool.submit(job, lo, hi) for lo, hi in pairs[1:]]
    try:
        first = job(*pairs[0])
    finally:
        rest = [j.result() for j in jobs]
    return [first, *rest]


def parallel_region_begin() -> bool:
    """Return whether the caller may run a compiled parallel region now.

    Returns
    -------
    bool
        True when a region may run; the caller must then call :func:`parallel_region_end`
        afterwards. False with one thread, inside :func:`serial`, in a forked child of the
        process that ran the first region, or while another thread runs one.
    """
    global _region_pid
    if _threads < 2 or _serial_here():
        return False
    pid = os.getpid()
    if _region_pid is not None and _region_pid != pid:
        return False
    if not _region_lock.acquire(blocking=False):
        return False
    _region_pid = pid
    return True


def parallel_region_end() -> None:
    """End the region begun by a successful :func:`parallel_region_begin`."""
    _region_lock.release()


def run_blocks(
    n_s: int,
    n_t: int,
    job: Callable[[int, int], T],
    region: Callable[[np.ndarray], T] | None = None,
) -> list[T]:
    """Run a batch of ``n_s`` samples and ``n_t`` steps by the engine's thread policy.

    Parameters
    ----------
    n_s, n_t : int
        Samples and time steps of the call (they decide whether it is split).
    job : callable
        ``job(blk_lo, blk_hi)`` runs the blocks ``blk_lo`` to ``blk_hi`` (of :data:`BLOCK`
        samples each, the last one possibly partial).
    region : callable, optional
        ``region(block_bounds)``, a compiled parallel function that runs every slice of
        ``block_bounds`` (an int64 array) in one numba parallel region; used in place of the
        pool when :func:`parallel_region_begin` allows it.

    Returns
    -------
    list
        One result for a serial call or a region, else one per slice, in order. A call that
        would be split runs serially while :func:`cores_busy` says so.
    """
    bounds = split_bounds(n_s, n_t)
    if bounds is None or cores_busy():
        return [job(0, -(-n_s // BLOCK))]
    if region is not None and parallel_region_begin():
        try:
            return [region(np.array(bounds, dtype=np.int64))]
        finally:
            parallel_region_end()
    return run_split(bounds, job)
