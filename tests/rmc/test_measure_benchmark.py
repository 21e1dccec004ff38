"""A few cells of benchmarks/measure.py's condition grid, run in `make test`: the measurement
on seeded synthetic views it was not tuned on (either phase through a lens, ChArUco with an
arm in front) stays accurate, and every accepted view lies within its own covariance."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _bench():
    spec = importlib.util.spec_from_file_location("bench_measure", ROOT / "benchmarks" /
                                                  "measure.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("bench_measure", mod)
    spec.loader.exec_module(mod)
    return mod


bench = _bench()
BY_NAME = {c.name: c for c in bench.CONDITIONS}


@pytest.mark.parametrize("name, min_share, corner_p95_px, pose_max_mm", [
    ("black_dist_blur0.6_noise1.5_light", 1.0, 0.1, 0.5),
    ("charuco_occluded", 1.0, 0.1, 0.5),  # the targets, with a bar across every view
])
def test_benchmark_conditions_hold(name, min_share, corner_p95_px, pose_max_mm):
    out = bench.run_condition(BY_NAME[name], n_views=4, seed=1)
    assert out["accepted_share"] >= min_share, out["rejected"]
    assert out["corner_err_px"]["p95"] <= corner_p95_px
    assert out["pose_err_mm"]["max"] <= pose_max_mm
    assert out["within_3sigma"] == 1.0
    if "black" in name:  # the phase was voted from the predictions, not given
        assert out["phase"]["origin_square"] == "black" and out["phase"]["source"] == "vote"


@pytest.mark.parametrize("name", ["white_glare", "charuco_glare"])
def test_glare_is_measured_within_its_sigma_or_rejected_with_a_reason(name):
    # a saturating highlight on the board in every view: each view is measured to the clean
    # views' accuracy (the lit corners by the junction model; before it the chessboard lost 3
    # of these 6 views and the rest were up to 0.65 mm off, corners p95 0.23 px), its pose
    # within its own covariance, or rejected with a reason; none is dropped
    out = bench.run_condition(BY_NAME[name], n_views=6, seed=2)
    accepted = round(out["accepted_share"] * out["views"])
    assert accepted + sum(out["rejected"].values()) == out["views"]
    assert accepted == out["views"], out["rejected"]
    assert out["corner_err_px"]["p95"] <= 0.1
    assert out["within_3sigma"] == 1.0
    assert out["pose_err_mm"]["max"] <= 0.5
