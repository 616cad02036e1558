"""The vector environment's step against CartPole's, alternating in one process.

``benchmarks/run.py`` (workload 3) times 300 steps of the twin, then 300 of CartPole, each in a
fresh environment. On a host whose speed drifts from second to second the two halves of that
comparison can see different machines. Here one step of each alternates, so both see the same
conditions, and the ratio is of the medians of all steps. It is the figure quoted for a change to
the vector step (docs/performance.md, "The vector environment"); it is not part of the suite.

    .venv/bin/python benchmarks/interleaved.py                 # 4096 copies, one thread, 3 x 300
    .venv/bin/python benchmarks/interleaved.py --threads 2 --repeats 5
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np

#: Largest number of copies this script accepts (each copy of both envs is kept in memory).
MAX_ENVS = 1_000_000


def _args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=4096, help="copies of each env (default 4096)")
    ap.add_argument("--steps", type=int, default=300, help="timed steps a repeat (default 300)")
    ap.add_argument("--repeats", type=int, default=3, help="repeats (default 3)")
    ap.add_argument("--warm", type=int, default=210, help="untimed steps first (default 210)")
    ap.add_argument("--threads", type=int, default=1, help="engine threads (default 1)")
    a = ap.parse_args(argv)
    for name, lo, hi in (
        ("envs", 1, MAX_ENVS),
        ("steps", 1, 100_000),
        ("repeats", 1, 1000),
        ("warm", 0, 100_000),
    ):
        v = getattr(a, name)
        if not lo <= v <= hi:
            ap.error(f"--{name} = {v}: allowed {lo}..{hi}")
    return a


def main(argv: list[str] | None = None) -> int:
    a = _args(argv)
    import gymnasium as gym

    import softtwin  # noqa: F401  (registers the environments)
    from softtwin.engine import threads

    try:
        threads.set_num_threads(a.threads)
    except ValueError as err:
        print(f"--threads: {err}", file=sys.stderr)
        return 2

    def make(env_id: str):
        env = gym.make_vec(env_id, num_envs=a.envs, vectorization_mode="vector_entry_point")
        env.reset(seed=0)
        env.action_space.seed(0)
        return env

    twin, cart = make("softtwin/GripperControl-v0"), make("CartPole-v1")
    try:
        acts = [twin.action_space.sample() for _ in range(a.steps)]
        cacts = [cart.action_space.sample() for _ in range(a.steps)]
        for k in range(a.warm):
            twin.step(acts[k % a.steps])
            cart.step(cacts[k % a.steps])
        t_twin = np.empty(a.repeats * a.steps)
        t_cart = np.empty_like(t_twin)
        i = 0
        for _ in range(a.repeats):
            for k in range(a.steps):
                t0 = time.perf_counter()
                twin.step(acts[k])
                t1 = time.perf_counter()
                cart.step(cacts[k])
                t_twin[i], t_cart[i] = t1 - t0, time.perf_counter() - t1
                i += 1
    finally:
        twin.close()
        cart.close()
    mt, mc = np.median(t_twin), np.median(t_cart)
    print(
        f"{a.envs} copies, {a.threads} engine thread(s), {a.repeats} x {a.steps} steps: "
        f"softtwin median step {mt * 1e6:.1f} us, CartPole {mc * 1e6:.1f} us, "
        f"ratio (env-steps/s) {mc / mt:.3f}x; slowest / median: softtwin "
        f"{t_twin.max() / mt:.1f}, CartPole {t_cart.max() / mc:.1f}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
