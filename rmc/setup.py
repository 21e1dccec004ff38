"""The two rigs rmc calibrates, and the one map between what a camera measures and what the
kinematic chain predicts (docs/method.md §1, §5.1).

``eye_to_hand`` (the paper's): the camera stands still and is the reference frame, the board
rides on the flange. The chain ``L_b L_1(q1) ... L_7(q7) L_n`` is the board pose in the camera
frame, which is what PnP measures.

``eye_in_hand``: the camera rides on the flange, the board stands still and is the reference
frame. The same nine rows are written in the board frame: row ``b`` from the board to the
base, rows 1..7 the arm, row ``n`` from the flange to the camera, so the chain is
``T_board_cam(q) = L_b L_1(q1) ... L_7(q7) L_n`` and a measurement enters as the inverse of
the PnP pose, ``T_board_cam = T_cam_board^-1``.

Naming. The core's pose errors, Jacobians and metrics compare "the end of the chain in the
reference frame" with its measurement; they keep the historical name ``T_cam_board``, which is
literal for eye-to-hand and means ``T_board_cam`` for eye-in-hand. Files keep the camera's own
view in both setups: measurements.csv and truth.yaml's ``T_cam_board`` are always the board
pose in the camera frame (what PnP gives), and `chain_pose` turns them into the chain's
convention at the one place a measurement enters (`rmc.dataset.Dataset.observations`).

Covariances. measurements.csv's 6x6 covariance is that of the camera's view's coordinates
``[t, r]`` (m, rotation vector). The inverse ``[t', r'] = [-R^T t, -r]``, with the rotation
perturbed as ``R(r + dr) = R(r) exp(Jr(r) dr)`` (right Jacobian of SO(3)), moves by

    dt' = -R^T dt + [t']x Jr(r) dr,        dr' = -dr,

so the chain's covariance is ``A C A^T`` with ``A = [[-R^T, [t']x Jr(r)], [0, -I]]``
(`chain_covariance`; exact to first order, like the covariance itself).
"""

from __future__ import annotations

import numpy as np

from .geometry import invert, skew, so3_log, so3_right_jacobian

SETUPS = ("eye_to_hand", "eye_in_hand")
DEFAULT_SETUP = "eye_to_hand"


def check_setup(setup: str) -> str:
    """The setup name, or ValueError naming the choices."""
    if setup not in SETUPS:
        raise ValueError(f"setup must be one of {', '.join(SETUPS)}, got {setup!r}")
    return setup


def chain_pose(setup: str, T_cam_board: np.ndarray) -> np.ndarray:
    """The measured end of the chain in the reference frame, from the camera's view.

    Parameters
    ----------
    setup : {'eye_to_hand', 'eye_in_hand'}
    T_cam_board : array, shape (..., 4, 4)
        Board poses in the camera frame (PnP's, measurements.csv's).

    Returns
    -------
    T_ref_end : array, shape (..., 4, 4)
        ``T_cam_board`` itself (the same object) for eye-to-hand; ``T_board_cam`` for
        eye-in-hand.
    """
    if check_setup(setup) == "eye_to_hand":
        return T_cam_board
    return invert(np.asarray(T_cam_board, dtype=float))


def camera_view(setup: str, T_ref_end: np.ndarray) -> np.ndarray:
    """The board pose in the camera frame that a chain pose implies (`chain_pose`'s inverse).

    Parameters
    ----------
    setup : {'eye_to_hand', 'eye_in_hand'}
    T_ref_end : array, shape (..., 4, 4)
        ``forward_kinematics`` of a table of that setup.

    Returns
    -------
    T_cam_board : array, shape (..., 4, 4)
        The same object for eye-to-hand.
    """
    # inversion is its own inverse: the two maps are one function, named for the direction
    return chain_pose(setup, T_ref_end)


def chain_covariance(setup: str, T_cam_board: np.ndarray, cov_t_r: np.ndarray) -> np.ndarray:
    """The measurements' covariances in the chain's convention (`chain_pose`'s poses).

    Parameters
    ----------
    setup : {'eye_to_hand', 'eye_in_hand'}
    T_cam_board : array, shape (n, 4, 4)
        The measured camera views (measurements.csv).
    cov_t_r : array, shape (n, 6, 6)
        Covariance of ``[tx, ty, tz (m), rx, ry, rz (rad)]`` of each view (measurements.csv).

    Returns
    -------
    cov : array, shape (n, 6, 6)
        ``cov_t_r`` itself for eye-to-hand; for eye-in-hand the covariance of the inverse's
        ``[t', r']`` (module docstring), m^2, m rad, rad^2.
    """
    if check_setup(setup) == "eye_to_hand":
        return cov_t_r
    T = np.asarray(T_cam_board, dtype=float)
    R_t = np.swapaxes(T[:, :3, :3], 1, 2)
    t_inv = -np.einsum("nij,nj->ni", R_t, T[:, :3, 3])
    A = np.zeros((T.shape[0], 6, 6))
    A[:, :3, :3] = -R_t
    A[:, :3, 3:] = skew(t_inv) @ so3_right_jacobian(so3_log(T[:, :3, :3]))
    A[:, 3:, 3:] = -np.eye(3)
    C = A @ np.asarray(cov_t_r, dtype=float) @ np.swapaxes(A, 1, 2)
    return 0.5 * (C + np.swapaxes(C, 1, 2))


__all__ = ["SETUPS", "DEFAULT_SETUP", "check_setup", "chain_pose", "camera_view",
           "chain_covariance"]
