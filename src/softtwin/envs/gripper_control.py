"""``softtwin/GripperControl-v0``: continuous motor-speed control of a soft gripper.

The id is registered on ``import softtwin``. Without that import, the module prefix form
``gymnasium.make("softtwin:softtwin/GripperControl-v0")`` imports softtwin first and then makes
the environment (Gymnasium's ``module:id`` form; rl-zoo's ``--gym-packages softtwin`` does the
same).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softtwin.checks import whole_number
from softtwin.config import GripperConfig
from softtwin.envs.inputs import checked_action, checked_target_option
from softtwin.envs.kernels import F_TERMINATED, V_REWARD, StepArrays, step_info
from softtwin.envs.physical import make_batch
from softtwin.envs.settings import make_settings, reset_options
from softtwin.plotting.drawing import has_display

__all__ = [
    "GripperControlEnv",
    "RENDER_MODES",
    "RENDER_FPS",
    "MAX_RENDER_PX",
    "check_render_mode",
    "check_render_size",
    "new_drawing",
]

#: Render modes of this machine: "human" only where a window can be opened.
RENDER_MODES = ["rgb_array", "human"] if has_display() else ["rgb_array"]
#: Frames per second at the default control period (0.05 s); an instance's
#: ``metadata["render_fps"]`` is 1 / its control period, so that videos play at real speed.
RENDER_FPS = 20
#: Largest width or height of a rendered frame, pixels.
MAX_RENDER_PX = 4096


class GripperControlEnv(gym.Env):
    """Drive the pump motor(s) of a soft gripper so that every finger reaches its target.

    ## Description

    One or more soft pneumatic fingers are inflated by motor-driven syringe pumps; with fewer
    pumps than fingers the gripper is underactuated (the paper preset: two fingers of different
    stiffness on one pump). Each step the agent sets the speed of every pump motor for one
    control period; the twin (:func:`softtwin.engine.rollout.advance`, the same kernel as
    :func:`softtwin.simulate`) integrates the pressure, the fingers, their load/unload hysteresis,
    softening and the speed-dependent parameter spread. This is the step the source paper (Yang
    & Lin, Secs. IV-C and V-A) names after its discrete speed choice: learning the input command
    itself, with function approximation.

    ## Action Space

    ``Box(-1, 1, (n_pumps,), float32)``: action ``a_j`` runs motor ``j`` at
    ``w_j = a_j * max_speed_j`` rad/s for the whole control period (zero-order hold); a motor
    stops at the ends of its stroke [0, stroke]. An action outside the box (a component past
    [-1, 1] by more than :data:`softtwin.envs.inputs.ACTION_TOLERANCE`, infinity or NaN) raises
    ``ValueError`` naming the component before anything moves; a policy with unbounded actions
    is wrapped in ``gymnasium.wrappers.ClipAction``. With ``action_deadband = d > 0``, a
    component with ``abs(a_j) < d`` stops motor ``j`` (a motor driver's minimum speed; it lets a
    policy stand still without producing an exact zero).

    ## Observation Space

    ``Box(low, high, (3 F + P,), float32)`` with F fingers and P pumps, in physical units, clipped
    to these bounds (after the optional sensor noise):

    | Index          | Observation                          | Unit  | Low          | High         |
    |----------------|--------------------------------------|-------|--------------|--------------|
    | 0 .. F-1       | bending angle theta_i of finger i    | rad   | 0            | theta_max_i  |
    | F .. 2F-1      | angular velocity omega_i of finger i | rad/s | -omega_limit | omega_limit  |
    | 2F .. 2F+P-1   | pressure p_j of pump j               | kPa   | 0            | max_pressure |
    | 2F+P .. 3F+P-1 | target angle of finger i             | rad   | 0            | theta_max_i  |

    For the paper preset (F = 2, P = 1): ``[theta_0, theta_1, omega_0, omega_1, p_0, target_0,
    target_1]``. Sensor noise, when on, is added to angles, velocities and pressures (never to
    targets).

    ## Rewards

    The reward of a step is the sum of five named terms, each logged in ``info`` as
    ``reward_<name>``, with weights from ``reward_weights`` (defaults in brackets). The three rate
    terms are integrated over the control period ``dt`` (so returns do not depend on it):

    | Term            | Value                                                      | Weight  |
    |-----------------|------------------------------------------------------------|---------|
    | tracking        | -w dt mean_i abs(theta_i - target_i)  (rad s)               | [1.0]   |
    | spread          | -w dt (max_i theta_i - min_i theta_i)  (rad s)              | [1.0]   |
    | effort          | -w dt mean_j a_j^2 (applied: clipped, deadband zeroed)      | [0.01]  |
    | over_pressure   | -w once, when a pump reaches its max_pressure (terminates)  | [100]   |
    | unstable        | -w once, on a NaN state or abs(omega) > omega_limit (terminates) | [100] |

    Angles are read at the end of the step. The terminal penalties exceed the worst return of a
    default 10 s episode (about -56), so ending an episode early never pays.

    ## Starting State

    Fingers straight and at rest, pumps empty at zero travel. Per episode, drawn from
    ``self.np_random`` in this order: the standard normal draws xi (F, 2) of every finger's
    damping ratio and natural frequency (domain randomisation, switched by
    ``domain_randomization``; the kernel scales them by the spread at the speed of each pump's
    most recent motion, paper eqs. 4-5), then the targets (uniform in ``target_range``, one per
    pump shared by its fingers or one per finger, see ``target_per``), then sensor noise.
    Softening carries over: the cycles the fingers completed in earlier episodes of this
    environment keep them softer (a reset releases the fingers, which completes the cycle of a
    finger bent above the threshold; the kernel counts it at the first step of the new episode,
    so ``info["cycles"]`` of a reset does not include it yet).
    ``reset(options={"new_gripper": True})`` starts with a fresh gripper; ``options={"target": x}``
    (one angle or one per finger, rad) sets the targets
    instead of drawing them.

    ## Episode End

    - Termination: a pump reaches its ``max_pressure`` (the kernel holds pressure at that limit).
    - Termination: the state is NaN or a finger's speed exceeds ``omega_limit``.
    - Truncation: after ``max_episode_steps`` steps (200 at registration: 10 s at the default
      control period), through Gymnasium's ``TimeLimit``.

    ## Arguments

    ```python
    gymnasium.make("softtwin/GripperControl-v0", config="paper", control_period=0.05,
                   substeps=2, target_range=None, target_per="pump",
                   domain_randomization=True, sensor_noise=None, reward_weights=None,
                   omega_limit=None, action_deadband=0.0, render_mode=None,
                   render_width=400, render_height=400)
    ```

    | Argument               | Meaning                                                          |
    |------------------------|------------------------------------------------------------------|
    | `config`               | preset name, path to a .toml, or a ``GripperConfig``             |
    | `control_period`       | s per step, in (0, 10] (default 0.05 s, 20 Hz)                   |
    | `substeps`             | integrator substeps per step, 1..1000 (default 2: 25 ms RK4)     |
    | `target_range`         | (low, high) rad inside [0, theta_max] and reachable; default     |
    |                        | 0.5 to 1.5 times the config's default_target                     |
    | `target_per`           | "pump" (one target per pump, its fingers share it) or "finger"   |
    | `domain_randomization` | draw the fingers' parameters per episode (default True)          |
    | `sensor_noise`         | dict of std devs: "angle" rad, "velocity" rad/s, "pressure" kPa  |
    | `reward_weights`       | dict of weights of the reward terms above (missing keep defaults)|
    | `omega_limit`          | rad/s, velocity bound and instability threshold; default         |
    |                        | 4 max(wn) max(theta_max)                                         |
    | `action_deadband`      | in [0, 1): actions with abs(a) below it stop the motor (default 0)|
    | `render_mode`          | None, "rgb_array" or (where a display exists) "human"            |
    | `render_width`         | width of a rendered frame, pixels, 1..4096 (default 400)         |
    | `render_height`        | height of a rendered frame, pixels, 1..4096 (default 400)        |

    Invalid arguments raise ``ValueError`` (``softtwin.ConfigError``) naming the argument, its
    value and what is allowed.

    ``env.unwrapped.dt`` is the control period, s per step, and ``metadata["render_fps"]`` is
    1 / dt (per instance), so a ``gymnasium.wrappers.RecordVideo`` of the episode plays at the
    twin's speed. A frame (``render_mode="rgb_array"``) is drawn with Pillow, not matplotlib:
    the palm, each finger's arc in its pump's colour, the targets dashed, and the time,
    pressures and angles as text.

    Without ``import softtwin``, ``gymnasium.make("softtwin:softtwin/GripperControl-v0")``
    imports the package and makes the environment.

    ``info`` of a step holds the five ``reward_<term>`` values, ``tracking_error`` (rad, mean
    over fingers), ``spread`` (rad), ``over_pressure`` and ``unstable`` (bool), ``motor_speed``
    (P,) rad/s (commanded: at a stroke end the motor stands although a speed is commanded),
    ``time`` (s since the reset) and ``cycles`` (F,) completed; ``info`` of a reset
    holds ``target`` (F,) rad, ``cycles`` (F,) and ``softening`` (F,), the stiffness factor s(N).

    ## Version History

    - v0: first release (softtwin 0.1).
    """

    metadata = {"render_modes": RENDER_MODES, "render_fps": RENDER_FPS}

    def __init__(
        self,
        config: str | GripperConfig = "paper",
        control_period: float = 0.05,
        substeps: int = 2,
        target_range: Sequence[float] | None = None,
        target_per: str = "pump",
        domain_randomization: bool = True,
        sensor_noise: Mapping[str, float] | None = None,
        reward_weights: Mapping[str, float] | None = None,
        omega_limit: float | None = None,
        action_deadband: float = 0.0,
        render_mode: str | None = None,
        render_width: int = 400,
        render_height: int = 400,
    ):
        self.settings = make_settings(
            config,
            control_period,
            substeps,
            target_range,
            target_per,
            domain_randomization,
            sensor_noise,
            reward_weights,
            omega_limit,
            action_deadband,
        )
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_size = check_render_size(render_width, render_height)
        s = self.settings
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / s.control_period}
        self.action_space = spaces.Box(-1.0, 1.0, (s.n_pumps,), dtype=np.float32)
        self.observation_space = spaces.Box(s.obs_low, s.obs_high, dtype=np.float32)
        self._batch = make_batch(s, 1)
        self._row = np.zeros(1, dtype=np.int64)
        self._action_shape = (1, s.n_pumps)
        self._out = StepArrays.empty(1, s.obs_size, s.n_pumps, s.n_fingers)
        self._done = np.zeros(1, dtype=bool)
        self._started = False
        self._terminated = False
        self._drawing = None

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        targets, new_gripper = reset_options(checked_target_option(options), self.settings, 1)
        b = self._batch
        b.reset(self._row, [self.np_random], targets, new_gripper)
        self._started = True
        self._terminated = False
        obs = b.observe(self._rngs)[0].copy()
        info = {k: v[0] for k, v in b.reset_info().items()}
        if self.render_mode == "human":
            self.render()
        return obs, info

    def step(self, action):
        if not self._started:
            raise RuntimeError("GripperControlEnv: call reset() before step()")
        if self._terminated:
            raise gym.error.ResetNeeded(
                "GripperControlEnv: the episode has terminated; call reset() before step()"
            )
        out = self._out
        self._batch.step_small(
            checked_action(action, self._action_shape, "GripperControlEnv"),
            self._rngs,
            out,
            self._done,
        )
        obs, values, flags, motor, cycles = out
        values = values[:, 0].tolist()
        flags = flags[:, 0].tolist()
        self._terminated = bool(flags[F_TERMINATED])
        info = step_info(values, flags, motor[0].copy(), cycles[0].copy())
        if self.render_mode == "human":
            self.render()
        return obs[0].copy(), values[V_REWARD], flags[F_TERMINATED], False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("GripperControlEnv.render() without a render_mode; give one to make()")
            return None
        if self._drawing is None:
            self._drawing = new_drawing(
                self.settings, *self.render_size, window=self.render_mode == "human"
            )
        b = self._batch
        frame = self._drawing.draw(
            b.state.theta[0],
            b.target[0],
            b.state.pressure[0],
            float(b.elapsed[0] * self.settings.control_period),
        )
        return frame if self.render_mode == "rgb_array" else None

    def close(self):
        if self._drawing is not None:
            self._drawing.close()
            self._drawing = None

    # --------------------------------------------------------------- helpers
    @property
    def dt(self) -> float:
        """Simulated time of one step, s (the control period)."""
        return self.settings.control_period

    def _rngs(self, rows):
        return [self.np_random for _ in rows]

    @property
    def gripper_state(self):
        """The kernel state of the gripper (a batch of one; read it, do not write it)."""
        return self._batch.state

    @property
    def target(self) -> np.ndarray:
        """Target angle per finger of the current episode, rad (copy)."""
        return self._batch.target[0].copy()

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_drawing"] = None
        del state["_out"]  # an output buffer: made again, with the layout the kernels expect
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        s = self.settings
        self._out = StepArrays.empty(1, s.obs_size, s.n_pumps, s.n_fingers)


def check_render_mode(render_mode, allowed) -> str | None:
    """Refuse a render mode this machine cannot serve, naming the allowed ones.

    Parameters
    ----------
    render_mode : str or None
        The mode asked for.
    allowed : sequence of str
        The modes of the environment (its ``metadata["render_modes"]``).

    Returns
    -------
    str or None
        ``render_mode``.
    """
    if render_mode is None or render_mode in allowed:
        return render_mode
    why = " (no display found)" if render_mode == "human" else ""
    raise ValueError(
        f"render_mode = {render_mode!r}{why}: allowed None, {', '.join(map(repr, allowed))}"
    )


def check_render_size(render_width, render_height) -> tuple[int, int]:
    """The frame size (width, height), each a whole number of pixels in 1..``MAX_RENDER_PX``.

    Parameters
    ----------
    render_width : int
        Width of a frame, pixels.
    render_height : int
        Height of a frame, pixels.

    Returns
    -------
    tuple of int
        (width, height), pixels.
    """
    return (
        whole_number(render_width, "render_width", low=1, high=MAX_RENDER_PX),
        whole_number(render_height, "render_height", low=1, high=MAX_RENDER_PX),
    )


def new_drawing(settings, width: int = 400, height: int = 400, window: bool = False):
    """A :class:`~softtwin.plotting.drawing.GripperDrawing` of the gripper in ``settings``.

    Parameters
    ----------
    settings : softtwin.envs.settings.ControlSettings
        The environment's checked arguments (its gripper's arrays and config name).
    width : int, optional
        Frame width, pixels.
    height : int, optional
        Frame height, pixels.
    window : bool, optional
        Show the frames in a window (render mode "human").

    Returns
    -------
    softtwin.plotting.drawing.GripperDrawing
    """
    from softtwin.plotting.drawing import GripperDrawing

    a = settings.arrays
    return GripperDrawing(
        a.n_fingers,
        a.pump_of,
        a.theta_max,
        a.max_pressure,
        width=width,
        height=height,
        window=window,
        title=settings.config.name,
    )
