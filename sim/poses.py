"""Random joint configurations whose chessboard view is usable.

A candidate is drawn uniformly inside the joint limits (less a margin) and kept when, in the
scene it will be rendered in,

* every inner corner projects inside the image with a pixel margin and the printed face is
  turned towards the camera (`rmc.visibility.visible`, batched over candidates);
* the arm and the board stay above the floor (frame origins and plate corners, batched);
  for a camera on the arm (eye-in-hand, `rmc.setup`) the camera instead of the fixed board,
  and the visibility tests see the camera's view, the inverse of the chain;
* no part of the scene hides the pattern: rays from the camera to every corner of every square
  (`mujoco.mj_multiRay`) reach the board unobstructed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rmc.dh import chain_frames, forward_kinematics
from rmc.setup import camera_view
from rmc.visibility import visible

from . import _mujoco as mj
from .scene import (
    RAY_GEOM_GROUPS,
    Scene,
    camera_origin_world,
    pattern_square_corners,
    set_joints,
)


@dataclass(frozen=True)
class ViewLimits:
    """What makes a view usable.

    Attributes
    ----------
    margin_px : float
        Minimum distance of every inner corner from the image border, px.
    max_angle_rad : float
        Largest angle between the board's z-axis and the ray from the camera to its centre.
    joint_margin_rad : float
        Candidates keep this far inside every joint limit, rad.
    floor_clearance_m : float
        Joint axes (plus their link radius) and plate corners stay this far above the floor, m.
    """

    margin_px: float = 20.0
    max_angle_rad: float = float(np.deg2rad(60.0))
    joint_margin_rad: float = 0.1
    floor_clearance_m: float = 0.05


def random_configurations(joint_limits_rad: np.ndarray, n: int, rng: np.random.Generator,
                          margin_rad: float = 0.0) -> np.ndarray:
    """Joint angles drawn uniformly inside the limits less a margin.

    Parameters
    ----------
    joint_limits_rad : array, shape (7, 2)
    n : int
    rng : numpy.random.Generator
    margin_rad : float

    Returns
    -------
    q_rad : array, shape (n, 7)
    """
    lo, hi = np.asarray(joint_limits_rad, dtype=float).T
    lo, hi = lo + margin_rad, hi - margin_rad
    if np.any(lo >= hi):
        raise ValueError(f"joint margin {margin_rad} rad leaves an empty range")
    return rng.uniform(lo, hi, (n, len(lo)))


def _pattern_points(scene: Scene) -> np.ndarray:
    """Every square corner of the pattern (its outline included), board frame, (n, 3)."""
    return pattern_square_corners(scene.board)


def above_floor(scene: Scene, q_rad: np.ndarray, link_radius_m: np.ndarray,
                clearance_m: float) -> np.ndarray:
    """Whether every joint axis origin and the pattern's corners stay above the floor (for
    an eye-in-hand scene the camera's optical centre instead of the fixed pattern).

    Parameters
    ----------
    scene : Scene
    q_rad : array, shape (n, 7)
    link_radius_m : array, shape (7,)
        Radius of the link at each joint origin (frames 1..7).
    clearance_m : float

    Returns
    -------
    ok : array of bool, shape (n,)
    """
    F_cam = chain_frames(scene.dh, q_rad)                     # (n, 10, 4, 4), camera frame
    F_world = scene.T_world_ref @ F_cam
    z_joint = F_world[:, 2:9, 2, 3]                           # frames 1..7
    ok = np.all(z_joint - np.asarray(link_radius_m) >= clearance_m, axis=1)
    if scene.setup == "eye_in_hand":  # the chain ends at the camera; the board stands still
        return ok & (F_world[:, -1, 2, 3] >= clearance_m)
    P = _pattern_points(scene)
    z_pattern = np.einsum("nj,pj->np", F_world[:, -1, 2, :3], P) + F_world[:, -1, 2, 3, None]
    return ok & np.all(z_pattern >= clearance_m, axis=1)


def occluded(scene: Scene, data, q_rad: np.ndarray, points_board: np.ndarray | None = None,
             tolerance_m: float = 1e-4) -> bool:
    """Whether anything but the board hides one of its points from the camera.

    Parameters
    ----------
    scene : Scene
    data : mujoco.MjData
        Scratch data of ``scene.model`` (its state is overwritten).
    q_rad : array, shape (7,)
    points_board : array, shape (n_points, 3), optional
        Board-frame points to test; by default every square corner of the pattern.
    tolerance_m : float
        A hit closer to the point than this does not count.

    Returns
    -------
    hidden : bool
    """
    set_joints(scene, data, q_rad)
    P = _pattern_points(scene) if points_board is None else np.asarray(points_board, float)
    R_wb = data.xmat[scene.board_body_id].reshape(3, 3)
    p_world = P @ R_wb.T + data.xpos[scene.board_body_id]
    origin = camera_origin_world(scene, data)
    ray = p_world - origin
    length = np.linalg.norm(ray, axis=1)
    unit = np.ascontiguousarray((ray / length[:, None]).ravel())
    n = len(P)
    dist = np.empty(n)
    geom = np.empty(n, dtype=np.int32)
    mj.mujoco.mj_multiRay(scene.model, data, origin, unit, RAY_GEOM_GROUPS, True,
                          scene.board_body_id, geom, dist, None, n, float(length.max() + 1.0))
    return bool(np.any((dist >= 0) & (dist < length - tolerance_m)))


def sample_visible_configurations(scene: Scene, joint_limits_rad: np.ndarray,
                                  link_radius_m: np.ndarray, n: int,
                                  rng: np.random.Generator, limits: ViewLimits = ViewLimits(),
                                  max_candidates: int = 200_000, occlusion: str = "reject"
                                  ) -> np.ndarray:
    """Draw ``n`` joint configurations whose view of the board is usable in ``scene``.

    Parameters
    ----------
    scene : Scene
        The scene the views are rendered in (for a simulated dataset: the true robot's).
    joint_limits_rad : array, shape (7, 2)
    link_radius_m : array, shape (7,)
    n : int
    rng : numpy.random.Generator
    limits : ViewLimits
    max_candidates : int
        Give up (RuntimeError) after drawing this many candidates.
    occlusion : {'reject', 'keep'}
        ``keep`` skips the occlusion test (views where the arm hides part of the board stay).

    Returns
    -------
    q_rad : array, shape (n, 7)
    """
    data = mj.mujoco.MjData(scene.model)
    accepted: list[np.ndarray] = []
    drawn = 0
    batch = max(256, 8 * n)
    while len(accepted) < n:
        if drawn >= max_candidates:
            raise RuntimeError(f"only {len(accepted)} of {n} usable views in {drawn} random "
                               "configurations: relax the view limits or move the camera")
        q = random_configurations(joint_limits_rad, batch, rng, limits.joint_margin_rad)
        drawn += batch
        T_cam_board = camera_view(scene.setup, forward_kinematics(scene.dh, q))
        ok = visible(T_cam_board, scene.camera, scene.board, margin_px=limits.margin_px,
                     max_angle_rad=limits.max_angle_rad)
        ok &= above_floor(scene, q, link_radius_m, limits.floor_clearance_m)
        for qi in q[ok]:
            if occlusion == "keep" or not occluded(scene, data, qi):
                accepted.append(qi)
                if len(accepted) == n:
                    break
    return np.array(accepted)

