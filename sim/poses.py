"""Random joint configurations whose chessboard view is usable in a MuJoCo scene.

The draw and the geometric test are the core's (`rmc.plan.candidates.sample_candidates`, the
sampler the planner uses too): uniform inside the joint limits less a margin, every inner
corner inside the image with a pixel margin, the printed face turned towards the camera. This
module adds what only a scene knows, as the sampler's ``occluded`` callable
(`scene_occlusion`):

* the arm and the board stay above the floor (frame origins and plate corners, batched);
  for a camera on the arm (eye-in-hand, `rmc.setup`) the camera instead of the fixed board
  (the sampler's visibility test sees the camera's view, the inverse of the chain);
* no part of the scene hides the pattern: rays from the camera to every corner of every square
  (`mujoco.mj_multiRay`) reach the board unobstructed.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from rmc.dh import chain_frames
from rmc.plan.candidates import random_configurations, sample_candidates
from rmc.visibility import ViewLimits

from . import _mujoco as mj
from .occlusion import hidden_points
from .scene import (
    Scene,
    pattern_square_corners,
)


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
    P = _pattern_points(scene) if points_board is None else np.asarray(points_board, float)
    return bool(np.any(hidden_points(scene, data, q_rad, P, tolerance_m)))


def scene_occlusion(scene: Scene, link_radius_m: np.ndarray, floor_clearance_m: float,
                    rays: bool = True) -> Callable[[np.ndarray], np.ndarray]:
    """The scene's test for the core sampler: below the floor (`above_floor`) or hidden
    (`occluded`; rays only for configurations above the floor).

    Parameters
    ----------
    scene : Scene
    link_radius_m : array, shape (7,)
    floor_clearance_m : float
    rays : bool
        False: the floor test alone (``poses.occlusion=keep``).

    Returns
    -------
    unusable : callable
        ``unusable(q_rad (k, 7)) -> bool array (k,)``, True where the view is unusable.
    """
    data = mj.mujoco.MjData(scene.model)

    def unusable(q_rad: np.ndarray) -> np.ndarray:
        bad = ~above_floor(scene, q_rad, link_radius_m, floor_clearance_m)
        for k in np.flatnonzero(~bad) if rays else ():
            bad[k] = occluded(scene, data, q_rad[k])
        return bad

    return unusable


def sample_visible_configurations(scene: Scene, joint_limits_rad: np.ndarray,
                                  link_radius_m: np.ndarray, n: int,
                                  rng: np.random.Generator, limits: ViewLimits | None = None,
                                  max_candidates: int = 200_000, occlusion: str = "reject",
                                  batch: int | None = None) -> np.ndarray:
    """Draw ``n`` joint configurations whose view of the board is usable in ``scene``.

    `rmc.plan.candidates.sample_candidates` on the scene's model, camera and board, in batches
    of ``max(256, 8 n)``, with `scene_occlusion` as its occlusion test.

    Parameters
    ----------
    scene : Scene
        The scene the views are rendered in (for a simulated dataset: the true robot's).
    joint_limits_rad : array, shape (7, 2)
    link_radius_m : array, shape (7,)
    n : int
    rng : numpy.random.Generator
    limits : ViewLimits, optional
        Default ``ViewLimits()``.
    max_candidates : int
        Give up (`rmc.plan.NoUsableViewsError`, also a RuntimeError) after drawing this many
        candidates.
    occlusion : {'reject', 'keep'}
        ``keep`` skips the ray test (views where the arm hides part of the board stay); the
        floor test stays.
    batch : int, optional
        Candidates drawn at a time; default ``max(256, 8 n)``. Only the speed depends on it:
        the candidates are the same sequence and are kept in the order drawn.

    Returns
    -------
    q_rad : array, shape (n, 7)
    """
    limits = limits or ViewLimits()
    return sample_candidates(scene.dh, joint_limits_rad, scene.camera, scene.board, n, rng,
                             limits, occluded=scene_occlusion(scene, link_radius_m,
                                                              limits.floor_clearance_m,
                                                              rays=occlusion != "keep"),
                             max_draws=max_candidates,
                             batch=int(batch or max(256, 8 * n)), setup=scene.setup)


__all__ = ["ViewLimits", "above_floor", "occluded", "random_configurations",
           "sample_visible_configurations", "scene_occlusion"]
