"""Which of the board's corners the scene hides from the camera, per corner and per view.

A board-frame point ``X`` is hidden in a view when the ray from the camera's optical centre
to it (`mujoco.mj_multiRay`, the board's own body excluded, geom groups `RAY_GEOM_GROUPS`)
hits something more than ``tolerance_m`` before reaching it. With ``poses.occlusion: keep``
the simulator renders such views and records the hidden corners in truth.yaml, so tests can
pick the views where the arm covers part of the board.
"""

from __future__ import annotations

import numpy as np

from . import _mujoco as mj
from .scene import RAY_GEOM_GROUPS, Scene, set_joints

OCCLUSION_MODES = ("reject", "keep")


def hidden_points(scene: Scene, data, q_rad: np.ndarray, points_board: np.ndarray,
                  tolerance_m: float = 1e-4) -> np.ndarray:
    """Whether anything but the board hides each point from the camera, in one view.

    Parameters
    ----------
    scene : Scene
    data : mujoco.MjData
        Scratch data of ``scene.model`` (its state is overwritten).
    q_rad : array, shape (7,)
    points_board : array, shape (n_points, 3)
        Board-frame points, m.
    tolerance_m : float
        A hit closer to the point than this does not count.

    Returns
    -------
    hidden : array of bool, shape (n_points,)
    """
    set_joints(scene, data, q_rad)
    P = np.asarray(points_board, dtype=float).reshape(-1, 3)
    R_wb = data.xmat[scene.board_body_id].reshape(3, 3)
    p_world = P @ R_wb.T + data.xpos[scene.board_body_id]
    origin = scene.T_world_cam[:3, 3].copy()
    ray = p_world - origin
    length = np.linalg.norm(ray, axis=1)
    unit = np.ascontiguousarray((ray / length[:, None]).ravel())
    n = len(P)
    dist = np.empty(n)
    geom = np.empty(n, dtype=np.int32)
    mj.mujoco.mj_multiRay(scene.model, data, origin, unit, RAY_GEOM_GROUPS, True,
                          scene.board_body_id, geom, dist, None, n, float(length.max() + 1.0))
    return (dist >= 0) & (dist < length - tolerance_m)


def hidden_corners(scene: Scene, q_rad: np.ndarray, tolerance_m: float = 1e-4) -> np.ndarray:
    """The target's hidden corners (by corner id) in each view.

    Parameters
    ----------
    scene : Scene
    q_rad : array, shape (n_views, 7)
        Actual joint angles of the rendered views.
    tolerance_m : float

    Returns
    -------
    hidden : array of bool, shape (n_views, n_corners)
        ``hidden[i, id]``: corner ``id`` (`Target.object_points` order) is hidden in view i.
    """
    q = np.atleast_2d(np.asarray(q_rad, dtype=float))
    X = scene.board.object_points()
    data = mj.mujoco.MjData(scene.model)
    out = np.zeros((len(q), len(X)), dtype=bool)
    for i, qi in enumerate(q):  # one batched ray cast per view
        out[i] = hidden_points(scene, data, qi, X, tolerance_m)
    return out


__all__ = ["OCCLUSION_MODES", "hidden_corners", "hidden_points"]
