"""The job run at each sweep point, and the summary numbers it returns as one table row.

Jobs run through the library's own calls (``monte_carlo``, ``grasp_success``,
``train_speed_selection``): a sweep adds no physics.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from softtwin.config import GripperConfig
from softtwin.sweep.spec import COMMAND_FIELDS, grasp_inputs

__all__ = ["JOB_FUNCTIONS", "failed_rows", "run_point", "run_task"]


def _split(values: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    command = {k: v for k, v in values.items() if k in COMMAND_FIELDS}
    config = {k: v for k, v in values.items() if k not in COMMAND_FIELDS}
    return command, config


def _montecarlo(cfg: GripperConfig, cmd: dict, seed: int) -> dict[str, float]:
    from softtwin.sim import monte_carlo

    mc = monte_carlo(
        cfg,
        target=cmd.get("target"),
        speed=cmd["speed"],
        samples=cmd.get("samples", 1000),
        seed=seed,
        duration=cmd.get("duration"),
    )
    row: dict[str, float] = {}
    for i, (s, m) in enumerate(zip(mc.sigma_ess, mc.mean_ess)):
        row[f"sigma_ess_{i}"] = float(s)
        row[f"mean_ess_{i}"] = float(m)
    for k, v in mc.spread_deg().items():
        row[f"spread_{k}_deg"] = v
    return row


def _grasp(cfg: GripperConfig, cmd: dict, seed: int) -> dict[str, float]:
    from softtwin.grasp import grasp_success

    obj, task = grasp_inputs(cfg, cmd)
    res = grasp_success(
        cfg, obj=obj, speed=cmd["speed"], samples=cmd.get("samples", 500), seed=seed, task=task
    )
    row = {
        "success_rate": float(res.success_rate),
        "ci_low": float(res.ci[0]),
        "ci_high": float(res.ci[1]),
        "samples": int(res.samples),
        "force_max_median": float(np.median(res.force_max.max(axis=1))),
    }
    for mode, count in res.failures.items():
        row[f"failed_{mode}"] = int(count)
    return row


def _train_q(cfg: GripperConfig, cmd: dict, seed: int) -> dict[str, float]:
    from softtwin.agents.qlearning import train_speed_selection

    res = train_speed_selection(
        cfg, episodes=cmd.get("episodes", 10), seed=seed, samples=cmd.get("samples", 128)
    )
    return {"best_speed": float(res.best_speed)}


#: The function of each job: ``f(cfg, command, seed)`` returns the row's summary numbers.
JOB_FUNCTIONS = {"montecarlo": _montecarlo, "grasp": _grasp, "train-q": _train_q}


def run_point(payload: dict, index: int, point_id: str, seed: int, values: dict) -> dict:
    """Run one point and return its table row; a failure becomes a row, not an exception.

    Parameters
    ----------
    payload : dict
        What every point of the sweep shares (:meth:`softtwin.sweep.spec.SweepSpec.payload`):
        the base config as a dict, the job and the fixed command.
    index : int
        The point's index in the sweep.
    point_id : str
        The point's id (:func:`softtwin.sweep.spec.point_id`).
    seed : int
        The seed of the point's job.
    values : dict
        The point's own values: command fields and dotted config paths.

    Returns
    -------
    dict
        ``point``, ``point_id``, ``seed``, the values, ``status`` ("ok" or "failed"),
        ``error`` (the first line of the error of a failed point, else ""), the job's summary
        numbers and ``seconds`` (wall time of the point, s).
    """
    row: dict[str, Any] = {"point": index, "point_id": point_id, "seed": seed, **values}
    start = time.perf_counter()
    try:
        base = GripperConfig.model_validate(payload["base"])
        command, updates = _split(values)
        cfg = base.with_updates(updates) if updates else base
        metrics = JOB_FUNCTIONS[payload["job"]](cfg, {**payload["command"], **command}, seed)
        bad = next((k for k, v in metrics.items() if not np.isfinite(v)), None)
        if bad is not None:
            raise ValueError(f"non-finite result: {bad} = {metrics[bad]}")
        row.update(status="ok", error="", **metrics)
    except Exception as err:  # noqa: BLE001 - a failing point must not stop the sweep
        row.update(status="failed", error=f"{type(err).__name__}: {err}".splitlines()[0])
    row["seconds"] = time.perf_counter() - start
    return row


def failed_rows(points: list[tuple], error: str) -> list[dict]:
    """Rows of points whose task never returned (its workers died): status ``failed``.

    Parameters
    ----------
    points : list of tuple
        ``(index, point_id, seed, values)`` of each point of the task.
    error : str
        What went wrong; its first line is the rows' ``error``.

    Returns
    -------
    list of dict
        One row per point, as :func:`run_point` writes a failed point (``seconds`` 0).
    """
    line = error.splitlines()[0] if error else "the task failed"
    return [
        {
            "point": i,
            "point_id": pid,
            "seed": seed,
            **values,
            "status": "failed",
            "error": line,
            "seconds": 0.0,
        }
        for i, pid, seed, values in points
    ]


def run_task(payload: dict, points: list[tuple], threads: int | None = None) -> list[dict]:
    """Run a batch of points in order and return one row each (:func:`run_point`).

    Parameters
    ----------
    payload : dict
        What every point shares (see :func:`run_point`).
    points : list of tuple
        ``(index, point_id, seed, values)`` of each point.
    threads : int, optional
        Threads of the engine in this process (:func:`softtwin.engine.threads.set_num_threads`);
        None keeps the current count. A Dask worker runs its tasks with 1.

    Returns
    -------
    list of dict
        The rows, with numpy scalars turned into Python numbers.
    """
    if threads is not None:
        from softtwin.engine.threads import set_num_threads

        set_num_threads(threads)
    rows = [run_point(payload, *p) for p in points]
    for r in rows:
        for k, v in list(r.items()):
            if isinstance(v, np.generic):
                r[k] = v.item()
    return rows
