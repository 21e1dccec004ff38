"""Every experiment config composes, and the apps unpack it into the core's typed values."""

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from conftest import REPO
from rmc.dh import parameter_index

EXPERIMENTS = sorted(p.stem for p in (REPO / "configs/experiment").glob("*.yaml"))


def _compose(name, overrides=()):
    with initialize_config_dir(str(REPO / "configs"), version_base="1.3"):
        return compose(name, overrides=list(overrides))


def test_experiments_are_the_documented_ones():
    assert {"paper", "smoke"} <= set(EXPERIMENTS)


@pytest.mark.parametrize("experiment", [None, *EXPERIMENTS])
def test_every_experiment_composes_into_settings(experiment):
    from rmc.apps.calibrate import settings_from_config
    from sim.truth import RandomErrors, TableErrors

    cfg = _compose("rmc_calibrate", [] if experiment is None else [f"experiment={experiment}"])
    s = settings_from_config(cfg)
    assert s.robot.name == "wam" and s.identify.mode == "relative"
    assert s.n_calibration == cfg.poses.count and s.n_validation == cfg.poses.validation_count
    if experiment == "paper":
        assert isinstance(s.errors, TableErrors)
        assert s.errors.errors[parameter_index("7.theta")] == pytest.approx(np.deg2rad(61.8989),
                                                                            abs=1e-5)
    else:
        assert isinstance(s.errors, RandomErrors)
    if experiment == "smoke":
        assert (s.camera.width, s.camera.height) == (640, 480) and s.n_calibration == 15
    else:
        assert (s.camera.width, s.camera.height) == (1280, 960) and s.n_calibration == 40


def test_the_interface_names_of_the_issues_exist():
    cfg = _compose("rmc_calibrate", ["poses.count=12", "seed=3", "noise.pixel_sigma=2.5",
                                     "noise.joint_sigma_rad=1e-4", "mode=absolute"])
    from rmc.apps.calibrate import settings_from_config

    s = settings_from_config(cfg)
    assert (s.n_calibration, s.seed, s.noise.pixel_sigma, s.noise.joint_sigma_rad,
            s.identify.mode) == (12, 3, 2.5, 1e-4, "absolute")
    assert s.max_position_sigma_m == 6e-4 and s.min_corners == 12
    s = settings_from_config(_compose("rmc_calibrate", ["measure.max_pose_sigma_mm=1.5"]))
    assert s.max_position_sigma_m == 1.5e-3
    assert settings_from_config(_compose("rmc_calibrate", ["measure.max_pose_sigma_mm=null"])
                                ).max_position_sigma_m == np.inf
    from sim.experiment import views_key  # the limit changes the measurements: a cache key
    assert views_key(s) != views_key(settings_from_config(_compose("rmc_calibrate")))
    cfg = _compose("rmc_identify", ["dataset=somewhere", "pairs=star"])
    assert cfg.dataset == "somewhere" and cfg.pairs == "star" and cfg.mode == "relative"
    assert (cfg.min_corners, cfg.max_pose_sigma_mm) == (12, 0.6)
    cfg = _compose("rmc_simulate", ["poses.count=7", "seed=2", "noise=none"])
    assert cfg.poses.count == 7 and cfg.noise.pixel_sigma == 0


BAD_VALUES = {
    "mode=sideways": "mode: expected one of relative, absolute, got 'sideways'",
    "poses.count=3": "poses.count=3: relative identification of 31 parameters needs at least "
                     "7 poses",
    "poses.count=abc": "poses.count: expected an integer, got 'abc'",
    "camera.fovy_deg=200": "camera.fovy_deg: expected a number from 0.001 to 179, got 200",
    "poses.max_angle_deg=abc": "poses.max_angle_deg: expected a number, got 'abc'",
    "identify.allow_rank_deficient=yes": "identify.allow_rank_deficient: expected true or "
                                         "false, got 'yes'",
    "camera.position_base_m=[1,2]": "camera.position_base_m: expected a list of 3 numbers "
                                    "(finite), got [1, 2]",
    "noise.pixel_sigma=-1": "noise.pixel_sigma: expected a number >= 0, got -1",
    "measure.max_pose_sigma_mm=-0.5": "measure.max_pose_sigma_mm: expected a positive number, "
                                      "got -0.5",
}


@pytest.mark.parametrize("override", sorted(BAD_VALUES))
def test_a_wrong_value_is_one_line_naming_the_key(tmp_path, override):
    import subprocess
    import sys
    from pathlib import Path

    p = subprocess.run([str(Path(sys.executable).parent / "rmc-calibrate"), override,
                        f"hydra.run.dir={tmp_path}", "progress=false"], cwd=REPO,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "Traceback" not in p.stderr
    assert p.stderr.strip() == f"rmc-calibrate: error: {BAD_VALUES[override]}"
    assert not (tmp_path / "dataset").exists()  # refused before rendering anything


def test_setup_eye_in_hand_composes_for_every_simulating_app():
    """setup=eye_in_hand: the camera mount becomes row n, the board placement is what stands
    still, and rmc-plan builds the same board-frame nominal table as the simulator."""
    from rmc.apps.calibrate import settings_from_config
    from rmc.apps.plan import plan_inputs
    from sim.truth import BoardPlacement, CameraPlacement, nominal_of

    s = settings_from_config(_compose("rmc_calibrate", ["setup=eye_in_hand",
                                                        "experiment=smoke"]))
    assert isinstance(s.placement, BoardPlacement)
    np.testing.assert_allclose(s.robot.mount_row, [np.pi / 2, 0.05, 0.07, 0.0])
    assert s.placement.position_base_m == (0.9, -0.2, 0.2)
    assert s.camera.width == 640 and s.report_settings["setup"].startswith("eye_in_hand")
    assert "on the flange" in s.report_settings["camera"]
    plan = plan_inputs(_compose("rmc_plan", ["setup=eye_in_hand", "plan.occlusion=false"])).setup
    assert plan.rig == "eye_in_hand"
    np.testing.assert_allclose(plan.nominal.values, nominal_of(s.robot, s.placement).values,
                               atol=1e-15)
    default = settings_from_config(_compose("rmc_calibrate"))
    assert isinstance(default.placement, CameraPlacement) and "setup" not in \
        default.report_settings
    assert _compose("rmc_simulate", ["setup=eye_in_hand"]).setup == "eye_in_hand"
