"""Running a sweep: in-process, on a local Dask cluster, or on an existing Dask scheduler.

Points are grouped into tasks of ``points_per_task``; the client writes each finished task to
the result store at once, so an interrupted sweep resumes where it stopped. A worker that dies
has its tasks rescheduled by Dask on the remaining workers; a task whose workers keep dying
(Dask's ``KilledWorker``) or that fails in any other way becomes ``failed`` rows.

The local cluster speaks TLS with certificates made for this run
(``distributed.security.Security.temporary()``), so only this process's client can connect to
its scheduler and workers; it binds 127.0.0.1 and serves no dashboard and no HTTP routes.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path

from softtwin.checks import whole_number, worker_budget
from softtwin.config import ConfigError
from softtwin.sweep.jobs import failed_rows, run_task
from softtwin.sweep.spec import SweepSpec
from softtwin.sweep.store import ResultStore

__all__ = ["IN_PROCESS_MAX_POINTS", "SweepProgress", "local_cluster", "run_sweep"]

#: Sweeps with at most this many points run in-process unless workers are asked for.
IN_PROCESS_MAX_POINTS = 4

#: ``progress(done, running, failed, total)``: points with a row, points running, points failed
#: and all points of the sweep.
SweepProgress = Callable[[int, int, int, int], None]


def _tasks(spec: SweepSpec, skip: set[str]) -> list[list[tuple]]:
    todo = [(p.index, p.point_id, p.seed, p.values) for p in spec.points if p.point_id not in skip]
    n = spec.points_per_task
    return [todo[i : i + n] for i in range(0, len(todo), n)]


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    workers: int | None = None,
    scheduler: str | None = None,
    progress: SweepProgress | None = None,
):
    """Run every point of ``spec`` not already in ``out``; return the full table.

    Parameters
    ----------
    spec : SweepSpec
        The validated sweep (:func:`softtwin.sweep.load_spec`).
    out : str or Path
        The results table (``.parquet``, see :class:`~softtwin.sweep.store.ResultStore`);
        the points it already holds are skipped, so an interrupted sweep resumes.
    workers : int, optional
        Local worker processes, a whole number from 0 to ``os.cpu_count()``; 0 runs every
        point in-process. None:
        in-process for a sweep of at most :data:`IN_PROCESS_MAX_POINTS` points, otherwise a
        local Dask cluster of 2 worker processes bound to 127.0.0.1.
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://host:port``) whose workers run the
        points; ``workers`` is then ignored.
    progress : callable, optional
        ``progress(done, running, failed, total)`` (:data:`SweepProgress`) before the first
        task and after each task starts and ends.

    Returns
    -------
    pandas.DataFrame
        One row per point of ``spec``, in point order (the columns of docs/sweep.md).

    Raises
    ------
    ConfigError
        If ``workers`` is not a whole number in 0..os.cpu_count(), ``out`` is not a usable
        ``.parquet`` path, is not a sweep table or holds rows of a different sweep, or the
        scheduler cannot be reached.
    """
    if workers is not None:
        workers = whole_number(workers, "workers", low=0)
        if workers:
            workers = worker_budget(workers, "workers")
    store = ResultStore(out)
    wanted = [p.point_id for p in spec.points]
    done = store.done_ids(set(wanted))
    tasks = _tasks(spec, done)
    total = len(spec.points)
    counts = {"done": len(done), "failed": 0}
    payload = spec.payload()

    def finished(rows: list[dict]) -> None:
        store.write_part(rows)
        counts["done"] += len(rows)
        counts["failed"] += sum(r["status"] == "failed" for r in rows)

    def report(running: int) -> None:
        if progress is not None:
            progress(counts["done"], running, counts["failed"], total)

    report(0)
    local = scheduler is None and (
        workers == 0 or (workers is None and total <= IN_PROCESS_MAX_POINTS)
    )
    if tasks and local:
        for batch in tasks:
            report(len(batch))
            finished(run_task(payload, batch))
            report(0)
    elif tasks:
        _run_dask(payload, tasks, workers or 2, scheduler, finished, report)
    return store.consolidate(wanted)


def _run_dask(payload, tasks, workers, scheduler, finished, report) -> None:
    try:
        from distributed import Client, as_completed
    except ImportError:  # pragma: no cover - depends on the install
        raise ConfigError(
            "sweeps on Dask need the optional extra: pip install 'softtwin[sweep]'"
        ) from None
    with ExitStack() as stack:
        if scheduler is not None:
            try:
                client = stack.enter_context(Client(scheduler, timeout="20s"))
            except OSError as err:
                raise ConfigError(f"scheduler {scheduler!r}: cannot connect ({err})") from None
        else:
            cluster = stack.enter_context(local_cluster(workers))
            client = stack.enter_context(Client(cluster))
        futures = {
            client.submit(run_task, payload, batch, 1, pure=False, retries=3): batch
            for batch in tasks
        }
        running = len(futures)
        report(running)
        for fut in as_completed(futures):
            try:
                rows = fut.result()
            except Exception as err:  # noqa: BLE001 - KilledWorker and the like: failed rows
                rows = failed_rows(futures[fut], f"{type(err).__name__}: {err}")
            running -= 1
            finished(rows)
            report(running)


def local_cluster(workers: int):
    """A Dask cluster of ``workers`` processes that only this process can use.

    TLS with certificates made for this cluster (a client needs them to connect), every
    listener on 127.0.0.1, no dashboard and no HTTP routes (the HTTP servers Dask always
    starts bind a free port and serve nothing).

    Parameters
    ----------
    workers : int
        Worker processes, one thread each.

    Returns
    -------
    distributed.LocalCluster
        To use as a context manager; ``Client(cluster)`` gets its security.

    Raises
    ------
    ConfigError
        If the ``cryptography`` package, which makes the certificates, is missing.
    """
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    try:
        security = Security.temporary()
    except ImportError:
        raise ConfigError(
            "local Dask sweeps need the cryptography package for TLS: pip install cryptography"
        ) from None
    no_routes = {"distributed.scheduler.http.routes": [], "distributed.worker.http.routes": []}
    with dask.config.set(no_routes):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address="127.0.0.1:0",
            worker_dashboard_address=None,
            scheduler_kwargs={"dashboard": False},
            security=security,
            silence_logs=40,
        )
