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

__all__ = ["BLOCK", "sigma_at", "standard_draws", "sampled_parameters", "STREAM_PARAMETERS"]

#: Samples per independently seeded block of draws.
BLOCK = 1024
#: Stream id of the parameter draws (other streams: sensor noise, exploration, ...).
STREAM_PARAMETERS = 0


def sigma_at(speed, table_speed, table_sigma):
    """Spread at motion speed ``speed`` (rad/s, >= 0) from a speed-to-spread table."""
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
    """Standard normal draws for samples ``start..stop-1``: array (stop-start, n_fingers, 2).

    ``[..., 0]`` is xi_zeta and ``[..., 1]`` is xi_wn. ``seed`` is an int, a SeedSequence or
    None (fresh entropy, not reproducible).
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
    """Sampled (zeta_load, zeta_unload, wn), each (samples, fingers), at motion speed(s).

    ``speed`` is a scalar or one speed per finger (the speed of that finger's pump).
    """
    v = np.broadcast_to(np.asarray(speed, dtype=float), (arrays.n_fingers,))
    sz = sigma_at(v, arrays.table_speed, arrays.table_sigma_zeta) * arrays.spread_scale
    sw = sigma_at(v, arrays.table_speed, arrays.table_sigma_wn) * arrays.spread_scale
    xz, xw = xi[..., 0], xi[..., 1]
    zl = np.maximum(arrays.zeta_load + sz * xz, ZETA_FLOOR_FRACTION * arrays.zeta_load)
    zu = np.maximum(arrays.zeta_unload + sz * xz, ZETA_FLOOR_FRACTION * arrays.zeta_unload)
    wn = np.maximum(arrays.wn_nom + sw * xw, WN_FLOOR_FRACTION * arrays.wn_nom)
    return zl, zu, wn
