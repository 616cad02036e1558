"""The speed-to-spread table from per-trial fits of repeated trials.

In the twin's uncertainty model (paper eqs. 4-5, :mod:`softtwin.model.uncertainty`) each trial
draws xi_zeta, xi_wn once per finger, and

    zeta_dir = zeta_dir_nom + sigma_zeta(v) c_i xi_zeta,   wn = wn_nom + sigma_wn(v) c_i xi_wn.

So the repeated trials at one motor speed v, each with its own fitted wn and damping ratios
(:func:`.fit.fit_finger`), scatter with standard deviation sigma(v) c_i. Per finger and speed
the scatter is measured with the estimation noise removed, var = var(estimates) - mean(se^2)
(floored at 0); zeta_load and zeta_unload share one draw, so their two corrected variances are
averaged. The table sigma(v) and the per-finger scales c_i (normalised to mean 1 over the
fingers seen) then come from a rank-one fit S_iv = c_i sigma(v) of both spreads jointly
(alternating least squares on the entries present).

Intervals (95%): for sigma(v), the chi-square interval of a standard deviation with
sum_i (n_iv - 1) degrees of freedom (the trials of every finger at that speed; it leaves out the
uncertainty of the noise correction, small when the per-trial errors are small against the
spread); for the scales c_i, a percentile bootstrap over the trials of each speed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "MIN_TRIALS",
    "SPEED_TOLERANCE",
    "SpreadTable",
    "TrialEstimate",
    "group_speeds",
    "spread_table",
]

#: Fewest repeated trials at one speed for a row of the table.
MIN_TRIALS = 3
#: Trials whose speeds differ by less than this fraction are repeats of one speed.
SPEED_TOLERANCE = 0.02


@dataclass(frozen=True)
class TrialEstimate:
    """Parameters of one finger fitted on one trial.

    Parameters
    ----------
    label : str
        The trial's name.
    finger : int
        The config finger.
    speed : float
        Median inflation speed, rad/s.
    values : dict of str to float
        ``wn`` (rad/s), ``zeta_load`` and, when the trial deflates, ``zeta_unload``.
    se : dict of str to float
        Their standard errors.
    """

    label: str
    finger: int
    speed: float
    values: dict[str, float]
    se: dict[str, float]


@dataclass
class SpreadTable:
    """A fitted speed-to-spread table; intervals are 95% (low, high) pairs.

    Parameters
    ----------
    speeds : ndarray
        The table's speeds, rad/s, shape (K,), increasing.
    n_trials : ndarray
        Trials at each speed, shape (K,).
    sigma_zeta : ndarray
        Spread of the damping ratios at each speed, shape (K,).
    sigma_wn : ndarray
        Spread of wn at each speed, rad/s, shape (K,).
    sigma_zeta_ci, sigma_wn_ci : ndarray
        Their 95% intervals, shape (K, 2).
    spread_scale : dict of int to float
        Per finger, its scale c_i of the table (mean 1 over the fingers seen).
    spread_scale_ci : dict of int to tuple of float
        Their 95% intervals (bootstrap).
    raw : list of dict, optional
        Per finger and speed, the noise-corrected spreads (``spread_zeta``, ``spread_wn`` in
        rad/s) and ``n_trials``.
    notes : list of str, optional
        Speeds left out and other remarks.
    """

    speeds: np.ndarray
    n_trials: np.ndarray
    sigma_zeta: np.ndarray
    sigma_wn: np.ndarray
    sigma_zeta_ci: np.ndarray
    sigma_wn_ci: np.ndarray
    spread_scale: dict[int, float]
    spread_scale_ci: dict[int, tuple[float, float]]
    raw: list[dict] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict:
        """Return the table as a JSON-ready dict."""
        return {
            "speeds": self.speeds.tolist(),
            "n_trials": self.n_trials.tolist(),
            "sigma_zeta": self.sigma_zeta.tolist(),
            "sigma_wn": self.sigma_wn.tolist(),
            "sigma_zeta_ci": self.sigma_zeta_ci.tolist(),
            "sigma_wn_ci": self.sigma_wn_ci.tolist(),
            "spread_scale": {str(k): v for k, v in self.spread_scale.items()},
            "spread_scale_ci": {str(k): list(v) for k, v in self.spread_scale_ci.items()},
            "per_finger": self.raw,
            "notes": self.notes,
        }


def group_speeds(estimates: list[TrialEstimate], tol: float = SPEED_TOLERANCE):
    """Group the trials by speed.

    Parameters
    ----------
    estimates : list of TrialEstimate
        The per-trial fits.
    tol : float, optional
        Trials within this fraction of the slowest speed of a group are repeats of it.

    Returns
    -------
    list of tuple
        ``(mean speed in rad/s, [trial labels])``, speeds increasing.
    """
    speeds = {}
    for e in estimates:
        speeds.setdefault(e.label, e.speed)
    order = sorted(speeds.items(), key=lambda kv: kv[1])
    groups: list[list[tuple[str, float]]] = []
    for label, v in order:
        if groups and v <= groups[-1][0][1] * (1 + tol):
            groups[-1].append((label, v))
        else:
            groups.append([(label, v)])
    return [(float(np.mean([v for _, v in g])), [lab for lab, _ in g]) for g in groups]


def _corrected_sd(vals: list[float], ses: list[float]) -> tuple[float, int]:
    x = np.asarray(vals, dtype=float)
    if x.size < 2:
        return float("nan"), int(x.size)
    var = float(np.var(x, ddof=1)) - float(np.mean(np.square(ses)))
    return float(np.sqrt(max(var, 0.0))), int(x.size)


def _spreads(by_key, fingers, groups, picks):
    """Z, W (fingers, speeds): noise-corrected spreads of zeta and wn (NaN where missing)."""
    Z = np.full((len(fingers), len(groups)), np.nan)
    W = np.full_like(Z, np.nan)
    for a, f in enumerate(fingers):
        for b, labels in enumerate(picks):
            ests = [by_key[(lab, f)] for lab in labels if (lab, f) in by_key]
            if len(ests) < MIN_TRIALS:
                continue
            zvars = []
            for name in ("zeta_load", "zeta_unload"):
                have = [e for e in ests if name in e.values]
                if len(have) >= MIN_TRIALS:
                    sd, _ = _corrected_sd(
                        [e.values[name] for e in have], [e.se[name] for e in have]
                    )
                    zvars.append(sd**2)
            if zvars:
                Z[a, b] = float(np.sqrt(np.mean(zvars)))
            sd, _ = _corrected_sd([e.values["wn"] for e in ests], [e.se["wn"] for e in ests])
            W[a, b] = sd
    return Z, W


def _rank_one(Z: np.ndarray, W: np.ndarray):
    """c (F,), sz (K,), sw (K,) with Z ~ c sz, W ~ c sw on the entries present; mean(c) = 1."""

    def rms(M):
        v = M[np.isfinite(M)]
        r = float(np.sqrt(np.mean(v**2))) if v.size else 0.0
        return r if r > 0 else 1.0

    nz, nw = rms(Z), rms(W)
    M = np.concatenate([Z / nz, W / nw], axis=1)
    obs = np.isfinite(M)
    M0 = np.where(obs, M, 0.0)
    c = np.ones(M.shape[0])
    s = np.zeros(M.shape[1])
    for _ in range(200):
        den = (obs * c[:, None] ** 2).sum(axis=0)
        s = np.where(den > 0, (M0 * c[:, None]).sum(axis=0) / np.where(den > 0, den, 1), 0.0)
        den_c = (obs * s[None, :] ** 2).sum(axis=1)
        num_c = (M0 * s[None, :]).sum(axis=1)
        c_new = np.where(den_c > 0, num_c / np.where(den_c > 0, den_c, 1), 1.0)
        if np.allclose(c_new, c, rtol=1e-12, atol=1e-14):
            c = c_new
            break
        c = c_new
    mean_c = float(np.mean(c))
    if mean_c <= 0:
        c, mean_c = np.ones_like(c), 1.0
    c = c / mean_c
    s = s * mean_c
    k = Z.shape[1]
    return c, s[:k] * nz, s[k:] * nw


def spread_table(
    estimates: list[TrialEstimate],
    *,
    seed=0,
    n_boot: int = 500,
) -> SpreadTable | None:
    """Fit the speed-to-spread table (the method of the module docstring).

    Parameters
    ----------
    estimates : list of TrialEstimate
        The per-trial fits.
    seed : int or SeedSequence, optional
        Seed of the bootstrap of the spread scales.
    n_boot : int, optional
        Bootstrap resamples.

    Returns
    -------
    SpreadTable or None
        None when no speed has :data:`MIN_TRIALS` repeats.
    """
    if not estimates:
        return None
    fingers = sorted({e.finger for e in estimates})
    by_key = {(e.label, e.finger): e for e in estimates}
    groups_all = group_speeds(estimates)
    notes = []
    groups = []
    for v, labels in groups_all:
        if len(labels) >= MIN_TRIALS:
            groups.append((v, labels))
        else:
            notes.append(
                f"{len(labels)} trial(s) at {v:.4g} rad/s: fewer than {MIN_TRIALS} "
                f"repeats, not used for the spread table"
            )
    if not groups:
        return None
    picks = [labels for _, labels in groups]
    Z, W = _spreads(by_key, fingers, groups, picks)
    keep_f = [a for a in range(len(fingers)) if np.isfinite(Z[a]).any() or np.isfinite(W[a]).any()]
    keep_v = [
        b for b in range(len(groups)) if np.isfinite(Z[:, b]).any() or np.isfinite(W[:, b]).any()
    ]
    if not keep_f or not keep_v:
        return None
    fingers = [fingers[a] for a in keep_f]
    groups = [groups[b] for b in keep_v]
    picks = [picks[b] for b in keep_v]
    Z, W = Z[np.ix_(keep_f, keep_v)], W[np.ix_(keep_f, keep_v)]
    c, sz, sw = _rank_one(Z, W)
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    boot_c = []
    for _ in range(n_boot):
        resampled = [list(rng.choice(labels, size=len(labels), replace=True)) for labels in picks]
        Zb, Wb = _spreads(by_key, fingers, groups, resampled)
        if not (np.isfinite(Zb).any() and np.isfinite(Wb).any()):
            continue
        boot_c.append(_rank_one(Zb, Wb)[0])

    def ci(samples, fallback):
        if len(samples) < 20:
            return np.stack([np.full_like(fallback, np.nan), np.full_like(fallback, np.nan)], -1)
        arr = np.asarray(samples)
        return np.stack(
            [np.nanpercentile(arr, 2.5, axis=0), np.nanpercentile(arr, 97.5, axis=0)], -1
        )

    c_ci = ci(boot_c, c)
    z_ci, w_ci = _chi2_ci(sz, by_key, fingers, picks), _chi2_ci(sw, by_key, fingers, picks)
    raw = []
    for a, f in enumerate(fingers):
        for b, (v, labels) in enumerate(groups):
            raw.append(
                {
                    "finger": f,
                    "speed": v,
                    "n_trials": len(labels),
                    "spread_zeta": _none(Z[a, b]),
                    "spread_wn": _none(W[a, b]),
                }
            )
    if len(fingers) == 1:
        notes.append(
            f"one finger ({fingers[0]}) in the spread data: its spread scale is 1 by "
            f"definition (the table is its spread)"
        )
    return SpreadTable(
        speeds=np.array([v for v, _ in groups]),
        n_trials=np.array([len(labels) for _, labels in groups]),
        sigma_zeta=sz,
        sigma_wn=sw,
        sigma_zeta_ci=z_ci,
        sigma_wn_ci=w_ci,
        spread_scale={f: float(c[a]) for a, f in enumerate(fingers)},
        spread_scale_ci={f: (float(c_ci[a, 0]), float(c_ci[a, 1])) for a, f in enumerate(fingers)},
        raw=raw,
        notes=notes,
    )


def _chi2_ci(sigma: np.ndarray, by_key, fingers, picks) -> np.ndarray:
    from scipy.stats import chi2

    out = np.full((sigma.size, 2), np.nan)
    for b, labels in enumerate(picks):
        dof = sum(max(sum(1 for lab in labels if (lab, f) in by_key) - 1, 0) for f in fingers)
        if dof >= 1:
            q = np.array([chi2.ppf(0.975, dof), chi2.ppf(0.025, dof)])
            out[b] = sigma[b] * np.sqrt(dof / q)
    return out


def _none(x: float):
    return None if not np.isfinite(x) else float(x)
