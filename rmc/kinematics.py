"""The model side of every residual: the board pose and its motion per parameter.

For a parameter set ``x`` (`rmc.parameters`) and the reported joint angles ``q`` (and, for
joint models that need them, the joint torques ``tau``), the board pose in the camera frame is

    T_cam_board(q; x) = L_b . L_1(q_eff,1) ... L_7(q_eff,7) . L_n,
    q_eff = q + rho * q - c * tau                (the ``joint`` block; q_eff = q without it)

and its first-order motion per unit of each parameter is a *twist* in the camera frame:
``dp`` (velocity of the board origin, m per unit) and ``dphi`` (angular velocity, rad per
unit), so that ``T(x + dx) ~ exp([sum_k dphi_k dx_k]) T(x)`` with the origin moved by
``sum_k dp_k dx_k``. For DH row k with frame ``F_k`` before it (z-axis ``z_k``, origin ``o_k``)
and ``F_{k+1}`` after it (x-axis ``x_k``, origin ``o_{k+1}``), and the board origin ``p``:

    theta_k:  dphi = z_k,  dp = z_k x (p - o_k)
    d_k:      dphi = 0,    dp = z_k
    a_k:      dphi = 0,    dp = x_k
    alpha_k:  dphi = x_k,  dp = x_k x (p - o_{k+1})

A joint term moves joint k like its ``theta`` does, scaled by ``d q_eff,k / d x``: ``q_k`` for
``K.ratio`` and ``-tau_k`` for ``K.compliance`` (tau the torque holding the arm, so that a
compliance c > 0 lets the link sag the way gravity pulls). Residual kinds (`rmc.residuals`)
map these twists to their rows; nothing else in the package differentiates the chain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dh import ALPHA, N_JOINTS, N_PARAMS, N_ROWS, THETA, A, D, chain_frames
from .joint_model import effective_angles, ratio_and_compliance
from .parameters import Parameters, as_parameters

#: Rows of the DH table that are joints (1..7), as indices into rows b,1..7,n.
JOINT_ROWS = np.arange(1, 1 + N_JOINTS)


@dataclass(frozen=True)
class JointInputs:
    """What the joint-angle model reads per pose.

    Attributes
    ----------
    q_rad : array, shape (n_poses, 7)
        Reported joint angles.
    tau_Nm : array, shape (n_poses, 7), optional
        Joint torques at rest (gravity), needed by a ``compliance`` term.
    """

    q_rad: np.ndarray
    tau_Nm: np.ndarray | None = None


def _joint_terms(params: Parameters, joints: JointInputs) -> tuple[np.ndarray, list]:
    """Effective joint angles and, per joint-block parameter, (joint index, per-pose scale).

    ``q_eff = q + rho * q - c * tau`` (`rmc.joint_model`): ``d q_eff,k / d rho_k = q_k``,
    ``d q_eff,k / d c_k = -tau_k``.
    """
    q = np.asarray(joints.q_rad, dtype=float)
    if not params.has("joint"):
        return q, []
    names = params.blocks[[b.name for b in params.blocks].index("joint")].names
    model = "compliance_ratio" if any(n.endswith(".ratio") for n in names) else "compliance"
    ratio, compliance = ratio_and_compliance(model, params.block("joint"))
    if joints.tau_Nm is None:
        raise ValueError("a joint compliance model needs the joint torques (poses.csv "
                         "columns tau1..tau7)")
    tau = np.asarray(joints.tau_Nm, dtype=float)
    q_eff = effective_angles(q, tau, ratio, compliance)
    cols = [(int(n.split(".")[0]) - 1, q[:, int(n.split(".")[0]) - 1] if n.endswith(".ratio")
             else -tau[:, int(n.split(".")[0]) - 1]) for n in names]
    return q_eff, cols


def board_pose(params, q_rad: np.ndarray, tau_Nm: np.ndarray | None = None) -> np.ndarray:
    """Board pose in the camera frame at every pose.

    Parameters
    ----------
    params : Parameters or DHTable
    q_rad : array, shape (n_poses, 7)
    tau_Nm : array, shape (n_poses, 7), optional

    Returns
    -------
    T_cam_board : array, shape (n_poses, 4, 4)
    """
    params = as_parameters(params)
    q_eff, _ = _joint_terms(params, JointInputs(q_rad, tau_Nm))
    return chain_frames(params.dh, q_eff)[:, N_ROWS]


def dh_twists(F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Camera-frame motion of the board per unit change of each DH parameter.

    Parameters
    ----------
    F : array, shape (n_poses, 10, 4, 4)
        `rmc.dh.chain_frames` output.

    Returns
    -------
    dp : array, shape (n_poses, 36, 3)
        Velocity of the board origin, m per unit parameter.
    dphi : array, shape (n_poses, 36, 3)
        Angular velocity, rad per unit parameter.
    """
    n = F.shape[0]
    p_end = F[:, N_ROWS, :3, 3][:, None, :]
    z, o = F[:, :N_ROWS, :3, 2], F[:, :N_ROWS, :3, 3]       # before each row (theta, d act)
    x, o1 = F[:, 1:, :3, 0], F[:, 1:, :3, 3]                # after each row (a, alpha act)
    dp = np.zeros((n, N_ROWS, 4, 3))
    dphi = np.zeros((n, N_ROWS, 4, 3))
    dphi[:, :, THETA] = z
    dp[:, :, THETA] = _cross(z, p_end - o)
    dp[:, :, D] = z
    dp[:, :, A] = x
    dphi[:, :, ALPHA] = x
    dp[:, :, ALPHA] = _cross(x, p_end - o1)
    return dp.reshape(n, N_PARAMS, 3), dphi.reshape(n, N_PARAMS, 3)


def _cross(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``u x v`` over the last axis (3): `np.cross`'s products, without its axis handling."""
    return np.stack([u[..., 1] * v[..., 2] - u[..., 2] * v[..., 1],
                     u[..., 2] * v[..., 0] - u[..., 0] * v[..., 2],
                     u[..., 0] * v[..., 1] - u[..., 1] * v[..., 0]], axis=-1)


@dataclass(frozen=True)
class BoardMotion:
    """The board pose and its twists per parameter, at every pose.

    Attributes
    ----------
    T_cam_board : array, shape (n_poses, 4, 4)
    dp : array, shape (n_poses, n_params, 3)
        Board-origin velocity per unit parameter, camera frame, m.
    dphi : array, shape (n_poses, n_params, 3)
        Angular velocity per unit parameter, camera frame, rad.
    """

    T_cam_board: np.ndarray
    dp: np.ndarray
    dphi: np.ndarray


def board_motion(params, q_rad: np.ndarray, tau_Nm: np.ndarray | None = None) -> BoardMotion:
    """Board pose and twists for every parameter of ``params`` (`rmc.parameters`).

    Parameters
    ----------
    params : Parameters or DHTable
        Blocks ``dh`` and optionally ``joint``; other blocks (camera intrinsics) do not move
        the board and get zero twists.
    q_rad : array, shape (n_poses, 7)
    tau_Nm : array, shape (n_poses, 7), optional

    Returns
    -------
    BoardMotion
    """
    params = as_parameters(params)
    q_eff, joint_cols = _joint_terms(params, JointInputs(q_rad, tau_Nm))
    F = chain_frames(params.dh, q_eff)
    dp_dh, dphi_dh = dh_twists(F)
    if params.size == N_PARAMS:                # the DH block alone: its twists as they are
        return BoardMotion(F[:, N_ROWS], dp_dh, dphi_dh)
    n = F.shape[0]
    dp = np.zeros((n, params.size, 3))
    dphi = np.zeros((n, params.size, 3))
    dp[:, :N_PARAMS], dphi[:, :N_PARAMS] = dp_dh, dphi_dh
    if joint_cols:
        s = params.slice("joint")
        theta_cols = JOINT_ROWS * 4 + THETA
        for col, (joint, scale) in zip(range(s.start, s.stop), joint_cols):
            dp[:, col] = dp_dh[:, theta_cols[joint]] * scale[:, None]
            dphi[:, col] = dphi_dh[:, theta_cols[joint]] * scale[:, None]
    return BoardMotion(F[:, N_ROWS], dp, dphi)


def board_twists(params, q_rad: np.ndarray, tau_Nm: np.ndarray | None = None) -> np.ndarray:
    """``[dp ; dphi]`` of the board per unit of each parameter, in the camera frame.

    Returns
    -------
    A : array, shape (n_poses, 6, n_params)
        Board-origin velocity (m) and angular velocity (rad) per unit parameter.
    """
    m = board_motion(params, q_rad, tau_Nm)
    return np.swapaxes(np.concatenate([m.dp, m.dphi], axis=2), 1, 2)


__all__ = ["JointInputs", "BoardMotion", "board_pose", "board_motion", "board_twists",
           "dh_twists", "JOINT_ROWS"]
