"""Which of the board's corners the scene hides from the camera, per corner and per view.

A board-frame point ``X`` is hidden in a view when the ray from the camera's optical centre
to it (`mujoco.mj_multiRay`, the board's own body excluded, geom groups `RAY_GEOM_GROUPS`)
hits something more than ``tolerance_m`` before reaching it. With ``poses.occlusion: keep``
the simulator renders such views and records the hidden corners in truth.yaml, so tests can
pick the views where the arm covers part of the board.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _mujoco as mj
from .scene import RAY_GEOM_GROUPS, Scene, camera_origin_world, set_joints

OCCLUSION_MODES = ("reject", "keep")


@dataclass(frozen=True)
class OcclusionSpec:
    """What the simulator does with random views where the scene hides part of the board
    (configs/poses: ``occlusion``, ``max_hidden_corners``, ``occluded_share``).

    Attributes
    ----------
    mode : {'reject', 'keep'}
        ``reject`` redraws a candidate when anything hides a square corner of the pattern;
        ``keep`` renders and measures it.
    max_hidden_corners : int, optional
        With ``keep``: candidates hiding more of the target's corners are redrawn.
    occluded_share : float, optional
        With ``keep``: this share of the random views (rounded) hides 1 to
        ``max_hidden_corners`` corners and the rest none; None keeps the share the random
        draws give (about a quarter to a third of facing views on the WAM).
    """

    mode: str = "reject"
    max_hidden_corners: int | None = None
    occluded_share: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in OCCLUSION_MODES:
            raise ValueError(f"poses.occlusion must be one of {', '.join(OCCLUSION_MODES)}, "
                             f"got {self.mode!r}")
        if self.max_hidden_corners is not None and int(self.max_hidden_corners) < 1:
            raise ValueError("poses.max_hidden_corners must be >= 1 or null")
        if self.occluded_share is not None and not 0 <= self.occluded_share <= 1:
            raise ValueError("poses.occluded_share must be in [0, 1] or null")

    @property
    def shaped(self) -> bool:
        """Whether kept views are selected by their hidden corners."""
        return self.mode == "keep" and (self.max_hidden_corners is not None
                                        or self.occluded_share is not None)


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
    origin = camera_origin_world(scene, data)  # fixed, or on the flange (eye-in-hand)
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


__all__ = ["OCCLUSION_MODES", "OcclusionSpec", "hidden_corners", "hidden_points"]
