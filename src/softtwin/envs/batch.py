"""TODO-DOC"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numba import njit

from softtwin.engine.rollout import GripperState, advance, kernel_arguments
from softtwin.engine.threads import run_blocks
from softtwin.envs.kernels import (
    _NO_NOISE,
    _NO_POS,
    _NO_ROWS,
    FLAG_COLUMNS,
    VALUE_COLUMNS,
    _first_nan,
    _observe,
    _prepare_inputs,
    _reward,
    _reward_and_observe,
    _vector_step_blocks,
    _vector_step_parallel,
)
from softtwin.envs.settings import NOISE_BLOCK, REWARD_TERMS, ControlSettings
from softtwin.model.softening import softening_factor


class RowGenerators:
    """The N generators of a vector environment, one per gripper, also as a numba typed list.

    Draws at a reset go through :func:`_draw_episodes`, one compiled call for all the rows being
    reset, in the order and with the algorithms of numpy's own ``standard_normal`` and
    ``random`` (numba implements numpy's); the generators' states advance exactly as they would
    under :meth:`GripperBatch.reset`'s per-row numpy calls. Making the typed list unboxes every
    generator (about 20 us each); it is made once per set of generators and again after
    unpickling (a typed list does not pickle).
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


class GripperBatch:
    """N grippers of one config, their episode state and the arrays the kernel reads and writes.

    Shapes: N grippers, F fingers, P pumps. Everything the hot path needs is allocated here
    once; a step is one :func:`advance` call between two small compiled loops (action checks
    before, rewards after) that read the kernel's state and never integrate it, or, for the
    vector environment, all three in one compiled call per thread (:meth:`vector_step`).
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
        self.w_cmd = np.zeros((n, p, 1))
        self.goal = np.zeros((n, p, 1))
        self._spread = np.zeros(0)  # advance's running max spread: not tracked (unused here)
        self._obs = np.zeros((n, s.obs_size), dtype=np.float32)
        self._rows = np.arange(n)
        self._target_map = a.pump_of if s.target_per == "pump" else np.arange(f)
        self._n_target_draws = p if s.target_per == "pump" else f
        n_noise = 2 * f + p
        if s.has_noise:
            self._noise = np.zeros((n, NOISE_BLOCK, n_noise))
            self._noise_pos = np.zeros(n, dtype=np.int64)
        else:
            self._noise = None
            self._noise_pos = None
        self._weights = np.array([s.reward_weights[t] for t in REWARD_TERMS])
        self._u = np.zeros(max(f, p))  # scratch of the target draws
        self.action = np.zeros((n, p))
        # packed results of a step, and named views of them
        self.values = np.zeros((n, len(VALUE_COLUMNS)))
        self.flags = np.zeros((n, len(FLAG_COLUMNS)), dtype=bool)
        self._bind_views()

    _VIEWS = (
        "terms",
        "reward",
        "tracking_error",
        "spread",
        "over_pressure",
        "unstable",
        "terminated",
    )

    def _bind_views(self) -> None:
        k = len(REWARD_TERMS)
        self.terms = self.values[:, :k]
        self.reward = self.values[:, k]
        self.tracking_error = self.values[:, k + 1]
        self.spread = self.values[:, k + 2]
        self.over_pressure = self.flags[:, 0]
        self.unstable = self.flags[:, 1]
        self.terminated = self.flags[:, 2]

    def __getstate__(self):
        # views do not survive pickling as views; they are bound again on loading
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind_views()

    # ------------------------------------------------------------------ reset
    def reset(
        self,
        rows: np.ndarray,
        rngs: Sequence[np.random.Generator],
        targets: np.ndarray | None = None,
        new_gripper: bool = False,
    ) -> None:
        """Start new episodes for ``rows`` (indices), drawing from ``rngs`` (one per row, or a
        :class:`RowGenerators` of all N grippers: the same draws, in one compiled call).

        Per row, in this order: parameter draws xi (F, 2) (standard normal, when domain
        randomisation is on), targets (``low + (high - low) * u`` with P or F uniform draws u in
        [0, 1), unless ``targets`` (len(rows), F) is given), the first block of sensor noise
        (standard normal, when noise is on). Softening (effective and completed cycles, the
        armed flags) carries over unless ``new_gripper``.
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
                np.asarray(self._target_map, dtype=np.int64),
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
        if new_gripper:
            st.reset_where(mask)
        else:
            st.reset_where(mask, n_eff=st.n_eff[mask], cycles=st.cycles[mask], armed=st.armed[mask])
        self.elapsed[mask] = 0

    # ------------------------------------------------------------------- step
    def step(self, action: np.ndarray, rngs_of_rows=None) -> np.ndarray | None:
        """Advance every gripper by one control period under ``action`` (N, P).

        Actions are clipped to [-1, 1] component by component and zeroed inside the deadband; a
        NaN raises ValueError before anything moves. The step's quantities are left in
        :attr:`values` (N, 8; columns :data:`VALUE_COLUMNS`) and :attr:`flags` (N, 3; columns
        :data:`FLAG_COLUMNS`), with named views :attr:`terms` (N, 5), :attr:`reward`,
        :attr:`tracking_error` (rad, mean over fingers), :attr:`spread` (rad),
        :attr:`over_pressure`, :attr:`unstable`, :attr:`terminated`; :attr:`action` holds the
        applied actions and ``w_cmd[:, :, 0]`` the commanded motor speeds (rad/s).

        With ``rngs_of_rows`` (see :meth:`observe`) the observations of the new state are made in
        the same compiled call and returned (a view of an internal buffer); without, None.
        """
        s, st = self.settings, self.state
        a = s.arrays
        self.apply_actions(action)
        self.advance_period()
        if rngs_of_rows is None:
            _reward(
                st.theta,
                st.omega,
                st.pressure,
                self.target,
                self.action,
                a.max_pressure,
                s.omega_limit,
                self._weights,
                s.control_period,
                self.values,
                self.flags,
                self.elapsed,
            )
            return None
        noise, pos = self._noise_for(rngs_of_rows)
        _reward_and_observe(
            st.theta,
            st.omega,
            st.pressure,
            self.target,
            self.action,
            a.max_pressure,
            s.omega_limit,
            self._weights,
            s.control_period,
            self.values,
            self.flags,
            self.elapsed,
            noise,
            pos,
            s.noise_std,
            s.obs_low,
            s.obs_high,
            self._obs,
        )
        return self._obs

    def apply_actions(self, action: np.ndarray, skip: np.ndarray = _NO_ROWS) -> None:
        """Clip ``action`` (N, P), apply the deadband and set the motor commands of the next
        :meth:`advance_period`; rows with ``skip[r]`` ((N,) bool) get action 0. A NaN raises
        ValueError naming it."""
        s = self.settings
        a = s.arrays
        bad = _prepare_inputs(
            action,
            skip,
            a.max_speed,
            a.stroke,
            s.action_deadband,
            self.action,
            self.w_cmd,
            self.goal,
        )
        self._raise_nan(bad)

    def _raise_nan(self, bad: int) -> None:
        if bad >= 0:
            r, j = divmod(bad, self.settings.n_pumps)
            where = f"action[{j}]" if self.n == 1 else f"action[{r}, {j}]"
            raise ValueError(
                f"{where} is NaN: allowed a value in [-1, 1] (larger ones are clipped)"
            )

    def vector_step(
        self,
        action,
        noise,
        noise_pos,
        max_steps,
        resetting,
        obs,
        values,
        flags,
        motor,
        cycles_out,
        done,
    ) -> int:
        """One step of every gripper, none being reset: :meth:`apply_actions`,
        :meth:`advance_period` and :func:`_vector_step` in one compiled call per thread, the
        batch split into block ranges as :func:`advance` splits it. The ranges run in a numba
        parallel region (a hand-over of microseconds) when
        :func:`softtwin.engine.rollout.parallel_region_begin` allows it, else on the engine's
        thread pool (tens of microseconds); a NaN action raises before anything changes. The
        results are the same, bit for bit, as those three calls in turn whatever the path;
        returns the number of rows done."""
        action = np.ascontiguousarray(action)
        self._raise_nan(_first_nan(action))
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
        tail = (
            a.max_speed,
            a.stroke,
            s.action_deadband,
            self.action,
            *kargs,
            self.target,
            a.max_pressure,
            s.omega_limit,
            self._weights,
            s.control_period,
            noise,
            noise_pos,
            s.noise_std,
            s.obs_low,
            s.obs_high,
            self.elapsed,
            max_steps,
            resetting,
            obs,
            values,
            flags,
            motor,
            cycles_out,
            done,
        )
        done_rows = run_blocks(
            self.n,
            1,
            lambda lo, hi: _vector_step_blocks(lo, hi, action, *tail),
            region=lambda bounds: _vector_step_parallel(bounds, action, *tail),
        )
        return int(sum(done_rows))

    def advance_period(self) -> None:
        """Advance every gripper by one control period under the commands set by
        :meth:`apply_actions` (one kernel call)."""
        s = self.settings
        advance(
            s.arrays,
            self.xi,
            self.state,
            self.w_cmd,
            self.goal,
            s.control_period,
            s.substeps,
            max_spread=self._spread,
        )

    # ------------------------------------------------------------ observation
    def observe(self, rngs_of_rows) -> np.ndarray:
        """Observations (N, D) float32, sensor noise added, clipped to the bounds, NaN as 0.

        Returns a view of an internal buffer: copy it before handing it out. ``rngs_of_rows(rows)``
        gives the generators of ``rows``; it is called only when sensor noise is on and a row has
        used up its block of noise (the next block is drawn then).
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
        return self._obs

    def noise_for(self, rngs_of_rows):
        """(noise, cursors) of the next observation, refilling used-up blocks (see
        :meth:`observe`); empty arrays without sensor noise."""
        return self._noise_for(rngs_of_rows)

    def _noise_for(self, rngs_of_rows):
        if self._noise is None:
            return _NO_NOISE, _NO_POS
        self._refill_noise(rngs_of_rows)
        return self._noise, self._noise_pos

    def _refill_noise(self, rngs_of_rows) -> None:
        done = np.flatnonzero(self._noise_pos >= NOISE_BLOCK)
        if done.size == 0:
            return
        for i, rng in zip(done, rngs_of_rows(done)):
            self._noise[i] = rng.standard_normal(self._noise.shape[1:])
        self._noise_pos[done] = 0

    # ------------------------------------------------------------------- info
    def softening(self) -> np.ndarray:
        """Stiffness factor s(N) per gripper and finger (N, F)."""
        a = self.settings.arrays
        return softening_factor(self.state.n_eff, a.d_inf, a.n_c)

    def reset_info(self) -> dict[str, Any]:
        """What a reset reports per gripper: targets, completed cycles, softening factor."""
        return {
            "target": self.target.copy(),
            "cycles": self.state.cycles.copy(),
            "softening": self.softening(),
        }

    def softening_state(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Copies of (n_eff, cycles, armed) of ``rows``."""
        st = self.state
        return st.n_eff[rows].copy(), st.cycles[rows].copy(), st.armed[rows].copy()

    def restore_softening(self, rows: np.ndarray, saved) -> None:
        st = self.state
        st.n_eff[rows], st.cycles[rows], st.armed[rows] = saved
