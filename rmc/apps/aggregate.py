"""``rmc-aggregate DIR [baseline=OLD_SUMMARY.csv] [tolerance=0.1]``: one table and the plots
of a multirun folder, and optionally what got worse against an earlier sweep.

Reads every job folder under DIR (its ``metrics.json``, its overrides from
``.hydra/overrides.yaml``); a job whose metrics.json says ``status: failed``, or that has none,
is listed with its reason and left out of the figures. Writes into DIR:

* ``summary.csv``: one row a job, its overrides as columns, then the figures, ``status``
  (ok | failed), ``reason`` and ``failed_gates`` (the names of the gates it failed);
* ``summary.md``: mean ± standard deviation over seeds per sweep point, a markdown table, and
  the failed jobs;
* ``validation_vs_poses.png``: held-out relative position error against the pose count, one
  line per noise level (mean and spread over seeds), per mode;
* ``kappa_vs_poses.png``: the condition number against the pose count;
* ``relative_vs_absolute.png``: when the sweep varies ``mode``, the two on the same points.

With ``baseline=`` the jobs are matched with the baseline's by their settings and every metric
that got worse by more than ``tolerance`` (a fraction, default 0.1) is printed in a table;
then the exit status is 3 (`rmc.baseline` says what "worse" means). Exit status 2: a user
error (a missing folder or file, a malformed summary).
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import sys
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from ..baseline import Comparison, compare, comparison_table, read_summary
from ..dataset import atomic_write_text
from ..exceptions import RmcError
from ..settings import Section

METRIC_COLUMNS = (
    "mode", "pairs", "seed", "n_calibration", "n_validation", "n_rejected", "rank",
    "condition_number", "condition_number_scaled", "converged", "iterations",
    "val_rel_position_before_mm", "val_rel_position_after_mm",
    "val_rel_orientation_before_deg", "val_rel_orientation_after_deg",
    "val_abs_position_after_mm", "truth_rel_position_after_mm",
    "truth_rel_orientation_after_deg", "noise_floor_rel_position_mm",
    "noise_floor_rel_orientation_deg", "meas_median_position_mm", "meas_median_orientation_deg",
    "val_reprojection_before_px", "val_reprojection_after_px", "noise_floor_reprojection_px",
    "truth_normalised_rms",
    "total_s", "views_from_cache", "results_from_cache",
)


@dataclass(frozen=True)
class Job:
    """One job of a sweep: its folder, overrides, flattened figures and outcome.

    ``status`` is ``ok`` or ``failed`` (then ``reason`` says why in one line, and the
    figures are empty but for ``mode``, ``pairs`` and ``seed`` from the job's config);
    ``gates`` are the entries of its metrics.json (name, limit, value, verdict).
    """

    folder: Path
    overrides: dict[str, str]
    figures: dict[str, object]
    status: str = "ok"
    reason: str = ""
    gates: tuple = ()

    @property
    def failed_gates(self) -> list[dict]:
        return [g for g in self.gates if g.get("verdict") != "pass"]


def _flatten(m: dict) -> dict[str, object]:
    v = m.get("validation") or {}
    t = m.get("validation_against_truth") or {}
    acc = m.get("measurement_accuracy") or {}
    rep = m.get("held_out_reprojection_rms_px")      # pixel fits only
    get = lambda d, k: None if d is None else d.get(k)  # noqa: E731
    vb, va = v.get("validation_before"), v.get("validation_after")
    ca, nf = t.get("calibrated_vs_truth"), t.get("true_model_vs_measurements")
    return {
        "mode": m.get("mode"), "pairs": m.get("pairs"), "seed": m.get("seed"),
        "n_calibration": m.get("n_calibration"), "n_validation": m.get("n_validation"),
        "n_rejected": m.get("n_rejected"), "rank": m.get("rank"),
        "condition_number": m.get("condition_number"),
        "condition_number_scaled": m.get("condition_number_scaled"),
        "converged": m.get("converged"), "iterations": m.get("iterations"),
        "val_rel_position_before_mm": get(vb, "relative_position_mm"),
        "val_rel_position_after_mm": get(va, "relative_position_mm"),
        "val_rel_orientation_before_deg": get(vb, "relative_orientation_deg"),
        "val_rel_orientation_after_deg": get(va, "relative_orientation_deg"),
        "val_abs_position_after_mm": get(va, "absolute_position_mm"),
        "truth_rel_position_after_mm": get(ca, "relative_position_mm"),
        "truth_rel_orientation_after_deg": get(ca, "relative_orientation_deg"),
        "noise_floor_rel_position_mm": get(nf, "relative_position_mm"),
        "noise_floor_rel_orientation_deg": get(nf, "relative_orientation_deg"),
        "meas_median_position_mm": acc.get("median_position_mm"),
        "meas_median_orientation_deg": acc.get("median_orientation_deg"),
        "val_reprojection_before_px": get(rep, "nominal"),
        "val_reprojection_after_px": get(rep, "calibrated"),
        "noise_floor_reprojection_px": get(rep, "true_model"),
        "truth_normalised_rms": get(m.get("sigma_check"), "normalised_rms"),
        "total_s": (m.get("timings_s") or {}).get("total"),
        "views_from_cache": m.get("views_from_cache"),
        "results_from_cache": m.get("results_from_cache"),
    }


def read_job(folder: Path) -> Job:
    """The job in ``folder``: its metrics.json (a job without one failed: it never finished)
    and its overrides from ``.hydra/overrides.yaml``."""
    overrides: dict[str, str] = {}
    ofile = folder / ".hydra" / "overrides.yaml"
    if ofile.is_file():
        for item in yaml.safe_load(ofile.read_text()) or []:
            key, _, value = str(item).partition("=")
            overrides[key.lstrip("+~")] = value
    mfile = folder / "metrics.json"
    if not mfile.is_file():
        return _failed(folder, overrides, "no metrics.json: the job did not finish (killed, "
                       "out of memory, or still running?)")
    try:
        metrics = json.loads(mfile.read_text())
    except json.JSONDecodeError as exc:
        raise RmcError(f"{mfile}: line {exc.lineno}: not valid JSON") from None
    if not isinstance(metrics, dict):
        raise RmcError(f"{mfile}: expected a JSON object of a job's metrics, got a "
                       f"{type(metrics).__name__}")
    if metrics.get("status") == "failed":
        return _failed(folder, overrides, str(metrics.get("reason") or "no reason given"))
    return Job(folder, overrides, _flatten(metrics), "ok", "",
               tuple(metrics.get("gates") or ()))


def _failed(folder: Path, overrides: dict[str, str], reason: str) -> Job:
    figures: dict[str, object] = dict.fromkeys(METRIC_COLUMNS)
    cfile = folder / ".hydra" / "config.yaml"
    config = (yaml.safe_load(cfile.read_text()) or {}) if cfile.is_file() else {}
    for key in ("mode", "pairs", "seed"):  # what a row is matched by, known without results
        figures[key] = config.get(key)
    return Job(folder, overrides, figures, "failed", " ".join(reason.split()))


def job_folders(root: Path) -> list[Path]:
    """Folders under ``root`` that hold a job (a metrics.json or Hydra's .hydra/overrides.yaml),
    in a stable (natural) order."""
    found = {m.parent for m in root.rglob("metrics.json")} | \
        {o.parent.parent for o in root.rglob(".hydra/overrides.yaml")}
    return sorted(found, key=lambda p: _natural(p, root))


def read_jobs(root: Path) -> list[Job]:
    """Every job folder under ``root``, finished or failed, in a stable order."""
    if root.is_file():
        raise RmcError(f"{root}: a file, not a multirun folder")
    if not root.is_dir():
        raise RmcError(f"{root}: folder not found")
    jobs = [read_job(folder) for folder in job_folders(root)]
    if not jobs:
        raise RmcError(f"{root}: no job folder with a metrics.json (is it a multirun folder of "
                       "rmc-calibrate?)")
    return jobs


def _natural(folder: Path, root: Path) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in folder.relative_to(root).parts)


def summary_csv(jobs: list[Job], root: Path) -> str:
    keys = sorted({k for j in jobs for k in j.overrides})
    # an override that names a figure (seed, mode) is one column, from the metrics
    keys = [k for k in keys if k not in METRIC_COLUMNS]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["job", *keys, *METRIC_COLUMNS, "status", "reason", "failed_gates"])
    for j in jobs:
        w.writerow([str(j.folder.relative_to(root)), *(j.overrides.get(k, "") for k in keys),
                    *("" if j.figures[c] is None else j.figures[c] for c in METRIC_COLUMNS),
                    j.status, j.reason, " ".join(g["name"] for g in j.failed_gates)])
    return buf.getvalue()


_NOT_A_CURVE = ("seed", "poses.count", "progress", "mode", "experiment")


def _curve_label(j: Job) -> str:
    """What tells the curves apart: every override but the seed, the pose count and mode."""
    parts = [f"{k.split('.')[-1] if k.startswith('noise.') else k}={v}"
             for k, v in sorted(j.overrides.items()) if k not in _NOT_A_CURVE]
    return ", ".join(parts) or "defaults"


def _plot_against_poses(jobs: list[Job], column: str, ylabel: str, path: Path,
                        logy: bool = False) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[tuple[str, str], dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for j in jobs:
        # the requested count (a rejected view must not make a point of its own)
        y, n = j.figures[column], j.overrides.get("poses.count", j.figures["n_calibration"])
        if y is not None and n is not None:
            groups[(str(j.figures["mode"]), _curve_label(j))][int(n)].append(float(y))
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for (mode, noise), by_n in sorted(groups.items()):
        n = np.array(sorted(by_n))
        mean = np.array([np.mean(by_n[k]) for k in n])
        lo = np.array([np.min(by_n[k]) for k in n])
        hi = np.array([np.max(by_n[k]) for k in n])
        ls = "-" if mode == "relative" else "--"
        line, = ax.plot(n, mean, ls, marker="o", label=f"{mode}, {noise}")
        ax.fill_between(n, lo, hi, color=line.get_color(), alpha=0.07)
    ax.set_xlabel("calibration poses")
    ax.set_ylabel(ylabel)
    if logy:
        from matplotlib.ticker import FuncFormatter

        ax.set_yscale("log")
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    ax.grid(alpha=0.3)
    if groups:  # a sweep without the figure (no truth: a real rig's) draws no curve
        ax.legend(fontsize=8)
    ax.set_title("mean over seeds (band: min to max)" if groups else
                 f"no job has {column}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _plot_relative_vs_absolute(jobs: list[Job], path: Path) -> bool:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def point(j: Job) -> tuple:
        return tuple(sorted((k, v) for k, v in j.overrides.items() if k != "mode"))

    rel = {point(j): j for j in jobs if j.figures["mode"] == "relative"}
    ab = {point(j): j for j in jobs if j.figures["mode"] == "absolute"}
    common = sorted(set(rel) & set(ab))
    if not common:
        return False
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, col, unit in ((axes[0], "truth_rel_position_after_mm", "mm"),
                          (axes[1], "truth_rel_orientation_after_deg", "deg")):
        x = np.array([rel[p].figures[col] for p in common], dtype=float)
        y = np.array([ab[p].figures[col] for p in common], dtype=float)
        n = np.array([rel[p].figures["n_calibration"] for p in common], dtype=float)
        sc = ax.scatter(x, y, c=n, cmap="viridis")
        top = np.nanmax(np.concatenate([x, y])) * 1.1
        ax.plot([0, top], [0, top], color="0.5", lw=0.8)
        ax.set_xlim(0, top)
        ax.set_ylim(0, top)
        ax.set_xlabel(f"relative calibration [{unit}]")
        ax.set_ylabel(f"absolute calibration [{unit}]")
        ax.set_title(f"held-out relative error vs truth [{unit}]", fontsize=9)
        fig.colorbar(sc, ax=ax, label="calibration poses")
    fig.suptitle("same poses, same images: below the diagonal, absolute is better")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


TABLE_COLUMNS = (("truth_rel_position_after_mm", "vs truth, position [mm]", 3),
                 ("truth_rel_orientation_after_deg", "vs truth, orientation [deg]", 4),
                 ("val_rel_position_after_mm", "vs measurements, position [mm]", 3),
                 ("noise_floor_rel_position_mm", "noise floor, position [mm]", 3),
                 ("condition_number_scaled", "κ scaled", 2))


def summary_markdown(jobs: list[Job]) -> str:
    """Mean ± standard deviation over seeds of the held-out figures, one row per sweep point
    (the overrides other than ``seed``)."""
    keys = sorted({k for j in jobs for k in j.overrides
                   if k not in ("seed", "progress") and not k.startswith("gate.")})
    groups: dict[tuple, list[Job]] = defaultdict(list)
    for j in jobs:
        groups[tuple(j.overrides.get(k, "") for k in keys)].append(j)

    def num(v: str):
        try:
            return (0, float(v))
        except ValueError:
            return (1, v)

    head = [*keys, "seeds", *(label for _, label, _ in TABLE_COLUMNS)]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for point in sorted(groups, key=lambda p: tuple(num(v) for v in p)):
        cells = list(point) + [str(len(groups[point]))]
        for col, _, digits in TABLE_COLUMNS:
            v = np.array([j.figures[col] for j in groups[point] if j.figures[col] is not None],
                         dtype=float)
            if v.size == 0:
                cells.append("–")
            elif v.size == 1:  # one seed: no spread to report
                cells.append(f"{v[0]:.{digits}f}")
            else:
                cells.append(f"{v.mean():.{digits}f} ± {v.std(ddof=1):.{digits}f}")
        lines.append("| " + " | ".join(cells) + " |")
    return ("Each cell: mean ± sample standard deviation over the seeds of the sweep point "
            "(one seed: its value alone). Errors are held-out relative RMS, against the truth "
            "or against the measurements as the column says.\n\n"
            + "\n".join(lines) + "\n")


def failed_jobs_markdown(jobs: list[Job], root: Path) -> str:
    """The failed jobs of a sweep with their reasons, a markdown table ('' when none)."""
    failed = [j for j in jobs if j.status == "failed"]
    if not failed:
        return ""
    lines = ["", f"## Failed jobs ({len(failed)} of {len(jobs)})", "",
             "| job | overrides | reason |", "|---|---|---|"]
    lines += [f"| {j.folder.relative_to(root)} | "
              f"{' '.join(f'{k}={v}' for k, v in j.overrides.items())} | {j.reason} |"
              for j in failed]
    return "\n".join(lines) + "\n"


@dataclass(frozen=True)
class Aggregated:
    """What `aggregate` wrote and read."""

    summary_csv: Path
    plots: list[Path]
    jobs: list[Job]


def never_started(root: Path, jobs: list[Job]) -> list[str]:
    """The jobs of the sweep's ``multirun.yaml`` that have no folder (a sweep killed before
    them), each as its overrides; [] without a multirun.yaml or for a sweeper whose jobs
    cannot be listed."""
    from omegaconf import OmegaConf

    from .outcome import sweep_folders

    f = root / "multirun.yaml"
    if not f.is_file():
        return []
    try:
        _, missing = sweep_folders(OmegaConf.load(f), [j.folder for j in jobs])
    except Exception:  # noqa: BLE001 - a multirun.yaml of another Hydra: nothing to say
        return []
    return [" ".join(sorted(o)) for o in missing]


def aggregate(root: Path) -> Aggregated:
    """Write summary.csv, summary.md and the plots into ``root`` (the figures of the jobs
    that finished; the failed ones listed)."""
    jobs = read_jobs(root)
    ok = [j for j in jobs if j.status == "ok"]
    atomic_write_text(root / "summary.csv", summary_csv(jobs, root))
    atomic_write_text(root / "summary.md", (summary_markdown(ok) if ok else "No job finished.\n")
                      + failed_jobs_markdown(jobs, root))
    plots: list[Path] = []
    if not ok:
        return Aggregated(root / "summary.csv", plots, jobs)
    plots = [root / "validation_vs_poses.png", root / "kappa_vs_poses.png"]
    col = "truth_rel_position_after_mm" if any(
        j.figures["truth_rel_position_after_mm"] is not None for j in ok) \
        else "val_rel_position_after_mm"
    against = "against the truth" if col.startswith("truth") else "against the measurements"
    _plot_against_poses(ok, col, f"held-out relative position error {against} [mm]", plots[0],
                        True)
    _plot_against_poses(ok, "condition_number_scaled", "κ (unit-norm columns)", plots[1])
    if _plot_relative_vs_absolute(ok, root / "relative_vs_absolute.png"):
        plots.append(root / "relative_vs_absolute.png")
    return Aggregated(root / "summary.csv", plots, jobs)


def _settings(items: list[str]) -> dict[str, str]:
    """``key=value`` arguments after DIR (baseline, tolerance)."""
    out = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or key not in ("baseline", "tolerance"):
            raise RmcError(f"{item!r}: expected baseline=FILE or tolerance=FRACTION")
        out[key] = value
    if "tolerance" in out and "baseline" not in out:
        raise RmcError("tolerance: needs baseline=OLD_SUMMARY.csv")
    return out


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(
        prog="rmc-aggregate", description="One table and the plots of a multirun folder, and "
        "what got worse against an earlier sweep's summary.csv (exit status 3).")
    ap.add_argument("dir", type=Path, help="a multirun folder of rmc-calibrate")
    ap.add_argument("settings", nargs="*", metavar="key=value",
                    help="baseline=OLD_SUMMARY.csv: compare with an earlier sweep; "
                         "tolerance=0.1: the allowed relative rise of a metric")
    args = ap.parse_args(argv)
    try:
        opts = _settings(args.settings)
        tolerance = Section(opts).float("tolerance", 0.1, min=0.0)
        baseline = Path(opts["baseline"]) if "baseline" in opts else None
        # read first: the baseline may be this folder's own summary.csv
        base = None if baseline is None else read_summary(baseline)
        res = aggregate(args.dir)
        comparison = None if base is None else compare(
            base, read_summary(res.summary_csv), tolerance, METRIC_COLUMNS, str(baseline),
            str(res.summary_csv))
    except RmcError as exc:
        print(f"rmc-aggregate: error: {exc}", file=sys.stderr)
        sys.exit(2)
    except OSError as exc:   # the folder is read-only, the disk full: the file it could not write
        if exc.filename is None:
            raise
        print(f"rmc-aggregate: error: {exc.filename}: {exc.strerror}", file=sys.stderr)
        sys.exit(2)
    root = args.dir
    failed = [j for j in res.jobs if j.status == "failed"]
    for j in failed:
        print(f"failed job {j.folder.relative_to(root)} "
              f"({' '.join(f'{k}={v}' for k, v in j.overrides.items())}): {j.reason}")
    missing = never_started(root, res.jobs)
    for o in missing:
        print(f"job ({o}) never started: no folder (the sweep was stopped before it?)")
    print(f"wrote {res.summary_csv} ({len(res.jobs)} jobs"
          + (f", {len(failed)} failed, aggregated the other {len(res.jobs) - len(failed)}"
             if failed else "")
          + (f"; {len(missing)} of the sweep's {len(res.jobs) + len(missing)} never started"
             if missing else "") + ")"
          + (f" and {', '.join(p.name for p in res.plots)}" if res.plots else ""))
    if comparison is not None:
        _compare_and_exit(comparison, baseline, tolerance)
    if failed and len(failed) == len(res.jobs):  # nothing aggregated: not a result to pass on
        sys.stdout.flush()
        print(f"rmc-aggregate: error: {root}: all {len(failed)} jobs failed, nothing to aggregate "
              f"(the first, {failed[0].folder.relative_to(root)}: {failed[0].reason})",
              file=sys.stderr)
        sys.exit(2)


def _compare_and_exit(comparison: Comparison, baseline: Path, tolerance: float) -> None:
    """Print the comparison with the baseline; exit with status 3 when a metric got worse,
    and 2 when no job had a partner (a gate that compared nothing must not pass)."""
    _print_comparison(comparison, baseline)
    if comparison.n_matched == 0:
        sys.stdout.flush()
        print(f"rmc-aggregate: error: no job has a partner in {baseline}, so nothing was "
              "compared (a baseline of other settings, or of another sweep's layout?)",
              file=sys.stderr)
        sys.exit(2)
    if not comparison.passed:
        by_job: dict[str, list[str]] = defaultdict(list)
        for r in comparison.regressions:
            by_job[r.job].append(r.metric)
        sys.stdout.flush()
        print(f"rmc-aggregate: {len(comparison.regressions)} metrics got worse than {baseline} "
              f"by more than {100 * tolerance:g}%: "
              + "; ".join(f"job {job}: {', '.join(ms)}" for job, ms in
                          sorted(by_job.items(), key=lambda kv: _natural_str(kv[0]))),
              file=sys.stderr)
        sys.exit(3)


def _natural_str(s: str) -> tuple:
    return tuple(int(p) if p.isdigit() else p for p in Path(s).parts)


def _print_comparison(c: Comparison, baseline: Path) -> None:
    for line in c.only_now:
        print(f"no partner in the baseline (not compared): job {line}")
    for line in c.only_baseline:
        print(f"in the baseline only (not compared): job {line}")
    if c.regressions:
        print(f"against {baseline} (tolerance {100 * c.tolerance:g}%), worse:")
        print(comparison_table(c))
    else:
        print(f"against {baseline}: {c.n_matched} jobs compared, no metric worse by more than "
              f"{100 * c.tolerance:g}%")


if __name__ == "__main__":
    main()
