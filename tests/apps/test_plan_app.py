"""rmc-plan as a user runs it: the console script, Hydra's run folder, one-line errors."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import CONFIGS, REPO
from rmc.dataset import POSE_COLUMNS, read_poses
from rmc.plan import REPORT_KEYS

BIN = Path(sys.executable).parent
SMALL = ["plan.candidates=300", "plan.random_draws=10", "plan.curve_points=3",
         "plan.occlusion=false"]


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "rmc-plan"), *args], cwd=REPO, capture_output=True,
                          text=True, timeout=300)


def test_plan_writes_poses_candidates_report_and_plot(tmp_path):
    out = tmp_path / "run"
    p = run(f"hydra.run.dir={out}", "poses.count=10", *SMALL)
    assert p.returncode == 0, p.stderr
    assert "kappa" in p.stdout and str(out) in p.stdout
    for f in ("poses.csv", "candidates.csv", "plan.yaml", "kappa_vs_poses.png"):
        assert (out / f).is_file(), f
    assert (out / "poses.csv").read_text().splitlines()[0] == ",".join(POSE_COLUMNS)
    assert (out / "candidates.csv").read_text().splitlines()[0] == ",".join(POSE_COLUMNS)
    poses, pool = read_poses(out / "poses.csv"), read_poses(out / "candidates.csv")
    assert len(poses) == 10 and len(pool) == 300
    np.testing.assert_array_equal(poses.pose_id, np.arange(10))
    # every planned pose is one of the candidates
    assert all(np.any(np.all(pool.q_rad == q, axis=1)) for q in poses.q_rad)
    assert (out / "kappa_vs_poses.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    rep = yaml.safe_load((out / "plan.yaml").read_text())
    assert np.array(rep["nominal_dh"]).shape == (9, 4)
    assert rep["mode"] == "relative" and rep["pairs"] == "consecutive" and rep["index"] == "O4"
    assert set(REPORT_KEYS) <= set(rep["planned"])
    assert set(REPORT_KEYS) <= set(rep["random"]["median"])
    assert rep["random"]["draws"] == 10
    assert rep["planned"]["kappa"] < rep["random"]["median"]["kappa"]
    assert rep["not_identifiable"] == ["b.d", "b.a", "1.d", "n.theta", "n.d"]
    curve = rep["kappa_vs_poses"]
    assert curve["n_poses"][0] == 7 and curve["n_poses"][-1] == 10
    assert curve["planned_n_poses"] == [7, 8, 10] and len(curve["planned"]) == 3
    assert "2-opt" in rep["ordering"]


def test_absolute_mode_star_pairs_and_another_index(tmp_path):
    p = run(f"hydra.run.dir={tmp_path / 'a'}", "poses.count=8", "mode=absolute",
            "plan.index=O3", *SMALL)
    assert p.returncode == 0, p.stderr
    rep = yaml.safe_load((tmp_path / "a/plan.yaml").read_text())
    assert rep["mode"] == "absolute" and rep["index"] == "O3"
    assert rep["planned"]["O3"] > rep["random"]["median"]["O3"]
    assert len(rep["identifiable"]) == 34
    p = run(f"hydra.run.dir={tmp_path / 's'}", "poses.count=8", "pairs=star", *SMALL)
    assert p.returncode == 0, p.stderr
    rep = yaml.safe_load((tmp_path / "s/plan.yaml").read_text())
    assert rep["pairs"] == "star" and rep["reference_pose"] == 0


@pytest.mark.parametrize("override,message", [
    ("plan.index=O9", "plan.index: expected one of O1, O2, O3, O4, O5, got 'O9'"),
    ("poses.count=5", "at least 7 are needed"),
    ("plan.occlusion=maybe", "plan.occlusion must be one of"),
    ("mode=sideways", "mode must be one of"),
    ("poses.count=400", "poses.count=400: more than the 300 candidates of the pool "
     "(plan.candidates)"),
    ("plan.random_draws=0", "plan.random_draws must be >= 1"),
])
def test_user_errors_are_one_line(tmp_path, override, message):
    p = run(f"hydra.run.dir={tmp_path}", *SMALL, override)
    assert p.returncode == 2
    assert p.stderr.strip().count("\n") == 0 and message in p.stderr, p.stderr
    assert p.stderr.startswith("rmc-plan: error:")


def test_config_composes_with_planned_poses():
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    with initialize_config_dir(version_base="1.3", config_dir=str(CONFIGS)):
        cfg = compose("rmc_plan", overrides=["poses.count=12", "poses.margin_px=30",
                                             "plan.margin_rad=0.2"])
        random = compose("rmc_plan", overrides=["poses=random"])
    c = OmegaConf.to_container(cfg, resolve=True)
    assert c["poses"]["kind"] == "planned" and c["poses"]["count"] == 12
    assert c["plan"]["margin_px"] == 30.0              # the view limits follow the poses group
    assert c["plan"]["margin_rad"] == 0.2 and c["plan"]["max_angle_deg"] == 60.0
    assert c["plan"]["index"] == "O4" and c["mode"] == "relative"
    assert OmegaConf.to_container(random, resolve=True)["plan"]["margin_rad"] == 0.1


def test_occlusion_by_the_arm_from_sim(tmp_path):
    pytest.importorskip("mujoco")
    pytest.importorskip("sim.poses")
    out = tmp_path / "occ"
    p = run(f"hydra.run.dir={out}", "poses.count=8", "plan.candidates=150",
            "plan.random_draws=5", "plan.curve_points=1", "plan.occlusion=true")
    assert p.returncode == 0, p.stderr
    rep = yaml.safe_load((out / "plan.yaml").read_text())
    pool = rep["candidate_pool"]
    assert "MuJoCo" in pool["occlusion"]
    assert pool["views_ray_tested"] >= 150 and pool["views_rejected"] > 0
