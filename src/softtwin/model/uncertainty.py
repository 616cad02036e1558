"""Speed-dependent uncertainty of the Monte Carlo model (paper eqs. 4-5).

Per trial and finger two standard normal draws xi_zeta, xi_wn are made once; the sampled
parameters at motion speed v are

    zeta_dir = zeta_dir_nom + sigma_zeta(v) * c_i * xi_zeta
    wn       = wn_nom       + sigma_wn(v)   * c_i * xi_wn

with sigma(v) read from the speed-to-spread table: piecewise-linear inside it, linear
extrapolation below its first speed (never below 0), constant above its last. Draws are kept
positive by flooring at a fixed fraction of the nominal value (see :mod:`.params`).

Seeding: ``seed`` goes through :class:`numpy.random.SeedSequence`. Draws are made in blocks of
:data:`BLOCK` samples, block ``b`` from the child sequence with ``spawn_key=(stream, b)``, so
sample ``k`` gets the same draws whatever the batch size, chunking or thread count.
"""

from __future__ import annotations

import numpy as np

from softtwin.model.params import WN_FLOOR_FRACTION, ZETA_FLOOR_FRACTION, GripperArrays

__all__ = [
    "BLOCK",
    "sigma_at",
    "standard_draws",
    "sampled_parameters",
    "STREAM_PARAMETERS",
    "XI_ZETA",
    "XI_WN",
]

#: Samples per independently seeded block of draws.
BLOCK = 1024
#: Stream id of the parameter draws (other streams: sensor noise, exploration, ...).
STREAM_PARAMETERS = 0
#: Columns of the standard normal draws xi (samples, fingers, 2): xi_zeta and xi_wn.
XI_ZETA, XI_WN = 0, 1


def sigma_at(speed, table_speed, table_sigma):
    """Spread at a motion speed from a speed-to-spread table (paper eqs. 4-5).

    Piecewise-linear inside the table, extrapolated linearly below its first speed (never
    below 0), constant above its last.

    Parameters
    ----------
    speed : array_like
        Motion speed, rad/s (its absolute value is used).
    table_speed : array_like, (K,)
        The table's speeds, rad/s, increasing.
    table_sigma : array_like, (K,)
        The spread at those speeds (dimensionless for zeta, rad/s for wn).

    Returns
    -------
    ndarray
        The spread, shaped as ``speed``.
    """
    v = np.abs(np.asarray(speed, dtype=float))
    ts = np.asarray(table_speed, dtype=float)
    tv = np.asarray(table_sigma, dtype=float)
    inside = np.interp(v, ts, tv)  # constant above the last speed
    if ts.size >= 2:
        slope = (tv[1] - tv[0]) / (ts[1] - ts[0])
        below = np.maximum(tv[0] + slope * (v - ts[0]), 0.0)
        return np.where(v < ts[0], below, inside)
    return inside


def standard_draws(seed, start: int, stop: int, n_fingers: int, stream: int = STREAM_PARAMETERS):
    """Standard normal draws for samples ``start`` .. ``stop - 1``.

    Sample k's draws depend only on ``seed``, ``stream`` and k (blocks of :data:`BLOCK`
    samples, each from its own spawn key).

    Parameters
    ----------
    seed : int, SeedSequence or None
        The root seed; None is fresh entropy (not reproducible).
    start, stop : int
        The sample range, ``0 <= start <= stop``.
    n_fingers : int
        Number of fingers F.
    stream : int, optional
        Stream id (:data:`STREAM_PARAMETERS` for the parameter draws).

    Returns
    -------
    ndarray, (stop - start, F, 2)
        ``[..., XI_ZETA]`` is xi_zeta and ``[..., XI_WN]`` is xi_wn.

    Raises
    ------
    ValueError
        If the range is negative.
    """
    if start < 0 or stop < start:
        raise ValueError(f"sample range [{start}, {stop}) is empty or negative")
    root = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    out = np.empty((stop - start, n_fingers, 2))
    first, last = start // BLOCK, (stop - 1) // BLOCK if stop > start else start // BLOCK - 1
    for b in range(first, last + 1):
        child = np.random.SeedSequence(root.entropy, spawn_key=(*root.spawn_key, stream, b))
        block = np.random.default_rng(child).standard_normal((BLOCK, n_fingers, 2))
        lo, hi = max(start, b * BLOCK), min(stop, (b + 1) * BLOCK)
        out[lo - start : hi - start] = block[lo - b * BLOCK : hi - b * BLOCK]
    return out


def sampled_parameters(arrays: GripperArrays, xi: np.ndarray, speed):
    """Sampled parameters of the draws ``xi`` at a motion speed (paper eqs. 4-5).

    Parameters
    ----------
    arrays : GripperArrays
        The gripper's parameters.
    xi : ndarray, (samples, F, 2)
        Standard normal draws (:func:`standard_draws`).
    speed : float or array_like, (F,)
        Motion speed, rad/s: one value or the speed of each finger's pump.

    Returns
    -------
    zeta_load, zeta_unload : ndarray, (samples, F)
        Sampled damping ratios (dimensionless), floored at a fraction of nominal.
    wn : ndarray, (samples, F)
        Sampled natural frequencies, rad/s.
    """
    v = np.broadcast_to(np.asarray(speed, dtype=float), (arrays.n_fingers,))
    sz = sigma_at(v, arrays.table_speed, arrays.table_sigma_zeta) * arrays.spread_scale
    sw = sigma_at(v, arrays.table_speed, arrays.table_sigma_wn) * arrays.spread_scale
    xz, xw = xi[..., XI_ZETA], xi[..., XI_WN]
    zl = np.maximum(arrays.zeta_load + sz * xz, ZETA_FLOOR_FRACTION * arrays.zeta_load)
    zu = np.maximum(arrays.zeta_unload + sz * xz, ZETA_FLOOR_FRACTION * arrays.zeta_unload)
    wn = np.maximum(arrays.wn_nom + sw * xw, WN_FLOOR_FRACTION * arrays.wn_nom)
    return zl, zu, wn
