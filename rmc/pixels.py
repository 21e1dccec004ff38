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
All of it is vectorised over the corners.

Noise (``identify.weighting: none``): independent corners with one pixel variance,
``s^2 = |e|^2 / (m - r)``, and the covariance of the estimate ``s^2 (J^T J)^-1``. Weighted
(``per_view``, the default; docs/method.md §11): the joints' repeatability moves all of a
view's corners together, so view v's rows have the covariance

    C_v = s I + b B_v B_v^T,       B_v = the rows' columns of J for the joint angles
                                   (the theta columns of rows 1..7; rank <= 6),

and ``(s, b)`` (px^2, rad^2) are estimated by the MINQUE equations of `rmc.weighting`, in
whitened form: with ``W C W = I`` (``W_v = s^-1/2 (I + U_v ((1 + (b/s) L_v)^-1/2 - 1) U_v^T)``
from the eigen-decomposition ``B_v^T B_v = V L V^T``, ``U_v = B_v V L^-1/2``), ``Q`` an
orthonormal basis of ``W J``, ``r~ = (I - Q Q^T) W e`` and ``V~_k = W V_k W``,

    sum_l [tr(V~_k V~_l) - 2 tr(Q^T V~_k V~_l Q) + tr(Q^T V~_k Q Q^T V~_l Q)] theta_l
        = r~^T V~_k r~,

every term a sum over views (block-sparse ``U`` and ``W B``). The view-level outlier test
(`rmc.robust`) frees a rigid displacement of view i's board: ``Z_i`` is its corner rows'
derivative with respect to the board twist, ``d pi / d X_cam [I, -[X_cam - p_i]x]`` (through
the weights when weighted; in either setup: any six free coordinates of the view's rigid
motion give the same test).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .camera import CameraIntrinsics
from .dh import THETA
from .geometry import skew
from .kinematics import board_motion, board_pose
from .parameters import INTRINSICS_BLOCK, Parameters
from .robust import ViewTerms
from .setup import DEFAULT_SETUP, camera_view, check_setup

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
        Nominal intrinsics (the starting point when they are free). 0, 4 or 5 distortion
        coefficients.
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
        if self.camera.dist.size == 8:
            raise ValueError("the pixels residual supports 0, 4 or 5 distortion coefficients "
                             "(k1, k2, p1, p2, k3), not the rational model")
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
                         self.camera.dist.tobytes(), self.setup.encode()])


def camera_values(camera: CameraIntrinsics) -> np.ndarray:
    """``[fx, fy, cx, cy, k1, k2, p1, p2, k3]`` of a camera, shape (9,)."""
    d = np.zeros(5)
    d[:camera.dist.size] = camera.dist[:5]
    K = camera.K
    return np.r_[K[0, 0], K[1, 1], K[0, 2], K[1, 2], d]


def _camera_of(params: Parameters, corners: CornerObservations) -> tuple[np.ndarray, float]:
    """Intrinsics vector (9,) and skew: the parameters' block when free, else the camera's."""
    skew_px = float(corners.camera.K[0, 1])
    if params.has("intrinsics"):
        return params.block("intrinsics"), skew_px
    return camera_values(corners.camera), skew_px


@dataclass(frozen=True)
class _Projection:
    uv: np.ndarray          # (k, 2)
    duv_dX: np.ndarray      # (k, 2, 3)
    duv_dc: np.ndarray      # (k, 2, 9)
    X_rel: np.ndarray       # (k, 3): X_cam - p_i


def project_corners(cam: np.ndarray, skew_px: float, T_cam_board: np.ndarray,
                    view: np.ndarray, X_board: np.ndarray) -> _Projection:
    """Project corners and differentiate the projection (module docstring).

    Parameters
    ----------
    cam : array, shape (9,)
        fx, fy, cx, cy (px), k1, k2, p1, p2, k3.
    skew_px : float
    T_cam_board : array, shape (n_views, 4, 4)
    view : array of int, shape (k,)
    X_board : array, shape (k, 3)
    """
    fx, fy, cx, cy, k1, k2, p1, p2, k3 = cam
    R, p = T_cam_board[view, :3, :3], T_cam_board[view, :3, 3]
    X_rel = np.einsum("kij,kj->ki", R, X_board)
    X = X_rel + p
    z = X[:, 2]
    x, y = X[:, 0] / z, X[:, 1] / z
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2 * k2 + 3 * k3 * r2)                   # d radial / d r^2
    xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
    uv = np.stack([fx * xd + skew_px * yd + cx, fy * yd + cy], axis=1)
    k = x.size
    Dd = np.empty((k, 2, 2))                                  # d(xd, yd) / d(x, y)
    Dd[:, 0, 0] = radial + 2 * x * x * drad + 2 * p1 * y + 6 * p2 * x
    Dd[:, 0, 1] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
    Dd[:, 1, 0] = 2 * x * y * drad + 2 * p1 * x + 2 * p2 * y
    Dd[:, 1, 1] = radial + 2 * y * y * drad + 6 * p1 * y + 2 * p2 * x
    Kd = np.array([[fx, skew_px], [0.0, fy]])
    Dn = np.zeros((k, 2, 3))                                  # d(x, y) / dX
    Dn[:, 0, 0] = Dn[:, 1, 1] = 1.0 / z
    Dn[:, 0, 2], Dn[:, 1, 2] = -x / z, -y / z
    duv_dX = np.einsum("ab,kbc,kcd->kad", Kd, Dd, Dn)
    dist_dir = np.empty((k, 2, 5))                            # d(xd, yd) / d(k1, k2, p1, p2, k3)
    dist_dir[:, 0, 0], dist_dir[:, 1, 0] = x * r2, y * r2
    dist_dir[:, 0, 1], dist_dir[:, 1, 1] = x * r2**2, y * r2**2
    dist_dir[:, 0, 2], dist_dir[:, 1, 2] = 2 * x * y, r2 + 2 * y * y
    dist_dir[:, 0, 3], dist_dir[:, 1, 3] = r2 + 2 * x * x, 2 * x * y
    dist_dir[:, 0, 4], dist_dir[:, 1, 4] = x * r2**3, y * r2**3
    duv_dc = np.zeros((k, 2, 9))
    duv_dc[:, 0, 0], duv_dc[:, 1, 1] = xd, yd
    duv_dc[:, 0, 2] = duv_dc[:, 1, 3] = 1.0
    duv_dc[:, :, 4:] = np.einsum("ab,kbc->kac", Kd, dist_dir)
    return _Projection(uv, duv_dX, duv_dc, X_rel)


@dataclass(frozen=True)
class Pixels:
    """Reprojection errors of every detected corner, 2 rows per corner (module docstring).

    Attributes
    ----------
    intrinsics : {'fixed', 'free'}
        ``free`` estimates the ``intrinsics`` block jointly with the kinematics.
    """

    intrinsics: str = "fixed"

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
        return Parameters.from_dh(params.dh, extra + [(INTRINSICS_BLOCK,
                                                       camera_values(corners.camera))])

    @staticmethod
    def _corners(obs) -> CornerObservations:
        if obs.corners is None:
            raise ValueError("identify.residual=pixels needs the detected corners "
                             "(corners.csv); these observations have none")
        return obs.corners

    def errors(self, params, obs) -> np.ndarray:
        c = self._corners(obs)
        cam, s = _camera_of(params, c)
        T = camera_view(c.setup, board_pose(params, obs.q_rad, obs.tau_Nm))
        pr = project_corners(cam, s, T, c.view, c.object_points_m[c.corner_id])
        return (c.uv_px - pr.uv).reshape(-1)

    def _projection(self, params, obs):
        c = self._corners(obs)
        cam, s = _camera_of(params, c)
        m = board_motion(params, obs.q_rad, obs.tau_Nm)
        pr = project_corners(cam, s, camera_view(c.setup, m.T_cam_board), c.view,
                             c.object_points_m[c.corner_id])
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
        uv = project_corners(cam, s, camera_view(c.setup, T), view, c.object_points_m[cid]).uv
        ok = np.all(np.isfinite(uv), axis=1)
        return Observations(q_rad, T, tau_Nm,
                            corners=CornerObservations(view[ok], cid[ok], uv[ok],
                                                       c.object_points_m, c.camera, c.setup))

    def variance_components(self, params, obs, J: np.ndarray, e: np.ndarray,
                            keep: np.ndarray) -> tuple[CornerWhitening, np.ndarray]:
        """Weights of the corner rows from the two components at a fit (module docstring):
        ``(whitening, (s px^2, b rad^2))``."""
        c = self._corners(obs)
        Jk = J[:, keep]
        dof = max(Jk.shape[0] - Jk.shape[1], 1)
        r = e - Jk @ np.linalg.lstsq(Jk, e, rcond=None)[0]
        theta, W, _ = estimate_corner_components(
            Jk, e, np.repeat(c.view, 2), J[:, _JOINT_THETA_COLUMNS], len(obs),
            np.array([max(float(r @ r) / dof, PIXEL_VARIANCE_FLOOR), 1e-8]))
        return W, theta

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
    S = sp.csr_matrix((np.ones(row_view.size), (row_view, np.arange(row_view.size))),
                      shape=(n_views, row_view.size))
    return np.asarray(S @ M.reshape(M.shape[0], -1)).reshape((n_views,) + M.shape[1:])


#: Smallest corner variance (px^2): corners are never believed better than 1/1000 px, so
#: that noise-free corners (rounding) raise no outlier alarm.
PIXEL_VARIANCE_FLOOR = 1e-6
#: DH columns of the joint angles (theta of rows 1..7): the joint-noise directions.
_JOINT_THETA_COLUMNS = np.arange(1, 8) * 4 + THETA


@dataclass(frozen=True)
class CornerWhitening:
    """``W`` (symmetric, per view) with ``W C W = I`` for ``C_v = s I + b B_v B_v^T``.

    Attributes
    ----------
    row_view : array of int, shape (m,)
        View of every row.
    B : array, shape (m, 7)
        The joint-angle columns of J (px/rad).
    theta : array, shape (2,)
        ``(s, b)``: pixel variance (px^2) and joint variance (rad^2).
    """

    row_view: np.ndarray
    B: np.ndarray
    theta: np.ndarray
    n_views: int
    _U: sp.csr_matrix = None          # (m, 7 n) block-sparse eigenvectors
    _f: np.ndarray = None             # (7 n,) W's factors on them
    _g: np.ndarray = None             # (7 n,) C^-1's

    @classmethod
    def build(cls, row_view: np.ndarray, B: np.ndarray, theta: np.ndarray, n_views: int
              ) -> CornerWhitening:
        s, b = float(theta[0]), float(theta[1])
        Gram = _view_sum(row_view, n_views, B[:, :, None] * B[:, None, :])
        lam, V = np.linalg.eigh(Gram)
        lam = np.maximum(lam, 0.0)
        ok = lam > 1e-12 * np.maximum(lam.max(axis=1, keepdims=True), 1e-300)
        scale = np.where(ok, 1.0 / np.sqrt(np.where(ok, lam, 1.0)), 0.0)
        Urows = np.einsum("mj,mjk->mk", B, V[row_view]) * scale[row_view]   # (m, 7)
        cols = 7 * row_view[:, None] + np.arange(7)[None, :]
        U = sp.csr_matrix((Urows.ravel(), (np.repeat(np.arange(B.shape[0]), 7), cols.ravel())),
                          shape=(B.shape[0], 7 * n_views))
        ratio = b / s
        f = np.where(ok, 1.0 / np.sqrt(1.0 + ratio * lam) - 1.0, 0.0).ravel()
        g = np.where(ok, 1.0 / (1.0 + ratio * lam) - 1.0, 0.0).ravel()
        return cls(row_view, B, np.array([s, b]), n_views, U, f, g)

    def _op(self, M: np.ndarray, h: np.ndarray, power: float) -> np.ndarray:
        UtM = self._U.T @ M
        UtM = UtM * (h if M.ndim == 1 else h[:, None])
        return self.theta[0] ** power * (M + self._U @ UtM)

    def apply(self, M: np.ndarray) -> np.ndarray:
        """``W M`` for M (m,) or (m, k)."""
        return self._op(M, self._f, -0.5)

    def solve(self, M: np.ndarray) -> np.ndarray:
        """``C^-1 M``."""
        return self._op(M, self._g, -1.0)

    def view_sum(self, M: np.ndarray) -> np.ndarray:
        """Row blocks summed per view: ``(n_views,) + M.shape[1:]``."""
        return _view_sum(self.row_view, self.n_views, M)


def estimate_corner_components(J: np.ndarray, e: np.ndarray, row_view: np.ndarray,
                               B: np.ndarray, n_views: int, theta0: np.ndarray,
                               max_iterations: int = 8, rtol: float = 1e-2
                               ) -> tuple[np.ndarray, CornerWhitening, int]:
    """Iterated MINQUE of ``(s, b)`` for corner rows (module docstring).

    Parameters
    ----------
    J : array, shape (m, r)
        Jacobian of the identified parameters at the fit.
    e : array, shape (m,)
    row_view : array of int, shape (m,)
    B : array, shape (m, 7)
        Joint-angle columns of the full Jacobian.
    n_views : int
    theta0 : array, shape (2,)
        Start ``(s, b)``, positive.

    Returns
    -------
    theta : array, shape (2,)
    whitening : CornerWhitening
        Built from ``theta``.
    iterations : int
    """
    theta = np.asarray(theta0, dtype=float).copy()
    m = J.shape[0]
    rows_per_view = np.bincount(row_view, minlength=n_views)
    for it in range(1, max_iterations + 1):
        W = CornerWhitening.build(row_view, B, theta, n_views)
        Jw = W.apply(J)
        Q, _ = np.linalg.qr(Jw)
        ew = W.apply(e)
        r = ew - Q @ (Q.T @ ew)
        Bw = W.apply(B)                                   # W B, rows of each view
        # V~_1 = C^-1 = W W, V~_2 = (W B)(W B)^T per view; products with Q and r
        A1Q = W.solve(Q)
        BtQ = W.view_sum(Bw[:, :, None] * Q[:, None, :])          # (n, 7, r)
        A2Q = np.einsum("mj,mjr->mr", Bw, BtQ[row_view])
        Btr = W.view_sum(Bw * r[:, None])                          # (n, 7)
        rhs = np.array([r @ W.solve(r), float(np.sum(Btr**2))])
        # tr(V~_k V~_l): C^-2, (W B)^T C^-1 (W B), |(W B)^T (W B)|_F^2, per view
        g = W._g.reshape(n_views, 7)
        t11 = float(np.sum(rows_per_view + np.sum((1.0 + g) ** 2 - 1.0, axis=1))) / theta[0]**2
        t12 = float(np.sum(Bw * W.solve(Bw)))
        BtB = W.view_sum(Bw[:, :, None] * Bw[:, None, :])
        t22 = float(np.sum(BtB**2))
        AQ = (A1Q, A2Q)
        QAQ = [Q.T @ a for a in AQ]
        F = np.empty((2, 2))
        T = ((t11, t12), (t12, t22))
        for k in range(2):
            for l in range(2):
                # tr(Q^T V_k V_l Q) = <V_k Q, V_l Q> (both symmetric)
                F[k, l] = T[k][l] - 2.0 * float(np.sum(AQ[k] * AQ[l])) \
                    + float(np.sum(QAQ[k] * QAQ[l]))
        from .weighting import _nonnegative_solve

        new = _nonnegative_solve(F, rhs)
        new[0] = max(new[0], PIXEL_VARIANCE_FLOOR)
        size = np.array([m, float(np.sum(B**2))])
        done = np.max(np.abs(new - theta) * size) <= rtol * np.max(new * size)
        if done:
            return theta, W, it
        theta = new
    return theta, CornerWhitening.build(row_view, B, theta, n_views), max_iterations


__all__ = ["CornerObservations", "Pixels", "INTRINSICS", "camera_values", "project_corners",
           "CornerWhitening", "estimate_corner_components"]
