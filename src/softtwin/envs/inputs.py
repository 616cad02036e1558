"""What the environments accept from a caller: action arrays and reset options, checked
before they reach the batch.

An action must be numbers (floats or integers; no strings, booleans, complex numbers or
objects) of the action space's shape, every entry inside the space's [-1, 1] up to
:data:`ACTION_TOLERANCE`: an entry outside it (finite, infinite or NaN) raises a ValueError
naming the environment, the entry, its value and the range, before anything moves. A policy
whose actions are unbounded (a Gaussian's samples) is wrapped in
``gymnasium.wrappers.ClipAction`` (``gymnasium.wrappers.vector.ClipAction`` for the vector
environment), which clips them to the space in the open. The range test is one vectorised
min and max per step (a loop in Python for a few entries, which is faster there); the deadband
stays in the step itself.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from softtwin.envs.kernels import _first_outside
from softtwin.envs.settings import check_actions

__all__ = [
    "ACTION_TOLERANCE",
    "checked_action",
    "checked_actions",
    "checked_target_option",
    "no_options",
]

#: How far past +-1 an action entry may lie and still be taken (as +-1): the rounding of a
#: float32 cast or of float64 arithmetic near the bounds (1 + 1e-6 is about 8 float32 units in
#: the last place at 1); anything farther is refused.
ACTION_TOLERANCE = 1e-6
#: The largest accepted magnitude of an action entry.
_ACTION_LIMIT = 1.0 + ACTION_TOLERANCE
#: Actions of at most this many entries are range-checked entry by entry, larger float ones in
#: one compiled pass (integer ones by numpy's min and max).
_FEW = 16

#: numpy kinds of the arrays an action may be: float, signed and unsigned integer.
_NUMBER_KINDS = "fiu"


def _number_array(value, where: str) -> np.ndarray:
    a = value if isinstance(value, np.ndarray) else None
    if a is None:
        try:
            a = np.asarray(value)
        except (ValueError, TypeError) as err:  # ragged nesting
            raise ValueError(f"{where}: not an array of numbers ({err})") from None
    if a.dtype.kind not in _NUMBER_KINDS:
        raise ValueError(
            f"{where}: expected numbers (float or int), got dtype {a.dtype} "
            f"({type(value).__name__})"
        )
    return a


def checked_actions(
    action, shape: tuple[int, ...], env: str = "GripperControlEnv", vector: bool = False
) -> np.ndarray:
    """The actions as a float array of ``shape``, or a ValueError naming what is wrong.

    Parameters
    ----------
    action : array_like
        The actions given to ``step``, normalised motor speeds (dimensionless), each entry in
        [-1, 1] (up to :data:`ACTION_TOLERANCE`).
    shape : tuple of int
        (N, P): grippers and entries of one gripper's action.
    env : str, optional
        The environment's name, put in the messages.
    vector : bool, optional
        True for a vector environment: entries are named ``action[row, j]`` and the message
        points to ``gymnasium.wrappers.vector.ClipAction``.

    Returns
    -------
    numpy.ndarray
        Float actions of ``shape`` (:func:`softtwin.envs.settings.check_actions`).

    Raises
    ------
    ValueError
        If ``action`` is not numeric (strings, booleans, complex numbers, None), does not
        have N P entries, or has an entry outside [-1, 1] (NaN and infinity included).

    Examples
    --------
    >>> checked_actions([0.5], (1, 1)).tolist()
    [[0.5]]
    >>> checked_actions([1.5], (1, 1))
    Traceback (most recent call last):
    ...
    ValueError: GripperControlEnv: action[0] = 1.5 is outside the action space [-1, 1]; \
wrap the environment in gymnasium.wrappers.ClipAction to clip unbounded actions to it
    """
    a = check_actions(_number_array(action, "action"), shape)
    # a NaN fails every comparison, so these tests refuse it too; a few entries are compared in
    # Python, where one numpy reduction alone costs more than the whole test
    if a.size <= _FEW:
        ok = all(-_ACTION_LIMIT <= x <= _ACTION_LIMIT for x in a.ravel().tolist())
    elif a.dtype == np.float32 or a.dtype == np.float64:
        ok = _first_outside(a.reshape(-1), _ACTION_LIMIT) < 0
    else:
        ok = a.min() >= -_ACTION_LIMIT and a.max() <= _ACTION_LIMIT
    if not ok:
        _refuse_range(a, env, vector)
    return a


def checked_action(action, shape: tuple[int, ...], env: str = "GripperControlEnv"):
    """:func:`checked_actions` for a single environment's action, taking a float array of the
    action space's shape (P,) as it is (after the range test) without the general path's
    conversions; anything else goes through :func:`checked_actions`.

    Parameters
    ----------
    action : array_like
        The action given to ``step``.
    shape : tuple of int
        (1, P).
    env : str, optional
        The environment's name, put in the messages.

    Returns
    -------
    numpy.ndarray
        Float actions of shape (P,) or ``shape``, each entry in [-1, 1] up to
        :data:`ACTION_TOLERANCE`.

    Raises
    ------
    ValueError
        As :func:`checked_actions`.
    """
    if (
        type(action) is np.ndarray
        and action.dtype.kind == "f"
        and action.shape == shape[1:]
        and all(-_ACTION_LIMIT <= x <= _ACTION_LIMIT for x in action.tolist())
    ):
        return action
    return checked_actions(action, shape, env)


def _refuse_range(a: np.ndarray, env: str, vector: bool) -> None:
    bad = int(np.flatnonzero(~(np.abs(a) <= _ACTION_LIMIT))[0])
    r, j = divmod(bad, a.shape[1])
    where = f"{env}: action[{r}, {j}]" if vector else f"{env}: action[{j}]"
    value = a[r, j]
    if np.isnan(value):  # clipping would not help: NaN stays NaN
        raise ValueError(f"{where} is NaN: allowed a value in [-1, 1]")
    wrapper = "gymnasium.wrappers.vector.ClipAction" if vector else "gymnasium.wrappers.ClipAction"
    raise ValueError(
        f"{where} = {value} is outside the action space [-1, 1]; wrap the environment in "
        f"{wrapper} to clip unbounded actions to it"
    )


def checked_target_option(options):
    """``options`` with its ``"target"`` checked to be numbers (the range is checked later).

    Parameters
    ----------
    options : mapping or None
        The reset options; the ``"target"`` entry (rad), when present, must be a number or
        an array of numbers.

    Returns
    -------
    mapping or None
        ``options`` itself.

    Raises
    ------
    ValueError
        If ``options["target"]`` holds something other than numbers.
    """
    if isinstance(options, Mapping) and options.get("target") is not None:
        t = _number_array(options["target"], "options['target']")
        if not np.isfinite(t).all():
            raise ValueError(f"options['target'] = {options['target']!r}: allowed finite angles")
    return options


def no_options(options, env: str) -> None:
    """Refuse reset options for an environment that takes none.

    Parameters
    ----------
    options : object
        The reset options given; None or an empty mapping pass.
    env : str
        The environment's name, put in the message.

    Raises
    ------
    ValueError
        If ``options`` is anything else.
    """
    if options is None or (isinstance(options, Mapping) and not options):
        return
    raise ValueError(f"options = {options!r}: {env} takes no reset options")
