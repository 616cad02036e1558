"""The paper's speed-selection MDP as a Gymnasium environment, ``softtwin/SpeedSelection-v0``.

The id is registered on ``import softtwin``. Without that import, the module prefix form
``gymnasium.make("softtwin:softtwin/SpeedSelection-v0")`` imports softtwin first and then makes
the environment (Gymnasium's ``module:id`` form).
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softtwin.checks import whole_number
from softtwin.config import ConfigError, GripperConfig
from softtwin.envs.gripper_control import check_render_mode, check_render_size
from softtwin.envs.inputs import no_options
from softtwin.model.command import check_speed, check_target
from softtwin.sim import Gripper

__all__ = ["SpeedSelectionEnv", "DEFAULT_SIGMA_EDGES", "COMBINE", "DECISION_DT", "sigma_levels"]

#: Default bin edges of sigma(e_ss) per finger, rad: levels 0..3 are
#: [0, 0.07), [0.07, 0.09), [0.09, 0.11), [0.11, inf). On the paper preset the fast speeds
#: (5pi/3, 2pi) give about 0.06 rad, pi/3 about 0.11 rad (128 trials).
DEFAULT_SIGMA_EDGES = (0.07, 0.09, 0.11)

#: How the per-finger sigmas combine into one uncertainty: the reward is minus this.
COMBINE = {"mean": np.mean, "max": np.max}

#: ``dt`` of the environment, s: a step is one decision (a whole grasp, measured by Monte
#: Carlo), not a slice of simulated time, so a recorded video shows each decision for 1 s.
DECISION_DT = 1.0


def sigma_levels(sigma, edges) -> np.ndarray:
    """Uncertainty level of each finger: the number of ``edges`` at or below its sigma.

    Parameters
    ----------
    sigma : array_like
        sigma(e_ss) per finger, rad.
    edges : array_like
        Strictly increasing bin edges, rad.

    Returns
    -------
    numpy.ndarray
        int64 levels, 0 .. len(edges).

    Examples
    --------
    >>> sigma_levels([0.05, 0.1], (0.07, 0.09, 0.11)).tolist()
    [0, 2]
    """
    return np.searchsorted(
        np.asarray(edges, dtype=float), np.asarray(sigma, dtype=float), side="right"
    ).astype(np.int64)


class SpeedSelectionEnv(gym.Env):
    """Choose the motor speed of a grasp so that the fingers' steady-state errors vary least.

    ## Description
    The paper's reinforcement-learning problem (Sec. III-B): one pump drives all fingers, and
    the uncertainty of the soft fingers grows at low motion speed. Each step commands one grasp
    at the chosen speed and measures it with a batch of Monte Carlo trials
    (:func:`softtwin.monte_carlo`, ``samples`` trials on the configured gripper): per finger
    the standard deviation sigma(e_ss) of the steady-state error e_ss = target - final angle.

    ## Action Space
    ``Discrete(len(speeds))``: action ``k`` runs the grasp at ``speeds[k]`` rad/s. Default
    speeds: the speeds of the config's uncertainty table that the pumps can reach (paper
    preset: pi/3, 2pi/3, pi, 4pi/3, 5pi/3, 2pi).

    ## Observation Space
    ``MultiDiscrete([n_levels + 1] * n_fingers)``, one uncertainty level per finger:

    | value            | meaning                                                        |
    |------------------|----------------------------------------------------------------|
    | 0 .. n_levels-1  | sigma(e_ss) of that finger in the last step, binned by         |
    |                  | ``sigma_edges``: level k is ``edges[k-1] <= sigma < edges[k]`` |
    | n_levels         | not measured yet (only the observation returned by ``reset``)  |

    with ``n_levels = len(sigma_edges) + 1``; default edges 0.07, 0.09, 0.11 rad.

    ## Rewards
    ``r = -combine(sigma(e_ss) per finger)`` in rad, ``combine`` "mean" (default) or "max".
    ``info`` holds ``speed`` (rad/s), ``sigma_ess`` and ``mean_ess`` per finger (rad),
    ``uncertainty`` (the combined sigma, rad) and ``reward_terms`` ({"uncertainty": r}).

    ## Starting State
    Every finger at level ``n_levels`` (not measured). The gripper does not age: every step
    evaluates the same (fresh or given) gripper.

    ## Episode End
    - Termination: never (``terminated`` is always False).
    - Truncation: after ``max_episode_steps`` steps (10 at registration).

    ## Arguments
    ``gymnasium.make("softtwin/SpeedSelection-v0", config="paper", speeds=None, samples=128,
    target=None, sigma_edges=None, combine="mean", render_mode=None, render_width=400,
    render_height=400)``

    | argument      | meaning                                                                 |
    |---------------|-------------------------------------------------------------------------|
    | `config`      | preset name, path to a .toml, a ``GripperConfig`` or a ``Gripper``      |
    | `speeds`      | motor speeds of the actions, rad/s, each in (0, max_speed]              |
    | `samples`     | Monte Carlo trials per step (>= 2; default 128)                         |
    | `target`      | grasp target, rad (default: the config's ``default_target``)            |
    | `sigma_edges` | strictly increasing bin edges of sigma, rad (default: 0.07, 0.09, 0.11) |
    | `combine`     | "mean" or "max" over fingers                                            |
    | `render_mode` | None or "rgb_array"                                                     |
    | `render_width`, `render_height` | frame size, pixels, 1..4096 (default 400 x 400)       |

    Seeding: ``reset(seed=...)`` seeds ``self.np_random``; each step draws the seed of its
    Monte Carlo batch from it, so a seed fixes the whole trajectory for a given action sequence.

    Rendering (``render_mode="rgb_array"``): one bar per finger, the sigma(e_ss) of the last
    step (rad) in the finger's colour, over the grey level edges, with the speed and the reward
    written above; before the first step, the bars are absent and the text says so.
    ``env.unwrapped.dt`` is ``DECISION_DT`` (1 s): a step is a decision, not simulated time, so
    ``metadata["render_fps"]`` is 1 and a video shows each decision for a second. Without
    ``import softtwin``, ``gymnasium.make("softtwin:softtwin/SpeedSelection-v0")`` imports the
    package.

    ## Version History
    - v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1.0 / DECISION_DT}

    def __init__(
        self,
        config: str | Path | GripperConfig | Gripper = "paper",
        speeds=None,
        samples: int = 128,
        target=None,
        sigma_edges=None,
        combine: str = "mean",
        render_mode: str | None = None,
        render_width: int = 400,
        render_height: int = 400,
    ):
        super().__init__()
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_size = check_render_size(render_width, render_height)
        self.gripper = config if isinstance(config, Gripper) else Gripper(config)
        arrays = self.gripper.arrays
        if speeds is None:
            vmax = float(arrays.max_speed.min())
            speeds = [float(v) for v in arrays.table_speed if v <= vmax * (1 + 1e-12)]
            if not speeds:
                raise ConfigError(
                    "speeds: no speed of the uncertainty table is within max_speed; "
                    "give speeds explicitly"
                )
        speeds = np.atleast_1d(np.asarray(speeds, dtype=float))
        if speeds.ndim != 1 or speeds.size < 1:
            raise ConfigError("speeds: give a non-empty list of speeds, rad/s")
        for k, v in enumerate(speeds):
            check_speed(arrays, float(v), name=f"speeds[{k}]")
        samples = whole_number(samples, "samples", low=2)
        edges = np.asarray(DEFAULT_SIGMA_EDGES if sigma_edges is None else sigma_edges, float)
        if edges.ndim != 1 or edges.size < 1 or not np.all(np.isfinite(edges)):
            raise ConfigError("sigma_edges: give a non-empty list of finite edges, rad")
        if np.any(edges <= 0) or np.any(np.diff(edges) <= 0):
            raise ConfigError(
                f"sigma_edges = {edges.tolist()}: must be > 0 and strictly increasing"
            )
        if combine not in COMBINE:
            raise ConfigError(f"combine = {combine!r}: allowed {', '.join(COMBINE)}")
        self.speeds = speeds
        self.samples = samples
        self.target = target
        self.sigma_edges = edges
        self.combine = combine
        self.n_levels = edges.size + 1
        n_f = arrays.n_fingers
        self.action_space = spaces.Discrete(speeds.size)
        self.observation_space = spaces.MultiDiscrete(np.full(n_f, self.n_levels + 1, np.int64))
        self._unmeasured = np.full(n_f, self.n_levels, dtype=np.int64)
        self._last: dict | None = None  # info of the last step, drawn by render()
        # a bad target fails here, at make(), not in the middle of an episode
        check_target(arrays, self.gripper.config.default_target if target is None else target)

    def reset(self, *, seed=None, options=None):
        no_options(options, "SpeedSelectionEnv")
        super().reset(seed=seed)
        self._last = None
        return self._unmeasured.copy(), {}

    def step(self, action):
        if isinstance(action, (bool, np.bool_)) or not self.action_space.contains(action):
            raise ValueError(f"action = {action!r}: allowed 0..{self.speeds.size - 1}")
        speed = float(self.speeds[int(action)])
        mc_seed = int(self.np_random.integers(0, 2**63 - 1))
        mc = self.gripper.monte_carlo(
            target=self.target, speed=speed, samples=self.samples, seed=mc_seed
        )
        sigma = mc.sigma_ess
        uncertainty = float(COMBINE[self.combine](sigma))
        reward = -uncertainty
        obs = sigma_levels(sigma, self.sigma_edges)
        info = {
            "speed": speed,
            "sigma_ess": sigma,
            "mean_ess": mc.mean_ess,
            "uncertainty": uncertainty,
            "mc_seed": mc_seed,
            "reward_terms": {"uncertainty": reward},
        }
        self._last = info
        return obs, reward, False, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("SpeedSelectionEnv.render() without a render_mode; give one to make()")
            return None
        from PIL import Image, ImageDraw

        from softtwin.plotting.drawing import PUMP_COLOURS, monospace_font

        w, h = self.render_size
        image = Image.new("RGB", (w, h), (255, 255, 255))
        pen = ImageDraw.Draw(image)
        size = max(6, round(11 * min(w, h) / 400))
        font = monospace_font(size)
        last = self._last
        if last is None:
            text = "not measured yet"
        else:
            text = f"speed {last['speed']:.3f} rad/s | reward {-last['uncertainty']:.4f} rad"
        for k, line in enumerate((text, "sigma(e_ss) per finger, rad; grey: level edges")):
            x = (w - pen.textlength(line, font=font)) / 2
            pen.text((x, 0.02 * h + k * size * 1.3), line, (0, 0, 0), font)
        # sigma axis: 0 at the bottom, 1.5 times the top edge at the top
        top, bottom, left, right = 0.15 * h, 0.95 * h, 0.08 * w, 0.92 * w
        scale = (bottom - top) / (1.5 * float(self.sigma_edges[-1]))
        for edge in self.sigma_edges:
            y = bottom - float(edge) * scale
            pen.line((left, y, right, y), fill=(170, 170, 170), width=1)
        pen.line((left, bottom, right, bottom), fill=(64, 64, 64), width=2)
        if last is not None:
            sigma = np.asarray(last["sigma_ess"], dtype=float)
            slot = (right - left) / sigma.size
            for i, value in enumerate(sigma):
                y = bottom - min(float(value) * scale, bottom - top)
                x0 = left + (i + 0.2) * slot
                colour = PUMP_COLOURS[i % len(PUMP_COLOURS)]
                pen.rectangle((x0, y, x0 + 0.6 * slot, bottom), fill=colour)
        return np.asarray(image)

    @property
    def dt(self) -> float:
        """Time a step stands for, s: ``DECISION_DT`` (a step is one decision)."""
        return DECISION_DT
