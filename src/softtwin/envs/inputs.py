"""What the environments accept from a caller: action arrays and reset options, checked
before they reach the batch.

Only the type and shape are checked here, with one vectorised test per step: numbers (floats
or integers; no strings, booleans, complex numbers or objects), the action space's shape. The
values' rule (NaN refused, finite values clipped to [-1, 1], the deadband) stays in the step
itself, which names the offending entry.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from softtwin.envs.settings import check_actions

__all__ = ["checked_actions", "checked_target_option", "no_options"]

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


def checked_actions(action, shape: tuple[int, ...]) -> np.ndarray:
    """The actions as a float array of ``shape``, or a ValueError naming what is wrong.

    Parameters
    ----------
    action : array_like
        The actions given to ``step``, normalised motor speeds (dimensionless).
    shape : tuple of int
        (N, P): grippers and pumps.

    Returns
    -------
    numpy.ndarray
        Float actions of ``shape`` (:func:`softtwin.envs.settings.check_actions`).

    Raises
    ------
    ValueError
        If ``action`` is not numeric (strings, booleans, complex numbers, None) or does not
        have N P entries.

    Examples
    --------
    >>> checked_actions([0.5], (1, 1)).tolist()
    [[0.5]]
    """
    return check_actions(_number_array(action, "action"), shape)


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
