"""A MuJoCo scene built from any DH table: the arm, the chessboard plate, the camera, a floor.

The body chain reproduces the DH chain of docs/method.md §1 exactly. Body ``link{k}`` (k = 1..7)
carries joint ``j{k}``, a hinge about its own z-axis, and sits at

    F_{k-1} · Rz(theta_k + q_k)

(``F_{k-1}`` the frame before row k), so its pose relative to ``link{k-1}`` at zero joint angle
is ``Tz(d_{k-1}) Tx(a_{k-1}) Rx(alpha_{k-1}) Rz(theta_k)``. Body ``board`` is the row-n frame,
i.e. the target's object-point frame (`rmc.targets`): for a chessboard the origin is at the
first inner corner, for a ChArUco board at the outer corner of its squares (OpenCV's frame);
x along the columns, y along the rows; the printed face lies in its z = 0 plane and faces -z
(towards the camera). The plate is laid out in that frame, so it follows the target, and the
mount post runs from the flange to wherever the flange axis meets the plate's back.

MuJoCo's world frame is the robot's base plate implied by the table (z up, floor at z = 0); the
camera frame of the table (the rmc world frame) is body ``camera``, whose MuJoCo camera
``metrology`` looks along the camera frame's +z (``R_cv = R_mj · diag(1, -1, -1)``).

Eye-in-hand (`rmc.setup`): the table's reference frame is the fixed board and its chain ends at
the camera. Body ``board`` is then a fixed body of the world at the table's reference frame
(``base_pose_in_camera`` is the base plate in the board frame), on a stand, and body
``camera`` (with the MuJoCo camera ``metrology``) rides on ``link7`` at row ``n``, the camera
mount; `build_eye_in_hand_scene` compiles it. The default scene does not change.

Numbers come from the DH table, the `rmc.robot.RobotSpec` (base plate height of joint 1, link
radii, joint limits), the camera intrinsics and the board; the few purely decorative sizes
(housings, floor, tripod) are fractions of those and are named in `_STYLE`.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from PIL import Image

from rmc.camera import CameraIntrinsics
from rmc.dh import ALPHA, N_JOINTS, N_ROWS, THETA, A, D, DHTable, dh_link
from rmc.geometry import invert
from rmc.robot import RobotSpec
from rmc.setup import check_setup
from rmc.targets import CharucoSpec, Target

from . import _mujoco as mj
from .glare import glare_assets, glare_geoms

CAMERA_NAME = "metrology"
BOARD_BODY = "board"
BOARD_TEXTURE_FILE = "board.png"
#: Rotation from the OpenCV camera frame (z forward, y down) to MuJoCo's (-z forward, y up):
#: a half turn about x, as a quaternion (w, x, y, z).
_QUAT_CV_TO_MJ = (0.0, 1.0, 0.0, 0.0)
_TINY_M = 1e-6
#: Geom groups: 0 floor, 1 camera and tripod, 2 arm and board (visual), 4 sites.
#: Occlusion rays see groups 0 and 2 (the camera's own housing is behind it anyway).
RAY_GEOM_GROUPS = np.array([1, 0, 1, 0, 0, 0], dtype=np.uint8)


@dataclass(frozen=True)
class _Style:
    """Decorative proportions (not kinematics): fractions of a link radius and such."""

    housing_radius: float = 1.2      # x link radius
    housing_half_length: float = 1.0  # x link radius
    base_radius: float = 1.6          # x link-1 radius
    base_height: float = 1.2          # x link-1 radius
    flange_radius: float = 1.3        # x link-7 radius
    flange_half_length: float = 0.15  # x link-7 radius
    mount_radius: float = 0.6         # x link-7 radius
    floor_half_size_m: float = 4.0
    camera_half_size_m: tuple[float, float, float] = (0.05, 0.04, 0.06)
    wrist_camera_half_size_m: tuple[float, float, float] = (0.03, 0.025, 0.025)
    mast_radius_m: float = 0.015
    link_rgba: str = "0.82 0.82 0.85 1"
    joint_rgba: str = "0.18 0.18 0.2 1"


_STYLE = _Style()


@dataclass(frozen=True)
class PlateSpec:
    """The physical plate the chessboard is printed on.

    Attributes
    ----------
    margin_m : float
        White border around the squares, m (rounded by `board_texture` to a multiple of
        1/8 square).
    thickness_m : float
        Plate thickness, m; the plate lies on the +z side of the board plane.
    texels_per_square : int
        Texture resolution: texels along the side of one square (a multiple of 8).
    print_scale : float
        The printed pattern's size over the one the target states (``square_m``, and a
        ChArUco board's ``marker_m``): a printer that scaled the page. The board frame stays
        where the target puts it (its origin is a pattern point, which the scaling keeps); the
        dataset keeps the stated size, so a measurement that trusts it is off by this factor.
    """

    margin_m: float
    thickness_m: float
    texels_per_square: int = 64
    print_scale: float = 1.0

    def __post_init__(self) -> None:
        if not (self.margin_m >= 0 and self.thickness_m > 0 and self.texels_per_square >= 8
                and self.texels_per_square % 8 == 0):
            raise ValueError("plate margin_m >= 0, thickness_m > 0 and texels_per_square a "
                             "positive multiple of 8 are required")
        if not 0.5 <= self.print_scale <= 2.0:
            raise ValueError(f"plate print_scale must be in [0.5, 2], got {self.print_scale}")

    def printed(self, board: Target) -> Target:
        """The target as this plate carries it: its lengths times ``print_scale`` (the
        target itself when 1)."""
        if self.print_scale == 1.0:
            return board
        s = self.print_scale
        if isinstance(board, CharucoSpec):
            return replace(board, square_m=board.square_m * s, marker_m=board.marker_m * s)
        return replace(board, square_m=board.square_m * s)


@dataclass(frozen=True)
class RenderSpec:
    """How views are rendered (configs/camera: ``msaa``, ``supersample``, ``light_*``).

    Attributes
    ----------
    msaa_samples : int
        Multisampling of the offscreen buffer (anti-aliased edges); 0 for none.
    supersample : int
        A camera with distortion is rendered this many times finer, then resampled
        (`sim.lens`); a camera without is rendered at its own size.
    light_dir_base : tuple of 3 floats, optional
        Direction the key light shines in, base frame; None: from above the camera towards
        the base.
    light_scale : float
        Intensity of every light relative to the scene's (the per-view jitter multiplies it).
    glare_share : float
        Share of the views with a saturating highlight on the board (`sim.glare`), drawn per
        view from its seeded stream; 0 (the default) builds no veil at all.
    glare_radius_m : (float, float)
        Range of the highlight's radius on the board, m.
    """

    msaa_samples: int = 8
    supersample: int = 2
    light_dir_base: tuple[float, float, float] | None = None
    light_scale: float = 1.0
    glare_share: float = 0.0
    glare_radius_m: tuple[float, float] = (0.03, 0.08)

    def __post_init__(self) -> None:
        if int(self.msaa_samples) < 0 or int(self.supersample) < 1:
            raise ValueError("render msaa_samples >= 0 and supersample >= 1 are required")
        if not self.light_scale > 0:
            raise ValueError("render light_scale must be positive")
        if not 0.0 <= self.glare_share <= 1.0:
            raise ValueError("render glare_share must be in [0, 1]")
        r = tuple(float(x) for x in self.glare_radius_m)
        if len(r) != 2 or not 0 < r[0] <= r[1]:
            raise ValueError("render glare_radius_m must be [min, max] with 0 < min <= max")
        object.__setattr__(self, "glare_radius_m", r)
        if self.light_dir_base is not None:
            d = np.asarray(self.light_dir_base, dtype=float)
            if d.shape != (3,) or not np.linalg.norm(d) > 0:
                raise ValueError("render light_dir_base must be a non-zero 3-vector or None")
            object.__setattr__(self, "light_dir_base", tuple(float(x) for x in d))


@dataclass(frozen=True)
class BoardTexture:
    """The printed chessboard as an image, and the plate it covers exactly.

    Attributes
    ----------
    image : array of uint8, shape (height_texels, width_texels)
        Grey levels in the board's own orientation: column index along the board x, row index
        along the board y (row 0 at the smallest y).
    size_m : array, shape (2,)
        Plate extent along the board x and y, m.
    origin_m : array, shape (2,)
        Board-frame (x, y) of the plate's corner at the smallest x and y, m.
    margin_m : float
        The white border actually printed (a whole number of texels), m.
    """

    image: np.ndarray
    size_m: np.ndarray
    origin_m: np.ndarray
    margin_m: float

    @property
    def center_m(self) -> np.ndarray:
        """Board-frame (x, y) of the plate's centre, m, shape (2,)."""
        return self.origin_m + self.size_m / 2.0


def _pattern_image(board: Target, n: int) -> np.ndarray:
    """The target's squares (no margin), ``n`` texels per square, board x along the columns
    and board y along the rows (row 0 at the pattern's smallest y)."""
    if isinstance(board, CharucoSpec):
        # OpenCV draws its board as its own frame sees it: x along the columns, y along the
        # rows, the board's (0, 0) at the image's first texel; marginSize=0 puts the square
        # edges on multiples of n texels.
        X, Y = board.squares
        image = board.cv_board().generateImage((X * n, Y * n), marginSize=0, borderBits=1)
        return np.ascontiguousarray(image, dtype=np.uint8).reshape(Y * n, X * n)
    sq_x, sq_y = board.cols + 1, board.rows + 1
    j, i = np.divmod(np.arange(sq_y * sq_x), sq_x)
    black = (i + j) % 2 == (0 if board.origin_square == "black" else 1)
    squares = np.where(black, 0, 255).astype(np.uint8).reshape(sq_y, sq_x)
    return np.kron(squares, np.ones((n, n), dtype=np.uint8))


def board_texture(board: Target, plate: PlateSpec) -> BoardTexture:
    """Render the target's pattern, square edges on texel boundaries.

    A chessboard has ``(cols + 1) x (rows + 1)`` squares; square (i, j) spans board x in
    ``[(i - 1) s, i s]`` and y in ``[(j - 1) s, j s]``. Square (0, 0), diagonally outside the
    first inner corner, has the colour ``origin_square`` names (``auto`` renders white): with
    white, square (i, j) is black when ``i + j`` is odd. A ChArUco board is OpenCV's own image
    of it (`cv2.aruco.CharucoBoard.generateImage`), its squares spanning ``[0, X s] x
    [0, Y s]`` of OpenCV's board frame.
    """
    n = int(plate.texels_per_square)
    # Whole multiples of n/8 texels keep the square edges on texel boundaries in the first
    # three mipmap levels (and their sizes exact halves), so minified views stay unbiased.
    quantum = max(n // 8, 1)
    margin_tex = quantum * int(round(plate.margin_m / board.square_m * n / quantum))
    image = np.pad(_pattern_image(board, n), margin_tex, constant_values=255)
    texel_m = board.square_m / n
    margin_m = margin_tex * texel_m
    size_m = np.array([image.shape[1], image.shape[0]]) * texel_m
    lo = board.pattern_outline()[0, :2]  # the squares' corner at the smallest x and y
    origin_m = np.array([lo[0] - margin_m, lo[1] - margin_m])
    return BoardTexture(image, size_m, origin_m, margin_m)


def pattern_square_corners(board: Target) -> np.ndarray:
    """Every square corner of the target's pattern (its outline included), board frame.

    Returns
    -------
    X_board : array, shape (n_points, 3)
        Row by row over the grid of square corners, m.
    """
    s = board.square_m
    outline = board.pattern_outline()
    (i0, j0), (i1, j1) = (np.rint(outline[[0, 2], :2] / s).astype(int))
    c, r = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
    return np.stack([c.ravel() * s, r.ravel() * s, np.zeros(c.size)], axis=1)


def texture_png(texture: BoardTexture) -> bytes:
    """The PNG that MuJoCo maps onto the plate's -z face with the board's orientation.

    MuJoCo 4.0 maps a 2D texture's first PNG row to the face's largest local y (checked by
    ``tests/sim/test_render.py`` against OpenCV detections), so the rows are flipped here.
    """
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(texture.image[::-1])).save(buf, format="PNG")
    return buf.getvalue()


def base_pose_in_camera(dh: DHTable, robot: RobotSpec) -> np.ndarray:
    """Pose of the base plate that a table implies, in the camera frame.

    The base plate lies on the joint-1 axis (the z-axis of frame 0), turned and shifted along it
    by what row 1's theta and d add to the manual's own row 1:
    ``T_cam_base = L_b · Rz(theta_1 - theta0_1) · Tz(d_1 - d0_1)``. For
    ``nominal_table(robot, T)`` this returns T.

    Returns
    -------
    T_cam_base : array, shape (4, 4)
    """
    v = dh.values
    shift = v[1] - robot.joint_rows[0]
    return dh_link(v[0, THETA], v[0, D], v[0, A], v[0, ALPHA]) @ dh_link(
        shift[THETA], shift[D], 0.0, 0.0)


def _f(x: float) -> str:
    x = float(x)
    return "0" if abs(x) < 1e-15 else repr(x)  # round-off dust reads as noise in the XML


def _vec(v) -> str:
    return " ".join(_f(x) for x in np.asarray(v, dtype=float).ravel())


def _pose_attrs(T: np.ndarray) -> str:
    return f'pos="{_vec(T[:3, 3])}" quat="{_vec(mj.mat_to_quat(T[:3, :3]))}"'


def _segment(name: str, p0, p1, radius: float, material: str, kind: str = "capsule") -> str:
    return (f'<geom name="{name}" class="visual" type="{kind}" size="{_f(radius)}" '
            f'fromto="{_vec(p0)} {_vec(p1)}" material="{material}"/>')


def _link_geoms(k: int, dh: DHTable, robot: RobotSpec) -> list[str]:
    """Geoms of body link{k} in its own frame (origin on joint k's axis, z along it)."""
    r = float(robot.link_radius_m[k - 1])
    d, a = dh.values[k, D], dh.values[k, A]
    geoms = []
    z0 = 0.0
    if k == 1:  # joint 1's motor sits in the base; the link starts at the base plate
        z0 = d - robot.joint_rows[0, D]
    else:
        h = _STYLE.housing_half_length * r
        geoms.append(f'<geom name="housing{k}" class="visual" type="cylinder" '
                     f'size="{_f(_STYLE.housing_radius * r)} {_f(h)}" material="joint"/>')
    # The last link ends flat at the flange plane z = d: nothing of it may reach the board.
    last = k == N_JOINTS
    if abs(d - z0) > _TINY_M:
        geoms.append(_segment(f"link{k}_d", (0, 0, z0), (0, 0, d), r, "link",
                              "cylinder" if last else "capsule"))
    if abs(a) > _TINY_M:
        z_a = d - r if last else d
        geoms.append(_segment(f"link{k}_a", (0, 0, z_a), (a, 0, z_a), r, "link"))
    return geoms


def _link_inertial(k: int, dh: DHTable, robot: RobotSpec) -> str | None:
    """The ``<inertial>`` of body link{k}: the robot's link-k values moved from DH frame k.

    DH frame k is ``Tz(d_k) Tx(a_k) Rx(alpha_k)`` in the body's frame, so the centre of mass
    is ``D_k c`` and the inertia ``R_k I R_k^T`` (about the centre of mass, body axes). None
    when the robot has no inertials (then the geoms' density gives the mass).
    """
    if not robot.has_inertials:
        return None
    D_k = dh_link(0.0, dh.values[k, D], dh.values[k, A], dh.values[k, ALPHA])
    com = D_k[:3, :3] @ robot.link_com_m[k - 1] + D_k[:3, 3]
    I = D_k[:3, :3] @ robot.link_inertia_kgm2[k - 1] @ D_k[:3, :3].T
    full = (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2])
    # rounded far below the published digits (1e-8 m, 1e-8 kg m^2), so no round-off dust
    return (f'<inertial pos="{_vec(np.round(com, 12))}" '
            f'mass="{_f(robot.link_mass_kg[k - 1])}" fullinertia="{_vec(np.round(full, 14))}"/>')


def _board_geoms(board: Target, plate: PlateSpec, texture: BoardTexture,
                 T_board_flange: np.ndarray | None, r7: float, glare: bool = False
                 ) -> list[str]:
    """Geoms of the board body (frame = board frame): the plate, the glare veil
    (`sim.glare`, when ``glare``) and its mount to the flange (none when ``T_board_flange``
    is None: a fixed board)."""
    t = plate.thickness_m
    cx, cy = texture.center_m
    hx, hy = texture.size_m / 2.0
    geoms = [f'<geom name="plate" class="visual" type="box" pos="{_vec((cx, cy, t / 2))}" '
             f'size="{_vec((hx, hy, t / 2))}" material="board"/>']
    if glare:
        geoms += glare_geoms()
    if T_board_flange is None:
        return geoms
    # A post from the flange face to the back of the plate, along the flange axis.
    p_flange = T_board_flange[:3, 3]
    z_flange = T_board_flange[:3, 2]
    back = p_flange + z_flange * ((t - p_flange[2]) / z_flange[2]) if abs(z_flange[2]) > 0.1 \
        else None
    if back is not None:
        lo, hi = texture.origin_m, texture.origin_m + texture.size_m
        if np.any(back[:2] < lo) or np.any(back[:2] > hi):
            raise ValueError(f"the board mount (row n) meets the plate's plane at board "
                             f"({back[0]:.3f}, {back[1]:.3f}) m, outside the plate "
                             f"[{lo[0]:.3f}, {hi[0]:.3f}] x [{lo[1]:.3f}, {hi[1]:.3f}] m")
    if back is not None and np.linalg.norm(back - p_flange) > _TINY_M:
        geoms.append(f'<geom name="mount" class="visual" type="cylinder" '
                     f'size="{_f(_STYLE.mount_radius * r7)}" fromto="{_vec(p_flange)} '
                     f'{_vec(back)}" material="joint"/>')
    return geoms


def wam_mjcf(dh: DHTable, robot: RobotSpec, board: Target, plate: PlateSpec,
             texture_file: str = BOARD_TEXTURE_FILE, camera: CameraIntrinsics | None = None,
             render: RenderSpec = RenderSpec()) -> str:
    """The arm with its chessboard as an MJCF document (MuJoCo world = base plate).

    Parameters
    ----------
    dh : DHTable
        Camera-frame table (nominal or true); it alone fixes the kinematic chain.
    robot : RobotSpec
        Joint limits, link radii and the manual's d1 (where the base plate is).
    board, plate : Target, PlateSpec
    texture_file : str
        File name of the board texture (see `texture_png`).
    camera : CameraIntrinsics, optional
        Given: an eye-in-hand arm (`rmc.setup`; ``dh`` in the board frame), whose flange
        carries this camera at row ``n`` instead of the board (the scene places the board).
    render : RenderSpec
        With ``camera``: how it renders (`render_camera`). ``glare_share > 0``: the board
        carries the glare veil (`sim.glare`).

    Returns
    -------
    xml : str
    """
    v = dh.values
    T_base_cam = invert(base_pose_in_camera(dh, robot))
    texture = board_texture(board, plate)
    lines = [
        f'<mujoco model="{robot.name}">',
        '  <compiler angle="radian" autolimits="true"/>',
        '  <default>',
        '    <joint damping="2" armature="0.05"/>',
        '    <default class="visual">',
        '      <geom contype="0" conaffinity="0" group="2" density="1000"/>',
        '    </default>',
        '  </default>',
        '  <asset>',
        f'    <texture name="board" type="2d" file="{texture_file}"/>',
        '    <material name="board" texture="board" specular="0" shininess="0" '
        'reflectance="0" emission="0.1"/>',
        f'    <material name="link" rgba="{_STYLE.link_rgba}" specular="0.1" shininess="0.2"/>',
        f'    <material name="joint" rgba="{_STYLE.joint_rgba}" specular="0.1" '
        'shininess="0.2"/>',
        *(["    " + x for x in glare_assets()] if render.glare_share > 0 else []),
        '  </asset>',
        '  <worldbody>',
    ]
    r1 = float(robot.link_radius_m[0])
    lines.append(f'    <geom name="base" class="visual" type="cylinder" '
                 f'size="{_f(_STYLE.base_radius * r1)} {_f(_STYLE.base_height * r1 / 2)}" '
                 f'pos="0 0 {_f(_STYLE.base_height * r1 / 2)}" material="joint"/>')
    # Frame 0 in the world: T_base_cam · L_b; link1 adds Rz(theta_1).
    T_parent = T_base_cam @ dh_link(*v[0])
    indent = "    "
    for k in range(1, N_JOINTS + 1):
        lo, hi = robot.joint_limits_rad[k - 1]
        T_body = T_parent @ dh_link(v[k, THETA], 0.0, 0.0, 0.0)
        lines.append(f'{indent}<body name="link{k}" {_pose_attrs(T_body)}>')
        indent += "  "
        lines.append(f'{indent}<joint name="j{k}" type="hinge" axis="0 0 1" '
                     f'range="{_f(lo)} {_f(hi)}"/>')
        inertial = _link_inertial(k, dh, robot)
        if inertial is not None:
            lines.append(indent + inertial)
        lines += [indent + g for g in _link_geoms(k, dh, robot)]
        # The rest of row k: Tz(d) Tx(a) Rx(alpha), up to the next body's theta.
        T_parent = dh_link(0.0, v[k, D], v[k, A], v[k, ALPHA])
    r7 = float(robot.link_radius_m[-1])
    T_flange = T_parent  # frame 7 in link7's frame
    lines.append(f'{indent}<geom name="flange" class="visual" type="cylinder" '
                 f'{_pose_attrs(T_flange)} size="{_f(_STYLE.flange_radius * r7)} '
                 f'{_f(_STYLE.flange_half_length * r7)}" material="joint"/>')
    L_n = dh_link(*v[N_ROWS - 1])
    if camera is not None:
        lines += [indent + x for x in _wrist_camera(T_flange @ L_n, invert(L_n), camera, render,
                                                    r7)]
    else:
        lines.append(f'{indent}<body name="{BOARD_BODY}" {_pose_attrs(T_flange @ L_n)}>')
        lines.append(f'{indent}  <site name="board_frame" size="0.005" group="4"/>')
        lines += [f"{indent}  {g}" for g in _board_geoms(board, plate, texture, invert(L_n),
                                                         r7, render.glare_share > 0)]
        lines.append(f"{indent}</body>")
    for _ in range(N_JOINTS):
        indent = indent[:-2]
        lines.append(f"{indent}</body>")
    lines += ['  </worldbody>',
              '  <keyframe>',
              f'    <key name="home" qpos="{_vec(np.zeros(N_JOINTS))}"/>',
              '  </keyframe>',
              '</mujoco>', '']
    return "\n".join(lines)


def _wrist_camera(T_link7_cam: np.ndarray, T_cam_flange: np.ndarray, camera: CameraIntrinsics,
                  render: RenderSpec, r7: float) -> list[str]:
    """Body ``camera`` on the flange (eye-in-hand): its frame is the OpenCV camera frame at
    row ``n``; the housing and a post to the flange lie behind the optical centre (camera
    z < 0), in geom group 1, so neither the view nor the occlusion rays see them."""
    fovy = mujoco_fovy_deg(render_camera(camera, render))
    hx, hy, hz = _STYLE.wrist_camera_half_size_m
    lines = [f'<body name="camera" {_pose_attrs(T_link7_cam)}>',
             f'  <camera name="{CAMERA_NAME}" quat="{_vec(_QUAT_CV_TO_MJ)}" fovy="{_f(fovy)}"/>',
             '  <site name="camera_frame" size="0.005" group="4"/>',
             f'  <geom name="camera_housing" class="visual" group="1" type="box" '
             f'pos="0 0 {_f(-hz)}" size="{_vec((hx, hy, hz))}" material="joint"/>']
    p_flange, back = T_cam_flange[:3, 3], np.array([0.0, 0.0, -2.0 * hz])
    if np.linalg.norm(p_flange - back) > _TINY_M:
        lines.append(f'  <geom name="camera_mount" class="visual" group="1" type="capsule" '
                     f'size="{_f(_STYLE.mount_radius * r7)}" fromto="{_vec(p_flange)} '
                     f'{_vec(back)}" material="joint"/>')
    return lines + ["</body>"]


def _fixed_board(T_base_board: np.ndarray, board: Target, plate: PlateSpec,
                 glare: bool = False) -> list[str]:
    """Body ``board`` fixed in the world (eye-in-hand) at the table's reference frame, and a
    stand from the back of the plate to the floor when the face looks up (it then stays
    behind the plate)."""
    texture = board_texture(board, plate)
    lines = [f'<body name="{BOARD_BODY}" {_pose_attrs(T_base_board)}>',
             '  <site name="board_frame" size="0.005" group="4"/>']
    lines += ["  " + g for g in _board_geoms(board, plate, texture, None, 0.0, glare)]
    back = np.array([*texture.center_m, plate.thickness_m])
    R, p = T_base_board[:3, :3], T_base_board[:3, 3]
    back_world = R @ back + p
    facing_up = -R[2, 2] >= 0.0  # the face looks along -z_board
    if facing_up and back_world[2] > _TINY_M:
        foot = R.T @ (np.array([back_world[0], back_world[1], 0.0]) - p)
        # the stand's end disc is square to the stand, not to the plate: start it far enough
        # behind the back face that no part of the disc comes through to the printed face
        u = (foot - back) / np.linalg.norm(foot - back)
        top = back + u * _STYLE.mast_radius_m * np.sqrt(max(1.0 - u[2] ** 2, 0.0)) / \
            max(u[2], 1e-3)
        if np.linalg.norm(top - back) < np.linalg.norm(foot - back):  # not for a board on edge
            lines.append(f'  <geom name="board_stand" class="visual" group="1" '
                         f'type="cylinder" size="{_f(_STYLE.mast_radius_m)}" '
                         f'fromto="{_vec(top)} {_vec(foot)}" material="camera"/>')
    return lines + ["</body>"]


def mujoco_fovy_deg(camera: CameraIntrinsics) -> float:
    """The vertical field of view of the MuJoCo camera with these intrinsics, degrees.

    Raises ValueError unless the intrinsics are those of a MuJoCo camera (docs/method.md §9):
    square pixels, principal point ((W-1)/2, (H-1)/2), no distortion, no skew.
    """
    K = camera.K
    expected_c = ((camera.width - 1) / 2.0, (camera.height - 1) / 2.0)
    if (not np.isclose(K[0, 0], K[1, 1], rtol=1e-12) or K[0, 1] != 0
            or not np.allclose((K[0, 2], K[1, 2]), expected_c, atol=1e-9)
            or camera.distorted):
        raise ValueError("a MuJoCo camera has fx = fy, principal point ((W-1)/2, (H-1)/2), "
                         "no skew and no distortion; build it with CameraIntrinsics.from_fovy")
    return float(np.rad2deg(2.0 * np.arctan((camera.height / 2.0) / K[1, 1])))


def render_camera(camera: CameraIntrinsics, render: RenderSpec = RenderSpec()
                  ) -> CameraIntrinsics:
    """The ideal camera MuJoCo renders for ``camera``: itself, or for a lens with
    distortion the wider, supersampled view `sim.lens` resamples."""
    from .lens import render_camera as lens_camera

    if not camera.distorted:
        return camera
    mujoco_fovy_deg(CameraIntrinsics(camera.width, camera.height, camera.K))  # K is MuJoCo's
    return lens_camera(camera, render.supersample)


def scene_mjcf(dh: DHTable, robot: RobotSpec, camera: CameraIntrinsics,
               wam_file: str = "wam.xml", render: RenderSpec = RenderSpec(),
               fixed_board: tuple[Target, PlateSpec] | None = None) -> str:
    """The scene around the arm: camera at the table's camera frame, light, floor.

    Parameters
    ----------
    dh : DHTable
        The same table as the included arm's (it places the camera relative to the base).
    robot : RobotSpec
    camera : CameraIntrinsics
        Must come from `CameraIntrinsics.from_fovy` (see `mujoco_fovy_deg`), with or without
        ``dist``; MuJoCo's camera is `render_camera` of it.
    wam_file : str
        The arm's MJCF, included.
    render : RenderSpec
        Multisampling, supersampling of a distorted lens, the key light's direction.
    fixed_board : (Target, PlateSpec), optional
        Given: an eye-in-hand scene (``dh`` in the board frame, the camera on the arm): the
        board stands at the table's reference frame instead of the camera, and the key light
        shines from above the base onto it.

    Returns
    -------
    xml : str
    """
    T_base_cam = invert(base_pose_in_camera(dh, robot))
    camera = render_camera(camera, render)
    fovy = mujoco_fovy_deg(camera)
    p_cam = T_base_cam[:3, 3]
    reach = float(np.sum(np.abs(robot.joint_rows[:, D:A + 1])))
    s = _STYLE
    hx, hy, hz = s.camera_half_size_m
    light_dir = -(p_cam + (0, 0, reach)) / np.linalg.norm(p_cam + (0, 0, reach)) \
        if render.light_dir_base is None else \
        np.asarray(render.light_dir_base) / np.linalg.norm(render.light_dir_base)
    if fixed_board is not None and render.light_dir_base is None:
        # p_cam is the board here: light it from above the robot
        light_dir = (p_cam - (0, 0, reach)) / np.linalg.norm(p_cam - (0, 0, reach))
    lines = [
        f'<mujoco model="{robot.name} scene">',
        f'  <include file="{wam_file}"/>',
        f'  <statistic center="0 0 {_f(reach / 2)}" extent="{_f(reach)}"/>',
        '  <visual>',
        f'    <global offwidth="{max(camera.width, 640)}" '
        f'offheight="{max(camera.height, 480)}"/>',
        f'    <quality offsamples="{int(render.msaa_samples)}"/>',
        '    <headlight ambient="0.35 0.35 0.35" diffuse="0.35 0.35 0.35" specular="0 0 0"/>',
        '    <rgba haze="0.15 0.25 0.35 1"/>',
        '  </visual>',
        '  <asset>',
        '    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.75 0.8 0.85" '
        'rgb2="0.35 0.38 0.42" width="256" height="1536"/>',
        '    <texture name="floor" type="2d" builtin="checker" rgb1="0.42 0.42 0.44" '
        'rgb2="0.36 0.36 0.38" width="300" height="300"/>',
        '    <material name="floor" texture="floor" texrepeat="8 8" texuniform="true" '
        'specular="0" shininess="0" reflectance="0"/>',
        '    <material name="camera" rgba="0.1 0.1 0.1 1" specular="0.2"/>',
        '  </asset>',
        '  <worldbody>',
        f'    <light name="key" directional="true" pos="{_vec(p_cam + (0, 0, reach))}" '
        f'dir="{_vec(light_dir)}" '
        'diffuse="0.45 0.45 0.45" specular="0 0 0" castshadow="false"/>',
        f'    <geom name="floor" type="plane" size="{_f(s.floor_half_size_m)} '
        f'{_f(s.floor_half_size_m)} 0.05" material="floor" group="0"/>',
    ]
    if fixed_board is not None:
        lines += ["    " + x for x in _fixed_board(T_base_cam, *fixed_board,
                                                     render.glare_share > 0)]
        return "\n".join(lines + ['  </worldbody>', '</mujoco>', ''])
    lines += [
        f'    <body name="camera" {_pose_attrs(T_base_cam)}>',
        f'      <camera name="{CAMERA_NAME}" quat="{_vec(_QUAT_CV_TO_MJ)}" fovy="{_f(fovy)}"/>',
        # the housing sits behind the optical centre (camera z < 0), out of its own view
        f'      <geom name="camera_housing" class="visual" group="1" type="box" '
        f'pos="0 0 {_f(-hz)}" size="{_vec((hx, hy, hz))}" material="camera"/>',
        '    </body>',
    ]
    if p_cam[2] > hy:
        lines.append(f'    <geom name="tripod" class="visual" group="1" type="cylinder" '
                     f'size="{_f(s.mast_radius_m)}" fromto="{_vec(p_cam - (0, 0, hy))} '
                     f'{_vec((p_cam[0], p_cam[1], 0.0))}" material="camera"/>')
    lines += ['  </worldbody>', '</mujoco>', '']
    return "\n".join(lines)


def asset_files(dh: DHTable, robot: RobotSpec, camera: CameraIntrinsics, board: Target,
                plate: PlateSpec, render: RenderSpec = RenderSpec(),
                setup: str = "eye_to_hand") -> dict[str, bytes]:
    """The model folder's files by name: ``wam.xml``, ``scene.xml``, ``board.png``.

    ``setup="eye_in_hand"`` (``dh`` in the board frame): the camera rides on the arm and the
    board stands in the scene (`rmc.setup`).
    """
    if check_setup(setup) == "eye_in_hand":
        return {
            "wam.xml": wam_mjcf(dh, robot, board, plate, camera=camera, render=render).encode(),
            "scene.xml": scene_mjcf(dh, robot, camera, render=render,
                                    fixed_board=(board, plate)).encode(),
            BOARD_TEXTURE_FILE: texture_png(board_texture(board, plate)),
        }
    return {
        "wam.xml": wam_mjcf(dh, robot, board, plate, render=render).encode(),
        "scene.xml": scene_mjcf(dh, robot, camera, render=render).encode(),
        BOARD_TEXTURE_FILE: texture_png(board_texture(board, plate)),
    }


def write_asset_folder(folder: str | Path, dh: DHTable, robot: RobotSpec,
                       camera: CameraIntrinsics, board: Target, plate: PlateSpec
                       ) -> list[Path]:
    """Write `asset_files` (for the nominal table, ``assets/wam/``) into ``folder``.

    Returns
    -------
    paths : list of Path
        The files written.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, content in asset_files(dh, robot, camera, board, plate).items():
        path = folder / name
        path.write_bytes(content)
        paths.append(path)
    return paths


@dataclass(frozen=True)
class Scene:
    """A compiled scene and the ids the simulator needs, looked up once.

    Attributes
    ----------
    model : mujoco.MjModel
    dh : DHTable
        The table the chain was built from.
    T_world_cam : array, shape (4, 4)
        The camera (rmc world) frame in MuJoCo's world frame (the base plate).
    camera : CameraIntrinsics
        The camera whose images the views are (with its distortion).
    board : Target
    camera_id, board_body_id : int
    qpos_adr : array of int, shape (7,)
        Address of joint k's angle in ``data.qpos``.
    render : RenderSpec
    render_camera : CameraIntrinsics
        MuJoCo's ideal camera (`render_camera`; ``camera`` itself without distortion).
    setup : {'eye_to_hand', 'eye_in_hand'}
        Eye-in-hand (`rmc.setup`): ``dh`` is in the board frame and the camera rides on the
        arm; ``T_world_cam`` is then None (the camera moves) and ``T_world_board`` holds the
        fixed board.
    T_world_board : array, shape (4, 4), or None
        The fixed board in MuJoCo's world frame (eye-in-hand only).
    """

    model: object
    dh: DHTable
    T_world_cam: np.ndarray | None
    camera: CameraIntrinsics
    board: Target
    camera_id: int
    board_body_id: int
    qpos_adr: np.ndarray
    render: RenderSpec = RenderSpec()
    render_camera: CameraIntrinsics | None = None
    setup: str = "eye_to_hand"
    T_world_board: np.ndarray | None = None

    @property
    def T_world_ref(self) -> np.ndarray:
        """The table's reference frame (the camera, or the eye-in-hand board) in the world."""
        return self.T_world_board if self.setup == "eye_in_hand" else self.T_world_cam


def build_scene(dh: DHTable, robot: RobotSpec, camera: CameraIntrinsics, board: Target,
                plate: PlateSpec, render: RenderSpec = RenderSpec()) -> Scene:
    """Compile the scene of a table (nominal or true) from the same MJCF as the model folder.

    Parameters
    ----------
    dh : DHTable
    robot : RobotSpec
    camera : CameraIntrinsics
    board : Target
        As stated; the scene carries it as ``plate`` prints it (`PlateSpec.printed`), and so
        does ``scene.board``.
    plate : PlateSpec
    render : RenderSpec

    Returns
    -------
    scene : Scene
    """
    board = plate.printed(board)
    files = asset_files(dh, robot, camera, board, plate, render)
    model = mj.model_from_files(files, "scene.xml")
    return Scene(
        model=model, dh=dh, T_world_cam=invert(base_pose_in_camera(dh, robot)),
        camera=camera, board=board,
        camera_id=mj.object_id(model, "camera", CAMERA_NAME),
        board_body_id=mj.object_id(model, "body", BOARD_BODY),
        qpos_adr=np.array([model.jnt_qposadr[mj.object_id(model, "joint", f"j{k}")]
                           for k in range(1, N_JOINTS + 1)]),
        render=render, render_camera=render_camera(camera, render),
    )


def build_eye_in_hand_scene(dh: DHTable, robot: RobotSpec, camera: CameraIntrinsics,
                            board: Target, plate: PlateSpec, render: RenderSpec = RenderSpec()
                            ) -> Scene:
    """`build_scene` of an eye-in-hand rig: ``dh`` in the board frame (row ``n`` the camera
    mount), the camera on the flange, the board fixed at the table's reference frame.

    Returns
    -------
    scene : Scene
        ``setup='eye_in_hand'``, ``T_world_cam`` None, ``T_world_board`` the board (as
        ``plate`` prints it, like `build_scene`'s).
    """
    board = plate.printed(board)
    files = asset_files(dh, robot, camera, board, plate, render, setup="eye_in_hand")
    model = mj.model_from_files(files, "scene.xml")
    return Scene(
        model=model, dh=dh, T_world_cam=None, camera=camera, board=board,
        camera_id=mj.object_id(model, "camera", CAMERA_NAME),
        board_body_id=mj.object_id(model, "body", BOARD_BODY),
        qpos_adr=np.array([model.jnt_qposadr[mj.object_id(model, "joint", f"j{k}")]
                           for k in range(1, N_JOINTS + 1)]),
        render=render, render_camera=render_camera(camera, render), setup="eye_in_hand",
        T_world_board=invert(base_pose_in_camera(dh, robot)),
    )


def build_scene_for(setup: str, dh: DHTable, robot: RobotSpec, camera: CameraIntrinsics,
                    board: Target, plate: PlateSpec, render: RenderSpec = RenderSpec()
                    ) -> Scene:
    """`build_scene` or `build_eye_in_hand_scene`, by ``setup`` (`rmc.setup`)."""
    build = build_eye_in_hand_scene if check_setup(setup) == "eye_in_hand" else build_scene
    return build(dh, robot, camera, board, plate, render)


def camera_origin_world(scene: Scene, data) -> np.ndarray:
    """The camera's optical centre in MuJoCo's world frame, shape (3,), after `set_joints`
    (fixed for eye-to-hand, on the flange for eye-in-hand)."""
    if scene.setup == "eye_in_hand":
        return data.cam_xpos[scene.camera_id].copy()
    return scene.T_world_cam[:3, 3].copy()


def set_joints(scene: Scene, data, q_rad: np.ndarray) -> None:
    """Set the joint angles (rad, shape (7,)) and run the kinematics, cameras included."""
    data.qpos[scene.qpos_adr] = q_rad
    mj.forward_kinematics(scene.model, data)


def board_pose_in_camera(scene: Scene, data) -> np.ndarray:
    """The board body's pose in the camera (rmc world) frame, after `set_joints`.

    Returns
    -------
    T_cam_board : array, shape (4, 4)
    """
    T_world_board = np.eye(4)
    T_world_board[:3, :3] = data.xmat[scene.board_body_id].reshape(3, 3)
    T_world_board[:3, 3] = data.xpos[scene.board_body_id]
    if scene.setup == "eye_in_hand":  # the MuJoCo camera's frame, turned to OpenCV's axes
        T_world_cam = np.eye(4)
        T_world_cam[:3, :3] = data.cam_xmat[scene.camera_id].reshape(3, 3) @ np.diag(
            [1.0, -1.0, -1.0])
        T_world_cam[:3, 3] = data.cam_xpos[scene.camera_id]
        return invert(T_world_cam) @ T_world_board
    return invert(scene.T_world_cam) @ T_world_board
