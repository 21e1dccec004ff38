"""The joint model identifies the injected joint errors (issue 9), on image-free measurements.

The truth is built here independently of the identifier's model: the simulator's true robot
(`sim.truth.true_robot`, errors=nongeometric), MuJoCo's gravity torques and the compliant
joints' fixed point (`sim.gravity.joint_equilibrium`), rmc's chain at the link angles, and
Gaussian pose noise of the rendered measurement's size (`sim.synthetic`). The identifier sees
what a controller reports: commanded angles and the nominal model's torques at them.
For speed the truth's gravity is the nominal arm's (one compiled scene; the inertials are
the same, the geometry differs by millimetres) and the poses are uniform in the joint limits
(the core needs no visibility); rmc-calibrate's rendered figures are in docs/nongeometric.md.
"""

from __future__ import annotations

import numpy as np
import pytest

from rmc.dh import N_JOINTS, forward_kinematics
from rmc.identify import IdentifyOptions, identify
from rmc.metrics import error_figures
from sim import config
from sim.gravity import GravityModel, joint_equilibrium
from sim.noise import actual_joints
from sim.synthetic import PoseNoise, measured_poses
from sim.truth import true_robot

N_CAL, N_VAL = 40, 20


@pytest.fixture(scope="module")
def gravity(nominal_scene):
    return GravityModel(nominal_scene.model)


def _case(seed, robot, placement, gravity, errors_name="nongeometric", n=N_CAL + N_VAL):
    """Commanded q, nominal torques, measured poses and the truth of one seed."""
    rng = np.random.default_rng(seed)
    truth = true_robot(robot, placement,
                       config.error_model(config.load_group("errors", errors_name)), rng)
    lo, hi = robot.joint_limits_rad.T
    q_cmd = rng.uniform(lo, hi, (n, N_JOINTS))
    noise = config.noise_spec(config.load_group("noise", "default"))
    eq = joint_equilibrium(gravity, actual_joints(q_cmd, noise, rng),
                           truth.joint_compliance_rad_per_Nm, truth.transmission_ratio)
    T_meas = measured_poses(forward_kinematics(truth.true, eq.q_link_rad), PoseNoise(), rng)
    return truth, q_cmd, gravity.torques(q_cmd), T_meas


def _identify(truth, q, tau, T, joint_model, mode="relative"):
    return identify(truth.nominal, q[:N_CAL], T[:N_CAL],
                    IdentifyOptions(mode=mode, joint_model=joint_model), None, tau[:N_CAL])


def test_joint_errors_within_three_sigma_over_seeds(robot, placement, gravity):
    """Identified K.ratio and K.compliance lie within 3 sigma of the injected ones in >= 95%
    of the cases over 12 seeds; 1.compliance (joint 1 is vertical: tau1 = 0) is removed by
    the rank rule every time and not counted."""
    z, removed = [], set()
    for seed in range(12):
        truth, q, tau, T = _case(seed, robot, placement, gravity)
        assert np.all(tau[:, 0] == 0) and np.abs(tau[:, 1]).max() > 10
        ident = _identify(truth, q, tau, T, "compliance_ratio")
        injected = truth.joint_parameters()
        for k, name in enumerate(ident.names):
            if name not in injected:
                continue
            if not ident.identified[k]:
                removed.add(name)
                continue
            z.append((ident.error[k] - injected[name]) / ident.std[k])
    z = np.abs(np.array(z))
    assert removed == {"1.compliance"}
    assert z.size == 12 * 13
    assert np.mean(z <= 3) >= 0.95, np.sort(z)[-10:]
    # and the sigmas are not inflated to get there: the normalised errors have about unit RMS
    assert 0.6 < np.sqrt(np.mean(z ** 2)) < 1.6


@pytest.mark.parametrize("mode", ["relative", "absolute"])
def test_extended_model_without_joint_errors_matches_the_geometric_one(robot, placement,
                                                                       gravity, mode):
    """With no joint errors injected, compliance_ratio's held-out error against the
    measurements is within 5% of the geometric model's (mean over 8 seeds), and its
    identified ratios and compliances are near zero."""
    rms = {"geometric": [], "compliance_ratio": []}
    for seed in range(8):
        truth, q, tau, T = _case(seed, robot, placement, gravity, errors_name="random")
        assert not truth.has_joint_errors
        for jm in rms:
            ident = _identify(truth, q, tau, T, jm, mode)
            f = error_figures(ident.calibrated_parameters, q[N_CAL:], T[N_CAL:],
                              "consecutive", tau[N_CAL:])
            rms[jm].append(f.relative_position_mm if mode == "relative"
                           else f.absolute_position_mm)
            if jm != "geometric":
                ok = ident.identified[36:]
                assert np.all(np.abs(ident.error[36:][ok]) <= 4 * ident.std[36:][ok])
    ratio = np.mean(rms["compliance_ratio"]) / np.mean(rms["geometric"])
    assert 0.95 <= ratio <= 1.05, (ratio, rms)


def test_sigma_after_the_significance_test_is_honest_over_seeds():
    """Transmission-ratio errors of 5e-4, no compliance, the default rig's visible poses
    (`sim.simulate.simulate_dataset` without images, 40 + 20): at joint_model_p = 0.01 the test
    fixes ratios the poses see at 1-2.6 sigma, which bias the DH parameters by what a
    covariance conditioned on them leaves out. With the sigma of the same fit with those terms
    free, the DH errors' normalised RMS over 40 seeds is within 0.8-1.25 (conditioned, as
    before: 1.39, docs/nongeometric.md)."""
    from rmc.metrics import effective_truth
    from sim.simulate import simulate_dataset
    from sim.synthetic import calibrate_without_images
    from sim.truth import JointErrors, WithJointErrors

    robot = config.robot_spec(config.load_group("robot", "wam"))
    cam, board = config.load_group("camera", "default"), config.load_group("board", "default")
    rig = (robot, config.camera_placement(cam), config.camera_intrinsics(cam),
           config.board_spec(board), config.plate_spec(board),
           config.noise_spec(config.load_group("noise", "default")))
    errors = WithJointErrors(config.error_model(config.load_group("errors", "random")),
                             JointErrors(0.0, 5e-4))
    z, fixed = [], 0
    for seed in range(40):
        sim = simulate_dataset(*rig, errors, seed, N_CAL + N_VAL, render=False)
        rng = np.random.default_rng(np.random.SeedSequence(seed).spawn(5)[4])
        T = measured_poses(sim.T_cam_board, PoseNoise(), rng)
        ident = calibrate_without_images(
            sim, T, N_CAL, IdentifyOptions(joint_model="compliance_ratio", joint_model_p=0.01,
                                           seed=seed), robot.joint_limits_rad).identification
        ok = np.asarray(ident.identified)[:36]
        eff = effective_truth(sim.injected_errors, ok)
        z.append((np.asarray(ident.error)[:36] - eff)[ok] / np.asarray(ident.std)[:36][ok])
        fixed += len(ident.joint_terms_fixed)
    z = np.concatenate(z)
    rms = float(np.sqrt(np.mean(z**2)))
    print(f"DH normalised RMS {rms:.3f}, {np.mean(np.abs(z) < 3):.3f} within 3 sigma, "
          f"{fixed} terms fixed")
    assert fixed > 40 * 6  # most of the 13 terms are fixed in every seed
    assert 0.8 <= rms <= 1.25 and np.mean(np.abs(z) < 3) >= 0.97
