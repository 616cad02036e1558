"""The ``warmup`` command: compile every numba kernel into numba's on-disk cache once, at
install time, so that a user's first ``gym.make`` and first ``softtwin reproduce`` load
compiled code instead of compiling it (docs/performance.md, "Cold start").

``make venv`` runs it after installing; pip users run ``softtwin warmup`` once after
``pip install``. The cache is numba's: next to the installed package when that folder is
writable, else numba's per-user cache folder, or ``NUMBA_CACHE_DIR`` when set. Running the
command again loads what is cached and takes a few seconds.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable

import numpy as np
import typer

from softtwin.cli.common import QuietOpt, app, user_errors

__all__ = ["warm_up", "warmup"]


def _steps() -> list[tuple[str, Callable[[], None]]]:
    """The warm-up's steps: (what, call), each a small run through one group of kernels."""
    from softtwin.engine import threads
    from softtwin.sim import monte_carlo as run_monte_carlo

    def split(fn: Callable[[], None]) -> Callable[[], None]:
        """``fn`` with the batch split over two threads, so the split's kernels compile too."""

        def run() -> None:
            before, policy = threads.get_num_threads(), threads.get_load_policy()
            import numba

            if numba.config.NUMBA_NUM_THREADS < 2:
                fn()
                return
            try:
                threads.set_num_threads(2)
                threads.set_load_policy("static")
                fn()
            finally:
                threads.set_num_threads(before)
                threads.set_load_policy(policy)

        return run

    def envs() -> None:
        import gymnasium as gym

        import softtwin.envs  # noqa: F401  (registers the environments)
        from softtwin.envs import ENV_IDS

        for env_id in ENV_IDS:
            env = gym.make(env_id)
            env.reset(seed=0)
            env.action_space.seed(0)
            for _ in range(3):
                env.step(env.action_space.sample())
            env.close()
        for n in (2, 1024):  # one call, then a split over threads (a parallel region)
            venv = gym.make_vec(
                "softtwin/GripperControl-v0", num_envs=n, vectorization_mode="vector_entry_point"
            )
            venv.reset(seed=0)
            venv.action_space.seed(0)
            for _ in range(3):
                venv.step(venv.action_space.sample())
            venv.close()

    def reproduce() -> None:
        from softtwin.reproduce import reproduce as run

        with tempfile.TemporaryDirectory() as out:
            run(
                "paper",
                out,
                samples=300,
                episodes=1,
                fan_samples=20,
                grasps=3,
                q_samples=16,
                grasp_samples=4,
            )

    def monte_carlo() -> None:
        for integrator in ("rk4", "exact"):
            run_monte_carlo("paper", speed=np.pi, samples=1024, seed=0, integrator=integrator)

    return [
        ("Monte Carlo (RK4 and exact, split over threads)", split(monte_carlo)),
        ("environments (single and vector)", split(envs)),
        ("reproduce (small sizes)", reproduce),
    ]


def warm_up(report: Callable[[str], None] | None = None) -> float:
    """Run every warm-up step; return the seconds taken.

    Parameters
    ----------
    report : callable, optional
        Called with one line per step (what ran and its seconds); None: silent.

    Returns
    -------
    float
        Wall time of the whole warm-up, s.
    """
    start = time.perf_counter()
    for what, call in _steps():
        t0 = time.perf_counter()
        call()
        if report is not None:
            report(f"{what}: {time.perf_counter() - t0:.1f} s")
    return time.perf_counter() - start


@app.command("warmup")
def warmup(quiet: bool = QuietOpt) -> None:
    """Compile the twin's kernels into numba's cache (run once after installing)."""
    with user_errors():
        total = warm_up(None if quiet else lambda line: typer.echo(line, err=True))
    if not quiet:
        typer.echo(f"kernels compiled and cached in {total:.1f} s", err=True)
