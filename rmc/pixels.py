"""Bundle adjustment of the kinematics from the raw corners: the ``pixels`` residual kind.

Instead of a measured board pose per view (PnP, then pose errors), every detected corner is
an observation. Corner j of the target (object point ``X_j``, board frame) seen in view i at
``u_ij`` (px) gives two rows

    e_ij = u_ij - pi(K, dist, R_i X_j + p_i),        T_cam_board(q_i; x) = [R_i, p_i]

(for eye-in-hand, `rmc.setup`, the chain ends at the camera in the board frame and the view is
its inverse, ``T_cam_board = T_board_cam(q_i; x)^-1``) with OpenCV's projection:
``(x, y) = (X/Z, Y/Z)``, ``r^2 = x^2 + y^2``,
``x_d = x (1 + k1 r^2 + k2 r^4 + k3 r^6) + 2 p1 x y + p2 (r^2 + 2 x^2)`` (and ``y_d``
likewise), ``u = fx x_d + s y_d + cx``, ``v = fy y_d + cy`` (the skew ``s`` is the camera's
and stays fixed). The structure is absolute: for eye-to-hand rank 34 of the DH table,
``n.theta`` and ``n.d`` duplicate ``7.theta`` and ``7.d``.

Jacobian (``e(x + dx) = e(x) - J dx``, so ``J = d pi / d x``). A parameter's board twist
``(dp_k, dphi_k)`` (`rmc.kinematics.board_motion`, camera frame) moves a corner by

    dX_cam = dp_k + dphi_k x (X_cam - p_i),

and for eye-in-hand, where the twist ``(dp_k, dphi_k)`` (board frame) moves the camera
``T_board_cam = [R_bc, p_bc]``, the corner moves the other way in the camera frame,

    dX_cam = -R_bc^T (dp_k + dphi_k x (X_j - p_bc)),

and ``d pi / d X_cam = [[fx, s], [0, fy]] . d(x_d, y_d)/d(x, y) . [[1/Z, 0, -X/Z^2],
[0, 1/Z, -Y/Z^2]]``. With ``identify.intrinsics: free`` the ``intrinsics`` block (fx, fy,
cx, cy, k1, k2, p1, p2, k3; `rmc.parameters.INTRINSICS_BLOCK`) is estimated jointly:
``d u/d fx = x_d``, ``d v/d fy = y_d``, ``d u/d cx = d v/d cy = 1``, and the distortion
columns are ``[[fx, s], [0, fy]]`` times ``d(x_d, y_d)/d k``: ``(x, y) r^2``, ``(x, y) r^4``,
``(x, y) r^6`` for k1, k2, k3, ``(2 x y, r^2 + 2 y^2)`` for p1, ``(r^2 + 2 x^2, 2 x y)`` for p2.
OpenCV's rational model (8 coefficients, ROS's ``rational_polynomial``) divides the radial
factor by ``q = 1 + k4 r^2 + k5 r^4 + k6 r^6``: k1..k3's columns are divided by ``q``, and k4..k6
add ``-(x, y) radial r^(2i) / q``, ``radial = (1 + k1 r^2 + k2 r^4 + k3 r^6) / q``.
Through a fisheye (`rmc.camera`, ``equidistant``) ``(x_d, y_d) = (theta_d / r) (x, y)``:
``d(x_d, y_d)/d(x, y) = s I + (s'/r) (x, y)^T (x, y)`` with ``s = theta_d / r``, and the block
is fx, fy, cx, cy, k1..k4 with ``d(x_d, y_d)/d k_i = (x, y) theta^(2i+1) / r``
(`rmc.camera.equidistant_distort`). All of it is vectorised over the corners.

Noise (``identify.weighting: none``): independent corners with one pixel variance,
``s^2 = |e|^2 / (m - r)``, and the covariance of the estimate ``s^2 (J^T J)^-1``. Weighted
(``per_view``, the default; docs/method.md §11): the joints' repeatability moves all of a
view's corners together, and so does whatever moves a view's board as a whole beyond its
corners' scatter (rendering, lens and detection errors shared by a view: on the ChArUco views
through a distorted lens a view's rigid motions carry 3-9 times the variance of its corners'
scatter, on the default chessboard views 1-1.1 times), so view v's rows have the covariance

    C_v = s rho_v I + b B_v B_v^T + c P_v,   B_v = the rows' columns of J for the joint angles
                                             (the theta columns of rows 1..7; rank <= 6),
                                             P_v = U_v U_v^T, the projector on their span,

with the eigen-decomposition ``B_v^T B_v = V L V^T`` and ``U_v = B_v V L^-1/2``, and ``rho_v``
view v's own corner variance (the mean square of its corners' residuals about the view's rigid
fit, `screen_corners`) relative to the others', shrunk towards 1 by as much of the views'
spread as their sampling explains (`view_shape`): the views' corners are not alike (on the
default chessboard views 2e-5 to 1e-3 px^2, and a view's rigid error follows its scatter: in
the half of the views with the larger scatter both are 4 times the other half's), and a single
``s`` took a good view whose corners were 7 times the median's for an outlier view (PnP's
covariance has each view's own scatter). The joint
columns span the rigid motions of the view's board (rank 6 away from singular poses), so
``c P_v`` is a pose error of the view with the covariance ``c (Z_v^T Z_v)^-1`` of a fit to its
corners, c px^2 at each: PnP's covariance at a scale (``s_v + c`` against ``s_v``, ``s_v = s
rho_v``), as weighted pose errors have it. ``(s, b, c)`` (px^2, rad^2, px^2) are estimated by
the MINQUE equations of `rmc.weighting`, in whitened form: ``C_v`` is ``s_v`` off the span and
``d_vj = s_v + c + b L_vj`` on ``U_v``, so ``W_v = s_v^-1/2 (I + U_v ((d_v / s_v)^-1/2 - 1)
U_v^T)``; with ``Q`` an orthonormal basis of ``W J``, ``r~ = (I - Q Q^T) W e`` and ``V~_k = W
V_k W`` (``V_1 = diag(rho_v I)``, ``V_2 = B B^T``, ``V_3 = P``: each ``gamma_k/s`` off the span
whatever ``rho``, and diagonal on ``U``: ``rho_v / d_vj``, ``L_vj / d_vj``, ``1 / d_vj``),

    sum_l [tr(V~_k V~_l) - 2 tr(Q^T V~_k V~_l Q) + tr(Q^T V~_k Q Q^T V~_l Q)] theta_l
        = r~^T V~_k r~,

every term a sum over views (block-sparse ``U``). With fixed intrinsics only the ``U``
directions carry the kinematics (every column of J is a rigid motion of each board), so ``s``
(and ``rho``) is learnt from each view's scatter about its own rigid fit and ``c + b L`` from
the views' disagreement with the robot.

Corner test (weighted fits, `screen_corners`, before the components): corner j of view v
against the view's joint motions fitted to its other kept corners, ``r = (I - P_v) e`` on the
kept rows, ``q_j = r_j^T (I - H_jj)^-1 r_j`` with ``H_jj`` the corner's 2x2 block of ``P_v``
(joint noise, view errors and the kinematics all lie in the span, so the test sees the corner
alone), in the view's own corner variance ``s_v`` (robust: median of ``q / (2 ln 2)``, then a
trimmed mean), is ``chi^2_2`` for a good corner. The worst corner of each view beyond the
``1 - outlier_p / n_v`` quantile (``n_v`` the view's corners: a good view loses a corner with
probability ``outlier_p``, the view test's rate) is left out and the view refitted, until none
is, at most half of a view's corners (a view worse than that is the view test's). The corners
left out are listed per view (`OutlierCorners`); the fit and the components use the rest.

The view-level outlier test (`rmc.robust`) frees a rigid displacement of view i's board:
``Z_i`` is its corner rows' derivative with respect to the board twist, ``d pi / d X_cam [I,
-[X_cam - p_i]x]`` (through the weights when weighted; in either setup: any six free
coordinates of the view's rigid motion give the same test).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from .camera import CameraIntrinsics, equidistant_distort
from .dh import THETA
from .geometry import skew
from .kinematics import board_motion, board_pose
from .parameters import Parameters, intrinsics_block
from .robust import ViewTerms
from .setup import DEFAULT_SETUP, camera_view, check_setup

if TYPE_CHECKING:  # imported where used: scipy.sparse is 0.1 s of every command's start
    import scipy.sparse as sp

INTRINSICS = ("fixed", "free")


@dataclass(frozen=True)
class CornerObservations:
    """Detected corners of every view, and what they are corners of.

    Attributes
    ----------
    view : array of int, shape (k,)
        Row of the view (pose) in its `rmc.residuals.Observations`, 0..n-1.
    corner_id : array of int, shape (k,)
        Row of ``object_points_m``.
    uv_px : array, shape (k, 2)
        Detected pixel coordinates (OpenCV: centre of the top-left pixel at (0, 0)).
    object_points_m : array, shape (n_ids, 3)
        The target's corners in the board frame (`rmc.targets`).
    camera : CameraIntrinsics
        Nominal intrinsics (the starting point when they are free): either lens model of
        `rmc.camera`, plumb_bob with any of its 0, 4, 5 or 8 coefficients.
    setup : {'eye_to_hand', 'eye_in_hand'}
        What the chain the corners are compared with ends at (`rmc.setup`): the board in the
        camera frame, or the camera in the board frame.
    """

    view: np.ndarray
    corner_id: np.ndarray
    uv_px: np.ndarray
    object_points_m: np.ndarray
    camera: CameraIntrinsics
    setup: str = DEFAULT_SETUP

    def __post_init__(self) -> None:
        view = np.asarray(self.view, dtype=np.int64).reshape(-1)
        cid = np.asarray(self.corner_id, dtype=np.int64).reshape(-1)
        uv = np.asarray(self.uv_px, dtype=float)
        X = np.asarray(self.object_points_m, dtype=float)
        if uv.shape != (view.size, 2) or cid.shape != view.shape:
            raise ValueError(f"corners: view {view.shape}, corner_id {cid.shape} and uv_px "
                             f"{uv.shape} must describe the same k corners")
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"object_points_m must have shape (n_ids, 3), got {X.shape}")
        if cid.size and (cid.min() < 0 or cid.max() >= X.shape[0]):
            raise ValueError(f"corner ids must be rows of the {X.shape[0]} object points")
        check_setup(self.setup)
        for name, v in (("view", view), ("corner_id", cid), ("uv_px", uv),
                        ("object_points_m", X)):
            object.__setattr__(self, name, v)

    @classmethod
    def from_pose_ids(cls, view_pose_id: np.ndarray, pose_id: np.ndarray,
                      corner_id: np.ndarray, uv_px: np.ndarray, object_points_m: np.ndarray,
                      camera: CameraIntrinsics, setup: str = DEFAULT_SETUP
                      ) -> CornerObservations:
        """From corners.csv-like arrays: each corner's ``pose_id`` becomes the row of that id
        in ``view_pose_id`` (the views being identified); corners of other poses are dropped.
        Corner ids are rows of the target's ``object_points()`` (`rmc.targets`)."""
        view_pose_id = np.asarray(view_pose_id, dtype=np.int64)
        pose_id = np.asarray(pose_id, dtype=np.int64)
        order = np.argsort(view_pose_id)
        sorted_ids = view_pose_id[order]
        if sorted_ids.size == 0:
            order = sorted_ids = np.zeros(1, dtype=np.int64)
            pose_id = pose_id[:0]
        pos = np.minimum(np.searchsorted(sorted_ids, pose_id), sorted_ids.size - 1)
        found = sorted_ids[pos] == pose_id
        corner_id, uv_px = np.asarray(corner_id)[:pose_id.size], np.asarray(uv_px)[:pose_id.size]
        return cls(order[pos][found], corner_id[found], np.asarray(uv_px, dtype=float)[found],
                   object_points_m, camera, setup)

    def __len__(self) -> int:
        return int(self.view.size)

    def subset(self, rows: np.ndarray) -> CornerObservations:
        """The corners of views ``rows`` (indices into the views), renumbered 0..len(rows)-1."""
        rows = np.asarray(rows)
        if rows.dtype == bool:
            rows = np.flatnonzero(rows)
        new = np.full(int(max(self.view.max(initial=-1), rows.max(initial=-1))) + 1, -1)
        new[rows] = np.arange(rows.size)
        mapped = new[self.view]
        k = mapped >= 0
        return CornerObservations(mapped[k], self.corner_id[k], self.uv_px[k],
                                  self.object_points_m, self.camera, self.setup)

    def fingerprint(self) -> bytes:
        """Bytes that identify the target, the nominal camera and the setup (structural-rank
        cache)."""
        return b"".join([self.object_points_m.tobytes(), self.camera.K.tobytes(),
                         self.camera.dist.tobytes(), self.camera.distortion_model.encode(),
                         self.setup.encode()])


def camera_values(camera: CameraIntrinsics) -> np.ndarray:
    """``[fx, fy, cx, cy, k1, k2, p1, p2, k3]`` of a camera, shape (9,); through a fisheye
    ``[fx, fy, cx, cy, k1, k2, k3, k4]``, shape (8,); with OpenCV's rational model
    ``[fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6]``, shape (12,)
    (`rmc.parameters.intrinsics_block`)."""
    K = camera.K
    if camera.equidistant or camera.dist.size == 8:
        return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], camera.dist]
    d = np.zeros(5)
    d[:camera.dist.size] = camera.dist[:5]
    return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d]


def _camera_of(params: Parameters, corners: CornerObservations) -> tuple[np.ndarray, float]:
    """Intrinsics vector (`camera_values`) and skew: the parameters' block when free, else
    the camera's."""
    skew_px = float(corners.camera.K[0, 1])
    if params.has("intrinsics"):
        return params.block("intrinsics"), skew_px
    return camera_values(corners.camera), skew_px


@dataclass(frozen=True)
class _Projection:
    uv: np.ndarray          # (k, 2)
    duv_dX: np.ndarray      # (k, 2, 3)
    duv_dc: np.ndarray      # (k, 2, 9), or (k, 2, 8) through a fisheye
    X_rel: np.ndarray       # (k, 3): X_cam - p_i


def project_corners(cam: np.ndarray, skew_px: float, T_cam_board: np.ndarray,
                    view: np.ndarray, X_board: np.ndarray,
                    distortion_model: str = "plumb_bob") -> _Projection:
    """Project corners and differentiate the projection (module docstring).

    Parameters
    ----------
    cam : array, shape (9,), (12,) or (8,)
        fx, fy, cx, cy (px), k1, k2, p1, p2, k3[, k4, k5, k6 of the rational model]; through a
        fisheye fx, fy, cx, cy, k1..k4 (`camera_values`).
    skew_px : float
    T_cam_board : array, shape (n_views, 4, 4)
    view : array of int, shape (k,)
    X_board : array, shape (k, 3)
    distortion_model : {'plumb_bob', 'equidistant'}
    """
    R, p = T_cam_board[view, :3, :3], T_cam_board[view, :3, 3]
    X_rel = np.einsum("kij,kj->ki", R, X_board)
    X = X_rel + p
    z = X[:, 2]
    x, y = X[:, 0] / z, X[:, 1] / z
    if distortion_model == "equidistant":
        fx, fy, cx, cy = cam[:4]
        xd, yd, Dd, dist_dir = equidistant_distort(x, y, cam[4:8], derivatives=True)
        return _finish_projection(fx, fy, cx, cy, skew_px, x, y, z, xd, yd, Dd, dist_dir,
                                  X_rel)
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = cam[:9]
    k4, k5, k6 = cam[9:12] if len(cam) == 12 else (0.0, 0.0, 0.0)
    r2 = x * x + y * y
    num = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    den = 1 + r2 * (k4 + r2 * (k5 + r2 * k6))                 # 1 but for the rational model
    radial = num / den
    # d radial / d r^2
    drad = (k1 + r2 * (2 * k2 + 3 * k3 * r2) - radial * (k4 + r2 * (2 * k5 + 3 * k6 * r2))) / den
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    k = x.size
    Dd = np.empty((k, 2, 2))                                  # d(xd, yd) / d(x, y)
    Dd[:, 0, 0] = radial + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
    Dd[:, 0, 1] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
    Dd[:, 1, 0] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
    Dd[:, 1, 1] = radial + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
    dist_dir = np.empty((k, 2, len(cam) - 4))   # d(xd, yd) / d(k1, k2, p1, p2, k3[, k4..k6])
    dist_dir[:, 0, 0], dist_dir[:, 1, 0] = x * r2 / den, y * r2 / den
    dist_dir[:, 0, 1], dist_dir[:, 1, 1] = x * r2**2 / den, y * r2**2 / den
    dist_dir[:, 0, 2], dist_dir[:, 1, 2] = 2 * x * y, r2 + 2 * y * y
    dist_dir[:, 0, 3], dist_dir[:, 1, 3] = r2 + 2 * x * x, 2 * x * y
    dist_dir[:, 0, 4], dist_dir[:, 1, 4] = x * r2**3 / den, y * r2**3 / den
    for i in range(len(cam) - 9):                             # k4..k6: the denominator's
        dist_dir[:, :, 5 + i] = -(radial * r2 ** (i + 1) / den)[:, None] * np.stack([x, y], 1)
    return _finish_projection(fx, fy, cx, cy, skew_px, x, y, z, xd, yd, Dd, dist_dir, X_rel)


def _finish_projection(fx, fy, cx, cy, skew_px, x, y, z, xd, yd, Dd, dist_dir, X_rel
                       ) -> _Projection:
    """Pixels and derivatives from a lens model's ``(x_d, y_d)``, ``d(x_d, y_d)/d(x, y)``
    (k, 2, 2) and ``d(x_d, y_d)/d(coefficients)`` (k, 2, n_dist)."""
    uv = np.stack([fx * xd + skew_px * yd + cx, fy * yd + cy], axis=1)
    k = x.size
    Kd = np.array([[fx, skew_px], [0.0, fy]])
    Dn = np.zeros((k, 2, 3))                                  # d(x, y) / dX
    Dn[:, 0, 0] = Dn[:, 1, 1] = 1.0 / z
    Dn[:, 0, 2], Dn[:, 1, 2] = -x / z, -y / z
    duv_dX = np.einsum("ab,kbc,kcd->kad", Kd, Dd, Dn)
    duv_dc = np.zeros((k, 2, 4 + dist_dir.shape[2]))
    duv_dc[:, 0, 0], duv_dc[:, 1, 1] = xd, yd
    duv_dc[:, 0, 2] = duv_dc[:, 1, 3] = 1.0
    duv_dc[:, :, 4:] = np.einsum("ab,kbc->kac", Kd, dist_dir)
    return _Projection(uv, duv_dX, duv_dc, X_rel)


def corner_errors(corners: CornerObservations, T_chain: np.ndarray,
                  cam: np.ndarray | None = None) -> np.ndarray:
    """``u_j - pi(K, d; T_cam_board X_j)`` of every corner, shape (k, 2), px.

    Parameters
    ----------
    corners : CornerObservations
    T_chain : array, shape (n_views, 4, 4)
        The chain's pose of each view (`rmc.setup`): the board in the camera frame, or for
        eye-in-hand the camera in the board frame.
    cam : array, shape (9,), optional
        Intrinsics (`camera_values` order); default the corners' camera (its skew either way).
    """
    cam = camera_values(corners.camera) if cam is None else np.asarray(cam, dtype=float)
    T = camera_view(corners.setup, np.asarray(T_chain, dtype=float))
    uv = project_corners(cam, float(corners.camera.K[0, 1]), T, corners.view,
                         corners.object_points_m[corners.corner_id],
                         corners.camera.distortion_model).uv
    return corners.uv_px - uv


def rms_px(E: np.ndarray) -> float:
    """``sqrt(mean_j |e_j|^2)`` of corner errors (k, 2), px (the norm per corner, as OpenCV's
    reprojection error); NaN for none."""
    E = np.asarray(E, dtype=float).reshape(-1, 2)
    return float(np.sqrt(np.mean(np.sum(E * E, axis=1)))) if len(E) else float("nan")


def chain_reprojection_rms(corners: CornerObservations, T_chain: np.ndarray,
                           cam: np.ndarray | None = None) -> float:
    """`rms_px` of `corner_errors` over every corner, px (NaN without corners)."""
    return rms_px(corner_errors(corners, T_chain, cam)) if len(corners) else float("nan")


@dataclass(frozen=True)
class Pixels:
    """Reprojection errors of every detected corner, 2 rows per corner (module docstring).

    Attributes
    ----------
    intrinsics : {'fixed', 'free'}
        ``free`` estimates the ``intrinsics`` block jointly with the kinematics.
    outlier_p : float
        False-alarm probability of the corner-level test of a weighted fit (chi^2, 2 dof,
        `screen_corners`; ``identify.outlier_p``, which the view-level test shares); 0 keeps
        every corner.
    """

    intrinsics: str = "fixed"
    outlier_p: float = 1e-3

    name = "pixels"
    #: The pose degrees of freedom one view fixes (its rows are 2 per corner).
    rows_per_observation = 6
    pairing = None

    def __post_init__(self) -> None:
        if self.intrinsics not in INTRINSICS:
            raise ValueError(f"identify.intrinsics must be one of {', '.join(INTRINSICS)}, "
                             f"got {self.intrinsics!r}")

    @property
    def label(self) -> str:
        free = ", intrinsics free" if self.intrinsics == "free" else ""
        return f"pixels (reprojection of every corner{free})"

    @property
    def pairs(self) -> str:
        return "consecutive"  # not used

    def n_observations(self, n_poses: int) -> int:
        return n_poses

    def min_poses(self, n_identifiable: int) -> int:
        return -(-n_identifiable // 6)

    def parameters(self, params: Parameters, corners: CornerObservations | None) -> Parameters:
        """``params`` with the intrinsics block (at the nominal camera) when they are free."""
        if self.intrinsics == "fixed" or params.has("intrinsics"):
            return params
        if corners is None:
            raise ValueError("identify.residual=pixels needs the detected corners")
        extra = [(b, params.block(b.name)) for b in params.blocks[1:]]
        block = intrinsics_block(corners.camera.distortion_model, corners.camera.dist.size)
        return Parameters.from_dh(params.dh, extra + [(block, camera_values(corners.camera))])

    @staticmethod
    def _corners(obs) -> CornerObservations:
        if obs.corners is None:
            raise ValueError("identify.residual=pixels needs the detected corners "
                             "(corners.csv); these observations have none")
        return obs.corners

    def errors(self, params, obs) -> np.ndarray:
        c = self._corners(obs)
        return corner_errors(c, board_pose(params, obs.q_rad, obs.tau_Nm),
                             _camera_of(params, c)[0]).reshape(-1)

    def _projection(self, params, obs):
        c = self._corners(obs)
        cam, s = _camera_of(params, c)
        m = board_motion(params, obs.q_rad, obs.tau_Nm)
        pr = project_corners(cam, s, camera_view(c.setup, m.T_cam_board), c.view,
                             c.object_points_m[c.corner_id], c.camera.distortion_model)
        return c, m, pr

    def errors_and_jacobian(self, params, obs) -> tuple[np.ndarray, np.ndarray]:
        c, m, pr = self._projection(params, obs)
        v = c.view
        if c.setup == "eye_in_hand":  # the twist moves the camera in the board frame
            T = m.T_cam_board[v]                                  # T_board_cam per corner
            X_rel = c.object_points_m[c.corner_id] - T[:, :3, 3]
            w = m.dp[v] + np.cross(m.dphi[v], X_rel[:, None, :])
            dX = -np.einsum("kji,kpj->kpi", T[:, :3, :3], w)      # -R_bc^T w
        else:
            # dX = dp + dphi x X_rel for every corner and parameter: (k, n_params, 3)
            dX = m.dp[v] + np.cross(m.dphi[v], pr.X_rel[:, None, :])
        J = np.einsum("kac,kpc->kap", pr.duv_dX, dX)
        if params.has("intrinsics"):
            J[:, :, params.slice("intrinsics")] = pr.duv_dc
        return (c.uv_px - pr.uv).reshape(-1), J.reshape(-1, J.shape[2])

    def noise_covariance(self, J, e, obs, svd=None):
        """``s^2 (J^T J)^-1`` with the per-corner pixel variance ``s^2 = |e|^2/(m - r)``;
        the pose noise levels do not apply (NaN)."""
        dof = J.shape[0] - J.shape[1]
        s2 = float(e @ e) / dof if dof > 0 else float("nan")
        return s2 * np.linalg.inv(J.T @ J), float("nan"), float("nan")

    def generic_observations(self, params, q_rad, tau_Nm, like):
        """Every corner of the target seen at the model's board poses (structural rank)."""
        from .residuals import Observations

        c = self._corners(like)
        T = board_pose(params, q_rad, tau_Nm)
        n, n_ids = q_rad.shape[0], c.object_points_m.shape[0]
        view = np.repeat(np.arange(n), n_ids)
        cid = np.tile(np.arange(n_ids), n)
        cam, s = _camera_of(params, c)
        uv = project_corners(cam, s, camera_view(c.setup, T), view, c.object_points_m[cid],
                             c.camera.distortion_model).uv
        ok = np.all(np.isfinite(uv), axis=1)
        return Observations(q_rad, T, tau_Nm,
                            corners=CornerObservations(view[ok], cid[ok], uv[ok],
                                                       c.object_points_m, c.camera, c.setup))

    def variance_components(self, params, obs, J: np.ndarray, e: np.ndarray,
                            keep: np.ndarray) -> tuple[CornerWhitening, np.ndarray]:
        """Weights of the corner rows at a fit (module docstring): the corner test and each
        view's own corner noise (`screen_corners`: ``rho_v``), then the three components on the
        corners kept; ``(whitening, (s px^2, b rad^2, c px^2))``, ``s`` the mean corner
        variance on the kept rows. The whitening leaves out the rows of the corners that
        failed the test."""
        c = self._corners(obs)
        n = len(obs)
        B = J[:, _JOINT_THETA_COLUMNS]
        screen = screen_corners(B, e, c.view, n, self.outlier_p)
        rows = np.flatnonzero(np.repeat(screen.keep, 2))
        Jk, ek, Bk = J[rows][:, keep], e[rows], B[rows]
        row_view = np.repeat(c.view, 2)[rows]
        dof = max(Jk.shape[0] - Jk.shape[1], 1)
        r = ek - Jk @ np.linalg.lstsq(Jk, ek, rcond=None)[0]
        s0 = max(float(r @ r) / dof, PIXEL_VARIANCE_FLOOR)
        shape = view_shape(screen.view_variance_px2,
                           2 * np.bincount(c.view[screen.keep], minlength=n) - 6)
        shape = shape / np.mean(shape[row_view])             # mean 1 on the rows
        theta, W, _ = estimate_corner_components(Jk, ek, row_view, Bk, n,
                                                 np.array([s0, 1e-8, s0]), view_shape=shape)
        return replace(W, rows=rows, screen=screen), theta

    def reprojection_rms(self, e: np.ndarray, whitening=None) -> tuple[float, int]:
        """``(sqrt(mean_j |e_j|^2) px, n)`` of corner errors ``e`` (2 k,) over the corners a
        weighted fit kept (`screen_corners`; unweighted: all of them)."""
        E = np.asarray(e, dtype=float).reshape(-1, 2)
        screen = getattr(whitening, "screen", None)
        if screen is not None:
            E = E[screen.keep]
        return rms_px(E), len(E)

    def outlier_corners(self, obs, whitening) -> tuple[OutlierCorners, ...]:
        """The corners a weighted fit left out (`screen_corners`), per view; () unweighted."""
        screen = getattr(whitening, "screen", None)
        if screen is None or screen.keep.all():
            return ()
        c = self._corners(obs)
        out = ~screen.keep
        counts = np.bincount(c.view, minlength=len(obs))
        result = []
        for v in np.unique(c.view[out]):      # once per view that lost corners: reporting
            k = out & (c.view == v)
            order = np.argsort(-screen.statistic[k])
            result.append(OutlierCorners(
                int(obs.pose_id[v]), tuple(int(i) for i in c.corner_id[k][order]),
                tuple(float(np.sqrt(t)) for t in screen.statistic[k][order]), int(counts[v]),
                float(np.sqrt(screen.view_variance_px2[v]))))
        return tuple(result)

    def view_terms(self, params, obs, keep: np.ndarray, e: np.ndarray, J: np.ndarray,
                   whitening=None) -> ViewTerms:
        """Data-snooping terms of every view: ``Z_i`` frees a rigid motion of its board
        (through the corner weights when ``whitening`` is given)."""
        c, m, pr = self._projection(params, obs)
        n = len(obs)
        # Z per corner: duv/dX [I, -[X_rel]x]   (k, 2, 6)
        Z = np.concatenate([pr.duv_dX, -pr.duv_dX @ skew(pr.X_rel)], axis=2)
        if whitening is not None:
            Zw = whitening.apply(Z.reshape(-1, 6))
            Jw = whitening.apply(J[:, keep])
            ew = whitening.apply(e)
            r = ew - Jw @ np.linalg.lstsq(Jw, ew, rcond=None)[0]
            return ViewTerms(whitening.view_sum(Zw * r[:, None]),
                             whitening.view_sum(Zw[:, :, None] * Jw[:, None, :]),
                             whitening.view_sum(Zw[:, :, None] * Zw[:, None, :]), Jw.T @ Jw)
        Jk = J[:, keep]
        Jk3 = Jk.reshape(-1, 2, Jk.shape[1])
        info = Jk.T @ Jk
        r = e - Jk @ np.linalg.lstsq(Jk, e, rcond=None)[0]
        g = np.zeros((n, 6))
        np.add.at(g, c.view, np.einsum("kai,ka->ki", Z, r.reshape(-1, 2)))
        G = np.zeros((n, 6, Jk.shape[1]))
        np.add.at(G, c.view, np.einsum("kai,kap->kip", Z, Jk3))
        ZtZ = np.zeros((n, 6, 6))
        np.add.at(ZtZ, c.view, np.einsum("kai,kaj->kij", Z, Z))
        return ViewTerms(g, G, ZtZ, info)

    def row_scale(self, m: int) -> np.ndarray:
        """Rows are px: no rescaling for kappa in mm and degrees."""
        return np.ones(m)


def _view_sum(row_view: np.ndarray, n_views: int, M: np.ndarray) -> np.ndarray:
    """Rows of M summed per view, ``(n_views,) + M.shape[1:]`` (a sparse indicator product)."""
    import scipy.sparse as sp

    S = sp.csr_matrix((np.ones(row_view.size), (row_view, np.arange(row_view.size))),
                      shape=(n_views, row_view.size))
    return np.asarray(S @ M.reshape(M.shape[0], -1)).reshape((n_views,) + M.shape[1:])


#: Smallest corner variance (px^2): corners are never believed better than 1/1000 px, so
#: that noise-free corners (rounding) raise no outlier alarm.
PIXEL_VARIANCE_FLOOR = 1e-6
#: DH columns of the joint angles (theta of rows 1..7): the joint-noise directions.
_JOINT_THETA_COLUMNS = np.arange(1, 8) * 4 + THETA


def _view_basis(row_view: np.ndarray, B: np.ndarray, n_views: int
                ) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """Per view, the orthonormal basis ``U_v = B_v V L^-1/2`` of the span of its joint columns
    (its board's rigid motions) from ``B_v^T B_v = V L V^T``: block-sparse ``U`` (m, 7 n),
    ``L`` (n, 7) and which eigenvalues count (the view's rank)."""
    import scipy.sparse as sp

    Gram = _view_sum(row_view, n_views, B[:, :, None] * B[:, None, :])
    lam, V = np.linalg.eigh(Gram)
    lam = np.maximum(lam, 0.0)
    ok = lam > 1e-12 * np.maximum(lam.max(axis=1, keepdims=True), 1e-300)
    scale = np.where(ok, 1.0 / np.sqrt(np.where(ok, lam, 1.0)), 0.0)
    Urows = np.einsum("mj,mjk->mk", B, V[row_view]) * scale[row_view]   # (m, 7)
    cols = 7 * row_view[:, None] + np.arange(7)[None, :]
    U = sp.csr_matrix((Urows.ravel(), (np.repeat(np.arange(B.shape[0]), 7), cols.ravel())),
                      shape=(B.shape[0], 7 * n_views))
    return U, lam, ok


@dataclass(frozen=True)
class CornerWhitening:
    """``W`` (symmetric, per view) with ``W C W = I`` for ``C_v = s rho_v I + b B_v B_v^T +
    c P_v``.

    ``P_v = U_v U_v^T`` projects on the span of the view's joint columns (its board's rigid
    motions). With ``rows`` (a screened fit, `Pixels.variance_components`) it first takes the
    rows of the corners kept: ``W e`` has only their rows.

    Attributes
    ----------
    row_view : array of int, shape (m,)
        View of every (kept) row.
    B : array, shape (m, 7)
        The joint-angle columns of J (px/rad), of the kept rows, scaled.
    theta : array, shape (3,)
        ``(s, b, c)``: pixel variance (px^2; view v's is ``s rho_v``), joint variance (rad^2)
        and the variance (px^2) a view's corners share along its rigid motions.
    rows : array of int, shape (m,), optional
        Rows of the full errors that are kept (default: all, unscaled).
    screen : CornerScreen, optional
        The corner test that chose ``rows``.
    view_shape : array, shape (n_views,), optional
        ``rho_v``: each view's corner variance relative to ``s`` (view v's pixel noise is
        ``s rho_v``; default 1 for every view).
    """

    row_view: np.ndarray
    B: np.ndarray
    theta: np.ndarray
    n_views: int
    _U: sp.csr_matrix = None          # (m, 7 n) block-sparse eigenvectors
    _f: np.ndarray = None             # (7 n,) W's factors on them
    _g: np.ndarray = None             # (7 n,) C^-1's
    rows: np.ndarray | None = None
    screen: CornerScreen | None = None
    view_shape: np.ndarray | None = None

    @classmethod
    def build(cls, row_view: np.ndarray, B: np.ndarray, theta: np.ndarray, n_views: int,
              view_shape: np.ndarray | None = None) -> CornerWhitening:
        """From ``theta = (s, b)`` or ``(s, b, c)`` (``c``: the view component, default 0)
        and each view's ``rho_v`` (default 1)."""
        U, lam, ok = _view_basis(row_view, B, n_views)
        theta = np.r_[np.asarray(theta, dtype=float), 0.0][:3]
        rho = np.ones(n_views) if view_shape is None else np.asarray(view_shape, dtype=float)
        s_v = float(theta[0]) * rho[:, None]                             # (n, 1) px^2
        d = np.where(ok, 1.0 + (theta[2] + theta[1] * lam) / s_v, 1.0).ravel()  # d_vj / s_v
        return cls(row_view, B, theta, n_views, U, 1.0 / np.sqrt(d) - 1.0, 1.0 / d - 1.0,
                   view_shape=None if view_shape is None else rho)

    def _op(self, M: np.ndarray, h: np.ndarray, power: float) -> np.ndarray:
        if self.rows is not None:     # the kept corners' rows
            M = M[self.rows]
        UtM = self._U.T @ M
        UtM = UtM * (h if M.ndim == 1 else h[:, None])
        out = M + self._U @ UtM
        if self.view_shape is None:
            return self.theta[0] ** power * out
        scale = (self.theta[0] * self.view_shape[self.row_view]) ** power   # s_v per row
        return out * (scale if M.ndim == 1 else scale[:, None])

    def apply(self, M: np.ndarray) -> np.ndarray:
        """``W M`` for M (m,) or (m, k)."""
        return self._op(M, self._f, -0.5)

    def solve(self, M: np.ndarray) -> np.ndarray:
        """``C^-1 M`` (without ``rows``; with them, of the kept rows)."""
        return self._op(M, self._g, -1.0)

    def view_sum(self, M: np.ndarray) -> np.ndarray:
        """Row blocks (kept rows) summed per view: ``(n_views,) + M.shape[1:]``."""
        return _view_sum(self.row_view, self.n_views, M)


#: Largest share of a view's corners the corner test may leave out: beyond it the view is
#: not a few bad corners but inconsistent as a whole (the view-level test's business).
MAX_CORNER_SHARE = 0.5
#: Fewest residual degrees of freedom for a view's own corner noise; views with fewer take
#: the median of the others.
_MIN_VIEW_DOF = 6
#: chi^2_2: median 2 ln 2; the mean below c of a chi^2_2 variable, c = 2h: 2 (1 - e^-h (1 + h))
#: / (1 - e^-h) (for the trimmed-mean refinement of each view's noise).
_CHI2_2_MEDIAN = 2.0 * np.log(2.0)


@dataclass(frozen=True)
class CornerScreen:
    """Result of `screen_corners`.

    Attributes
    ----------
    keep : array of bool, shape (k,)
        Corners kept.
    statistic : array, shape (k,)
        ``q_j / s_v``: each corner's squared residual off its view's joint motions, in its
        view's robust noise (chi^2, 2 dof, for a good corner); for a left-out corner, of its
        prediction from the others.
    view_variance_px2 : array, shape (n_views,)
        Each view's corner variance (px^2, per image coordinate): the mean square of its kept
        corners' residuals over their degrees of freedom.
    threshold : array, shape (n_views,)
        Each view's chi^2_2 quantile of ``1 - outlier_p / n_v`` (``n_v`` its corners; inf when
        the test is off).
    """

    keep: np.ndarray
    statistic: np.ndarray
    view_variance_px2: np.ndarray
    threshold: np.ndarray


def screen_corners(B: np.ndarray, e: np.ndarray, view: np.ndarray, n_views: int,
                   outlier_p: float, max_share: float = MAX_CORNER_SHARE) -> CornerScreen:
    """Corner-level outlier test and each view's corner noise (module docstring).

    Parameters
    ----------
    B : array, shape (2 k, 7)
        The joint-angle columns of the corner rows' Jacobian at the fit (px/rad): they span
        the rigid motions of each view's board.
    e : array, shape (2 k,)
        Corner errors at the fit (px).
    view : array of int, shape (k,)
    n_views : int
    outlier_p : float
        False-alarm probability per corner; 0: none is left out.
    max_share : float
        Most of a view's corners that may be left out.

    Returns
    -------
    CornerScreen
    """
    import scipy.sparse as sp

    k = view.size
    B3, E = B.reshape(k, 2, 7), e.reshape(k, 2)
    S = sp.csr_matrix((np.ones(k), (view, np.arange(k))), shape=(n_views, k))
    gram = np.einsum("kai,kaj->kij", B3, B3).reshape(k, 49)
    n_corners = np.bincount(view, minlength=n_views)
    cap = np.floor(max_share * n_corners)
    # chi^2_2 quantile of 1 - outlier_p / n_v: a good view has a corner beyond it with
    # probability outlier_p, the view test's false-alarm rate (Bonferroni over its corners)
    threshold = -2.0 * np.log(outlier_p / np.maximum(n_corners, 1)) if outlier_p > 0 \
        else np.full(n_views, np.inf)
    keep = np.ones(k, dtype=bool)
    # one corner per view and pass, the worst: a gross corner pulls its view's fit, so its
    # neighbours are tested again without it (data snooping)
    for _ in range(int(cap.max(initial=0)) + 1):
        q, s_robust, s_mean = _corner_residuals(B3, E, view, keep, S, gram, threshold)
        t = q / s_robust[view]
        left = n_corners - np.bincount(view[keep], minlength=n_views)
        cand = keep & (t > threshold[view]) & (left < cap)[view]
        if not cand.any():
            break
        score = np.where(cand, t, -1.0)
        order = np.lexsort((score, view))
        last = order[np.r_[np.flatnonzero(np.diff(view[order])), k - 1]]   # worst per view
        keep[last[cand[last]]] = False
    return CornerScreen(keep, t, s_mean, threshold)


def _corner_residuals(B3, E, view, keep, S, gram, threshold):
    """Each corner's squared residual off its view's joint motions fitted to the kept corners,
    ``q_j = r_j^T (I -+ H_jj)^-1 r_j`` (px^2; minus for kept corners, plus for the predicted
    left-out ones), and each view's corner variance (px^2) twice: robust from the kept ``q``
    (median, then a trimmed mean; the test's) and the mean square of the kept residuals over
    their degrees of freedom (the weights', once the test has passed)."""
    n_views = S.shape[0]
    w = keep.astype(float)
    lam, V = np.linalg.eigh((S @ (gram * w[:, None])).reshape(n_views, 7, 7))
    lam = np.maximum(lam, 0.0)
    ok = lam > 1e-12 * np.maximum(lam.max(axis=1, keepdims=True), 1e-300)
    scale = np.where(ok, 1.0 / np.sqrt(np.where(ok, lam, 1.0)), 0.0)
    U = np.einsum("kai,kij->kaj", B3, V[view]) * scale[view][:, None, :]  # orthonormal on kept
    coef = S @ (np.einsum("kaj,ka->kj", U, E) * w[:, None])
    R = E - np.einsum("kaj,kj->ka", U, coef[view])
    H = np.einsum("kaj,kbj->kab", U, U)
    sign = np.where(keep, -1.0, 1.0)
    a, b, d = 1.0 + sign * H[:, 0, 0], sign * H[:, 0, 1], 1.0 + sign * H[:, 1, 1]
    det = np.maximum(a * d - b * b, 1e-12)
    q = (d * R[:, 0] ** 2 - 2 * b * R[:, 0] * R[:, 1] + a * R[:, 1] ** 2) / det
    kept = np.bincount(view[keep], minlength=n_views)
    dof = 2 * kept - ok.sum(axis=1)
    ssq = np.bincount(view[keep], weights=np.sum(R[keep] ** 2, axis=1), minlength=n_views)
    s_mean = ssq / np.maximum(dof, 1)
    s_robust = _robust_view_variance(q[keep], view[keep], n_views, threshold)
    good = dof >= _MIN_VIEW_DOF
    out = []
    for s_view in (s_robust, s_mean):    # views with too few corners: the others' median
        fill = float(np.median(s_view[good])) if good.any() else 1.0
        out.append(np.maximum(np.where(good, s_view, fill), PIXEL_VARIANCE_FLOOR))
    return q, out[0], out[1]


def _robust_view_variance(q: np.ndarray, view: np.ndarray, n_views: int, threshold: np.ndarray,
                          iterations: int = 10) -> np.ndarray:
    """``s_v`` of ``q ~ s_v chi^2_2`` per view, contaminated: the median over ``2 ln 2``, then
    the mean of those below ``threshold s_v`` over the mean of a chi^2_2 truncated there."""
    order = np.lexsort((q, view))
    qs, vs = q[order], view[order]
    counts = np.bincount(vs, minlength=n_views)
    start = np.r_[0, np.cumsum(counts)[:-1]]
    lo = start + np.maximum(counts - 1, 0) // 2
    hi = start + counts // 2
    med = np.where(counts > 0, 0.5 * (qs[np.minimum(lo, qs.size - 1)]
                                      + qs[np.minimum(hi, qs.size - 1)]), 0.0)
    s = np.maximum(med / _CHI2_2_MEDIAN, PIXEL_VARIANCE_FLOOR)
    if not np.isfinite(threshold).all():
        return s
    h = threshold / 2.0
    truncated_mean = 2.0 * (1.0 - np.exp(-h) * (1.0 + h)) / (1.0 - np.exp(-h))
    for _ in range(iterations):
        inside = q <= (threshold * s)[view]
        num = np.bincount(view[inside], weights=q[inside], minlength=n_views)
        cnt = np.bincount(view[inside], minlength=n_views)
        s_new = np.where(cnt > 0, num / np.maximum(cnt, 1) / truncated_mean, s)
        s_new = np.maximum(s_new, PIXEL_VARIANCE_FLOOR)
        if np.all(np.abs(s_new - s) <= 1e-6 * s):
            return s_new
        s = s_new
    return s


def view_shape(view_variance_px2: np.ndarray, dof: np.ndarray) -> np.ndarray:
    """``rho_v``: each view's corner variance relative to the others', shrunk by how much of its
    spread the views' own sampling explains (empirical Bayes on the log scale).

    ``l_v = ln s_v`` of a view's mean square over ``d_v`` degrees of freedom scatters by
    ``2 / d_v`` about the log of its true variance; the views' true variances scatter by
    ``tau^2 = max(0, var(l) - mean(2 / d))`` about their mean ``m``, so the estimate is
    ``ln rho_v = w_v (l_v - m)``, ``w_v = tau^2 / (tau^2 + 2 / d_v)``: 1 everywhere when the
    views' corners are alike (``tau = 0``), each view's own when they differ many times over
    the sampling spread. Views with fewer than `_MIN_VIEW_DOF` get 1.

    Parameters
    ----------
    view_variance_px2 : array, shape (n_views,)
        Each view's corner variance (`CornerScreen.view_variance_px2`), px^2.
    dof : array, shape (n_views,)
        Its degrees of freedom (twice the kept corners less the view's rigid motions).

    Returns
    -------
    rho : array, shape (n_views,)
        Positive, geometric mean 1 over the views with enough degrees of freedom.
    """
    dof = np.asarray(dof, dtype=float)
    good = dof >= _MIN_VIEW_DOF
    rho = np.ones(dof.size)
    if good.sum() < 2:
        return rho
    log_s = np.log(view_variance_px2[good])
    sampling = 2.0 / dof[good]
    tau2 = max(float(np.var(log_s, ddof=1) - np.mean(sampling)), 0.0)
    rho[good] = np.exp(tau2 / (tau2 + sampling) * (log_s - log_s.mean()))
    return rho


@dataclass(frozen=True)
class OutlierCorners:
    """Corners of one view left out by the corner test (`screen_corners`).

    Attributes
    ----------
    pose_id : int
    corner_ids : tuple of int
        Left out, worst first (rows of the target's ``object_points``).
    normalised_residuals : tuple of float
        ``sqrt(q_j / s_v)`` of each (beyond ``sqrt(-2 ln(outlier_p / corners_in_view))``, 4.8
        with 88 corners at 1e-3).
    corners_in_view : int
        Corners the view had.
    view_sigma_px : float
        The view's own corner noise ``sqrt(s_v)`` from its kept corners.
    """

    pose_id: int
    corner_ids: tuple[int, ...]
    normalised_residuals: tuple[float, ...]
    corners_in_view: int
    view_sigma_px: float

    def as_dict(self) -> dict:
        return {"pose_id": int(self.pose_id), "corner_ids": [int(i) for i in self.corner_ids],
                "normalised_residuals": [round(float(t), 3) for t in self.normalised_residuals],
                "corners_in_view": int(self.corners_in_view),
                "view_sigma_px": float(self.view_sigma_px)}


def estimate_corner_components(J: np.ndarray, e: np.ndarray, row_view: np.ndarray,
                               B: np.ndarray, n_views: int, theta0: np.ndarray,
                               max_iterations: int = 8, rtol: float = 1e-2,
                               view_shape: np.ndarray | None = None
                               ) -> tuple[np.ndarray, CornerWhitening, int]:
    """Iterated MINQUE of ``(s, b, c)`` for corner rows (module docstring).

    Parameters
    ----------
    J : array, shape (m, r)
        Jacobian of the identified parameters at the fit.
    e : array, shape (m,)
    row_view : array of int, shape (m,)
    B : array, shape (m, 7)
        Joint-angle columns of the full Jacobian.
    n_views : int
    theta0 : array, shape (3,)
        Start ``(s, b, c)``; ``s`` positive.
    view_shape : array, shape (n_views,), optional
        ``rho_v``, each view's pixel variance relative to ``s`` (``V_1 = diag(rho_v I)``;
        default 1).

    Returns
    -------
    theta : array, shape (3,)
    whitening : CornerWhitening
        Built from ``theta``.
    iterations : int
    """
    theta = np.asarray(theta0, dtype=float).copy()
    m = J.shape[0]
    U, lam, ok = _view_basis(row_view, B, n_views)
    lam, ok = lam.ravel(), ok.ravel()
    n_complement = float(m - ok.sum())                # rows outside every view's span
    # the components' coefficients on the U directions (V_k = gamma_k (I - U U^T) + U a_k U^T)
    # V_1 = diag(rho_v): W V_1 W is 1/s off the spans whatever rho, rho_v / d_vj on U_v
    rho = np.ones(n_views) if view_shape is None else np.asarray(view_shape, dtype=float)
    rho_u = np.repeat(rho, 7)
    gamma = np.array([1.0, 0.0, 0.0])
    a = np.stack([ok * rho_u, lam * ok, ok * 1.0])
    size = np.array([float(np.sum(rho[row_view])), float(np.sum(B**2)), float(ok.sum())])
    for it in range(1, max_iterations + 1):
        W = CornerWhitening.build(row_view, B, theta, n_views, view_shape)
        s = theta[0]
        dj = np.where(ok, s * rho_u + theta[2] + theta[1] * lam, 1.0)   # C's eigenvalues on U
        Q, _ = np.linalg.qr(W.apply(J))
        ew = W.apply(e)
        r = ew - Q @ (Q.T @ ew)
        UtQ, Utr = U.T @ Q, U.T @ r
        # V~_k = W V_k W = (gamma_k / s) (I - U U^T) + U (a_k / d) U^T
        alpha = a / dj * ok                                          # (3, 7 n) on U
        beta = alpha - (gamma / s)[:, None] * ok                     # the change from gamma/s
        AQ = [gamma[k] / s * Q + U @ (beta[k][:, None] * UtQ) for k in range(3)]
        QAQ = [Q.T @ A for A in AQ]
        rhs = np.array([gamma[k] / s * float(r @ r) + float(np.sum(beta[k] * Utr**2))
                        for k in range(3)])
        F = np.empty((3, 3))
        for k in range(3):
            for l in range(3):
                trace = gamma[k] * gamma[l] / s**2 * n_complement + float(alpha[k] @ alpha[l])
                F[k, l] = trace - 2.0 * float(np.sum(AQ[k] * AQ[l])) \
                    + float(np.sum(QAQ[k] * QAQ[l]))
        from .weighting import _nonnegative_solve

        new = _nonnegative_solve(F, rhs)
        new[0] = max(new[0], PIXEL_VARIANCE_FLOOR)
        done = np.max(np.abs(new - theta) * size) <= rtol * np.max(new * size)
        if done:
            return theta, W, it
        theta = new
    return theta, CornerWhitening.build(row_view, B, theta, n_views, view_shape), max_iterations


__all__ = ["CornerObservations", "Pixels", "INTRINSICS", "camera_values", "project_corners",
           "chain_reprojection_rms", "corner_errors", "rms_px",
           "CornerWhitening", "estimate_corner_components", "CornerScreen", "screen_corners",
           "OutlierCorners", "MAX_CORNER_SHARE", "view_shape"]
