"""Link inertials, gravity torques and the compliant joints' equilibrium, each against a second
computation: MuJoCo's potential energy, a stepped simulation with joint springs, rmc's chain."""

from __future__ import annotations

import copy

import numpy as np
import pytest

from rmc.dh import N_JOINTS, chain_frames
from rmc.exceptions import ConfigError
from sim import _mujoco as mj
from sim import config
from sim.gravity import GravityModel, joint_equilibrium
from sim.scene import build_scene
from sim.simulate import simulate_dataset
from sim.truth import JointErrors, WithJointErrors, true_robot

mujoco = mj.mujoco


@pytest.fixture(scope="module")
def truth(robot, placement):
    errors = config.error_model(config.load_group("errors", "nongeometric"))
    return true_robot(robot, placement, errors, np.random.default_rng(3))


@pytest.fixture(scope="module")
def true_scene(truth, robot, camera, board, plate):
    return build_scene(truth.true, robot, camera, board, plate)


def _poses(robot, n, seed, margin=0.3):
    lo, hi = robot.joint_limits_rad.T
    return np.random.default_rng(seed).uniform(lo + margin, hi - margin, (n, N_JOINTS))


def test_link_inertials_sit_in_the_dh_link_frames(truth, true_scene, robot):
    """MuJoCo's compiled centres of mass and inertias, in its world, equal the config's values
    carried by rmc's own DH frames (frame k = after row k) of the true table."""
    model, data = true_scene.model, mujoco.MjData(true_scene.model)
    q = _poses(robot, 1, 0)[0]
    data.qpos[true_scene.qpos_adr] = q
    mujoco.mj_forward(model, data)
    F = true_scene.T_world_cam @ chain_frames(truth.true, q[None])[0]  # (10, 4, 4) world
    for k in range(1, N_JOINTS + 1):
        b = mj.object_id(model, "body", f"link{k}")
        R, p = F[k + 1, :3, :3], F[k + 1, :3, 3]
        assert model.body_mass[b] == robot.link_mass_kg[k - 1]
        np.testing.assert_allclose(data.xipos[b], p + R @ robot.link_com_m[k - 1], atol=1e-9)
        R_i = data.ximat[b].reshape(3, 3)
        I_world = R_i @ np.diag(model.body_inertia[b]) @ R_i.T
        np.testing.assert_allclose(I_world, R @ robot.link_inertia_kgm2[k - 1] @ R.T,
                                   atol=1e-10)


def test_gravity_torques_are_the_gradient_of_the_potential_energy(true_scene, robot):
    """g = dU/dq (the torque that holds the arm; gravity exerts -g): central differences of
    MuJoCo's mj_energyPos."""
    gravity = GravityModel(true_scene.model)
    model = copy.deepcopy(true_scene.model)
    model.opt.enableflags |= mujoco.mjtEnableBit.mjENBL_ENERGY
    data = mujoco.MjData(model)

    def energy(q):
        data.qpos[true_scene.qpos_adr] = q
        mujoco.mj_fwdPosition(model, data)
        mujoco.mj_energyPos(model, data)
        return data.energy[0]

    q = _poses(robot, 4, 1)
    h = 1e-6
    tau = gravity.torques(q)
    for qi, gi in zip(q, tau):
        grad = [(energy(qi + h * e) - energy(qi - h * e)) / (2 * h) for e in np.eye(7)]
        np.testing.assert_allclose(gi, grad, rtol=0, atol=2e-6)
    assert np.abs(tau[:, 1]).max() > 5.0  # the shoulder carries the arm


def _rest_with_springs(scene, theta, c, steps=400_000):
    """Step MuJoCo with joint springs of stiffness 1/c about theta, critically damped, until
    the arm is at rest; returns the rest angles."""
    model = copy.deepcopy(scene.model)
    data = mujoco.MjData(model)
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    model.opt.integrator = mujoco.mjtIntegrator.mjINT_IMPLICIT
    model.opt.timestep = 1e-3
    g = GravityModel(model)
    data.qpos[g.qpos_adr] = theta
    mujoco.mj_forward(model, data)
    M = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, M)
    k = 1.0 / c
    for j in range(1, N_JOINTS + 1):
        jid = mj.object_id(model, "joint", f"j{j}")
        model.jnt_stiffness[jid] = k[j - 1]
        model.qpos_spring[model.jnt_qposadr[jid]] = theta[j - 1]
        dof = model.jnt_dofadr[jid]
        model.dof_damping[dof] = 2.0 * np.sqrt(k[j - 1] * M[dof, dof])
    for _ in range(steps // 1000):
        mujoco.mj_step(model, data, nstep=1000)
        if np.abs(data.qvel).max() < 1e-12:
            break
    assert mj.warning_counts(data) == {}
    return np.array(data.qpos[g.qpos_adr])


def test_equilibrium_is_where_a_sprung_arm_comes_to_rest(true_scene, robot):
    c = np.full(N_JOINTS, 4e-4)  # stiffer than the WAM by 4x: the equilibrium is far from theta
    theta = _poses(robot, 3, 2)
    eq = joint_equilibrium(GravityModel(true_scene.model), theta, c, np.zeros(N_JOINTS))
    assert eq.residual_rad < 1e-12 and eq.iterations > 2
    one_step = theta - c * GravityModel(true_scene.model).torques(theta)
    assert np.abs(one_step - eq.q_link_rad).max() > 1e-5  # the iteration matters
    for th, q in zip(theta, eq.q_link_rad):
        np.testing.assert_allclose(_rest_with_springs(true_scene, th, c), q, rtol=0, atol=1e-8)


def test_no_joint_errors_leave_the_commanded_angles_exactly(true_scene, robot):
    q = _poses(robot, 5, 4, margin=0.0)
    g = GravityModel(true_scene.model)
    eq = joint_equilibrium(g, q, np.zeros(7), np.zeros(7))
    assert np.array_equal(eq.q_link_rad, q) and eq.iterations == 0
    np.testing.assert_array_equal(eq.tau_Nm, g.torques(q))
    rho = np.linspace(-2e-3, 2e-3, 7)
    assert np.array_equal(joint_equilibrium(g, q, np.zeros(7), rho).q_link_rad, q + rho * q)


def test_the_solver_refuses_a_compliance_that_folds_the_arm(true_scene, robot):
    with pytest.raises(RuntimeError, match="too large"):
        joint_equilibrium(GravityModel(true_scene.model), _poses(robot, 2, 5), np.full(7, 0.5),
                          np.zeros(7))


def test_nongeometric_preset_keeps_the_random_dh_errors(robot, placement, truth):
    random = true_robot(robot, placement,
                        config.error_model(config.load_group("errors", "random")),
                        np.random.default_rng(3))
    assert np.array_equal(random.true.values, truth.true.values)
    assert not random.has_joint_errors and truth.has_joint_errors
    assert np.all(truth.joint_compliance_rad_per_Nm > 0)
    assert np.all(truth.transmission_ratio != 0)


def test_joint_error_config(robot):
    base = config.load_group("errors", "random")
    m = config.error_model({**base, "joint_compliance_rad_per_Nm": [1e-4] * 7})
    assert isinstance(m, WithJointErrors)
    c, rho = m.joint.draw(np.random.default_rng(0))
    assert np.array_equal(c, np.full(7, 1e-4)) and np.array_equal(rho, np.zeros(7))
    assert config.error_model(base) == config.error_model(
        config.load_group("errors", "random"))
    with pytest.raises(ConfigError, match=r"^errors\.joint_compliance_rad_per_Nm: "):
        config.error_model({**base, "joint_compliance_rad_per_Nm": -1e-4})
    with pytest.raises(ConfigError, match=r"^errors\.transmission_ratio: "):
        config.error_model({**base, "transmission_ratio": [1e-3] * 6})
    with pytest.raises(ValueError, match="> -1"):
        JointErrors(0.0, [-1.0] + [0.0] * 6)


def test_simulated_dataset_rests_at_the_equilibrium(robot, placement, camera, board, plate):
    errors = config.error_model(config.load_group("errors", "nongeometric"))
    noise = config.noise_spec(config.load_group("noise", "default"))
    ds = simulate_dataset(robot, placement, camera, board, plate, noise, errors, seed=0,
                          n_poses=4, render=False)
    truth = ds.truth
    scene = build_scene(ds.true_dh, robot, camera, board, plate)
    nominal = build_scene(ds.nominal_dh, robot, camera, board, plate)
    q_link, c, rho = ds.q_actual_rad, truth.joint_compliance_rad_per_Nm, truth.transmission_ratio
    tau = GravityModel(scene.model).torques(q_link)
    np.testing.assert_array_equal(ds.tau_true_Nm, tau)
    # q_link + c g(q_link) = (1 + rho) q_motor, and q_motor is within the repeatability noise
    q_motor = (q_link + c * tau) / (1 + rho)
    assert np.abs(q_motor - ds.q_commanded_rad).max() < 10 * noise.joint_sigma_rad
    assert np.abs(q_link - ds.q_commanded_rad).max() > 1e-3  # the joint errors show
    np.testing.assert_array_equal(ds.tau_nominal_Nm,
                                  GravityModel(nominal.model).torques(ds.q_commanded_rad))
