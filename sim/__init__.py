"""MuJoCo testbed of rmc: the WAM and its chessboard built from a DH table, rendered from the
metrology camera, with injected kinematic errors and measurement noise.

Uses `rmc`; `rmc` never imports `sim`. Importing `sim` selects MuJoCo's EGL backend unless
``MUJOCO_GL`` is already set.
"""

from .lens import LensResampler, lens_resampler
from .noise import NoiseSpec, actual_joints, corrupt_image, light_scales
from .occlusion import OcclusionSpec, hidden_corners, hidden_points
from .poses import (
    ViewLimits,
    above_floor,
    occluded,
    random_configurations,
    sample_visible_configurations,
)
from .render import BoardRenderer
from .scene import (
    BoardTexture,
    PlateSpec,
    RenderSpec,
    Scene,
    asset_files,
    base_pose_in_camera,
    board_pose_in_camera,
    board_texture,
    build_eye_in_hand_scene,
    build_scene,
    build_scene_for,
    camera_origin_world,
    scene_mjcf,
    set_joints,
    wam_mjcf,
    write_asset_folder,
)
from .simulate import SimulatedDataset, contact_sheet, simulate_dataset
from .truth import (
    BoardPlacement,
    CameraPlacement,
    RandomErrors,
    TableErrors,
    TrueRobot,
    nominal_of,
    setup_of,
    true_robot,
)

__all__ = [
    "NoiseSpec", "actual_joints", "corrupt_image", "light_scales",
    "ViewLimits", "above_floor", "occluded", "random_configurations",
    "sample_visible_configurations", "BoardRenderer",
    "LensResampler", "lens_resampler", "OcclusionSpec", "hidden_corners", "hidden_points",
    "BoardTexture", "PlateSpec", "RenderSpec", "Scene", "asset_files", "base_pose_in_camera",
    "board_pose_in_camera", "board_texture", "build_scene", "build_eye_in_hand_scene",
    "build_scene_for", "camera_origin_world", "scene_mjcf", "set_joints",
    "wam_mjcf", "write_asset_folder",
    "SimulatedDataset", "contact_sheet", "simulate_dataset",
    "CameraPlacement", "BoardPlacement", "RandomErrors", "TableErrors", "TrueRobot",
    "true_robot", "nominal_of", "setup_of",
]
