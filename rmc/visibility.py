"""Whether a chessboard pose gives a usable view: pure geometry, no renderer.

A view is usable when every inner corner projects inside the image with a pixel margin and
the printed face (the board's -z side) is turned towards the camera: the angle between the
board's z-axis and the ray from the camera to the board's centre stays below a limit. Whether
the arm hides the board is a question for a scene (see ``sim.poses``). `ViewLimits` holds
these limits, the joint margin of the candidate draws and the floor clearance a scene checks,
for the planner and the simulator alike.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .camera import BoardSpec, CameraIntrinsics, project


@dataclass(frozen=True)
class ViewLimits:
    """What makes a view usable.

    Attributes
    ----------
    margin_px : float
        Minimum distance of the checkered area's outline (so of every inner corner) from the
        image border, px.
    max_angle_rad : float
        Largest angle between the board's z-axis and the ray from the camera to its centre.
    joint_margin_rad : float
        Candidates keep this far inside every joint limit, rad.
    floor_clearance_m : float
        Joint axes (plus their link radius) and plate corners stay this far above the floor,
        m; checked by a scene's occlusion test (``sim.poses.scene_occlusion``), not here.
    """

    margin_px: float = 20.0
    max_angle_rad: float = float(np.deg2rad(60.0))
    joint_margin_rad: float = 0.1
    floor_clearance_m: float = 0.05


def board_center(board: BoardSpec) -> np.ndarray:
    """Centre of the inner-corner grid in the board frame, m, shape (3,)."""
    return board.object_points().mean(axis=0)


def corners_in_image(uv_px: np.ndarray, camera: CameraIntrinsics, margin_px: float
                     ) -> np.ndarray:
    """Whether all projected corners of each view lie inside the image with a margin.

    Parameters
    ----------
    uv_px : array, shape (..., n_corners, 2)
        Projected corners (OpenCV pixel coordinates); NaN for points behind the camera.
    camera : CameraIntrinsics
    margin_px : float
        Minimum distance from a corner to the image border, px.

    Returns
    -------
    inside : array of bool, shape (...)
    """
    u, v = uv_px[..., 0], uv_px[..., 1]
    lo = margin_px - 0.5  # pixel centres run from 0 to W-1; the border is half a pixel out
    ok = ((u >= lo) & (u <= camera.width - 0.5 - margin_px)
          & (v >= lo) & (v <= camera.height - 0.5 - margin_px))
    return np.all(ok, axis=-1)  # NaN compares False


def facing_angle_rad(T_cam_board: np.ndarray, board: BoardSpec) -> np.ndarray:
    """Angle between the board's z-axis and the ray from the camera to the board's centre.

    0 when the printed face (the -z side) looks straight at the camera; above pi/2 the
    camera sees the back of the plate.

    Parameters
    ----------
    T_cam_board : array, shape (..., 4, 4)
    board : BoardSpec

    Returns
    -------
    angle_rad : array, shape (...)
    """
    T = np.asarray(T_cam_board, dtype=float)
    p_cam = np.einsum("...ij,j->...i", T[..., :3, :3], board_center(board)) + T[..., :3, 3]
    ray = p_cam / np.linalg.norm(p_cam, axis=-1, keepdims=True)
    cos = np.einsum("...i,...i->...", ray, T[..., :3, 2])
    return np.arccos(np.clip(cos, -1.0, 1.0))


def pattern_outline(board: BoardSpec) -> np.ndarray:
    """The four outer corners of the checkered area in the board frame, shape (4, 3), m.

    The squares extend one square beyond the inner corners; a detector needs all of them.
    """
    return board.pattern_outline()


def visible(T_cam_board: np.ndarray, camera: CameraIntrinsics, board: BoardSpec, *,
            margin_px: float = 20.0, max_angle_rad: float = np.deg2rad(60.0)) -> np.ndarray:
    """Views whose whole checkered area is in the image (with a margin) and whose face is
    turned towards the camera (occlusion not considered).

    Parameters
    ----------
    T_cam_board : array, shape (n_poses, 4, 4)
    camera : CameraIntrinsics
    board : BoardSpec
    margin_px : float
        Minimum distance of the pattern's outline (and so of every inner corner) from the
        image border, px.
    max_angle_rad : float
        Largest angle between the board's z-axis and the view ray, rad.

    Returns
    -------
    ok : array of bool, shape (n_poses,)
    """
    # the outline's corners suffice: a projected convex quadrilateral contains its interior
    uv = project(camera, T_cam_board, np.vstack([pattern_outline(board),
                                                 board.object_points()]))
    return (corners_in_image(uv, camera, margin_px)
            & (facing_angle_rad(T_cam_board, board) <= max_angle_rad))
