"""Both tiers fitted to the real trials of ``../shared/data/asu-softarm``, driven by the logged
pressure (:func:`softtwin.sysid.physical_fit.identify_physical`, what ``softtwin identify
--tier physical`` runs).

For every trial: the paper tier's finger (gain, wn, zeta_load, zeta_unload, delay), the
physical tier's finger and elastomer driven by the logged pressure as the chamber's (gain, wn,
zeta while bending, zeta_u while unbending, Bouc-Wen hysteresis, Maxwell branch, delay), and
the same with the air path (the logged pressure as the line the chamber fills from through its
restriction, the chamber growing with the bend), each fitted alone by bounded least squares;
printed and written to ``--out`` (``physical_fit.json``) with fit % over the whole trial, fit %
over the release windows and the residual bend at the end of each release, the written config
(``physical_fit.toml``) and a
figure of the trial with the largest measured residual bend and of one without
(``sysid_physical_fit.png``).

Run (18 minutes on a shared core; the global search of each physical fit is most of it)::

    python examples/physical_fit_real.py --out docs/figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

from softtwin.config import load_config
from softtwin.io import write_json_atomic
from softtwin.sysid.data import load_data
from softtwin.sysid.physical_fit import identify_physical, release_windows
from softtwin.sysid.toml_writer import write_config

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "asu-softarm"


def main(data: Path, out: Path) -> list[dict]:
    ds = load_data(data)
    res = identify_physical(ds.trials, load_config("one-finger"))
    for r in res.rows:
        print(
            f"{r['trial']:14s} fit % paper {r['paper_fit']:5.1f} direct {r['direct_fit']:5.1f} "
            f"air {r['physical_fit']:5.1f} (written {r['written_fit']:5.1f}) | release "
            f"{r['paper_release']:5.1f} {r['direct_release']:5.1f} {r['physical_release']:5.1f}"
            f" | residual measured {r['residual_measured']:6.3f} rad, paper "
            f"{r['paper_residual']:6.3f}, direct {r['direct_residual']:6.3f}, air "
            f"{r['physical_residual']:6.3f}",
            flush=True,
        )
    print(f"written: the fit of {res.chosen}")
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "physical_fit.json", {"chosen": res.chosen, "trials": res.rows})
    write_config(out / "physical_fit.toml", res.config)
    worst = max(range(len(res.rows)), key=lambda k: res.rows[k]["residual_measured"])
    least = min(range(len(res.rows)), key=lambda k: abs(res.rows[k]["residual_measured"]))
    _figure(ds.trials, res, (worst, least)).savefig(out / "sysid_physical_fit.png", dpi=110)
    return res.rows


def _figure(trials, res, picks):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, axes = plt.subplots(2, 2, figsize=(13, 8), layout="constrained")
    for row, k in zip(axes, picks):
        tr = trials[k]
        t, p, y = tr.t - tr.t[0], np.ravel(tr.pressure), np.asarray(tr.theta)[0]
        paper, direct, air = res.fits[k]
        for ax in row:
            ax.plot(t, y, color="k", lw=1.4, label="measured")
            for fit, col, what in (
                (paper, "tab:blue", "paper tier"),
                (direct, "tab:orange", "physical, logged p in the chamber"),
                (air, "tab:red", "physical, chamber filled through the restriction"),
            ):
                ax.plot(t, fit.prediction, color=col, lw=1.1,
                        label=f"{what} (fit {fit.fit_percent:.1f}%)")  # fmt: skip
            ax.set_xlabel("time (s)")
            ax.set_ylabel("bending angle (rad)")
        ax2 = row[0].twinx()
        ax2.plot(t, p, color="0.6", lw=0.8, ls="--")
        ax2.set_ylabel("logged pressure (kPa, dashed)")
        row[0].legend(loc="upper right", fontsize=7)
        row[0].set_title(f"{tr.label}: each tier fitted alone", fontsize=10)
        lo, hi = release_windows(t, p)[0]
        row[1].set_xlim(t[lo] - 1.0, t[hi - 1])
        row[1].set_title(
            f"first release: residual bend measured {paper.residual_measured[0]:.3f} rad, "
            f"paper {paper.residual_predicted[0]:.3f}, air {air.residual_predicted[0]:.3f}",
            fontsize=10,
        )
    return fig


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA, help="folder of the real trials (CSV)")
    ap.add_argument("--out", type=Path, default=Path("runs/physical_fit"), help="output folder")
    a = ap.parse_args()
    main(a.data, a.out)
