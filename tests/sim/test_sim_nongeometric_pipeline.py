"""The pipeline on a simulated dataset with joint errors (image-free measurements): the noise
floor is the true robot at its gravity equilibrium, and calibration.yaml, dh.yaml and the
report carry the joint model."""

from __future__ import annotations

import numpy as np
import yaml

from rmc.dataset import Measurements, read_dataset, write_measurements
from rmc.dh import forward_kinematics
from rmc.identify import IdentifyOptions
from rmc.metrics import pose_figures
from rmc.pipeline import PipelineInputs, run_pipeline, truth_from_dataset
from sim import config
from sim.gravity import GravityModel, joint_equilibrium
from sim.scene import build_scene
from sim.simulate import simulate_dataset
from sim.synthetic import PoseNoise, measured_poses
from sim.writer import write_simulated_dataset


def test_pipeline_with_joint_model(robot, placement, camera, board, plate, tmp_path):
    noise = config.noise_spec(config.load_group("noise", "default"))
    errors = config.error_model(config.load_group("errors", "nongeometric"))
    sim = simulate_dataset(robot, placement, camera, board, plate, noise, errors, 0, 60,
                           render=False)
    ids = np.arange(60)
    write_simulated_dataset(tmp_path / "ds", sim, robot=robot, placement=placement,
                            validation_pose_ids=ids[40:].tolist())
    T_meas = measured_poses(sim.T_cam_board, PoseNoise(), np.random.default_rng(5))
    write_measurements(tmp_path / "ds" / "measurements.csv", Measurements(ids, T_meas))
    ds = read_dataset(tmp_path / "ds", require_measurements=True)
    res = run_pipeline(PipelineInputs(ds, IdentifyOptions(joint_model="compliance_ratio"),
                                      truth=truth_from_dataset(ds)), tmp_path / "out")

    # the floor, recomputed: the true table at the equilibrium of the commanded joints
    true_scene = build_scene(sim.true_dh, robot, camera, board, plate)
    eq = joint_equilibrium(GravityModel(true_scene.model), sim.q_commanded_rad[40:],
                           sim.truth.joint_compliance_rad_per_Nm, sim.truth.transmission_ratio)
    floor = pose_figures(forward_kinematics(sim.true_dh, eq.q_link_rad), T_meas[40:])
    got = res.metrics["validation_against_truth"]["true_model_vs_measurements"]
    np.testing.assert_allclose(got["relative_position_mm"], floor.relative_position_mm,
                               rtol=1e-9)
    # a geometric truth at the commanded joints would be another, larger figure
    rigid = pose_figures(forward_kinematics(sim.true_dh, sim.q_commanded_rad[40:]), T_meas[40:])
    assert rigid.relative_position_mm > 2 * floor.relative_position_mm

    ratio = res.validation.validation_after.relative_position_mm / floor.relative_position_mm
    assert ratio < 1.5
    dh = yaml.safe_load((tmp_path / "out" / "calibrated" / "dh.yaml").read_text())
    assert dh["joint_model_unidentified"] == ["1.compliance"]
    assert set(dh["joint_model"]) == {f"{k}.{n}" for k in range(1, 8)
                                      for n in ("ratio", "compliance")}
    injected = sim.truth.joint_parameters()
    assert abs(dh["joint_model"]["2.compliance"] - injected["2.compliance"]) < 3e-5
    cal = yaml.safe_load((tmp_path / "out" / "calibration.yaml").read_text())
    p = cal["parameters"]["4.ratio"]
    assert p["identified"] and abs(p["error"] - injected["4.ratio"]) <= 3 * p["std"]
    assert "1.compliance" in cal["unidentified"]
    md = (tmp_path / "out" / "report.md").read_text()
    assert "| 2.compliance | µrad/(N·m) |" in md and "fig_joint_parameters.png" in md
