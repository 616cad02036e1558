"""Step-response metrics: one function for measured and simulated traces alike.

The definitions follow :func:`control.step_info` (python-control), measured on the response
normalised from its initial value to its steady value, so a falling response (a deflation)
is measured like a rising one:

- rise time: from the first crossing of 10% to the first crossing of 90% of the change;
- settling time: the time after which the response stays within 2% of the steady value
  (relative to the change);
- overshoot: percent by which the response passes its steady value;
- peak and peak time: the extreme value in the direction of the change and its first time.

Identification takes its initial guesses from these numbers, and validation compares the
measured and the simulated trace with the same function.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["StepInfo", "damping_from_overshoot", "step_info"]


@dataclass(frozen=True)
class StepInfo:
    """Step metrics of one response; undefined ones (no change, never reaching 90%) are NaN.

    Parameters
    ----------
    rise_time : float
        From the first crossing of 10% to the first crossing of 90% of the change, s.
    settling_time : float
        Time from the first sample after which the response stays within 2% of the change
        around its steady value, s.
    overshoot : float
        How far the response passes its steady value, percent of the change.
    peak : float
        The extreme value in the direction of the change (the response's unit, rad for an
        angle).
    peak_time : float
        Time of the first peak from the first sample, s.
    steady_state : float
        The steady value (the response's unit).
    initial : float
        The value the response starts from (the response's unit).
    """

    rise_time: float
    settling_time: float
    overshoot: float
    peak: float
    peak_time: float
    steady_state: float
    initial: float

    def to_dict(self) -> dict:
        """JSON-ready dict (NaN becomes None)."""
        return {
            k: (None if isinstance(v, float) and not math.isfinite(v) else v)
            for k, v in asdict(self).items()
        }


def step_info(
    t,
    y,
    *,
    final_value: float | None = None,
    initial_value: float | None = None,
    final_fraction: float = 0.1,
    settling_threshold: float = 0.02,
    rise_limits: tuple[float, float] = (0.1, 0.9),
) -> StepInfo:
    """Step metrics of a response ``y`` (any unit) sampled at times ``t`` (s).

    Parameters
    ----------
    t, y : array_like
        Equal-length 1-D arrays; ``t`` increasing, s. Times are reported from ``t[0]``.
    final_value : float, optional
        Steady value; default: the mean of the last ``final_fraction`` of the samples (the last
        sample when that is a single one), which averages out sensor noise.
    initial_value : float, optional
        Value the response starts from; default ``y[0]``.
    final_fraction : float, optional
        The fraction of the samples, at the end, averaged for the default ``final_value``.
    settling_threshold, rise_limits : float, tuple of float, optional
        As in :func:`control.step_info`: the settling band and the rise's start and end, as
        fractions of the change.

    Returns
    -------
    StepInfo

    Raises
    ------
    ValueError
        If ``t`` and ``y`` are not 1-D arrays of one length of at least 2.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.linspace(0.0, 10.0, 1001)
    >>> info = step_info(t, 1.0 - np.exp(-t), final_value=1.0)
    >>> round(info.rise_time, 2), info.overshoot
    (2.2, 0.0)
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float)
    if t.ndim != 1 or t.shape != y.shape or t.size < 2:
        raise ValueError(
            f"t and y must be 1-D arrays of the same length >= 2; got {t.shape}, {y.shape}"
        )
    y0 = float(y[0]) if initial_value is None else float(initial_value)
    if final_value is None:
        n_tail = max(1, int(round(final_fraction * y.size)))
        yss = float(np.mean(y[-n_tail:]))
    else:
        yss = float(final_value)
    nan = float("nan")
    change = yss - y0
    if not math.isfinite(change) or change == 0.0:
        return StepInfo(nan, nan, nan, nan, nan, yss, y0)
    u = (y - y0) / change
    tt = t - t[0]
    lo = np.flatnonzero(u >= rise_limits[0])
    hi = np.flatnonzero(u >= rise_limits[1])
    rise = float(tt[hi[0]] - tt[lo[0]]) if lo.size and hi.size else nan
    outside = np.flatnonzero(np.abs(u - 1.0) >= settling_threshold)
    settled = 0 if outside.size == 0 else int(outside[-1]) + 1
    settling = float(tt[settled]) if settled < tt.size else nan
    k_peak = int(np.argmax(u))
    overshoot = max(float(u[k_peak]) - 1.0, 0.0) * 100.0
    return StepInfo(
        rise_time=rise,
        settling_time=settling,
        overshoot=overshoot,
        peak=float(y[k_peak]),
        peak_time=float(tt[k_peak]),
        steady_state=yss,
        initial=y0,
    )


def damping_from_overshoot(overshoot: float) -> float:
    """Return the damping ratio of a second-order step response with this overshoot.

    zeta = -ln(OS) / sqrt(pi^2 + ln(OS)^2), OS as a fraction.

    Parameters
    ----------
    overshoot : float
        The overshoot, percent of the change.

    Returns
    -------
    float
        The damping ratio; NaN without an overshoot.
    """
    if not math.isfinite(overshoot) or overshoot <= 0.0:
        return float("nan")
    lnos = math.log(overshoot / 100.0)
    return -lnos / math.sqrt(math.pi**2 + lnos**2)
