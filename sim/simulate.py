"""Everything a simulated dataset holds, from typed configuration values and a seed.

The seed feeds one `numpy.random.SeedSequence` whose four children drive, in this order, the
truth (camera placement and parameter errors), the joint configurations, the joint
repeatability and the images. So the true robot of a seed does not change with the number of
poses or the noise settings, and the poses do not change with the noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rmc.camera import CameraIntrinsics
from rmc.dh import N_JOINTS, DHTable, forward_kinematics
from rmc.robot import RobotSpec
from rmc.setup import camera_view
from rmc.targets import Target

from .gravity import GravityModel, joint_equilibrium, joint_torques_at_rest
from .noise import NoiseSpec, actual_joints
from .occlusion import OcclusionSpec, hidden_corners
from .poses import ViewLimits, sample_visible_configurations
from .render import BoardRenderer
from .scene import PlateSpec, RenderSpec, build_scene_for
from .truth import BoardPlacement, CameraPlacement, ErrorModel, TrueRobot, setup_of, true_robot


@dataclass(frozen=True)
class SimulatedDataset:
    """A simulated experiment, ready for the dataset writer.

    Attributes
    ----------
    nominal_dh, true_dh : DHTable
        The model the identifier starts from and the robot that was rendered.
    injected_errors : array, shape (36,)
        ``true_dh - nominal_dh`` (m, rad), camera placement error included.
    truth : TrueRobot
        The same, with the camera poses and the parameter-error share.
    camera : CameraIntrinsics
    board : Target
    noise : NoiseSpec
    seed : int
    q_commanded_rad : array, shape (n_poses, 7)
        What the controller was asked for and reports (poses.csv).
    q_actual_rad : array, shape (n_poses, 7)
        Where the links really were: commanded + repeatability noise, then the joint errors'
        static equilibrium under gravity (`sim.gravity`; equal when the truth has none).
    T_cam_board : array, shape (n_poses, 4, 4)
        True board poses in the camera frame, ``forward_kinematics(true_dh, q_actual_rad)``
        (its inverse for eye-in-hand).
    images : tuple of uint8 arrays, or None
        One view per pose (H, W) grey or (H, W, 3) RGB; None when not rendered.
    hidden_corners : array of bool, shape (n_poses, n_corners), or None
        Corners (by id) that the scene hides from the camera in each view (`sim.occlusion`),
        at the actual joint angles.
    occlusion : OcclusionSpec
        Whether random candidates with hidden corners were redrawn or kept.
    render : RenderSpec
    tau_true_Nm : array, shape (n_poses, 7), or None
        Joint torques holding the true robot at ``q_actual_rad`` (truth.yaml ``tau_g``).
    tau_nominal_Nm : array, shape (n_poses, 7), or None
        What the nominal dynamic model computes at the commanded pose (poses.csv tau1..tau7).
    T_cam_board_commanded : array, shape (n_poses, 4, 4)
        The true robot's board pose at the commanded joints without joint noise (at its
        gravity equilibrium when it has joint errors): what a calibrated model should predict.
    setup : {'eye_to_hand', 'eye_in_hand'}
        Of the placement (`sim.truth.setup_of`). Eye-in-hand: the tables are in the board
        frame and end at the camera; ``T_cam_board`` and ``T_cam_board_commanded`` stay the
        camera's view (the inverse of the chain), as measurements.csv (`rmc.setup`).
    """

    nominal_dh: DHTable
    true_dh: DHTable
    injected_errors: np.ndarray
    truth: TrueRobot
    camera: CameraIntrinsics
    board: Target
    noise: NoiseSpec
    seed: int
    q_commanded_rad: np.ndarray
    q_actual_rad: np.ndarray
    T_cam_board: np.ndarray
    images: tuple[np.ndarray, ...] | None
    hidden_corners: np.ndarray | None = None
    occlusion: OcclusionSpec = OcclusionSpec()
    render: RenderSpec = RenderSpec()
    tau_true_Nm: np.ndarray | None = None
    tau_nominal_Nm: np.ndarray | None = None
    T_cam_board_commanded: np.ndarray | None = None
    setup: str = "eye_to_hand"

    @property
    def n_poses(self) -> int:
        return int(self.q_commanded_rad.shape[0])


def simulate_dataset(robot: RobotSpec, placement: CameraPlacement | BoardPlacement,
                     camera: CameraIntrinsics,
                     board: Target, plate: PlateSpec, noise: NoiseSpec, errors: ErrorModel,
                     seed: int, n_poses: int, *, view_limits: ViewLimits | None = None,
                     render: bool = True, grayscale: bool = True, progress: bool = False,
                     q_commanded_rad: np.ndarray | None = None,
                     occlusion: str | OcclusionSpec = "reject",
                     render_spec: RenderSpec | None = None) -> SimulatedDataset:
    """Draw a true robot, usable poses and their views.

    Parameters
    ----------
    robot : RobotSpec
        For eye-in-hand its ``mount_row`` is the camera mount (flange to camera).
    placement : CameraPlacement or BoardPlacement
        The fixed camera (eye-to-hand), or the fixed board of a camera on the flange
        (eye-in-hand, `rmc.setup`).
    camera : CameraIntrinsics
        Of the MuJoCo camera (`CameraIntrinsics.from_fovy`).
    board : Target
    plate : PlateSpec
    noise : NoiseSpec
    errors : RandomErrors or TableErrors
    seed : int
    n_poses : int
    view_limits : ViewLimits, optional
        What makes a view usable (checked on the true robot at the commanded angles);
        default ``ViewLimits()``.
    render : bool
        Render the images (the slow part); False leaves ``images`` None.
    grayscale : bool
    progress : bool
        Show a progress bar while rendering.
    q_commanded_rad : array, shape (k, 7), optional
        Given poses (e.g. planned) to use first; random visible poses fill up to
        ``n_poses`` (all k are used when k > n_poses). Given views that turn out unusable are
        rejected by the measurement, not here.
    occlusion : {'reject', 'keep'} or OcclusionSpec
        ``poses.occlusion``: redraw random candidates where anything hides a square corner
        of the pattern (``reject``), or keep them (``keep``: their views are rendered and
        measured, and ``hidden_corners`` says which corners are hidden), optionally shaped
        (`OcclusionSpec`: at most so many hidden corners, in a given share of the views).
    render_spec : RenderSpec, optional
        Multisampling, supersampling of a distorted lens, lights; default ``RenderSpec()``.

    Returns
    -------
    dataset : SimulatedDataset
    """
    rng_truth, rng_poses, rng_joints, rng_images = (
        np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(4))
    occ = occlusion if isinstance(occlusion, OcclusionSpec) else OcclusionSpec(occlusion)
    render_spec = render_spec or RenderSpec()
    truth = true_robot(robot, placement, errors, rng_truth)
    setup = setup_of(placement)
    scene = build_scene_for(setup, truth.true, robot, camera, board, plate, render_spec)
    given = np.zeros((0, N_JOINTS)) if q_commanded_rad is None else \
        np.array(q_commanded_rad, dtype=float).reshape(-1, N_JOINTS)
    q_cmd = given
    if n_poses > len(given):
        limits = view_limits or ViewLimits()
        if occ.shaped:
            q_rand = _shaped_occlusion(scene, robot, n_poses - len(given), rng_poses, limits,
                                       occ)
        else:
            q_rand = sample_visible_configurations(scene, robot.joint_limits_rad,
                                                   robot.link_radius_m, n_poses - len(given),
                                                   rng_poses, limits, occlusion=occ.mode)
        q_cmd = np.concatenate([given, q_rand])
    q_act, tau_true, tau_nominal = joint_torques_at_rest(
        scene, build_scene_for(setup, truth.nominal, robot, camera, board, plate), truth,
        q_cmd, actual_joints(q_cmd, noise, rng_joints))
    images = None
    if render:
        with BoardRenderer(scene, grayscale=grayscale) as renderer:
            images = tuple(renderer.render_batch(q_act, noise, rng_images, progress=progress))
    hidden = hidden_corners(scene, q_act)
    hidden.setflags(write=False)
    for a in (q_cmd, q_act, tau_true, tau_nominal):
        a.setflags(write=False)
    T_cam_board = camera_view(setup, forward_kinematics(truth.true, q_act))
    T_cam_board.setflags(write=False)
    return SimulatedDataset(
        nominal_dh=truth.nominal, true_dh=truth.true, injected_errors=truth.injected_errors,
        truth=truth, camera=camera, board=board, noise=noise, seed=int(seed),
        q_commanded_rad=q_cmd, q_actual_rad=q_act, T_cam_board=T_cam_board, images=images,
        hidden_corners=hidden, occlusion=occ, render=render_spec,
        tau_true_Nm=tau_true, tau_nominal_Nm=tau_nominal,
        T_cam_board_commanded=_commanded_truth(truth, scene, q_cmd), setup=setup)


def _commanded_truth(truth, scene, q_cmd_rad: np.ndarray) -> np.ndarray:
    """The true board pose at the commanded joints without joint noise, shape (n, 4, 4): at
    the true robot's gravity equilibrium when it has joint errors (`sim.gravity`)."""
    q = q_cmd_rad
    if truth.has_joint_errors:
        q = joint_equilibrium(GravityModel(scene.model), q_cmd_rad,
                              truth.joint_compliance_rad_per_Nm,
                              truth.transmission_ratio).q_link_rad
    T = camera_view(scene.setup, forward_kinematics(truth.true, q))
    T.setflags(write=False)
    return T


def _shaped_occlusion(scene, robot: RobotSpec, n: int, rng: np.random.Generator,
                      limits: ViewLimits, occ: OcclusionSpec, max_rounds: int = 200
                      ) -> np.ndarray:
    """``n`` random usable views, ``round(occluded_share * n)`` of them hiding 1 to
    ``max_hidden_corners`` corners (at the commanded angles) and the rest none; in draw order.
    """
    limit = occ.max_hidden_corners if occ.max_hidden_corners is not None else np.inf
    n_occ = n if occ.occluded_share is None else int(round(occ.occluded_share * n))
    want = {"occluded": n_occ, "clear": n - n_occ}
    kept: list[np.ndarray] = []
    got = {"occluded": 0, "clear": 0}
    for _ in range(max_rounds):
        q = sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m,
                                          n, rng, limits, occlusion="keep")
        for qi, k in zip(q, hidden_corners(scene, q).sum(axis=1)):
            kind = "clear" if k == 0 else "occluded"
            # without a share any view within the limit will do
            if k > limit or (occ.occluded_share is not None and got[kind] >= want[kind]):
                continue
            got[kind] += 1
            kept.append(qi)
            if len(kept) == n:
                return np.array(kept)
    raise RuntimeError(f"only {got['occluded']} of {want['occluded']} views hiding 1 to "
                       f"{limit} corners and {got['clear']} of {want['clear']} clear ones in "
                       f"{max_rounds} rounds: relax poses.max_hidden_corners or "
                       "poses.occluded_share")


def contact_sheet(images: list[np.ndarray] | tuple[np.ndarray, ...], columns: int = 4,
                  thumb_width_px: int = 320, gap_px: int = 4) -> np.ndarray:
    """Thumbnails of views in a grid (for a dataset's preview.png).

    Parameters
    ----------
    images : sequence of uint8 arrays, all (H, W) or all (H, W, 3) of one size
    columns : int
    thumb_width_px : int
    gap_px : int
        Dark gap between thumbnails.

    Returns
    -------
    sheet : array of uint8, shape (rows*(h+gap)+gap, columns*(w+gap)+gap[, 3])
    """
    if len(images) == 0:
        raise ValueError("contact_sheet needs at least one image")
    h0, w0 = images[0].shape[:2]
    tw = int(thumb_width_px)
    th = max(1, round(h0 * tw / w0))
    cols = min(int(columns), len(images))
    rows = -(-len(images) // cols)
    extra = images[0].shape[2:]
    sheet = np.full((rows * (th + gap_px) + gap_px, cols * (tw + gap_px) + gap_px) + extra,
                    32, dtype=np.uint8)
    for k, img in enumerate(images):
        r, c = divmod(k, cols)
        y, x = gap_px + r * (th + gap_px), gap_px + c * (tw + gap_px)
        sheet[y:y + th, x:x + tw] = cv2.resize(img, (tw, th), interpolation=cv2.INTER_AREA)
    return sheet
