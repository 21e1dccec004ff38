"""Synthetic chessboard views for measurement tests (no MuJoCo).

A view is rendered exactly, not from a printed texture: every image pixel is sampled at
``S x S`` points (a sheared grid: an edge along a pixel row lands to 1/S^2 px, not 1/S), each
is mapped onto the board plane through the inverse of the pose's homography, the board's
colour there is looked up (nearest texel of a texture whose texels tile the squares and the
margin exactly), and the samples are averaged (a box filter, i.e. ideal area sampling). The
pixel convention is OpenCV's (pixel centres at integer coordinates), so corners land where
``rmc.camera.project`` puts them.

Texture convention (the one ``rmc.measure`` documents, and the one ``sim.scene.board_texture``
paints): the board frame's origin is the first inner corner; square ``(i, j)`` spans
``x in [i s, (i+1) s]``, ``y in [j s, (j+1) s]`` for ``i = -1..cols-1``, ``j = -1..rows-1`` and
is black when ``i + j`` is odd, so the square diagonally outside corner 0 (``i = j = -1``) is
white; a board with ``origin_square="black"`` is drawn in the other phase (black when ``i + j``
is even). A `CharucoSpec` is drawn from OpenCV's own ``CharucoBoard.generateImage`` (its frame:
the outer corner of square (0, 0)). With ``camera.dist`` the view is rendered through OpenCV's
distortion model: each sub-pixel centre is undistorted (``undistortPoints``, iterated to
1e-12, on the pixel grid, bilinear between pixels) before it is mapped onto the board.
``occluders`` (pixel polygons, e.g. an arm in front of the board) are painted over the board.
"""

from __future__ import annotations

import cv2
import numpy as np

from rmc.camera import BoardSpec, CameraIntrinsics
from rmc.targets import CharucoSpec


def board_texture(board: BoardSpec, margin_m: float) -> tuple[np.ndarray, float, float]:
    """The board face as a small float texture, one texel per ``texel_m``.

    Returns
    -------
    tex : array, shape (h, w), float32
        1 for white, 0 for black.
    texel_m : float
        Side of a texel, m; a square is a whole number of texels and so is the margin
        (rounded to the nearest texel).
    x0_m : float
        Board-frame x (and y) of the texture's outer edge, m (negative).
    """
    s = float(board.square_m)
    # smallest subdivision of a square that makes the margin a whole number of texels
    k = next((k for k in range(1, 101)
              if abs(margin_m * k / s - round(margin_m * k / s)) < 1e-6), 100)
    texel = s / k
    m = round(margin_m / texel)
    i = (np.arange(-m, (board.cols + 1) * k + m) // k) - 1  # square index of each texel column
    j = (np.arange(-m, (board.rows + 1) * k + m) // k) - 1
    black = ((i[None, :] + j[:, None]) % 2 == (0 if board.origin_square == "black" else 1))
    inside = ((i[None, :] >= -1) & (i[None, :] <= board.cols - 1)
              & (j[:, None] >= -1) & (j[:, None] <= board.rows - 1))
    tex = np.where(black & inside, 0.0, 1.0).astype(np.float32)
    return tex, texel, -s - m * texel


def charuco_texture(board: CharucoSpec, margin_m: float,
                    px_per_square: int = 64) -> tuple[np.ndarray, float, float]:
    """A ChArUco board face from ``CharucoBoard.generateImage`` plus a white margin, as
    `board_texture` returns it (1 white, 0 black; texel side, m; outer edge, m)."""
    X, Y = board.squares
    img = board.cv_board().generateImage((X * px_per_square, Y * px_per_square), marginSize=0)
    texel = board.square_m / px_per_square
    m = round(margin_m / texel)
    tex = np.pad(img.astype(np.float32) / 255.0, m, constant_values=1.0)
    return tex, texel, -m * texel


def image_from_board(camera: CameraIntrinsics, T_cam_board: np.ndarray) -> np.ndarray:
    """Homography (3, 3) from board-plane ``(x, y, 1)`` in m to pixels (no distortion)."""
    T = np.asarray(T_cam_board, dtype=float)
    return camera.K @ np.column_stack([T[:3, 0], T[:3, 1], T[:3, 3]])


def _subpixel_grid(u0: int, v0: int, u1: int, v1: int, S: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (U, V), each ((v1-v0) S, (u1-u0) S), of the ROI's sub-pixel samples:
    sample ``(i, j)`` of pixel ``(u, v)`` at ``u - 1/2 + (i + (j + 1/2)/S)/S``, ``v - 1/2 + (j
    + (i + 1/2)/S)/S``, a sheared S x S grid ("n-rooks": the S^2 samples of a pixel lie in S^2
    distinct columns and rows). A square grid places an edge along a pixel row or column to a
    multiple of 1/S px, in every pixel of that edge alike (at S = 4 the corners of a board seen
    square-on were off by up to 0.13 px, 0.05 px with this grid)."""
    i, j = np.meshgrid(np.arange(S), np.arange(S))
    ox = (i + (j + 0.5) / S) / S - 0.5                                # (S, S): [j, i]
    oy = (j + (i + 0.5) / S) / S - 0.5
    h, w = v1 - v0, u1 - u0
    U = np.arange(u0, u1)[None, None, :, None] + ox[None, :, None, :]  # (1, S, w, S)
    V = np.arange(v0, v1)[:, None, None, None] + oy[None, :, None, :]  # (h, S, 1, S)
    U = np.broadcast_to(U, (h, S, w, S)).reshape(h * S, w * S)
    V = np.broadcast_to(V, (h, S, w, S)).reshape(h * S, w * S)
    return U, V


def _undistorted_subpixels(camera: CameraIntrinsics, u0: int, v0: int, u1: int, v1: int,
                           S: int, fisheye: np.ndarray | None = None
                           ) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole pixel coordinates (U, V), each ((v1-v0) S, (u1-u0) S), of the sub-pixel samples
    (`_subpixel_grid`) of the distorted ROI: exact at pixel centres, bilinear between them."""
    u, v = np.meshgrid(np.arange(u0, u1, dtype=np.float64), np.arange(v0, v1, dtype=np.float64))
    pts = np.stack([u.ravel(), v.ravel()], axis=-1).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
    if fisheye is not None:
        und = cv2.fisheye.undistortPoints(pts, camera.K, fisheye, R=np.eye(3), P=camera.K,
                                          criteria=crit)
    else:
        und = cv2.undistortPoints(pts, camera.K, camera.dist, None, None, camera.K, crit)
    und = und.reshape(v1 - v0, u1 - u0, 2).astype(np.float32)
    Ud, Vd = _subpixel_grid(u0, v0, u1, v1, S)
    big = cv2.remap(und, (Ud - u0).astype(np.float32), (Vd - v0).astype(np.float32),
                    cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return big[..., 0], big[..., 1]


def render_view(camera: CameraIntrinsics, board: BoardSpec | CharucoSpec,
                T_cam_board: np.ndarray, *, margin_m: float = 0.02, supersample: int = 8,
                black: float = 25.0, white: float = 225.0, background: float = 110.0,
                noise_sigma: float = 0.0, blur_sigma_px: float = 0.0, seed: int = 0,
                occluders: list | None = None, occluder_grey: float = 70.0,
                fisheye: np.ndarray | None = None) -> np.ndarray:
    """Render a grey chessboard (or ChArUco) view, through ``camera.dist`` when it has one.

    Parameters
    ----------
    T_cam_board : array, shape (4, 4)
        Board pose in the camera frame (OpenCV), m.
    margin_m : float
        White border around the squares, m.
    supersample : int
        Sub-pixels per pixel along each axis (area sampling of ``supersample**2`` points on a
        sheared grid, `_subpixel_grid`).
    black, white, background : float
        Grey levels of the squares, the plate and what lies behind it (0..255); the
        background has a gentle horizontal ramp around ``background``.
    noise_sigma : float
        Gaussian noise, grey levels.
    blur_sigma_px : float
        Optional Gaussian blur (defocus), px.
    occluders : list of array (k, 2), optional
        Pixel polygons painted ``occluder_grey`` over the view (before blur and noise).
    fisheye : array, shape (4,), optional
        Render through OpenCV's fisheye (equidistant) model with these k1..k4 and
        ``camera.K`` instead (``camera.dist`` must then be empty).

    Returns
    -------
    image : array, shape (height, width), uint8
    """
    W, H, S = camera.width, camera.height, int(supersample)
    tex, texel, x0 = (charuco_texture(board, margin_m) if isinstance(board, CharucoSpec)
                      else board_texture(board, margin_m))
    H_img_board = image_from_board(camera, T_cam_board)
    distorted = fisheye is not None or bool(np.any(camera.dist != 0))
    # the plate's outline in the image bounds the region worth supersampling
    h_t, w_t = tex.shape
    outline = np.array([[x0, x0, 1], [x0 + w_t * texel, x0, 1],
                        [x0 + w_t * texel, x0 + h_t * texel, 1], [x0, x0 + h_t * texel, 1]]).T
    uvw = H_img_board @ outline
    if np.any(uvw[2] <= 0):
        raise ValueError("board is (partly) behind the camera")
    uv = uvw[:2] / uvw[2]
    if distorted:  # the distorted outline: project the plate's edges densely
        from rmc.camera import project

        t = np.linspace(0, 1, 50)[:, None]
        edge = np.concatenate([outline[:2, k] * (1 - t) + outline[:2, (k + 1) % 4] * t
                               for k in range(4)])
        edge3 = np.column_stack([edge, np.zeros(len(edge))])
        if fisheye is not None:
            R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
            uv = cv2.fisheye.projectPoints(edge3.reshape(-1, 1, 3), cv2.Rodrigues(R)[0], t,
                                           camera.K, fisheye)[0].reshape(-1, 2).T
        else:
            uv = project(camera, T_cam_board, edge3).T
        uv = np.clip(np.nan_to_num(uv, nan=0.0), -10, max(W, H) + 10)
    pad = 3 if distorted else 1
    u0, v0 = (max(0, int(np.floor(uv[k].min())) - pad) for k in (0, 1))
    u1 = min(W, int(np.ceil(uv[0].max())) + pad + 1)
    v1 = min(H, int(np.ceil(uv[1].max())) + pad + 1)

    ramp = background + 20.0 * (np.arange(W) / max(W - 1, 1) - 0.5)
    img = np.broadcast_to(ramp, (H, W)).astype(np.float64).copy()
    if u1 > u0 and v1 > v0:
        # board (x, y) -> texel index coordinate (texel i covers [x0 + i d, x0 + (i+1) d))
        B = np.array([[1 / texel, 0, -x0 / texel - 0.5], [0, 1 / texel, -x0 / texel - 0.5],
                      [0, 0, 1]])
        U, V = (_undistorted_subpixels(camera, u0, v0, u1, v1, S, fisheye) if distorted
                else _subpixel_grid(u0, v0, u1, v1, S))
        M = B @ np.linalg.inv(H_img_board)
        w = M[2, 0] * U + M[2, 1] * V + M[2, 2]
        mx = ((M[0, 0] * U + M[0, 1] * V + M[0, 2]) / w).astype(np.float32)
        my = ((M[1, 0] * U + M[1, 1] * V + M[1, 2]) / w).astype(np.float32)
        sub = cv2.remap(tex, mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT,
                        borderValue=-1.0)
        on_plate = (sub >= 0).astype(np.float32)
        face = np.clip(sub, 0.0, 1.0)
        cov = cv2.resize(on_plate, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA)
        val = cv2.resize(face * on_plate, (u1 - u0, v1 - v0), interpolation=cv2.INTER_AREA)
        roi = img[v0:v1, u0:u1]
        img[v0:v1, u0:u1] = (1 - cov) * roi + black * cov + (white - black) * val
    for poly in occluders or ():
        # anti-aliased at 1/8 px: fillPoly's shift bits
        pts = np.rint(np.asarray(poly, dtype=float) * 8).astype(np.int32).reshape(-1, 1, 2)
        cv2.fillPoly(img, [pts], occluder_grey, lineType=cv2.LINE_AA, shift=3)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    if noise_sigma > 0:
        img = img + np.random.default_rng(seed).normal(0.0, noise_sigma, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def add_highlight(image_u8: np.ndarray, centre_px: np.ndarray, semi_axes_px: tuple[float, float],
                  angle_rad: float, peak: float) -> np.ndarray:
    """A specular highlight added to a view: an elliptical Gaussian blob of ``peak`` grey
    levels, semi-axes (standard deviations) ``semi_axes_px`` turned by ``angle_rad``, centred
    at ``centre_px``, the sum clipped to 255 (a saturated core), shape and dtype of the view."""
    v, u = np.mgrid[:image_u8.shape[0], :image_u8.shape[1]].astype(np.float64)
    du, dv = u - centre_px[0], v - centre_px[1]
    x = np.cos(angle_rad) * du + np.sin(angle_rad) * dv
    y = -np.sin(angle_rad) * du + np.cos(angle_rad) * dv
    blob = peak * np.exp(-0.5 * ((x / semi_axes_px[0]) ** 2 + (y / semi_axes_px[1]) ** 2))
    return np.clip(image_u8 + blob, 0, 255).astype(np.uint8)


def board_pose(distance_m: float = 2.0, tilt_x_deg: float = 25.0, tilt_y_deg: float = -20.0,
               spin_deg: float = 5.0, offset_m: tuple[float, float] = (0.0, 0.0),
               board: BoardSpec | None = None) -> np.ndarray:
    """``T_cam_board`` (4, 4) of a board facing the camera, its centre at
    ``(offset_x, offset_y, distance)`` in the camera frame, turned by ``spin`` about its
    normal and tilted about its x then y axis."""
    from rmc.geometry import rot_x, rot_z, transform

    def rot_y(a):
        c, s = np.cos(a), np.sin(a)
        return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])

    R = rot_y(np.deg2rad(tilt_y_deg)) @ rot_x(np.deg2rad(tilt_x_deg)) @ rot_z(np.deg2rad(spin_deg))
    centre_board = np.zeros(3)
    if board is not None:
        centre_board = np.array([(board.cols - 1) * board.square_m / 2,
                                 (board.rows - 1) * board.square_m / 2, 0.0])
    t = np.array([offset_m[0], offset_m[1], distance_m]) - R @ centre_board
    return transform(R, t)


def clutter_view(camera: CameraIntrinsics, seed: int = 0, n_shapes: int = 25) -> np.ndarray:
    """A view without a board: the background ramp with random grey rectangles and discs,
    uint8 (height, width)."""
    rng = np.random.default_rng(seed)
    W, H = camera.width, camera.height
    img = np.broadcast_to(110.0 + 20.0 * (np.arange(W) / (W - 1) - 0.5), (H, W)).copy()
    for _ in range(n_shapes):
        x, y = int(rng.integers(0, W)), int(rng.integers(0, H))
        size, grey = int(rng.integers(10, 120)), float(rng.uniform(20, 235))
        if rng.uniform() < 0.5:
            cv2.rectangle(img, (x, y), (x + size, y + int(rng.integers(10, 120))), grey, -1)
        else:
            cv2.circle(img, (x, y), size // 2, grey, -1, lineType=cv2.LINE_AA)
    img += rng.normal(0.0, 1.0, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
