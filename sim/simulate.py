"""Everything a simulated dataset holds, from typed configuration values and a seed.

Seeded streams (`numpy.random.SeedSequence` spawn keys): ``(0,)`` draws the truth (camera
placement and parameter errors); every view has its own three streams, ``(1, k, j)`` for
calibration view ``k`` and ``(2, k, j)`` for validation (held-out) view ``k``, with ``j`` = 0
its random joint configuration (candidates until one gives a usable view), 1 its joint
repeatability, 2 its light scale and image noise and 3 its glare (`glare_spots`, drawn only
with ``glare_share > 0``). So the true robot of a seed does not
change with the number of poses or the noise settings, the poses not with the noise, the
held-out views not with the number of calibration poses, and the first N calibration views
(poses, joint noise and images) of a larger count are those of count N: curves of an error
against the pose count are nested. Views with shaped occlusion (`OcclusionSpec.shaped`) are
drawn as a set, one stream per role (``(1,)``, ``(2,)``): not nested.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from rmc.camera import CameraIntrinsics
from rmc.dh import N_JOINTS, DHTable, forward_kinematics
from rmc.robot import RobotSpec
from rmc.setup import camera_view
from rmc.targets import Target

from .glare import GlareSpot, draw_glare
from .gravity import GravityModel, joint_equilibrium, joint_torques_at_rest
from .noise import NoiseSpec, actual_joints, corrupt_image, light_scales
from .occlusion import OcclusionSpec, hidden_corners
from .poses import ViewLimits, sample_visible_configurations
from .render import BoardRenderer
from .scene import PlateSpec, RenderSpec, board_texture, build_scene_for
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
    n_validation : int
        The last ``n_validation`` views are held-out ones (their own streams, `view_keys`).
    plate : PlateSpec or None
        The board's plate the views show (what `sim.stream` renders them with).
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
    n_validation: int = 0
    plate: PlateSpec | None = None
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
                     render_spec: RenderSpec | None = None,
                     n_validation: int = 0) -> SimulatedDataset:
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
    n_validation : int
        The last ``n_validation`` of the ``n_poses`` views are held-out ones, drawn from
        their own streams (see the module docstring): the same for every ``n_poses``.

    Returns
    -------
    dataset : SimulatedDataset
    """
    rng_truth = np.random.default_rng(np.random.SeedSequence(seed).spawn(1)[0])
    occ = occlusion if isinstance(occlusion, OcclusionSpec) else OcclusionSpec(occlusion)
    render_spec = render_spec or RenderSpec()
    truth = true_robot(robot, placement, errors, rng_truth)
    setup = setup_of(placement)
    scene = build_scene_for(setup, truth.true, robot, camera, board, plate, render_spec)
    given = np.zeros((0, N_JOINTS)) if q_commanded_rad is None else \
        np.array(q_commanded_rad, dtype=float).reshape(-1, N_JOINTS)
    n_views = max(int(n_poses), len(given))
    n_validation = min(int(n_validation), n_views)
    limits = view_limits or ViewLimits()
    keys = view_keys(n_views, n_validation)
    random_keys = keys[len(given):]
    q_cmd = given
    if occ.shaped and random_keys:
        parts = []
        for role in (1, 2):
            n = sum(k[0] == role for k in random_keys)
            if n:
                rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(role,)))
                parts.append(_shaped_occlusion(scene, robot, n, rng, limits, occ))
        q_cmd = np.concatenate([given, *parts])
    elif random_keys:
        q_cmd = np.concatenate([given] + [
            sample_visible_configurations(scene, robot.joint_limits_rad, robot.link_radius_m,
                                          1, view_rng(seed, key, POSE), limits,
                                          occlusion=occ.mode, batch=POSE_BATCH)
            for key in random_keys])
    q_noisy = np.array([actual_joints(q[None], noise, view_rng(seed, key, JOINTS))[0]
                        for q, key in zip(q_cmd, keys)]).reshape(-1, N_JOINTS)
    q_act, tau_true, tau_nominal = joint_torques_at_rest(
        scene, build_scene_for(setup, truth.nominal, robot, camera, board, plate), truth,
        q_cmd, q_noisy)
    images = None
    if render:
        streams = image_streams(seed, len(q_act), noise, n_validation)
        if progress:
            from tqdm import tqdm
            streams = tqdm(streams, total=len(q_act), desc="render", unit="view")
        spots = glare_spots(seed, len(q_act), render_spec, board, plate, n_validation)
        with BoardRenderer(scene, grayscale=grayscale) as renderer:
            images = tuple(corrupt_image(renderer.render(q, light, spot), noise, rng)
                           for q, (light, rng), spot in zip(q_act, streams, spots))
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
        T_cam_board_commanded=_commanded_truth(truth, scene, q_cmd),
        n_validation=n_validation, plate=plate, setup=setup)


#: The streams of a view (the last element of its spawn key).
POSE, JOINTS, IMAGE, GLARE = 0, 1, 2, 3

#: Candidate configurations a view draws at a time (about 4% of random ones are usable).
POSE_BATCH = 64


def view_keys(n_views: int, n_validation: int = 0) -> list[tuple[int, int]]:
    """(role, index) of each view: ``(1, k)`` for the k-th calibration view, ``(2, k)`` for
    the k-th of the last ``n_validation`` views (held out)."""
    n_cal = n_views - n_validation
    return [(1, k) for k in range(n_cal)] + [(2, k) for k in range(n_validation)]


def view_rng(seed: int, key: tuple[int, int], stream: int) -> np.random.Generator:
    """A view's own generator: `POSE`, `JOINTS` or `IMAGE` of the view ``key`` (`view_keys`)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(*key, stream)))


def image_streams(seed: int, n_views: int, noise: NoiseSpec, n_validation: int = 0
                  ) -> Iterator[tuple[float, np.random.Generator]]:
    """The light scale and the image-noise generator of each view, in view order.

    Each view's `IMAGE` stream draws its light scale, then (in `corrupt_image`) its
    grey-level noise; so views can be rendered in any order or process (`sim.stream`).

    Parameters
    ----------
    seed : int
    n_views : int
    noise : NoiseSpec
    n_validation : int
        The last ``n_validation`` views are held-out ones (`view_keys`).

    Yields
    ------
    light_scale : float
    rng : numpy.random.Generator
        For `corrupt_image` of that view.
    """
    for key in view_keys(n_views, n_validation):
        rng = view_rng(seed, key, IMAGE)
        yield float(light_scales(1, noise, rng)[0]), rng


def glare_spots(seed: int, n_views: int, render: RenderSpec, board: Target, plate: PlateSpec,
                n_validation: int = 0) -> list[GlareSpot | None]:
    """Each view's highlight (`sim.glare.draw_glare`, from its own `GLARE` stream, so the
    image noise is the same with glare or without), in view order; all None when
    ``render.glare_share`` is 0 (nothing drawn)."""
    if render.glare_share == 0:
        return [None] * n_views
    tex = board_texture(plate.printed(board), plate)
    return [draw_glare(render.glare_share, render.glare_radius_m, tex.origin_m,
                       tex.origin_m + tex.size_m, view_rng(seed, key, GLARE))
            for key in view_keys(n_views, n_validation)]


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
    ``max_hidden_corners`` corners (at the commanded angles) and the rest none; in random order.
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
                # clear views come first in the draws: mix them, so that the held-out poses
                # (the last ones) hide corners in the same share
                return np.array(kept)[rng.permutation(n)]
    raise RuntimeError(f"only {got['occluded']} of {want['occluded']} views hiding 1 to "
                       f"{limit} corners and {got['clear']} of {want['clear']} clear ones in "
                       f"{max_rounds} rounds: relax poses.max_hidden_corners or "
                       "poses.occluded_share")


def thumbnail(image: np.ndarray, thumb_width_px: int = 320) -> np.ndarray:
    """A view shrunk to ``thumb_width_px`` wide (area averaging), aspect kept, uint8."""
    h0, w0 = image.shape[:2]
    tw = int(thumb_width_px)
    return cv2.resize(image, (tw, max(1, round(h0 * tw / w0))), interpolation=cv2.INTER_AREA)


def sheet_layout(n_views: int, max_full_size: int = 64) -> tuple[int, int]:
    """(columns, thumbnail width px) of a contact sheet of ``n_views``: 4 columns of 320 px
    up to ``max_full_size`` views, then more and smaller thumbnails, so that the sheet keeps
    the area of ``max_full_size`` thumbnails (a 1000-view preview stays a few MB)."""
    if n_views <= max_full_size:
        return 4, 320
    columns = int(np.ceil(4 * np.sqrt(n_views / max_full_size)))
    return columns, max(32, int(4 * 320 / columns))


class ContactSheet:
    """Thumbnails of ``n`` views in a grid, filled in any order (a dataset's preview.png).

    Parameters
    ----------
    n : int
        Number of views.
    image_shape : tuple
        (H, W) or (H, W, 3) of the full-size views.
    columns, thumb_width_px, gap_px : int
        Grid columns, thumbnail width and the dark gap between thumbnails, px.

    Attributes
    ----------
    image : array of uint8, shape (rows*(h+gap)+gap, columns*(w+gap)+gap[, 3])
    """

    def __init__(self, n: int, image_shape: tuple, columns: int = 4,
                 thumb_width_px: int = 320, gap_px: int = 4) -> None:
        if n < 1:
            raise ValueError("contact_sheet needs at least one image")
        h0, w0 = image_shape[:2]
        self.thumb_width_px = int(thumb_width_px)
        self._th = max(1, round(h0 * self.thumb_width_px / w0))
        self._cols = min(int(columns), n)
        self._gap = gap_px
        rows = -(-n // self._cols)
        self.image = np.full((rows * (self._th + gap_px) + gap_px,
                              self._cols * (self.thumb_width_px + gap_px) + gap_px)
                             + tuple(image_shape[2:]), 32, dtype=np.uint8)

    def add(self, k: int, thumb: np.ndarray) -> None:
        """Place view ``k``'s `thumbnail`."""
        r, c = divmod(int(k), self._cols)
        y = self._gap + r * (self._th + self._gap)
        x = self._gap + c * (self.thumb_width_px + self._gap)
        self.image[y:y + self._th, x:x + self.thumb_width_px] = thumb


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
    sheet = ContactSheet(len(images), images[0].shape, columns, thumb_width_px, gap_px)
    for k, img in enumerate(images):
        sheet.add(k, thumbnail(img, thumb_width_px))
    return sheet.image
