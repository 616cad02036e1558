"""The batch of N grippers that both control environments step: its arrays, resets and steps.

:class:`GripperBatch` owns the episode state of N grippers of one config (the kernel's
:class:`~softtwin.engine.rollout.GripperState`, parameter draws, targets, step counts, sensor
noise) and every array a step needs, allocated once. It draws from the generators it is given
and never from a global one; :class:`RowGenerators` hands N of them to compiled code. The single
environment is a batch of one, the vector environment a batch of N; neither integrates anything
itself.

The path of a step. ``GripperControlEnv.step`` and ``GripperControlVectorEnv.step`` check the
shape of the actions (:func:`~softtwin.envs.settings.check_actions`) and call
:meth:`GripperBatch.step` (the single environment :meth:`GripperBatch.step_small`, the same
call with its arguments kept from step to step), which refuses a NaN action before anything
moves, refills the sensor noise of rows that used up their block, packs the kernel's arrays
(:func:`softtwin.engine.rollout.kernel_arguments`) and hands the batch to the engine once:
:func:`softtwin.engine.threads.run_blocks` runs :func:`~softtwin.envs.kernels._vector_step_blocks`
on one thread, on several (a numba parallel region or the engine's pool), each call doing the
motor commands, one control period of the kernel (compiled into it), the rewards and the
observations of its rows, into a :class:`~softtwin.envs.kernels.StepArrays`. Only the vector
environment's step after some grippers ended takes :meth:`GripperBatch.step_resetting`: there the
kernel must run before the draws of the new episodes and the observations after them, so it is
three compiled calls (actions and kernel through :func:`softtwin.engine.rollout.advance`,
rewards, then the resets and the observations). Both paths give the same numbers for the rows
they share.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numba import njit, typeof
from numba.core.dispatcher import Dispatcher

from softtwin.engine.rollout import GripperState, advance, kernel_arguments
from softtwin.engine.threads import BLOCK, run_blocks
from softtwin.envs.kernels import (
    _NO_NOISE,
    _NO_POS,
    StepArrays,
    _first_nan,
    _observe,
    _prepare_inputs,
    _vector_observe,
    _vector_rewards,
    _vector_step_blocks,
    _vector_step_parallel,
)
from softtwin.envs.sensors import ObservationSensors
from softtwin.envs.settings import NOISE_BLOCK, REWARD_TERMS, ControlSettings
from softtwin.model.softening import softening_factor

__all__ = ["GripperBatch", "RowGenerators", "NO_TIME_LIMIT"]

#: ``max_steps`` of a step that never truncates (the single environment is truncated by
#: Gymnasium's ``TimeLimit``).
NO_TIME_LIMIT = int(np.iinfo(np.int64).max)

#: ``rngs_of_rows(rows)``: the generators of the grippers ``rows``, in that order.
RowsRngs = Callable[[np.ndarray], Sequence[np.random.Generator]]


def _compiled_for(dispatcher, args: tuple) -> Callable:
    """The compiled function ``dispatcher(*args)`` would run, typed once for these arguments
    (numba's ``Dispatcher.compile`` of their types: the overload in memory, else the disk
    cache's, else a compilation). Calling it skips the dispatcher's typing of every argument,
    so it may only be called with arguments of the same types: here always the same arrays.
    Anything but a dispatcher (a plain function standing in for it) is returned as it is."""
    if not isinstance(dispatcher, Dispatcher):
        return dispatcher
    return dispatcher.compile(tuple(typeof(a) for a in args))


class GripperBatch:
    """N grippers of one config, their episode state and the arrays the kernel reads and writes.

    Shapes: N grippers, F fingers, P pumps, D = 3 F + P observation entries. Everything the hot
    path needs is allocated here once; see the module docstring for the path of a step.

    Parameters
    ----------
    settings : ControlSettings
        The frozen settings of the environment (:func:`~softtwin.envs.settings.make_settings`).
    n : int
        Number of grippers, >= 1.

    Attributes
    ----------
    state : GripperState
        The kernel's state of the N grippers (angles rad, velocities rad/s, pressures kPa, ...).
    xi : numpy.ndarray
        (N, F, 2) standard normal draws of each finger's damping ratio and natural frequency.
    target : numpy.ndarray
        (N, F) target angles of the current episodes, rad.
    elapsed : numpy.ndarray
        (N,) int64 steps since each gripper's reset.
    action : numpy.ndarray
        (N, P) actions of the last step as applied (clipped, deadband zeroed).
    w_cmd, goal : numpy.ndarray
        (N, P, 1) commanded motor speeds (rad/s) and travel goals (rad) of the last step.
    weights : numpy.ndarray
        (5,) reward weights in :data:`~softtwin.envs.settings.REWARD_TERMS` order.
    """

    def __init__(self, settings: ControlSettings, n: int):
        self.settings = s = settings
        self.n = n
        a = s.arrays
        f, p = a.n_fingers, a.n_pumps
        self.state = GripperState.initial(n, a)
        self.xi = np.zeros((n, f, 2))
        self.target = np.zeros((n, f))
        self.elapsed = np.zeros(n, dtype=np.int64)
        self.action = np.zeros((n, p))
        self.w_cmd = np.zeros((n, p, 1))
        self.goal = np.zeros((n, p, 1))
        self.weights = np.array([s.reward_weights[t] for t in REWARD_TERMS])
        self._spread = np.zeros(0)  # the kernel's running max spread: not tracked (unused here)
        self._obs = np.zeros((n, s.obs_size), dtype=np.float32)
        self._no_reset = np.zeros(n, dtype=bool)
        self._step_args = None  # see _step_arguments
        self._small_call = None  # see step_small
        self._action_in = np.zeros((n, p))  # step_small's copy of the actions
        self._target_map = np.asarray(
            a.pump_of if s.target_per == "pump" else np.arange(f), dtype=np.int64
        )
        self._n_target_draws = p if s.target_per == "pump" else f
        self.sensors = ObservationSensors.of(s, n)  # None with ideal sensors (envs/sensors.py)
        self._u = np.zeros(max(f, p))  # scratch of the compiled target draws
        if s.has_noise:
            self._noise = np.zeros((n, NOISE_BLOCK, 2 * f + p))
            self._noise_pos = np.zeros(n, dtype=np.int64)
        else:
            self._noise = None
            self._noise_pos = None

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        rows: np.ndarray,
        rngs: Sequence[np.random.Generator],
        targets: np.ndarray | None = None,
        new_gripper: bool = False,
    ) -> None:
        """Start new episodes for ``rows``.

        Per row, in this order: parameter draws xi (F, 2) (standard normal, when domain
        randomisation is on), targets (``low + (high - low) * u`` with P or F uniform draws u in
        [0, 1), unless ``targets`` is given), the first block of sensor noise (standard normal,
        when noise is on). Softening (effective and completed cycles, the armed flags) carries
        over unless ``new_gripper``.

        Parameters
        ----------
        rows : array_like of int
            Indices of the grippers to reset.
        rngs : sequence of numpy.random.Generator or RowGenerators
            One generator per row of ``rows``, or a :class:`RowGenerators` of all N grippers
            (the same draws, in one compiled call).
        targets : numpy.ndarray, optional
            (len(rows), F) target angles, rad, instead of drawn ones.
        new_gripper : bool, optional
            Start the rows with fresh fingers (no softening).
        """
        s = self.settings
        f = s.n_fingers
        lo, hi = s.target_range
        rows = np.asarray(rows, dtype=np.int64)
        if isinstance(rngs, RowGenerators):  # all rows' draws in one compiled call
            if targets is not None:
                self.target[rows] = targets
            noise = self._noise if self._noise is not None else _NO_NOISE
            pos = self._noise_pos if self._noise is not None else _NO_POS
            _draw_episodes(
                rngs.typed,
                rows,
                self.xi,
                self.target,
                lo,
                hi,
                self._target_map,
                self._n_target_draws,
                s.domain_randomization,
                targets is None,
                noise,
                pos,
                self._u,
            )
            self._restart(rows, new_gripper)
            return
        rngs = list(rngs)
        # one generator call per row and quantity, gathered into one assignment each
        if s.domain_randomization:
            self.xi[rows] = np.stack([rng.standard_normal((f, 2)) for rng in rngs])
        if targets is None:
            u = np.stack([rng.random(self._n_target_draws) for rng in rngs])
            self.target[rows] = (lo + (hi - lo) * u)[:, self._target_map]
        else:
            self.target[rows] = targets
        if self._noise is not None:
            shape = self._noise.shape[1:]
            self._noise[rows] = np.stack([rng.standard_normal(shape) for rng in rngs])
            self._noise_pos[rows] = 0
        self._restart(rows, new_gripper)

    def _restart(self, rows: np.ndarray, new_gripper: bool) -> None:
        mask = np.zeros(self.n, dtype=bool)
        mask[rows] = True
        st = self.state
        if self.sensors is not None:
            self.sensors.restart(rows)
        if new_gripper:
            st.reset_where(mask)
        else:
            st.reset_where(mask, n_eff=st.n_eff[mask], cycles=st.cycles[mask], armed=st.armed[mask])
        self.elapsed[mask] = 0

    # ------------------------------------------------------------------- step
    def step(
        self,
        action: np.ndarray,
        rngs_of_rows: RowsRngs,
        out: StepArrays,
        done: np.ndarray,
        max_steps: int = NO_TIME_LIMIT,
    ) -> int:
        """Advance every gripper by one control period under ``action``, none being reset.

        Actions are clipped to [-1, 1] component by component and zeroed inside the deadband; a
        NaN raises ValueError before anything moves. The motor commands, the kernel, the rewards
        and the observations run in one compiled call per thread slice, the batch split into
        block ranges by :func:`softtwin.engine.threads.run_blocks` (a numba parallel region
        where it allows one, else the engine's pool); the numbers are the same, bit for bit,
        whatever the split.

        Parameters
        ----------
        action : numpy.ndarray
            (N, P) float actions in [-1, 1] (larger ones are clipped).
        rngs_of_rows : callable
            ``rngs_of_rows(rows)`` gives the generators of ``rows``; called only when sensor
            noise is on and a row has used up its block of noise (the next block is drawn then).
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
        action = np.ascontiguousarray(action)
        self._raise_nan(_first_nan(action))
        noise, pos = self._noise_for(rngs_of_rows)
        head, rest = self._step_arguments(max_steps)
        tail = (*head, noise, pos, *rest, *out, done)
        done_rows = run_blocks(
            self.n,
            1,
            lambda lo, hi: _vector_step_blocks(lo, hi, action, *tail),
            region=lambda bounds: _vector_step_parallel(bounds, action, *tail),
        )
        if self.sensors is not None:
            self.sensors.apply(out.obs, stepped=True)
        return int(sum(done_rows))

    def step_small(
        self,
        action: np.ndarray,
        rngs_of_rows: RowsRngs,
        out: StepArrays,
        done: np.ndarray,
        max_steps: int = NO_TIME_LIMIT,
    ) -> int:
        """:meth:`step` on the calling thread, for a batch never split over threads (the
        single environment's batch of one); the same numbers.

        The actions are copied into the batch's own float64 array (exactly: the step computes in
        float64) and the compiled call's whole argument tuple, ``out`` and ``done`` included, is
        made once and kept with the compiled function for exactly those arguments' types (the
        dispatcher would type all 52 arguments again at every call, about a tenth of a single
        environment's step), so that a step pays the call and little else. ``out`` and ``done``
        should be the same arrays from step to step (another pair makes the tuple again). A
        subclass that overrides :meth:`step` is stepped by its own :meth:`step`.

        Parameters
        ----------
        action : array_like
            (N, P) actions in [-1, 1], or anything that broadcasts to (N, P) (a (P,) array).
        rngs_of_rows, out, done, max_steps
            As in :meth:`step`.

        Returns
        -------
        int
            How many grippers are done.
        """
        if type(self).step is not GripperBatch.step:  # a tier with its own step takes it
            return self.step(
                np.reshape(action, self.action.shape), rngs_of_rows, out, done, max_steps
            )
        buf = self._action_in
        buf[...] = action
        self._raise_nan(_first_nan(buf))
        noise, pos = self._noise_for(rngs_of_rows)  # refills used-up blocks in place
        head, rest = self._step_arguments(max_steps)
        c = self._small_call
        if c is None or c[0] is not head or c[1] is not out or c[2] is not done:
            args = (0, -(-self.n // BLOCK), buf, *head, noise, pos, *rest, *out, done)
            c = self._small_call = (head, out, done, args, _compiled_for(_vector_step_blocks, args))
        n_done = c[4](*c[3])
        if self.sensors is not None:
            self.sensors.apply(out.obs, stepped=True)
        return int(n_done)

    def __getstate__(self):
        # the kept call holds a compiled function, which does not pickle; a step makes it again
        return {**self.__dict__, "_small_call": None}

    def _step_arguments(self, max_steps: int) -> tuple:
        """The compiled step's arguments before and after the noise block, made once.

        Every array in them is the batch's own and is updated in place, so the tuples stay
        valid from step to step; they are made again for another ``max_steps`` or when the
        state's softening cache is remade. Building them takes longer than a single gripper's
        step, which is why they are kept.
        """
        key = (max_steps, id(self.state.soft), id(self.state.soft_key))
        if self._step_args is None or self._step_args[0] != key:
            s = self.settings
            a = s.arrays
            kargs = kernel_arguments(
                a,
                self.xi,
                self.state,
                self.w_cmd,
                self.goal,
                s.control_period,
                s.substeps,
                self._spread,
            )
            head = (
                a.max_speed,
                a.stroke,
                s.action_deadband,
                self.action,
                *kargs,
                self.target,
                a.max_pressure,
                s.omega_limit,
                self.weights,
                s.control_period,
            )
            rest = (
                s.noise_std,
                s.obs_low,
                s.obs_high,
                self.elapsed,
                max_steps,
                self._no_reset,
            )
            self._step_args = (key, head, rest)
        return self._step_args[1], self._step_args[2]

    def step_resetting(
        self,
        action: np.ndarray,
        resetting: np.ndarray,
        rngs: RowGenerators,
        rngs_of_rows: RowsRngs,
        out: StepArrays,
        done: np.ndarray,
        max_steps: int = NO_TIME_LIMIT,
    ) -> int:
        """A step that starts new episodes for the ``resetting`` grippers (autoreset).

        The other grippers step as in :meth:`step`. The resetting ones ignore their action (0,
        NaN included), their step is discarded (their softening restored, their values 0 and
        flags False) and they are reset with draws from ``rngs``; every gripper is then
        observed.

        Parameters
        ----------
        action : numpy.ndarray
            (N, P) float actions in [-1, 1] (larger ones are clipped).
        resetting : numpy.ndarray
            (N,) bool, the grippers to reset.
        rngs : RowGenerators
            The generators of all N grippers.
        rngs_of_rows : callable
            As in :meth:`step`.
        out : StepArrays
            Where the step's observations, values, flags, motor speeds and cycles go.
        done : numpy.ndarray
            (N,) bool, set to terminated or truncated per gripper (False where reset).
        max_steps : int, optional
            Steps after which a gripper is truncated (default: never).

        Returns
        -------
        int
            How many grippers are done.
        """
        s, st = self.settings, self.state
        a = s.arrays
        rows = np.flatnonzero(resetting)
        bad = _prepare_inputs(
            action,
            resetting,
            a.max_speed,
            a.stroke,
            s.action_deadband,
            self.action,
            self.w_cmd,
            self.goal,
        )
        self._raise_nan(bad)
        saved = st.n_eff[rows].copy(), st.cycles[rows].copy(), st.armed[rows].copy()
        advance(
            a,
            self.xi,
            st,
            self.w_cmd,
            self.goal,
            s.control_period,
            s.substeps,
            max_spread=self._spread,
        )
        _vector_rewards(
            st.theta,
            st.omega,
            st.pressure,
            self.target,
            self.action,
            a.max_pressure,
            s.omega_limit,
            self.weights,
            s.control_period,
            self.elapsed,
            resetting,
            out.values,
            out.flags,
        )
        st.n_eff[rows], st.cycles[rows], st.armed[rows] = saved
        self.reset(rows, rngs)
        noise, pos = self._noise_for(rngs_of_rows)
        n_done = _vector_observe(
            st.theta,
            st.omega,
            st.pressure,
            self.target,
            noise,
            pos,
            s.noise_std,
            s.obs_low,
            s.obs_high,
            self.w_cmd,
            st.cycles,
            self.elapsed,
            max_steps,
            s.control_period,
            resetting,
            out.obs,
            out.values,
            out.flags,
            out.motor,
            out.cycles,
            done,
        )
        if self.sensors is not None:
            self.sensors.apply(out.obs, stepped=True)
        return n_done

    def _raise_nan(self, bad: int) -> None:
        if bad >= 0:
            r, j = divmod(bad, self.settings.n_pumps)
            where = f"action[{j}]" if self.n == 1 else f"action[{r}, {j}]"
            raise ValueError(
                f"{where} is NaN: allowed a value in [-1, 1] (larger ones are clipped)"
            )

    # ------------------------------------------------------------ observation
    def observe(self, rngs_of_rows: RowsRngs) -> np.ndarray:
        """Observations of the current state: sensor noise added, clipped to the bounds, NaN
        as 0.

        Parameters
        ----------
        rngs_of_rows : callable
            As in :meth:`step`.

        Returns
        -------
        numpy.ndarray
            (N, D) float32, a view of an internal buffer: copy it before handing it out.
        """
        s, st = self.settings, self.state
        noise, pos = self._noise_for(rngs_of_rows)
        _observe(
            st.theta,
            st.omega,
            st.pressure,
            self.target,
            noise,
            pos,
            s.noise_std,
            s.obs_low,
            s.obs_high,
            self._obs,
        )
        if self.sensors is not None:
            self.sensors.apply(self._obs, stepped=False)
        return self._obs

    def observe_rows(self, rows: np.ndarray) -> np.ndarray:
        """Observations of ``rows`` only, which must have just been reset (their sensor-noise
        blocks are fresh); the other rows' noise cursors do not move.

        Parameters
        ----------
        rows : numpy.ndarray
            Indices of the grippers to observe.

        Returns
        -------
        numpy.ndarray
            (len(rows), D) float32, a new array.
        """
        s, st = self.settings, self.state
        if self._noise is None:
            noise, pos = _NO_NOISE, _NO_POS
        else:
            noise, pos = self._noise[rows], self._noise_pos[rows]
        obs = np.empty((rows.size, s.obs_size), dtype=np.float32)
        _observe(
            st.theta[rows],
            st.omega[rows],
            st.pressure[rows],
            self.target[rows],
            noise,
            pos,
            s.noise_std,
            s.obs_low,
            s.obs_high,
            obs,
        )
        if self._noise is not None:
            self._noise_pos[rows] = pos
        if self.sensors is not None:
            self.sensors.apply(obs, stepped=False, rows=rows)
        return obs

    def _noise_for(self, rngs_of_rows: RowsRngs):
        """(noise, cursors) of the next observation, refilling used-up blocks; empty arrays
        without sensor noise."""
        if self._noise is None:
            return _NO_NOISE, _NO_POS
        used_up = np.flatnonzero(self._noise_pos >= NOISE_BLOCK)
        if used_up.size:
            for i, rng in zip(used_up, rngs_of_rows(used_up)):
                self._noise[i] = rng.standard_normal(self._noise.shape[1:])
            self._noise_pos[used_up] = 0
        return self._noise, self._noise_pos

    # ------------------------------------------------------------------- info
    def softening(self) -> np.ndarray:
        """Stiffness factor s(N) per gripper and finger.

        Returns
        -------
        numpy.ndarray
            (N, F), 1 for a fresh finger, falling towards ``d_inf`` as it completes cycles.
        """
        a = self.settings.arrays
        return softening_factor(self.state.n_eff, a.d_inf, a.n_c)

    def reset_info(self) -> dict[str, Any]:
        """What a reset reports per gripper.

        Returns
        -------
        dict
            ``target`` (N, F) rad, ``cycles`` (N, F) completed and ``softening`` (N, F).
        """
        return {
            "target": self.target.copy(),
            "cycles": self.state.cycles.copy(),
            "softening": self.softening(),
        }


class RowGenerators:
    """The N generators of a vector environment, one per gripper, also as a numba typed list.

    Draws at a reset go through :func:`_draw_episodes`, one compiled call for all the rows being
    reset, in the order and with the algorithms of numpy's own ``standard_normal`` and
    ``random`` (numba implements numpy's); the generators' states advance exactly as they would
    under :meth:`GripperBatch.reset`'s per-row numpy calls. Making the typed list unboxes every
    generator (about 20 us each); it is made once per set of generators and again after
    unpickling (a typed list does not pickle).

    Parameters
    ----------
    rngs : sequence of numpy.random.Generator
        One generator per gripper, in row order.
    """

    def __init__(self, rngs: Sequence[np.random.Generator]):
        self.rngs = list(rngs)
        self._typed = None

    def __len__(self) -> int:
        return len(self.rngs)

    def __getitem__(self, i) -> np.random.Generator:
        return self.rngs[i]

    @property
    def typed(self):
        """The generators as a numba typed list (made on first use)."""
        if self._typed is None:
            self._typed = _typed_generators(self.rngs)
        return self._typed

    def __getstate__(self):
        return {"rngs": self.rngs}

    def __setstate__(self, state):
        self.rngs = state["rngs"]
        self._typed = None


@njit(cache=True)
def _push_generator(lst, g):  # pragma: no cover - numba
    lst.append(g)


def _typed_generators(rngs):
    from numba import typed, typeof

    lst = typed.List.empty_list(typeof(rngs[0]))
    for g in rngs:
        _push_generator(lst, g)
    return lst


@njit(cache=True)
def _draw_episodes(
    gens,
    rows,
    xi,
    target,
    lo,
    hi,
    target_map,
    n_target_draws,
    draw_xi,
    draw_target,
    noise,
    noise_pos,
    u,
):  # pragma: no cover - numba
    """The draws of a reset for ``rows``, row by row from ``gens[row]``, in
    :meth:`GripperBatch.reset`'s order: xi (F, 2) standard normal (if ``draw_xi``), targets
    ``lo + (hi - lo) * u`` from ``n_target_draws`` uniforms (if ``draw_target``; ``u`` is
    scratch), a block of sensor noise (if ``noise`` has rows; its cursor goes to 0)."""
    f = xi.shape[1]
    for k in range(rows.shape[0]):
        r = rows[k]
        g = gens[r]
        if draw_xi:
            for i in range(f):
                for c in range(2):
                    xi[r, i, c] = g.standard_normal()
        if draw_target:
            for q in range(n_target_draws):
                u[q] = g.random()
            for i in range(f):
                target[r, i] = lo + (hi - lo) * u[target_map[i]]
        if noise.shape[0] > 0:
            for q in range(noise.shape[1]):
                for c in range(noise.shape[2]):
                    noise[r, q, c] = g.standard_normal()
            noise_pos[r] = 0
