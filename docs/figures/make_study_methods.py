"""The methods study's table and figure (docs/study.md) from its five sweeps.

    .venv/bin/python docs/figures/make_study_methods.py outputs/study_methods [PIXELS_DIR]

``outputs/study_methods/<scenario>/`` are the multirun folders of docs/study.md's commands
(one job per seed and ``+method``). ``PIXELS_DIR/<scenario>/<seed>_<fixed|free>/`` (optional)
are ``rmc-identify`` runs of the same datasets with ``identify.residual=pixels`` by newer code
(weighted corners); with it, they are the ``pixels`` rows and the sweep's own pixel jobs are
listed as ``... corners independent``. From every job's ``metrics.json`` (and
``.hydra/overrides.yaml``) it takes the held-out relative error of the calibrated model against
the true robot (position mm, orientation deg), the rank and the time of "identify +
validate", and writes, beside this script, ``study_methods_summary.csv`` (one row a job),
``study_methods.png`` (median and spread over seeds per scenario and method) and prints the
markdown table of medians, the ratio of PnP->relative to each method, and each method's
worst seed against weighted absolute.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import yaml  # noqa: E402

HERE = Path(__file__).resolve().parent
SCENARIOS = ("default", "distorted", "charuco_occluded", "near", "far")
LABELS = {"default": "default", "distorted": "distorted lens",
          "charuco_occluded": "ChArUco, distorted,\narm hiding corners",
          "near": "0.5x distance", "far": "2x distance"}
METHODS = ("pnp_relative", "pnp_absolute", "weighted_absolute", "pixels", "pixels_free")
TABLE_METHODS = METHODS[:3] + ("pixels_independent", "pixels_free_independent") + METHODS[3:]
METHOD_LABELS = {"pnp_relative": "PnP→relative", "pnp_absolute": "PnP→absolute",
                 "weighted_absolute": "weighted absolute", "pixels": "pixels",
                 "pixels_free": "pixels + free intrinsics",
                 "pixels_independent": "pixels, corners independent",
                 "pixels_free_independent": "pixels + free, corners independent"}
COLUMNS = ("scenario", "method", "seed", "status", "rank", "truth_mm", "truth_deg",
           "identify_s", "rejected")


def read_jobs(root: Path) -> list[dict]:
    rows = []
    for scenario in SCENARIOS:
        for job in sorted((root / scenario).glob("[0-9]*"), key=lambda p: int(p.name)):
            over = dict(o.split("=", 1) for o in
                        yaml.safe_load((job / ".hydra/overrides.yaml").read_text()))
            m_path = job / "metrics.json"
            m = json.loads(m_path.read_text()) if m_path.is_file() else {"status": "failed"}
            rows.append(_row(scenario, over["+method"], int(over["seed"]), m))
    return rows


def _row(scenario: str, method: str, seed: int, m: dict) -> dict:
    truth = (m.get("validation_against_truth") or {}).get("calibrated_vs_truth") or {}
    return {"scenario": scenario, "method": method, "seed": seed,
            "status": m.get("status", "failed"), "rank": m.get("rank"),
            "truth_mm": truth.get("relative_position_mm"),
            "truth_deg": truth.get("relative_orientation_deg"),
            "identify_s": (m.get("timings_s") or {}).get("identify + validate"),
            "rejected": m.get("n_rejected")}


def read_pixels(root: Path) -> list[dict]:
    rows = []
    for scenario in SCENARIOS:
        for run in sorted((root / scenario).glob("*_*")):
            seed, intr = run.name.split("_")
            m_path = run / "metrics.json"
            m = json.loads(m_path.read_text()) if m_path.is_file() else {"status": "failed"}
            rows.append(_row(scenario, "pixels" if intr == "fixed" else "pixels_free",
                             int(seed), m))
    return rows


def main() -> None:
    root = Path(sys.argv[1] if len(sys.argv) > 1 else "outputs/study_methods")
    rows = read_jobs(root)
    if len(sys.argv) > 2:
        for r in rows:
            if r["method"] in ("pixels", "pixels_free"):
                r["method"] += "_independent"
        rows += read_pixels(Path(sys.argv[2]))
    lines = [",".join(COLUMNS)] + [",".join("" if r[k] is None else str(r[k]) for k in COLUMNS)
                                   for r in rows]
    (HERE / "study_methods_summary.csv").write_text("\n".join(lines) + "\n")
    ok = [r for r in rows if r["status"] == "ok" and r["truth_mm"] is not None]
    scen = [s for s in SCENARIOS if any(r["scenario"] == s for r in ok)]

    def values(s: str, m: str, key: str) -> np.ndarray:
        return np.array([r[key] for r in ok if r["scenario"] == s and r["method"] == m],
                        dtype=float)

    print("| scenario | method | seeds | vs truth, position [mm] | vs truth, orientation [deg] "
          "| PnP→relative / method | identify + validate [s] | rank |")
    print("|---|---|---|---|---|---|---|---|")
    for s in scen:
        ref = np.median(values(s, "pnp_relative", "truth_mm"))
        for m in TABLE_METHODS:
            mm = values(s, m, "truth_mm")
            if mm.size == 0:
                continue
            deg, t, rank = (values(s, m, k) for k in ("truth_deg", "identify_s", "rank"))
            print(f"| {LABELS[s].replace(chr(10), ' ')} | {METHOD_LABELS[m]} | {mm.size} | "
                  f"{np.median(mm):.3f} ({mm.min():.3f}–{mm.max():.3f}) | "
                  f"{np.median(deg):.4f} | {ref / np.median(mm):.2f} | {np.median(t):.2f} | "
                  f"{int(np.median(rank))} |")
    print()
    for s in scen:
        w = {r["seed"]: r["truth_mm"] for r in ok
             if r["scenario"] == s and r["method"] == "weighted_absolute"}
        for m in ("pixels", "pixels_free"):
            ratio = [r["truth_mm"] / w[r["seed"]] for r in ok if r["scenario"] == s
                     and r["method"] == m and r["seed"] in w]
            if ratio:
                print(f"{s}: {m} / weighted absolute per seed: max {max(ratio):.2f}, "
                      f"median {np.median(ratio):.2f}")
    failed = [r for r in rows if r["status"] != "ok"]
    for r in failed:
        print(f"failed: {r['scenario']} {r['method']} seed {r['seed']}")

    fig, axes = plt.subplots(1, 2, figsize=(12, 4.2))
    width = 0.8 / len(METHODS)
    x = np.arange(len(scen))
    for ax, key, unit in ((axes[0], "truth_mm", "position [mm]"),
                          (axes[1], "truth_deg", "orientation [deg]")):
        for k, m in enumerate(METHODS):
            med, lo, hi = [], [], []
            for s in scen:
                v = values(s, m, key)
                med.append(np.median(v) if v.size else np.nan)
                lo.append(np.median(v) - v.min() if v.size else 0.0)
                hi.append(v.max() - np.median(v) if v.size else 0.0)
            ax.bar(x + (k - 2) * width, med, width, yerr=[lo, hi], capsize=2,
                   label=METHOD_LABELS[m])
        ax.set_xticks(x, [LABELS[s] for s in scen], fontsize=8)
        ax.set_ylabel(f"held-out error vs truth, {unit}")
        ax.grid(axis="y", alpha=0.3)
    axes[0].legend(fontsize=8)
    fig.suptitle("Five methods on the same images: median over 5 seeds, whiskers from the "
                 "best to the worst seed")
    fig.tight_layout()
    fig.savefig(HERE / "study_methods.png", dpi=120)


if __name__ == "__main__":
    main()
