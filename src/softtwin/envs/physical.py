"""The control environments on the physical tier: a batch stepped by the physical kernel.

A config with a ``physical`` block (the ``pneumatic`` preset) runs the environments on the
physical tier (docs/model.md, "Physical tier"): air in the syringe and the chambers, the finger's
real inertia, hysteresis, creep and Mullins softening. :func:`make_batch` is the one place that
picks the batch: :class:`~softtwin.envs.batch.GripperBatch` on the paper tier,
:class:`PhysicalBatch` on the physical one. Both have the same methods, draws and outputs, so
``GripperControl-v0``, its vector form and the Stable-Baselines3 adapter run on either tier.

What the physical batch observes and rewards. The observation keeps its layout [theta (F), omega
(F), pressure (P), target (F)]: the pressure entries are the line pressure of each pump (what a
sensor at the syringe reads), kPa; the chamber pressures are on the state
(``state.chamber_pressure``). The config's ``[sensors]`` turn these into the sensors' readings
as on the paper tier (:mod:`softtwin.envs.sensors`: angle delay, pressure gain and offset,
noise), regulator pumps included. Rewards, termination and the info keys are the paper tier's
(:mod:`softtwin.envs.kernels`), computed from the same quantities. A reset brings a gripper to
rest (straight fingers, ambient air, zero travel, no creep or hysteresis left) and keeps its
Mullins damage (strain memory and cyclic softening) unless ``new_gripper``. Domain randomisation
draws the tier's standard normals xi (F, 2): the stiffness and damping spreads of the physical
uncertainty table. A regulator pump turns the action into a set point that ramps at ``B w``
within [0, max_pressure], kPa (as :func:`softtwin.model.mechanics.physical_profile_inputs`
does).

A step is three compiled calls (motor commands, the physical kernel over one control period,
rewards and observations) rather than the paper tier's one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softtwin.config import ConfigError, GripperConfig
from softtwin.engine.physical import PhysicalState, physical_advance
from softtwin.envs.batch import NO_TIME_LIMIT, GripperBatch, RowGenerators
from softtwin.envs.kernels import (
    _NO_ROWS,
    StepArrays,
    _prepare_inputs,
    _vector_observe,
    _vector_rewards,
)
from softtwin.envs.settings import ControlSettings
from softtwin.model.material import mullins_factor
from softtwin.model.mechanics import (
    PhysicalArrays,
    physical_substeps,
    plan_physical_grasp,
)

__all__ = [
    "PhysicalBatch",
    "PhysicalEnvState",
    "is_physical",
    "make_batch",
    "open_loop_steps",
]

# Columns of the kernel's state (softtwin.engine.physical.FINGER_STATE / PUMP_STATE).
_PC, _TH, _OM, _MEM, _CYC = 0, 1, 2, 5, 6
_TRAVEL, _LINE = 0, 1


def is_physical(cfg: GripperConfig) -> bool:
    """Whether ``cfg`` runs on the physical tier (it has a ``physical`` block).

    Parameters
    ----------
    cfg : GripperConfig
        The gripper's config.

    Returns
    -------
    bool
    """
    return getattr(cfg, "physical", None) is not None


def make_batch(settings: ControlSettings, n: int) -> GripperBatch:
    """The batch of N grippers an environment steps: the tier of its config decides.

    Parameters
    ----------
    settings : ControlSettings
        The environment's settings.
    n : int
        Number of grippers, >= 1.

    Returns
    -------
    GripperBatch or PhysicalBatch
    """
    if is_physical(settings.config):
        return PhysicalBatch(settings, n)
    return GripperBatch(settings, n)


@dataclass
class PhysicalEnvState:
    """What the environments read of a physical batch, beside the kernel's own state.

    The angle, velocity and pressure arrays are contiguous copies of the kernel's state, made
    after every step and reset (the paper tier's :class:`~softtwin.engine.rollout.GripperState`
    has the same names).

    Attributes
    ----------
    kernel : PhysicalState
        The physical kernel's state (pump (N, P, 3), finger (N, F, 7)).
    theta, omega : numpy.ndarray
        (N, F) angles (rad) and velocities (rad/s).
    pressure : numpy.ndarray
        (N, P) line pressure of each pump, kPa (gauge).
    chamber_pressure : numpy.ndarray
        (N, F) chamber pressure of each finger, kPa (gauge).
    travel : numpy.ndarray
        (N, P) piston travel, rad of motor.
    cycles : numpy.ndarray
        (N, F) int64 completed load-unload cycles (a cycle starts above ``cycle_threshold``
        and completes below half of it, as on the paper tier).
    armed : numpy.ndarray
        (N, F) int64, 1 while a cycle is open.
    """

    kernel: PhysicalState
    theta: np.ndarray
    omega: np.ndarray
    pressure: np.ndarray
    chamber_pressure: np.ndarray
    travel: np.ndarray
    cycles: np.ndarray
    armed: np.ndarray

    @classmethod
    def initial(cls, n: int, arrays: PhysicalArrays) -> PhysicalEnvState:
        """N grippers at rest, fresh.

        Parameters
        ----------
        n : int
            Number of grippers.
        arrays : PhysicalArrays
            The tier's parameters.

        Returns
        -------
        PhysicalEnvState
        """
        f, p = arrays.n_fingers, arrays.n_pumps
        st = cls(
            PhysicalState.initial(n, arrays),
            np.zeros((n, f)),
            np.zeros((n, f)),
            np.zeros((n, p)),
            np.zeros((n, f)),
            np.zeros((n, p)),
            np.zeros((n, f), dtype=np.int64),
            np.zeros((n, f), dtype=np.int64),
        )
        return st

    def sync(self) -> None:
        """Copy the kernel's state into the environment's arrays."""
        fs, ps = self.kernel.finger, self.kernel.pump
        self.theta[...] = fs[..., _TH]
        self.omega[...] = fs[..., _OM]
        self.chamber_pressure[...] = fs[..., _PC]
        self.pressure[...] = ps[..., _LINE]
        self.travel[...] = ps[..., _TRAVEL]

    def count_cycles(self, threshold: float) -> None:
        """Advance the cycle counters with the angles just synced.

        Parameters
        ----------
        threshold : float
            Angle above which a cycle starts, rad.
        """
        arm = (self.armed == 0) & (self.theta > threshold)
        done = (self.armed == 1) & (self.theta < 0.5 * threshold)
        self.cycles += done
        self.armed[...] = np.where(arm, 1, np.where(done, 0, self.armed))


class PhysicalBatch(GripperBatch):
    """N grippers of a physical-tier config: :class:`~softtwin.envs.batch.GripperBatch`'s
    resets and observations, stepped by :func:`softtwin.engine.physical.physical_advance`.

    The episode draws (parameters, targets, sensor noise) are the paper batch's, from the same
    generators in the same order. The kernel runs ``n_sub`` RK4 substeps per control period,
    at least the settings' ``substeps`` and as many as the tier's fastest rate needs
    (:func:`softtwin.model.mechanics.physical_substeps`).

    Parameters
    ----------
    settings : ControlSettings
        The frozen settings of the environment; its config has a ``physical`` block.
    n : int
        Number of grippers, >= 1.

    Raises
    ------
    ConfigError
        If the config has no physical tier, or the high end of the target range needs more
        than a pump's stroke or max_pressure on the physical tier.
    """

    def __init__(self, settings: ControlSettings, n: int):
        cfg = settings.config
        if not is_physical(cfg):
            raise ConfigError(f"config {cfg.name!r}: PhysicalBatch needs a [physical] block")
        super().__init__(settings, n)
        self.physical = pa = PhysicalArrays.from_config(cfg)
        lo, hi = settings.target_range
        try:
            vmax = min(p.max_speed for p in cfg.pumps)
            plan_physical_grasp(cfg, pa, hi, vmax, settings.control_period)
        except ConfigError as err:
            raise ConfigError(
                f"target_range = ({lo:.6g}, {hi:.6g}) rad: high end unreachable on the physical "
                f"tier: {err}"
            ) from None
        self.n_sub = physical_substeps(pa, settings.control_period, least=settings.substeps)
        self.state = PhysicalEnvState.initial(n, pa)
        self._regulator = np.asarray(pa.col("regulator") != 0.0)
        self._setpoint = np.zeros((n, pa.n_pumps))
        self._cmd = np.zeros((n, pa.n_pumps, 1))
        self._threshold = float(cfg.softening.cycle_threshold)

    # ------------------------------------------------------------------ reset
    def _restart(self, rows: np.ndarray, new_gripper: bool) -> None:
        st = self.state
        fs, ps = st.kernel.finger, st.kernel.pump
        memory, cyclic = fs[rows, :, _MEM].copy(), fs[rows, :, _CYC].copy()
        fs[rows] = 0.0
        ps[rows] = 0.0
        st.kernel.spread[rows] = 0.0
        if new_gripper:
            st.cycles[rows] = 0
            st.armed[rows] = 0
        else:
            fs[rows, :, _MEM] = memory
            fs[rows, :, _CYC] = cyclic
        self._setpoint[rows] = 0.0
        self.elapsed[rows] = 0
        if self.sensors is not None:  # the config's [sensors] start their delay line again
            self.sensors.restart(rows)
        st.sync()

    # ------------------------------------------------------------------- step
    def step(
        self,
        action: np.ndarray,
        rngs_of_rows,
        out: StepArrays,
        done: np.ndarray,
        max_steps: int = NO_TIME_LIMIT,
    ) -> int:
        """Advance every gripper by one control period under ``action``, none being reset.

        Parameters
        ----------
        action : numpy.ndarray
            (N, P) float actions in [-1, 1] (larger ones are clipped; NaN raises ValueError
            before anything moves).
        rngs_of_rows : callable
            ``rngs_of_rows(rows)`` gives the generators of ``rows`` (sensor-noise refills).
        out : StepArrays
            Where the step's observations, values, flags, motor speeds and cycles go.
        done : numpy.ndarray
            (N,) bool, set to terminated or truncated per gripper.
        max_steps : int, optional
            Steps after which a gripper is truncated (default: never).

        Returns
        -------
        int
            How many grippers are done.
        """
        return self._step(action, None, None, rngs_of_rows, out, done, max_steps)

    def step_resetting(
        self,
        action: np.ndarray,
        resetting: np.ndarray,
        rngs: RowGenerators,
        rngs_of_rows,
        out: StepArrays,
        done: np.ndarray,
        max_steps: int = NO_TIME_LIMIT,
    ) -> int:
        """A step that starts new episodes for the ``resetting`` grippers (autoreset).

        As :meth:`GripperBatch.step_resetting <softtwin.envs.batch.GripperBatch.step_resetting>`:
        the resetting grippers ignore their action, their step is discarded (their Mullins
        damage and cycle counts restored, values 0, flags False) and they are reset with draws
        from ``rngs``; every gripper is then observed.

        Parameters
        ----------
        action : numpy.ndarray
            (N, P) float actions in [-1, 1].
        resetting : numpy.ndarray
            (N,) bool, the grippers to reset.
        rngs : RowGenerators
            The generators of all N grippers.
        rngs_of_rows : callable
            As in :meth:`step`.
        out : StepArrays
            Where the step's outputs go.
        done : numpy.ndarray
            (N,) bool, set to terminated or truncated per gripper (False where reset).
        max_steps : int, optional
            Steps after which a gripper is truncated (default: never).

        Returns
        -------
        int
            How many grippers are done.
        """
        return self._step(action, resetting, rngs, rngs_of_rows, out, done, max_steps)

    def _step(self, action, resetting, rngs, rngs_of_rows, out, done, max_steps) -> int:
        s, st = self.settings, self.state
        a = s.arrays
        action = np.ascontiguousarray(action, dtype=np.float64)
        skip = _NO_ROWS if resetting is None else resetting
        bad = _prepare_inputs(
            action, skip, a.max_speed, a.stroke, s.action_deadband, self.action, self.w_cmd,
            self.goal,
        )  # fmt: skip
        self._raise_nan(bad)
        rows = np.zeros(0, dtype=np.int64) if resetting is None else np.flatnonzero(resetting)
        fs = st.kernel.finger
        saved = [fs[rows, :, _MEM].copy(), fs[rows, :, _CYC].copy()]
        saved += [st.cycles[rows].copy(), st.armed[rows].copy()]
        physical_advance(
            self.physical, self.xi, st.kernel, self._commands(), self.goal,
            s.control_period, self.n_sub,
        )  # fmt: skip
        st.sync()
        st.count_cycles(self._threshold)
        flags_reset = self._no_reset if resetting is None else resetting
        _vector_rewards(
            st.theta, st.omega, st.pressure, self.target, self.action, a.max_pressure,
            s.omega_limit, self.weights, s.control_period, self.elapsed, flags_reset,
            out.values, out.flags,
        )  # fmt: skip
        if rows.size:
            fs[rows, :, _MEM], fs[rows, :, _CYC], st.cycles[rows], st.armed[rows] = saved
            self.reset(rows, rngs)
        noise, pos = self._noise_for(rngs_of_rows)
        n_done = _vector_observe(
            st.theta, st.omega, st.pressure, self.target, noise, pos, s.noise_std, s.obs_low,
            s.obs_high, self.w_cmd, st.cycles, self.elapsed, max_steps, s.control_period,
            flags_reset, out.obs, out.values, out.flags, out.motor, out.cycles, done,
        )  # fmt: skip
        if self.sensors is not None:  # what the config's [sensors] report (envs/sensors.py)
            self.sensors.apply(out.obs, stepped=True)
        return n_done

    def _commands(self) -> np.ndarray:
        """The kernel's command (N, P, 1): motor speeds, or regulator set points (kPa) ramping
        at B w within [0, max_pressure]."""
        u = self._cmd
        u[...] = self.w_cmd
        if self._regulator.any():
            pa = self.physical
            b, pmax = pa.col("B"), pa.col("max_pressure")
            sp = self._setpoint
            step = b * self.w_cmd[:, :, 0] * self.settings.control_period
            sp[...] = np.where(self._regulator, np.clip(sp + step, 0.0, pmax), sp)
            u[:, :, 0] = np.where(self._regulator, sp, u[:, :, 0])
        return u

    # ------------------------------------------------------------------- info
    def softening(self) -> np.ndarray:
        """Mullins stiffness factor s per gripper and finger.

        Returns
        -------
        numpy.ndarray
            (N, F), 1 for a fresh finger, lower after loading to a new largest strain and
            after cycles.
        """
        pa, fs = self.physical, self.state.kernel.finger
        return mullins_factor(
            fs[..., _MEM], fs[..., _CYC], pa.col("mullins_first"), pa.col("mullins_strain")
        )


def open_loop_steps(settings: ControlSettings, target, speed: float) -> np.ndarray:
    """Control periods at ``speed`` after which each pump's nominal travel reaches the plan.

    On the physical tier the motor slows under load (its torque limit), so the travel is not
    ``speed * t``: the nominal gripper (no draws) is stepped at ``speed`` and each pump stops
    at the control step whose travel is nearest the travel of
    :func:`softtwin.model.mechanics.plan_physical_grasp` for ``target``.

    Parameters
    ----------
    settings : ControlSettings
        The environment's settings (physical tier).
    target : float or array_like
        Target angle, rad: one, or one per finger.
    speed : float
        Commanded motor speed, rad/s.

    Returns
    -------
    numpy.ndarray
        (P,) int64 control periods at ``speed`` per pump.

    Raises
    ------
    ConfigError
        If the config has no physical tier or the target is out of reach.
    """
    cfg = settings.config
    if not is_physical(cfg):
        raise ConfigError(f"config {cfg.name!r}: open_loop_steps needs a [physical] block")
    pa = PhysicalArrays.from_config(cfg)
    dt = settings.control_period
    plan = plan_physical_grasp(cfg, pa, target, speed, dt)
    n_sub = physical_substeps(pa, dt, least=settings.substeps)
    p = pa.n_pumps
    state = PhysicalState.initial(1, pa)
    xi = np.zeros((1, pa.n_fingers, 2))
    steps = np.zeros(p, dtype=np.int64)
    running = plan.travel > 0
    w = np.where(running, speed, 0.0)[None, :, None]
    # the env's goal while the motor runs forward: the stroke end, so the travel can pass the plan
    goal = pa.col("stroke")[None, :, None].copy()
    before = np.zeros(p)
    limit = int(np.ceil(10 * (plan.t_stop + 1.0) / dt))
    for k in range(limit):
        if not running.any():
            break
        physical_advance(pa, xi, state, w, goal, dt, n_sub)
        travel = state.pump[0, :, _TRAVEL]
        reached = running & (travel >= plan.travel * (1 - 1e-9))
        # the nearer of the two steps around the crossing
        steps[reached] = np.where(
            plan.travel[reached] - before[reached] < travel[reached] - plan.travel[reached],
            k,
            k + 1,
        )
        running &= ~reached
        w[0, ~running, 0] = 0.0
        before = travel.copy()
    steps[running] = limit
    return steps
