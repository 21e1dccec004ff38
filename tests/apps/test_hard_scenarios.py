"""Issue 11's hard scenarios end to end (configs/experiment/hard_*.yaml, docs/measurement.md):
images rendered with other settings than the defaults (camera 1.5-2.5 m from the board,
24 deg field, coarser texture, no MSAA, a side light), the arm in front of the board, a lens
(or a fisheye), blur, noise and light jitter, a ChArUco board. Each run is checked against
the simulation's truth: the calibrated model's held-out relative error, every measured board
pose against the true one, and which views were measured against which corners the arm hid
(truth.yaml)."""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import REPO

BIN = Path(sys.executable).parent
_CACHE = tempfile.mkdtemp(prefix="rmc-test-cache-")  # never the user's .cache/rmc


def calibrate(out: Path, *overrides: str) -> dict:
    env = dict(os.environ, MUJOCO_GL="egl", RMC_CACHE_DIR=_CACHE)
    p = subprocess.run([str(BIN / "rmc-calibrate"), *overrides, "progress=false",
                        "allow_warnings=true", f"hydra.run.dir={out}"], cwd=REPO, env=env,
                       capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stderr
    return json.loads((out / "metrics.json").read_text())


def views(out: Path) -> dict:
    """Per pose: corners hidden (truth), corners of the target, and the rejection or None."""
    truth = yaml.safe_load((out / "dataset" / "truth.yaml").read_text())
    cal = yaml.safe_load((out / "calibration.yaml").read_text())
    rejected = {r["pose_id"]: r["reason"] for r in cal.get("rejected_views") or []}
    return {h["pose_id"]: (h["count"], rejected.get(h["pose_id"]))
            for h in truth["hidden_corners"]}


def n_corners(out: Path) -> int:
    board = yaml.safe_load((out / "dataset" / "dataset.yaml").read_text())["board"]
    if board["type"] == "charuco":
        return (board["squares"][0] - 1) * (board["squares"][1] - 1)
    return board["cols"] * board["rows"]


def test_hard_sharp_small_black_phase_and_hidden_corners(tmp_path):
    """Scenario (a) at 640x480 with 22 views: the views vote for the black phase, views the
    arm hides corners of are rejected with a reason that says so, clear views are measured,
    no measured view is off by more than 1 mm (twice the full scenario's 0.5 mm: the pixels
    are twice as large), and the calibration still lands within 1 mm of the truth."""
    out = tmp_path / "a"
    m = calibrate(out, "experiment=hard_sharp", "camera.width=640", "camera.height=480",
                  "poses.count=16", "poses.validation_count=6")
    assert m["board_phase"]["origin_square"] == "black"
    # dataset.yaml names the printed phase; the views' clear predictions all agree with it
    votes = m["board_phase"]["votes"]
    assert votes["black"] >= 8 and votes["white"] == 0
    per_view = views(out)
    hidden = [p for p, (k, _) in per_view.items() if k > 0]
    assert hidden, "the scenario must hide corners in some views"
    for p in hidden:
        reason = per_view[p][1]
        assert reason is not None, f"view {p} hides corners but was measured"
        assert reason.split(":")[0] in ("corners hidden", "incomplete corner set",
                                        "board not found"), reason
    clear = [p for p, (k, _) in per_view.items() if k == 0]
    assert sum(per_view[p][1] is None for p in clear) >= 0.8 * len(clear)
    assert m["measurement_accuracy"]["max_position_mm"] <= 1.0
    assert m["validation_against_truth"]["calibrated_vs_truth"]["relative_position_mm"] <= 1.0


# The done-when figures: (translation mm, rotation deg) held-out against the truth.
TARGETS = {"hard_sharp": (0.12, 0.015), "hard_lens": (0.2, 0.03), "hard_charuco": (0.15, 0.02),
           "hard_glare": (0.15, 0.02),    # hard_charuco with glare in half of the views
           "hard_fisheye": (0.2, 0.03)}   # hard_lens through a fisheye (its targets)
_RUNS: dict[str, tuple[Path, dict]] = {}


@pytest.fixture(scope="module")
def scenario_run(tmp_path_factory):
    """The full scenario's run folder and metrics, run once per scenario for this module."""
    def get(scenario: str) -> tuple[Path, dict]:
        if scenario not in _RUNS:
            out = tmp_path_factory.mktemp(scenario) / "run"
            _RUNS[scenario] = out, calibrate(out, f"experiment={scenario}")
        return _RUNS[scenario]
    return get


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(TARGETS))
def test_hard_scenario_meets_its_targets(scenario, scenario_run):
    out, m = scenario_run(scenario)
    t = m["validation_against_truth"]["calibrated_vs_truth"]
    mm, deg = TARGETS[scenario]
    assert t["relative_position_mm"] <= mm
    assert t["relative_orientation_deg"] <= deg
    per_view = views(out)
    if scenario in ("hard_charuco", "hard_glare"):
        showing = [p for p, (k, _) in per_view.items() if n_corners(out) - k >= 12]
        measured = [p for p in showing if per_view[p][1] is None]
        assert len(measured) >= 0.9 * len(showing)
        assert np.mean([k > 0 for k, _ in per_view.values()]) >= 0.5
    else:
        assert all(r is not None for k, r in per_view.values() if k > 0)


@pytest.mark.slow
@pytest.mark.parametrize("scenario", sorted(TARGETS))
def test_hard_scenario_no_view_half_a_millimetre_off(scenario, scenario_run):
    _, m = scenario_run(scenario)
    assert m["measurement_accuracy"]["max_position_mm"] <= 0.5
