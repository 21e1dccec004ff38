"""rmc.baseline: a sweep's summary rows against an earlier sweep's."""

import math

import pytest

from rmc.apps.aggregate import METRIC_COLUMNS
from rmc.baseline import compare, comparison_table, match_key, read_summary
from rmc.exceptions import DatasetError


def row(job, count, seed="0", **figures):
    r = {"job": job, "poses.count": count, "progress": "False", "status": "ok", "reason": "",
         **dict.fromkeys(METRIC_COLUMNS, "")}
    r.update(mode="relative", pairs="consecutive", seed=seed, rank="31", n_rejected="0",
             truth_rel_position_after_mm="0.20", condition_number="12.0")
    r.update({k: str(v) for k, v in figures.items()})
    return r


def test_a_sweep_against_itself_passes():
    rows = [row("0", "15"), row("1", "40")]
    c = compare(rows, [dict(r) for r in rows], 0.0, METRIC_COLUMNS)
    assert c.passed and c.n_matched == 2 and not c.only_now and not c.only_baseline


def test_jobs_match_by_settings_not_folder_and_ignore_progress_and_gates():
    base = [row("0", "15"), row("1", "40")]
    now = [row("7", "40", progress="True"), row("3", "15")]
    now[0]["gate.rank"] = "31"
    assert match_key(now[0], METRIC_COLUMNS) == match_key(base[1], METRIC_COLUMNS)
    c = compare(base, now, 0.1, METRIC_COLUMNS)
    assert c.passed and c.n_matched == 2


def test_worse_metrics_are_listed_with_their_change():
    base = [row("0", "15"), row("1", "40"), row("2", "60")]
    now = [row("0", "15", truth_rel_position_after_mm=0.25),   # +25%
           row("1", "40", truth_rel_position_after_mm=0.21, condition_number=13.0),  # +5%, +8%
           row("2", "60", rank=30, n_rejected=1)]
    c = compare(base, now, 0.1, METRIC_COLUMNS)
    got = {(r.job, r.metric): r.change for r in c.regressions}
    assert set(got) == {("0", "truth_rel_position_after_mm"), ("2", "rank"),
                        ("2", "n_rejected")}
    assert got[("0", "truth_rel_position_after_mm")] == pytest.approx(0.25)
    assert got[("2", "rank")] is None and math.isinf(got[("2", "n_rejected")])
    table = comparison_table(c)
    assert "| 0 | mode=relative pairs=consecutive poses.count=15 seed=0 | " \
           "truth_rel_position_after_mm | 0.2 | 0.25 | +25.0% |" in table
    # better figures and a looser tolerance pass
    assert compare(now[:2], base[:2], 0.1, METRIC_COLUMNS).passed
    assert compare(base[:1], now[:1], 0.3, METRIC_COLUMNS).passed


def test_unmatched_jobs_are_listed_not_failed_and_a_new_failure_is_a_regression():
    base = [row("0", "15"), row("1", "40", seed="1")]
    failed = dict(row("0", "15"), status="failed", reason="boom",
                  **dict.fromkeys(("rank", "truth_rel_position_after_mm"), ""))
    c = compare(base, [failed, row("5", "80")], 0.1, METRIC_COLUMNS)
    assert [(r.job, r.metric, r.now) for r in c.regressions] == [("0", "status", "failed")]
    assert c.only_now == ["5 (mode=relative pairs=consecutive poses.count=80 seed=0)"]
    assert c.only_baseline == ["1 (mode=relative pairs=consecutive poses.count=40 seed=1)"]


def test_read_summary_errors_name_the_file_and_line(tmp_path):
    with pytest.raises(DatasetError, match="not found"):
        read_summary(tmp_path / "none.csv")
    (tmp_path / "a.csv").write_text("x,y\n1,2\n")
    with pytest.raises(DatasetError, match=r"a.csv: line 1: no 'job' column"):
        read_summary(tmp_path / "a.csv")
    (tmp_path / "b.csv").write_text("job,rank\n0,31\n1\n")
    with pytest.raises(DatasetError, match=r"b.csv: line 3: 1 cells, the header has 2"):
        read_summary(tmp_path / "b.csv")
    (tmp_path / "c.csv").write_text("job,rank\n0,thirty\n")
    with pytest.raises(DatasetError, match=r"column 'rank': expected a number"):
        compare(read_summary(tmp_path / "c.csv"), [{"job": "0", "rank": "31"}], 0.1,
                METRIC_COLUMNS)


def test_reprojection_columns_from_a_pixel_job_and_against_an_older_baseline(tmp_path):
    """A pixel fit's held-out reprojection (metrics.json) becomes summary columns; a baseline
    written before those columns existed still matches its jobs and compares the rest."""
    import json

    from rmc.apps.aggregate import read_job

    job = tmp_path / "0"
    job.mkdir()
    (job / "metrics.json").write_text(json.dumps({
        "mode": "pixels", "pairs": "consecutive", "seed": 0, "rank": 34,
        "held_out_reprojection_rms_px": {"nominal": 3.0, "calibrated": 0.068,
                                         "true_model": 0.046, "corners": 432}}))
    f = read_job(job).figures
    assert (f["val_reprojection_before_px"], f["val_reprojection_after_px"],
            f["noise_floor_reprojection_px"]) == (3.0, 0.068, 0.046)
    old = row("0", "15")
    for k in ("val_reprojection_before_px", "val_reprojection_after_px",
              "noise_floor_reprojection_px"):
        del old[k]
    now = row("0", "15", val_reprojection_after_px=0.068, truth_rel_position_after_mm=0.3)
    c = compare([old], [now], 0.1, METRIC_COLUMNS)
    assert c.n_matched == 1 and [r.metric for r in c.regressions] == \
        ["truth_rel_position_after_mm"]
    worse = compare([row("0", "15", val_reprojection_after_px=0.05)],
                    [row("0", "15", val_reprojection_after_px=0.068)], 0.1, METRIC_COLUMNS)
    assert [r.metric for r in worse.regressions] == ["val_reprojection_after_px"]
