"""rmc-identify as a user runs it: a console script, Hydra's run folder, one-line errors."""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO

SMALL = REPO / "tests/data/wam_small"
BIN = Path(sys.executable).parent


def run(*args: str, cwd: Path = REPO) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "rmc-identify"), *args], cwd=cwd, capture_output=True,
                          text=True, timeout=120)


@pytest.fixture
def dataset(tmp_path) -> Path:
    d = tmp_path / "ds"
    shutil.copytree(SMALL, d)
    return d


def test_identify_writes_calibration_into_the_run_folder(tmp_path):
    out = tmp_path / "run"
    p = run(f"dataset={SMALL}", f"hydra.run.dir={out}", "holdout_every=3")
    assert p.returncode == 0, p.stderr
    assert "rank 31 of 36" in p.stdout and "b.d, b.a, 1.d, n.theta, n.d" in p.stdout
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    for key in ("mode", "rank", "condition_number", "condition_number_scaled", "iterations",
                "converged", "unidentified", "parameters", "calibrated_dh", "validation"):
        assert key in cal
    assert cal["mode"] == "relative" and cal["rank"] == 31 and cal["converged"] is True
    assert np.array(cal["calibrated_dh"]).shape == (9, 4)
    assert cal["parameters"]["n.theta"] == {"nominal": pytest.approx(np.pi / 2), "error": 0.0,
                                            "std": None, "identified": False}
    # identified errors close to the injected ones (noise 0.1 mm): within 4 sigma
    truth = yaml.safe_load((SMALL / "truth.yaml").read_text())["errors"]
    z = [(p["error"] - truth[n]) / p["std"] for n, p in cal["parameters"].items()
         if p["identified"] and n not in ("7.theta", "7.d")]
    assert np.max(np.abs(z)) < 4.5
    v = cal["validation"]
    assert v["n_validation_poses"] == 10
    assert v["validation_after"]["relative_position_mm"] < 0.1 * \
        v["validation_before"]["relative_position_mm"]


def test_absolute_mode_and_star_pairs(tmp_path):
    p = run(f"dataset={SMALL}", f"hydra.run.dir={tmp_path / 'a'}", "mode=absolute")
    assert p.returncode == 0, p.stderr
    assert yaml.safe_load((tmp_path / "a/calibration.yaml").read_text())["rank"] == 34
    p = run(f"dataset={SMALL}", f"hydra.run.dir={tmp_path / 's'}", "pairs=star")
    assert p.returncode == 0, p.stderr
    assert yaml.safe_load((tmp_path / "s/calibration.yaml").read_text())["pairs"] == "star"


def _edit(path: Path, fn) -> None:
    lines = path.read_text().splitlines()
    path.write_text("\n".join(fn(lines)) + "\n")


def _set_field(lines, row, col, value):
    fields = lines[row].split(",")
    fields[col] = value
    lines[row] = ",".join(fields)
    return lines


BAD = {
    "missing file": (lambda d: (d / "poses.csv").unlink(), "poses.csv: file not found"),
    "missing column": (lambda d: _edit(d / "poses.csv", lambda L: [",".join(
        f for k, f in enumerate(x.split(",")) if k != 3) for x in L]),
        "poses.csv: line 1: missing column 'q3'"),
    "short row": (lambda d: _edit(d / "poses.csv", lambda L: L[:5] + [L[5].rsplit(",", 1)[0]]
                                  + L[6:]), "poses.csv: line 6: 7 fields, expected 8"),
    "nan": (lambda d: _edit(d / "measurements.csv", lambda L: _set_field(L, 4, 2, "nan")),
            "measurements.csv: line 5: field 'ty': expected a finite number"),
    "text": (lambda d: _edit(d / "poses.csv", lambda L: _set_field(L, 3, 5, "abc")),
             "poses.csv: line 4: field 'q5': expected a number, got 'abc'"),
    "table shape": (lambda d: _edit(d / "dataset.yaml", lambda L: [
        x for k, x in enumerate(L) if not (x.startswith("- [") and k == 3)]),
        "dataset.yaml: field 'nominal_dh': expected a 9x4 list"),
    "repeated id": (lambda d: _edit(d / "poses.csv", lambda L: _set_field(L, 7, 0, "3")),
                    "poses.csv: line 8: pose_id 3 repeats line 5"),
    "orphan measurement": (lambda d: _edit(d / "measurements.csv",
                                           lambda L: _set_field(L, 9, 0, "999")),
                           "measurements.csv: line 10: pose_id 999 has no pose in poses.csv"),
    "comment line": (lambda d: _edit(d / "poses.csv", lambda L: ["# my poses"] + L),
                     "poses.csv: line 1: missing column 'pose_id' (expected pose_id,q1,q2,q3,q4,"
                     "q5,q6,q7,[image,tau1,tau2,tau3,tau4,tau5,tau6,tau7]; the first line is a "
                     "comment, which rmc does not read: start with the header)"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_is_one_line_and_nonzero(dataset, tmp_path, case):
    breaker, expected = BAD[case]
    breaker(dataset)
    p = run(f"dataset={dataset}", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 2
    assert "Traceback" not in p.stderr
    lines = [x for x in p.stderr.splitlines() if x.strip()]
    assert len(lines) == 1, p.stderr
    assert expected in lines[0], lines[0]
    assert str(dataset) in lines[0]
    assert not (tmp_path / "run/calibration.yaml").exists()


def test_degenerate_dataset_is_reported_not_returned(dataset, tmp_path):
    _edit(dataset / "poses.csv", lambda L: [L[0]] + [",".join([x.split(",")[0]]
          + L[1].split(",")[1:]) for x in L[1:]])
    p = run(f"dataset={dataset}", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 2 and "rank deficient pose set" in p.stderr
    assert "Traceback" not in p.stderr and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("override, message", [
    ("intrinsics=estimate", "intrinsics=estimate: {ds}/measurements.csv holds the board poses "
     "already, so no view is measured and nothing would be estimated; identify a copy of the "
     "folder without measurements.csv"),
    ("allow_warnings=maybe", "allow_warnings: expected true or false, got 'maybe'"),
    ("holdout_every=1000", "holdout_every=1000: {ds} has 30 poses, so none would be held out; "
     "expected 0 (none) or 2..30"),
])
def test_settings_that_would_be_ignored_or_late_stop_before_the_run(dataset, tmp_path,
                                                                    override, message):
    """intrinsics=estimate on a folder with measurements.csv ran on the dataset's camera and the
    report said 'estimate'; a bad allow_warnings was read after every output was written."""
    p = run(f"dataset={dataset}", f"hydra.run.dir={tmp_path / 'run'}", override)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"rmc-identify: error: {message.format(ds=dataset)}"
    assert not (tmp_path / "run/calibration.yaml").exists()


def test_a_file_given_as_the_dataset_folder_says_so(tmp_path):
    f = tmp_path / "poses.csv"
    f.write_text("pose_id\n")
    p = run(f"dataset={f}", f"hydra.run.dir={tmp_path / 'run'}")
    assert p.returncode == 2 and p.stderr.strip() == (
        f"rmc-identify: error: {f}: a file, not a dataset folder (give the folder that holds "
        "dataset.yaml)")
