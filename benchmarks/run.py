"""softtwin's benchmark suite: the engine against what a user would otherwise run.

Usage::

    python benchmarks/run.py                  # full suite (a few minutes), table on stdout
    python benchmarks/run.py --quick          # small sizes, well under a minute (CI smoke run)
    python benchmarks/run.py --json           # the results as JSON on stdout instead
    python benchmarks/run.py --output benchmarks/results.json   # also write them to a file

Workloads (issue 7). Every baseline runs in the same process and the same run as the figure it
is compared with, so on a shared machine both see the same load; each time is the median of a
few repeats (of every step, for the environments).

1. Monte Carlo, paper preset, linear model: 20,000 samples x 2 fingers until settled at
   dt = 0.01 s, summaries only (``softtwin.monte_carlo``), in finger-steps per second, through
   the exact steps (``integrator="exact"``) and through RK4. Baselines:
   a loop of ``control.forced_response`` over 200 of the same trials and a loop of
   ``scipy.integrate.solve_ivp`` over 20 of them.
2. The same with every effect on: load/unload hysteresis switching (grasp then release), cycle
   counting and softening, nonlinear stiffness, both hard stops, pump leak and recovery; against
   the ``forced_response`` loop of workload 1 (which can do none of these).
3. The native vector environment, 4,096 copies, random actions, in env-steps per second (the
   median step), against Gymnasium's native vector CartPole measured the same way, with no other
   load, with one CPU-bound process beside and with two (started and stopped here).
4. One environment through ``gymnasium.make``, step by step, against ``CartPole-v1``.
5. Scaling: time against samples (1e3 .. 1e6) and against fingers (2 .. 16), and the peak
   memory of a 1,000,000-sample Monte Carlo with summaries only (in a subprocess).
6. Start-up: ``import softtwin`` (subprocess), the first call with a cold numba cache
   (subprocess with an empty cache folder), ``softtwin reproduce`` end to end with a warm cache;
   the first ``gym.make`` plus a step and the first ``reproduce`` with an empty cache and after
   ``softtwin warmup`` (the install step).
7. Grasp prediction: ``softtwin.grasp_success`` of 500 sampled grippers at two speeds.
8. Rendering: ``render()`` of ``softtwin/GripperControl-v0`` at 400 x 400 in frames per second,
   alone and with a step per frame (an evaluation recorded frame by frame), against stepping
   alone; ``softtwin/Grasp-v0``'s frames too.
9. Stable-Baselines3 PPO over the native vector env at 64 copies: the share of ``learn()``'s wall
   time spent in the environment's steps.
10. Monte Carlo of the physical tier (preset ``pneumatic``) against the forced_response loop.

Nothing outside a temporary folder is written unless ``--output`` is given.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

PI = math.pi


@dataclass(frozen=True)
class Sizes:
    """Problem sizes of one mode of the suite."""

    repeat: int  # timed repeats of each measurement (the median is kept)
    mc_samples: int  # workloads 1 and 2
    fr_samples: int  # forced_response loop
    ivp_samples: int  # solve_ivp loop
    vec_envs: int  # workload 3
    vec_steps: int
    vec_warm: int
    single_steps: int  # workload 4
    scale_samples: tuple[int, ...]  # workload 5
    scale_fingers: tuple[int, ...]
    scale_fingers_samples: int
    memory_samples: int
    cold_cache: bool  # workload 6
    reproduce_args: tuple[str, ...]
    grasp_samples: int  # workload 7
    render_frames: int  # workload 8
    ppo_envs: int  # workload 9
    ppo_timesteps: int


FULL = Sizes(
    repeat=3,
    mc_samples=20_000,
    fr_samples=200,
    ivp_samples=20,
    vec_envs=4096,
    vec_steps=300,
    vec_warm=210,
    single_steps=20_000,
    scale_samples=(1_000, 10_000, 100_000, 1_000_000),
    scale_fingers=(2, 4, 8, 16),
    scale_fingers_samples=20_000,
    memory_samples=1_000_000,
    cold_cache=True,
    reproduce_args=(),
    grasp_samples=500,
    render_frames=2000,
    ppo_envs=64,
    ppo_timesteps=16_384,
)
QUICK = Sizes(
    repeat=1,
    mc_samples=2_000,
    fr_samples=10,
    ivp_samples=2,
    vec_envs=256,
    vec_steps=20,
    vec_warm=5,
    single_steps=1_000,
    scale_samples=(1_000, 10_000),
    scale_fingers=(2, 4),
    scale_fingers_samples=2_000,
    memory_samples=100_000,
    cold_cache=False,
    reproduce_args=(
        "--samples",
        "200",
        "--episodes",
        "2",
        "--grasps",
        "20",
        "--grasp-samples",
        "10",
    ),
    grasp_samples=20,
    render_frames=100,
    ppo_envs=64,
    ppo_timesteps=2_048,
)

TARGETS = {
    "mc_linear_finger_steps_per_s": 4e8,
    "mc_linear_vs_forced_response": 2500.0,
    "mc_all_effects_vs_forced_response": 300.0,
    "vector_env_vs_cartpole": 1.0,
    "vector_env_one_busy_vs_cartpole": 1.0,
    "vector_env_max_over_median": 10.0,
    "ppo_env_fraction": 0.2,
    "first_env_step_s": 5.0,
    "first_reproduce_s": 30.0,
    "mc_physical_vs_forced_response": 300.0,
    "single_env_vs_cartpole": 0.5,
    "import_s": 0.5,
    "memory_peak_mb": 1000.0,
    "grasp_500_s": 10.0,
    "render_frames_per_s": 200.0,
}


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def median_time(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Median wall time of ``repeat`` calls of ``fn`` (s) and the last result."""
    times, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def machine() -> dict:
    """What the numbers were measured on."""
    import control
    import gymnasium
    import numba
    import scipy

    import softtwin
    from softtwin.engine.threads import get_num_threads

    cpu = platform.processor()
    with contextlib.suppress(OSError):  # no /proc/cpuinfo: platform.processor() stands
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:
        usable = os.cpu_count()
    return {
        "cpu": cpu,
        "logical_cpus": os.cpu_count(),
        "usable_cpus": usable,
        "softtwin_threads": get_num_threads(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "numba": numba.__version__,
        "scipy": scipy.__version__,
        "control": control.__version__,
        "gymnasium": gymnasium.__version__,
        "softtwin": softtwin.__version__,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }


# --------------------------------------------------------------------------- workloads 1, 2
def _trial_inputs(cfg, target: float, speed: float):
    """The nominal grasp's time grid (T+1,) and motor speed per step (T+1,), zero-order hold."""
    import softtwin as st

    run = st.simulate(cfg, target=target, speed=speed, nominal=True)
    return run.t, run.motor_speed[0]


def forced_response_loop(cfg, mc, t, u, n: int) -> dict:
    """``control.forced_response`` of each sampled finger's transfer function (paper eq. 7)."""
    import control

    from softtwin.model.params import GripperArrays
    from softtwin.model.transfer import transfer_coefficients

    a = GripperArrays.from_config(cfg)
    final = np.empty((n, a.n_fingers))

    def loop():
        for s in range(n):
            for i in range(a.n_fingers):
                num, den = transfer_coefficients(a, i, mc.zeta_load[s, i], mc.wn[s, i])
                resp = control.forced_response(control.tf(num, den), T=t, U=u)
                final[s, i] = np.ravel(resp.outputs)[-1]

    elapsed, _ = median_time(loop, 1)
    steps = n * a.n_fingers * (len(t) - 1)
    return {
        "samples": n,
        "seconds": elapsed,
        "finger_steps_per_s": steps / elapsed,
        "max_abs_final_angle_difference_rad": float(np.max(np.abs(final - mc.final_theta[:n]))),
    }


def solve_ivp_loop(cfg, mc, t, speed: float, t_stop: float, n: int) -> dict:
    """``scipy.integrate.solve_ivp`` (RK45, rtol 1e-6, atol 1e-9) of each sampled gripper."""
    from scipy.integrate import solve_ivp

    from softtwin.model.params import GripperArrays

    a = GripperArrays.from_config(cfg)
    f = a.n_fingers
    b = float(a.B[0])
    final = np.empty((n, f))

    def loop():
        for s in range(n):
            c = 2.0 * mc.zeta_load[s] * mc.wn[s]
            k = mc.wn[s] ** 2
            a0 = a.wn_nom**2 * a.gain

            def rhs(tt, y):
                w = speed if tt < t_stop else 0.0
                th, om = y[1 : 1 + f], y[1 + f :]
                return np.concatenate(([b * w], om, a0 * y[0] - c * om - k * th))

            sol = solve_ivp(rhs, (t[0], t[-1]), np.zeros(1 + 2 * f), t_eval=t, rtol=1e-6, atol=1e-9)
            final[s] = sol.y[1 : 1 + f, -1]

    elapsed, _ = median_time(loop, 1)
    steps = n * f * (len(t) - 1)
    return {
        "samples": n,
        "seconds": elapsed,
        "finger_steps_per_s": steps / elapsed,
        "max_abs_final_angle_difference_rad": float(np.max(np.abs(final - mc.final_theta[:n]))),
    }


def workload_mc_linear(sz: Sizes) -> dict:
    import softtwin as st

    cfg = st.load_config("paper")
    target, speed = 1.0, 2 * PI

    def run(integrator: str, samples: int):
        return st.monte_carlo(
            cfg, target=target, speed=speed, samples=samples, seed=0, integrator=integrator
        )

    run("exact", 256)  # load the compiled kernels
    run("rk4", 256)
    elapsed, mc = median_time(lambda: run("exact", sz.mc_samples), sz.repeat)
    elapsed_rk4, mc_rk4 = median_time(lambda: run("rk4", sz.mc_samples), sz.repeat)
    n_t = int(round(mc.duration / mc.dt))
    steps = sz.mc_samples * cfg.n_fingers * n_t
    t, u = _trial_inputs(cfg, target, speed)
    a = st.Gripper(cfg).arrays
    travel = target / (a.gain[0] * a.B[0])
    log(f"    forced_response loop over {sz.fr_samples} samples ...")
    fr = forced_response_loop(cfg, mc, t, u, sz.fr_samples)
    log(f"    solve_ivp loop over {sz.ivp_samples} samples ...")
    ivp = solve_ivp_loop(cfg, mc, t, speed, travel / speed, sz.ivp_samples)
    rate = steps / elapsed
    rate_rk4 = steps / elapsed_rk4
    return {
        "samples": sz.mc_samples,
        "fingers": cfg.n_fingers,
        "steps": n_t,
        "dt_s": mc.dt,
        "integrator": "exact",
        "seconds": elapsed,
        "finger_steps_per_s": rate,
        "sigma_ess_rad": mc.sigma_ess.tolist(),
        "rk4": {
            "substeps": cfg.substeps,
            "seconds": elapsed_rk4,
            "finger_steps_per_s": rate_rk4,
            "max_abs_final_angle_difference_from_exact_rad": float(
                np.max(np.abs(mc.final_theta - mc_rk4.final_theta))
            ),
        },
        "baseline_forced_response": fr,
        "baseline_solve_ivp": ivp,
        "ratio_vs_forced_response": rate / fr["finger_steps_per_s"],
        "ratio_vs_solve_ivp": rate / ivp["finger_steps_per_s"],
        "rk4_ratio_vs_forced_response": rate_rk4 / fr["finger_steps_per_s"],
    }


def workload_mc_physical(sz: Sizes, fr_rate: float) -> dict:
    """Monte Carlo of the physical tier (preset ``pneumatic``) against the forced_response
    loop of workload 1 (issue 15)."""
    import softtwin as st

    try:
        cfg = st.load_config("pneumatic")
    except Exception as err:  # the physical tier is written separately
        return {"available": False, "reason": f"{type(err).__name__}: {err}"}
    if getattr(cfg, "physical", None) is None:
        return {"available": False, "reason": "the pneumatic preset has no physical block"}
    speed = 2 * PI

    def run(samples: int):
        return st.monte_carlo(cfg, speed=speed, samples=samples, seed=0)

    run(256)  # load the compiled kernel
    samples = max(sz.mc_samples // 10, 256)
    elapsed, mc = median_time(lambda: run(samples), sz.repeat)
    n_t = int(round(mc.duration / mc.dt))
    rate = samples * cfg.n_fingers * n_t / elapsed
    return {
        "available": True,
        "samples": samples,
        "fingers": cfg.n_fingers,
        "steps": n_t,
        "seconds": elapsed,
        "finger_steps_per_s": rate,
        "ratio_vs_forced_response": rate / fr_rate,
    }


def all_effects_config():
    """The nonlinear preset with every effect of the model engaged (see workload 2)."""
    import softtwin as st

    cfg = st.load_config("nonlinear")
    updates = {"pumps.0.tau_leak": 60.0, "softening.tau_rec": 30.0}
    for i in range(cfg.n_fingers):
        updates[f"fingers.{i}.theta_max"] = 1.0  # the grasp target: many samples press into it
    return cfg.with_updates(updates)


def _run_batch(cfg, plan, samples: int, seed: int, chunk: int = 65536, record: bool = False):
    """A batch of sampled grippers under one command, through the engine's ``advance``."""
    from softtwin.engine.rollout import GripperState, advance
    from softtwin.model.params import GripperArrays
    from softtwin.model.uncertainty import standard_draws

    a = GripperArrays.from_config(cfg)
    cycles = np.empty((samples, a.n_fingers), dtype=np.int64)
    spread = np.zeros(samples)
    theta = None
    for lo in range(0, samples, chunk):
        hi = min(samples, lo + chunk)
        state = GripperState.initial(hi - lo, a)
        xi = standard_draws(seed, lo, hi, a.n_fingers)
        out = advance(
            a,
            xi,
            state,
            plan.w_cmd[None],
            plan.goal[None],
            cfg.dt,
            cfg.substeps,
            record=record,
            max_spread=spread[lo:hi],
        )
        cycles[lo:hi] = state.cycles
        theta = out[0]
    return cycles, spread, theta


def workload_mc_all_effects(sz: Sizes, fr_rate: float) -> dict:
    from softtwin.model.command import plan_grasp
    from softtwin.model.params import GripperArrays

    cfg = all_effects_config()
    a = GripperArrays.from_config(cfg)
    plan = plan_grasp(a, 1.0, 2 * PI, cfg.dt, release=True)
    n_t = plan.w_cmd.shape[1]
    _run_batch(cfg, plan, 256, 0)
    elapsed, (cycles, _, _) = median_time(
        lambda: _run_batch(cfg, plan, sz.mc_samples, 0), sz.repeat
    )
    steps = sz.mc_samples * a.n_fingers * n_t
    # evidence that the effects are engaged, from a recorded batch of the same trials
    _, _, theta = _run_batch(cfg, plan, 500, 0, record=True)
    k_rel = int(round(plan.t_release / cfg.dt))
    upper = np.any(theta >= a.theta_max[None, :, None] - 1e-12, axis=2).mean()
    lower = np.any(theta[:, :, k_rel:] <= 0.0, axis=2).mean()
    rate = steps / elapsed
    return {
        "config": "nonlinear preset, theta_max 1 rad, tau_leak 60 s, tau_rec 30 s",
        "command": "grasp to 1 rad at 2pi rad/s, settle, release at -2pi rad/s, settle",
        "samples": sz.mc_samples,
        "fingers": a.n_fingers,
        "steps": n_t,
        "seconds": elapsed,
        "finger_steps_per_s": rate,
        "mean_cycles_per_finger": float(cycles.mean()),
        "fraction_fingers_on_upper_stop": float(upper),
        "fraction_fingers_on_lower_stop_after_release": float(lower),
        "ratio_vs_forced_response": rate / fr_rate,
    }


# --------------------------------------------------------------------------- workloads 3, 4
_BUSY_SCRIPT = "while True:\n    pass\n"


@contextlib.contextmanager
def busy_processes(n: int):
    """``n`` CPU-bound processes beside this one (each spins one core) while inside."""
    procs = [subprocess.Popen([sys.executable, "-c", _BUSY_SCRIPT]) for _ in range(n)]
    try:
        time.sleep(0.5 if n else 0.0)  # let the scheduler see them
        yield
    finally:
        for proc in procs:
            proc.kill()
        for proc in procs:
            proc.wait()


def _vector_step_times(env_id: str, n: int, steps: int, warm: int) -> np.ndarray:
    """Wall time of each of ``steps`` steps (s) of a native vector env of ``n`` copies under
    random actions, after ``warm`` steps (an episode, so that a reset of every copy has run)."""
    import gymnasium as gym

    env = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(steps)]
        for act in actions[: min(warm, steps)]:
            env.step(act)
        for _ in range(warm - min(warm, steps)):
            env.step(actions[0])
        times = np.empty(steps)
        for k, act in enumerate(actions):
            t0 = time.perf_counter()
            env.step(act)
            times[k] = time.perf_counter() - t0
    finally:
        env.close()
    return times


def _step_summary(n: int, times: np.ndarray) -> dict:
    med = float(np.median(times))
    return {
        "env_steps_per_s": n / med,
        "median_step_s": med,
        "max_step_s": float(times.max()),
        "max_over_median": float(times.max() / med),
    }


def _single_rate(env_id: str, steps: int, repeat: int) -> float:
    import gymnasium as gym

    env = gym.make(env_id)
    try:
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(steps)]

        def loop():
            env.reset(seed=1)
            for act in actions:
                _, _, terminated, truncated, _ = env.step(act)
                if terminated or truncated:
                    env.reset()

        loop()  # warm up (compiled helpers, caches)
        elapsed, _ = median_time(loop, repeat)
    finally:
        env.close()
    return steps / elapsed


def _env_available() -> str | None:
    try:
        import gymnasium as gym

        import softtwin  # noqa: F401  (registers the environments)
        import softtwin.envs.gripper_control  # noqa: F401
        import softtwin.envs.gripper_vector  # noqa: F401

        if "softtwin/GripperControl-v0" not in gym.envs.registry:
            return "softtwin/GripperControl-v0 is not registered"
    except Exception as err:  # the environments are written separately
        return f"{type(err).__name__}: {err}"
    return None


#: Conditions of workload 3: CPU-bound processes started beside the benchmark.
LOADS = {"idle": 0, "one_busy": 1, "both_busy": 2}


def workload_vector_env(sz: Sizes) -> dict:
    reason = _env_available()
    if reason:
        return {"available": False, "reason": reason}
    n, steps, warm = sz.vec_envs, sz.vec_steps, sz.vec_warm
    res: dict = {"available": True, "num_envs": n, "steps": steps, "warm_up_steps": warm}
    for name, busy in LOADS.items():
        log(f"    {name}: {busy} CPU-bound process(es) beside ...")
        with busy_processes(busy):
            ours = _step_summary(
                n, _vector_step_times("softtwin/GripperControl-v0", n, steps, warm)
            )
            cart = _step_summary(n, _vector_step_times("CartPole-v1", n, steps, warm))
        res[name] = {
            "busy_processes": busy,
            "softtwin": ours,
            "cartpole": cart,
            "ratio_vs_cartpole": ours["env_steps_per_s"] / cart["env_steps_per_s"],
        }
    idle, both = res["idle"], res["both_busy"]
    res["both_busy_over_idle"] = {
        "softtwin": both["softtwin"]["env_steps_per_s"] / idle["softtwin"]["env_steps_per_s"],
        "cartpole": both["cartpole"]["env_steps_per_s"] / idle["cartpole"]["env_steps_per_s"],
    }
    # the headline figures of earlier runs: the quiet machine's
    res["env_steps_per_s"] = idle["softtwin"]["env_steps_per_s"]
    res["baseline_cartpole_vector_env_steps_per_s"] = idle["cartpole"]["env_steps_per_s"]
    res["ratio_vs_cartpole"] = idle["ratio_vs_cartpole"]
    return res


def workload_ppo(sz: Sizes) -> dict:
    """SB3 PPO over the native vector env (``softtwin.envs.sb3.make_vec_env``): the share of
    ``learn()``'s wall time spent in the environment's steps."""
    try:
        import stable_baselines3 as sb3
        import torch

        from softtwin.envs.sb3 import make_vec_env
    except ImportError as err:
        return {"available": False, "reason": f"{type(err).__name__}: {err}"}
    n = sz.ppo_envs
    venv = make_vec_env(n, seed=0)  # in SB3's VecMonitor, as a user gets it
    spent = [0.0, 0]

    def timed(fn):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                spent[0] += time.perf_counter() - t0
                spent[1] += 1

        return call

    # what SB3's rollout calls, VecEnv.step = step_async + step_wait, monitor included
    venv.step_async = timed(venv.step_async)
    venv.step_wait = timed(venv.step_wait)
    n_steps = 32  # 64 envs x 32 steps: SB3's default rollout of 2048 transitions
    model = sb3.PPO("MlpPolicy", venv, n_steps=n_steps, seed=0, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=sz.ppo_timesteps)
    total = time.perf_counter() - t0
    venv.close()
    return {
        "available": True,
        "num_envs": n,
        "n_steps": n_steps,
        "timesteps": int(model.num_timesteps),
        "torch_threads": torch.get_num_threads(),
        "learn_s": total,
        "env_step_s": spent[0],
        "env_step_calls": spent[1] // 2,
        "env_fraction": spent[0] / total,
    }


def workload_single_env(sz: Sizes) -> dict:
    reason = _env_available()
    if reason:
        return {"available": False, "reason": reason}
    rate = _single_rate("softtwin/GripperControl-v0", sz.single_steps, sz.repeat)
    cart = _single_rate("CartPole-v1", sz.single_steps, sz.repeat)
    return {
        "available": True,
        "steps": sz.single_steps,
        "env_steps_per_s": rate,
        "baseline_cartpole_env_steps_per_s": cart,
        "ratio_vs_cartpole": rate / cart,
    }


# --------------------------------------------------------------------------- workload 5
def _fingers_config(n_fingers: int):
    """The paper's gripper with ``n_fingers`` fingers on its one pump (alternating wn)."""
    import softtwin as st
    from softtwin.config import GripperConfig

    data = st.load_config("paper").model_dump()
    fingers = data["fingers"]
    data["fingers"] = [dict(fingers[i % len(fingers)]) for i in range(n_fingers)]
    data["name"] = f"paper-{n_fingers}-fingers"
    return GripperConfig.model_validate(data)


def _loglog_slope(x, y) -> float:
    return float(np.polyfit(np.log(np.asarray(x, float)), np.log(np.asarray(y, float)), 1)[0])


_MEMORY_SCRIPT = r"""
import json, resource, sys, numpy as np
import softtwin as st
st.monte_carlo("paper", target=1.0, speed=2 * np.pi, samples=256, seed=0)
before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
n = int(sys.argv[1])
mc = st.monte_carlo("paper", target=1.0, speed=2 * np.pi, samples=n, seed=0)
after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
print(json.dumps({"samples": n, "rss_before_kib": before, "peak_rss_kib": after,
                  "sigma_ess": mc.sigma_ess.tolist()}))
"""


def workload_scaling(sz: Sizes) -> dict:
    import softtwin as st

    cfg = st.load_config("paper")
    st.monte_carlo(cfg, target=1.0, speed=2 * PI, samples=256, seed=0)
    rows = []
    for n in sz.scale_samples:
        rep = sz.repeat if n <= 100_000 else 1
        log(f"    {n} samples ...")
        elapsed, mc = median_time(
            lambda: st.monte_carlo(cfg, target=1.0, speed=2 * PI, samples=n, seed=0), rep
        )
        n_t = int(round(mc.duration / mc.dt))
        rows.append(
            {
                "samples": n,
                "seconds": elapsed,
                "ns_per_finger_step": elapsed / (n * cfg.n_fingers * n_t) * 1e9,
            }
        )
    frows = []
    n = sz.scale_fingers_samples
    for f in sz.scale_fingers:
        cfg_f = _fingers_config(f)
        st.monte_carlo(cfg_f, target=1.0, speed=2 * PI, samples=64, seed=0)
        log(f"    {f} fingers ...")
        elapsed, mc = median_time(
            lambda: st.monte_carlo(cfg_f, target=1.0, speed=2 * PI, samples=n, seed=0), sz.repeat
        )
        n_t = int(round(mc.duration / mc.dt))
        frows.append(
            {
                "fingers": f,
                "samples": n,
                "seconds": elapsed,
                "ns_per_finger_step": elapsed / (n * f * n_t) * 1e9,
            }
        )
    big = [r for r in rows if r["samples"] >= 10_000]  # below, fixed costs still show
    big = big if len(big) >= 2 else rows
    log(f"    peak memory of {sz.memory_samples} samples (subprocess) ...")
    proc = subprocess.run(
        [sys.executable, "-c", _MEMORY_SCRIPT, str(sz.memory_samples)],
        capture_output=True,
        text=True,
        check=True,
    )
    mem = json.loads(proc.stdout.strip().splitlines()[-1])
    return {
        "against_samples": rows,
        "loglog_slope_time_vs_samples": _loglog_slope(
            [r["samples"] for r in big], [r["seconds"] for r in big]
        ),
        "against_fingers": frows,
        "loglog_slope_time_vs_fingers": _loglog_slope(
            [r["fingers"] for r in frows], [r["seconds"] for r in frows]
        ),
        "memory": {
            "samples": mem["samples"],
            "peak_rss_mb": mem["peak_rss_kib"] / 1024,
            "rss_before_mb": mem["rss_before_kib"] / 1024,
            "increase_mb": (mem["peak_rss_kib"] - mem["rss_before_kib"]) / 1024,
        },
    }


# --------------------------------------------------------------------------- workload 6
_IMPORT_SCRIPT = r"""
import sys, time
t0 = time.perf_counter()
import softtwin
t1 = time.perf_counter()
print(t1 - t0, int("numba" in sys.modules))
"""

_FIRST_CALL_SCRIPT = r"""
import time
t0 = time.perf_counter()
import numpy as np, softtwin as st
t1 = time.perf_counter()
st.monte_carlo("paper", target=1.0, speed=2 * np.pi, samples=1000, seed=0)
t2 = time.perf_counter()
st.monte_carlo("paper", target=1.0, speed=2 * np.pi, samples=1000, seed=0)
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


_FIRST_STEP_SCRIPT = r"""
import time
t0 = time.perf_counter()
import gymnasium as gym, softtwin
env = gym.make("softtwin/GripperControl-v0")
env.reset(seed=0)
env.step(env.action_space.sample())
print(time.perf_counter() - t0)
"""


def _timed_run(cmd: list[str], env: dict | None = None) -> dict:
    """Wall time of a subprocess (s), its exit status and, on failure, its last lines."""
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env)
    out = {"seconds": time.perf_counter() - t0, "returncode": proc.returncode}
    if proc.returncode:
        out["stderr_tail"] = proc.stderr.strip().splitlines()[-3:]
    return out


def cold_start(script: str | None, reproduce_args: tuple[str, ...]) -> dict:
    """First ``gym.make`` plus one step and first ``softtwin reproduce``, each a fresh process:
    with an empty numba cache (everything compiles) and after ``softtwin warmup`` filled an
    empty one (what ``make venv`` does at install time; pip users run it once)."""
    res: dict = {}
    with tempfile.TemporaryDirectory(prefix="softtwin-numba-") as root:
        caches = {k: Path(root) / k for k in ("env", "reproduce", "installed")}
        for folder in caches.values():
            folder.mkdir()
        envs = {k: dict(os.environ, NUMBA_CACHE_DIR=str(v)) for k, v in caches.items()}
        first_step = [sys.executable, "-c", _FIRST_STEP_SCRIPT]
        log("    empty cache: first gym.make + one step ...")
        res["empty_cache_first_env_step"] = _timed_run(first_step, envs["env"])
        if script is None:
            return res
        with tempfile.TemporaryDirectory(prefix="softtwin-reproduce-") as out_dir:
            reproduce = [script, "reproduce", "--out", out_dir, "-q", *reproduce_args]
            log("    empty cache: first softtwin reproduce ...")
            res["empty_cache_first_reproduce"] = _timed_run(reproduce, envs["reproduce"])
            log("    softtwin warmup into an empty cache (the install step) ...")
            res["warmup"] = _timed_run([script, "warmup", "--quiet"], envs["installed"])
            log("    after install: first gym.make + one step, first softtwin reproduce ...")
            res["installed_first_env_step"] = _timed_run(first_step, envs["installed"])
            res["installed_first_reproduce"] = _timed_run(reproduce, envs["installed"])
    res["reproduce_args"] = list(reproduce_args)
    return res


def _softtwin_script() -> str | None:
    here = Path(sys.executable).parent / "softtwin"
    return str(here) if here.exists() else shutil.which("softtwin")


def workload_startup(sz: Sizes) -> dict:
    times, numba_loaded = [], False
    for _ in range(5):
        out = subprocess.run(
            [sys.executable, "-c", _IMPORT_SCRIPT], capture_output=True, text=True, check=True
        ).stdout.split()
        times.append(float(out[0]))
        numba_loaded |= bool(int(out[1]))
    res = {"import_s": float(np.median(times)), "numba_imported_by_import": numba_loaded}
    out = subprocess.run(
        [sys.executable, "-c", _FIRST_CALL_SCRIPT], capture_output=True, text=True, check=True
    ).stdout.split()
    res["warm_cache"] = {
        "import_s": float(out[0]),
        "first_monte_carlo_1000_s": float(out[1]),
        "second_monte_carlo_1000_s": float(out[2]),
    }
    if sz.cold_cache:
        log("    first call with an empty numba cache (compiles) ...")
        with tempfile.TemporaryDirectory(prefix="softtwin-numba-") as cache:
            env = dict(os.environ, NUMBA_CACHE_DIR=cache)
            out = subprocess.run(
                [sys.executable, "-c", _FIRST_CALL_SCRIPT],
                capture_output=True,
                text=True,
                check=True,
                env=env,
            ).stdout.split()
        res["cold_cache"] = {
            "import_s": float(out[0]),
            "first_monte_carlo_1000_s": float(out[1]),
            "second_monte_carlo_1000_s": float(out[2]),
        }
    else:
        res["cold_cache"] = None
    script = _softtwin_script()
    res["cold_start"] = cold_start(script, sz.reproduce_args) if sz.cold_cache else None
    if script is None:
        res["reproduce"] = {"available": False, "reason": "softtwin console script not found"}
    else:
        log("    softtwin reproduce ...")
        with tempfile.TemporaryDirectory(prefix="softtwin-reproduce-") as out_dir:
            cmd = [script, "reproduce", "--out", out_dir, "-q", *sz.reproduce_args]
            t0 = time.perf_counter()
            proc = subprocess.run(cmd, capture_output=True, text=True)
            elapsed = time.perf_counter() - t0
        res["reproduce"] = {
            "available": proc.returncode == 0,
            "args": list(sz.reproduce_args),
            "seconds": elapsed,
            "returncode": proc.returncode,
        }
        if proc.returncode:
            res["reproduce"]["stderr_tail"] = proc.stderr.strip().splitlines()[-3:]
    return res


# --------------------------------------------------------------------------- report
# --------------------------------------------------------------------------- workload 7
def workload_grasp(sz: Sizes) -> dict:
    """Grasp prediction (issue 6): ``grasp_success`` of a 60 mm, 50 g cylinder on the paper
    preset with ``grasp_samples`` sampled grippers, at the fastest and the slowest search speed
    (the slow close lasts longer), after a warm-up call that compiles the contact kernel."""
    from softtwin.grasp import grasp_success

    obj = {"kind": "cylinder", "radius": 0.03, "mass": 0.05, "mu": 0.5}
    t0 = time.perf_counter()
    grasp_success("paper", obj=obj, speed=2 * PI, samples=2, seed=0)
    warm = time.perf_counter() - t0
    out = {"samples": sz.grasp_samples, "object": obj, "first_call_s": warm, "speeds": []}
    for v in (2 * PI, PI / 3):
        secs, res = median_time(
            lambda v=v: grasp_success("paper", obj=obj, speed=v, samples=sz.grasp_samples, seed=0),
            sz.repeat,
        )
        out["speeds"].append(
            {
                "speed": v,
                "seconds": secs,
                "success_rate": res.success_rate,
                "samples_per_s": sz.grasp_samples / secs,
            }
        )
    return out


# --------------------------------------------------------------------------- workload 8
def _render_rates(env_id: str, frames: int, repeat: int) -> dict:
    """Frames per second of ``render()`` alone, of a step and a render per frame, and steps per
    second without rendering, at 400 x 400, the same random actions in each."""
    import gymnasium as gym

    env = gym.make(env_id, render_mode="rgb_array", render_width=400, render_height=400)
    try:
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(frames)]
        env.reset(seed=0)
        first = env.render()  # warm up (fonts, compiled helpers)

        def renders():
            for _ in range(frames):
                env.render()

        def episode(draw: bool):
            env.reset(seed=1)
            for act in actions:
                _, _, terminated, truncated, _ = env.step(act)
                if draw:
                    env.render()
                if terminated or truncated:
                    env.reset()

        t_render, _ = median_time(renders, repeat)
        t_both, _ = median_time(lambda: episode(True), repeat)
        t_steps, _ = median_time(lambda: episode(False), repeat)
    finally:
        env.close()
    return {
        "frames": frames,
        "frame_shape": list(first.shape),
        "render_frames_per_s": frames / t_render,
        "step_and_render_frames_per_s": frames / t_both,
        "steps_per_s_without_render": frames / t_steps,
        "render_share_of_recorded_step": 1.0 - t_steps / t_both,
    }


def workload_render(sz: Sizes) -> dict:
    """Rendering (issue 16): GripperControl's Pillow frames at 400 x 400, and Grasp's
    frames on a tenth of the frames."""
    reason = _env_available()
    if reason:
        return {"available": False, "reason": reason}
    out = {"available": True, "width": 400, "height": 400}
    out["gripper_control"] = _render_rates(
        "softtwin/GripperControl-v0", sz.render_frames, sz.repeat
    )
    out["grasp"] = _render_rates("softtwin/Grasp-v0", max(10, sz.render_frames // 10), 1)
    return out


def _fmt(x: float) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    ax = abs(x)
    if ax >= 1e4 or (ax and ax < 1e-2):
        return f"{x:.3g}"
    return f"{x:.3g}" if ax < 100 else f"{x:.0f}"


def table_rows(results: dict) -> list[dict]:
    """One row per figure: workload, what, measured, unit, baseline, ratio, target, met."""
    rows = []

    def row(wid, what, value, unit, baseline=None, ratio=None, target=None, higher=True):
        met, op = None, None
        if target is not None:
            x = ratio if ratio is not None else value
            op = ">=" if higher else "<="
            met = bool(x >= target) if higher else bool(x <= target)
        rows.append(
            {
                "workload": wid,
                "what": what,
                "measured": value,
                "unit": unit,
                "baseline": baseline,
                "ratio": ratio,
                "target": target,
                "target_op": op,
                "met": met,
            }
        )

    w = results.get("1")
    if w:
        fr, ivp = w["baseline_forced_response"], w["baseline_solve_ivp"]
        what = (
            f"MC linear, exact steps, {w['samples']} x {w['fingers']} fingers x {w['steps']} steps"
        )
        row(
            1,
            what,
            w["finger_steps_per_s"],
            "finger-steps/s",
            target=TARGETS["mc_linear_finger_steps_per_s"],
        )
        row(
            1,
            "  vs forced_response loop",
            w["finger_steps_per_s"],
            "finger-steps/s",
            fr["finger_steps_per_s"],
            w["ratio_vs_forced_response"],
            TARGETS["mc_linear_vs_forced_response"],
        )
        row(
            1,
            f"  vs solve_ivp loop ({ivp['samples']} samples)",
            w["finger_steps_per_s"],
            "finger-steps/s",
            ivp["finger_steps_per_s"],
            w["ratio_vs_solve_ivp"],
        )
        row(
            1,
            f"  RK4 path ({w['rk4']['substeps']} substeps), vs forced_response",
            w["rk4"]["finger_steps_per_s"],
            "finger-steps/s",
            fr["finger_steps_per_s"],
            w["rk4_ratio_vs_forced_response"],
        )
    w = results.get("2")
    if w:
        row(
            2,
            f"MC every effect on, {w['samples']} x {w['fingers']} x {w['steps']}",
            w["finger_steps_per_s"],
            "finger-steps/s",
            results["1"]["baseline_forced_response"]["finger_steps_per_s"]
            if "1" in results
            else None,
            w["ratio_vs_forced_response"],
            TARGETS["mc_all_effects_vs_forced_response"],
        )
    w = results.get("3")
    if w:
        if w["available"]:
            for name in LOADS:
                c = w[name]
                label = {
                    "idle": "no other load",
                    "one_busy": "1 CPU-bound process beside",
                    "both_busy": "2 CPU-bound processes beside",
                }[name]
                row(
                    3,
                    f"vector env, {w['num_envs']} copies, median step, {label}",
                    c["softtwin"]["env_steps_per_s"],
                    "env-steps/s",
                    c["cartpole"]["env_steps_per_s"],
                    c["ratio_vs_cartpole"],
                    TARGETS["vector_env_one_busy_vs_cartpole"] if name == "one_busy" else None,
                )
                cart_max = _fmt(c["cartpole"]["max_over_median"])
                row(
                    3,
                    f"  slowest step / median ({name}; CartPole {cart_max})",
                    c["softtwin"]["max_over_median"],
                    "",
                    target=TARGETS["vector_env_max_over_median"] if name == "one_busy" else None,
                    higher=False,
                )
            d = w["both_busy_over_idle"]
            row(
                3,
                "  both cores busy / idle, against CartPole's",
                d["softtwin"],
                "",
                d["cartpole"],
                d["softtwin"] / d["cartpole"],
                1.0,
            )
        else:
            row(3, f"vector env: not available ({w['reason'][:60]})", None, "")
    w = results.get("4")
    if w:
        if w["available"]:
            row(
                4,
                "single env via gymnasium.make",
                w["env_steps_per_s"],
                "env-steps/s",
                w["baseline_cartpole_env_steps_per_s"],
                w["ratio_vs_cartpole"],
                TARGETS["single_env_vs_cartpole"],
            )
        else:
            row(4, f"single env: not available ({w['reason'][:60]})", None, "")
    w = results.get("5")
    if w:
        for r in w["against_samples"]:
            row(5, f"MC {r['samples']} samples", r["seconds"], "s")
        row(5, "  slope of log time vs log samples", w["loglog_slope_time_vs_samples"], "")
        for r in w["against_fingers"]:
            row(5, f"MC {r['samples']} samples, {r['fingers']} fingers", r["seconds"], "s")
        row(5, "  slope of log time vs log fingers", w["loglog_slope_time_vs_fingers"], "")
        m = w["memory"]
        row(
            5,
            f"peak memory, MC {m['samples']} samples (summaries)",
            m["peak_rss_mb"],
            "MB",
            target=TARGETS["memory_peak_mb"],
            higher=False,
        )
    w = results.get("6")
    if w:
        row(6, "import softtwin", w["import_s"], "s", target=TARGETS["import_s"], higher=False)
        if w.get("cold_cache"):
            row(
                6,
                "first MC call, cold numba cache (compiles)",
                w["cold_cache"]["first_monte_carlo_1000_s"],
                "s",
            )
        row(6, "first MC call, warm cache", w["warm_cache"]["first_monte_carlo_1000_s"], "s")
        cs = w.get("cold_start")
        if cs:
            row(
                6,
                "first gym.make + step, empty numba cache",
                cs["empty_cache_first_env_step"]["seconds"],
                "s",
            )
            if "installed_first_env_step" in cs:
                row(
                    6,
                    "first softtwin reproduce, empty numba cache",
                    cs["empty_cache_first_reproduce"]["seconds"],
                    "s",
                )
                row(6, "softtwin warmup (install step), empty cache", cs["warmup"]["seconds"], "s")
                row(
                    6,
                    "first gym.make + step after install (warmup)",
                    cs["installed_first_env_step"]["seconds"],
                    "s",
                    target=TARGETS["first_env_step_s"],
                    higher=False,
                )
                row(
                    6,
                    "first softtwin reproduce after install (warmup)",
                    cs["installed_first_reproduce"]["seconds"],
                    "s",
                    target=TARGETS["first_reproduce_s"],
                    higher=False,
                )
        rep = w["reproduce"]
        if rep.get("available"):
            extra = " " + " ".join(rep["args"]) if rep["args"] else ""
            row(6, f"softtwin reproduce{extra}, warm cache", rep["seconds"], "s")
        else:
            row(6, "softtwin reproduce: not available", None, "")
    w = results.get("7")
    if w:
        for r in w["speeds"]:
            label = "2pi" if abs(r["speed"] - 2 * PI) < 1e-9 else "pi/3"
            target = TARGETS["grasp_500_s"] if w["samples"] == 500 else None
            row(
                7,
                f"grasp prediction, {w['samples']} samples at {label}",
                r["seconds"],
                "s",
                target=target,
                higher=False,
            )
    w = results.get("8")
    if w:
        if w["available"]:
            g = w["gripper_control"]
            row(
                8,
                "GripperControl render() at 400 x 400",
                g["render_frames_per_s"],
                "frames/s",
                target=TARGETS["render_frames_per_s"],
            )
            row(
                8,
                "  step + render per frame, against steps alone",
                g["step_and_render_frames_per_s"],
                "frames/s",
                g["steps_per_s_without_render"],
                g["step_and_render_frames_per_s"] / g["steps_per_s_without_render"],
            )
            row(
                8,
                "Grasp render() at 400 x 400",
                w["grasp"]["render_frames_per_s"],
                "frames/s",
            )
        else:
            row(8, f"rendering: not available ({w['reason'][:60]})", None, "")
    w = results.get("9")
    if w:
        if w["available"]:
            row(
                9,
                f"SB3 PPO, {w['num_envs']} envs, share of learn() in env steps",
                w["env_fraction"],
                "",
                target=TARGETS["ppo_env_fraction"],
                higher=False,
            )
        else:
            row(9, f"SB3 PPO: not available ({w['reason'][:60]})", None, "")
    w = results.get("10")
    if w:
        if w["available"]:
            row(
                10,
                f"MC physical tier, {w['samples']} x {w['fingers']} x {w['steps']}",
                w["finger_steps_per_s"],
                "finger-steps/s",
                results["1"]["baseline_forced_response"]["finger_steps_per_s"]
                if "1" in results
                else None,
                w["ratio_vs_forced_response"],
                TARGETS["mc_physical_vs_forced_response"],
            )
        else:
            row(10, f"MC physical tier: not available ({w['reason'][:60]})", None, "")
    return rows


def markdown(rows: list[dict]) -> str:
    head = "| # | workload | measured | unit | baseline (same run) | ratio | target | met |"
    lines = [head, "|---|---|---:|---|---:|---:|---:|---|"]
    for r in rows:
        met = "" if r["met"] is None else ("yes" if r["met"] else "no")
        tgt = ""
        if r["target"] is not None:
            tgt = f"{r['target_op']} {_fmt(r['target'])}" + ("x" if r["ratio"] is not None else "")
        ratio = "" if r["ratio"] is None else _fmt(r["ratio"]) + "x"
        base = "" if r["baseline"] is None else _fmt(r["baseline"])
        val = "n/a" if r["measured"] is None else _fmt(r["measured"])
        lines.append(
            f"| {r['workload']} | {r['what']} | {val} | {r['unit']} | {base} | {ratio} "
            f"| {tgt} | {met} |"
        )
    return "\n".join(lines)


WORKLOADS = {
    "1": ("Monte Carlo, linear (paper preset)", workload_mc_linear),
    "2": ("Monte Carlo, every effect on", workload_mc_all_effects),
    "3": ("native vector environment", workload_vector_env),
    "4": ("single environment", workload_single_env),
    "5": ("scaling and memory", workload_scaling),
    "6": ("start-up", workload_startup),
    "7": ("grasp prediction", workload_grasp),
    "8": ("rendering", workload_render),
    "9": ("SB3 PPO over the native vector env", workload_ppo),
    "10": ("Monte Carlo, physical tier", workload_mc_physical),
}


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit status 2
        print(f"run.py: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def parse_args(argv=None) -> argparse.Namespace:
    p = _Parser(
        description=__doc__.split("\n\n")[0], formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout")
    p.add_argument("--output", type=Path, help="also write the results (JSON) to this file")
    p.add_argument("--only", default="", help="comma-separated workload numbers, e.g. 1,3")
    p.add_argument("--threads", type=int, help="threads of the engine (default: all CPUs)")
    args = p.parse_args(argv)
    only = [w.strip() for w in args.only.split(",") if w.strip()]
    bad = [w for w in only if w not in WORKLOADS]
    if bad:
        p.error(
            f"--only {args.only!r}: unknown workload(s) {', '.join(bad)}; "
            f"allowed 1..{len(WORKLOADS)}"
        )
    args.only = only or list(WORKLOADS)
    if args.output is not None and not args.output.parent.is_dir():
        p.error(f"--output {args.output}: folder {args.output.parent} does not exist")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    import softtwin as st

    if args.threads is not None:
        try:
            st.set_num_threads(args.threads)
        except ValueError as err:
            print(f"run.py: error: --threads {args.threads}: {err}", file=sys.stderr)
            return 2
    sz = QUICK if args.quick else FULL
    t_start = time.perf_counter()
    results: dict = {}
    for wid in args.only:
        name, fn = WORKLOADS[wid]
        log(f"[{wid}] {name} ...")
        t0 = time.perf_counter()
        if wid in ("2", "10"):
            fr = (
                results["1"]["baseline_forced_response"]["finger_steps_per_s"]
                if "1" in results
                else forced_response_rate_only(sz)
            )
            results[wid] = fn(sz, fr)
        else:
            results[wid] = fn(sz)
        results[wid]["wall_s"] = time.perf_counter() - t0
    rows = table_rows(results)
    doc = {
        "suite": "softtwin benchmarks (issue 7): benchmarks/run.py",
        "mode": "quick" if args.quick else "full",
        "date": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "machine": machine(),
        "load_average_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "elapsed_s": time.perf_counter() - t_start,
        "targets": TARGETS,
        "workloads": results,
        "table": rows,
    }
    if args.output is not None:
        from softtwin.io import write_json_atomic

        write_json_atomic(args.output, _jsonable(doc))
        log(f"results written to {args.output}")
    if args.json:
        print(json.dumps(_jsonable(doc), indent=2))
    else:
        m = doc["machine"]
        print(
            f"softtwin benchmarks ({doc['mode']}), {m['cpu']}, {m['usable_cpus']} CPUs, "
            f"{m['softtwin_threads']} engine threads, load average "
            f"{', '.join(f'{x:.1f}' for x in m['load_average_at_start'] or [])} at start; "
            f"{doc['elapsed_s']:.0f} s in all\n"
        )
        print(markdown(rows))
    return 0


def forced_response_rate_only(sz: Sizes) -> float:
    """The forced_response baseline alone (when workload 2 runs without workload 1)."""
    import softtwin as st

    cfg = st.load_config("paper")
    mc = st.monte_carlo(cfg, target=1.0, speed=2 * PI, samples=sz.fr_samples, seed=0)
    t, u = _trial_inputs(cfg, 1.0, 2 * PI)
    return forced_response_loop(cfg, mc, t, u, sz.fr_samples)["finger_steps_per_s"]


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (np.floating, float)):
        return float(obj) if math.isfinite(obj) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


if __name__ == "__main__":
    sys.exit(main())
