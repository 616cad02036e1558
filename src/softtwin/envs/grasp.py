"""``softtwin/Grasp-v0``: close the soft fingers on an object, lift it and hold it.

The id is registered on ``import softtwin``. Without that import, the module prefix form
``gymnasium.make("softtwin:softtwin/Grasp-v0")`` imports softtwin first and then makes the
environment (Gymnasium's ``module:id`` form).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from softtwin.config import ConfigError, GripperConfig, load_config
from softtwin.contact.objects import Box, Cylinder, GraspTask, make_object, make_task
from softtwin.contact.params import ContactArrays, contact_arrays, finger_gaps
from softtwin.contact.state import (
    OBJ_RECORDED,
    OBJ_X,
    OBJ_Y,
    OBJ_Z,
    OBJ_ZB,
    ContactState,
)
from softtwin.engine.physical import PhysicalState
from softtwin.engine.physical_contact import physical_contact_advance
from softtwin.engine.rollout import GripperState, advance
from softtwin.envs.gripper_control import check_render_mode, check_render_size
from softtwin.envs.inputs import checked_actions, no_options
from softtwin.envs.sensors import ObservationSensors, check_sources, delay_steps, noise_with_sensors
from softtwin.model.mechanics import PhysicalArrays, physical_substeps
from softtwin.model.params import GripperArrays

__all__ = ["GraspEnv", "GRASP_REWARD_TERMS", "DEFAULT_GRASP_WEIGHTS"]

#: Named reward terms, in the order they are summed and logged (``info["reward_<term>"]``).
GRASP_REWARD_TERMS = ("lift", "slip", "held", "effort", "crush", "lost", "success")
#: Default weight of each term (see the class docstring for the formulas).
DEFAULT_GRASP_WEIGHTS = {
    "lift": 1.0,
    "slip": 1.0,
    "held": 1.0,
    "effort": 0.01,
    "crush": 10.0,
    "lost": 10.0,
    "success": 10.0,
}


@dataclass(frozen=True)
class _Settings:
    config: GripperConfig
    arrays: GripperArrays
    contact: ContactArrays
    obj: Cylinder | Box
    task: GraspTask
    control_period: float
    substeps: int
    lift_speed: float
    z_max: float
    omega_limit: float
    position_noise: float
    domain_randomization: bool
    weights: dict
    low: np.ndarray
    high: np.ndarray
    sensor_noise: np.ndarray | None  # (2F + P,) std devs of the [sensors] noise, or None
    physical: PhysicalArrays | None = None  # the physical tier's parameters, None: paper tier


def _settings(
    config,
    obj,
    task,
    control_period,
    lift_speed,
    position_noise,
    domain_randomization,
    reward_weights,
    omega_limit,
) -> _Settings:
    cfg = load_config(config)
    physical = PhysicalArrays.from_config(cfg) if cfg.physical is not None else None
    check_sources(cfg)  # the actions are motor speeds: syringe pumps only
    arrays = GripperArrays.from_config(cfg)
    obj = make_object(obj if obj is not None else dict(kind="cylinder", radius=0.03, mass=0.05))
    task = make_task(task)
    carr = contact_arrays(cfg, obj, task.gravity, task.support_mu)
    for name, value, upper in (
        ("control_period", control_period, 10.0),
        ("lift_speed", task.lift_speed if lift_speed is None else lift_speed, 10.0),
    ):
        number = isinstance(value, (int, float)) and math.isfinite(value)
        if not number or not 0 < value <= upper:
            raise ConfigError(f"{name} = {value!r}: allowed 0 < {name} <= {upper}")
    lift_speed = float(task.lift_speed if lift_speed is None else lift_speed)
    if not isinstance(position_noise, (int, float)) or not 0 <= position_noise < math.inf:
        raise ConfigError(f"position_noise = {position_noise!r}: allowed a std dev >= 0, m")
    if not isinstance(domain_randomization, (bool, np.bool_)):
        raise ConfigError(f"domain_randomization = {domain_randomization!r}: allowed True/False")
    weights = dict(DEFAULT_GRASP_WEIGHTS)
    for key, value in (reward_weights or {}).items():
        if key not in weights:
            raise ConfigError(
                f"reward_weights: unknown term {key!r}; allowed: {', '.join(GRASP_REWARD_TERMS)}"
            )
        if not isinstance(value, (int, float)) or not 0 <= value < math.inf:
            raise ConfigError(f"reward_weights[{key!r}] = {value!r}: allowed a weight >= 0")
        weights[key] = float(value)
    if omega_limit is None:
        omega_limit = 4.0 * float(arrays.wn_nom.max()) * float(arrays.theta_max.max())
    if not isinstance(omega_limit, (int, float)) or not 0 < omega_limit < math.inf:
        raise ConfigError(f"omega_limit = {omega_limit!r}: allowed > 0 rad/s")
    h = cfg.dt / cfg.substeps  # the twin's integration step
    substeps = max(1, int(round(control_period / h)))
    force_scale = carr.force_scale
    if physical is not None:  # the tier's own step bound; its pressure torque sets the force
        substeps = physical_substeps(physical, float(control_period), least=substeps)
        torque = physical.col("torque_per_kpa") * physical.col("max_pressure")[physical.pump_of]
        force_scale = float(torque.max()) / (0.2 * cfg.contact.length)
    f, p = arrays.n_fingers, arrays.n_pumps
    reach = cfg.contact.length
    z_max = 2.0 * task.lift_height
    low = np.concatenate(
        [
            np.zeros(f),
            np.full(f, -omega_limit),
            np.zeros(p),
            [-reach, -reach],
            [0.0, 0.0],
            np.zeros(f),
        ]
    )
    high = np.concatenate(
        [
            arrays.theta_max,
            np.full(f, omega_limit),
            arrays.max_pressure,
            [reach, reach],
            [z_max, z_max],
            np.full(f, force_scale),
        ]
    )
    zeros = np.zeros(2 * f + p)
    noise = noise_with_sensors(zeros, cfg.sensors, f, p)
    return _Settings(
        cfg,
        arrays,
        carr,
        obj,
        task,
        float(control_period),
        substeps,
        lift_speed,
        z_max,
        float(omega_limit),
        float(position_noise),
        bool(domain_randomization),
        weights,
        low.astype(np.float32),
        high.astype(np.float32),
        None if not np.any(noise > 0) else noise,
        physical,
    )


def _observation_sensors(s: _Settings) -> ObservationSensors | None:
    """The delay line, gain and offset of the config's sensors, None when they change nothing
    there (ideal, or noise only)."""
    sens = s.config.sensors
    lagging = delay_steps(sens.angle_delay, s.control_period) > 0
    if not lagging and sens.pressure_gain == 1.0 and sens.pressure_offset == 0.0:
        return None
    a = s.arrays
    return ObservationSensors(sens, s.control_period, 1, a.n_fingers, a.n_pumps, s.low, s.high)


class GraspEnv(gym.Env):
    """Grasp an object with soft fingers on shared pumps, lift it and hold it.

    ## Description

    The twin's gripper (the fingers of the config's ``[contact]`` layout, on their pumps) stands
    around an object on a support: a cylinder or a box in the grasp plane, of given mass and
    friction. Each step the agent sets the pump motors' speeds and the gripper's lift speed for
    one control period; the kernel of :func:`softtwin.simulate` integrates pumps, fingers and
    contact (Hunt-Crossley normal forces, regularised Coulomb friction, the object's motion;
    see docs/contact.md). Friction must carry the object's weight once the gripper rises; fingers
    that press unevenly push it sideways, too hard crush it. The underactuated case (the paper
    preset: two fingers of different stiffness on one pump) is the interesting one.

    A config with a ``physical`` block (``config="pneumatic"``) steps the physical tier with
    the object (:mod:`softtwin.engine.physical_contact`): the fingers' real inertia, the air
    of the syringe line and of each chamber (a finger the object holds raises its own chamber
    pressure), hysteresis, creep and softening. Its pressure entries are then the line pressure
    of each pump (what a sensor at the syringe reads), kPa.

    ## Action Space

    ``Box(-1, 1, (P + 1,), float32)``: ``a_j`` (j < P) runs motor ``j`` at ``a_j * max_speed_j``
    rad/s (a motor stops at its stroke ends); ``a_P`` moves the gripper up (> 0) or down at
    ``a_P * lift_speed`` m/s, its height kept in [0, 2 lift_height]. A component outside the
    box (past [-1, 1] by more than :data:`softtwin.envs.inputs.ACTION_TOLERANCE`, infinity or
    NaN) raises ``ValueError``; ``gymnasium.wrappers.ClipAction`` clips unbounded actions.

    ## Observation Space

    ``Box(low, high, (3 F + P + 4,), float32)``, physical units, clipped to the bounds:

    | Index             | Observation                                   | Unit  | Bounds           |
    |-------------------|-----------------------------------------------|-------|------------------|
    | 0 .. F-1          | bending angle of finger i                     | rad   | 0, theta_max_i   |
    | F .. 2F-1         | bending speed of finger i                     | rad/s | +- omega_limit   |
    | 2F .. 2F+P-1      | pressure of pump j                            | kPa   | 0, max_pressure_j|
    | 2F+P, 2F+P+1      | object's x, y from its start position         | m     | +- finger length |
    | 2F+P+2            | object's height above the support             | m     | 0, 2 lift_height |
    | 2F+P+3            | gripper's height                              | m     | 0, 2 lift_height |
    | 2F+P+4 .. 3F+P+3  | normal force of finger i on the object        | N     | 0, force scale   |

    With a config whose ``[sensors]`` are not ideal, the angle, speed and pressure entries are
    what the sensors report, as in ``GripperControl-v0`` (:mod:`softtwin.envs.sensors`): the
    angle and speed of ``round(angle_delay / control_period)`` steps before (the first
    observation held until the episode has run that long), ``pressure_gain * p +
    pressure_offset``, and Gaussian noise of ``angle_noise`` rad on angles and
    ``pressure_noise`` kPa on pressures, drawn from ``self.np_random`` at every observation. The
    object, height and force entries are the state's. Ideal sensors leave the observations as
    they are. A config with a regulator pump is refused (the actions are motor speeds).

    ## Rewards

    The sum of seven named terms, each in ``info["reward_<name>"]``, weights from
    ``reward_weights`` (defaults in brackets), h = ``task.lift_height``:

    | Term    | Value                                                                 | Weight |
    |---------|-----------------------------------------------------------------------|--------|
    | lift    | w (change of the object's height) / h                                 | [1]    |
    | slip    | -w abs(change of gripper height minus object height) / h              | [1]    |
    | held    | w dt while the object is up (within ``slip_tolerance`` of h), two     | [1]    |
    |         | fingers pressing on it                                                |        |
    | effort  | -w dt mean(a^2)                                                       | [0.01] |
    | crush   | -w once, a normal force above the object's ``crush_force`` (terminates)| [10]  |
    | lost    | -w once, the object a finger length from its start (terminates)       | [10]   |
    | success | +w once, held for ``task.hold_time`` (terminates)                     | [10]   |

    ## Starting State

    A fresh gripper (straight fingers, empty pumps, at height 0) and the object at rest on the
    support at the config's grasp position. Drawn from ``self.np_random`` in this order: the
    fingers' standard normal parameter draws xi (F, 2) (when ``domain_randomization``; the
    kernel scales them with the speed of each pump's last motion, paper eqs. 4-5), then the
    object's offset in the plane (normal, std ``position_noise`` m; redrawn while it would
    overlap a finger); then, with sensor noise, the noise of the first observation.

    ## Episode End

    - Termination: success (held for ``task.hold_time``), a crushing force, or the object lost
      out of reach.
    - Truncation: after ``max_episode_steps`` (400 at registration, 20 s at 0.05 s).

    ## Arguments

    ```python
    gymnasium.make("softtwin/Grasp-v0", config="paper", object=None, task=None,
                   control_period=0.05, lift_speed=None, position_noise=0.0,
                   domain_randomization=True, reward_weights=None, omega_limit=None,
                   render_mode=None, render_width=400, render_height=400)
    ```

    - ``config``: a preset name, a path or a :class:`~softtwin.config.GripperConfig`; its
      ``[contact]`` section places the fingers.
    - ``object``: a :class:`~softtwin.contact.objects.Cylinder`, a
      :class:`~softtwin.contact.objects.Box` or a dict of their fields (default: a cylinder of
      radius 0.03 m and 0.05 kg, mu 0.5).
    - ``task``: a :class:`~softtwin.contact.objects.GraspTask` or dict (lift height, slip
      tolerance, hold time, gravity, support friction).
    - ``control_period``: time of one step, s, in (0, 10].
    - ``lift_speed``: top gripper speed, m/s (default ``task.lift_speed``).
    - ``position_noise``: standard deviation of the object's start offset in the plane, m.
    - ``domain_randomization``: draw each episode's finger parameters (else the nominal twin).
    - ``reward_weights``: weights of the named terms, merged into the defaults.
    - ``omega_limit``: bound of the bending-speed observations, rad/s (default
      4 max(wn_nom) max(theta_max)).
    - ``render_mode``: None or ``"rgb_array"`` (the fingers, palm and object of
      :func:`softtwin.plotting.grasp.plot_grasp`, drawn with Pillow by
      :class:`~softtwin.plotting.drawing.GraspDrawing`).
    - ``render_width``, ``render_height``: size of a rendered frame, pixels, 1..4096 (default
      400 x 400).

    Invalid arguments raise ``ValueError`` (``softtwin.ConfigError``) naming the argument.

    ``env.unwrapped.dt`` is the control period, s per step, and ``metadata["render_fps"]`` is
    1 / dt (per instance), so that a recorded video plays at the twin's speed. Without
    ``import softtwin``, ``gymnasium.make("softtwin:softtwin/Grasp-v0")`` imports the package.

    ``info`` of a step: the seven ``reward_<term>`` values, ``object_height``,
    ``gripper_height`` (m), ``forces`` (F,) N, ``held_time`` (s), ``success`` (bool),
    ``time`` (s since the reset).

    ## Version History

    - v0: first release (softtwin 0.1).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 20}

    def __init__(
        self,
        config: str | GripperConfig = "paper",
        object=None,
        task=None,
        control_period: float = 0.05,
        lift_speed: float | None = None,
        position_noise: float = 0.0,
        domain_randomization: bool = True,
        reward_weights: Mapping[str, float] | None = None,
        omega_limit: float | None = None,
        render_mode: str | None = None,
        render_width: int = 400,
        render_height: int = 400,
    ):
        self.settings = s = _settings(
            config,
            object,
            task,
            control_period,
            lift_speed,
            position_noise,
            domain_randomization,
            reward_weights,
            omega_limit,
        )
        self.render_mode = check_render_mode(render_mode, self.metadata["render_modes"])
        self.render_size = check_render_size(render_width, render_height)
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / s.control_period}
        p = s.arrays.n_pumps
        self.action_space = spaces.Box(-1.0, 1.0, (p + 1,), dtype=np.float32)
        self.observation_space = spaces.Box(s.low, s.high, dtype=np.float32)
        self._w = np.zeros((1, p, 1))
        self._goal = np.zeros((1, p, 1))
        self._lift = np.zeros((1, 1))
        self._started = False
        self._terminated = False
        self._drawing = None
        self._sensors = _observation_sensors(s)

    # ------------------------------------------------------------------ API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        no_options(options, "GraspEnv")
        s = self.settings
        f = s.arrays.n_fingers
        rng = self.np_random
        self._xi = rng.standard_normal((1, f, 2)) if s.domain_randomization else np.zeros((1, f, 2))
        x0, y0 = s.contact.start
        if s.position_noise > 0:
            for _ in range(100):
                dx, dy = rng.normal(0.0, s.position_noise, 2)
                if np.all(finger_gaps(s.contact.layout, s.obj, x0 + dx, y0 + dy) > 0.0):
                    x0, y0 = x0 + dx, y0 + dy
                    break
        if s.physical is None:
            self._gripper = GripperState.initial(1, s.arrays)
        else:
            self._gripper = PhysicalState.initial(1, s.physical)
        self._contact = ContactState.initial(1, s.contact)
        self._contact.obj[0, OBJ_X], self._contact.obj[0, OBJ_Y] = x0, y0
        self._start = (x0, y0)
        self._steps = 0
        self._held = 0.0
        self._started = True
        self._terminated = False
        if self._sensors is not None:
            self._sensors.restart(np.zeros(1, dtype=np.int64))
        return self._observe(stepped=False), {"object_start": np.array(self._start)}

    def step(self, action):
        if not self._started:
            raise RuntimeError("GraspEnv: call reset() before step()")
        if self._terminated:
            raise gym.error.ResetNeeded(
                "GraspEnv: the episode has terminated; call reset() before step()"
            )
        s = self.settings
        a = checked_actions(action, (1, *self.action_space.shape), "GraspEnv")[0]
        # entries within ACTION_TOLERANCE past +-1 are taken as +-1
        a = np.clip(a, -1.0, 1.0)
        arr = s.arrays
        p = arr.n_pumps
        self._w[0, :, 0] = a[:p] * arr.max_speed
        self._goal[0, :, 0] = np.where(self._w[0, :, 0] > 0, arr.stroke, 0.0)
        c = self._contact
        zb = c.obj[0, OBJ_ZB]
        dt = s.control_period
        vbz = float(np.clip(a[p] * s.lift_speed, -zb / dt, (s.z_max - zb) / dt))
        self._lift[0, 0] = vbz
        z_old, gap_old = c.obj[0, OBJ_Z], zb - c.obj[0, OBJ_Z]
        if s.physical is None:
            advance(
                arr,
                self._xi,
                self._gripper,
                self._w,
                self._goal,
                dt,
                s.substeps,
                contact=c,
                lift=self._lift,
            )
        else:
            physical_contact_advance(
                s.physical, self._xi, self._gripper, c, self._w, self._goal, self._lift, dt,
                s.substeps,
            )  # fmt: skip
        self._steps += 1
        z, zb = c.obj[0, OBJ_Z], c.obj[0, OBJ_ZB]
        task, w, h = s.task, s.weights, s.task.lift_height
        pressing = int(np.sum(c.force[0] > 0.0))
        up = z >= h - task.slip_tolerance and pressing >= 2
        self._held = self._held + dt if up else 0.0
        crushed = bool(c.force_max[0].max() > s.obj.crush_force)
        lost = bool(
            math.hypot(c.obj[0, OBJ_X] - self._start[0], c.obj[0, OBJ_Y] - self._start[1])
            > s.config.contact.length
        )
        success = self._held >= task.hold_time - 1e-9
        terms = {
            "lift": w["lift"] * (z - z_old) / h,
            "slip": -w["slip"] * abs((zb - z) - gap_old) / h,
            "held": w["held"] * dt if up else 0.0,
            "effort": -w["effort"] * dt * float(np.mean(a * a)),
            "crush": -w["crush"] if crushed else 0.0,
            "lost": -w["lost"] if lost else 0.0,
            "success": w["success"] if success else 0.0,
        }
        info = {f"reward_{k}": float(v) for k, v in terms.items()}
        info.update(
            object_height=float(z),
            gripper_height=float(zb),
            forces=c.force[0].copy(),
            held_time=float(self._held),
            success=bool(success),
            time=self._steps * dt,
        )
        terminated = bool(crushed or lost or success)
        self._terminated = terminated
        return self._observe(stepped=True), float(sum(terms.values())), terminated, False, info

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("GraspEnv.render() without a render_mode; give one to make()")
            return None
        if self._drawing is None:
            from softtwin.plotting.drawing import GraspDrawing

            st = self.settings
            self._drawing = GraspDrawing(
                st.contact.layout,
                st.obj,
                st.config.contact.palm_y,
                *self.render_size,
                title=st.config.name,
            )
        c = self._contact
        return self._drawing.draw(
            self._gripper.theta[0],
            c.obj[0, list(OBJ_RECORDED)],
            c.force[0],
            self._steps * self.settings.control_period,
            f"held {self._held:.2f} s",
        )

    # --------------------------------------------------------------- helpers
    @property
    def dt(self) -> float:
        """Simulated time of one step, s (the control period)."""
        return self.settings.control_period

    def _observe(self, stepped: bool) -> np.ndarray:
        """The observation: the state, then what the config's sensors report of its angle,
        speed and pressure entries (noise, delay, gain and offset; :mod:`softtwin.envs.sensors`).
        """
        g, c, s = self._gripper, self._contact, self.settings
        o = c.obj[0]
        obs = np.concatenate(
            [
                g.theta[0],
                g.omega[0] if s.physical is None else g.finger[0, :, 2],
                g.pressure[0] if s.physical is None else g.pump[0, :, 1],  # line pressure
                [o[OBJ_X] - self._start[0], o[OBJ_Y] - self._start[1], o[OBJ_Z], o[OBJ_ZB]],
                c.force[0],
            ]
        )
        if s.sensor_noise is not None:
            n = s.sensor_noise.size
            obs[:n] += s.sensor_noise * self.np_random.standard_normal(n)
        obs = np.nan_to_num(obs, nan=0.0)
        obs = np.clip(obs.astype(np.float32), s.low, s.high)
        if self._sensors is not None:
            self._sensors.apply(obs[None], stepped=stepped)
        return obs

    @property
    def gripper_state(self):
        """The kernel state of the gripper (a batch of one; read it, do not write it)."""
        return self._gripper

    @property
    def contact_state(self):
        """The object's state and the contact forces (a batch of one; read only)."""
        return self._contact

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_drawing"] = None  # a font and images: made again on the next render
        return state
