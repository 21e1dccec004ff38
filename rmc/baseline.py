"""A sweep against a baseline: which metrics of which jobs got worse than in an earlier
summary.csv (``rmc-aggregate DIR baseline=OLD_SUMMARY.csv tolerance=0.1``).

Jobs are matched by their settings, not their folder numbers: the override columns of the
summary (the sweep's ``key=value`` overrides) plus ``mode``, ``pairs`` and ``seed``, leaving out
the keys that do not change a result (`IGNORED_KEYS`: progress, resume, the cache, the gates,
the number of worker processes). An empty cell means "not overridden" and is not part of the
key. A job without a partner on the other side is listed, never failed.

For a matched pair, with tolerance τ (a fraction, 0.1 = 10%), a metric got worse when

* an error, a condition number or the number of rejected views (`WORSE_IF_HIGHER`):
  ``now > baseline · (1 + τ)`` (from a baseline of 0, any rise);
* the rank (`MUST_NOT_CHANGE`): ``now != baseline``;
* the status: ``ok`` in the baseline and ``failed`` now.

A metric empty on either side (a truth figure of real data) is not compared.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from .exceptions import DatasetError

#: Figures where higher is worse: held-out errors after calibration, measurement errors,
#: condition numbers, rejected views.
WORSE_IF_HIGHER = (
    "val_rel_position_after_mm", "val_rel_orientation_after_deg", "val_abs_position_after_mm",
    "truth_rel_position_after_mm", "truth_rel_orientation_after_deg",
    "noise_floor_rel_position_mm", "noise_floor_rel_orientation_deg",
    "meas_median_position_mm", "meas_median_orientation_deg",
    "val_reprojection_after_px", "noise_floor_reprojection_px",
    "condition_number", "condition_number_scaled", "n_rejected",
)
MUST_NOT_CHANGE = ("rank",)
#: Settings that are part of every job's key (from the metrics, overridden or not).
SETTING_COLUMNS = ("mode", "pairs", "seed")
#: Override keys (or prefixes ending in '.') that do not change a result.
IGNORED_KEYS = ("progress", "resume", "cache.", "gate.", "hydra.", "measure.workers", "title")
#: Columns of summary.csv that are neither settings nor compared figures.
_NOT_OVERRIDES = ("job", "status", "reason", "failed_gates")


@dataclass(frozen=True)
class Regression:
    """One metric of one job that got worse than in the baseline.

    Attributes
    ----------
    job, baseline_job : str
        The job's folder in the sweep and in the baseline (relative to each sweep folder).
    point : str
        The job's settings, ``key=value`` separated by spaces.
    metric : str
        A summary.csv column (or ``status``).
    baseline, now : str
        The two cells as written.
    change : float or None
        ``now / baseline - 1`` for a figure (None for the rank and the status).
    """

    job: str
    baseline_job: str
    point: str
    metric: str
    baseline: str
    now: str
    change: float | None


@dataclass(frozen=True)
class Comparison:
    """A sweep's summary rows against a baseline's.

    Attributes
    ----------
    regressions : list of Regression
    n_matched : int
        Jobs that have a partner in the baseline.
    only_now, only_baseline : list of str
        Jobs (``folder (point)``) without a partner, in the sweep and in the baseline.
    tolerance : float
    """

    regressions: list[Regression]
    n_matched: int
    only_now: list[str]
    only_baseline: list[str]
    tolerance: float

    @property
    def passed(self) -> bool:
        return not self.regressions


def read_summary(path: Path | str) -> list[dict[str, str]]:
    """The rows of a summary.csv that rmc-aggregate wrote.

    Raises
    ------
    DatasetError
        The file is missing, or it has no ``job`` column or a short row (naming the file and
        the line).
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"{path}: file not found (baseline=... expects a summary.csv that "
                           "rmc-aggregate wrote)")
    with path.open(newline="") as f:
        reader = csv.reader(f)
        header = next(reader, None)
        if not header or "job" not in header:
            raise DatasetError(f"{path}: line 1: no 'job' column (not a summary.csv of "
                               "rmc-aggregate)")
        rows = []
        for line, cells in enumerate(reader, start=2):
            if len(cells) != len(header):
                raise DatasetError(f"{path}: line {line}: {len(cells)} cells, the header has "
                                   f"{len(header)}")
            rows.append(dict(zip(header, cells)))
    return rows


def _ignored(key: str) -> bool:
    return any(key == k or (k.endswith(".") and key.startswith(k)) for k in IGNORED_KEYS)


def match_key(row: Mapping[str, str], metric_columns: Sequence[str]) -> tuple:
    """What identifies a job across sweeps: its non-empty overrides (not the ignored ones)
    and its mode, pairs and seed, as a sorted tuple of (key, value)."""
    items = [(k, v) for k, v in row.items()
             if k not in _NOT_OVERRIDES and k not in metric_columns and not _ignored(k)
             and v != ""]
    items += [(k, row[k]) for k in SETTING_COLUMNS if row.get(k, "") != ""]
    return tuple(sorted(items))


def _point(key: tuple) -> str:
    return " ".join(f"{k}={v}" for k, v in key) or "defaults"


def _number(path: str, row: Mapping[str, str], col: str) -> float | None:
    v = row.get(col, "")
    if v == "":
        return None
    try:
        return float(v)
    except ValueError:
        raise DatasetError(f"{path}: job {row.get('job')!r}: column {col!r}: expected a "
                           f"number, got {v!r}") from None


def compare(baseline: list[dict[str, str]], now: list[dict[str, str]], tolerance: float,
            metric_columns: Sequence[str], baseline_name: str = "baseline",
            now_name: str = "summary.csv") -> Comparison:
    """Match the jobs of ``now`` with those of ``baseline`` and list what got worse.

    Parameters
    ----------
    baseline, now : list of dict
        summary.csv rows (`read_summary`).
    tolerance : float
        Allowed relative rise of a figure (>= 0).
    metric_columns : sequence of str
        The figure columns of summary.csv (everything else but job, status, reason is an
        override).
    baseline_name, now_name : str
        For error messages.
    """
    if not (tolerance >= 0 and math.isfinite(tolerance)):
        raise ValueError(f"tolerance: expected a number >= 0, got {tolerance!r}")
    by_key: dict[tuple, list[dict[str, str]]] = defaultdict(list)
    for row in baseline:
        by_key[match_key(row, metric_columns)].append(row)
    regressions: list[Regression] = []
    only_now: list[str] = []
    matched = 0
    for row in now:
        key = match_key(row, metric_columns)
        if not by_key.get(key):
            only_now.append(f"{row['job']} ({_point(key)})")
            continue
        old = by_key[key].pop(0)  # repeated points pair up in their order
        matched += 1

        def worse(metric: str, change: float | None, row=row, old=old, key=key) -> None:
            regressions.append(Regression(row["job"], old["job"], _point(key), metric,
                                          old.get(metric, ""), row.get(metric, ""), change))

        if old.get("status", "ok") == "ok" and row.get("status", "ok") == "failed":
            worse("status", None)
            continue
        for col in WORSE_IF_HIGHER:
            a, b = _number(baseline_name, old, col), _number(now_name, row, col)
            if a is None or b is None:
                continue
            if b > a * (1 + tolerance) and b > a:
                worse(col, b / a - 1 if a > 0 else math.inf)
        for col in MUST_NOT_CHANGE:
            a, b = _number(baseline_name, old, col), _number(now_name, row, col)
            if a is not None and b is not None and a != b:
                worse(col, None)
    only_baseline = [f"{r['job']} ({_point(k)})" for k, rows in by_key.items() for r in rows]
    return Comparison(regressions, matched, only_now, only_baseline, tolerance)


def _cell(v: str) -> str:
    try:
        return f"{float(v):.4g}"
    except ValueError:
        return v


def comparison_table(c: Comparison) -> str:
    """The regressions as a markdown table (job, settings, metric, baseline, now, change)."""
    lines = ["| job | settings | metric | baseline | now | change |",
             "|---|---|---|---|---|---|"]
    for r in c.regressions:
        change = "–" if r.change is None else ("new" if math.isinf(r.change) else
                                               f"{100 * r.change:+.1f}%")
        lines.append(f"| {r.job} | {r.point} | {r.metric} | {_cell(r.baseline)} | "
                     f"{_cell(r.now)} | {change} |")
    return "\n".join(lines)


__all__ = ["Regression", "Comparison", "read_summary", "match_key", "compare",
           "comparison_table", "WORSE_IF_HIGHER", "MUST_NOT_CHANGE", "IGNORED_KEYS"]
