"""docs/figures/nongeometric.png and the study's table from the sweep's summary.csv.

    .venv/bin/python docs/figures/make_nongeometric.py outputs/nongeometric/summary.csv

(without an argument it reads docs/figures/nongeometric_summary.csv, the sweep of the study).

Held-out position error of the calibrated model against the true robot (relative mode: the
relative figure; absolute mode: the absolute one), mean over seeds with the spread (min..max)
as bars, against the compliance magnitude, one panel per mode and transmission error; the
noise floor's mean as a dashed line. Prints the table of docs/nongeometric.md (markdown).
"""

from __future__ import annotations

import csv
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

MODELS = ("geometric", "compliance", "compliance_ratio")
COLOURS = {"geometric": "tab:red", "compliance": "tab:orange", "compliance_ratio": "tab:blue"}


def main(summary: Path, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    rows = list(csv.DictReader(summary.open()))
    groups = defaultdict(list)
    for r in rows:
        groups[(r["mode"], float(r["transmission_ratio"]), float(r["compliance_rad_per_Nm"]),
                r["joint_model"])].append(r)
    modes = sorted({k[0] for k in groups}, reverse=True)
    ratios = sorted({k[1] for k in groups})
    comps = sorted({k[2] for k in groups})
    fig = Figure(figsize=(4.2 * len(ratios), 3.6 * len(modes)))
    axes = np.atleast_2d(fig.subplots(len(modes), len(ratios), sharey="row"))
    print("| mode | transmission error | compliance [µrad/(N·m)] | seeds | geometric [mm] | "
          "compliance [mm] | compliance_ratio [mm] | floor [mm] | compliance_ratio / floor "
          "(vs measurements) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for i, mode in enumerate(modes):
        kind = "relative" if mode == "relative" else "absolute"
        for j, rho in enumerate(ratios):
            ax = axes[i, j]
            x = np.array(comps) * 1e6
            for jm in MODELS:
                vals = [np.array([float(r[f"truth_{kind}_mm"]) for r in groups[(mode, rho, c,
                                                                                    jm)]])
                        for c in comps]
                mean = np.array([v.mean() for v in vals])
                lo = mean - np.array([v.min() for v in vals])
                hi = np.array([v.max() for v in vals]) - mean
                ax.errorbar(x, mean, yerr=[lo, hi], fmt="o-", ms=4, capsize=3,
                            color=COLOURS[jm], label=jm)
            floor = np.mean([float(r[f"floor_{kind}_mm"]) for c in comps
                             for r in groups[(mode, rho, c, "geometric")]])
            ax.axhline(floor, color="0.4", ls="--", lw=1, label="noise floor (vs measurements)")
            ax.set_title(f"{mode} mode, transmission error {rho:g}", fontsize=10)
            ax.set_xlabel("joint compliance magnitude [µrad/(N·m)]")
            ax.set_ylabel(f"held-out {kind} position error vs truth [mm]")
            ax.grid(alpha=0.3)
            for c in comps:
                cell = {jm: [float(r[f"truth_{kind}_mm"]) for r in groups[(mode, rho, c, jm)]]
                        for jm in MODELS}
                g = groups[(mode, rho, c, "compliance_ratio")]
                ratio = [float(r[f"validation_{kind}_mm"]) / float(r[f"floor_{kind}_mm"])
                         for r in g]
                fl = [float(r[f"floor_{kind}_mm"]) for r in g]
                print(f"| {mode} | {rho:g} | {c * 1e6:g} | {len(g)} | " + " | ".join(
                    f"{np.mean(cell[jm]):.3f} ± {np.std(cell[jm]):.3f}" for jm in MODELS)
                    + f" | {np.mean(fl):.3f} | {np.mean(ratio):.2f} ({min(ratio):.2f}–"
                    f"{max(ratio):.2f}) |")
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Where geometric calibration stops: held-out error against the true robot "
                 "(mean, min–max over seeds)", fontsize=11)
    fig.subplots_adjust(left=0.06, right=0.99, bottom=0.1, top=0.9, hspace=0.4, wspace=0.12)
    fig.savefig(out, dpi=80)


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    main(Path(sys.argv[1] if len(sys.argv) > 1 else here / "nongeometric_summary.csv"),
         here / "nongeometric.png")
