"""Generate the SYNTHETIC example logs of ``softtwin identify`` (examples/data/synthetic_*.csv).

The logs are simulated by the twin itself from a known "true" gripper (the paper's gripper with
changed numbers, below), through a sensor model: angle delay, noise and quantisation, pressure
noise and quantisation, a quantised motor-speed log. They are not measurements of a real
gripper; every file says so in its first line. Because the truth is known, the example shows
how close identification gets:

    python examples/make_sysid_data.py                      # writes examples/data/
    softtwin identify examples/data --out fitted.toml --report report --holdout 0.25

Files written:

- ``synthetic_steps_slow.csv``: 6 grasp-release trials at pi/3 rad/s (one file, ``trial`` column)
- ``synthetic_steps_fast.csv``: 6 grasp-release trials at 2pi rad/s
- ``synthetic_large.csv``: one slow large-amplitude trial (about 1.5 rad: informs k2, k3)
- ``synthetic_cyclic.csv``: a 40-cycle run with a long rest (informs softening and recovery)

Each trial is one sampled trial of the twin (its own draw of zeta and wn, as in Monte Carlo),
so the repeated trials scatter as the true speed-to-spread table says.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from softtwin.config import GripperConfig, load_config
from softtwin.sysid.synthetic import (
    SensorModel,
    cyclic_profile,
    step_profile,
    synthesize,
    trials_table,
    write_csv,
)

#: The true gripper: the paper preset with these values changed.
TRUTH = {
    "name": "synthetic-truth",
    "pumps.0.B": 11.4,
    "fingers.0.wn": 1.82,
    "fingers.0.zeta_load": 0.66,
    "fingers.0.zeta_unload": 0.84,
    "fingers.0.G": 0.0133,
    "fingers.0.k3": 0.06,
    "fingers.0.spread_scale": 0.85,
    "fingers.1.wn": 1.68,
    "fingers.1.zeta_load": 0.74,
    "fingers.1.zeta_unload": 0.88,
    "fingers.1.G": 0.0121,
    "fingers.1.k3": 0.04,
    "fingers.1.spread_scale": 1.15,
    "uncertainty.speeds": [math.pi / 3, 2 * math.pi],
    "uncertainty.sigma_zeta": [0.10, 0.045],
    "uncertainty.sigma_wn": [0.09, 0.05],
    "softening.d_inf": 0.18,
    "softening.N_c": 12.0,
    "softening.tau_rec": 150.0,
}


@dataclass
class Args:
    out: Path = Path(__file__).resolve().parent / "data"
    """Folder the CSV files are written to (created if missing)."""
    seed: int = 2024
    """Root seed: parameter draws and sensor noise of every trial derive from it."""
    repeats: int = 6
    """Trials per speed in the step files."""
    speeds: tuple[float, ...] = (math.pi / 3, 2 * math.pi)
    """Motor speeds of the step files, rad/s."""
    travel: float = 7.0
    """Motor travel of a grasp, rad (about 1 rad of bending)."""
    step_dt: float = 0.05
    """Logging interval of the step trials, s."""
    hold: float = 6.0
    """Hold after each inflation, and rest after each deflation, s."""
    large_travel: float = 11.0
    """Travel of the large-amplitude trial, rad."""
    large_speed: float = math.pi / 4
    """Speed of the large-amplitude trial, rad/s."""
    cycles: int = 40
    """Cycles of the cyclic run."""
    cyclic_dt: float = 0.1
    """Logging interval of the cyclic run, s."""
    cyclic_hold: float = 4.0
    """Hold of each cycle, s."""
    cyclic_rest: float = 2.0
    """Rest after each cycle, s."""
    long_rest: float = 150.0
    """Extra rest before cycle ``rest_before``, s (informs recovery)."""
    rest_before: int = 30
    """Cycle the long rest comes before."""
    sensor: SensorModel = field(default_factory=SensorModel)
    """Sensor model (angle delay 0.03 s, noise 0.004 rad, 12-bit quantisation, ...)."""


def true_config() -> GripperConfig:
    """The known gripper the synthetic logs come from."""
    return load_config("paper").with_updates(TRUTH)


def main(args: Args) -> list[Path]:
    cfg = true_config()
    root = np.random.SeedSequence(args.seed)
    draws, noises = root.spawn(2)
    draw_seeds = iter(draws.spawn(1000))
    noise_seeds = iter(noises.spawn(1000))
    args.out.mkdir(parents=True, exist_ok=True)
    written = []
    start = time.perf_counter()

    def trial(profile, dt):
        return synthesize(
            cfg,
            profile,
            dt,
            seed=next(draw_seeds),
            noise_seed=next(noise_seeds),
            sensor=args.sensor,
        )

    for name, v in zip(("slow", "fast"), args.speeds):
        profile = step_profile(v, args.travel, args.step_dt, hold=args.hold, rest=args.hold)
        table = trials_table([trial(profile, args.step_dt) for _ in range(args.repeats)])
        path = args.out / f"synthetic_steps_{name}.csv"
        write_csv(
            path,
            table,
            [
                f"{args.repeats} grasp-release trials at {v:.6g} rad/s, logged "
                f"every {args.step_dt} s"
            ],
        )
        written.append(path)
    profile = step_profile(
        args.large_speed, args.large_travel, args.step_dt, hold=args.hold, rest=args.hold
    )
    path = args.out / "synthetic_large.csv"
    write_csv(
        path,
        trial(profile, args.step_dt),
        [f"large-amplitude trial at {args.large_speed:.6g} rad/s"],
    )
    written.append(path)
    profile = cyclic_profile(
        2 * math.pi,
        args.travel,
        args.cyclic_dt,
        cycles=args.cycles,
        hold=args.cyclic_hold,
        rest=args.cyclic_rest,
        pauses={args.rest_before: args.long_rest},
    )
    path = args.out / "synthetic_cyclic.csv"
    write_csv(
        path,
        trial(profile, args.cyclic_dt),
        [
            f"{args.cycles}-cycle run at 2pi rad/s with a {args.long_rest:g} s rest before "
            f"cycle {args.rest_before}, logged every {args.cyclic_dt} s"
        ],
    )
    written.append(path)
    elapsed = time.perf_counter() - start
    print(f"wrote {len(written)} SYNTHETIC files to {args.out} in {elapsed:.2f} s")
    for k, v in TRUTH.items():
        print(f"  true {k} = {v}")
    return written


if __name__ == "__main__":
    main(Args())
