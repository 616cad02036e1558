"""Both tiers fitted to the real trials of ``../shared/data/asu-softarm``, driven by the measured
pressure (:mod:`softtwin.sysid.physical_fit`).

For every trial: the paper tier's finger (gain, wn, zeta_load, zeta_unload, delay) and the
physical tier's finger and elastomer (gain, wn, zeta, Bouc-Wen hysteresis, Maxwell branch,
delay), each fitted alone by bounded least squares; printed and written to ``--out``
(``physical_fit.json``) with fit % over the whole trial, fit % over the release windows and
the residual bend at the end of each release, and a figure of the trial with the largest
measured residual bend (``physical_fit.png``).

Run (about one to two minutes)::

    python examples/physical_fit_real.py --out docs/figures
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from softtwin.io import write_json_atomic
from softtwin.sysid.data import read_csv
from softtwin.sysid.physical_fit import fit_paper_trial, fit_physical_trial, release_windows

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "asu-softarm"


def main(data: Path, out: Path) -> list[dict]:
    rows, runs = [], {}
    for path in sorted(data.glob("*.csv")):
        tr = read_csv(path)[0]
        t, p, y = tr.t, np.ravel(tr.pressure), np.ravel(tr.theta)
        paper = fit_paper_trial(t, p, y)
        phys = fit_physical_trial(t, p, y, paper)
        runs[path.stem] = (t, p, y, paper, phys)
        row = {"trial": path.stem}
        for fit in (paper, phys):
            row[fit.tier] = {
                "fit_percent": fit.fit_percent,
                "release_fit_percent": fit.release_fit_percent,
                "residual_predicted_rad": fit.residual_predicted,
                "residual_error_rad": fit.residual_error,
                "params": fit.params,
            }
        row["residual_measured_rad"] = paper.residual_measured
        rows.append(row)
        print(
            f"{path.stem:14s} fit % paper {paper.fit_percent:5.1f} physical {phys.fit_percent:5.1f}"
            f" | release {paper.release_fit_percent:5.1f} {phys.release_fit_percent:5.1f}"
            f" | residual bend measured {max(paper.residual_measured):6.3f} rad, paper "
            f"{max(paper.residual_predicted):6.3f}, physical {max(phys.residual_predicted):6.3f}",
            flush=True,
        )
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "physical_fit.json", rows)
    worst = max(rows, key=lambda r: max(r["residual_measured_rad"]))["trial"]
    _figure(worst, *runs[worst]).savefig(out / "physical_fit.png", dpi=110)
    return rows


def _figure(name, t, p, y, paper, phys):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax_rel) = plt.subplots(1, 2, figsize=(13, 4.4), layout="constrained")
    for a in (ax, ax_rel):
        a.plot(t, y, color="k", lw=1.4, label="measured")
        a.plot(t, paper.prediction, color="tab:blue", lw=1.2,
               label=f"paper tier (fit {paper.fit_percent:.1f}%)")  # fmt: skip
        a.plot(t, phys.prediction, color="tab:red", lw=1.2,
               label=f"physical tier (fit {phys.fit_percent:.1f}%)")  # fmt: skip
        a.set_xlabel("time (s)")
        a.set_ylabel("bending angle (rad)")
    ax2 = ax.twinx()
    ax2.plot(t, p, color="0.6", lw=0.8, ls="--", label="measured pressure")
    ax2.set_ylabel("chamber pressure (kPa)")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{name}: both tiers driven by the measured pressure", fontsize=10)
    lo, hi = release_windows(t, p)[0]
    ax_rel.set_xlim(t[lo] - 1.0, t[hi - 1])
    ax_rel.set_title(
        f"First release: residual bend measured {paper.residual_measured[0]:.3f} rad, "
        f"paper {paper.residual_predicted[0]:.3f}, physical {phys.residual_predicted[0]:.3f}",
        fontsize=10,
    )
    ax_rel.legend(loc="upper right", fontsize=8)
    return fig


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DATA, help="folder of the real trials (CSV)")
    ap.add_argument("--out", type=Path, default=Path("runs/physical_fit"), help="output folder")
    a = ap.parse_args()
    main(a.data, a.out)
