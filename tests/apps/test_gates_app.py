"""Gates, baselines and sweeps that survive a bad point, as a CI job runs them (docs/ci.md)."""

import csv
import json
import os
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from conftest import REPO

BIN = Path(sys.executable).parent


@pytest.fixture(scope="module")
def cache(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cache")  # never the user's .cache/rmc


def run(prog: str, *args: str, cache: Path) -> subprocess.CompletedProcess:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=str(cache))
    return subprocess.run([str(BIN / prog), *args], cwd=REPO, env=env, capture_output=True,
                          text=True, timeout=600)


def last_line(p: subprocess.CompletedProcess) -> str:
    return p.stderr.strip().splitlines()[-1]


@pytest.fixture(scope="module")
def failed_gate(tmp_path_factory, cache):
    out = tmp_path_factory.mktemp("gate") / "run"
    junit = out.parent / "gates.xml"
    p = run("rmc-calibrate", "experiment=smoke", "progress=false", f"hydra.run.dir={out}",
            "gate.truth_position_mm=0.01", "gate.rank=31", f"gate.junit={junit}", cache=cache)
    return p, out, junit


def test_a_failed_gate_exits_3_after_writing_everything(failed_gate):
    p, out, junit = failed_gate
    assert p.returncode == 3, p.stderr[-2000:]
    line = last_line(p)
    assert line.startswith("rmc-calibrate: gate failed: gate.truth_position_mm: ")
    value = float(line.split(": ")[3].split()[0])
    m = json.loads((out / "metrics.json").read_text())
    truth = m["validation_against_truth"]["calibrated_vs_truth"]["relative_position_mm"]
    assert value == pytest.approx(truth, rel=1e-3) and line.endswith("> limit 0.01 mm")
    assert m["status"] == "ok"
    assert [(g["name"], g["verdict"]) for g in m["gates"]] == [
        ("gate.truth_position_mm", "fail"), ("gate.rank", "pass")]
    assert m["gates"][0]["value"] == truth
    assert yaml.safe_load((out / "calibration.yaml").read_text())["gates"] == m["gates"]
    assert "| gate.truth_position_mm | ≤ 0.01 mm |" in (out / "report.md").read_text()
    for f in ("report.html", "fig_parameters.png", "calibrated/robot.urdf"):
        assert (out / f).is_file()
    suite = ET.parse(junit).getroot().find("testsuite")
    cases = {c.get("name"): c for c in suite.findall("testcase")}
    assert set(cases) == {"gate.truth_position_mm", "gate.rank"}
    assert suite.get("failures") == "1" and cases["gate.rank"].find("failure") is None
    assert "> limit 0.01 mm" in cases["gate.truth_position_mm"].find("failure").get("message")


def test_a_passing_gate_exits_0(failed_gate, tmp_path, cache):
    p = run("rmc-calibrate", "experiment=smoke", "progress=false", f"hydra.run.dir={tmp_path}",
            "gate.truth_position_mm=1", cache=cache)
    assert p.returncode == 0, p.stderr[-2000:]
    assert "PASS: gate.truth_position_mm: " in p.stdout
    assert json.loads((tmp_path / "metrics.json").read_text())["gates"][0]["verdict"] == "pass"


def test_identify_truth_gate_on_real_data_is_not_available(tmp_path, cache):
    # a dataset without truth.yaml, as a real rig writes it
    data = tmp_path / "real"
    data.mkdir()
    for f in ("dataset.yaml", "poses.csv", "measurements.csv"):
        (data / f).write_bytes((REPO / "tests/data/wam_small" / f).read_bytes())
    p = run("rmc-identify", f"dataset={data}", "holdout_every=3", "progress=false",
            f"hydra.run.dir={tmp_path / 'run'}", "gate.heldout_position_mm=1",
            "gate.truth_position_mm=1", cache=cache)
    assert p.returncode == 3, p.stderr[-2000:]
    assert last_line(p) == ("rmc-identify: gate failed: gate.truth_position_mm: not available "
                            "(no truth: not a simulated dataset; limit 1 mm)")
    gates = json.loads((tmp_path / "run/metrics.json").read_text())["gates"]
    assert [g["verdict"] for g in gates] == ["pass", "not available"]


def test_bad_gate_key_is_a_user_error(tmp_path, cache):
    p = run("rmc-calibrate", "experiment=smoke", "gate.rank=40", f"hydra.run.dir={tmp_path}",
            cache=cache)
    assert p.returncode == 2 and p.stderr.strip() == \
        "rmc-calibrate: error: gate.rank: expected an integer from 1 to 36, got 40"


@pytest.fixture(scope="module")
def sweep(tmp_path_factory, cache, failed_gate):
    """A 2-job sweep with one point that cannot identify (3 poses for 31 parameters)."""
    folder = tmp_path_factory.mktemp("sweep") / "multirun"
    p = run("rmc-calibrate", "-m", "experiment=smoke", "poses.count=3,15", "progress=false",
            f"hydra.sweep.dir={folder}", cache=cache)
    return p, folder


def test_a_bad_sweep_point_fails_alone(sweep, cache):
    p, folder = sweep
    assert p.returncode == 1, p.stderr[-2000:]
    assert last_line(p) == f"sweep: 1 of 2 jobs failed ({folder})"
    bad = json.loads((folder / "0/metrics.json").read_text())
    assert bad["status"] == "failed" and bad["reason"] == (
        "poses.count=3: relative identification of 31 parameters needs at least 7 poses")
    good = json.loads((folder / "1/metrics.json").read_text())
    assert good["status"] == "ok" and good["rank"] == 31
    assert (folder / "1/report.md").is_file() and (folder / "1/calibration.yaml").is_file()
    a = run("rmc-aggregate", str(folder), cache=cache)
    assert a.returncode == 0, a.stderr
    assert "failed job 0 (experiment=smoke poses.count=3 progress=False): poses.count=3: " \
           "relative identification" in a.stdout
    rows = list(csv.DictReader((folder / "summary.csv").open()))
    assert [(r["job"], r["status"], r["rank"]) for r in rows] == [("0", "failed", ""),
                                                                  ("1", "ok", "31")]
    assert "## Failed jobs (1 of 2)" in (folder / "summary.md").read_text()


def test_sweep_against_baselines(sweep, cache, tmp_path):
    _, folder = sweep
    own = folder / "summary.csv"
    if not own.is_file():
        assert run("rmc-aggregate", str(folder), cache=cache).returncode == 0
    p = run("rmc-aggregate", str(folder), f"baseline={own}", cache=cache)
    assert p.returncode == 0, p.stderr
    assert "2 jobs compared, no metric worse by more than 10%" in p.stdout
    # a baseline whose errors are 20% lower, and a job the sweep does not have
    rows = list(csv.DictReader(own.open()))
    errors = [c for c in rows[0] if c.endswith(("_after_mm", "_after_deg"))]
    for r in rows:
        for c in errors:
            r[c] = "" if r[c] == "" else str(0.8 * float(r[c]))
    rows.append(dict(rows[1], job="9", **{"poses.count": "40"}))
    base = tmp_path / "baseline.csv"
    with base.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    p = run("rmc-aggregate", str(folder), f"baseline={base}", "tolerance=0.1", cache=cache)
    assert p.returncode == 3, p.stderr
    assert "in the baseline only (not compared): job 9 (" in p.stdout
    assert "| 1 | experiment=smoke mode=relative pairs=consecutive poses.count=15 seed=0 | " \
           "truth_rel_position_after_mm |" in p.stdout and "+25.0% |" in p.stdout
    assert last_line(p) == (f"rmc-aggregate: {len(errors)} metrics got worse than {base} by "
                            f"more than 10%: job 1: {', '.join(errors)}")


def test_a_crashing_sweep_job_records_its_exception_and_returns(monkeypatch, tmp_path, capsys):
    from rmc.apps import outcome

    monkeypatch.setattr(outcome, "in_multirun", lambda: True)
    monkeypatch.setattr(outcome, "run_dir", lambda: tmp_path)
    with outcome.sweep_job("rmc-calibrate"):
        {}["missing"] = 1 / 0
    assert json.loads((tmp_path / "metrics.json").read_text()) == {
        "status": "failed", "reason": "ZeroDivisionError: division by zero",
        "error": "ZeroDivisionError"}
    err = capsys.readouterr().err
    assert "Traceback" in err and err.strip().endswith(
        "rmc-calibrate: error: ZeroDivisionError: division by zero (job "
        f"{tmp_path.name}; the sweep goes on)")
    with outcome.sweep_job("rmc-calibrate"):
        sys.exit(2)
    assert json.loads((tmp_path / "metrics.json").read_text())["reason"] == \
        "exited with status 2"
    assert not outcome.finished_before(tmp_path)  # a failed job is redone by a rerun
